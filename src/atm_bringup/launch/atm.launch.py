"""Launch the decision-support graph: ros2 launch atm_bringup atm.launch.py [scenario:=FILE] [seed:=N].

One launch file per node (simulator, reach_avoid, trajectory_planner, runway_manager),
each switched on or off by its ``use_*`` argument. The simulator owns /clock; every
other node runs with ``use_sim_time``. Parameters come from one file keyed by node
name (``params_file``); ``scenario`` and ``seed`` override that file for the simulator
and the runway manager alike, so that both always know the same flight plans.
``use_rviz:=true`` opens RViz with the graph's markers and planned path (config/atm.rviz),
seen from above: RViz puts its orthographic camera 500 m above its target frame, so the
view targets a frame ``map_overhead`` placed OVERHEAD_HEIGHT above ``map`` (a static
transform), above every flight level.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, IncludeLaunchDescription
from launch.conditions import IfCondition
from launch.launch_description_sources import PythonLaunchDescriptionSource
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue

#: Height of the RViz camera's target frame above map [m] (above FL450, 13.7 km).
OVERHEAD_HEIGHT = 20000.0

#: Included launch file -> the argument that switches it on.
NODES = {
    "simulator.launch.py": "use_simulator",
    "reach_avoid.launch.py": "use_reach_avoid",
    "trajectory_planner.launch.py": "use_trajectory_planner",
    "runway_manager.launch.py": "use_runway_manager",
}


def generate_launch_description() -> LaunchDescription:
    bringup = get_package_share_directory("atm_bringup")
    launch_dir = os.path.join(bringup, "launch")
    forwarded = {name: LaunchConfiguration(name)
                 for name in ("scenario", "seed", "params_file", "use_sim_time", "log_level")}
    arguments = [
        DeclareLaunchArgument("scenario", default_value="",
                              description="Scenario YAML file; empty = the embedded default"),
        DeclareLaunchArgument("seed", default_value="0", description="Random seed of the scenario and the simulation"),
        DeclareLaunchArgument("params_file", default_value=os.path.join(bringup, "config", "atm_params.yaml"),
                              description="Parameters of every node, keyed by node name"),
        DeclareLaunchArgument("use_sim_time", default_value="true",
                              description="Run the decision-support nodes on the simulator's /clock"),
        DeclareLaunchArgument("log_level", default_value="info", description="Logging level"),
        DeclareLaunchArgument("use_simulator", default_value="true", description="Start the simulator"),
        DeclareLaunchArgument("use_reach_avoid", default_value="true", description="Start the reach-avoid node"),
        DeclareLaunchArgument("use_trajectory_planner", default_value="true",
                              description="Start the trajectory planner"),
        DeclareLaunchArgument("use_runway_manager", default_value="true", description="Start the runway manager"),
        DeclareLaunchArgument("use_rviz", default_value="false", description="Start RViz"),
        DeclareLaunchArgument("rviz_config", default_value=os.path.join(bringup, "config", "atm.rviz"),
                              description="RViz configuration file"),
    ]
    includes = [
        IncludeLaunchDescription(
            PythonLaunchDescriptionSource(os.path.join(launch_dir, launch_file)),
            launch_arguments=forwarded.items(),
            condition=IfCondition(LaunchConfiguration(switch)),
        )
        for launch_file, switch in NODES.items()
    ]
    overhead = Node(
        package="tf2_ros",
        executable="static_transform_publisher",
        name="map_overhead_publisher",
        arguments=["--z", str(OVERHEAD_HEIGHT), "--frame-id", "map", "--child-frame-id", "map_overhead"],
        condition=IfCondition(LaunchConfiguration("use_rviz")),
    )
    rviz = Node(
        package="rviz2",
        executable="rviz2",
        name="rviz2",
        output="screen",
        arguments=["-d", LaunchConfiguration("rviz_config")],
        parameters=[{"use_sim_time": ParameterValue(LaunchConfiguration("use_sim_time"), value_type=bool)}],
        condition=IfCondition(LaunchConfiguration("use_rviz")),
    )
    return LaunchDescription([*arguments, *includes, overhead, rviz])
