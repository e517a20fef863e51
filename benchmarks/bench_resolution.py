#!/usr/bin/env python3
"""Benchmark of conflict resolution on jet encounters: no resolution, ours, BlueSky's MVP.

Encounters (``generate_encounters``, fixed seeds): two jets at FL350 with true airspeeds of
420-490 kt, tracks crossing at 45-180 degrees (crossing to head-on), the straight-line
closest approach 6-9 min after the start; *conflicts* pass 0-0.9 Rc apart, *clear pairs*
1.1-2 Rc apart (Rc = 5 nmi = 9260 m, the same radius in every arm). Each aircraft flies a
route over a fix 60 km past the meeting point and on along the same track. Each encounter
is flown twice: without disturbance, and with the same disturbance in every arm (each
aircraft's stochastic wind, std 0.73 km/min per axis held for 6 s, and turn-rate noise
0.26 rad/min, the thesis's figures, drawn once per encounter and injected identically).

Arms:

* ``none``: our simulator (``atm_sim.Simulation``, LNAV), no resolution;
* ``ours``: the same with ``atm_reach.resolution.Resolver`` on the ``probe`` table, ticking
  every 2 s, its HEADING vectors and RESUME_NAV obeyed by the simulator (the core the
  reach_avoid node runs, in-process);
* ``bluesky``: BlueSky 1.1.1 (own virtual environment, ``benchmarks/_bluesky.py``): state-based
  detection with a 5 min look-ahead and MVP, ZONER = Rc; its extra path is measured against
  BlueSky's own run without resolution. Skipped with a line when BlueSky cannot be installed.

Metrics per arm: loss-of-separation rate (all encounters), minimum separation p5/median of
the conflicts, warning time before the closest approach (first vector, or BlueSky's first
detection, before the time of closest approach of the unresolved run), the largest and the
final heading deviation from the route's track per aircraft, extra path to the fix
downstream, commands per aircraft, false-alert rate on the clear pairs, decision time per
pair. Also: the table family's build time, disk size and the reach_avoid node's resident
memory serving it; the table against Monte Carlo from 20 states in each of four speed
classes.

Usage, from the workspace root (inside the workspace environment):

    scripts/with_env.sh python benchmarks/bench_resolution.py --out
        benchmarks/results/bench_resolution.json
    scripts/with_env.sh python benchmarks/bench_resolution.py --out /tmp/r.json --conflicts 20
        --clear 10 --no-bluesky
"""

from __future__ import annotations

import argparse
import json
import math
import os
import pathlib
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass

import numpy as np

_HERE = pathlib.Path(__file__).resolve().parent
sys.path.insert(0, str(_HERE))

from _common import WITH_ENV, machine_info, run_measured, write_json  # noqa: E402

from atm_common.aircraft import Command, CommandType  # noqa: E402
from atm_common.scenario import parse_scenario  # noqa: E402
from atm_reach.models.probe import KNOT, ProbeLookup, ProbeParameters, velocity  # noqa: E402
from atm_reach.resolution import ResolutionSettings, Resolver, Traffic, wrap  # noqa: E402
from atm_reach.tables import load_table  # noqa: E402
from atm_sim.engine import Simulation  # noqa: E402

RADIUS = 5.0 * 1852.0
FL350 = 35000.0 * 0.3048
WIND_SIGMA = 0.73 * 1000.0 / 60.0  # [m/s] per axis
TURN_NOISE = 0.26 / 60.0  # [rad/s]
PERIOD = 6.0  # [s] each disturbance sample is held
TICK = 2.0  # [s] between resolver ticks
DOWNSTREAM = 60e3  # [m] the fix past the meeting point
BEYOND = 200e3  # [m] the route's last leg after that fix


# --------------------------------------------------------------------------- encounters
@dataclass
class Encounter:
    """Two aircraft meeting at the origin: their starts, headings, speeds, routes, disturbance."""

    id: str
    conflict: bool
    miss: float
    time_to: float
    aircraft: list[dict]
    wind: dict[str, np.ndarray]  # callsign -> (periods, 2) [m/s]
    turn_noise: dict[str, np.ndarray]  # callsign -> (periods,) [rad/s]

    @property
    def duration(self) -> float:
        return self.time_to + (DOWNSTREAM + 40e3) / min(a["tas"] for a in self.aircraft)


def generate_encounters(conflicts: int, clear: int, seed: int, noisy: bool) -> list[Encounter]:
    """Fixed-seed encounters (module docstring); the same geometry with and without disturbance."""
    rng = np.random.default_rng([seed, 0xE4C])
    encounters = []
    for k in range(conflicts + clear):
        conflict = k < conflicts
        heading_a = rng.uniform(-math.pi, math.pi)
        angle = rng.uniform(math.radians(45), math.pi) * rng.choice([-1.0, 1.0])
        heading_b = heading_a + angle
        speed_a, speed_b = rng.uniform(420, 490, 2) * KNOT
        time_to = rng.uniform(360.0, 540.0)
        miss = (
            (rng.uniform(0.0, 0.9) if conflict else rng.uniform(1.1, 2.0))
            * RADIUS
            * rng.choice([-1.0, 1.0])
        )
        v_a, v_b = velocity(heading_a, speed_a), velocity(heading_b, speed_b)
        relative = v_b - v_a
        normal = np.array([-relative[1], relative[0]]) / np.linalg.norm(relative)
        offset = miss * normal  # B's track passes the origin at this offset
        aircraft = []
        for callsign, heading, speed, v, through in (
            ("AAA1", heading_a, speed_a, v_a, np.zeros(2)),
            ("BBB2", heading_b, speed_b, v_b, offset),
        ):
            direction = v / speed
            start = through - v * time_to
            fix = through + direction * DOWNSTREAM
            aircraft.append(
                {
                    "callsign": callsign,
                    "start": start,
                    "heading": heading,
                    "tas": speed,
                    "route": [(f"{callsign}D", fix), (f"{callsign}E", fix + direction * BEYOND)],
                    "track": heading,
                }
            )
        periods = int(math.ceil((time_to + 2000.0) / PERIOD)) + 2
        wind = {
            a["callsign"]: (
                WIND_SIGMA * rng.standard_normal((periods, 2)) if noisy else np.zeros((periods, 2))
            )
            for a in aircraft
        }
        turn = {
            a["callsign"]: (
                TURN_NOISE * rng.standard_normal(periods) if noisy else np.zeros(periods)
            )
            for a in aircraft
        }
        encounters.append(
            Encounter(
                f"{'c' if conflict else 'k'}{k:03d}",
                conflict,
                abs(miss),
                time_to,
                aircraft,
                wind,
                turn,
            )
        )
    return encounters


class InjectedDisturbance:
    """The encounter's disturbance for ``atm_sim.Simulation`` (its Disturbance protocol)."""

    def __init__(self, encounter: Encounter) -> None:
        self.encounter = encounter

    def sample(
        self, time: float, callsigns: list[str], positions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        index = int(math.floor(time / PERIOD + 1e-9))
        wind = np.array([self.encounter.wind[c][index] for c in callsigns]).reshape(-1, 2)
        noise = np.array([self.encounter.turn_noise[c][index] for c in callsigns])
        return wind, noise


def scenario_document(encounter: Encounter) -> dict:
    """The encounter as a scenario file's mapping (km, kt, ft at this edge), no wind of its own."""
    waypoints, en_route = {}, []
    for a in encounter.aircraft:
        for name, position in a["route"]:
            waypoints[name] = [float(position[0] / 1e3), float(position[1] / 1e3)]
        en_route.append(
            {
                "callsign": a["callsign"],
                "type": "A320",
                "wake": "LARGE",
                "position_km": [float(a["start"][0] / 1e3), float(a["start"][1] / 1e3)],
                "altitude_ft": 35000,
                "speed_kt": float(a["tas"] / KNOT),
                "route": [name for name, _ in a["route"]],
            }
        )
    return {
        "name": encounter.id,
        "start_time": "00:00",
        "duration_min": encounter.duration / 60.0 + 1.0,
        "domain_km": [-1500, 1500, -1500, 1500],
        "envelope": {"speed_kt": [100, 520]},
        "waypoints": waypoints,
        "en_route": en_route,
    }


# --------------------------------------------------------------------------- our simulator's arms
def fly_ours(encounter: Encounter, resolver: Resolver | None) -> dict:
    """Fly one encounter in our simulator, with or without the resolver; tracks at 1 s and the
    commands."""
    scenario = parse_scenario(scenario_document(encounter), source=encounter.id)
    simulation = Simulation(
        scenario, seed=0, physics_step=1.0, disturbance=InjectedDisturbance(encounter)
    )
    waypoints = scenario.waypoints
    tracks = {
        a["callsign"]: {"t": [], "e": [], "n": [], "heading": [], "tas": []}
        for a in encounter.aircraft
    }
    commands: dict[str, list[tuple[float, str, float]]] = {
        a["callsign"]: [] for a in encounter.aircraft
    }
    decision_s, pairs = 0.0, 0
    elapsed = 0.0
    while elapsed < encounter.duration:
        snapshot = [s for s in simulation.snapshot() if s.callsign in tracks]
        for s in snapshot:
            track = tracks[s.callsign]
            track["t"].append(elapsed)
            track["e"].append(s.position[0])
            track["n"].append(s.position[1])
            track["heading"].append(s.heading)
            track["tas"].append(s.true_airspeed)
        if resolver is not None and len(snapshot) == 2 and elapsed % TICK < 1e-9:
            next_waypoint = np.array(
                [waypoints[s.route[0]] if s.route else (np.nan, np.nan) for s in snapshot]
            )
            traffic = Traffic(
                tuple(s.callsign for s in snapshot),
                np.array([s.position[:2] for s in snapshot]),
                np.array([s.position[2] for s in snapshot]),
                np.array([s.heading for s in snapshot]),
                np.array([s.true_airspeed for s in snapshot]),
                next_waypoint,
            )
            started = time.perf_counter()
            result = resolver.tick(elapsed, traffic)
            decision_s += time.perf_counter() - started
            pairs += result.pairs
            for command in result.commands:
                kind = CommandType.RESUME_NAV if command.resume else CommandType.HEADING
                simulation.apply_command(
                    Command(command.callsign, int(kind), heading=command.heading)
                )
                commands[command.callsign].append(
                    (elapsed, "resume" if command.resume else "heading", command.heading)
                )
        simulation.step()
        elapsed += 1.0
    return {
        "tracks": tracks,
        "commands": commands,
        "decision_s_per_pair": decision_s / pairs if pairs else None,
    }


# --------------------------------------------------------------------------- metrics
def _array(track: dict) -> dict[str, np.ndarray]:
    return {k: np.asarray(v, dtype=float) for k, v in track.items()}


def separation(tracks: dict) -> tuple[float, float]:
    """(minimum horizontal separation [m], its time [s]) of the pair."""
    a, b = (_array(t) for t in tracks.values())
    n = min(len(a["t"]), len(b["t"]))
    gaps = np.hypot(a["e"][:n] - b["e"][:n], a["n"][:n] - b["n"][:n])
    k = int(np.argmin(gaps))
    return float(gaps[k]), float(a["t"][k])


def path_to_fix(track: dict, aircraft: dict) -> float:
    """Ground path flown until the aircraft passes abeam its downstream fix [m] (NaN if never)."""
    t = _array(track)
    fix = aircraft["route"][0][1]
    direction = np.array([math.cos(aircraft["track"]), math.sin(aircraft["track"])])
    along = (t["e"] - fix[0]) * direction[0] + (t["n"] - fix[1]) * direction[1]
    passed = np.flatnonzero(along >= 0.0)
    if not passed.size:
        return math.nan
    k = int(passed[0])
    steps = np.hypot(np.diff(t["e"][: k + 1]), np.diff(t["n"][: k + 1]))
    # The last step only up to the abeam point.
    overshoot = along[k] / max(1e-9, along[k] - along[k - 1]) if k > 0 else 0.0
    return float(steps.sum() - overshoot * (steps[-1] if len(steps) else 0.0))


def heading_deviations(track: dict, aircraft: dict) -> tuple[float, float]:
    """(largest |heading - route track| [deg], |mean heading - track| over the last 60 s [deg])."""
    t = _array(track)
    deviation = np.abs(wrap(t["heading"] - aircraft["track"]))
    tail = wrap(t["heading"][-60:] - aircraft["track"])
    return float(np.degrees(deviation.max())), float(np.degrees(abs(np.mean(tail))))


def arm_metrics(
    encounters: list[Encounter],
    runs: list[dict],
    baseline: list[dict],
    commands_of,
    first_alert_of,
) -> dict:
    """Every metric of one arm over one set, against its own simulator's unresolved
    ``baseline``."""
    minimum, lost, warning, largest, final, extra, commands, false_alerts = (
        [],
        [],
        [],
        [],
        [],
        [],
        [],
        [],
    )
    per_encounter = []
    for encounter, run, base in zip(encounters, runs, baseline):
        gap, _ = separation(run["tracks"])
        _, cpa_time = separation(base["tracks"])
        lost.append(gap < RADIUS)
        alert = first_alert_of(run)
        record = {
            "id": encounter.id,
            "conflict": encounter.conflict,
            "min_separation_m": round(gap, 1),
            "first_alert_s": alert,
            "commands": {},
        }
        if encounter.conflict:
            minimum.append(gap)
            if alert is not None:
                warning.append(cpa_time - alert)
        else:
            false_alerts.append(alert is not None)
        for a in encounter.aircraft:
            callsign = a["callsign"]
            count = commands_of(run, callsign)
            record["commands"][callsign] = count
            if not encounter.conflict:
                continue
            big, end = heading_deviations(run["tracks"][callsign], a)
            record.setdefault("max_heading_deviation_deg", {})[callsign] = round(big, 2)
            record.setdefault("final_heading_deviation_deg", {})[callsign] = round(end, 3)
            largest.append(big)
            commands.append(count)
            if count:
                final.append(end)
            extra.append(
                path_to_fix(run["tracks"][callsign], a) - path_to_fix(base["tracks"][callsign], a)
            )
        if encounter.conflict:
            record["extra_path_km"] = round(float(np.nansum(extra[-2:])) / 1e3, 3)
        per_encounter.append(record)
    extra_per_encounter = (
        np.array(extra).reshape(-1, 2).sum(axis=1) / 1e3 if extra else np.zeros(0)
    )

    def stat(values, q):
        values = np.asarray(values, dtype=float)
        values = values[np.isfinite(values)]
        return round(float(np.percentile(values, q)), 3) if values.size else None

    return {
        "encounters": len(encounters),
        "conflicts": len(minimum),
        "clear_pairs": len(false_alerts),
        "los_rate": round(float(np.mean(lost)), 4) if lost else None,
        "los_count": int(np.sum(lost)),
        "min_separation_m_p5": stat(minimum, 5),
        "min_separation_m_median": stat(minimum, 50),
        "warning_s_median": stat(warning, 50),
        "warning_s_p10": stat(warning, 10),
        "alerted_conflicts": len(warning),
        "max_heading_change_deg_median": stat(largest, 50),
        "max_heading_change_deg_p90": stat(largest, 90),
        "final_heading_deviation_deg_max": stat(final, 100) if final else 0.0,
        "extra_path_km_median": stat(extra_per_encounter, 50),
        "extra_path_km_p90": stat(extra_per_encounter, 90),
        "commands_per_aircraft_max": int(max(commands)) if commands else 0,
        "commands_per_aircraft_mean": round(float(np.mean(commands)), 3) if commands else 0.0,
        "false_alert_rate": round(float(np.mean(false_alerts)), 4) if false_alerts else None,
        "per_encounter": per_encounter,
    }


# --------------------------------------------------------------------------- BlueSky
def bluesky_input(encounters: list[Encounter]) -> list[dict]:
    return [
        {
            "id": e.id,
            "disturbance": {
                "period_s": PERIOD,
                "wind": {c: w.tolist() for c, w in e.wind.items()},
                "turn_noise": {c: n.tolist() for c, n in e.turn_noise.items()},
            },
            "aircraft": [
                {
                    "callsign": a["callsign"],
                    "icao_type": "A320",
                    "position": [float(v) for v in a["start"]],
                    "altitude": FL350,
                    "heading": float(a["heading"]),
                    "tas": float(a["tas"]),
                    "route": [[name, float(p[0]), float(p[1])] for name, p in a["route"]],
                }
                for a in e.aircraft
            ],
        }
        for e in encounters
    ]


def fly_bluesky(encounters: list[Encounter], resolution: bool) -> list[dict] | None:
    from _bluesky import run_bluesky_encounters

    duration = max(e.duration for e in encounters)
    result = run_bluesky_encounters(
        bluesky_input(encounters),
        protected_radius_m=RADIUS,
        lookahead_s=300.0,
        resolution=resolution,
        step_s=1.0,
        sim_dt_s=0.5,
        duration_s=duration,
    )
    if result is None:
        return None
    by_id = {r["id"]: r for r in result["encounters"]}
    return [by_id[e.id] for e in encounters]


def bluesky_alert(run: dict) -> float | None:
    return run.get("conflict_start_s")


def bluesky_commands(run: dict, callsign: str) -> int:
    """A resolution episode is a manoeuvre and a return to the route: two instructions."""
    return 2 * int(run["resolution_commands"].get(callsign, 0))


def ours_alert(run: dict) -> float | None:
    times = [
        t for commands in run["commands"].values() for t, kind, _ in commands if kind == "heading"
    ]
    return min(times) if times else None


def ours_commands(run: dict, callsign: str) -> int:
    return len(run["commands"][callsign])


# --------------------------------------------------------------------------- the table family
def build_family(out_dir: pathlib.Path) -> dict:
    """Build the jet probe table in a child process: wall time, peak memory, disk size."""
    path = out_dir / "probe.atmr"
    run = run_measured(
        [
            str(WITH_ENV),
            "python",
            "-m",
            "atm_reach.build",
            "--problem",
            "probe",
            "--out",
            str(path),
            "--no-progress",
        ],
        timeout_s=1800.0,
        log_path=out_dir / "build.log",
    )
    if run.returncode != 0:
        raise RuntimeError(f"probe table build failed:\n{run.tail()}")
    table = load_table(path, expected_problem="probe")
    return {
        "path": str(path),
        "build_s": round(run.wall_s, 2),
        "build_peak_rss_mb": run.peak_rss_mb,
        "build_cpu_s": run.cpu_s,
        "disk_mb": round(path.stat().st_size / 1e6, 2),
        "dp_solve_s": table.metadata.get("solve_s"),
        "grid": list(table.grid.shape),
        "horizon_s": table.metadata.get("horizon_s"),
        "max_tail_mass_per_step": table.metadata.get("max_tail_mass_per_step"),
    }


def node_rss(table_path: pathlib.Path, log_dir: pathlib.Path) -> float | None:
    """Resident memory [MiB] of the reach_avoid node once it serves the table."""
    import psutil

    log = open(log_dir / "reach_avoid.log", "w")
    executable = _HERE.parent / "install" / "lib" / "atm_reach" / "reach_avoid"
    process = subprocess.Popen(
        [
            str(WITH_ENV),
            str(executable),
            "--ros-args",
            "-p",
            f"conflict_table:={table_path}",
            "-p",
            "weather_rebuild:=false",
        ],
        stdout=log,
        stderr=subprocess.STDOUT,
        start_new_session=True,
        env=dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST"),
    )
    try:
        deadline = time.monotonic() + 120.0
        while time.monotonic() < deadline and process.poll() is None:
            if (
                "conflict table" in (log_dir / "reach_avoid.log").read_text()
                and "loaded" in (log_dir / "reach_avoid.log").read_text()
            ):
                break
            time.sleep(0.5)
        time.sleep(2.0)
        if process.poll() is not None:
            return None
        family = [psutil.Process(process.pid)] + psutil.Process(process.pid).children(
            recursive=True
        )
        return round(max(p.memory_info().rss for p in family) / 2**20, 1)
    finally:
        os.killpg(process.pid, 2)
        try:
            process.wait(timeout=20)
        except subprocess.TimeoutExpired:
            os.killpg(process.pid, 9)
        log.close()


def monte_carlo(
    parameters: ProbeParameters,
    relative: np.ndarray,
    closing: np.ndarray,
    runs: int,
    rng: np.random.Generator,
) -> float:
    """Straight flight in held, correlated wind, separation checked every second (the simulator's
    noise model)."""
    position = np.tile(relative, (runs, 1))
    hit = np.zeros(runs, dtype=bool)
    elapsed = 0.0
    while elapsed < parameters.horizon - 1e-9:
        distance = np.hypot(position[:, 0], position[:, 1])
        correlation = np.exp(-parameters.correlation_decay * distance)
        wind = (
            parameters.wind_sigma
            * np.sqrt(2.0 * (1.0 - correlation))[:, None]
            * rng.standard_normal((runs, 2))
        )
        for _ in range(int(parameters.wind_sample_period)):
            position += closing + wind
            hit |= np.hypot(position[:, 0], position[:, 1]) < parameters.protected_radius
            elapsed += 1.0
    return float(hit.mean())


def validate_speed_classes(lookup: ProbeLookup, states: int, runs: int, seed: int) -> dict:
    """Table against Monte Carlo from ``states`` pair states in each speed class (own x
    intruder)."""
    rng = np.random.default_rng(seed)
    classes = [(250, 320), (320, 390), (390, 460), (460, 520)]
    result = {}
    for own_class, intruder_class in (
        (classes[0], classes[0]),
        (classes[1], classes[2]),
        (classes[2], classes[2]),
        (classes[3], classes[3]),
        (classes[0], classes[3]),
    ):
        errors = []
        for _ in range(states):
            own_speed = rng.uniform(*own_class) * KNOT
            intruder_speed = rng.uniform(*intruder_class) * KNOT
            heading = rng.uniform(0.0, 2 * math.pi)
            closing = velocity(heading, intruder_speed) - velocity(0.0, own_speed)
            speed = float(np.hypot(*closing))
            along, normal = closing / speed, np.array([-closing[1], closing[0]]) / speed
            time_to = rng.uniform(60.0, 280.0)
            miss = RADIUS * rng.choice([-1.0, 1.0]) + rng.uniform(-1500.0, 1500.0)
            relative = -along * speed * time_to + normal * miss
            table = float(
                lookup.pair_probability(
                    np.zeros(2),
                    velocity(0.0, own_speed),
                    relative,
                    velocity(heading, intruder_speed),
                )
            )
            errors.append(table - monte_carlo(lookup.parameters, relative, closing, runs, rng))
        errors = np.array(errors)
        result[
            f"own {own_class[0]}-{own_class[1]} kt / intruder "
            f"{intruder_class[0]}-{intruder_class[1]} kt"
        ] = {
            "states": states,
            "runs_per_state": runs,
            "mean_error": round(float(errors.mean()), 4),
            "max_abs_error": round(float(np.abs(errors).max()), 4),
            "mc_standard_error_max": round(0.5 / math.sqrt(runs), 4),
        }
    return result


# --------------------------------------------------------------------------- main
def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", type=pathlib.Path, required=True)
    parser.add_argument("--conflicts", type=int, default=60)
    parser.add_argument("--clear", type=int, default=30)
    parser.add_argument("--seed", type=int, default=7)
    parser.add_argument(
        "--table", type=pathlib.Path, help="use this probe table instead of building one"
    )
    parser.add_argument("--no-bluesky", action="store_true", help="skip the BlueSky arm")
    parser.add_argument(
        "--bluesky-from",
        type=pathlib.Path,
        help="take the BlueSky arm of an earlier results file of the same encounters (same seed, "
        "counts and radius: BlueSky's arm does not depend on our settings) instead of flying it",
    )
    parser.add_argument("--mc-states", type=int, default=20)
    parser.add_argument("--mc-runs", type=int, default=2000)
    args = parser.parse_args(argv)
    scratch = pathlib.Path(tempfile.mkdtemp(prefix="bench_resolution_"))
    results: dict = {
        "machine": machine_info(),
        "radius_m": RADIUS,
        "seed": args.seed,
        "settings": ResolutionSettings().__dict__,
        "tick_s": TICK,
    }
    if args.table is None:
        family = build_family(scratch)
        table_path = pathlib.Path(family["path"])
        print(
            f"probe table: built in {family['build_s']} s, {family['disk_mb']} MB, grid "
            f"{family['grid']}",
            flush=True,
        )
    else:
        table_path = args.table
        family = {
            "path": str(table_path),
            "build_s": None,
            "disk_mb": round(table_path.stat().st_size / 1e6, 2),
        }
    results["table_family"] = family
    results["node_rss_mb"] = node_rss(table_path, scratch)
    print(f"reach_avoid node RSS serving it: {results['node_rss_mb']} MiB", flush=True)
    lookup = ProbeLookup.from_table(load_table(table_path, expected_problem="probe"))
    results["monte_carlo_validation"] = validate_speed_classes(
        lookup, args.mc_states, args.mc_runs, args.seed
    )
    for name, figures in results["monte_carlo_validation"].items():
        print(
            f"  MC {name}: mean error {figures['mean_error']:+.4f}, max |error| "
            f"{figures['max_abs_error']:.4f}"
        )

    earlier = None
    if args.bluesky_from is not None:
        earlier = json.loads(args.bluesky_from.read_text())
        same = (
            earlier.get("seed"),
            earlier.get("radius_m"),
            earlier["sets"]["noisy"]["ours"]["conflicts"],
            earlier["sets"]["noisy"]["ours"]["clear_pairs"],
        )
        if same != (args.seed, RADIUS, args.conflicts, args.clear):
            parser.error(
                f"{args.bluesky_from} is of other encounters: seed, radius, conflicts, clear "
                f"{same}"
            )
        results["bluesky_from"] = {
            "file": str(args.bluesky_from),
            "commit": earlier["machine"].get("git_commit"),
        }
    sets = {}
    for label, noisy in (("noise_free", False), ("noisy", True)):
        encounters = generate_encounters(args.conflicts, args.clear, args.seed, noisy)
        started = time.perf_counter()
        none = [fly_ours(e, None) for e in encounters]
        ours = [fly_ours(e, Resolver(lookup, ResolutionSettings())) for e in encounters]
        ours_s = time.perf_counter() - started
        arms = {
            "none": arm_metrics(encounters, none, none, ours_commands, ours_alert),
            "ours": arm_metrics(encounters, ours, none, ours_commands, ours_alert),
        }
        decisions = [r["decision_s_per_pair"] for r in ours if r["decision_s_per_pair"]]
        arms["ours"]["decision_ms_per_pair"] = (
            round(1e3 * float(np.mean(decisions)), 4) if decisions else None
        )
        arms["ours"]["wall_s"] = round(ours_s, 1)
        if earlier is not None and "bluesky" in earlier["sets"][label]:
            arms["bluesky"] = earlier["sets"][label]["bluesky"]
        elif not args.no_bluesky:
            started = time.perf_counter()
            bluesky = fly_bluesky(encounters, True)
            bluesky_none = fly_bluesky(encounters, False) if bluesky is not None else None
            if bluesky is not None and bluesky_none is not None:
                arms["bluesky"] = arm_metrics(
                    encounters, bluesky, bluesky_none, bluesky_commands, bluesky_alert
                )
                arms["bluesky"]["decision_ms_per_pair"] = round(
                    1e3 * float(np.mean([r["decision_time_s_per_pair"] for r in bluesky])), 4
                )
                arms["bluesky"]["wall_s"] = round(time.perf_counter() - started, 1)
            else:
                print("BlueSky arm skipped (see the line above)", flush=True)
        sets[label] = arms
        results["sets"] = sets
        # what is measured so far, should a later arm fail or be stopped
        write_json(args.out, results)
        for arm, figures in arms.items():
            print(
                f"[{label}] {arm:8s} LoS {figures['los_count']}/{figures['encounters']}, min sep "
                "p5/median "
                f"{figures['min_separation_m_p5']}/{figures['min_separation_m_median']} m, "
                "warning median "
                f"{figures['warning_s_median']} s, max heading change median "
                f"{figures['max_heading_change_deg_median']}"
                f" deg, final deviation max {figures['final_heading_deviation_deg_max']} deg, "
                "extra path median "
                f"{figures['extra_path_km_median']} km, commands/aircraft max "
                f"{figures['commands_per_aircraft_max']},"
                f" false alerts {figures['false_alert_rate']}",
                flush=True,
            )
    results["sets"] = sets
    noisy, quiet = sets["noisy"], sets["noise_free"]
    bluesky = noisy.get("bluesky")
    results.update(
        {
            "los_rate_ours": noisy["ours"]["los_rate"],
            "los_rate_bluesky": bluesky["los_rate"] if bluesky else None,
            "los_rate_ours_noise_free": quiet["ours"]["los_rate"],
            "extra_path_km_median_ours": noisy["ours"]["extra_path_km_median"],
            "extra_path_km_median_bluesky": bluesky["extra_path_km_median"] if bluesky else None,
            "max_heading_change_deg_median_ours": noisy["ours"]["max_heading_change_deg_median"],
            "final_heading_deviation_deg_max_ours": quiet["ours"][
                "final_heading_deviation_deg_max"
            ],
            "final_heading_deviation_deg_max_ours_noisy": noisy["ours"][
                "final_heading_deviation_deg_max"
            ],
            "commands_per_aircraft_max_ours": max(
                noisy["ours"]["commands_per_aircraft_max"],
                quiet["ours"]["commands_per_aircraft_max"],
            ),
            "warning_s_median_ours": noisy["ours"]["warning_s_median"],
            "false_alert_rate_ours": noisy["ours"]["false_alert_rate"],
            "table_family_build_s": family["build_s"],
            "table_family_disk_mb": family["disk_mb"],
            "node_rss_mb": results["node_rss_mb"],
        }
    )
    write_json(args.out, results)
    print(json.dumps({k: v for k, v in results.items() if not isinstance(v, dict)}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
