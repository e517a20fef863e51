"""Lateral navigation of en-route aircraft: LNAV tracking, vectors, RESUME_NAV, injected
disturbance.

Truths: the closed-loop cross-track error is, to first order, an Ornstein-Uhlenbeck process

    d(xte)/dt = -xte / tau + w_perp(t) + s dt nu(t),      tau = CROSS_TRACK_TIME_CONSTANT,

driven by the stochastic crosswind w_perp (standard deviation sigma) and the heading error
dt nu that the deadbeat heading loop leaves after each step, both held for the wind sample
period T. Its stationary variance is (sigma^2 + (s dt sigma_a)^2) (tau (1 - e^{-T/tau}))^2
/ (1 - e^{-2T/tau}); the heading deviation from the wind-corrected leg heading is
atan(xte / (v_g tau)) plus dt nu. Fly-by geometry: turning at the standard rate through a
course change dchi on an arc of radius R = v_g / rate passes a waypoint at R (sec(dchi/2) - 1).
An injected disturbance makes the noise known exactly: a heading vector's error after each
step is dt nu, an open turn's heading is a random walk of the same increments.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from atm_common import scenario
from atm_common.aircraft import Command, CommandType, FlightMode
from atm_sim import engine
from atm_sim.engine import CROSS_TRACK_TIME_CONSTANT, CommandRejected, Simulation

pytestmark = pytest.mark.unit

KT = 1852.0 / 3600.0
SIGMA = 0.73 * 1000.0 / 60.0  # [m/s] the thesis's stochastic wind, per component
TURN_NOISE = 0.26 / 60.0  # [rad/s] the thesis's turn-rate noise
SAMPLE_PERIOD = 6.0  # [s]
STANDARD_TURN = math.radians(1.5)  # [rad/s]
SPEED_KT = 450.0


def document(
    en_route,
    waypoints,
    sigma_km_per_min=0.0,
    turn_noise=0.0,
    wind_kt=0.0,
    duration_min=120,
    domain_km=(-5000, 5000, -5000, 5000),
):
    return {
        "name": "nav",
        "start_time": "20:00",
        "duration_min": duration_min,
        "domain_km": list(domain_km),
        "wind": {
            "sigma_km_per_min": sigma_km_per_min,
            "beta_per_km": 0.1,
            "sample_period_min": 0.1,
            "keyframes": [{"time": "20:00", "from_deg": 250, "speed_kt": wind_kt}],
        },
        "actuator_noise": {"turn_rate_std_rad_per_min": turn_noise},
        "waypoints": waypoints,
        "en_route": en_route,
    }


def simulation(doc, seed=0, physics_step=1.0, disturbance=None):
    return Simulation(
        scenario.parse_scenario(doc, seed=seed),
        seed=seed,
        physics_step=physics_step,
        disturbance=disturbance,
    )


def wind_vector(wind_kt):
    """The YAML wind (from 250 deg) as ENU (east, north) [m/s]: it blows towards compass 070."""
    return wind_kt * KT * np.array([math.sin(math.radians(70.0)), math.cos(math.radians(70.0))])


def wind_corrected_heading(track, airspeed, wind):
    """ENU heading [rad] whose air velocity plus ``wind`` points along ENU ``track`` [rad]."""
    across = -wind[0] * math.sin(track) + wind[1] * math.cos(track)
    return track - math.asin(across / airspeed)


def cross_track(sim, index):
    """Cross-track errors [m] of aircraft ``index`` from their present legs (left positive)."""
    leg = sim.leg_end[index] - sim.leg_start[index]
    unit = leg / np.linalg.norm(leg, axis=-1, keepdims=True)
    offset = sim.position[index, :2] - sim.leg_start[index]
    return unit[..., 0] * offset[..., 1] - unit[..., 1] * offset[..., 0]


# --------------------------------------------------------------------------- tracking under noise
def stationary_cross_track_std(airspeed):
    """Stationary standard deviation [m] of the cross-track error of the linearised closed loop (1
    s step)."""
    tau, period = CROSS_TRACK_TIME_CONSTANT, SAMPLE_PERIOD
    forcing = SIGMA**2 + (airspeed * 1.0 * TURN_NOISE) ** 2
    return math.sqrt(
        forcing * (tau * (1 - math.exp(-period / tau))) ** 2 / (1 - math.exp(-2 * period / tau))
    )


@pytest.fixture(scope="module")
def noisy_fleet():
    """60 aircraft 300 km apart (independent gusts: exp(-beta d) = e^-30) flying east on one long
    leg each at
    450 kt in a 20 kt wind, with the thesis's stochastic wind and turn-rate noise, 40 min at a 1 s
    step:
    cross-track errors and heading deviations every sample period from minute 5 on (time,
    aircraft)."""
    waypoints, planes = {}, []
    for k in range(60):
        east, north = 300.0 * (k % 10) - 1500.0, 300.0 * (k // 10) - 900.0
        waypoints[f"W{k}"] = [east + 2000.0, north]
        planes.append(
            {
                "callsign": f"A{k}",
                "position_km": [east, north],
                "altitude_ft": 35000,
                "heading_deg": 90,
                "speed_kt": SPEED_KT,
                "route": [f"W{k}"],
            }
        )
    sim = simulation(
        document(
            planes,
            waypoints,
            sigma_km_per_min=0.73,
            turn_noise=0.26,
            wind_kt=20.0,
            duration_min=40,
        ),
        seed=11,
    )
    nominal = wind_corrected_heading(0.0, SPEED_KT * KT, wind_vector(20.0))
    times, xte, deviation = [], [], []
    everyone = np.arange(60)
    while not sim.finished:
        sim.step()
        elapsed = sim.time - 72000.0
        if elapsed >= 300.0 and round(elapsed) % 6 == 0:
            assert np.all(sim.mode == FlightMode.LATERAL_NAVIGATION)
            times.append(elapsed)
            xte.append(cross_track(sim, everyone))
            deviation.append(engine.wrap_angle(sim.heading - nominal))
    return np.array(times), np.array(xte), np.array(deviation)


@pytest.mark.slow
def test_cross_track_error_matches_the_closed_loop_model(noisy_fleet):
    """Under the thesis's gusts and turn noise the cross-track error stays centred with the
    stationary standard deviation of the linearised loop (about 165 m here), within 12 %, and is
    never beyond 6 of them."""
    _, xte, _ = noisy_fleet
    expected = stationary_cross_track_std(SPEED_KT * KT)
    assert 100.0 < expected < 300.0
    assert xte.std() == pytest.approx(expected, rel=0.12)
    assert abs(xte.mean()) < 0.1 * expected
    assert np.abs(xte).max() < 6 * expected


@pytest.mark.slow
def test_heading_deviation_matches_the_closed_loop_model(noisy_fleet):
    """The heading stays within a degree or so of the wind-corrected leg heading: its deviation has
    the standard deviation sqrt((std xte / (v_g tau))^2 + (dt sigma_a)^2) (about 0.7 deg) within 15
    %, over the
    whole run and across the fleet at 10 minutes."""
    times, xte, deviation = noisy_fleet
    ground_speed = SPEED_KT * KT + wind_vector(20.0)[0]
    expected = math.hypot(
        stationary_cross_track_std(SPEED_KT * KT) / (ground_speed * CROSS_TRACK_TIME_CONSTANT),
        1.0 * TURN_NOISE,
    )
    assert math.degrees(expected) < 1.0
    assert deviation.std() == pytest.approx(expected, rel=0.15)
    at_ten = np.sqrt(np.mean(deviation[np.argmin(np.abs(times - 600.0))] ** 2))
    assert at_ten == pytest.approx(expected, rel=0.3)


# --------------------------------------------------------------------------- noise-free routes
def zigzag(turns_deg, leg_km=150.0):
    """Waypoints P0..Pk every ``leg_km`` from (0, 0), eastbound first, turning by ``turns_deg``
    (left positive) at P0..P(k-1): returns (waypoints, names, positions (k+1, 2) [m])."""
    course, position, waypoints = 0.0, np.zeros(2), {}
    for index, turn in enumerate([0.0, *turns_deg]):
        course += math.radians(turn)
        position = position + leg_km * np.array([math.cos(course), math.sin(course)])
        waypoints[f"P{index}"] = position.tolist()
    names = list(waypoints)
    return waypoints, names, 1000.0 * np.array([waypoints[n] for n in names])


@pytest.mark.slow
@pytest.mark.parametrize("wind_kt", [0.0, 20.0])
def test_noise_free_aircraft_passes_every_waypoint(wind_kt):
    """Without noise an LNAV aircraft passes each fly-by waypoint no farther than the standard-rate
    arc's R (sec(dchi/2) - 1) (+150 m; R at the highest ground speed), the waypoints after straight
    legs and the
    last one within 150 m; it sequences them in order, then holds the last leg's track to the
    boundary."""
    turns = [0.0, 30.0, -60.0, 90.0, 10.0, 0.0]
    waypoints, names, points = zigzag(turns)
    doc = document(
        [
            {
                "callsign": "A",
                "position_km": [0, 0],
                "altitude_ft": 35000,
                "speed_kt": SPEED_KT,
                "route": names,
            }
        ],
        waypoints,
        wind_kt=wind_kt,
        duration_min=240,
        domain_km=(-200, 900, -200, 700),
    )
    sim = simulation(doc)
    radius = (SPEED_KT + wind_kt) * KT / STANDARD_TURN
    closest = np.full(len(names), np.inf)
    remaining_seen = []
    last_leg_track = None
    while sim.callsigns:
        sim.step()
        if not sim.callsigns:
            break
        closest = np.minimum(closest, np.hypot(*(points - sim.position[0, :2]).T))
        snapshot = sim.snapshot()[0]
        if not remaining_seen or remaining_seen[-1] != snapshot.route:
            remaining_seen.append(snapshot.route)
        if not snapshot.route:
            assert snapshot.flight_mode == FlightMode.LATERAL_NAVIGATION
            if last_leg_track is None:
                last_leg_track = cross_track(sim, 0)
            assert abs(cross_track(sim, 0)) < abs(last_leg_track) + 1.0  # track held, no drift
    assert remaining_seen == [tuple(names[k:]) for k in range(len(names) + 1)]
    allowed = [radius * (1 / math.cos(math.radians(abs(t)) / 2) - 1) + 150.0 for t in turns] + [
        150.0
    ]
    assert np.all(closest <= allowed), (closest.round(), np.round(allowed))
    assert sim.time < sim.scenario.end_time, (
        "the aircraft must leave the domain along its last leg"
    )


def test_straight_route_is_flown_exactly_in_wind():
    """Waypoints on one straight line in a crosswind: once the wind correction is set (the aircraft
    starts on course with no correction, drifting a metre or two), the track is held exactly
    (cross-track < 5
    cm)."""
    waypoints = {"A": [100, 50], "B": [200, 100], "C": [300, 150]}
    doc = document(
        [
            {
                "callsign": "S",
                "position_km": [0, 0],
                "altitude_ft": 35000,
                "speed_kt": SPEED_KT,
                "route": ["A", "B", "C"],
            }
        ],
        waypoints,
        wind_kt=25.0,
        duration_min=30,
    )
    sim = simulation(doc)
    errors = []
    for _ in range(1500):
        sim.step()
        errors.append(abs(float(cross_track(sim, 0))))
    assert max(errors) < 5.0 and max(errors[300:]) < 0.05
    assert sim.snapshot()[0].route == ()


# --------------------------------------------------------------------------- vectors and
# RESUME_NAV
class KnownDisturbance:
    """Injected disturbance: zero gusts, turn-rate noise N(0, sigma_a) per aircraft and sample
    from its own generator; remembers every call."""

    def __init__(self, seed=0, turn_noise=TURN_NOISE, wind=(0.0, 0.0)):
        self.rng = np.random.default_rng(seed)
        self.turn_noise, self.wind = turn_noise, np.array(wind, dtype=float)
        self.calls: list[tuple[float, list[str], np.ndarray, np.ndarray]] = []

    def sample(self, time, callsigns, positions):
        noise = self.turn_noise * self.rng.standard_normal(len(callsigns))
        self.calls.append((time, list(callsigns), positions.copy(), noise))
        return np.tile(self.wind, (len(callsigns), 1)), noise


def one_aircraft(route=("FAR",), heading_deg=90.0, waypoints=None, **kwargs):
    waypoints = waypoints or {"FAR": [3000, 0], "NEAR": [100, 100]}
    return document(
        [
            {
                "callsign": "V",
                "position_km": [0, 0],
                "altitude_ft": 35000,
                "heading_deg": heading_deg,
                "speed_kt": SPEED_KT,
                "route": list(route),
            }
        ],
        waypoints,
        **kwargs,
    )


def test_heading_vector_holds_its_heading_against_the_turn_noise():
    """After HEADING h the aircraft leaves LNAV, turns at the standard rate, then holds h: with the
    noise known (injected), its heading after each step is h + dt nu exactly, while an open
    TURN_RATE 0 aircraft's heading
    is the random walk h0 + dt sum(nu)."""
    disturbance = KnownDisturbance(seed=3)
    doc = document(
        [
            {
                "callsign": c,
                "position_km": [0, 500 * k],
                "altitude_ft": 35000,
                "heading_deg": 90,
                "speed_kt": SPEED_KT,
                "route": [f"F{k}"],
            }
            for k, c in enumerate(("HDG", "OPEN"))
        ],
        {"F0": [3000, 0], "F1": [3000, 500]},
    )
    sim = simulation(doc, disturbance=disturbance)
    target = math.radians(30.0)
    sim.apply_command(Command("HDG", CommandType.HEADING, heading=target))
    sim.apply_command(Command("OPEN", CommandType.TURN_RATE, turn_rate=0.0))
    assert list(sim.mode) == [FlightMode.CONTROL_HEADING, FlightMode.CONTROL_HEADING]
    assert not sim.on_route.any()
    for _ in range(int(target / STANDARD_TURN) + 2):
        sim.step()
    assert sim.mode[0] == FlightMode.CONTROL_SPEED  # captured, held
    open_start = sim.heading[1]
    increments = []
    for _ in range(1200):
        sim.step()
        noise = sim.turn_noise.copy()  # the values flown in this step
        increments.append(noise[1])
        assert sim.heading[0] == pytest.approx(engine.wrap_angle(target + noise[0]), abs=1e-9)
    assert sim.heading[1] == pytest.approx(
        engine.wrap_angle(open_start + sum(increments)), abs=1e-9
    )
    assert abs(engine.wrap_angle(sim.heading[1] - open_start)) > 20 * abs(
        engine.wrap_angle(sim.heading[0] - target)
    )


def test_resume_nav_flies_direct_to_the_next_waypoint():
    """RESUME_NAV after a vector: LNAV again on a new leg from the present position to the next
    waypoint, which the (noise-free) aircraft then passes no farther than the fly-by arc's R
    (sec(dchi/2) - 1) + 150 m
    for the course change dchi there; the route is unchanged and shown in the snapshot."""
    sim = simulation(one_aircraft(route=("NEAR", "FAR"), heading_deg=45.0))
    sim.apply_command(Command("V", CommandType.HEADING, heading=math.radians(-60.0)))
    for _ in range(300):
        sim.step()
    assert sim.snapshot()[0].route == ("NEAR", "FAR") and sim.mode[0] == FlightMode.CONTROL_SPEED
    here = sim.position[0, :2].copy()
    sim.apply_command(Command("V", CommandType.RESUME_NAV))
    assert sim.mode[0] == FlightMode.LATERAL_NAVIGATION
    assert sim.leg_start[0] == pytest.approx(here) and sim.leg_end[0] == pytest.approx(
        [100_000.0, 100_000.0]
    )
    near, far = np.array([100_000.0, 100_000.0]), np.array([3_000_000.0, 0.0])
    turn = abs(
        engine.wrap_angle(math.atan2(*(far - near)[::-1]) - math.atan2(*(near - here)[::-1]))
    )
    allowed = SPEED_KT * KT / STANDARD_TURN * (1 / math.cos(turn / 2) - 1) + 150.0
    distances = []
    # until well past NEAR
    while sim.snapshot()[0].route[0] == "NEAR" or distances[-1] < 30_000.0:
        sim.step()
        distances.append(float(np.linalg.norm(sim.position[0, :2] - near)))
    assert min(distances) < allowed, (min(distances), allowed)
    assert sim.flight_plans()[0].route_names == ("NEAR", "FAR")


def _state(sim):
    names = (
        "position",
        "heading",
        "turn_rate",
        "target_heading",
        "mode",
        "on_route",
        "leg_start",
        "leg_end",
        "next_waypoint",
    )
    return {n: getattr(sim, n).copy() for n in names}


def test_resume_nav_rejected_without_a_waypoint_left_or_for_an_arrival():
    """RESUME_NAV for an aircraft that passed its last waypoint, or for an arrival, raises
    CommandRejected with the reason and changes nothing."""
    doc = one_aircraft(route=("NEAR",), heading_deg=45.0)
    doc["arrivals"] = {
        "default_runway": "09",
        "graph": {
            "nodes_km": {"E": [-40, 0], "R": [-10, 0]},
            "runways": {"R": ["09"]},
            "entry_nodes": ["E"],
            "edges": [{"from": "E", "to": "R"}],
        },
        "aircraft": [{"callsign": "ARR", "entry_node": "E", "entry_time": "20:00"}],
    }
    sim = simulation(doc)
    with pytest.raises(CommandRejected, match="does not apply"):
        sim.apply_command(Command("ARR", CommandType.RESUME_NAV))
    while sim.snapshot()[0].route:
        sim.step()
    sim.apply_command(Command("V", CommandType.HEADING, heading=0.0))
    sim.step()
    before, accepted = _state(sim), sim.commands_accepted
    with pytest.raises(CommandRejected, match="no waypoint"):
        sim.apply_command(Command("V", CommandType.RESUME_NAV))
    after = _state(sim)
    for name in before:
        assert np.array_equal(before[name], after[name], equal_nan=True), name
    assert sim.commands_accepted == accepted


def test_turn_rate_leaves_lnav_and_keeps_the_route():
    """TURN_RATE is an open turn at that rate (heading grows by dt r per step without noise) and
    leaves LNAV; the snapshot keeps the waypoints still to fly, and RESUME_NAV returns to them."""
    sim = simulation(one_aircraft())
    sim.apply_command(Command("V", CommandType.TURN_RATE, turn_rate=0.01))
    start = sim.heading[0]
    for _ in range(20):
        sim.step()
    assert sim.heading[0] == pytest.approx(start + 0.2, abs=1e-9)
    snapshot = sim.snapshot()[0]
    assert snapshot.flight_mode == FlightMode.CONTROL_HEADING and snapshot.route == ("FAR",)
    sim.apply_command(Command("V", CommandType.RESUME_NAV))
    for _ in range(800):
        sim.step()
    assert sim.heading[0] == pytest.approx(
        math.atan2(-sim.leg_start[0, 1], 3_000_000.0 - sim.leg_start[0, 0]), abs=1e-5
    )


def test_route_command_replans_an_en_route_aircraft():
    """ROUTE with scenario waypoints replaces the waypoints still to fly (direct to the first,
    LNAV) and changes the flight plan and its version; unknown names are rejected without
    effect."""
    sim = simulation(one_aircraft(route=("FAR",)))
    version = sim.flight_plan_version
    sim.apply_command(Command("V", CommandType.ROUTE, route=("NEAR", "FAR")))
    assert sim.flight_plan_version == version + 1
    plan = sim.flight_plans()[0]
    assert plan.route_names == ("NEAR", "FAR")
    assert plan.route_positions[0] == pytest.approx([100_000.0, 100_000.0, 35000 * 0.3048])
    assert (
        sim.leg_end[0] == pytest.approx([100_000.0, 100_000.0])
        and sim.mode[0] == FlightMode.LATERAL_NAVIGATION
    )
    with pytest.raises(CommandRejected, match="NOWHERE"):
        sim.apply_command(Command("V", CommandType.ROUTE, route=("NOWHERE",)))
    with pytest.raises(CommandRejected):
        sim.apply_command(Command("V", CommandType.ROUTE, route=()))
    assert sim.flight_plan_version == version + 1


# --------------------------------------------------------------------------- injected disturbance
def test_injected_disturbance_replaces_the_internal_draws():
    """With a disturbance, its wind and noise are the ones flown: it is called at every sample
    boundary and when aircraft join, with the fleet's callsigns and positions, and two seeds give
    the same en-route
    flight (the seed then only drives the weather); a wrong shape is a ValueError."""
    waypoints = {"FAR": [3000, 0], "FAR2": [3000, 300]}
    doc = document(
        [
            {
                "callsign": "D1",
                "position_km": [0, 0],
                "altitude_ft": 35000,
                "heading_deg": 90,
                "speed_kt": SPEED_KT,
                "route": ["FAR"],
            },
            {
                "callsign": "D2",
                "position_km": [0, 300],
                "altitude_ft": 35000,
                "heading_deg": 90,
                "speed_kt": SPEED_KT,
                "route": ["FAR2"],
                "spawn": "20:01:03",
            },
        ],
        waypoints,
        sigma_km_per_min=0.73,
        turn_noise=0.26,
        duration_min=5,
    )
    runs = []
    for seed in (1, 2):
        disturbance = KnownDisturbance(seed=7, wind=(3.0, -4.0))
        sim = simulation(doc, seed=seed, disturbance=disturbance)
        sim.apply_command(Command("D1", CommandType.TURN_RATE, turn_rate=0.0))
        track = []
        while not sim.finished:
            before = sim.position[0, :2].copy()
            heading = sim.heading[0]
            sim.step()
            if sim.callsigns[0] == "D1":
                assert sim.position[0, :2] - before == pytest.approx(
                    SPEED_KT * KT * np.array([math.cos(heading), math.sin(heading)]) + [3.0, -4.0],
                    abs=1e-9,
                )
            track.append(sim.position.copy())
        runs.append((disturbance, track))
    disturbance = runs[0][0]
    times = [call[0] for call in disturbance.calls]
    assert times[:3] == [72000.0, 72006.0, 72012.0]
    assert 72063.0 in times and disturbance.calls[times.index(72063.0)][1] == ["D1", "D2"]
    assert len(times) == 50 + 1  # 5 min of 6 s periods, and D2 joining between two
    assert all(np.array_equal(a, b) for a, b in zip(runs[0][1], runs[1][1]))

    class Broken:
        def sample(self, time, callsigns, positions):
            return np.zeros((len(callsigns), 3)), np.zeros(len(callsigns))

    with pytest.raises(ValueError, match="disturbance"):
        simulation(doc, disturbance=Broken())
