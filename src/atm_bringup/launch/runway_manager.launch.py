"""Launch the runway manager: ros2 launch atm_bringup runway_manager.launch.py [scenario:=FILE].

Runs on the simulator's clock (use_sim_time true). The terminal area (graph, runways,
airport) is read from the scenario file's ``arrivals`` section; the arrivals themselves come
from ``/flight_plans``. Other parameters from the ``runway_manager`` section of the
parameters file.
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
    scenario = LaunchConfiguration("scenario")
    params_file = LaunchConfiguration("params_file")
    use_sim_time = LaunchConfiguration("use_sim_time")
    log_level = LaunchConfiguration("log_level")
    return LaunchDescription(
        [
            DeclareLaunchArgument(
                "scenario",
                default_value="",
                description="Scenario YAML file whose terminal area is managed; empty = the "
                "embedded "
                "default",
            ),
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
                package="atm_runway",
                executable="runway_manager",
                name="runway_manager",
                output="screen",
                parameters=[
                    params_file,
                    {
                        "terminal_area": scenario,
                        "use_sim_time": ParameterValue(use_sim_time, value_type=bool),
                    },
                ],
                arguments=["--ros-args", "--log-level", log_level],
            ),
        ]
    )
