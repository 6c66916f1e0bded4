"""railmpc_msgs_py: the railmpc topic contract (`railmpc_msgs_py.contract`), its validated conversions
(`railmpc_msgs_py.convert`), node parameters as data (`railmpc_msgs_py.params`) and the node runtime
(`railmpc_msgs_py.runtime`). Nodes build and read messages only through this package.

Importing the package imports nothing else: `railmpc_msgs_py.params` (what `railmpc up` registers its
options from) stays importable where ROS 2 is not installed; the other modules need rclpy.
"""
