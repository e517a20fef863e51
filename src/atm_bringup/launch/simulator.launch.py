"""Launch the simulator: ros2 launch atm_bringup simulator.launch.py [scenario:=FILE] [seed:=N].

The simulator owns /clock: it runs on the wall clock (use_sim_time false whatever the
parameters file says) and publishes sim time for every other node of the graph.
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
    seed = LaunchConfiguration("seed")
    params_file = LaunchConfiguration("params_file")
    log_level = LaunchConfiguration("log_level")
    return LaunchDescription(
        [
            DeclareLaunchArgument(
                "scenario",
                default_value="",
                description="Scenario YAML file; empty = the embedded default",
            ),
            DeclareLaunchArgument(
                "seed",
                default_value="0",
                description="Random seed of the scenario and the simulation",
            ),
            DeclareLaunchArgument(
                "params_file",
                default_value=os.path.join(bringup, "config", "atm_params.yaml"),
                description="Parameters of every node, keyed by node name",
            ),
            DeclareLaunchArgument("log_level", default_value="info", description="Logging level"),
            Node(
                package="atm_sim",
                executable="simulator",
                name="simulator",
                output="screen",
                parameters=[
                    params_file,
                    {
                        "scenario": scenario,
                        "seed": ParameterValue(seed, value_type=int),
                        "use_sim_time": False,
                    },
                ],
                arguments=["--ros-args", "--log-level", log_level],
            ),
        ]
    )
