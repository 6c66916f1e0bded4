"""Launch the railmpc graph on a ROS 2 Jazzy install: track, sim, controller and recorder, one parameter file.

    ros2 launch ros2_ws/launch/railmpc.launch.py [params_file:=FILE]

The same executables and parameter file as `railmpc up` uses on machines without ros2 launch.
"""

from pathlib import Path

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

DEFAULT_PARAMS = str(Path(__file__).resolve().parents[1] / "params" / "railmpc.yaml")
NODES = (("track_node", "track"), ("sim_node", "sim"), ("controller_node", "controller"), ("recorder", "record"))


def generate_launch_description() -> LaunchDescription:
    params = LaunchConfiguration("params_file")
    return LaunchDescription(
        [DeclareLaunchArgument("params_file", default_value=DEFAULT_PARAMS, description="ros__parameters YAML")]
        + [Node(package=pkg, executable=exe, parameters=[params], output="screen") for pkg, exe in NODES]
    )
