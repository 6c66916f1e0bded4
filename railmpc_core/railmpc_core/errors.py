"""The one error type users see: a configuration or usage error naming the bad value and its source."""


class ConfigError(ValueError):
    """Bad configuration or input. The message names the value and where it came from.

    The CLI turns it into one line on stderr and exit status 2; ROS nodes refuse the value with it.
    """


# Exit statuses of every railmpc command and node process.
EXIT_OK = 0
EXIT_FAILED = 1  # the run or command failed (a fault, an incomplete run)
EXIT_USAGE = 2  # a usage or configuration error, reported in one line
