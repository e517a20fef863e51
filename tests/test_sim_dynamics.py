"""One-step statistics and command handling of engine.Simulation against closed forms.

En-route aircraft are unicycles (thesis Eq. 3.29) pushed by a deterministic wind plus a
spatially correlated stochastic wind held for one sample period; per step dt

    E[dp]   = dt (s (cos h, sin h) + w_det),     Cov[dp] = (dt sigma)^2 I,
    Cov[dp_1 - dp_2] = 2 (dt sigma)^2 (1 - exp(-beta d)) I        (thesis Eq. 3.30),
    dh ~ N(dt r, (dt sigma_a)^2).

Statistical tolerances: means within 4 standard errors; a variance v0 is checked with the
exact sampling law sum((x - mu)^2) / v0 ~ chi2(N) (the mean mu is known in closed form),
two-sided, Bonferroni-corrected so every test function has a family-wise alpha of 1e-3;
covariances that must vanish are checked with z = mean(x y) / sqrt(v_x v_y / N).
"""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest
from scipy import stats

from atm_common import scenario, wind
from atm_common.aircraft import Command, CommandType, FlightMode
from atm_sim import engine
from atm_sim.engine import CommandRejected, Simulation

pytestmark = pytest.mark.unit

KT = 1852.0 / 3600.0  # [m/s]
FT = 0.3048  # [m]
SIGMA = 0.73 * 1000.0 / 60.0  # 0.73 km/min [m/s]
BETA = 0.1 / 1000.0  # 0.1 /km [1/m]
TURN_NOISE = 0.26 / 60.0  # 0.26 rad/min [rad/s]
DT = 6.0  # 0.1 min, the wind sample period [s]
WIND_FROM_DEG, WIND_KT = 250.0, 20.0
# Wind from 250 deg blows towards compass 70 deg: east = V sin 70, north = V cos 70.
W_DET = WIND_KT * KT * np.array([math.sin(math.radians(70.0)), math.cos(math.radians(70.0))])


def base_document(sigma_km_per_min=0.73, turn_noise=0.26, en_route=(), arrivals=None):
    doc = {
        "name": "test",
        "start_time": "20:00",
        "duration_min": 600,
        "domain_km": [-10_000, 10_000, -10_000, 10_000],
        "wind": {
            "sigma_km_per_min": sigma_km_per_min,
            "beta_per_km": 0.1,
            "sample_period_min": 0.1,
            "keyframes": [{"time": "20:00", "from_deg": WIND_FROM_DEG, "speed_kt": WIND_KT}],
        },
        "actuator_noise": {"turn_rate_std_rad_per_min": turn_noise},
        "en_route": list(en_route),
    }
    if arrivals is not None:
        doc["arrivals"] = arrivals
    return doc


def aircraft(callsign, east_km, north_km, heading_deg, speed_kt, altitude_ft=33000):
    return {
        "callsign": callsign,
        "type": "A320",
        "wake": "LARGE",
        "position_km": [east_km, north_km],
        "altitude_ft": altitude_ft,
        "heading_deg": heading_deg,
        "speed_kt": speed_kt,
    }


# Pair geometry: leader heads compass 90 (east) at 300 kt, follower sits d north of it heading
# compass 0 (north) at 250 kt. Pairs are 200 km apart, so exp(-beta * 200 km) = 2e-9: independent.
LEADER = (90.0, 300.0)
FOLLOWER = (0.0, 250.0)


def pair_grid(distances_km, pairs_per_distance):
    planes = []
    slot = 0
    for group, d in enumerate(distances_km):
        for k in range(pairs_per_distance):
            east, north = 200.0 * (slot % 15), 200.0 * (slot // 15)
            planes.append(aircraft(f"L{group}_{k}", east, north, *LEADER))
            planes.append(aircraft(f"F{group}_{k}", east, north + d, *FOLLOWER))
            slot += 1
    return planes


def yaw_of(compass_deg):
    return math.radians(90.0 - compass_deg)


def air_velocity(heading_deg, speed_kt):
    """Air velocity (east, north) [m/s] of a compass heading, computed from sin/cos of the compass
    angle."""
    c = math.radians(heading_deg)
    return speed_kt * KT * np.array([math.sin(c), math.cos(c)])


class OneStepSampler:
    """Runs many single physics steps of one Simulation from the same initial state.

    Before each step the positions and headings are put back to the initial ones, so every
    step draws a fresh stochastic wind at the initial geometry (physics step = sample period).
    """

    def __init__(self, doc, seed, physics_step=DT):
        self.sim = Simulation(
            scenario.parse_scenario(doc, seed=seed), seed=seed, physics_step=physics_step
        )
        self.p0 = self.sim.position.copy()
        self.h0 = self.sim.heading.copy()

    def run(self, n_steps, steps_per_sample=1):
        dp, dh = [], []
        for _ in range(n_steps):
            self.sim.position[:] = self.p0
            self.sim.heading[:] = self.h0
            for _ in range(steps_per_sample):
                self.sim.step()
            dp.append(self.sim.position[:, :2] - self.p0[:, :2])
            dh.append(engine.wrap_angle(self.sim.heading - self.h0))
        return np.array(dp), np.array(dh)  # (n_steps, n_aircraft, 2), (n_steps, n_aircraft)


def chi2_bounds(dof, n_tests, alpha=1e-3):
    return stats.chi2.ppf(alpha / (2 * n_tests), dof), stats.chi2.isf(alpha / (2 * n_tests), dof)


@pytest.fixture(scope="module")
def one_step_samples():
    """80 independent pairs (40 at d = 3 km, 40 at d = 30 km) x 200 repeated single steps (8000 per
    group).

    Four simulations (seeds) of 20 pairs each: fleets above ~128 aircraft make OpenBLAS thread its
    Cholesky factorisation, which is very slow on a loaded 2-core machine.
    """
    pairs = 10
    dp, dh, rates = [], [], []
    for seed in (314, 315, 316, 317):
        sampler = OneStepSampler(base_document(en_route=pair_grid([3.0, 30.0], pairs)), seed=seed)
        # leaders +0.01, followers -0.02 rad/s
        rate = np.where(np.arange(len(sampler.p0)) % 2 == 0, 0.01, -0.02)
        for callsign, r in zip(list(sampler.sim.callsigns), rate):
            sampler.sim.apply_command(Command(callsign, CommandType.TURN_RATE, turn_rate=float(r)))
        d_p, d_h = sampler.run(200)
        dp.append(d_p)
        dh.append(d_h)
        rates.append(rate)
    return {
        "pairs": pairs,
        "dp": dp,
        "dh": np.concatenate(dh, axis=1),
        "rates": np.concatenate(rates),
    }


def _group(samples, group, role):
    """Displacements (N, 2) of the leaders (role 0) or followers (role 1) of distance group
    ``group``."""
    pairs = samples["pairs"]
    start = 2 * pairs * group + role
    return np.concatenate(
        [dp[:, start : start + 2 * pairs : 2, :].reshape(-1, 2) for dp in samples["dp"]]
    )


def test_mean_one_step_displacement(one_step_samples):
    """Mean one-step displacement is dt (s (cos h, sin h) + w_det) per aircraft role (within 4
    SE)."""
    for group in (0, 1):
        for role, (heading, speed) in enumerate((LEADER, FOLLOWER)):
            dp = _group(one_step_samples, group, role)
            want = DT * (air_velocity(heading, speed) + W_DET)
            se = dp.std(axis=0, ddof=1) / math.sqrt(len(dp))
            assert np.all(np.abs(dp.mean(axis=0) - want) < 4 * se), (
                group,
                role,
                dp.mean(axis=0),
                want,
                se,
            )


def test_per_aircraft_displacement_covariance(one_step_samples):
    """Per-aircraft one-step displacement covariance is (dt sigma)^2 I.

    Each variance: sum((dp - mean)^2) / (dt sigma)^2 ~ chi2(N) with the closed-form mean; the
    east-north covariance: |z| < Bonferroni threshold. 2 groups x 2 roles x 3 statistics = 12
    tests.
    """
    v0 = (DT * SIGMA) ** 2
    n_tests = 12
    for group in (0, 1):
        for role, (heading, speed) in enumerate((LEADER, FOLLOWER)):
            dev = _group(one_step_samples, group, role) - DT * (
                air_velocity(heading, speed) + W_DET
            )
            lo, hi = chi2_bounds(len(dev), n_tests)
            for component in range(2):
                statistic = np.sum(dev[:, component] ** 2) / v0
                assert lo < statistic < hi, (group, role, component, statistic / len(dev))
            z = np.mean(dev[:, 0] * dev[:, 1]) / (v0 / math.sqrt(len(dev)))
            assert abs(z) < stats.norm.isf(1e-3 / (2 * n_tests)), (group, role, z)


@pytest.mark.parametrize("group, d_km", [(0, 3.0), (1, 30.0)])
def test_relative_displacement_covariance_eq_3_30(one_step_samples, group, d_km):
    """Relative one-step displacement of a pair d apart has covariance 2 (dt sigma)^2 (1 -
    exp(-beta d)) I.

    The relative mean is dt (v_air,1 - v_air,2) (the uniform deterministic wind cancels).
    Each component: sum((x - mu)^2) / v0 ~ chi2(N) two-sided; cross term z; 3 tests per distance.
    At 3 km the model variance is 0.26 of the independent-wind value 2 (dt sigma)^2, so a
    simulator drawing uncorrelated winds fails by a wide margin.
    """
    d = d_km * 1000.0
    v0 = 2 * (DT * SIGMA) ** 2 * (1 - math.exp(-BETA * d))
    assert wind.relative_displacement_covariance(d, SIGMA, BETA, DT) == pytest.approx(
        v0 * np.eye(2), rel=1e-12
    )
    rel = _group(one_step_samples, group, 0) - _group(one_step_samples, group, 1)
    mu = DT * (air_velocity(*LEADER) - air_velocity(*FOLLOWER))
    dev = rel - mu
    n_tests = 3
    lo, hi = chi2_bounds(len(dev), n_tests)
    for component in range(2):
        statistic = np.sum(dev[:, component] ** 2) / v0
        assert lo < statistic < hi, (d_km, component, statistic / len(dev))
    z = np.mean(dev[:, 0] * dev[:, 1]) / (v0 / math.sqrt(len(dev)))
    assert abs(z) < stats.norm.isf(1e-3 / (2 * n_tests))
    assert np.all(np.abs(dev.mean(axis=0)) < 4 * dev.std(axis=0, ddof=1) / math.sqrt(len(dev)))


def test_heading_change_mean_and_variance(one_step_samples):
    """One-step heading change is N(dt r, (dt sigma_a)^2) for the commanded turn rate r."""
    dh = one_step_samples["dh"]
    rates = one_step_samples["rates"]
    v0 = (DT * TURN_NOISE) ** 2
    for rate in (0.01, -0.02):
        x = dh[:, rates == rate].ravel()
        assert abs(x.mean() - DT * rate) < 4 * x.std(ddof=1) / math.sqrt(len(x))
        lo, hi = chi2_bounds(len(x), 2)
        assert lo < np.sum((x - DT * rate) ** 2) / v0 < hi


def test_wind_is_held_over_the_sample_period():
    """With physics step dt/3, the wind drawn at a sample boundary is held for three steps: the
    displacement over one sample period has variance (dt sigma)^2 (not 3 (dt/3 sigma)^2) per
    component, and the heading change variance is (dt sigma_a)^2. chi2 bounds, 3 tests."""
    doc = base_document(
        en_route=[aircraft(f"A{k}", 200.0 * k, 0.0, 90.0, 300.0) for k in range(40)]
    )
    sampler = OneStepSampler(doc, seed=5, physics_step=DT / 3)
    dp, dh = sampler.run(100, steps_per_sample=3)
    dev = dp.reshape(-1, 2) - DT * (air_velocity(90.0, 300.0) + W_DET)
    lo, hi = chi2_bounds(len(dev), 3)
    for component in range(2):
        assert lo < np.sum(dev[:, component] ** 2) / (DT * SIGMA) ** 2 < hi
    assert lo < np.sum(dh.ravel() ** 2) / (DT * TURN_NOISE) ** 2 < hi


# --------------------------------------------------------------------------- en-route commands
def quiet_sim(planes, physics_step=1.0, seed=0):
    """A simulation with no stochastic wind and no actuator noise (deterministic dynamics)."""
    doc = base_document(sigma_km_per_min=0.0, turn_noise=0.0, en_route=planes)
    return Simulation(
        scenario.parse_scenario(doc, seed=seed), seed=seed, physics_step=physics_step
    )


def test_turn_rate_command_changes_heading_rate():
    """After TURN_RATE r the heading grows by dt r per step and the position follows the Euler
    unicycle."""
    sim = quiet_sim([aircraft("A", 0, 0, 0.0, 300.0)], physics_step=2.0)
    rate = math.radians(2.0)
    sim.apply_command(Command("A", CommandType.TURN_RATE, turn_rate=rate))
    assert sim.mode[0] == FlightMode.CONTROL_HEADING
    heading, position = yaw_of(0.0), np.zeros(2)
    for _ in range(20):
        position = position + 2.0 * (
            300.0 * KT * np.array([math.cos(heading), math.sin(heading)]) + W_DET
        )
        heading += 2.0 * rate
        sim.step()
    assert sim.heading[0] == pytest.approx(engine.wrap_angle(heading), abs=1e-9)
    assert sim.position[0, :2] == pytest.approx(position, abs=1e-6)
    assert sim.turn_rate[0] == rate


@pytest.mark.parametrize(
    "start_deg, target_deg, direction", [(0.0, 100.0, -1), (350.0, 10.0, -1), (10.0, 300.0, +1)]
)
def test_heading_command_converges_at_standard_rate(start_deg, target_deg, direction):
    """HEADING turns the short way at the standard turn rate (1.5 deg/s) and captures the target
    exactly."""
    sim = quiet_sim([aircraft("A", 0, 0, start_deg, 300.0)], physics_step=1.0)
    sim.apply_command(Command("A", CommandType.HEADING, heading=yaw_of(target_deg)))
    rate = math.radians(1.5)
    # compass change, short way
    turn = math.radians(((target_deg - start_deg + 180.0) % 360.0) - 180.0)
    full_steps = int(abs(turn) // rate)
    for k in range(1, full_steps + 1):
        sim.step()
        assert sim.heading[0] == pytest.approx(
            engine.wrap_angle(yaw_of(start_deg) + direction * k * rate), abs=1e-9
        )
        assert sim.mode[0] == FlightMode.CONTROL_HEADING
    for _ in range(3):  # captured on the next (partial) step, then held
        sim.step()
        assert sim.heading[0] == pytest.approx(engine.wrap_angle(yaw_of(target_deg)), abs=1e-9)
        assert sim.turn_rate[0] == 0.0
        assert sim.mode[0] == FlightMode.CONTROL_SPEED


def test_speed_command():
    """SPEED sets the true airspeed used from the next step on."""
    sim = quiet_sim([aircraft("A", 0, 0, 90.0, 300.0)], physics_step=3.0)
    sim.apply_command(Command("A", CommandType.SPEED, airspeed=400 * KT))
    before = sim.position[0, :2].copy()
    sim.step()
    assert sim.airspeed[0] == 400 * KT
    assert sim.position[0, :2] - before == pytest.approx(
        3.0 * (air_velocity(90.0, 400.0) + W_DET), abs=1e-9
    )


@pytest.mark.parametrize("target_ft", [34_000.0, 31_500.0])
def test_altitude_command_climbs_at_vertical_rate(target_ft):
    """ALTITUDE changes altitude at 2000 ft/min and levels off exactly at the target, back in the
    lateral mode it was in (lateral navigation along its flight plan)."""
    sim = quiet_sim([aircraft("A", 0, 0, 90.0, 300.0, altitude_ft=33_000)], physics_step=1.0)
    sim.apply_command(Command("A", CommandType.ALTITUDE, altitude=target_ft * FT))
    assert sim.mode[0] == FlightMode.CONTROL_ALTITUDE
    rate = 2000 * FT / 60.0 * math.copysign(1.0, target_ft - 33_000.0)
    duration = abs(target_ft - 33_000.0) * FT / abs(rate)
    assert duration == pytest.approx(round(duration))
    for k in range(1, round(duration)):
        sim.step()
        assert sim.position[0, 2] == pytest.approx(33_000 * FT + k * rate, abs=1e-9)
        assert sim.mode[0] == FlightMode.CONTROL_ALTITUDE
    for _ in range(3):  # reaches the target on the last climbing step, then stays level
        sim.step()
        assert sim.position[0, 2] == pytest.approx(target_ft * FT, abs=1e-9)
        assert sim.mode[0] == FlightMode.LATERAL_NAVIGATION


def _state(sim):
    names = (
        "position",
        "heading",
        "airspeed",
        "turn_rate",
        "target_heading",
        "target_altitude",
        "mode",
    )
    return {n: getattr(sim, n).copy() for n in names}


@pytest.mark.parametrize(
    "command",
    [
        Command("A", CommandType.TURN_RATE, turn_rate=float("nan")),
        Command("A", CommandType.TURN_RATE, turn_rate=math.radians(3.5)),
        Command("A", CommandType.TURN_RATE, turn_rate=-math.radians(3.5)),
        Command("A", CommandType.HEADING, heading=float("nan")),
        Command("A", CommandType.HEADING, heading=float("inf")),
        Command("A", CommandType.SPEED, airspeed=float("nan")),
        Command("A", CommandType.SPEED, airspeed=90 * KT),
        Command("A", CommandType.SPEED, airspeed=530 * KT),
        Command("A", CommandType.ALTITUDE, altitude=float("nan")),
        Command("A", CommandType.ALTITUDE, altitude=-100.0),
        Command("A", CommandType.ALTITUDE, altitude=46_000 * FT),
        Command("A", CommandType.HOLD, holds=1, node="v4"),
        Command("A", 99),
        Command("NOBODY", CommandType.SPEED, airspeed=300 * KT),
    ],
    ids=lambda c: f"{c.callsign}-{c.command_type}",
)
def test_bad_en_route_commands_rejected_without_effect(command):
    """NaN, out-of-envelope, inapplicable commands and unknown callsigns raise CommandRejected;
    nothing changes."""
    sim = quiet_sim([aircraft("A", 0, 0, 90.0, 300.0)])
    # some state to preserve
    sim.apply_command(Command("A", CommandType.HEADING, heading=0.3))
    sim.step()
    before, accepted = _state(sim), sim.commands_accepted
    with pytest.raises(CommandRejected):
        sim.apply_command(command)
    after = _state(sim)
    for name in before:
        assert np.array_equal(before[name], after[name], equal_nan=True), name
    assert sim.commands_accepted == accepted


def test_envelope_limits_are_inclusive():
    """Commands exactly at the envelope limits (3 deg/s, 100 and 520 kt, 0 and 45000 ft) are
    obeyed."""
    sim = quiet_sim([aircraft("A", 0, 0, 90.0, 300.0)])
    for command in (
        Command("A", CommandType.TURN_RATE, turn_rate=math.radians(3.0)),
        Command("A", CommandType.SPEED, airspeed=100 * KT),
        Command("A", CommandType.SPEED, airspeed=520 * KT),
        Command("A", CommandType.ALTITUDE, altitude=0.0),
        Command("A", CommandType.ALTITUDE, altitude=45_000 * FT),
    ):
        sim.apply_command(command)
    assert sim.commands_accepted == 5


# --------------------------------------------------------------------------- arrivals
HOLDING_TIME = 180.0
# thesis section 5.4
LANDING_KT = {"HEAVY": 150.0, "B757": 130.0, "LARGE": 130.0, "SMALL": 90.0}
EDGES = {
    ("E", "M"): (20.0, 1.5),
    ("M", "R"): (10.0, 1.15),
    ("M", "R2"): (12.0, 1.15),
    ("E", "M2"): (25.0, 1.4),
    ("M2", "R"): (22.0, 1.2),
}


def arrival_sim(wake="HEAVY", entry_time="20:00:03", physics_step=7.0):
    graph = {
        "nodes_km": {"E": [-30, 0], "M": [-10, 0], "M2": [-20, 15], "R": [0, 0], "R2": [0, -3]},
        "runways": {"R": ["22L", "22R"], "R2": ["31L", "31R"]},
        "entry_nodes": ["E"],
        "edges": [
            {"from": a, "to": b, "length_km": length, "speed_factor": factor}
            for (a, b), (length, factor) in EDGES.items()
        ],
    }
    arrivals = {
        "holding_time_min": HOLDING_TIME / 60.0,
        "default_runway": "22L",
        "graph": graph,
        "aircraft": [
            {
                "callsign": "T1",
                "wake": wake,
                "type": "B772",
                "entry_node": "E",
                "entry_time": entry_time,
            }
        ],
    }
    doc = base_document(sigma_km_per_min=0.0, turn_noise=0.0, arrivals=arrivals)
    return Simulation(scenario.parse_scenario(doc, seed=0), seed=0, physics_step=physics_step)


def edge_time(edge, wake="HEAVY", speed=None):
    length, factor = EDGES[edge]
    return length * 1000.0 / (speed if speed is not None else LANDING_KT[wake] * KT * factor)


def run_until_landed(sim, limit=20_000):
    for _ in range(limit):
        if sim.landings:
            return sim.landings[0]
        sim.step()
    raise AssertionError("no landing")


def step_to(sim, time):
    while sim.time < time - 1e-9:
        sim.step()


@pytest.mark.parametrize("wake", ["HEAVY", "B757", "LARGE", "SMALL"])
def test_arrival_lands_at_entry_time_plus_edge_times(wake):
    """An arrival lands at entry_time + sum(length / (landing speed x speed factor)) along the
    shortest route, node-crossing times interpolated inside a 7 s physics step (to 1e-6 s)."""
    sim = arrival_sim(wake)
    entry = 20 * 3600 + 3.0
    landing = run_until_landed(sim)
    t_merge = entry + edge_time(("E", "M"), wake)
    assert landing.time == pytest.approx(t_merge + edge_time(("M", "R"), wake), abs=1e-6)
    assert landing.runway == "22L" and landing.callsign == "T1" and landing.entry_time == entry
    arrival = sim.arrivals[0]
    assert arrival.route == ["E", "M", "R"]
    assert arrival.node_times["M"] == pytest.approx(t_merge, abs=1e-6)


def test_hold_at_merge_delays_landing_by_holding_time():
    """One holding pattern at the merge fix delays the landing by exactly holding_time (180 s)."""
    sim = arrival_sim()
    sim.step()
    sim.apply_command(Command("T1", CommandType.HOLD, holds=1, node="M"))
    landing = run_until_landed(sim)
    nominal = 72003.0 + edge_time(("E", "M")) + edge_time(("M", "R"))
    assert landing.time == pytest.approx(nominal + HOLDING_TIME, abs=1e-6)


def test_hold_at_entry_while_at_node():
    """An arrival entering exactly on a step boundary can be held at its entry fix: +2 patterns =
    +360 s."""
    sim = arrival_sim(entry_time="20:00")
    sim.apply_command(Command("T1", CommandType.HOLD, holds=2, node="E"))
    landing = run_until_landed(sim)
    assert landing.time == pytest.approx(
        72000.0 + 2 * HOLDING_TIME + edge_time(("E", "M")) + edge_time(("M", "R")), abs=1e-6
    )


def test_speed_at_node_changes_following_edge_time():
    """SPEED v at the merge fix makes the M->R edge take length / v; the first edge is
    unchanged."""
    sim = arrival_sim()
    sim.step()
    v = 0.8 * 150 * KT * 1.15
    sim.apply_command(Command("T1", CommandType.SPEED, airspeed=v, node="M"))
    landing = run_until_landed(sim)
    assert landing.time == pytest.approx(
        72003.0 + edge_time(("E", "M")) + edge_time(("M", "R"), speed=v), abs=1e-6
    )


def test_speed_now_changes_rest_of_current_edge():
    """SPEED without a node changes the current edge's speed from the command time on."""
    sim = arrival_sim()
    step_to(sim, 72000.0 + 70.0)
    assert sim.time == 72070.0
    v0, v = 150 * KT * 1.5, 1.2 * 150 * KT * 1.5
    done = v0 * (sim.time - 72003.0)
    sim.apply_command(Command("T1", CommandType.SPEED, airspeed=v))
    landing = run_until_landed(sim)
    merge = 72070.0 + (20_000.0 - done) / v
    assert sim.arrivals[0].node_times["M"] == pytest.approx(merge, abs=1e-6)
    assert landing.time == pytest.approx(merge + edge_time(("M", "R")), abs=1e-6)


def test_route_command_reroutes_to_other_runway():
    """ROUTE (M, R2) sends the arrival to runway node R2, lands on its first designator 31L."""
    sim = arrival_sim()
    sim.step()
    sim.apply_command(Command("T1", CommandType.ROUTE, route=("M", "R2")))
    landing = run_until_landed(sim)
    assert landing.runway == "31L"
    assert landing.time == pytest.approx(
        72003.0 + edge_time(("E", "M")) + edge_time(("M", "R2")), abs=1e-6
    )


def test_runway_command_reroutes_by_shortest_path():
    """RUNWAY 31R reroutes via the shortest path to the 31L/R node and lands on 31R."""
    sim = arrival_sim()
    sim.step()
    sim.apply_command(Command("T1", CommandType.RUNWAY, runway="31R"))
    assert sim.arrivals[0].route == ["E", "M", "R2"]
    landing = run_until_landed(sim)
    assert landing.runway == "31R"
    assert landing.time == pytest.approx(
        72003.0 + edge_time(("E", "M")) + edge_time(("M", "R2")), abs=1e-6
    )


def _arrival_state(sim):
    a = sim.arrivals[0]
    return copy.deepcopy(
        {
            k: getattr(a, k)
            for k in (
                "route",
                "runway",
                "leg",
                "progress",
                "speed",
                "hold_remaining",
                "holds_at",
                "speed_at",
            )
        }
    )


@pytest.mark.parametrize(
    "command",
    [
        # already passed (entered mid-step)
        Command("T1", CommandType.HOLD, holds=1, node="E"),
        Command("T1", CommandType.HOLD, holds=1, node="R"),  # runway node
        Command("T1", CommandType.HOLD, holds=11, node="M"),  # beyond max_holds = 10
        Command("T1", CommandType.HOLD, holds=-1, node="M"),
        Command("T1", CommandType.SPEED, airspeed=float("nan")),
        # below 0.7 nominal
        Command("T1", CommandType.SPEED, airspeed=0.6 * 150 * KT * 1.15, node="M"),
        # above 1.3 nominal
        Command("T1", CommandType.SPEED, airspeed=1.4 * 150 * KT * 1.5),
        # not on the route
        Command("T1", CommandType.SPEED, airspeed=150 * KT, node="M2"),
        Command("T1", CommandType.ROUTE, route=("M2", "R")),  # does not start at the next node
        Command("T1", CommandType.ROUTE, route=("M",)),  # does not end at a runway
        Command("T1", CommandType.ROUTE, route=("M", "R", "R2")),  # no such edge
        Command("T1", CommandType.ROUTE, route=()),
        Command("T1", CommandType.RUNWAY, runway="04L"),
        Command("T1", CommandType.TURN_RATE, turn_rate=0.01),
    ],
    ids=lambda c: f"{c.command_type}-{c.node or c.route or c.runway or c.airspeed or c.holds}",
)
def test_bad_arrival_commands_rejected_without_effect(command):
    """Bad arrival commands raise CommandRejected and leave the arrival's state unchanged."""
    sim = arrival_sim()
    sim.step()
    before = _arrival_state(sim)
    with pytest.raises(CommandRejected):
        sim.apply_command(command)
    assert _arrival_state(sim) == before


def test_runway_without_route_rejected():
    """On the final edge to R, a RUNWAY 31L command has no route from R to R2 and is rejected."""
    sim = arrival_sim()
    step_to(sim, 72003.0 + edge_time(("E", "M")) + 10.0)
    assert sim.arrivals[0].leg == 1
    before = _arrival_state(sim)
    with pytest.raises(CommandRejected):
        sim.apply_command(Command("T1", CommandType.RUNWAY, runway="31L"))
    assert _arrival_state(sim) == before


def _trajectory(seed: int, steps: int = 300) -> np.ndarray:
    from atm_common.scenario import default_scenario
    from atm_sim import Simulation

    sim = Simulation(default_scenario(seed=seed), seed=seed)
    for _ in range(steps):
        sim.step()
    return np.array([s.position for s in sim.snapshot()])


@pytest.mark.slow
def test_same_seed_same_run_other_seed_other_run():
    """The run is a function of the seed: equal seeds give equal states, another seed differs."""
    first, again, other = _trajectory(5), _trajectory(5), _trajectory(6)
    assert np.array_equal(first, again)
    assert first.shape != other.shape or not np.allclose(first, other)


def test_commands_for_an_arrival_not_yet_entered_apply_at_entry():
    """Holds at the entry fix and a runway given before the aircraft enters: it enters, holds
    twice (360 s) at its entry fix, then lands on the commanded runway's node at the matching time.
    """
    sim = arrival_sim(entry_time="20:00:03")
    assert sim.arrivals == []
    sim.apply_command(Command("T1", CommandType.HOLD, holds=2, node="E"))
    sim.apply_command(Command("T1", CommandType.RUNWAY, runway="31R"))
    with pytest.raises(CommandRejected):
        sim.apply_command(Command("T1", CommandType.RUNWAY, runway="09X"))
    landing = run_until_landed(sim)
    expected = 72003.0 + 2 * HOLDING_TIME + edge_time(("E", "M")) + edge_time(("M", "R2"))
    assert landing.time == pytest.approx(expected, abs=1e-6)
    assert landing.runway == "31R"
