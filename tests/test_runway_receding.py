"""Unit tests of the runway manager's receding-horizon core (no ROS).

Truths: the offline Stage 2 of ``atm_runway.schedule`` (an independent code path for the
case with nobody in the airspace), the simulation core flying the commands (flown landing
times, its own holding state), and Table 5.1 typed in here.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from atm_common.aircraft import Command, CommandType, FlightMode
from atm_common.scenario import load_scenario
from atm_runway import Stage2Settings, WindLimits, sweep_switch_times
from atm_runway.arrival_times import ArrivalControlSettings
from atm_runway.receding_horizon import (
    ArrivalObservation,
    ArrivalTracker,
    InvalidInput,
    RecedingHorizonPlanner,
    RecedingHorizonSettings,
    ScheduleStatus,
    default_configurations,
    parse_configurations,
)
from atm_sim.engine import CommandRejected, Simulation

pytestmark = pytest.mark.unit

DATA = Path(__file__).parent / "data"
SWITCH_SCENARIO = DATA / "runway_switch_scenario.yaml"
SEED = 4
TABLE_5_1_MINUTES = [
    [1.60, 2.31, 2.31, 4.00],
    [1.60, 1.85, 1.85, 3.33],
    [1.00, 1.15, 1.15, 2.67],
    [1.00, 1.15, 1.15, 1.67],
]
KINDS = {"SPEED": CommandType.SPEED, "HOLD": CommandType.HOLD, "RUNWAY": CommandType.RUNWAY}


def observation(snapshot) -> ArrivalObservation:
    return ArrivalObservation(
        snapshot.callsign,
        snapshot.wake_category,
        snapshot.icao_type,
        snapshot.entry_time,
        snapshot.edge_from,
        snapshot.edge_to,
        snapshot.edge_progress,
        snapshot.true_airspeed,
        snapshot.heading,
        snapshot.turn_rate,
        snapshot.flight_mode == FlightMode.HOLDING,
        snapshot.holds_remaining,
        tuple(snapshot.route),
        snapshot.runway,
        snapshot.flight_mode == FlightMode.LANDED,
    )


def planner_for(scenario, freeze_horizon: float = 180.0, **stage2) -> RecedingHorizonPlanner:
    arrivals = scenario.arrivals
    initial, candidates = default_configurations(arrivals.graph, arrivals.default_runway)
    settings = RecedingHorizonSettings(
        freeze_horizon=freeze_horizon,
        planning_horizon=3600.0,
        wind_limits=WindLimits(forecast_interval=300.0),
        stage2=Stage2Settings(
            control=ArrivalControlSettings(holding_time=arrivals.holding_time), **stage2
        ),
    )
    return RecedingHorizonPlanner(
        arrivals.graph,
        arrivals.aircraft,
        initial,
        candidates,
        arrivals.default_runway,
        arrivals.airport,
        settings,
    )


def test_configurations_from_the_graph_and_from_text():
    scenario = load_scenario(SWITCH_SCENARIO, seed=SEED)
    assert default_configurations(scenario.arrivals.graph, "27L") == (
        ("27L", "27R"),
        [("36L", "36R")],
    )
    assert parse_configurations("31l, 31R; 4L,4R ;") == [("31L", "31R"), ("4L", "4R")]
    assert parse_configurations("") == []


def test_first_plan_is_the_offline_stage2_sweep():
    """With nobody in the airspace and nothing frozen, J(t_s) on the grid is the offline
    sweep's."""
    scenario = load_scenario(SWITCH_SCENARIO, seed=SEED)
    planner = planner_for(scenario, freeze_horizon=0.0)
    plan = planner.plan(
        scenario.start_time, scenario.wind, ArrivalTracker(scenario.arrivals.graph, 180.0)
    )
    assert plan.ok, plan.message
    arrivals = scenario.arrivals
    offline = sweep_switch_times(
        arrivals.graph,
        arrivals.aircraft,
        ("27L", "27R"),
        ("36L", "36R"),
        plan.switch_times,
        Stage2Settings(control=ArrivalControlSettings(holding_time=arrivals.holding_time)),
    )
    np.testing.assert_allclose(plan.switch_costs, offline.costs, rtol=0, atol=1e-6)
    assert plan.switch_time == offline.best_switch_time
    landing = {p.callsign: p.landing_time for p in offline.best.plans}
    assert {f.callsign: f.landing_time for f in plan.flights} == pytest.approx(landing, abs=1e-6)
    assert plan.switch_window[0] <= plan.switch_time <= plan.switch_window[1]


def fly(
    scenario,
    seed: int,
    freeze_horizon: float,
    replan_period: float = 60.0,
    start_delay: float = 0.0,
):
    """Closed loop: the simulation core flies and obeys; the planner re-plans every period and on
    every entry.

    Returns:
        The simulation, every plan, each aircraft's last plan, the rejected commands.
    """
    simulation = Simulation(scenario, seed=seed, physics_step=1.0)
    planner = planner_for(scenario, freeze_horizon=freeze_horizon)
    tracker = ArrivalTracker(scenario.arrivals.graph, scenario.arrivals.holding_time)
    plans, rejected, last = [], [], {}
    started = scenario.start_time + start_delay
    due = started
    while simulation.time < scenario.start_time + 3600.0 and len(simulation.landings) < len(
        scenario.arrivals.aircraft
    ):
        simulation.step()
        update = tracker.update(
            simulation.time, [observation(s) for s in simulation.snapshot() if s.edge_from]
        )
        simulation.remove_landed()
        if simulation.time < started - 1e-9:
            continue
        if simulation.time >= due - 1e-9:
            due += replan_period
        elif not update.entered:
            continue
        plan = planner.plan(simulation.time, scenario.wind, tracker)
        plans.append(plan)
        if not plan.ok:
            continue
        last.update({f.callsign: f for f in plan.flights})
        for command in planner.commands_for(plan):
            try:
                simulation.apply_command(
                    Command(
                        command.callsign,
                        int(KINDS[command.kind]),
                        airspeed=command.airspeed,
                        holds=command.holds,
                        node=command.node,
                        runway=command.runway,
                    )
                )
            except CommandRejected as error:
                rejected.append(f"{command}: {error}")
    return simulation, plans, last, rejected


@pytest.mark.slow
def test_closed_loop_lands_every_arrival_as_planned_and_separated():
    """The simulation core flies exactly the plans: landing times, runways, Table 5.1, the switch
    partition."""
    scenario = load_scenario(SWITCH_SCENARIO, seed=SEED)
    simulation, plans, last, rejected = fly(scenario, SEED, freeze_horizon=180.0)
    assert not rejected
    assert all(p.ok for p in plans), [p.message for p in plans if not p.ok][:3]
    assert len(simulation.landings) == len(scenario.arrivals.aircraft)
    for landing in simulation.landings:
        assert landing.runway == last[landing.callsign].runway
        assert landing.time == pytest.approx(last[landing.callsign].landing_time, abs=1e-6)
    by_runway: dict[str, list] = {}
    for landing in sorted(simulation.landings, key=lambda item: item.time):
        by_runway.setdefault(landing.runway, []).append(landing)
    for runway, landings in by_runway.items():
        for leader, trailer in zip(landings, landings[1:]):
            needed = 60.0 * TABLE_5_1_MINUTES[leader.wake_category][trailer.wake_category]
            assert trailer.time - leader.time >= needed - 1e-6, (
                f"{runway}: {leader.callsign} -> {trailer.callsign}"
            )
    switching = [p for p in plans if p.next_configuration]
    committed = [p for p in switching if p.switch_committed]
    assert committed and len({p.switch_time for p in committed}) == 1, "one switch, committed once"
    switch = committed[-1].switch_time
    assert committed[-1].switch_window[0] <= switch <= committed[-1].switch_window[1]
    entry = {a.callsign: a.entry_time for a in scenario.arrivals.aircraft}
    for landing in simulation.landings:
        expected = ("36L", "36R") if entry[landing.callsign] >= switch else ("27L", "27R")
        assert landing.runway in expected
    assert sum(sum(f.holds) for f in last.values()) > 0


@pytest.mark.slow
def test_late_start_plans_around_uncommanded_traffic():
    """Started ten minutes late, with arrivals flying the simulator's defaults, the planner still
    lands them all."""
    scenario = load_scenario(SWITCH_SCENARIO, seed=0)
    simulation, plans, last, rejected = fly(scenario, 0, freeze_horizon=180.0, start_delay=600.0)
    assert not rejected and plans and plans[-1].ok
    assert len(simulation.landings) == len(scenario.arrivals.aircraft)
    planned = [landing for landing in simulation.landings if landing.callsign in last]
    assert planned and all(
        abs(landing.time - last[landing.callsign].landing_time) < 1e-6 for landing in planned
    )


def test_frozen_decisions_stay_fixed_when_the_problem_changes():
    """Decisions due within the freeze horizon keep the last plan's values when the spacing is
    changed."""
    scenario = load_scenario(SWITCH_SCENARIO, seed=SEED)
    tracker = ArrivalTracker(scenario.arrivals.graph, scenario.arrivals.holding_time)
    planner = planner_for(scenario, freeze_horizon=0.0)
    first = planner.plan(scenario.start_time, scenario.wind, tracker)
    assert first.ok
    planner.settings = dataclasses.replace(
        planner.settings,
        freeze_horizon=900.0,
        stage2=dataclasses.replace(planner.settings.stage2, merge_spacing=150.0),
    )
    second = planner.plan(scenario.start_time + 1.0, scenario.wind, tracker)
    assert second.ok, second.message
    before = {f.callsign: f for f in first.flights}
    frozen = [f for f in second.flights if f.free_from > 0]
    assert frozen, "entries within 15 minutes must be frozen"
    for flight in frozen:
        old = before[flight.callsign]
        k = flight.free_from
        assert flight.holds[:k] == old.holds[:k] and flight.edge_speeds[:k] == pytest.approx(
            old.edge_speeds[:k]
        )
        assert flight.node_times[: k + 1] == pytest.approx(old.node_times[: k + 1])
    free = [f for f in second.flights if f.free_from == 0]
    assert any(f.node_times[1] != pytest.approx(before[f.callsign].node_times[1]) for f in free), (
        "the wider spacing must change some free decision"
    )


def test_entry_fix_holds_given_are_never_taken_back():
    """Holds commanded at the entry fix of an aircraft not yet entered add up, so later plans keep
    at least them."""
    scenario = load_scenario(SWITCH_SCENARIO, seed=SEED)
    tracker = ArrivalTracker(scenario.arrivals.graph, scenario.arrivals.holding_time)
    planner = planner_for(scenario, freeze_horizon=0.0)
    plan = planner.plan(scenario.start_time, scenario.wind, tracker)
    flight = next(f for f in plan.flights if f.holds[0] == 0)
    planner.ledger.holds[(flight.callsign, flight.entry_node)] = 2
    again = planner.plan(scenario.start_time + 1.0, scenario.wind, tracker)
    replanned = next(f for f in again.flights if f.callsign == flight.callsign)
    assert again.ok and replanned.holds[0] == 2
    assert not [
        c
        for c in planner.commands_for(again)
        if c.callsign == flight.callsign and c.kind == "HOLD"
    ]


@pytest.mark.slow
def test_tracker_finds_the_end_of_a_hold_from_crossing_time_and_from_heading():
    """While an arrival holds, the tracker's hold end equals the simulation's, with or without its
    history."""
    scenario = load_scenario(DATA / "small_scenario.yaml", seed=3)
    simulation = Simulation(scenario, seed=3, physics_step=0.5)
    simulation.apply_command(Command("ARR2", int(CommandType.HOLD), holds=2, node="m1"))
    tracker = ArrivalTracker(scenario.arrivals.graph, scenario.arrivals.holding_time)
    checked = 0
    while simulation.time < scenario.start_time + 900.0:
        simulation.step()
        snapshots = [s for s in simulation.snapshot() if s.edge_from]
        tracker.update(simulation.time, [observation(s) for s in snapshots])
        arrival = next((a for a in simulation.arrivals if a.spec.callsign == "ARR2"), None)
        if arrival is None or arrival.hold_remaining <= 0:
            continue
        truth = simulation.time + arrival.hold_remaining
        assert tracker.tracks["ARR2"].hold_end == pytest.approx(truth, abs=1e-6)
        assert tracker.tracks["ARR2"].hold_end == pytest.approx(
            arrival.node_times["m1"] + 2 * 180.0, abs=1e-6
        )
        fresh = ArrivalTracker(scenario.arrivals.graph, scenario.arrivals.holding_time)
        fresh.update(simulation.time, [observation(s) for s in snapshots])
        assert fresh.tracks["ARR2"].hold_end == pytest.approx(truth, abs=1e-6)
        checked += 1
    assert checked > 500


@pytest.mark.parametrize(
    "change, reason",
    [
        (dict(edge_progress=math.nan), "non-finite edge_progress"),
        (dict(speed=math.inf), "non-finite true_airspeed"),
        (dict(edge_from="m1", edge_to="e1"), "not an edge of the airspace graph"),
        (dict(route_ahead=("ra",)), "does not continue its edge"),
        (dict(wake_category=9), "unknown wake category"),
    ],
)
def test_tracker_rejects_bad_states_and_keeps_its_picture(change, reason):
    scenario = load_scenario(SWITCH_SCENARIO, seed=SEED)
    tracker = ArrivalTracker(scenario.arrivals.graph, scenario.arrivals.holding_time)
    good = ArrivalObservation(
        "TST001",
        2,
        "A320",
        36000.0,
        "e3",
        "m3",
        1000.0,
        100.0,
        0.0,
        0.0,
        False,
        0,
        ("m3", "ra"),
        "27L",
    )
    tracker.update(36010.0, [good])
    with pytest.raises(InvalidInput, match=reason):
        tracker.update(36011.0, [dataclasses.replace(good, **change)])
    assert tracker.tracks["TST001"].time == 36010.0 and tracker.stamp == 36010.0


def test_no_feasible_configuration_is_a_status_not_an_exception():
    """A wind beyond every runway's limits gives NO_FEASIBLE_CONFIGURATION and keeps the last
    feasible plan."""
    scenario = load_scenario(SWITCH_SCENARIO, seed=SEED)
    tracker = ArrivalTracker(scenario.arrivals.graph, scenario.arrivals.holding_time)
    planner = planner_for(scenario)
    assert planner.plan(scenario.start_time, scenario.wind, tracker).ok
    gale = dataclasses.replace(
        scenario.wind,
        keyframe_times=np.array([scenario.start_time]),
        keyframes=(
            dataclasses.replace(
                scenario.wind.keyframes[0],
                east_coefficients=np.array([40.0]),
                north_coefficients=np.array([40.0]),
            ),
        ),
    )
    plan = planner.plan(scenario.start_time + 60.0, gale, tracker)
    assert plan.status == ScheduleStatus.NO_FEASIBLE_CONFIGURATION and "Stage 1" in plan.message
    assert planner.last_feasible is not None and planner.last_feasible.time == scenario.start_time
    assert planner.commands_for(plan) == []


def test_an_arrival_missing_from_a_message_is_kept_until_the_absence_timeout():
    """An empty or partial states message changes nothing; only an absence longer than the timeout
    ends a track,
    and an arrival listed again after that enters anew and is planned again."""
    scenario = load_scenario(SWITCH_SCENARIO, seed=SEED)
    tracker = ArrivalTracker(
        scenario.arrivals.graph, scenario.arrivals.holding_time, absent_timeout=60.0
    )
    planner = planner_for(scenario)
    first = ArrivalObservation(
        "TST001",
        2,
        "A320",
        36000.0,
        "e3",
        "m3",
        1000.0,
        100.0,
        0.0,
        0.0,
        False,
        0,
        ("m3", "ra"),
        "27L",
    )
    # both enter at e3
    second = dataclasses.replace(first, callsign="TST005", edge_progress=9000.0)
    assert tracker.update(36010.0, [first, second]).entered == ("TST001", "TST005")
    update = tracker.update(36011.0, [])  # an empty message
    assert update.vanished == () and set(tracker.tracks) == {"TST001", "TST005"}
    assert set(tracker.absent) == {"TST001", "TST005"}
    # a partial one
    update = tracker.update(36040.0, [dataclasses.replace(second, edge_progress=12000.0)])
    assert update.vanished == () and "TST001" in tracker.tracks and tracker.absent == ("TST001",)
    plan = planner.plan(36040.0, scenario.wind, tracker)
    assert {"TST001", "TST005"} <= {f.callsign for f in plan.flights}
    # 60.5 s absent
    update = tracker.update(36070.5, [dataclasses.replace(second, edge_progress=15000.0)])
    assert (
        update.vanished == ("TST001",)
        and "TST001" not in tracker.tracks
        and tracker.gone["TST001"] == 36010.0
    )
    plan = planner.plan(36070.5, scenario.wind, tracker)
    assert "TST001" not in {f.callsign for f in plan.flights}
    update = tracker.update(36080.0, [dataclasses.replace(first, edge_progress=8000.0), second])
    assert update.entered == ("TST001",) and "TST001" not in tracker.gone
    plan = planner.plan(36080.0, scenario.wind, tracker)
    assert plan.ok and "TST001" in {f.callsign for f in plan.flights}


def test_tracker_absence_timeout_must_be_finite_and_not_negative():
    graph = load_scenario(SWITCH_SCENARIO, seed=SEED).arrivals.graph
    for bad in (-1.0, math.nan, math.inf):
        with pytest.raises(ValueError, match="absent_timeout"):
            ArrivalTracker(graph, 180.0, absent_timeout=bad)


def test_a_refusal_does_not_echo_a_huge_callsign():
    """A megabyte callsign listed twice is refused with a message that names it in a few dozen
    characters."""
    scenario = load_scenario(SWITCH_SCENARIO, seed=SEED)
    tracker = ArrivalTracker(scenario.arrivals.graph, scenario.arrivals.holding_time)
    huge = ArrivalObservation(
        "Q" * 1_000_000,
        2,
        "A320",
        36000.0,
        "e3",
        "m3",
        1000.0,
        100.0,
        0.0,
        0.0,
        False,
        0,
        ("m3", "ra"),
        "27L",
    )
    with pytest.raises(InvalidInput, match="listed twice") as refusal:
        tracker.update(36010.0, [huge, huge])
    assert len(str(refusal.value)) < 200 and "1000000 characters" in str(refusal.value)


def test_a_milp_time_out_is_flown_as_feasible_with_its_bound_and_gap():
    """The default scenario's 85 JFK arrivals with 10 ms per Problem 5.8 MILP: every switch time's
    solve stops at
    its limit with the schedule it started from; the plan is FEASIBLE (not OK), says so, carries
    a bound below its cost, plans every arrival, and costs no less than the exact algorithm's
    plan."""
    from atm_common.scenario import default_scenario_path
    from atm_runway import MilpSettings

    scenario = load_scenario(default_scenario_path(), seed=0)
    tracker = ArrivalTracker(scenario.arrivals.graph, scenario.arrivals.holding_time)
    exact = planner_for(scenario).plan(scenario.start_time, scenario.wind, tracker)
    timed = planner_for(scenario, solver="milp", milp=MilpSettings(time_limit=0.01)).plan(
        scenario.start_time, scenario.wind, tracker
    )
    assert (
        exact.status == ScheduleStatus.OK
        and exact.optimality_gap == 0.0
        and exact.cost_bound == exact.cost
    )
    assert timed.status == ScheduleStatus.FEASIBLE and timed.ok, timed.message
    assert "not proven optimal" in timed.message
    assert timed.optimality_gap > 0.0 and timed.cost_bound < timed.cost
    assert {f.callsign for f in timed.flights} == {f.callsign for f in exact.flights}
    assert timed.cost >= exact.cost - 1e-6
