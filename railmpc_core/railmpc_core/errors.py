"""The one error type users see, and the exit statuses of every railmpc command and node process.

Exit statuses (the CLI, `ros2 run` executables, the recorder):

- 0: done;
- EXIT_FAILED = 1: the run failed after it started (a node died, a write failed, a run was incomplete);
- EXIT_USAGE = 2: a usage or configuration error, reported before anything ran: one line on stderr
  naming the bad value and its source (a ConfigError, a bad option, a missing prerequisite such as ROS 2).
"""

EXIT_FAILED = 1
EXIT_USAGE = 2


class ConfigError(ValueError):
    """Bad configuration or input. The message names the value and where it came from.

    The CLI turns it into one line on stderr and exit status EXIT_USAGE; ROS nodes refuse the value with it.
    """


# Exit statuses of every railmpc command and node process.
EXIT_OK = 0
EXIT_FAILED = 1  # the run or command failed (a fault, an incomplete run)
EXIT_USAGE = 2  # a usage or configuration error, reported in one line
