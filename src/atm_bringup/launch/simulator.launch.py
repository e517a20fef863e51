"""Launch the simulator alone: ros2 launch atm_bringup simulator.launch.py [scenario:=FILE]."""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def generate_launch_description() -> LaunchDescription:
    bringup = get_package_share_directory("atm_bringup")
    scenario = LaunchConfiguration("scenario")
    params_file = LaunchConfiguration("params_file")
    log_level = LaunchConfiguration("log_level")
    return LaunchDescription([
        DeclareLaunchArgument("scenario", default_value="",
                              description="Scenario YAML file; empty = the embedded default"),
        DeclareLaunchArgument("params_file", default_value=os.path.join(bringup, "config", "atm_params.yaml"),
                              description="Parameters of every node, keyed by node name"),
        DeclareLaunchArgument("log_level", default_value="info", description="Logging level"),
        Node(
            package="atm_sim",
            executable="simulator",
            name="simulator",
            output="screen",
            # The simulator owns /clock and paces itself on the wall clock.
            parameters=[params_file, {"scenario": scenario, "use_sim_time": False}],
            arguments=["--ros-args", "--log-level", log_level],
        ),
    ])
