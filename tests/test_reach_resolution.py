"""Least-restrictive resolution on the conflict probe, flown closed loop in a small kinematic
world."""

from __future__ import annotations

import math

import numpy as np
import pytest
from kinematics import SPEED, Flight, straight

from atm_reach.models.probe import KNOT, probe_coordinates, turned, velocity
from atm_reach.resolution import (
    AlertLevel,
    PairStatus,
    ResolutionSettings,
    Resolver,
    Traffic,
    bearing,
    wrap,
)

pytestmark = pytest.mark.unit


def run(
    resolver: Resolver,
    flights: list[Flight],
    duration: float = 900.0,
    dt: float = 1.0,
    jitter: float = 0.0,
    seed: int = 0,
):
    """Fly the world under the resolver; returns min separation per pair and every tick's
    result."""
    rng = np.random.default_rng(seed)
    separation: dict[tuple[str, str], float] = {}
    results = []
    for k in range(int(duration / dt)):
        noise = jitter * rng.standard_normal((len(flights), 2))
        traffic = Traffic(
            tuple(f.callsign for f in flights),
            np.array([f.position for f in flights]) + noise,
            np.full(len(flights), 10_000.0),
            np.array([f.heading for f in flights]),
            np.array([f.speed for f in flights]),
            np.array([f.route[0] for f in flights]),
        )
        result = resolver.tick(k * dt, traffic)
        results.append((k * dt, traffic, result))
        for command in result.commands:
            flight = next(f for f in flights if f.callsign == command.callsign)
            flight.commands.append(command)
            flight.vector = None if command.resume else command.heading
        for flight in flights:
            flight.step(dt)
        for a in range(len(flights)):
            for b in range(a + 1, len(flights)):
                key = (flights[a].callsign, flights[b].callsign)
                gap = float(np.linalg.norm(flights[a].position - flights[b].position))
                separation[key] = min(separation.get(key, math.inf), gap)
    return separation, results


@pytest.fixture()
def resolver(small_probe) -> Resolver:
    return Resolver(small_probe, ResolutionSettings())


def joint_probability(lookup, traffic, i: int, j: int, change_i: float, change_j: float) -> float:
    """Whole-pass probability of the pair when both turn (at the table's rate) and then hold: brute
    force."""
    rate = lookup.parameters.turn_rate
    end_i, heading_i, time_i = turned(
        traffic.position[i], traffic.heading[i], traffic.speed[i], change_i, rate
    )
    end_j, heading_j, time_j = turned(
        traffic.position[j], traffic.heading[j], traffic.speed[j], change_j, rate
    )
    both = max(float(time_i), float(time_j))
    velocity_i, velocity_j = (
        velocity(heading_i, traffic.speed[i]),
        velocity(heading_j, traffic.speed[j]),
    )
    p_i = end_i + velocity_i * (both - float(time_i))
    p_j = end_j + velocity_j * (both - float(time_j))
    return float(
        lookup.probability(probe_coordinates(p_j - p_i, velocity_j - velocity_i), whole_pass=True)
    )


@pytest.mark.slow
def test_head_on_pair_shares_one_turn_each_then_resumes(resolver, small_probe):
    radius = small_probe.parameters.protected_radius
    a = straight("AAA1", (0.0, 0.0), (300e3, 0.0))
    b = straight("BBB2", (150e3, 1000.0), (-150e3, 1000.0))
    separation, results = run(resolver, [a, b])
    assert separation[("AAA1", "BBB2")] >= radius
    for flight in (a, b):
        assert [c.resume for c in flight.commands] == [False, True], (
            "one vector and one resume each"
        )
        # Back on the route: heading to the next waypoint at the end.
        assert abs(
            float(wrap(flight.heading - bearing(flight.position, flight.route[0])))
        ) < math.radians(1)
    # The warning comes at the look-ahead: the pair is 150 km apart at 463 m/s (324 s to go).
    t, traffic, result = next((t, tr, r) for t, tr, r in results if r.commands)
    assert 324.0 - t >= 240.0
    assert len(result.commands) == 2, "both turn in the same tick"
    first, second = result.commands
    i, j = traffic.callsigns.index(first.callsign), traffic.callsigns.index(second.callsign)
    change_i = float(wrap(first.heading - traffic.heading[i]))
    change_j = float(wrap(second.heading - traffic.heading[j]))
    assert abs(change_j) <= abs(change_i) + 1e-9 <= math.radians(10)
    assert change_i < 0 and change_j < 0, "both turn right, away from each other"
    target = resolver.settings.target
    assert joint_probability(small_probe, traffic, i, j, change_i, change_j) <= target
    # Least restrictive: no smaller change of the first with any change of the partner up to that
    # size.
    changes = small_probe.heading_changes
    for smaller in changes[(np.abs(changes) < abs(change_i) - 1e-9) & (changes != 0)]:
        for partner in changes[np.abs(changes) <= abs(smaller) + 1e-9]:
            assert joint_probability(small_probe, traffic, i, j, smaller, partner) > target


@pytest.mark.slow
def test_alone_the_smallest_safe_turn_of_one_aircraft(small_probe):
    """Without sharing, one aircraft takes the whole resolution, and nothing smaller would do."""
    resolver = Resolver(small_probe, ResolutionSettings(share=False))
    a = straight("AAA1", (0.0, 0.0), (300e3, 0.0))
    b = straight("BBB2", (150e3, 1000.0), (-150e3, 1000.0))
    separation, results = run(resolver, [a, b])
    assert separation[("AAA1", "BBB2")] >= small_probe.parameters.protected_radius
    vectored = [f for f in (a, b) if f.commands]
    assert len(vectored) == 1 and [c.resume for c in vectored[0].commands] == [False, True]
    t, traffic, result = next((t, tr, r) for t, tr, r in results if r.commands)
    first = result.commands[0]
    i = traffic.callsigns.index(first.callsign)
    j = 1 - i
    change = float(wrap(first.heading - traffic.heading[i]))
    assert 0 < abs(change) <= math.radians(15)
    values = small_probe.action_values(
        traffic.position[[i]],
        traffic.heading[[i]],
        traffic.speed[[i]],
        traffic.position[[j]],
        velocity(traffic.heading[[j]], traffic.speed[[j]]),
    )[0]
    changes = small_probe.heading_changes
    smaller = (np.abs(changes) < abs(change) - 1e-9) & (changes != 0)
    assert np.all(values[smaller] > resolver.settings.target)
    assert values[np.isclose(changes, change)][0] <= resolver.settings.target


@pytest.mark.slow
def test_no_chatter_near_the_threshold(resolver, small_probe):
    """A pair whose straight-line miss sits at the alert edge, seen through positions with 50 m of
    noise (ADS-B position accuracy)."""
    radius = small_probe.parameters.protected_radius
    a = straight("AAA1", (0.0, 0.0), (300e3, 0.0))
    b = straight("BBB2", (150e3, radius + 600.0), (-150e3, radius + 600.0))
    separation, results = run(resolver, [a, b], jitter=50.0, seed=3)
    assert len(a.commands) <= 2 and len(b.commands) <= 2
    for flight in (a, b):
        kinds = [c.resume for c in flight.commands]
        assert kinds in ([], [False, True])
        if len(flight.commands) == 2:
            times = [t for t, _, r in results for c in r.commands if c.callsign == flight.callsign]
            assert times[1] - times[0] >= resolver.settings.min_hold
    assert separation[("AAA1", "BBB2")] >= radius


@pytest.mark.slow
@pytest.mark.parametrize("share", [False, True])
def test_three_aircraft_the_vectors_are_safe_against_all(small_probe, share):
    """Without sharing each vector clears every intruder alone (the worst value over intruders);
    with sharing, right after each tick no pair with a new vector is alerting any more."""
    radius = small_probe.parameters.protected_radius
    resolver = Resolver(small_probe, ResolutionSettings(share=share))
    own = straight("OWN1", (0.0, 0.0), (300e3, 0.0))
    from_ahead = straight("HEAD", (140e3, 1500.0), (-160e3, 1500.0))
    from_right = straight("CROS", (70e3, -75e3), (70e3, 225e3))
    separation, results = run(resolver, [own, from_ahead, from_right])
    assert min(separation.values()) >= radius
    assert max(len(f.commands) for f in (own, from_ahead, from_right)) <= 2
    for _, traffic, result in results:
        vectored = {c.callsign: c.heading for c in result.commands if not c.resume}
        if not vectored:
            continue
        intents = np.array(
            [
                vectored.get(
                    c,
                    resolver.vectors[c].heading
                    if c in resolver.vectors
                    else float(bearing(traffic.position[k], traffic.next_waypoint[k])),
                )
                for k, c in enumerate(traffic.callsigns)
            ]
        )
        for callsign, heading in vectored.items():
            i = traffic.callsigns.index(callsign)
            others = [j for j in range(3) if j != i]
            if not share:
                values = small_probe.action_values(
                    np.repeat(traffic.position[[i]], 2, axis=0),
                    np.repeat(traffic.heading[[i]], 2),
                    np.repeat(traffic.speed[[i]], 2),
                    traffic.position[others],
                    velocity(
                        np.array(
                            [
                                resolver.vectors[traffic.callsigns[j]].heading
                                if traffic.callsigns[j] in resolver.vectors
                                and traffic.callsigns[j] != callsign
                                and j < i
                                else intents[j]
                                for j in others
                            ]
                        ),
                        traffic.speed[others],
                    ),
                )
                change = float(wrap(heading - traffic.heading[i]))
                column = np.argmin(np.abs(wrap(small_probe.heading_changes - change)))
                assert values[:, column].max() <= resolver.settings.target + 1e-9
            for j in others:
                closing = velocity(intents[j], traffic.speed[j]) - velocity(
                    intents[i], traffic.speed[i]
                )
                state = probe_coordinates(traffic.position[j] - traffic.position[i], closing)
                assert float(small_probe.probability(state)) <= resolver.settings.alert_on


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(12))
def test_random_encounters_coherent_and_separated(small_probe, seed):
    """Crossing to head-on: the pair's signed miss never passes through zero once resolved."""
    rng = np.random.default_rng(100 + seed)
    radius = small_probe.parameters.protected_radius
    resolver = Resolver(small_probe, ResolutionSettings())
    angle = rng.uniform(math.radians(45), math.radians(180))
    miss = rng.uniform(0.0, 0.6 * radius) * rng.choice([-1, 1])
    time_to = rng.uniform(420.0, 540.0)
    meet = np.array([200e3, 0.0])
    a = straight(
        "AAA1", meet - SPEED * time_to * np.array([1.0, 0.0]), meet + np.array([200e3, 0.0])
    )
    direction = np.array([math.cos(angle), math.sin(angle)])  # 180 deg: head-on
    offset = miss * np.array([-direction[1], direction[0]])
    start = meet + offset - direction * SPEED * time_to
    b = straight("BBB2", start, meet + offset + direction * 200e3)
    separation, results = run(resolver, [a, b], duration=1100.0)
    assert separation[("AAA1", "BBB2")] >= radius
    assert len(a.commands) <= 2 and len(b.commands) <= 2
    sense = None
    for _, traffic, _ in results:
        relative = traffic.position[1] - traffic.position[0]
        intents = [
            resolver.vectors[c].heading if c in resolver.vectors else traffic.heading[k]
            for k, c in enumerate(traffic.callsigns)
        ]
        closing = velocity(intents[1], traffic.speed[1]) - velocity(intents[0], traffic.speed[0])
        u, w, _ = probe_coordinates(relative, closing)
        if resolver.vectors and u > 0:
            if sense is None:
                sense = np.sign(w)
            assert np.sign(w) == sense or abs(w) > 2 * radius


def test_speed_outside_the_table_gets_clear_status_and_no_advice(resolver):
    slow = straight("SLOW", (150e3, 500.0), (-150e3, 500.0), speed=150 * KNOT)
    jet = straight("JET1", (0.0, 0.0), (300e3, 0.0))
    _, results = run(resolver, [jet, slow], duration=200.0)
    assert not slow.commands and not jet.commands
    statuses = {(a.own, a.intruder): a for _, _, r in results for a in r.advice}
    advice = statuses[("JET1", "SLOW")]
    assert (
        advice.status == PairStatus.OUT_OF_TABLE_SPEEDS and advice.alert_level == AlertLevel.CLEAR
    )
    assert math.isnan(advice.probability) and advice.action_values.size == 0


def test_advice_of_a_resolution_advisory(resolver, small_probe):
    a = straight("AAA1", (0.0, 0.0), (300e3, 0.0))
    b = straight("BBB2", (150e3, 0.0), (-150e3, 0.0))
    _, results = run(resolver, [a, b], duration=60.0)
    levels = {adv.alert_level for _, _, r in results for adv in r.advice}
    assert AlertLevel.RESOLUTION_ADVISORY in levels
    advisory = next(
        adv
        for _, _, r in results
        for adv in r.advice
        if adv.alert_level == AlertLevel.RESOLUTION_ADVISORY
    )
    assert advisory.heading_change != 0.0
    assert advisory.action_values.shape == small_probe.heading_changes.shape
    assert advisory.distance_at_closest_approach < small_probe.parameters.protected_radius
    assert 240.0 < advisory.time_to_closest_approach < 330.0
    # Exact head-on: the first aircraft vectored turns right (the rules of the air).
    first = next(c for _, _, r in results for c in r.commands)
    assert wrap(first.heading - 0.0 if first.callsign == "AAA1" else first.heading - math.pi) < 0


def test_settings_are_validated():
    with pytest.raises(ValueError):
        ResolutionSettings(alert_on=0.01, alert_off=0.05)
    with pytest.raises(ValueError):
        ResolutionSettings(target=0.5, alert_on=0.1)
    with pytest.raises(ValueError):
        ResolutionSettings(min_hold=-1.0)
