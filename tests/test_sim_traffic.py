"""Arrival traffic generation (thesis section 5.4), the default scenario's design, scenario
validation and unit conversions, against independent computations.

Statistical tolerances: chi-square goodness-of-fit (scipy.stats.chisquare) and KS tests with
p > 1e-3 at fixed seeds.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import yaml
from scipy import stats

from atm_common import airspace, scenario, units
from atm_common.airspace import WakeCategory, generate_arrivals
from atm_sim.engine import Simulation

pytestmark = pytest.mark.unit

KT = 1852.0 / 3600.0
FT = 0.3048
THESIS_TYPE_P = {"HEAVY": 0.390, "B757": 0.066, "LARGE": 0.179, "SMALL": 0.365}


# --------------------------------------------------------------------------- arrival generation
@pytest.fixture(scope="module")
def big_sample():
    """20000 arrivals in 8 intervals of 15 min (2500 each) from 20:00, JFK type mix, 3 entry
    fixes."""
    counts = [2500, 2400, 2600, 2500, 2500, 2450, 2550, 2500]
    specs = generate_arrivals(
        counts,
        900.0,
        72000.0,
        airspace.JFK_TYPE_PROBABILITIES,
        ("v1", "v2", "v3"),
        np.random.default_rng(2009),
    )
    return counts, specs


def test_type_probabilities_are_the_thesis_values():
    """JFK_TYPE_PROBABILITIES are {Heavy 0.390, B757 0.066, Large 0.179, Small 0.365} (section
    5.4)."""
    assert {c.name: p for c, p in airspace.JFK_TYPE_PROBABILITIES.items()} == THESIS_TYPE_P
    assert {c.name: v / KT for c, v in airspace.LANDING_SPEED.items()} == pytest.approx(
        {"HEAVY": 150.0, "B757": 130.0, "LARGE": 130.0, "SMALL": 90.0}
    )


@pytest.mark.slow
def test_wake_category_frequencies_chi_square(big_sample):
    """Wake categories of 20000 arrivals fit {0.390, 0.066, 0.179, 0.365} (chi-square, p >
    1e-3)."""
    _, specs = big_sample
    names = list(THESIS_TYPE_P)
    observed = np.array([sum(s.wake_category.name == n for s in specs) for n in names])
    expected = len(specs) * np.array([THESIS_TYPE_P[n] for n in names])
    assert stats.chisquare(observed, expected).pvalue > 1e-3, (observed, expected)
    for spec in specs:
        assert spec.icao_type == airspace.REPRESENTATIVE_TYPE[spec.wake_category]


@pytest.mark.slow
def test_entry_fixes_uniform_chi_square(big_sample):
    """Entry fixes are uniform over v1, v2, v3 (chi-square, p > 1e-3)."""
    _, specs = big_sample
    observed = np.array([sum(s.entry_node == n for s in specs) for n in ("v1", "v2", "v3")])
    assert observed.sum() == len(specs)
    assert stats.chisquare(observed).pvalue > 1e-3, observed


@pytest.mark.slow
def test_counts_per_interval_exact_and_times_uniform(big_sample):
    """Exactly counts[i] arrivals fall in interval i, all inside [start, start + 8 x 900 s), sorted
    by time, and positions within an interval are U[0, 1) (KS, p > 1e-3). Callsigns numbered in
    time order.
    """
    counts, specs = big_sample
    times = np.array([s.entry_time for s in specs])
    assert np.all(np.diff(times) >= 0)
    assert np.all((times >= 72000.0) & (times < 72000.0 + 900.0 * len(counts)))
    index = np.floor((times - 72000.0) / 900.0).astype(int)
    assert np.bincount(index, minlength=len(counts)).tolist() == counts
    fraction = (times - 72000.0) / 900.0 - index
    assert stats.kstest(fraction, "uniform").pvalue > 1e-3
    assert [s.callsign for s in specs[:3]] == ["ARR001", "ARR002", "ARR003"]
    assert len({s.callsign for s in specs}) == len(specs)


def test_generate_arrivals_validation():
    """Probabilities must sum to 1 and be non-negative, counts non-negative, entry nodes
    present."""
    rng = np.random.default_rng(0)
    with pytest.raises(ValueError):
        generate_arrivals(
            [3], 900.0, 0.0, {WakeCategory.HEAVY: 0.5, WakeCategory.SMALL: 0.4}, ("v1",), rng
        )
    with pytest.raises(ValueError):
        generate_arrivals(
            [3], 900.0, 0.0, {WakeCategory.HEAVY: 1.2, WakeCategory.SMALL: -0.2}, ("v1",), rng
        )
    with pytest.raises(ValueError):
        generate_arrivals([-1], 900.0, 0.0, airspace.JFK_TYPE_PROBABILITIES, ("v1",), rng)
    with pytest.raises(ValueError):
        generate_arrivals([1], 900.0, 0.0, airspace.JFK_TYPE_PROBABILITIES, (), rng)


# --------------------------------------------------------------------------- default scenario
def default_document():
    return yaml.safe_load(scenario.default_scenario_path().read_text())


def test_default_scenario_arrivals():
    """default_scenario() has the 85 arrivals of section 5.4 between 20:00 and 22:00 from v1-v3,
    sorted, the same for the same seed and different for another seed."""
    s = scenario.default_scenario(seed=0)
    arrivals = s.arrivals.aircraft
    assert len(arrivals) == 85
    times = [a.entry_time for a in arrivals]
    assert times == sorted(times)
    assert 72000.0 <= times[0] and times[-1] < 79200.0
    assert {a.entry_node for a in arrivals} <= {"v1", "v2", "v3"}
    assert [a.entry_time for a in scenario.default_scenario(seed=0).arrivals.aircraft] == times
    assert [a.entry_time for a in scenario.default_scenario(seed=1).arrivals.aircraft] != times
    assert s.start_time == 72000.0 and s.duration == 7200.0
    assert s.arrivals.default_runway == "22L"
    assert s.arrivals.graph.runways == {"v7": ("22L", "22R"), "v8": ("31L", "31R")}


@pytest.fixture(scope="module")
def quiet_default_tracks():
    """Default scenario with wind sigma and actuator noise set to 0, no commands, 6 s steps:
    the track (time -> ENU position) of every en-route aircraft."""
    doc = default_document()
    doc["wind"]["sigma_km_per_min"] = 0.0
    doc["actuator_noise"]["turn_rate_std_rad_per_min"] = 0.0
    doc.pop("arrivals")  # not needed here; keeps the run short
    sim = Simulation(scenario.parse_scenario(doc), seed=0, physics_step=6.0)
    tracks: dict[str, dict[float, np.ndarray]] = {}
    while not sim.finished:
        for callsign, position in zip(sim.callsigns, sim.position):
            tracks.setdefault(callsign, {})[sim.time] = position.copy()
        sim.step()
    return doc, tracks


SEPARATION = 9260.0  # [m] 5 nmi, the en-route standard
SAME_LEVEL = 300.0  # [m] closer vertically: the same flight level
DESIGNED_PAIRS = {
    ("AAL101", "UAL202"): "KARLO",
    ("DAL303", "JBU404"): "RIDGE",
    ("AAL606", "SWA505"): "VIPER",
}


def test_default_scenario_flies_jets_on_routes():
    """Every en-route aircraft of the default flies 420-490 kt true airspeed at FL290-FL390
    along a route of at least three named waypoints of the file's waypoint mapping."""
    doc = default_document()
    assert len(doc["en_route"]) == 9
    for aircraft in doc["en_route"]:
        assert 420 <= aircraft["speed_kt"] <= 490, aircraft["callsign"]
        assert 29000 <= aircraft["altitude_ft"] <= 39000, aircraft["callsign"]
        assert len(aircraft["route"]) >= 3 and set(aircraft["route"]) <= set(doc["waypoints"]), (
            aircraft["callsign"]
        )


def wind_triangle_ground_speed(airspeed, course_deg, wind_kt):
    """Ground speed [kt] holding compass course ``course_deg`` at ``airspeed`` [kt] in wind (east,
    north) [kt]."""
    u = np.array([math.sin(math.radians(course_deg)), math.cos(math.radians(course_deg))])
    along, across = float(wind_kt @ u), float(wind_kt[0] * u[1] - wind_kt[1] * u[0])
    return math.sqrt(airspeed**2 - across**2) + along


def time_to_fix(doc, aircraft, fix):
    """Sim time [s] the aircraft reaches waypoint ``fix`` flying its route's legs at the
    wind-triangle ground speed of the YAML wind (hand interpolation, 1 s steps), legs straight (no
    course change before
    ``fix``)."""
    points = [np.array(aircraft["position_km"], dtype=float)]
    for name in aircraft["route"]:
        points.append(np.array(doc["waypoints"][name], dtype=float))
        if name == fix:
            break
    start = units.parse_clock(aircraft.get("spawn", doc["start_time"]))
    t, to_go = (
        start,
        sum(float(np.linalg.norm(b - a)) for a, b in zip(points, points[1:])) * 1000.0,
    )
    offset = points[-1] - points[0]
    course = math.degrees(math.atan2(offset[0], offset[1]))
    while to_go > 0:
        to_go -= wind_triangle_ground_speed(aircraft["speed_kt"], course, wind_at(doc, t)) * KT
        t += 1.0
    return t


@pytest.mark.slow
def test_default_scenario_conflicts_meet_at_their_fix(quiet_default_tracks):
    """The three designed same-level pairs fly to a common fix on straight legs and reach it at the
    same time 10-20 min after they appear (wind-triangle prediction from the YAML, independent of
    the engine); in the
    noise-free simulation they come closer than 5 km (less than the 5 nmi separation) at that time.
    """
    doc, tracks = quiet_default_tracks
    specs = {a["callsign"]: a for a in doc["en_route"]}
    for (a, b), fix in DESIGNED_PAIRS.items():
        assert specs[a]["altitude_ft"] == specs[b]["altitude_ft"]
        assert fix in specs[a]["route"] and fix in specs[b]["route"]
        t_a, t_b = time_to_fix(doc, specs[a], fix), time_to_fix(doc, specs[b], fix)
        spawn = max(units.parse_clock(specs[c].get("spawn", doc["start_time"])) for c in (a, b))
        assert abs(t_a - t_b) < 10.0, (a, b, t_a, t_b)
        assert 600.0 <= t_a - spawn <= 1200.0, (a, b, t_a - spawn)
        common = sorted(set(tracks[a]) & set(tracks[b]))
        distance, when = min(
            (float(np.hypot(*(tracks[a][t][:2] - tracks[b][t][:2]))), t) for t in common
        )
        assert distance < 5000.0, (a, b, distance)
        assert abs(when - t_a) < 30.0, (a, b, when, t_a)


@pytest.mark.slow
def test_default_scenario_other_traffic_stays_separated(quiet_default_tracks):
    """Apart from the designed pairs, no two en-route aircraft at the same level come within 5
    nmi in the noise-free run; FDX707 shares a conflicting pair's level (FL310) and stays clear
    of it."""
    doc, tracks = quiet_default_tracks
    names = sorted(tracks)
    levels = {c: tracks[c][min(tracks[c])][2] for c in names}
    assert any(levels["FDX707"] == levels[c] for c in names if c != "FDX707")
    for i, a in enumerate(names):
        for b in names[i + 1 :]:
            if (a, b) in DESIGNED_PAIRS:
                continue
            common = [
                t
                for t in set(tracks[a]) & set(tracks[b])
                if abs(tracks[a][t][2] - tracks[b][t][2]) < SAME_LEVEL
            ]
            if common:
                closest = min(
                    float(np.hypot(*(tracks[a][t][:2] - tracks[b][t][:2]))) for t in common
                )
                assert closest > SEPARATION, (a, b, closest)


def test_thesis_conflicts_scenario_keeps_the_162_kt_encounters():
    """The embedded scenario ``thesis_conflicts`` holds the thesis's encounters: eight aircraft at
    5 km/min (162 kt) or the two clear ones, AFR001 as in the default, no arrivals; its three
    same-level pairs come
    closer than the thesis's 5 km in the noise-free run (each aircraft holding its initial track).
    """
    s = scenario.load_scenario("thesis_conflicts")
    assert s.name == "thesis_conflicts" and s.arrivals is None
    speeds = {a.callsign: a.airspeed / KT for a in s.en_route}
    assert [c for c, v in speeds.items() if v == pytest.approx(162.0)] == [
        "AAL101",
        "UAL202",
        "DAL303",
        "JBU404",
        "SWA505",
        "AAL606",
    ]
    doc = yaml.safe_load(scenario.embedded_scenario_path("thesis_conflicts").read_text())
    doc["wind"]["sigma_km_per_min"] = 0.0
    doc["actuator_noise"]["turn_rate_std_rad_per_min"] = 0.0
    sim = Simulation(scenario.parse_scenario(doc), seed=0, physics_step=6.0)
    closest: dict[tuple[str, str], float] = {}
    while not sim.finished:
        for i, a in enumerate(sim.callsigns):
            for j in range(i + 1, len(sim.callsigns)):
                if abs(sim.position[i, 2] - sim.position[j, 2]) < SAME_LEVEL:
                    key = tuple(sorted((a, sim.callsigns[j])))
                    distance = float(np.hypot(*(sim.position[i, :2] - sim.position[j, :2])))
                    closest[key] = min(closest.get(key, math.inf), distance)
        sim.step()
    for pair in (("AAL101", "UAL202"), ("DAL303", "JBU404"), ("AAL606", "SWA505")):
        assert closest[pair] < 5000.0, (pair, closest[pair])


def test_embedded_scenarios_by_name(tmp_path, monkeypatch):
    """load_scenario takes an embedded scenario's name or a path; an existing file of that name
    wins; an unknown name is a ScenarioError listing the embedded ones."""
    assert {"default", "thesis_conflicts"} <= set(scenario.embedded_scenario_names())
    by_name, default = scenario.load_scenario("default"), scenario.default_scenario()
    assert [a.callsign for a in by_name.en_route] == [a.callsign for a in default.en_route]
    assert np.array_equal(
        [a.position for a in by_name.en_route], [a.position for a in default.en_route]
    )
    assert by_name.source == default.source == str(scenario.default_scenario_path())
    assert scenario.load_scenario("").name == "default"
    with pytest.raises(scenario.ScenarioError) as info:
        scenario.load_scenario("no_such_scenario")
    assert "no_such_scenario" in str(info.value)
    monkeypatch.chdir(tmp_path)
    (tmp_path / "thesis_conflicts").write_text("name: local\nduration_min: 1\n")
    assert scenario.load_scenario("thesis_conflicts").name == "local"


def small_document(en_route, waypoints=None):
    doc = {
        "name": "plans",
        "start_time": "10:00",
        "duration_min": 10,
        "domain_km": [-100, 100, -50, 50],
        "en_route": en_route,
    }
    if waypoints is not None:
        doc["waypoints"] = waypoints
    return doc


@pytest.mark.parametrize(
    "start_km, heading_deg, exit_km",
    [
        ([0, 0], 45.0, [50, 50]),
        ([10, 20], 270.0, [-100, 20]),
        ([10, 20], 180.0, [10, -50]),
        ([-90, 0], 80.0, [100, 0 + 190 / math.tan(math.radians(80.0))]),
        ([0, 0], 0.0, [0, 50]),
    ],
)
def test_aircraft_without_route_gets_an_exit_waypoint(start_km, heading_deg, exit_km):
    """Without a route, the flight plan is one waypoint <CALLSIGN>X where the initial heading meets
    the domain boundary (straight-line geometry by hand); requested level and speed default to the
    initial ones."""
    s = scenario.parse_scenario(
        small_document(
            [
                {
                    "callsign": "ABC1",
                    "position_km": start_km,
                    "altitude_ft": 35000,
                    "heading_deg": heading_deg,
                    "speed_kt": 450,
                }
            ]
        )
    )
    ((name, position),) = s.en_route[0].route
    assert name == "ABC1X"
    assert position == pytest.approx(1000.0 * np.array(exit_km), abs=1e-6)
    assert s.en_route[0].requested_altitude == pytest.approx(35000 * FT)
    assert s.en_route[0].requested_speed == pytest.approx(450 * KT)


def test_route_over_named_waypoints():
    """A route's names resolve to the mapping's positions in flying order; without heading_deg the
    aircraft starts on course to its first waypoint; requested level and speed are converted from
    ft and kt.
    """
    waypoints = {"ALPHA": [30, 40], "BRAVO": [60, 0], 123: [-20, -20]}
    s = scenario.parse_scenario(
        small_document(
            [
                {
                    "callsign": "R1",
                    "position_km": [0, 0],
                    "altitude_ft": 33000,
                    "speed_kt": 440,
                    "route": ["ALPHA", "BRAVO", 123],
                    "requested_altitude_ft": 37000,
                    "requested_speed_kt": 460,
                },
            ],
            waypoints,
        )
    )
    spec = s.en_route[0]
    assert [name for name, _ in spec.route] == ["ALPHA", "BRAVO", "123"]
    assert np.array([p for _, p in spec.route]) == pytest.approx(
        1000.0 * np.array([[30, 40], [60, 0], [-20, -20]])
    )
    assert spec.heading == pytest.approx(math.atan2(40, 30))
    assert spec.requested_altitude == pytest.approx(
        37000 * FT
    ) and spec.requested_speed == pytest.approx(460 * KT)
    assert set(s.waypoints) == {"ALPHA", "BRAVO", "123"}


def test_every_shipped_scenario_still_loads():
    """Every scenario file of the package and of tests/data loads, and every en-route aircraft has
    a route."""
    import pathlib

    files = [scenario.embedded_scenario_path(n) for n in scenario.embedded_scenario_names()]
    files += sorted((pathlib.Path(__file__).parent / "data").glob("*.yaml"))
    assert len(files) >= 3
    for path in files:
        s = scenario.load_scenario(path)
        assert all(len(a.route) >= 1 for a in s.en_route), path


@pytest.mark.slow
def test_storm_cell_blocks_afr001(quiet_default_tracks):
    """AFR001, flying straight, enters cell 1's protected region: the nominal ellipse (YAML centre
    drifting with drift_kt, no rotation) inflated by protected_radius_km, i.e. its distance to the
    ellipse (computed from a dense boundary sampling) falls below the protected radius while at the
    cell's altitude.
    """
    doc, tracks = quiet_default_tracks
    cell = doc["weather"]["cells"][0]
    afr = next(a for a in doc["en_route"] if a["callsign"] == "AFR001")
    assert afr["altitude_ft"] == cell["altitude_ft"]
    a, b = (1000.0 * x for x in cell["semi_axes_km"])
    phi = math.radians(90.0 - cell["orientation_deg"])  # compass -> ENU
    axes = np.array([[math.cos(phi), -math.sin(phi)], [math.sin(phi), math.cos(phi)]])
    s = np.linspace(0.0, 2 * math.pi, 20_000, endpoint=False)
    # relative to the centre
    boundary = (axes @ np.stack([a * np.cos(s), b * np.sin(s)])).T
    m = axes @ np.diag([1 / a**2, 1 / b**2]) @ axes.T
    c0 = 1000.0 * np.array(cell["center_km"], dtype=float)
    drift = KT * np.array(cell["drift_kt"], dtype=float)
    radius = 1000.0 * cell["protected_radius_km"]
    closest = math.inf
    for time, position in tracks["AFR001"].items():
        offset = position[:2] - (c0 + drift * (time - 72000.0))
        inside = offset @ m @ offset <= 1.0
        distance = 0.0 if inside else float(np.min(np.hypot(*(boundary - offset).T)))
        closest = min(closest, distance)
    assert closest < radius, closest


def wind_at(doc, clock):
    """Deterministic (uniform) wind [kt] (east, north) from the YAML keyframes, interpolating
    vectors."""
    frames = doc["wind"]["keyframes"]
    times = [units.parse_clock(f["time"]) for f in frames]
    vectors = [
        f["speed_kt"]
        * np.array(
            [
                math.sin(math.radians(f["from_deg"] + 180.0)),
                math.cos(math.radians(f["from_deg"] + 180.0)),
            ]
        )
        for f in frames
    ]
    t = units.parse_clock(clock) if isinstance(clock, str) else clock
    if t <= times[0]:
        return vectors[0]
    for (t0, v0), (t1, v1) in zip(zip(times, vectors), zip(times[1:], vectors[1:])):
        if t <= t1:
            w = (t - t0) / (t1 - t0)
            return (1 - w) * v0 + w * v1
    return vectors[-1]


def tail_and_cross(wind_kt, landing_compass):
    """Tailwind (along the landing direction) and crosswind magnitude [kt]."""
    u = np.array(
        [math.sin(math.radians(landing_compass)), math.cos(math.radians(landing_compass))]
    )
    return float(wind_kt @ u), abs(float(wind_kt[0] * u[1] - wind_kt[1] * u[0]))


def test_runway_winds_force_a_configuration_switch():
    """Runways 22L/R (landing 220 deg): tailwind < 8 kt at 20:00, > 8 kt by 21:10; 31L/R (310 deg):
    tailwind < 8 kt and crosswind < 20 kt every minute of 20:00-22:00 (thesis section 5.4
    thresholds). The scenario's
    wind model at the airport agrees with the hand interpolation of the YAML keyframes."""
    doc = default_document()
    s = scenario.parse_scenario(doc)
    airport = np.array([[0.0, 0.0]])
    assert tail_and_cross(wind_at(doc, "20:00"), 220.0)[0] < 8.0
    assert tail_and_cross(wind_at(doc, "21:10"), 220.0)[0] > 8.0
    for minute in range(0, 121):
        t = 72000.0 + 60.0 * minute
        w = wind_at(doc, t)
        assert s.wind.deterministic(airport, t)[0] / KT == pytest.approx(w, abs=1e-9)
        tail, cross = tail_and_cross(w, 310.0)
        assert tail < 8.0 and cross < 20.0, (minute, tail, cross)


# --------------------------------------------------------------------------- bad scenario
# documents
def _edit(path_and_value):
    doc = default_document()
    path, value = path_and_value
    target = doc
    for key in path[:-1]:
        target = target[key]
    if value is KeyError:
        del target[path[-1]]
    else:
        target[path[-1]] = value
    return doc


@pytest.mark.parametrize(
    "edit, fragments",
    [
        ((("duration_min",), KeyError), ["duration_min", "required"]),
        ((("duration_min",), -5), ["duration_min"]),
        ((("en_route", 0, "speed_kt"), float("nan")), ["en_route[0]", "speed_kt", "finite"]),
        ((("en_route", 2, "position_km"), [1.0, float("nan")]), ["en_route[2]", "position_km"]),
        ((("wind", "sigma_km_per_min"), float("nan")), ["wind", "sigma_km_per_min"]),
        ((("en_route", 1, "wake"), "JUMBO"), ["en_route[1]", "JUMBO"]),
        (
            (("arrivals", "traffic", "type_probabilities"), {"HEAVY": 0.5, "SUPER": 0.5}),
            ["arrivals.traffic", "SUPER"],
        ),
        ((("arrivals", "graph", "edges", 3, "to"), "v99"), ["arrivals.graph.edges[3]", "v99"]),
        ((("arrivals", "graph", "entry_nodes"), ["v1", "nowhere"]), ["arrivals.graph", "nowhere"]),
        (
            (
                ("arrivals", "aircraft"),
                [{"callsign": "X1", "entry_node": "v42", "entry_time": "20:30"}],
            ),
            ["arrivals.aircraft[0]", "v42"],
        ),
        ((("arrivals", "default_runway"), "04L"), ["default_runway", "04L"]),
        ((("weather", "cells", 0, "semi_axes_km"), [21.1, -7.2]), ["weather.cells[0]"]),
        ((("wind", "keyframes", 1, "time"), "20:xx"), ["wind.keyframes[1]"]),
        ((("start_time",), "8 pm"), ["start_time"]),
        # Gaps fixed in scenario.py alongside these tests (they used to escape as
        # KeyError/ValueError
        # or pass):
        (
            (("arrivals", "aircraft"), [{"entry_node": "v1", "entry_time": "20:30"}]),
            ["arrivals.aircraft[0]", "callsign"],
        ),
        ((("arrivals", "holding_time_min"), -3), ["arrivals", "holding_time_min"]),
        ((("en_route", 8, "mass_kg"), float("nan")), ["en_route[8]", "mass_kg"]),
        (
            (("wind", "keyframes"), [{"time": "20:00", "east_kt": ["fast"]}]),
            ["wind.keyframes[0]", "east_kt"],
        ),
        (
            (("weather", "cells", 0, "center_noise_km2_per_min"), "big"),
            ["weather.cells[0]", "center_noise_km2_per_min"],
        ),
        # Flight plans: waypoints and routes.
        ((("waypoints", "KARLO"), [-350.0, float("nan")]), ["waypoints.KARLO"]),
        ((("waypoints", ""), [0.0, 0.0]), ["waypoints", "empty"]),
        ((("waypoints",), [[0.0, 0.0]]), ["waypoints", "mapping"]),
        ((("en_route", 0, "route"), ["LUMAS", "NOWHERE"]), ["en_route[0].route[1]", "NOWHERE"]),
        ((("en_route", 1, "route"), ["OSKAR", ""]), ["en_route[1].route[1]", "empty"]),
        ((("en_route", 1, "route"), ["OSKAR", None]), ["en_route[1].route[1]", "empty"]),
        ((("en_route", 2, "route"), []), ["en_route[2]", "route"]),
        ((("en_route", 2, "route"), "SABLE"), ["en_route[2]", "route"]),
        ((("en_route", 3, "route"), ["VEGAS", "VEGAS"]), ["en_route[3].route[1]", "repeats"]),
        (
            (("en_route", 4, "requested_speed_kt"), float("nan")),
            ["en_route[4]", "requested_speed_kt"],
        ),
        (
            (("en_route", 5, "requested_altitude_ft"), "high"),
            ["en_route[5]", "requested_altitude_ft"],
        ),
        ((("en_route", 6, "heading_deg"), float("nan")), ["en_route[6]", "heading_deg"]),
        ((("en_route", 7, "callsign"), " "), ["en_route[7]", "callsign"]),
    ],
)
def test_bad_documents_raise_scenario_error_naming_the_place(edit, fragments):
    """Broken scenario documents raise ScenarioError whose message names the offending key or
    section."""
    with pytest.raises(scenario.ScenarioError) as info:
        scenario.parse_scenario(_edit(edit))
    message = str(info.value)
    for fragment in fragments:
        assert fragment in message, message


def test_unreadable_scenario_file(tmp_path):
    """load_scenario reports a missing file and invalid YAML as ScenarioError."""
    with pytest.raises(scenario.ScenarioError):
        scenario.load_scenario(tmp_path / "missing.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: [unclosed\n")
    with pytest.raises(scenario.ScenarioError):
        scenario.load_scenario(bad)
    with pytest.raises(scenario.ScenarioError):
        scenario.parse_scenario(["not", "a", "mapping"])


# --------------------------------------------------------------------------- units
@pytest.mark.parametrize(
    "compass, yaw",
    [
        (0.0, math.pi / 2),
        (90.0, 0.0),
        (180.0, -math.pi / 2),
        (270.0, math.pi),
        (45.0, math.pi / 4),
        (315.0, 3 * math.pi / 4),
        (360.0, math.pi / 2),
    ],
)
def test_compass_to_yaw_known_values(compass, yaw):
    """Compass 0 = north = ENU yaw pi/2, 90 = east = 0, clockwise compass is counter-clockwise
    yaw."""
    assert units.compass_to_yaw(compass) == pytest.approx(yaw, abs=1e-12)


def test_heading_round_trips():
    """yaw_to_compass(compass_to_yaw(c)) = c mod 360, compass_to_yaw(yaw_to_compass(y)) = wrap(y),
    and wrap_angle maps into (-pi, pi] without changing the angle mod 2 pi."""
    rng = np.random.default_rng(1)
    compass = rng.uniform(-720.0, 720.0, 1000)
    back = units.yaw_to_compass(units.compass_to_yaw(compass))
    assert np.all((back >= 0) & (back < 360))
    assert np.abs(np.angle(np.exp(1j * np.radians(back - compass)))).max() < 1e-9
    yaw = rng.uniform(-10.0, 10.0, 1000)
    wrapped = units.wrap_angle(yaw)
    assert np.all((wrapped > -math.pi) & (wrapped <= math.pi))
    assert np.abs(np.exp(1j * wrapped) - np.exp(1j * yaw)).max() < 1e-12
    assert units.compass_to_yaw(units.yaw_to_compass(yaw)) == pytest.approx(wrapped, abs=1e-9)
    assert units.wrap_angle(-math.pi) == pytest.approx(math.pi)


def test_parse_clock_and_format_round_trip():
    """parse_clock reads HH:MM and HH:MM:SS as seconds since midnight; format_clock inverts it."""
    assert units.parse_clock("20:00") == 72000.0
    assert units.parse_clock("21:10:30") == 21 * 3600 + 10 * 60 + 30
    assert units.parse_clock(123.5) == 123.5
    assert units.parse_clock(7) == 7.0
    for seconds in (0, 59, 3600, 72000, 76230, 86399):
        assert units.parse_clock(units.format_clock(seconds)) == seconds
    for bad in ("20", "1:2:3:4", "aa:bb", "nan:00", ""):
        with pytest.raises(ValueError):
            units.parse_clock(bad)
    assert units.KNOT == pytest.approx(0.514444, abs=1e-6) and units.FOOT == 0.3048
