"""The BlueSky arm of the conflict-resolution benchmark, seen from the project's interpreter.

``run_bluesky_encounters`` flies encounters in BlueSky (PyPI ``bluesky-simulator==1.1.1``,
never a project dependency) with its state-based conflict detection and MVP resolution,
and returns their tracks. BlueSky lives in a virtual environment of its own, created on
first use (about a minute, 500 MB) under

    $ATM_BENCH_BLUESKY_VENV, else ${XDG_CACHE_HOME:-~/.cache}/atm_benchmarks/venv-bluesky-1.1.1

and the flying is done by ``benchmarks/bluesky_arm.py`` run with that environment's
interpreter, in its own process group, in a temporary working folder holding the
``settings.cfg`` BlueSky reads (``prefer_compiled = False``: the compiled
``kwikqdrdist_matrix`` of 1.1.1 returns the same bearing both ways, so only one aircraft
of a pair would resolve). BlueSky's navigation-database cache is kept in
``~/.cache/atm_benchmarks/bluesky-1.1.1-cache``, which makes later runs start in about
10 s instead of 30 s.

Standard library only (numpy is not needed here), like ``_common``.

From the workspace root:

    python benchmarks/_bluesky.py --check     # creates the venv if needed, flies the head-on
                                              # and crossing checks, prints their figures
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import pathlib
import re
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence

_HERE = pathlib.Path(__file__).resolve().parent
if str(_HERE) not in sys.path:  # imported rather than run as a script
    sys.path.insert(0, str(_HERE))

from _common import run_measured  # noqa: E402

# BlueSky's probe and child environment
from bench_sim import _clean_env, probe_bluesky  # noqa: E402

BLUESKY_VERSION = "1.1.1"
BLUESKY_REQUIREMENT = f"bluesky-simulator=={BLUESKY_VERSION}"
ARM_SCRIPT = _HERE / "bluesky_arm.py"
NM = 1852.0
FT = 0.3048
KT = NM / 3600.0
#: Half height of BlueSky's protected zone by default [m] (BlueSky's own 1000 ft).
DEFAULT_ZONE_HALF_HEIGHT_M = 1000.0 * FT
#: Time limit of creating the venv [s].
VENV_TIMEOUT_S = 1200.0

#: Why the last call of ``run_bluesky_encounters`` or ``bluesky_python`` returned None (else None).
last_reason: str | None = None


def default_venv() -> pathlib.Path:
    """Where BlueSky's virtual environment is (or will be) created."""
    configured = os.environ.get("ATM_BENCH_BLUESKY_VENV")
    if configured:
        return pathlib.Path(configured).expanduser()
    cache = pathlib.Path(os.environ.get("XDG_CACHE_HOME") or pathlib.Path.home() / ".cache")
    return cache / "atm_benchmarks" / f"venv-bluesky-{BLUESKY_VERSION}"


def _navdata_cache() -> pathlib.Path | None:
    """A lasting folder for BlueSky's navigation-database cache (30 s to build), or None if none
    can be made."""
    cache = pathlib.Path(os.environ.get("XDG_CACHE_HOME") or pathlib.Path.home() / ".cache")
    folder = cache / "atm_benchmarks" / f"bluesky-{BLUESKY_VERSION}-cache"
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError:
        return None
    return folder


def _venv_python(venv: pathlib.Path) -> pathlib.Path:
    return venv / "bin" / "python"


def _marker(venv: pathlib.Path) -> pathlib.Path:
    """Written last when the venv was built completely (a half-built one is rebuilt)."""
    return venv / ".atm-bluesky-complete"


def _usable(venv: pathlib.Path) -> tuple[bool, str]:
    python = _venv_python(venv)
    if not python.exists() or not _marker(venv).exists():
        return False, f"no complete BlueSky venv at {venv}"
    version, reason = probe_bluesky(str(python))
    if version is None:
        return False, reason or "bluesky does not import"
    if version != BLUESKY_VERSION:
        return False, f"{venv} holds bluesky-simulator {version}, not {BLUESKY_VERSION}"
    return True, f"bluesky-simulator {version} at {python}"


@contextlib.contextmanager
def _lock(path: pathlib.Path):
    """An exclusive lock on ``path`` (two benchmarks must not build the same venv at once)."""
    import fcntl

    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


def _create_venv(venv: pathlib.Path, log: pathlib.Path) -> str | None:
    """Build the venv with ``python -m venv`` and pip; None when done, else why not."""
    import shutil

    if venv.exists():
        shutil.rmtree(venv)
    base = getattr(sys, "_base_executable", None) or sys.executable
    steps = (
        [base, "-m", "venv", str(venv)],
        [
            str(_venv_python(venv)),
            "-m",
            "pip",
            "install",
            "--disable-pip-version-check",
            "--no-input",
            BLUESKY_REQUIREMENT,
        ],
    )
    started = time.monotonic()
    for command in steps:
        remaining = VENV_TIMEOUT_S - (time.monotonic() - started)
        run = run_measured(command, timeout_s=max(remaining, 1.0), log_path=log, env=_clean_env())
        if run.returncode != 0:
            why = "timed out" if run.timed_out else f"exit code {run.returncode}"
            return f"{' '.join(command[:4])} ... failed ({why}):\n{run.tail()}"
    _marker(venv).write_text(f"{BLUESKY_REQUIREMENT}\n")
    return None


def bluesky_python(*, create: bool = True, venv: pathlib.Path | None = None) -> str | None:
    """The interpreter of BlueSky's venv, creating the venv first if ``create``; None (and
    ``last_reason``) if none.

    ``$ATM_BENCH_BLUESKY_PYTHON``, when set, names an interpreter to use instead (it must
    have bluesky-simulator 1.1.1; nothing is created then).
    """
    global last_reason
    explicit = os.environ.get("ATM_BENCH_BLUESKY_PYTHON")
    if explicit and venv is None:
        version, reason = probe_bluesky(explicit)
        if version != BLUESKY_VERSION:
            last_reason = f"$ATM_BENCH_BLUESKY_PYTHON={explicit}: " + (
                reason or f"bluesky-simulator {version}, not {BLUESKY_VERSION}"
            )
            return None
        last_reason = None
        return explicit
    venv = pathlib.Path(venv or default_venv())
    ok, why = _usable(venv)
    if ok:
        last_reason = None
        return str(_venv_python(venv))
    if not create:
        last_reason = why
        return None
    with _lock(venv.parent / f".{venv.name}.lock"):
        ok, why = _usable(venv)  # built by another process meanwhile?
        if not ok:
            print(
                f"[bluesky] creating {venv} ({BLUESKY_REQUIREMENT}, about a minute) ...",
                flush=True,
            )
            started = time.perf_counter()
            failure = _create_venv(venv, venv.parent / f"{venv.name}.log")
            if failure is not None:
                last_reason = f"cannot install {BLUESKY_REQUIREMENT} into {venv}: {failure}"
                return None
            ok, why = _usable(venv)
            if not ok:
                last_reason = f"{venv} was built but is not usable: {why}"
                return None
            print(f"[bluesky] venv ready in {time.perf_counter() - started:.0f} s", flush=True)
    last_reason = None
    return str(_venv_python(venv))


# --------------------------------------------------------------------------- settings.cfg
def _default_cfg(python: str) -> str:
    """BlueSky's own default.cfg, read from the package of ``python``."""
    done = subprocess.run(
        [
            python,
            "-c",
            "import importlib.util, pathlib; "
            "s = importlib.util.find_spec('bluesky'); "
            "print(pathlib.Path(s.submodule_search_locations[0]) / 'resources' / 'default.cfg')",
        ],
        capture_output=True,
        text=True,
        timeout=120,
        env=_clean_env(),
        check=False,
    )
    if done.returncode != 0:
        raise RuntimeError(f"cannot find BlueSky's default.cfg: {done.stderr.strip()[-500:]}")
    return pathlib.Path(done.stdout.strip()).read_text()


def settings_cfg(
    default_cfg: str,
    *,
    sim_dt_s: float,
    protected_radius_m: float,
    zone_half_height_m: float,
    lookahead_s: float,
    cache_dir: pathlib.Path | None,
) -> str:
    """BlueSky's default settings with the benchmark's values appended (the file is executed: the
    last one wins)."""
    overrides = {
        # The compiled kwikqdrdist_matrix of 1.1.1 returns the same bearing both ways: Python geo
        # functions.
        "prefer_compiled": False,
        "enabled_plugins": [],
        "performance_model": "openap",
        "simdt": float(sim_dt_s),
        "asas_dt": 1.0,
        "asas_pzr": protected_radius_m / NM,
        "asas_pzh": zone_half_height_m / FT,
        "asas_dtlookahead": float(lookahead_s),
    }
    lines = [
        default_cfg.rstrip(),
        "",
        "# ---- the conflict-resolution benchmark (benchmarks/_bluesky.py)",
    ]
    lines += [f"{name} = {value!r}" for name, value in overrides.items()]
    # BlueSky asks on stdin (and so fails here) when a *_path setting contains 'data/': keep the
    # default then.
    if cache_dir is not None and not re.search(r"data[/\\]", str(cache_dir)):
        lines.append(f"cache_path = {str(cache_dir)!r}")
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------- the arm
def _check_encounters(encounters: Sequence[dict]) -> None:
    for number, encounter in enumerate(encounters):
        if "id" not in encounter or not encounter.get("aircraft"):
            raise ValueError(f"encounter {number}: needs an 'id' and a non-empty 'aircraft' list")
        for aircraft in encounter["aircraft"]:
            missing = {"callsign", "position", "altitude", "heading", "tas"} - set(aircraft)
            if missing:
                raise ValueError(
                    f"encounter {encounter['id']}: aircraft without {sorted(missing)}"
                )
            if not re.fullmatch(r"[A-Za-z][A-Za-z0-9]{0,9}", str(aircraft["callsign"])):
                raise ValueError(
                    f"encounter {encounter['id']}: callsign {aircraft['callsign']!r} is not a "
                    "BlueSky aircraft id (a letter, then letters or digits)"
                )


def run_bluesky_encounters(
    encounters: list[dict],
    *,
    protected_radius_m: float,
    lookahead_s: float = 300.0,
    resolution: bool = True,
    step_s: float = 1.0,
    duration_s: float,
    sim_dt_s: float | None = None,
    zone_half_height_m: float = DEFAULT_ZONE_HALF_HEIGHT_M,
    fix_mvp_speed_cap: bool = True,
    create_venv: bool = True,
    timeout_s: float | None = None,
    python: str | None = None,
) -> dict | None:
    """Fly ``encounters`` in BlueSky; its output, or None (reason printed and kept in
    ``last_reason``).

    Args:
        encounters: ``{"id", "aircraft": [{"callsign", "icao_type", "position": [e, n],
            "altitude", "heading" (ENU yaw [rad]), "tas" [m/s], "route": [[name, e, n], ...]}],
            "disturbance": {"period_s", "wind": {callsign: [[ve, vn], ...]},
            "turn_noise": {callsign: [rate, ...]}}}``, SI, local ENU metres.
        protected_radius_m: ZONER (conflict detection radius).
        lookahead_s: DTLOOK.
        resolution: MVP when True, else detection only (RESO OFF).
        step_s: sampling interval of the tracks [s].
        duration_s: simulated time of each encounter [s].
        sim_dt_s: BlueSky's time step (default ``step_s``; must divide it).
        zone_half_height_m: ZONEDH (BlueSky's default 1000 ft suits co-altitude traffic).
        fix_mvp_speed_cap: MVP caps its speed with the TAS envelope (BlueSky 1.1.1 uses the
            CAS one, slowing every resolving jet at FL350 to 317 kt TAS); False = stock 1.1.1.
        create_venv: build the venv if missing (False: return None instead).
        timeout_s: wall-time limit of the BlueSky process (default: generous, from the work).
        python: an interpreter with bluesky-simulator 1.1.1 to use instead of the venv's.

    Returns:
        ``{"bluesky_version", "settings", "how", "init_s", "origin_lat_lon", "encounters":
        [{"id", "tracks": {callsign: {"t", "e", "n", "heading", "tas"}}, "conflict_start_s",
        "conflict_start_s_per_pair", "resolution_commands": {callsign: episodes},
        "resolution_detail", "decision_time_s_per_pair", "decision_time", "route_waypoints",
        "initial_tas_error_kt", "asas_updates_with_states", "wall_s", "warnings"}, ...],
        "python", "wall_s", "peak_rss_mb"}``. Tracks are sampled every ``step_s`` from t = 0
        (east, north [m], heading as ENU yaw [rad], true airspeed [m/s]);
        ``conflict_start_s`` is the time of the states on which detection first flagged a
        pair (any pair; per pair in ``conflict_start_s_per_pair``, keys "A|B");
        ``resolution_commands`` counts each aircraft's entries into ASAS-active;
        ``resolution_detail`` adds the ASAS updates spent active, the heading commands (the
        commanded track moved by more than 0.5 deg between updates) and the largest
        commanded change from the autopilot's track; ``decision_time_s_per_pair`` is the
        mean wall time of ``bs.traf.cd.update`` + ``bs.traf.cr.update`` per ASAS update
        divided by the n(n-1)/2 pairs the state-based detection checks.
    """
    global last_reason
    _check_encounters(encounters)
    sim_dt = float(sim_dt_s or step_s)
    if (
        sim_dt <= 0
        or step_s <= 0
        or duration_s <= 0
        or protected_radius_m <= 0
        or lookahead_s <= 0
    ):
        raise ValueError(
            "step_s, sim_dt_s, duration_s, protected_radius_m and lookahead_s must be positive"
        )
    if abs(step_s / sim_dt - round(step_s / sim_dt)) > 1e-9:
        raise ValueError(f"sim_dt_s {sim_dt} does not divide step_s {step_s}")
    if python is None:
        python = bluesky_python(create=create_venv)
        if python is None:
            print(f"[bluesky] BlueSky arm skipped: {last_reason}", flush=True)
            return None
    cache_dir = _navdata_cache()
    settings = {
        "protected_radius_m": float(protected_radius_m),
        "lookahead_s": float(lookahead_s),
        "resolution": bool(resolution),
        "step_s": float(step_s),
        "duration_s": float(duration_s),
        "sim_dt_s": sim_dt,
        "zone_half_height_m": float(zone_half_height_m),
        "fix_mvp_speed_cap": bool(fix_mvp_speed_cap),
    }
    if timeout_s is None:
        aircraft = sum(len(e["aircraft"]) for e in encounters)
        timeout_s = 300.0 + len(encounters) * 30.0 + aircraft * duration_s / sim_dt * 0.02
    with tempfile.TemporaryDirectory(prefix="atm_bluesky_") as scratch:
        workdir = pathlib.Path(scratch)
        try:
            cfg = settings_cfg(
                _default_cfg(python),
                sim_dt_s=sim_dt,
                protected_radius_m=protected_radius_m,
                zone_half_height_m=zone_half_height_m,
                lookahead_s=lookahead_s,
                cache_dir=cache_dir,
            )
        except (OSError, RuntimeError, subprocess.TimeoutExpired) as error:
            last_reason = str(error)
            print(f"[bluesky] BlueSky arm skipped: {last_reason}", flush=True)
            return None
        (workdir / "settings.cfg").write_text(cfg)
        (workdir / "input.json").write_text(
            json.dumps({"settings": settings, "encounters": encounters})
        )
        env = _clean_env()
        env.setdefault("OPENBLAS_NUM_THREADS", "1")  # tiny matrices; leave the shared cores alone
        env.setdefault("OMP_NUM_THREADS", "1")
        run = run_measured(
            [python, str(ARM_SCRIPT), str(workdir / "input.json"), str(workdir / "output.json")],
            timeout_s=timeout_s,
            log_path=workdir / "bluesky.log",
            env=env,
            cwd=workdir,
        )
        output_path = workdir / "output.json"
        if run.returncode != 0 or not output_path.exists():
            why = "timed out" if run.timed_out else f"exit code {run.returncode}"
            last_reason = f"the BlueSky run failed ({why}):\n{run.tail(25)}"
            print(f"[bluesky] {last_reason}", flush=True)
            return None
        result = json.loads(output_path.read_text())
    result.update(python=python, wall_s=run.wall_s, peak_rss_mb=run.peak_rss_mb)
    last_reason = None
    return result


# --------------------------------------------------------------------------- checks by hand
def verification_encounters(
    *,
    tas: float = 450.0 * KT,
    altitude: float = 35000.0 * FT,
    minutes: float = 8.0,
    offset_m: float = 0.0,
    delay_s: float = 0.0,
) -> list[dict]:
    """A head-on and a 90-degree crossing encounter, each aircraft ``minutes`` of flight from the
    meeting point.

    The head-on pair is ``offset_m`` apart laterally; in the crossing the second aircraft
    arrives ``delay_s`` later. Routes: a waypoint 60 km past the meeting point, then one
    200 km further on the same line (so that the final heading is the route's track).
    """
    half = tas * minutes * 60.0

    def aircraft(callsign, position, yaw, route):
        return {
            "callsign": callsign,
            "icao_type": "A320",
            "position": list(position),
            "altitude": altitude,
            "heading": yaw,
            "tas": tas,
            "route": route,
        }

    quiet = {"period_s": 6.0, "wind": {}, "turn_noise": {}}
    head_on = {
        "id": "head_on",
        "disturbance": quiet,
        "aircraft": [
            aircraft("EAST1", (-half, 0.0), 0.0, [["E1", 60e3, 0.0], ["E2", 260e3, 0.0]]),
            aircraft(
                "WEST2",
                (half, offset_m),
                math.pi,
                [["W1", -60e3, offset_m], ["W2", -260e3, offset_m]],
            ),
        ],
    }
    crossing = {
        "id": "crossing",
        "disturbance": quiet,
        "aircraft": [
            aircraft("EAST1", (-half, 0.0), 0.0, [["E1", 60e3, 0.0], ["E2", 260e3, 0.0]]),
            aircraft(
                "NORTH2",
                (0.0, -half - tas * delay_s),
                math.pi / 2.0,
                [["N1", 0.0, 60e3], ["N2", 0.0, 260e3]],
            ),
        ],
    }
    return [head_on, crossing]


def minimum_distance(track_a: dict, track_b: dict) -> tuple[float, float]:
    """(smallest distance [m], its time [s]) between two sampled tracks, linear between samples."""
    best = (math.inf, math.nan)
    t = track_a["t"]
    for k in range(len(t) - 1):
        px, py = track_b["e"][k] - track_a["e"][k], track_b["n"][k] - track_a["n"][k]
        qx, qy = (
            track_b["e"][k + 1] - track_a["e"][k + 1],
            track_b["n"][k + 1] - track_a["n"][k + 1],
        )
        dx, dy = qx - px, qy - py
        dd = dx * dx + dy * dy
        s = 0.0 if dd == 0.0 else min(1.0, max(0.0, -(px * dx + py * dy) / dd))
        distance = math.hypot(px + s * dx, py + s * dy)
        if distance < best[0]:
            best = (distance, t[k] + s * (t[k + 1] - t[k]))
    return best


def straight_line_cpa(aircraft_a: dict, aircraft_b: dict) -> tuple[float, float]:
    """(distance [m], time [s]) of the closest approach of two aircraft flying their initial
    headings."""
    pa, pb = aircraft_a["position"], aircraft_b["position"]
    va = (
        aircraft_a["tas"] * math.cos(aircraft_a["heading"]),
        aircraft_a["tas"] * math.sin(aircraft_a["heading"]),
    )
    vb = (
        aircraft_b["tas"] * math.cos(aircraft_b["heading"]),
        aircraft_b["tas"] * math.sin(aircraft_b["heading"]),
    )
    rx, ry = pb[0] - pa[0], pb[1] - pa[1]
    wx, wy = vb[0] - va[0], vb[1] - va[1]
    ww = wx * wx + wy * wy
    t = 0.0 if ww == 0.0 else max(0.0, -(rx * wx + ry * wy) / ww)
    return math.hypot(rx + wx * t, ry + wy * t), t


def _report(encounters: list[dict], result: dict, resolution: bool) -> list[str]:
    lines = []
    by_id = {e["id"]: e for e in encounters}
    for flown in result["encounters"]:
        given = by_id[flown["id"]]
        (ca, ta), (cb, tb) = list(flown["tracks"].items())[:2]
        distance, when = minimum_distance(ta, tb)
        geometric, t_geo = straight_line_cpa(*given["aircraft"][:2])
        line = (
            f"{flown['id']:9s} {'MVP' if resolution else 'CD only'}: min distance {distance:8.1f} "
            "m at "
            f"{when:6.1f} s (straight-line CPA {geometric:8.1f} m at {t_geo:6.1f} s), conflict "
            "from "
            f"{flown['conflict_start_s']} s, episodes {flown['resolution_commands']}, "
            f"decision {1e6 * (flown['decision_time_s_per_pair'] or 0):.0f} us/pair"
        )
        lines.append(line)
        for callsign, track in flown["tracks"].items():
            aircraft = next(a for a in given["aircraft"] if a["callsign"].upper() == callsign)
            route = aircraft["route"]
            (_, e1, n1), (_, e2, n2) = route[-2], route[-1]
            route_track = math.atan2(n2 - n1, e2 - e1)
            final = track["heading"][-1]
            error = math.degrees((final - route_track + math.pi) % (2 * math.pi) - math.pi)
            # Cross-track distance from the last leg, at the end.
            ux, uy = math.cos(route_track), math.sin(route_track)
            cross = (track["e"][-1] - e1) * -uy + (track["n"][-1] - n1) * ux
            yaw0 = aircraft["heading"]
            deviation = max(
                abs(math.degrees((h - yaw0 + math.pi) % (2 * math.pi) - math.pi))
                for h in track["heading"]
            )
            detail = flown["resolution_detail"][callsign]
            lines.append(
                f"    {callsign:7s} max heading deviation {deviation:5.2f} deg, final heading - "
                "route track "
                f"{error:+.3f} deg, final cross-track {cross:+7.1f} m, TAS "
                f"{track['tas'][0] / KT:.2f} -> "
                f"min {min(track['tas']) / KT:.2f} -> {track['tas'][-1] / KT:.2f} kt, "
                f"max commanded change {detail['max_commanded_heading_change_deg']:.2f} deg"
            )
    return lines


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--create-only", action="store_true", help="only build (or find) BlueSky's venv"
    )
    parser.add_argument(
        "--check",
        action="store_true",
        help="fly the head-on and crossing checks with and without MVP, print the figures",
    )
    parser.add_argument(
        "--offset", type=float, default=0.0, help="head-on lateral offset of the check [m]"
    )
    parser.add_argument(
        "--delay", type=float, default=0.0, help="crossing delay of the second aircraft [s]"
    )
    parser.add_argument(
        "--stock-mvp", action="store_true", help="BlueSky 1.1.1's MVP speed cap, unpatched"
    )
    args = parser.parse_args(argv)
    started = time.perf_counter()
    python = bluesky_python(create=True)
    if python is None:
        print(f"[bluesky] unavailable: {last_reason}")
        return 1
    print(f"[bluesky] {python} ({time.perf_counter() - started:.1f} s)")
    if args.create_only or not args.check:
        return 0
    encounters = verification_encounters(offset_m=args.offset, delay_s=args.delay)
    for resolution in (False, True):
        result = run_bluesky_encounters(
            encounters,
            protected_radius_m=9260.0,
            lookahead_s=300.0,
            resolution=resolution,
            duration_s=1500.0,
            fix_mvp_speed_cap=not args.stock_mvp,
        )
        if result is None:
            return 1
        print(
            f"[bluesky] {len(encounters)} encounters of 1500 s in {result['wall_s']:.1f} s wall "
            f"(BlueSky init {result['init_s']:.1f} s)"
        )
        print("\n".join(_report(encounters, result, resolution)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
