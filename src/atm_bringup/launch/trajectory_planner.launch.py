"""Launch the trajectory planner: ros2 launch atm_bringup trajectory_planner.launch.py
[use_sim_time:=false].

Plans the route of one aircraft (parameter ``callsign``) around the forecast storm cells
on the simulator's /clock (use_sim_time true); parameters from the
``trajectory_planner`` section of the parameters file.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue


def generate_launch_description() -> LaunchDescription:
    bringup = get_package_share_directory("atm_bringup")
    params_file = LaunchConfiguration("params_file")
    use_sim_time = LaunchConfiguration("use_sim_time")
    log_level = LaunchConfiguration("log_level")
    return LaunchDescription(
        [
            DeclareLaunchArgument(
                "params_file",
                default_value=os.path.join(bringup, "config", "atm_params.yaml"),
                description="Parameters of every node, keyed by node name",
            ),
            DeclareLaunchArgument(
                "use_sim_time", default_value="true", description="Run on the simulator's /clock"
            ),
            DeclareLaunchArgument("log_level", default_value="info", description="Logging level"),
            Node(
                package="atm_trajectory",
                executable="trajectory_planner",
                name="trajectory_planner",
                output="screen",
                parameters=[
                    params_file,
                    {"use_sim_time": ParameterValue(use_sim_time, value_type=bool)},
                ],
                arguments=["--ros-args", "--log-level", log_level],
            ),
        ]
    )
