"""Two graphs side by side on one machine, each under its own namespace.

Each graph is a simulator and a reach_avoid started with ``-r __ns:=/east`` (``/west``) and
``-r /clock:=clock``: every topic, service and the clock resolve inside the namespace, so
the two graphs share a DDS domain and /diagnostics and nothing else. The east graph flies
the six aircraft of the first copy of ``data/e2e_conflicts.yaml`` from 20:00; the west
graph flies the same geometry under other callsigns from 08:00. Checked: each reach_avoid
advises on its own graph's aircraft only and its vectors reach its own simulator only; the
two clocks run apart; nothing is published on the root namespace's topics; each node's
status on /diagnostics is named by its namespace.
"""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.qos import QoSProfile, ReliabilityPolicy
from ros_helpers import Listener, NodeProcess, latest_status, wait_for
from rosgraph_msgs.msg import Clock
from test_e2e_conflicts import PARAMETERS, PROBE

from atm_common.conversions import from_time as seconds
from atm_msgs.msg import AircraftCommand, AircraftStateArray, ConflictAdvisoryArray
from atm_reach.problems import build_table
from atm_reach.tables import save_table

pytestmark = pytest.mark.e2e

SOURCE = Path(__file__).parent / "data" / "e2e_conflicts.yaml"
RECORD = QoSProfile(depth=2000, reliability=ReliabilityPolicy.RELIABLE)
#: namespace -> (scenario start "HH:MM", callsign suffix replacing the source's "A")
GRAPHS = {"east": ("20:00", "E"), "west": ("08:00", "W")}
#: [s] wall time allowed for each graph to advise and vector (the encounters are 4 sim min away
#: at 10x real time: about 25 s; generous for a busy machine)
PATIENCE = 240.0


def scenario(tmp_path: Path, start: str, suffix: str) -> tuple[Path, set[str]]:
    """The first copy of the e2e conflict geometries, from ``start``, callsigns ending in
    ``suffix``; its path and callsigns."""
    document = yaml.safe_load(SOURCE.read_text())
    document["start_time"] = start
    aircraft = [a for a in document["en_route"] if a["callsign"].endswith("A")]
    for a in aircraft:
        a["callsign"] = a["callsign"][:-1] + suffix
    document["en_route"] = aircraft
    path = tmp_path / f"scenario_{suffix}.yaml"
    path.write_text(yaml.safe_dump(document))
    return path, {a["callsign"] for a in aircraft}


def test_two_graphs_in_two_namespaces_stay_apart(tmp_path):
    table = tmp_path / "probe-thesis.atmr"
    save_table(build_table("probe-thesis", PROBE.to_dict()), table)
    listener = Listener("namespaces_listener")
    topics = ["aircraft_states", "conflict_advisories", "aircraft_commands", "clock"]
    types = [AircraftStateArray, ConflictAdvisoryArray, AircraftCommand, Clock]
    for namespace in ["", *GRAPHS]:
        for message_type, topic in zip(types, topics):
            listener.subscribe(
                message_type, f"{'/' + namespace if namespace else ''}/{topic}", RECORD
            )
    listener.subscribe(DiagnosticArray, "/diagnostics", 100)
    processes: list[NodeProcess] = []
    callsigns: dict[str, set[str]] = {}
    try:
        for namespace, (start, suffix) in GRAPHS.items():
            path, callsigns[namespace] = scenario(tmp_path, start, suffix)
            arguments = ("-r", f"__ns:=/{namespace}", "-r", "/clock:=clock")
            processes.append(
                NodeProcess(
                    "atm_reach",
                    "reach_avoid",
                    {
                        **PARAMETERS,
                        "use_sim_time": True,
                        "conflict_table": str(table),
                        "auto_resolve": True,
                        "weather_rebuild": False,
                    },
                    tmp_path / f"reach_avoid_{namespace}.log",
                    arguments,
                )
            )
            processes.append(
                NodeProcess(
                    "atm_sim",
                    "simulator",
                    {
                        "scenario": str(path),
                        "seed": 1,
                        "physics_step": 1.0,
                        "publish_rate": 1.0,
                        "real_time_factor": 10.0,
                        "progress_period": 60.0,
                    },
                    tmp_path / f"simulator_{namespace}.log",
                    arguments,
                )
            )

        def vectored(namespace: str) -> set[str]:
            received = listener.received(f"/{namespace}/aircraft_commands")
            return {command.callsign for command in received}

        def statuses_named() -> bool:
            return all(
                latest_status(listener, f"atm_reach: {namespace}/reach_avoid").get("ready")
                == "true"
                for namespace in GRAPHS
            )

        wait_for(statuses_named, PATIENCE, "both reach_avoid statuses, ready, by namespace")

        def advised(namespace: str) -> set[str]:
            return {
                name
                for array in listener.received(f"/{namespace}/conflict_advisories")
                for advisory in array.advisories
                for name in (advisory.ownship, advisory.intruder)
            }

        wait_for(
            lambda: all(vectored(namespace) and advised(namespace) for namespace in GRAPHS),
            PATIENCE,
            "advice and a vector in each namespace",
        )
        for namespace in GRAPHS:
            assert advised(namespace) <= callsigns[namespace], (namespace, advised(namespace))
            assert vectored(namespace) <= callsigns[namespace]
            flown = {
                a.callsign
                for array in listener.received(f"/{namespace}/aircraft_states")
                for a in array.aircraft
            }
            assert flown == callsigns[namespace]
            status = f"atm_sim: {namespace}/simulator"
            wait_for(
                lambda status=status: (
                    int(latest_status(listener, status).get("commands_accepted", 0)) > 0
                ),
                PATIENCE,
                f"{namespace}'s simulator accepting its own graph's vectors",
            )
            # read after the wait: the status that counted the accepted vectors
            assert latest_status(listener, status).get("commands_rejected", "0") == "0"
        east = seconds(listener.received("/east/clock")[-1].clock)
        west = seconds(listener.received("/west/clock")[-1].clock)
        assert east > 20 * 3600.0 and 8 * 3600.0 < west < 9 * 3600.0
        for topic in topics:
            assert not listener.received(f"/{topic}"), f"/{topic} got messages"
    finally:
        for process in processes:
            process.stop()
        listener.close()
