"""atm_bringup's launch files and parameters file, checked without the ROS command line.

* The launch files are read as Python source (``launch`` is not installed here): each
  declares the arguments the graph needs and starts the node its name says, under the
  name that keys the node's section of ``atm_params.yaml``; ``atm.launch.py`` includes
  one launch file per node, each behind its ``use_*`` switch.
* ``atm_params.yaml`` is what the nodes really get: each node is started with
  ``--params-file`` and asked over its parameter services for what it holds. Every key
  of its section must be a parameter the node declared (a misspelt key would otherwise be
  ignored without a word) with the file's value.
* Where ``launch`` is importable (a ROS 2 installation), ``generate_launch_description()``
  is also run and its declared arguments compared.
"""

from __future__ import annotations

import ast
import importlib.util
import os
import signal
import subprocess
from pathlib import Path

import pytest
import yaml
from ament_index_python.packages import get_package_share_directory
from rcl_interfaces.msg import ParameterType
from rcl_interfaces.srv import GetParameters, ListParameters
from ros_helpers import Listener, call_service, executable

from atm_common.scenario import default_scenario_path

pytestmark = pytest.mark.e2e

SHARE = Path(get_package_share_directory("atm_bringup"))
LAUNCH = SHARE / "launch"
PARAMS = SHARE / "config" / "atm_params.yaml"
COMMON = {"params_file", "log_level"}
#: launch file -> (package, executable, node name, arguments it must declare besides COMMON)
NODES = {
    "simulator.launch.py": ("atm_sim", "simulator", "simulator", {"scenario", "seed"}),
    "reach_avoid.launch.py": ("atm_reach", "reach_avoid", "reach_avoid", {"use_sim_time"}),
    "trajectory_planner.launch.py": (
        "atm_trajectory",
        "trajectory_planner",
        "trajectory_planner",
        {"use_sim_time"},
    ),
    "runway_manager.launch.py": (
        "atm_runway",
        "runway_manager",
        "runway_manager",
        {"scenario", "use_sim_time"},
    ),
}
GRAPH_ARGUMENTS = {
    "scenario",
    "seed",
    "params_file",
    "use_sim_time",
    "log_level",
    "use_simulator",
    "use_reach_avoid",
    "use_trajectory_planner",
    "use_runway_manager",
}


def calls(tree: ast.AST, name: str) -> list[ast.Call]:
    return [
        n
        for n in ast.walk(tree)
        if isinstance(n, ast.Call) and getattr(n.func, "id", getattr(n.func, "attr", None)) == name
    ]


def keyword(call: ast.Call, name: str):
    value = next((k.value for k in call.keywords if k.arg == name), None)
    return ast.literal_eval(value) if value is not None else None


def declared(tree: ast.AST) -> set[str]:
    return {ast.literal_eval(c.args[0]) for c in calls(tree, "DeclareLaunchArgument")}


def parse(name: str) -> ast.Module:
    tree = ast.parse((LAUNCH / name).read_text(), filename=name)
    assert any(
        isinstance(n, ast.FunctionDef) and n.name == "generate_launch_description"
        for n in tree.body
    )
    return tree


@pytest.mark.parametrize("launch_file", sorted(NODES))
def test_node_launch_file_starts_its_node_with_the_graph_arguments(launch_file):
    package, name, node_name, arguments = NODES[launch_file]
    tree = parse(launch_file)
    assert COMMON | arguments <= declared(tree), f"{launch_file} declares {sorted(declared(tree))}"
    (node,) = calls(tree, "Node")
    assert (keyword(node, "package"), keyword(node, "executable"), keyword(node, "name")) == (
        package,
        name,
        node_name,
    )
    assert node_name in yaml.safe_load(PARAMS.read_text()), (
        f"no '{node_name}' section in atm_params.yaml"
    )
    source = ast.get_source_segment((LAUNCH / launch_file).read_text(), node)
    if node_name == "simulator":
        assert '"use_sim_time": False' in source, (
            "the simulator owns /clock: it must not run on sim time"
        )
    else:
        assert '"use_sim_time": ParameterValue(use_sim_time' in source, (
            f"{node_name} must follow use_sim_time"
        )


def test_graph_launch_file_includes_every_node_behind_its_switch():
    tree = parse("atm.launch.py")
    assert GRAPH_ARGUMENTS <= declared(tree), f"atm.launch.py declares {sorted(declared(tree))}"
    included = ast.literal_eval(
        next(
            n.value
            for n in tree.body
            if isinstance(n, ast.Assign) and [getattr(t, "id", "") for t in n.targets] == ["NODES"]
        )
    )
    assert included == {
        "simulator.launch.py": "use_simulator",
        "reach_avoid.launch.py": "use_reach_avoid",
        "trajectory_planner.launch.py": "use_trajectory_planner",
        "runway_manager.launch.py": "use_runway_manager",
    }
    assert all((LAUNCH / name).exists() for name in included)
    assert (SHARE / "config" / "atm.rviz").exists()


def test_rviz_config_shows_the_graph_topics_in_the_nodes_frame():
    config = yaml.safe_load((SHARE / "config" / "atm.rviz").read_text())
    manager = config["Visualization Manager"]
    topics = {d["Class"].split("/")[-1]: set() for d in manager["Displays"]}
    for display in manager["Displays"]:
        if "Topic" in display:
            topics[display["Class"].split("/")[-1]].add(display["Topic"]["Value"])
    assert topics["MarkerArray"] == {
        "/sim/markers",
        "/reach/markers",
        "/runway/markers",
        "/trajectory/markers",
    }
    assert topics["Path"] == {"/trajectory/path"}
    # The simulator and runway_manager stamp the scenario's frame_id, reach_avoid its frame_id
    # parameter.
    scenario_frame = yaml.safe_load(default_scenario_path().read_text())["frame_id"]
    params = yaml.safe_load(PARAMS.read_text())
    assert (
        manager["Global Options"]["Fixed Frame"]
        == scenario_frame
        == params["reach_avoid"]["ros__parameters"]["frame_id"]
    )
    view = manager["Views"]["Current"]
    assert view["Class"] == "rviz_default_plugins/TopDownOrtho"
    # Scale is pixels per metre: a 1500 px wide window must show a few hundred km.
    assert 200e3 < 1500 / float(view["Scale"]) < 2000e3


def parameter_value(value):
    """rcl_interfaces/ParameterValue -> Python value (None when not set)."""
    kinds = {
        ParameterType.PARAMETER_BOOL: "bool_value",
        ParameterType.PARAMETER_INTEGER: "integer_value",
        ParameterType.PARAMETER_DOUBLE: "double_value",
        ParameterType.PARAMETER_STRING: "string_value",
        ParameterType.PARAMETER_INTEGER_ARRAY: "integer_array_value",
        ParameterType.PARAMETER_DOUBLE_ARRAY: "double_array_value",
    }
    return (
        list(getattr(value, kinds[value.type]))
        if "array" in kinds.get(value.type, "")
        else getattr(value, kinds[value.type])
        if value.type in kinds
        else None
    )


def test_parameters_file_reaches_every_node(small_probe_table, tmp_path):
    """Each node started with --params-file holds every key of its section, with the file's
    value."""
    sections = yaml.safe_load(PARAMS.read_text())
    # not the user's table cache
    overrides = {"reach_avoid": {"conflict_table": str(small_probe_table)}}
    started = {}
    for name, package in (
        ("simulator", "atm_sim"),
        ("reach_avoid", "atm_reach"),
        ("runway_manager", "atm_runway"),
        ("trajectory_planner", "atm_trajectory"),
    ):
        try:
            path = executable(package, name)
        except (FileNotFoundError, KeyError, LookupError):
            continue
        command = [str(path), "--ros-args", "--params-file", str(PARAMS)]
        for key, value in overrides.get(name, {}).items():
            command += ["-p", f"{key}:={value}"]
        log = open(tmp_path / f"{name}.log", "w")
        started[name] = (
            subprocess.Popen(
                command, stdout=log, stderr=subprocess.STDOUT, start_new_session=True
            ),
            log,
        )
    assert {"simulator", "reach_avoid", "runway_manager"} <= set(started)
    listener = Listener("bringup_params_listener")
    try:
        for name in started:
            expected = dict(sections[name]["ros__parameters"], **overrides.get(name, {}))
            lister = listener.node.create_client(ListParameters, f"/{name}/list_parameters")
            getter = listener.node.create_client(GetParameters, f"/{name}/get_parameters")
            assert lister.wait_for_service(timeout_sec=60.0), (
                f"{name} did not come up:\n{(tmp_path / f'{name}.log').read_text()[-2000:]}"
            )
            names = set(call_service(lister, ListParameters.Request()).result.names)
            assert set(expected) <= names, (
                f"{name}: keys it does not declare: {sorted(set(expected) - names)}"
            )
            values = call_service(getter, GetParameters.Request(names=list(expected))).values
            for key, value in zip(expected, values):
                held, wanted = parameter_value(value), expected[key]
                if isinstance(wanted, float) or (
                    isinstance(wanted, list) and wanted and isinstance(wanted[0], float)
                ):
                    assert held == pytest.approx(wanted), (
                        f"{name}.{key}: holds {held}, file says {wanted}"
                    )
                else:
                    assert held == wanted, f"{name}.{key}: holds {held!r}, file says {wanted!r}"
    finally:
        listener.close()
        codes = {}
        for name, (process, log) in started.items():
            if process.poll() is None:
                os.killpg(process.pid, signal.SIGINT)
            try:
                codes[name] = process.wait(timeout=15)
            except subprocess.TimeoutExpired:
                os.killpg(process.pid, signal.SIGKILL)
                codes[name] = process.wait()
            log.close()
    assert all(code == 0 for code in codes.values()), codes


@pytest.mark.skipif(
    importlib.util.find_spec("launch") is None, reason="launch is not installed (no ROS 2 install)"
)
def test_generate_launch_description_declares_the_arguments():
    """With the real launch package: the descriptions build and declare what the AST says."""
    for launch_file in ["atm.launch.py", *NODES]:
        spec = importlib.util.spec_from_file_location(
            launch_file.replace(".", "_"), LAUNCH / launch_file
        )
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        description = module.generate_launch_description()
        names = {argument.name for argument in description.get_launch_arguments()}
        assert declared(parse(launch_file)) <= names, launch_file
