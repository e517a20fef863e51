"""Unit test of the demo's run summary (atm_bringup.monitor.GraphSummary) on scripted messages.

Truths: two aircraft on crossing straight lines whose closest approach has a closed form,
a landing time against its nominal time, holds counted from HOLDING episodes.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from geometry_msgs.msg import Point

from atm_bringup.monitor import GraphSummary, summary_text
from atm_common.conversions import header, to_time
from atm_msgs.msg import (
    AircraftState,
    AircraftStateArray,
    ConflictAdvisory,
    ConflictAdvisoryArray,
    RunwaySchedule,
    ScheduledArrival,
    TrajectoryPlan,
)

pytestmark = pytest.mark.unit

SPEED = 83.3  # [m/s]


def states(t: float, extra: list[AircraftState] | None = None) -> AircraftStateArray:
    """A flies east along y = 0 from x = -20 km; B flies north along x = 3 km from y = -20 km (same
    level)."""
    a = AircraftState(
        callsign="A",
        position=Point(x=-20000.0 + SPEED * t, y=0.0, z=10000.0),
        flight_mode=AircraftState.CONTROL_SPEED,
    )
    b = AircraftState(
        callsign="B",
        position=Point(x=3000.0, y=-20000.0 + SPEED * t, z=10100.0),
        flight_mode=AircraftState.CONTROL_HEADING,
    )
    c = AircraftState(
        callsign="C",
        position=Point(x=3000.0, y=0.0, z=12000.0),
        flight_mode=AircraftState.CONTROL_SPEED,
    )
    return AircraftStateArray(
        header=header(72000.0 + t, "map"), aircraft=[a, b, c, *(extra or [])]
    )


def test_closest_approach_detection_and_resolution():
    summary = GraphSummary(separation=5000.0, vertical_separation=300.0, alert_threshold=0.05)
    times = np.arange(0.0, 480.0, 1.0)
    for t in times:
        summary.on_states(states(float(t)))
        if t == 60.0:
            summary.on_advisories(
                ConflictAdvisoryArray(
                    header=header(72060.0, "map"),
                    advisories=[
                        ConflictAdvisory(
                            ownship="B",
                            intruder="A",
                            status=ConflictAdvisory.OK,
                            collision_probability=0.4,
                        ),
                        ConflictAdvisory(
                            ownship="A",
                            intruder="C",
                            status=ConflictAdvisory.OK,
                            collision_probability=0.01,
                        ),
                    ],
                )
            )
    # Relative position (x_A - 3000, -y_B) = (-23000 + v t, 20000 - v t): closest at distance
    # |3000| / sqrt(2).
    expected = 3000.0 / math.sqrt(2.0)
    figures = summary.summary()
    assert figures["min_separation_km"] == pytest.approx(expected / 1000.0, abs=0.06)
    assert figures["min_separation_pair"] == "A/B"
    # it came within 5 km
    assert figures["conflicts_detected"] == 1 and figures["conflicts_resolved"] == 0
    assert figures["conflicts"]["A/B"]["peak_probability"] == pytest.approx(0.4)
    assert figures["pairs_below_separation"] == ["A/B"]
    assert "C" not in figures["min_separation_pair"], "C is 2 km above: never a pair"
    assert any("A/B" in line for line in summary_text(figures))


def test_conflicts_counted_from_alert_levels():
    """A resolution advisory is a detected conflict whatever its probability; a traffic advisory
    alone is not."""
    summary = GraphSummary(separation=9260.0, vertical_separation=300.0, alert_threshold=0.05)
    summary.on_states(states(0.0))
    summary.on_advisories(
        ConflictAdvisoryArray(
            header=header(72000.0, "map"),
            advisories=[
                # A vectored own ship: its route's probability is below the threshold, the node
                # still holds
                # the vector.
                ConflictAdvisory(
                    ownship="A",
                    intruder="B",
                    status=ConflictAdvisory.OK,
                    collision_probability=0.02,
                    alert_level=ConflictAdvisory.RESOLUTION_ADVISORY,
                ),
                ConflictAdvisory(
                    ownship="A",
                    intruder="C",
                    status=ConflictAdvisory.OK,
                    collision_probability=0.004,
                    alert_level=ConflictAdvisory.TRAFFIC_ADVISORY,
                ),
                ConflictAdvisory(
                    ownship="B",
                    intruder="C",
                    status=ConflictAdvisory.OUT_OF_TABLE_SPEEDS,
                    collision_probability=math.nan,
                    alert_level=ConflictAdvisory.CLEAR,
                ),
            ],
        )
    )
    figures = summary.summary()
    assert figures["conflicts_detected"] == 1 and list(figures["conflicts"]) == ["A/B"]
    assert figures["traffic_advisories_only"] == 1 and figures["separation_km"] == pytest.approx(
        9.26
    )
    assert "A/B 0.02" in summary.progress_line()
    assert any("9.26 km" in line for line in summary_text(figures))


def test_arrival_delay_holds_plans_and_runway():
    summary = GraphSummary()
    summary.on_schedule(
        RunwaySchedule(
            header=header(72000.0, "map"),
            current_configuration=["22L", "22R"],
            next_configuration=["31L", "31R"],
            switch_time=to_time(75600.0),
            switch_window_start=to_time(74000.0),
            switch_window_end=to_time(77000.0),
            arrivals=[ScheduledArrival(callsign="J1", nominal_landing_time=to_time(73000.0))],
        )
    )
    hold = AircraftState(callsign="J1", flight_mode=AircraftState.HOLDING, edge_to="v4")
    approach = AircraftState(callsign="J1", flight_mode=AircraftState.APPROACH, edge_to="r22l")
    landed = AircraftState(callsign="J1", flight_mode=AircraftState.LANDED, runway="22L")
    for t, aircraft in [
        (100, hold),
        (101, hold),
        (200, approach),
        (300, hold),
        (400, approach),
        (1180, landed),
        (1181, landed),
    ]:
        summary.on_states(
            AircraftStateArray(header=header(72000.0 + t, "map"), aircraft=[aircraft])
        )
    summary.on_plan(
        TrajectoryPlan(
            plan_id=1, status=TrajectoryPlan.OK, mode_sequence=[2, 1, 2], solve_time=2.5, cost=9.0
        )
    )
    summary.on_plan(
        TrajectoryPlan(
            plan_id=1, status=TrajectoryPlan.INFEASIBLE, stale=True, status_message="inside"
        )
    )
    summary.on_plan(
        TrajectoryPlan(
            plan_id=1, status=TrajectoryPlan.INFEASIBLE, stale=True, status_message="inside"
        )
    )
    summary.on_plan(
        TrajectoryPlan(
            plan_id=2, status=TrajectoryPlan.OK, mode_sequence=[2], solve_time=0.5, cost=8.0
        )
    )
    figures = summary.summary()
    assert figures["landed"] == 1
    assert figures["arrival_delay_s"] == {"J1": pytest.approx(73180.0 - 73000.0)}
    assert figures["holds"] == 2 and figures["aircraft_holding"] == 1
    assert (
        figures["plans"] == 2
        and figures["plan_modes"] == ["212", "2"]
        and figures["plan_failures_or_stale"] == 1
    )
    assert figures["runway_next"] == "31L/31R" and figures["runway_switch"] == "21:00:00"
    assert "31L/31R" in summary.progress_line()
    summary.on_schedule(
        RunwaySchedule(header=header(75700.0, "map"), current_configuration=["31L", "31R"])
    )
    figures = summary.summary()
    assert figures["runway_switches"] == ["21:01:40 31L/31R"] and figures["runway_next"] == ""
