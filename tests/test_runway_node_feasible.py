"""The runway_manager node with a MILP time limit too short to prove anything: it publishes the
best schedules found as FEASIBLE, with their bound and gap, and keeps planning."""

from __future__ import annotations

from pathlib import Path

import pytest
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from ros_helpers import Listener, NodeProcess

from atm_msgs.msg import RunwaySchedule

pytestmark = pytest.mark.node

SCENARIO = Path(__file__).parent / "data" / "runway_switch_scenario.yaml"
HISTORY = QoSProfile(
    depth=200, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL
)


def test_a_milp_time_out_is_published_as_feasible(tmp_path):
    listener = Listener("runway_feasible_listener")
    listener.subscribe(RunwaySchedule, "/runway/schedule", HISTORY)
    manager = NodeProcess(
        "atm_runway",
        "runway_manager",
        {
            "use_sim_time": True,
            "terminal_area": str(SCENARIO),
            "solver": "milp",
            "milp_time_limit": 0.01,
            "replan_period": 60.0,
            "planning_horizon": 3600.0,
        },
        tmp_path / "runway_manager.log",
    )
    simulator = None
    try:
        schedules = lambda: listener.received("/runway/schedule")  # noqa: E731
        listener.wait_for(lambda: len(schedules()) > 0, 60, "the first (waiting) schedule")
        simulator = NodeProcess(
            "atm_sim",
            "simulator",
            {
                "scenario": str(SCENARIO),
                "seed": 4,
                "physics_step": 1.0,
                "publish_rate": 1.0,
                "real_time_factor": 30.0,
                "stop_at_end": False,
            },
            tmp_path / "simulator.log",
        )
        planned = lambda: [  # noqa: E731
            s for s in schedules() if not s.stale and len(s.arrivals) > 0
        ]
        listener.wait_for(
            lambda: any(s.status == RunwaySchedule.FEASIBLE for s in planned()),
            120,
            "a FEASIBLE schedule",
        )
        feasible = [s for s in planned() if s.status == RunwaySchedule.FEASIBLE]
        first = feasible[0]
        assert "not proven optimal" in first.status_message
        assert first.optimality_gap > 0.0 and first.cost_bound < first.cost
        count = len(feasible)
        listener.wait_for(
            lambda: sum(s.status == RunwaySchedule.FEASIBLE for s in planned()) > count,
            120,
            "a later FEASIBLE schedule (the node keeps planning)",
        )
        assert manager.running(), manager.output()[-3000:]
    finally:
        if simulator is not None:
            simulator.stop()
        manager.stop()
        listener.close()
