"""Pictures from a bag: written here with rosbags from messages of known geometry, rendered,
checked against what the drawing functions say they drew, the recording and the run summary.

The bag holds a right-angle crossing whose aircraft meet at t = 150 s (so the pair's
conflict-probe coordinates are known in closed form: closing speed c = v sqrt 2, miss
distance w = 0, distance to go u = c (150 s - t)), a second conflict by probability alone
and an advised pair below the alert threshold; two forecasts and two plans, the first found
clear of the second forecast later, the second passing a round cell at a known distance; and
the runway manager's re-solves on ``data/runway_switch_scenario.yaml`` (seed 4), each with
the candidate switch times it weighed and their costs (the static Stage 2 of the same
traffic), whose file states the answer: the switch at 10:19 is the cheapest of its +-5 min
window.
"""

from __future__ import annotations

import functools
import logging
import math
import subprocess
from pathlib import Path

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point, Vector3
from ros_helpers import executable
from rosbags.interfaces import Nodetype
from rosbags.rosbag2 import StoragePlugin, Writer
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Header

from atm_bringup.monitor import GraphSummary
from atm_bringup.monitor import clock as summary_clock
from atm_bringup.pictures import Recording, Tracks, conflict_pairs, draw, ellipse_outline, render
from atm_bringup.pictures.conflicts import MAX_PAIRS, render_conflicts
from atm_bringup.recorder import MessageTypes
from atm_common.conversions import from_time as seconds
from atm_msgs.msg import (
    AircraftState,
    AircraftStateArray,
    ConflictAdvisory,
    ConflictAdvisoryArray,
    RunwaySchedule,
    ScheduledArrival,
    TrajectoryPlan,
    WeatherCell,
    WeatherForecast,
    WeatherSnapshot,
)

pytestmark = pytest.mark.unit

START = 10 * 3600.0  # 10:00 [s]
SPEED = 5000.0 / 60.0  # 5 km/min [m/s]
MEET = 150.0  # [s] after START the two aircraft are at the same place
SWITCH_SCENARIO = Path(__file__).parent / "data" / "runway_switch_scenario.yaml"
SWITCH_SEED = 4
BEST_SWITCH = 10 * 3600.0 + 19 * 60.0  # 10:19, as the scenario file states
ALL_TOPICS = (
    "/clock",
    "/aircraft_states",
    "/conflict_advisories",
    "/weather/forecast",
    "/weather/truth",
    "/trajectory/plan",
    "/runway/schedule",
)
CELL_RADIUS = 10_000.0  # [m] the round cell of forecast 2
PROTECTED_RADIUS = 8_000.0  # [m]
PASS_DISTANCE = 30_000.0  # [m] plan 2 passes the round cell's centre this far north
PASS_TIME = START + 120.0  # when it does
GOAL = (-220_000.0, 30_000.0)  # [m] plan 2's goal


def stamp(time: float) -> Time:
    return Time(sec=int(math.floor(time)), nanosec=int(round((time - math.floor(time)) * 1e9)))


def header(time: float) -> Header:
    return Header(stamp=stamp(time), frame_id="map")


def aircraft(callsign: str, x: float, y: float, heading: float) -> AircraftState:
    return AircraftState(
        callsign=callsign,
        position=Point(x=x, y=y, z=10_000.0),
        heading=heading,
        true_airspeed=SPEED,
        flight_mode=AircraftState.CONTROL_SPEED,
    )


def crossing(t: float) -> list[AircraftState]:
    """OWN1 flies east, INT1 north, both reach (-387.5 km, 0) at MEET; FAR1 and FAR2 fly west
    side by side 3 km apart, 200 km away."""
    return [
        aircraft("OWN1", -400_000.0 + SPEED * t, 0.0, 0.0),
        aircraft("INT1", -400_000.0 + SPEED * MEET, SPEED * (t - MEET), math.pi / 2),
        aircraft("FAR1", -400_000.0 - SPEED * t, 200_000.0, math.pi),
        aircraft("FAR2", -400_000.0 - SPEED * t, 203_000.0, math.pi),
    ]


def cell(center_y: float) -> WeatherCell:
    semi_axes = (20_000.0, 8_000.0)
    return WeatherCell(
        id=1,
        center=Point(x=-300_000.0, y=center_y, z=11_000.0),
        shape_matrix=[1 / semi_axes[0] ** 2, 0.0, 0.0, 1 / semi_axes[1] ** 2],
        center_drift=Vector3(x=0.0, y=7.7, z=0.0),
        center_diffusion=[1.0, 0.0, 0.0, 1.0],
        rotation_bound=0.5,
        protected_radius=8_000.0,
    )


def switch_sweep():
    """The static Stage 2 on the scenario over its +-5 min window: the costs the runway manager
    weighs."""
    from atm_common.scenario import load_scenario
    from atm_runway import (
        ArrivalControlSettings,
        Stage2Settings,
        WindLimits,
        plan_from_wind_model,
        sweep_switch_times,
    )

    scenario = load_scenario(SWITCH_SCENARIO, seed=SWITCH_SEED)
    arrivals = scenario.arrivals
    plan = plan_from_wind_model(
        scenario.wind,
        arrivals.airport,
        ("27L", "27R"),
        (("36L", "36R"),),
        START,
        START + 3600.0,
        WindLimits(forecast_interval=300.0),
    )
    sweep = sweep_switch_times(
        arrivals.graph,
        arrivals.aircraft,
        plan.initial,
        plan.next,
        plan.switch_times,
        Stage2Settings(control=ArrivalControlSettings(holding_time=arrivals.holding_time)),
        keep_results=True,
    )
    return plan, sweep


def schedule_message(
    plan, sweep, now: float, schedule_id: int, candidates: list[int]
) -> RunwaySchedule:
    """A re-solve at ``now`` that weighed the sweep's switch times ``candidates`` (indices) and
    chose the cheapest."""
    chosen = min(candidates, key=lambda k: sweep.costs[k])
    best = sweep.results[chosen]
    return RunwaySchedule(
        header=header(now),
        schedule_id=schedule_id,
        status=RunwaySchedule.OK,
        current_configuration=list(plan.initial),
        next_configuration=list(plan.next),
        switch_time=stamp(best.switch_time),
        switch_window_start=stamp(plan.switch_window[0]),
        switch_window_end=stamp(plan.switch_window[1]),
        arrivals=[
            ScheduledArrival(
                callsign=p.callsign,
                wake_category=int(p.wake_category),
                runway=p.runway,
                route=list(p.route),
                holds=[int(h) for h in p.holds],
                edge_speeds=[float(v) for v in p.edge_speeds],
                landing_time=stamp(p.landing_time),
                nominal_landing_time=stamp(p.nominal_landing_time),
                delay=float(p.delay),
            )
            for p in best.plans
        ],
        total_delay=float(np.sum(best.delays)),
        total_holds=int(best.total_holds),
        cost=float(best.cost),
        cost_bound=float(best.cost),
        candidate_switch_times=[stamp(sweep.switch_times[k]) for k in candidates],
        candidate_costs=[float(sweep.costs[k]) for k in candidates],
    )


@functools.lru_cache(maxsize=1)
def schedules() -> tuple[RunwaySchedule, ...]:
    """Re-solves at 10:00 (the whole window), 10:20:30 (the grid times not past) and 10:20:45
    (the switch committed: one candidate), and a stale one after them."""
    plan, sweep = switch_sweep()
    times = list(sweep.switch_times)
    late = [k for k, t in enumerate(times) if t >= START + 21 * 60.0]
    committed = schedule_message(plan, sweep, START + 20 * 60.0 + 45.0, 5, late)
    committed.candidate_switch_times, committed.candidate_costs = (
        [committed.switch_time],
        [committed.cost],
    )
    stale = schedule_message(plan, sweep, START + 20 * 60.0 + 50.0, 5, late)
    stale.stale, stale.status = True, RunwaySchedule.INVALID_INPUT
    return (
        schedule_message(plan, sweep, START, 3, list(range(len(times)))),
        schedule_message(plan, sweep, START + 20 * 60.0 + 30.0, 4, late),
        committed,
        stale,
    )


def round_cell(x: float, y: float) -> WeatherCell:
    return WeatherCell(
        id=2,
        center=Point(x=x, y=y, z=11_000.0),
        shape_matrix=[1 / CELL_RADIUS**2, 0.0, 0.0, 1 / CELL_RADIUS**2],
        center_diffusion=[1.0, 0.0, 0.0, 1.0],
        protected_radius=PROTECTED_RADIUS,
    )


def messages(topics) -> list[tuple[str, float, object]]:
    """(topic, bag time [s], message) of the test recording, for the topics asked for."""
    out = []
    for k in range(61):
        t = 5.0 * k
        out.append(("/clock", START + t, Clock(clock=stamp(START + t))))
        out.append(
            (
                "/aircraft_states",
                START + t,
                AircraftStateArray(header=header(START + t), aircraft=crossing(t)),
            )
        )
        if k % 6 == 0:
            advisory = ConflictAdvisory(
                ownship="OWN1",
                intruder="INT1",
                status=ConflictAdvisory.OK,
                collision_probability=0.7 if k < 30 else 0.2,
                alert_level=ConflictAdvisory.RESOLUTION_ADVISORY
                if k >= 12
                else ConflictAdvisory.TRAFFIC_ADVISORY,
            )
            # A conflict by probability alone (above the alert threshold, no vector) and a pair
            # below it.
            side_by_side = ConflictAdvisory(
                ownship="FAR2",
                intruder="FAR1",
                status=ConflictAdvisory.OK,
                collision_probability=0.3,
                alert_level=ConflictAdvisory.TRAFFIC_ADVISORY,
            )
            faint = ConflictAdvisory(
                ownship="OWN1",
                intruder="FAR1",
                status=ConflictAdvisory.OK,
                collision_probability=0.01,
                alert_level=ConflictAdvisory.TRAFFIC_ADVISORY,
            )
            out.append(
                (
                    "/conflict_advisories",
                    START + t,
                    ConflictAdvisoryArray(
                        header=header(START + t), advisories=[advisory, side_by_side, faint]
                    ),
                )
            )
    snapshots = [
        WeatherSnapshot(valid_time=stamp(START + 300.0 * k), cells=[cell(7.7 * 300.0 * k)])
        for k in range(3)
    ]
    out.append(
        (
            "/weather/forecast",
            START,
            WeatherForecast(header=header(START), forecast_id=1, step=300.0, snapshots=snapshots),
        )
    )
    for k in range(4):
        truth = WeatherSnapshot(valid_time=stamp(START + 100.0 * k), cells=[cell(770.0 * k)])
        out.append(
            (
                "/weather/truth",
                START + 100.0 * k,
                WeatherForecast(
                    header=header(START + 100.0 * k), forecast_id=1, snapshots=[truth]
                ),
            )
        )
    # Forecast 2, issued at 10:01, holds the round cell still at (-300, 0) km over its lead times.
    out.append(
        (
            "/weather/forecast",
            START + 60.0,
            WeatherForecast(
                header=header(START + 60.0),
                forecast_id=2,
                step=300.0,
                snapshots=[
                    WeatherSnapshot(
                        valid_time=stamp(START + 60.0 + 300.0 * k),
                        cells=[round_cell(-300_000.0, 0.0)],
                    )
                    for k in range(3)
                ],
            ),
        )
    )
    angle = np.linspace(0.0, math.pi, 40)
    route = [
        Point(x=-300_000.0 - 100_000.0 * math.cos(a), y=35_000.0 * math.sin(a), z=11_000.0)
        for a in angle
    ]
    first = TrajectoryPlan(
        header=header(START),
        callsign="OWN1",
        plan_id=1,
        forecast_id=1,
        mode_sequence=[2, 1, 2],
        final_time=100.0,
        sample_times=list(np.linspace(0.0, 100.0, 40)),
        positions=route,
        cost=203.8,
        goal=Point(x=-200_000.0, y=0.0, z=math.nan),
    )
    out.append(("/trajectory/plan", START + 1.0, first))
    # Found clear of forecast 2: published again with its id.
    out.append(
        (
            "/trajectory/plan",
            START + 61.0,
            TrajectoryPlan(
                **{name: getattr(first, name) for name in first.get_fields_and_field_types()}
                | {"forecast_id": 2}
            ),
        )
    )
    # Plan 2, made from forecast 2 at 10:01: a straight line 30 km north of the cell, over it at
    # PASS_TIME.
    sample_times = np.linspace(0.0, 120.0, 121)
    line = [
        Point(x=-300_000.0 + SPEED * (START + 60.0 + t - PASS_TIME), y=PASS_DISTANCE, z=11_000.0)
        for t in sample_times
    ]
    out.append(
        (
            "/trajectory/plan",
            START + 62.0,
            TrajectoryPlan(
                header=header(START + 60.0),
                callsign="OWN1",
                plan_id=2,
                forecast_id=2,
                mode_sequence=[1],
                final_time=120.0,
                sample_times=list(sample_times),
                positions=line,
                cost=120.0,
                goal=Point(x=GOAL[0], y=GOAL[1], z=math.nan),
            ),
        )
    )
    for schedule in schedules():
        out.append(("/runway/schedule", seconds(schedule.header.stamp) + 1.0, schedule))
    return sorted([m for m in out if m[0] in topics], key=lambda m: m[1])


def to_rosbags(message, msgtype: str, typestore):
    """An rclpy message as the rosbags message of the same type.

    rclpy's ``serialize_message`` sizes its buffer by an estimate (up to 8 bytes past
    the data for some types), which rosbags rightly refuses; what arrives over DDS is
    exact, and so is rosbags' own serializer.
    """

    def convert(value, kind, detail):
        if kind == Nodetype.BASE:
            return value
        if kind == Nodetype.NAME:
            return to_rosbags(value, detail, typestore)
        inner_kind, inner_detail = detail[0]
        if inner_kind == Nodetype.NAME:
            return [to_rosbags(v, inner_detail, typestore) for v in value]
        if inner_detail[0] == "string":
            return list(value)
        return np.array(
            list(value), dtype=np.bool_ if inner_detail[0] == "bool" else inner_detail[0]
        )

    fields = typestore.fielddefs[msgtype][1]
    return typestore.types[msgtype](
        **{name: convert(getattr(message, name), *node) for name, node in fields}
    )


def write_bag(
    path: Path, topics=ALL_TOPICS, recorded: list[tuple[str, float, object]] | None = None
) -> Path:
    """A rosbag2 MCAP bag of the chosen topics (of ``recorded``, default the module's
    recording), definitions from the installed interfaces."""
    types = MessageTypes()
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        connections = {}
        for topic, time, message in messages(topics) if recorded is None else recorded:
            name = type(message).__module__.split(".")[0] + "/msg/" + type(message).__name__
            if topic not in connections:
                msgdef, digest = types.definition(name)
                connections[topic] = writer.add_connection(
                    topic, name, msgdef=msgdef, rihs01=digest
                )
            data = types.typestore.serialize_cdr(to_rosbags(message, name, types.typestore), name)
            writer.write(connections[topic], int(round(time * 1e9)), data)
    return path


@pytest.fixture(scope="module")
def bag(tmp_path_factory) -> Path:
    return write_bag(tmp_path_factory.mktemp("pictures") / "bag")


@pytest.fixture(scope="module")
def table(small_probe_table) -> Path:
    """The reduced conflict-probe table of the session (5 nmi, 5 min)."""
    return small_probe_table


@pytest.fixture(scope="module")
def game_table(tmp_path_factory) -> Path:
    """A thesis game table (Model 1 on a coarse grid: builds in about a second), not a conflict
    probe."""
    from atm_reach import build_table, save_table

    path = tmp_path_factory.mktemp("table") / "conflict.atmr"
    save_table(build_table("conflict-small", {"shape": [34, 24, 24], "horizon_steps": 6}), path)
    return path


def check_png(path: Path) -> None:
    from matplotlib.image import imread

    image = imread(path)
    height, width = image.shape[:2]
    assert 500 <= width <= 2000 and 400 <= height <= 1600, f"{path.name}: {width} x {height}"
    assert float(np.std(image[..., :3])) > 0.05, f"{path.name} looks blank"


@pytest.mark.slow
def test_render_writes_the_three_pictures(bag, table, tmp_path, caplog):
    caplog.set_level(logging.INFO, logger="atm_bringup.pictures")
    written = render(bag, tmp_path / "out", conflict_table=table)
    assert (
        "wrote " + str(tmp_path / "out" / "trajectory.png") + " (2 plans, 1 flown paths)"
        in caplog.text
    )
    # The crossing's slice is at its closing speed, 5 km/min x sqrt 2 = 117.9 m/s = 229 kt.
    assert "(3 pairs, slices at c = 229, " in caplog.text
    assert [p.name for p in written] == ["conflicts.png", "trajectory.png", "runway.png"]
    assert "not decode" not in caplog.text
    for path in written:
        assert path.parent == tmp_path / "out"
        check_png(path)


@pytest.mark.slow
def test_conflict_pair_follows_the_crossing_geometry(bag):
    """INT1 from OWN1: c = v sqrt 2, w = 0, u = c (MEET - t); closest (distance 0) at MEET; the
    slice is taken at the first resolution advisory (t = 60 s), the peak probability is the highest
    advised.
    """
    recording = Recording(bag)
    try:
        pairs = conflict_pairs(recording, Tracks.from_recording(recording))
    finally:
        recording.close()
    # The conflicts first (a resolution advisory; a probability above the alert threshold), then
    # the rest.
    assert [(p.own, p.intruder, p.conflict) for p in pairs] == [
        ("OWN1", "INT1", True),
        ("FAR2", "FAR1", True),
        ("OWN1", "FAR1", False),
    ]
    pair = pairs[0]
    t = 5.0 * np.arange(61)
    closing = SPEED * math.sqrt(2.0)
    np.testing.assert_allclose(pair.times, START + t)
    np.testing.assert_allclose(pair.probe[:, 2], closing, rtol=1e-12)
    np.testing.assert_allclose(pair.probe[:, 1], 0.0, atol=1e-6)
    np.testing.assert_allclose(pair.probe[:, 0], closing * (MEET - t), atol=1e-6)
    np.testing.assert_allclose(pair.distance, closing * np.abs(MEET - t), atol=1e-6)
    assert pair.closest == 30 and pair.miss_distance == pytest.approx(0.0, abs=1e-6)
    assert pair.reference == 12 and pair.reference_time == START + 60.0
    assert pair.closing_speed == pytest.approx(closing)
    assert pair.probability == pytest.approx(0.7)


def test_pairs_come_from_the_distances_without_advisories(tmp_path):
    """No /conflict_advisories: the pair is found from the states, and FAR1 (200 km away) is not in
    one."""
    recording = Recording(write_bag(tmp_path / "bag", ("/aircraft_states",)))
    try:
        pairs = conflict_pairs(recording, Tracks.from_recording(recording))
    finally:
        recording.close()
    assert [(p.own, p.intruder) for p in pairs] == [("INT1", "OWN1"), ("FAR1", "FAR2")]
    assert pairs[0].miss_distance == pytest.approx(0.0, abs=1e-6) and math.isnan(
        pairs[0].probability
    )
    assert pairs[1].miss_distance == pytest.approx(3000.0, abs=1e-6)
    # Seen from the other aircraft: the same u and c, the miss distance's sign flipped (here 0).
    np.testing.assert_allclose(
        pairs[0].probe[:, 0], SPEED * math.sqrt(2.0) * (MEET - 5.0 * np.arange(61)), atol=1e-6
    )
    np.testing.assert_allclose(pairs[0].probe[:, 1], 0.0, atol=1e-6)


@pytest.mark.slow
def test_runway_picture_draws_the_costs_of_the_resolve_that_chose_the_switch(bag, tmp_path):
    """J(t_s) is the schedule's own: the latest feasible re-solve that weighed more than one switch
    time; its choice (starred) is the cheapest it weighed; the schedule drawn and its marked
    switch are the latest feasible."""
    drawn = draw(bag, tmp_path / "runway", conflict_table=tmp_path / "none.atmr")["runway.png"]
    published = schedules()
    # the committed re-solve; the one at 10:20:30 before it
    latest, sweep = published[2], published[1]
    assert drawn.schedule_id == latest.schedule_id == 5 and not latest.stale
    assert drawn.switch_time == seconds(latest.switch_time)
    assert drawn.sweep_schedule_id == 4
    np.testing.assert_array_equal(
        drawn.candidate_times, [seconds(t) for t in sweep.candidate_switch_times]
    )
    np.testing.assert_array_equal(drawn.candidate_costs, sweep.candidate_costs)
    assert drawn.chosen_switch_time == seconds(sweep.switch_time)
    assert drawn.chosen_switch_time == drawn.candidate_times[np.argmin(drawn.candidate_costs)]
    assert drawn.candidate_times.min() >= START + 21 * 60.0, (
        "a re-solve weighs no switch time in its past"
    )
    # One point per feasible re-solve with a switch (the stale one left out), in order.
    np.testing.assert_array_equal(
        drawn.resolve_times, [seconds(s.header.stamp) for s in published[:3]]
    )
    np.testing.assert_array_equal(
        drawn.resolve_switch_times, [seconds(s.switch_time) for s in published[:3]]
    )
    # The first re-solve weighed the whole window: the scenario file's answer.
    assert seconds(published[0].switch_time) == BEST_SWITCH
    assert len(published[0].candidate_switch_times) == 11


@pytest.mark.slow
def test_trajectory_picture_names_each_plans_forecast_and_passes_the_cell(bag, tmp_path):
    drawn = draw(bag, tmp_path / "trajectory", conflict_table=tmp_path / "none.atmr")[
        "trajectory.png"
    ]
    # Plan 1 was made from forecast 1 and later found clear of forecast 2; plan 2 was made from
    # forecast 2.
    assert [(p.plan_id, p.forecast_id, p.checked_forecast_id) for p in drawn.plans] == [
        (1, 1, 2),
        (2, 2, 2),
    ]
    assert [p.forecast_issued for p in drawn.plans] == [START, START + 60.0]
    assert drawn.forecast_id == 2, (
        "the cells drawn are those of the forecast the latest plan was made from"
    )
    assert drawn.goal == GOAL
    # Plan 2 flies a straight line PASS_DISTANCE north of the still round cell: closest over it at
    # PASS_TIME,
    # PASS_DISTANCE - cell radius - protected radius from the protected ring.
    (ring,) = drawn.rings
    assert ring.cell_id == 2 and ring.time == pytest.approx(PASS_TIME, abs=1.0)
    np.testing.assert_allclose(ring.center, [-300_000.0, 0.0])
    assert ring.clearance == pytest.approx(
        PASS_DISTANCE - CELL_RADIUS - PROTECTED_RADIUS, abs=50.0
    )
    # The flown path is drawn over the time the plans cover, with FLOWN_MARGIN either side.
    from atm_bringup.pictures.trajectory import FLOWN_MARGIN

    assert drawn.flown == ("OWN1",)
    assert drawn.flown_span == (START - FLOWN_MARGIN, START + 180.0 + FLOWN_MARGIN)
    east_min, east_max, north_min, north_max = drawn.frame
    assert east_min <= GOAL[0] / 1000.0 <= east_max and north_min <= GOAL[1] / 1000.0 <= north_max


@pytest.mark.slow
def test_pictures_agree_with_the_run_summary(bag, tmp_path):
    """The run summary (what the demo writes to summary.json), built from the same messages:
    every conflict in it is drawn, and runway.png marks its switch time."""
    summary = GraphSummary(alert_threshold=0.15)
    recording = Recording(bag)
    try:
        events = sorted(
            [
                (t, topic, m)
                for topic in (
                    "/aircraft_states",
                    "/conflict_advisories",
                    "/trajectory/plan",
                    "/runway/schedule",
                )
                for t, m in recording.messages(topic)
            ],
            key=lambda e: e[0],
        )
    finally:
        recording.close()
    handlers = {
        "/aircraft_states": summary.on_states,
        "/conflict_advisories": summary.on_advisories,
        "/trajectory/plan": summary.on_plan,
        "/runway/schedule": summary.on_schedule,
    }
    for _, topic, message in events:
        handlers[topic](message)
    figures = summary.summary()
    assert set(figures["conflicts"]) == {"INT1/OWN1", "FAR1/FAR2"}
    drawn = draw(
        bag, tmp_path / "summary", conflict_table=tmp_path / "none.atmr", alert_threshold=0.15
    )
    conflicts = {pair.key for pair in drawn["conflicts.png"].pairs if pair.conflict}
    assert conflicts == set(figures["conflicts"])
    # The summary keeps the last schedule's switch (the stale one repeats the committed switch).
    assert figures["runway_switch"] == summary_clock(drawn["runway.png"].switch_time)
    assert figures["plans"] == len(drawn["trajectory.png"].plans)


@pytest.mark.slow
def test_every_conflict_is_drawn_beyond_the_panel_count(tmp_path, table):
    """Eight conflicts (more than MAX_PAIRS): all eight get a panel; a pair below the alert
    threshold does not."""
    pairs = 8
    assert pairs > MAX_PAIRS
    out = []
    for k in range(31):
        t = 10.0 * k
        crowd = []
        for lane in range(pairs):
            y = 60_000.0 * lane
            crowd += [
                aircraft(f"E{lane}", -400_000.0 + SPEED * t, y, 0.0),
                aircraft(
                    f"N{lane}", -400_000.0 + SPEED * MEET, y + SPEED * (t - MEET), math.pi / 2
                ),
            ]
        out.append(
            (
                "/aircraft_states",
                START + t,
                AircraftStateArray(header=header(START + t), aircraft=crowd),
            )
        )
        advisories = [
            ConflictAdvisory(
                ownship=f"E{lane}",
                intruder=f"N{lane}",
                status=ConflictAdvisory.OK,
                collision_probability=0.5 - 0.01 * lane,
            )
            for lane in range(pairs)
        ]
        advisories.append(
            ConflictAdvisory(
                ownship="E0", intruder="N1", status=ConflictAdvisory.OK, collision_probability=0.05
            )
        )
        out.append(
            (
                "/conflict_advisories",
                START + t,
                ConflictAdvisoryArray(header=header(START + t), advisories=advisories),
            )
        )
    recording = Recording(
        write_bag(tmp_path / "crowd", ("/aircraft_states", "/conflict_advisories"), out)
    )
    try:
        drawn = render_conflicts(
            recording,
            Tracks.from_recording(recording),
            tmp_path / "crowd.png",
            table,
            alert_threshold=0.15,
        )
    finally:
        recording.close()
    assert [(p.own, p.intruder) for p in drawn.pairs] == [
        (f"E{lane}", f"N{lane}") for lane in range(pairs)
    ]
    assert all(p.conflict for p in drawn.pairs)
    check_png(drawn.path)


def test_ellipse_outline_and_protected_ring():
    """Outline points satisfy (x - c)^T M (x - c) = 1; the ring lies at the protected radius from
    the ellipse."""
    center = np.array([1000.0, -2000.0])
    rotation = np.array([[math.cos(0.4), -math.sin(0.4)], [math.sin(0.4), math.cos(0.4)]])
    shape = rotation @ np.diag([1 / 9000.0**2, 1 / 3000.0**2]) @ rotation.T
    outline = ellipse_outline(center, shape)
    offset = outline - center
    np.testing.assert_allclose(np.einsum("ni,ij,nj->n", offset, shape, offset), 1.0, rtol=1e-9)
    ring = ellipse_outline(center, shape, margin=2000.0)
    dense = ellipse_outline(center, shape, samples=20_000)
    distance = np.min(np.linalg.norm(ring[:, None, :] - dense[None, :, :], axis=2), axis=1)
    np.testing.assert_allclose(distance, 2000.0, atol=2.0)


@pytest.mark.slow
def test_missing_topics_render_what_they_can(tmp_path, table, game_table, caplog):
    """Each picture is skipped, with a log line, when its topics are missing; nothing raises."""
    caplog.set_level(logging.INFO, logger="atm_bringup.pictures")
    states_only = write_bag(tmp_path / "states", ("/clock", "/aircraft_states"))
    written = render(states_only, tmp_path / "states_out", conflict_table=table)
    assert [p.name for p in written] == ["conflicts.png"]
    check_png(written[0])
    assert "trajectory.png skipped" in caplog.text and "runway.png skipped" in caplog.text
    caplog.clear()
    schedule_only = write_bag(tmp_path / "schedule", ("/runway/schedule",))
    written = render(schedule_only, tmp_path / "schedule_out", conflict_table=table)
    assert [p.name for p in written] == ["runway.png"] and "conflicts.png skipped" in caplog.text
    weather_only = write_bag(tmp_path / "weather", ("/weather/forecast", "/weather/truth"))
    assert [p.name for p in render(weather_only, tmp_path / "weather_out")] == ["trajectory.png"]
    clock_only = write_bag(tmp_path / "clock", ("/clock",))
    assert render(clock_only, tmp_path / "clock_out") == []
    caplog.clear()
    written = render(states_only, tmp_path / "no_table", conflict_table=tmp_path / "missing.atmr")
    assert [p.name for p in written] == ["conflicts.png"] and "tracks only" in caplog.text
    check_png(written[0])
    caplog.clear()
    written = render(states_only, tmp_path / "game_table", conflict_table=game_table)
    assert [p.name for p in written] == [
        "conflicts.png"
    ] and "not a conflict probe; tracks only" in caplog.text
    assert "no table)" in caplog.text


@pytest.mark.slow
def test_command_line(table, tmp_path):
    """``pictures BAG --out DIR`` writes the PNGs and exits 0; a bag that is not there is exit code
    2."""
    bag = write_bag(tmp_path / "bag", ("/clock", "/aircraft_states", "/weather/forecast"))
    result = subprocess.run(
        [
            str(executable("atm_bringup", "pictures")),
            str(bag),
            "--out",
            str(tmp_path / "cli"),
            "--conflict-table",
            str(table),
            "--closing-speed",
            "300",
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 0, result.stdout + result.stderr
    assert sorted(p.name for p in (tmp_path / "cli").glob("*.png")) == [
        "conflicts.png",
        "trajectory.png",
    ]
    assert "(2 pairs, slices at c = 300, 300 kt)" in result.stdout
    missing = subprocess.run(
        [str(executable("atm_bringup", "pictures")), str(tmp_path / "no_bag")],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert missing.returncode == 2 and "cannot read bag" in missing.stdout
