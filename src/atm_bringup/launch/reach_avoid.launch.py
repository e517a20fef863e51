"""Launch the reach-avoid node: ros2 launch atm_bringup reach_avoid.launch.py
[use_sim_time:=false].

Serves the conflict-probe and weather tables (and a thesis game table if given), watches
every en-route pair on the simulator's /clock (use_sim_time true) and, with
``auto_resolve``, vectors aircraft (HEADING) and resumes them (RESUME_NAV); parameters
from the ``reach_avoid`` section of the parameters file (tables, thresholds, ``auto_resolve``).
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
                package="atm_reach",
                executable="reach_avoid",
                name="reach_avoid",
                output="screen",
                parameters=[
                    params_file,
                    {"use_sim_time": ParameterValue(use_sim_time, value_type=bool)},
                ],
                arguments=["--ros-args", "--log-level", log_level],
            ),
        ]
    )
