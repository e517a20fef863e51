"""Launch the runway manager: ros2 launch atm_bringup runway_manager.launch.py [scenario:=FILE] [seed:=N].

Runs on the simulator's clock (use_sim_time true); give it the simulator's scenario and
seed (simulator.launch.py takes the same two arguments) so that both know the same
flight plans. Other parameters from the ``runway_manager`` section of the parameters file.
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
    use_sim_time = LaunchConfiguration("use_sim_time")
    log_level = LaunchConfiguration("log_level")
    return LaunchDescription([
        DeclareLaunchArgument("scenario", default_value="",
                              description="Scenario YAML file the simulator runs; empty = the embedded default"),
        DeclareLaunchArgument("seed", default_value="0", description="The simulator's seed"),
        DeclareLaunchArgument("params_file", default_value=os.path.join(bringup, "config", "atm_params.yaml"),
                              description="Parameters of every node, keyed by node name"),
        DeclareLaunchArgument("use_sim_time", default_value="true", description="Run on the simulator's /clock"),
        DeclareLaunchArgument("log_level", default_value="info", description="Logging level"),
        Node(
            package="atm_runway",
            executable="runway_manager",
            name="runway_manager",
            output="screen",
            parameters=[params_file, {"scenario": scenario, "seed": ParameterValue(seed, value_type=int),
                                      "use_sim_time": ParameterValue(use_sim_time, value_type=bool)}],
            arguments=["--ros-args", "--log-level", log_level],
        ),
    ])
