"""Launch the decision-support graph: ros2 launch atm_bringup atm.launch.py [scenario:=FILE].

The simulator owns /clock; every other node of the graph runs with use_sim_time.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, IncludeLaunchDescription
from launch.conditions import IfCondition
from launch.launch_description_sources import PythonLaunchDescriptionSource
from launch.substitutions import LaunchConfiguration


def generate_launch_description() -> LaunchDescription:
    bringup = get_package_share_directory("atm_bringup")
    launch_dir = os.path.join(bringup, "launch")
    forwarded = {
        "scenario": LaunchConfiguration("scenario"),
        "params_file": LaunchConfiguration("params_file"),
        "log_level": LaunchConfiguration("log_level"),
    }
    return LaunchDescription([
        DeclareLaunchArgument("scenario", default_value="",
                              description="Scenario YAML file; empty = the embedded default"),
        DeclareLaunchArgument("params_file", default_value=os.path.join(bringup, "config", "atm_params.yaml"),
                              description="Parameters of every node, keyed by node name"),
        DeclareLaunchArgument("use_sim_time", default_value="true",
                              description="Run the decision-support nodes on the simulator's /clock"),
        DeclareLaunchArgument("log_level", default_value="info", description="Logging level"),
        DeclareLaunchArgument("use_simulator", default_value="true", description="Start the simulator"),
        IncludeLaunchDescription(
            PythonLaunchDescriptionSource(os.path.join(launch_dir, "simulator.launch.py")),
            launch_arguments=forwarded.items(),
            condition=IfCondition(LaunchConfiguration("use_simulator")),
        ),
    ])
