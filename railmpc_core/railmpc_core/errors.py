"""The one error type users see: a configuration or usage error naming the bad value and its source."""


class ConfigError(ValueError):
    """Bad configuration or input. The message names the value and where it came from.

    The CLI turns it into one line on stderr and exit status 2; ROS nodes refuse the value with it.
    """
