"""Launch the decision-support graph: ros2 launch atm_bringup atm.launch.py [scenario:=FILE]
[seed:=N].

One launch file per node (simulator, reach_avoid, trajectory_planner, runway_manager),
each switched on or off by its ``use_*`` argument. The simulator owns /clock; every
other node runs with ``use_sim_time``. Parameters come from one file keyed by node
name (``params_file``); ``scenario`` and ``seed`` override that file for the simulator
and the runway manager alike, so that both always know the same flight plans.

The graph behaves as the demo does:

* the decision nodes start first and the simulator once each has said on /diagnostics
  that it is ready (``wait_for_nodes``, at most ``ready_timeout`` wall seconds; a first
  run builds the conflict probe), so that no sim time passes unserved;
* when the simulator exits at the end of its scenario, the whole graph shuts down;
* a node that exits with an error (a bad parameter, scenario or table at start, or a
  crash later) shuts the graph down and ``ros2 launch`` exits non-zero, naming it.
``use_rviz:=true`` opens RViz with the graph's markers and planned path (config/atm.rviz),
seen from above: RViz puts its orthographic camera 500 m above its target frame, so the
view targets a frame ``map_overhead`` placed OVERHEAD_HEIGHT above ``map`` (a static
transform), above every flight level.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import (
    DeclareLaunchArgument,
    EmitEvent,
    IncludeLaunchDescription,
    OpaqueFunction,
    RegisterEventHandler,
)
from launch.conditions import IfCondition
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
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
#: Decision nodes the simulator waits for: launch file -> node name.
DECISION_NODES = {
    "reach_avoid.launch.py": "reach_avoid",
    "trajectory_planner.launch.py": "trajectory_planner",
    "runway_manager.launch.py": "runway_manager",
}


def _process_name(event) -> str:
    """The node name of an exited process ('simulator'), else its process name."""
    name = getattr(event.action, "node_name", None) or event.action.name
    return str(name).rsplit("/", 1)[-1]


def _on_process_exit(event, context):
    """A node that fails shuts the graph down with an error; the simulator ending its scenario
    shuts it down."""
    if context.is_shutdown:
        return None
    name = _process_name(event)
    if event.returncode != 0 and name != "wait_for_nodes":
        raise RuntimeError(f"{name} exited with code {event.returncode}: the graph is shut down")
    if name == "simulator":
        return [EmitEvent(event=Shutdown(reason="the simulator finished its scenario"))]
    return None


def _simulator_when_ready(context, simulator: IncludeLaunchDescription):
    """The simulator, started once every decision node launched is ready (or at once when none
    is)."""
    if not IfCondition(LaunchConfiguration("use_simulator")).evaluate(context):
        return []
    names = [
        name
        for launch_file, name in DECISION_NODES.items()
        if IfCondition(LaunchConfiguration(NODES[launch_file])).evaluate(context)
    ]
    if not names:
        return [simulator]
    timeout = context.perform_substitution(LaunchConfiguration("ready_timeout"))
    waiter = Node(
        package="atm_bringup",
        executable="wait_for_nodes",
        name="wait_for_nodes",
        output="screen",
        arguments=[*names, "--timeout", timeout],
    )

    def after_wait(event, wait_context):
        if wait_context.is_shutdown:
            return None  # stopped by the shutdown of the graph, whatever its exit code
        if event.returncode != 0:
            raise RuntimeError(
                f"{', '.join(names)} did not all get ready within {timeout} s "
                f"(wait_for_nodes exit code {event.returncode}): the simulator is not started"
            )
        return [simulator]

    return [RegisterEventHandler(OnProcessExit(target_action=waiter, on_exit=after_wait)), waiter]


def generate_launch_description() -> LaunchDescription:
    bringup = get_package_share_directory("atm_bringup")
    launch_dir = os.path.join(bringup, "launch")
    forwarded = {
        name: LaunchConfiguration(name)
        for name in ("scenario", "seed", "params_file", "use_sim_time", "log_level")
    }
    arguments = [
        DeclareLaunchArgument(
            "scenario",
            default_value="",
            description="Scenario YAML file; empty = the embedded default",
        ),
        DeclareLaunchArgument(
            "seed", default_value="0", description="Random seed of the scenario and the simulation"
        ),
        DeclareLaunchArgument(
            "params_file",
            default_value=os.path.join(bringup, "config", "atm_params.yaml"),
            description="Parameters of every node, keyed by node name",
        ),
        DeclareLaunchArgument(
            "use_sim_time",
            default_value="true",
            description="Run the decision-support nodes on the simulator's /clock",
        ),
        DeclareLaunchArgument("log_level", default_value="info", description="Logging level"),
        DeclareLaunchArgument(
            "use_simulator", default_value="true", description="Start the simulator"
        ),
        DeclareLaunchArgument(
            "use_reach_avoid", default_value="true", description="Start the reach-avoid node"
        ),
        DeclareLaunchArgument(
            "use_trajectory_planner",
            default_value="true",
            description="Start the trajectory planner",
        ),
        DeclareLaunchArgument(
            "use_runway_manager", default_value="true", description="Start the runway manager"
        ),
        DeclareLaunchArgument(
            "ready_timeout",
            default_value="300",
            description="Wall seconds the decision nodes may take to get ready before the "
            "simulator "
            "starts (a first run builds the conflict probe)",
        ),
        DeclareLaunchArgument("use_rviz", default_value="false", description="Start RViz"),
        DeclareLaunchArgument(
            "rviz_config",
            default_value=os.path.join(bringup, "config", "atm.rviz"),
            description="RViz configuration file",
        ),
    ]
    includes = {
        launch_file: IncludeLaunchDescription(
            PythonLaunchDescriptionSource(os.path.join(launch_dir, launch_file)),
            launch_arguments=forwarded.items(),
            condition=IfCondition(LaunchConfiguration(switch)),
        )
        for launch_file, switch in NODES.items()
    }
    simulator = includes.pop("simulator.launch.py")
    lifecycle = [
        RegisterEventHandler(OnProcessExit(on_exit=_on_process_exit)),
        OpaqueFunction(function=_simulator_when_ready, args=[simulator]),
    ]
    overhead = Node(
        package="tf2_ros",
        executable="static_transform_publisher",
        name="map_overhead_publisher",
        arguments=[
            "--z",
            str(OVERHEAD_HEIGHT),
            "--frame-id",
            "map",
            "--child-frame-id",
            "map_overhead",
        ],
        condition=IfCondition(LaunchConfiguration("use_rviz")),
    )
    rviz = Node(
        package="rviz2",
        executable="rviz2",
        name="rviz2",
        output="screen",
        arguments=["-d", LaunchConfiguration("rviz_config")],
        parameters=[
            {"use_sim_time": ParameterValue(LaunchConfiguration("use_sim_time"), value_type=bool)}
        ],
        condition=IfCondition(LaunchConfiguration("use_rviz")),
    )
    return LaunchDescription([*arguments, *lifecycle, *includes.values(), overhead, rviz])
