"""railmpc_msgs_py: the railmpc topic contract (see `railmpc_msgs_py.contract`) and its validated
conversions (`railmpc_msgs_py.convert`). Nodes build and read messages only through this package."""

from railmpc_msgs_py.contract import *  # noqa: F403
from railmpc_msgs_py.convert import *  # noqa: F403
