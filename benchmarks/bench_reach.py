#!/usr/bin/env python3
"""Benchmark of the reach-avoid core (atm_reach): table build times, memory, reference values.

Figures (each heavy one in a fresh worker process, reaped with ``os.wait4``, so that its
wall time, CPU time and peak RSS are its own):

* ``conflict_build_s`` / ``conflict_peak_rss_mb``: the section 3.4 Model 1 table on the
  full 90 x 67 x 65 grid, 25 steps, from scratch (kernel construction + dynamic
  programme, in-process timer of the worker; ``conflict_worker_wall_s`` adds interpreter
  start-up, imports and writing the table file). Goal: <= 5 s, <= 1.5 GB.
* ``weather_rebuild_s``: case study 2 (201 x 101 x 40, 30 steps) rebuilt from a forecast:
  Monte Carlo covering functions + kernel + Theorem 4.1 recursion. Goal: <= 10 s.
* ``hj_reachability_s``: the deterministic air3d solve of the optional ``hj-reachability``
  (JAX) on the same grid and horizon, in this interpreter or in ``--hj-python`` (a
  separate virtual environment: it is never a project dependency); null with a reason
  when it is not installed.
* ``probe_build_s`` / ``probe_peak_rss_mb``: the node's conflict-probe table (problem
  ``probe``: 5 nmi, 5 min, 250-520 kt) from scratch in a fresh worker, the table the node
  below serves.
* ``query_p99_ms`` and ``pair_tick_100_ms``: the reach-avoid node serving the probe as
  its conflict table and the Model 1 table as its game table (reach_node_figures.py):
  service round trips from this process while the node ticks 100 aircraft (every ordered
  pair, every 0.2 s), and the node's own tick time. The queries go to the probe (table
  ``conflict``: probability and every action's value) or, with ``--query-table game``,
  to the game table (one policy lookup). Goals: <= 2 ms, <= 10 ms. ``echo_p99_ms`` is the
  floor of a round trip on this machine at the same moment: a service that does no work,
  queried alternately with the node (same executor); ``node_details`` adds the idle node
  and the node during a weather-table build.
* ``pair_tick_1000_ms`` and ``pair_tick_5000_ms`` (reach_scale.py): the node's tick on
  bench_sim.py's traffic of 1,000 and 5,000 aircraft (the density of 200 in 600 km x 600 km,
  FL290-FL390, random headings), every pair in range evaluated (``max_pairs`` raised,
  ``pair_range`` 200 km); median of the node's own ``tick_ms``, with the pairs evaluated,
  ``states_decode_N_ms`` (the serialized states read into columns, before the tick) and
  ``reach_peak_rss_N_mb`` (the node's peak resident memory). Goals: <= 50 ms, <= 250 ms.

Reference states (values next to the thesis's, see ``reference``): collision
probability at (6.79 km, 2.55 km, 3 pi/4) with both readings of sigma / sigma_a and both
out-of-domain conventions, with a closed-loop Monte Carlo of the synthesized policies;
case study 1 success at (-60 km, -10 km, -0.1571) and case study 2 at (3620 km, 830 km,
-0.0785) for the readings of the storm drift. ``--refinement`` adds the conflict value at
the reference state on grids refined 1.5x and 2x (minutes; about 2.6 GB at 2x).

Every figure is a wall time on a shared 2-core machine; ``contention`` says how much CPU
other processes took meanwhile, and the workers' CPU times are given beside the walls.

Usage, from the workspace root:

    .venv/bin/python benchmarks/bench_reach.py --out benchmarks/results/bench_reach.json
    .venv/bin/python benchmarks/bench_reach.py --out /tmp/r.json --hj-python
        /tmp/hj-venv/bin/python --refinement

Exit status: 0 when the core figures were measured, 1 when a worker failed, 2 on bad arguments.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import pathlib
import sys
import tempfile
import time
from typing import Any

_HERE = pathlib.Path(__file__).resolve().parent
if str(_HERE) not in sys.path:
    sys.path.insert(0, str(_HERE))

from _common import (  # noqa: E402
    REPO_ROOT,
    ContentionMeter,
    emit_worker_result,
    format_table,
    machine_info,
    run_measured,
    worker_result,
    write_json,
)

SOURCES = [
    REPO_ROOT / "src" / "atm_reach",
    REPO_ROOT / "src" / "atm_common",
    REPO_ROOT / "src" / "atm_sim",
]
KM = 1000.0
THESIS = {"conflict": 0.013, "weather_cs1": 0.8308, "weather_cs2": 0.933}
CONFLICT_REFERENCE = (6.79 * KM, 2.55 * KM, 3 * math.pi / 4)
CS1_REFERENCE = (-60.0 * KM, -10.0 * KM, -0.1571)
CS2_REFERENCE = (3620.0 * KM, 830.0 * KM, -0.0785)


def _core_path() -> None:
    for source in reversed(SOURCES):
        if str(source) not in sys.path:
            sys.path.insert(0, str(source))


# --------------------------------------------------------------------------- workers


def worker_conflict(out: pathlib.Path) -> dict[str, Any]:
    """Build the full Model 1 table from scratch and write it."""
    started = time.perf_counter()
    cpu = time.process_time()
    _core_path()
    from atm_reach.problems import PROBLEMS
    from atm_reach.tables import save_table

    imported = time.perf_counter()
    problem = PROBLEMS["conflict"]
    build_started = time.perf_counter()
    table = problem.build(problem.defaults, None)
    build_s = time.perf_counter() - build_started
    save_started = time.perf_counter()
    save_table(table, out)
    return {
        "build_s": build_s,
        "save_s": time.perf_counter() - save_started,
        "import_s": imported - started,
        "cpu_s": time.process_time() - cpu,
        "kernel_build_s": table.metadata["kernel"]["kernel_build_s"],
        "solve_s": table.metadata["solve_s"],
        "nnz": table.metadata["kernel"]["nnz"],
        "max_tail_mass_per_step": table.metadata["kernel"]["max_tail_mass_per_step"],
        "file_mb": out.stat().st_size / 1e6,
    }


def worker_weather(out: pathlib.Path) -> dict[str, Any]:
    """Rebuild case study 2 from its forecast."""
    _core_path()
    from atm_reach.problems import PROBLEMS

    problem = PROBLEMS["weather-cs2"]
    cpu = time.process_time()
    started = time.perf_counter()
    table = problem.build(problem.defaults, None)
    return {
        "build_s": time.perf_counter() - started,
        "cpu_s": time.process_time() - cpu,
        "covering_s": table.metadata["timings"]["covering_s"],
        "solve_s": table.metadata["solve_s"],
    }


def worker_hj(out: pathlib.Path) -> dict[str, Any]:
    """hj-reachability's air3d backward reachable tube on the conflict grid (km, min units)."""
    try:
        import hj_reachability as hj
        import jax.numpy as jnp
    except ImportError as error:
        return {"available": False, "reason": f"hj_reachability not importable: {error}"}
    grid = hj.Grid.from_lattice_parameters_and_boundary_conditions(
        hj.sets.Box(jnp.array([-7.0, -10.0, 0.0]), jnp.array([20.0, 10.0, 2 * jnp.pi])),
        (90, 67, 65),
        periodic_dims=2,
    )
    values = jnp.linalg.norm(grid.states[..., :2], axis=-1) - 5.0
    dynamics = hj.systems.Air3d(
        evader_speed=5.0, pursuer_speed=5.0, evader_max_turn_rate=1.0, pursuer_max_turn_rate=1.0
    )
    settings = hj.SolverSettings.with_accuracy(
        "low", hamiltonian_postprocessor=hj.solver.backwards_reachable_tube
    )
    started = time.perf_counter()
    result = hj.step(settings, dynamics, grid, 0.0, values, -2.5, progress_bar=False)
    result.block_until_ready()
    solve_s = time.perf_counter() - started
    import jax

    return {
        "available": True,
        "solve_s": solve_s,
        "version": getattr(hj, "__version__", "unknown"),
        "jax": jax.__version__,
        "accuracy": "low",
        "includes_jit_compile": True,
        "unsafe_fraction": float((result <= 0).mean()),
    }


def worker_probe(out: pathlib.Path) -> dict[str, Any]:
    """Build the node's conflict-probe table (problem ``probe``) from scratch and write it."""
    started = time.perf_counter()
    cpu = time.process_time()
    _core_path()
    from atm_reach.problems import PROBLEMS
    from atm_reach.tables import save_table

    imported = time.perf_counter()
    problem = PROBLEMS["probe"]
    build_started = time.perf_counter()
    table = problem.build(problem.defaults, None)
    build_s = time.perf_counter() - build_started
    save_started = time.perf_counter()
    save_table(table, out)
    # The slices are solved in a process pool: its CPU time is the children's, not this process's.
    return {
        "build_s": build_s,
        "save_s": time.perf_counter() - save_started,
        "import_s": imported - started,
        "cpu_s_parent": time.process_time() - cpu,
        "solve_s": table.metadata["solve_s"],
        "kernel_s_sum": table.metadata["kernel_s"],
        "dp_steps": table.metadata["dp_steps"],
        "shape": list(table.grid.shape),
        "file_mb": out.stat().st_size / 1e6,
    }


WORKERS = {
    "conflict": worker_conflict,
    "probe": worker_probe,
    "weather": worker_weather,
    "hj": worker_hj,
}


def run_worker(
    name: str, python: str, timeout_s: float, workdir: pathlib.Path
) -> tuple[dict | None, Any]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(
        [str(s) for s in SOURCES] + [env.get("PYTHONPATH", "")]
    ).rstrip(os.pathsep)
    out = workdir / f"{name}.atmr"
    command = [
        python,
        str(pathlib.Path(__file__).resolve()),
        "--worker",
        name,
        "--worker-out",
        str(out),
    ]
    run = run_measured(
        command, timeout_s=timeout_s, log_path=workdir / f"{name}.log", env=env, cwd=REPO_ROOT
    )
    return worker_result(run.output), run


# --------------------------------------------------------------------------- reference values


def conflict_reference(table_path: pathlib.Path | None, samples: int, seed: int) -> dict[str, Any]:
    """Collision probability at the thesis's reference state, readings, conventions, Monte
    Carlo."""
    _core_path()
    from dataclasses import replace

    import numpy as np

    from atm_reach.models.conflict import ConflictParameters, simulate_closed_loop
    from atm_reach.problems import PROBLEMS
    from atm_reach.query import PolicyLookup
    from atm_reach.tables import load_table

    state = np.array([CONFLICT_REFERENCE])
    report: dict[str, Any] = {
        "state_km_rad": [6.79, 2.55, 3 * math.pi / 4],
        "thesis": THESIS["conflict"],
    }
    default = (
        load_table(table_path)
        if table_path and table_path.exists()
        else PROBLEMS["conflict"].build(PROBLEMS["conflict"].defaults, None)
    )
    lookup = PolicyLookup(default)
    report["default_reading"] = float(lookup.query(state, default.n_steps).probability[0])
    report["default_reading_maneuver"] = int(lookup.query(state, default.n_steps).maneuver[0])
    parameters = PROBLEMS["conflict"].defaults
    rng = np.random.default_rng(seed)
    starts = np.repeat(state, samples, axis=0)
    own = lambda x, s: np.maximum(lookup.query(x, s).maneuver, 0)  # noqa: E731
    worst = lambda x, a, s, live: np.maximum(lookup.adversary_reply(x, a, s), 0)  # noqa: E731
    report["monte_carlo_policy_vs_table_adversary"] = float(
        simulate_closed_loop(parameters, starts, own, worst, rng, default.grid).mean()
    )
    report["monte_carlo_samples"] = samples
    variants = {
        "other_reading": ConflictParameters.thesis(
            sigma_reading="brownian", sigma_a_reading="per_step_heading_std"
        ),
        "other_sigma_only": ConflictParameters.thesis(sigma_reading="brownian"),
        "other_sigma_a_only": ConflictParameters.thesis(sigma_a_reading="per_step_heading_std"),
        # atm_sim draws an independent turn-rate noise per aircraft: the relative heading gets
        # sqrt(2) x.
        "simulator_relative_heading_noise": replace(
            parameters, heading_noise_std=math.sqrt(2) * parameters.heading_noise_std
        ),
        "exit_value_1": replace(parameters, exit_value=1.0),
        "linear_position_scheme": replace(parameters, integration="linear", window=4),
    }
    for name, variant in variants.items():
        try:
            table = PROBLEMS["conflict"].build(variant, None)
        except ValueError as error:  # e.g. a kernel window the kernel check refuses
            report[name], report[f"{name}_refused"] = None, str(error)
            continue
        report[name] = float(PolicyLookup(table).query(state, table.n_steps).probability[0])
    cooperative = PROBLEMS["conflict-cooperative"].build(
        PROBLEMS["conflict-cooperative"].defaults, None
    )
    report["cooperative"] = float(
        PolicyLookup(cooperative).query(state, cooperative.n_steps).probability[0]
    )
    return report


def refinement_study() -> list[dict[str, Any]]:
    """The reference-state value on grids refined 1.5x and 2x (same domain, horizon, readings)."""
    _core_path()
    from dataclasses import replace

    import numpy as np

    from atm_reach.problems import PROBLEMS
    from atm_reach.query import PolicyLookup

    rows = []
    for factor in (1.0, 1.5, 2.0):
        shape = (int(round(89 * factor)) + 1, int(round(66 * factor)) + 1, int(round(65 * factor)))
        started = time.perf_counter()
        table = PROBLEMS["conflict"].build(
            replace(PROBLEMS["conflict"].defaults, shape=shape), None
        )
        value = (
            PolicyLookup(table).query(np.array([CONFLICT_REFERENCE]), table.n_steps).probability[0]
        )
        rows.append(
            {
                "factor": factor,
                "shape": list(shape),
                "value": float(value),
                "build_s": round(time.perf_counter() - started, 2),
            }
        )
        del table
    return rows


#: The readings of sigma / sigma_a in the refinement study (names as in ``reference``).
READINGS = {
    "default_reading": {},
    "other_sigma_only": {"sigma_reading": "brownian"},
    "other_sigma_a_only": {"sigma_a_reading": "per_step_heading_std"},
    "other_reading": {"sigma_reading": "brownian", "sigma_a_reading": "per_step_heading_std"},
}


def refinement_by_reading(
    samples: int,
    seed: int,
    max_kernel_gb: float,
    factors: tuple[float, ...] = (1.0, 1.5, 2.0),
    out: pathlib.Path | None = None,
) -> list[dict[str, Any]]:
    """Every reading at 1x, 1.5x, 2x refinement, with the kernel window sized from the noise.

    Per (reading, factor): the table value at the reference state, a closed-loop Monte
    Carlo of the table's policy against the table's adversary on the continuous dynamics
    (Eq. 3.29-3.30, ``samples`` runs, out-of-domain runs scored ``exit_value``), the
    position window and the measured per-step tail. A kernel whose estimated storage
    (nnz x 8 bytes) exceeds ``max_kernel_gb`` is not built and says so. Rows are written
    to ``out`` as they come (a long study survives an interruption).
    """
    _core_path()
    import gc

    import numpy as np

    from atm_reach.kernels import Integration, window_width
    from atm_reach.models.conflict import (
        ConflictParameters,
        conflict_grid,
        position_noise_std,
        simulate_closed_loop,
    )
    from atm_reach.problems import PROBLEMS
    from atm_reach.query import PolicyLookup

    rows: list[dict[str, Any]] = []
    state = np.array([CONFLICT_REFERENCE])
    for name, reading in READINGS.items():
        for factor in factors:
            shape = (
                int(round(89 * factor)) + 1,
                int(round(66 * factor)) + 1,
                int(round(65 * factor)),
            )
            parameters = ConflictParameters.thesis(shape=shape, **reading)
            grid = conflict_grid(parameters)
            corner = np.array([[parameters.x1_bounds[1], parameters.x2_bounds[1], 0.0]])
            top = float(position_noise_std(corner, parameters)[0])
            widths = [
                window_width(top / axis.spacing, Integration.CELL, parameters.max_tail_mass / 3.0)
                for axis in grid.axes[:2]
            ]
            kernel_gb = grid.size / 2 * 3 * widths[0] * widths[1] * 8 / 1e9
            row: dict[str, Any] = {
                "reading": name,
                "factor": factor,
                "shape": list(shape),
                "wind_displacement_std_m": parameters.wind_displacement_std,
                "heading_noise_std_rad": parameters.heading_noise_std,
                "max_std_cells": top / grid.axes[0].spacing,
                "position_window": widths,
                "kernel_gb_estimate": round(kernel_gb, 2),
            }
            if kernel_gb > max_kernel_gb:
                row["skipped"] = (
                    f"kernel ~{kernel_gb:.1f} GB > --max-kernel-gb {max_kernel_gb} on a shared "
                    "24 GB machine"
                )
                rows.append(row)
                continue
            started = time.perf_counter()
            table = PROBLEMS["conflict"].build(parameters, None)
            row["build_s"] = round(time.perf_counter() - started, 2)
            lookup = PolicyLookup(table)
            row["value"] = float(lookup.query(state, table.n_steps).probability[0])
            row["max_tail_mass_per_step"] = table.metadata["kernel"]["max_tail_mass_per_step"]
            row["position_window"] = table.metadata["kernel"]["position_window"]
            rng = np.random.default_rng(seed)
            own = lambda x, s, lookup=lookup: np.maximum(lookup.query(x, s).maneuver, 0)  # noqa: E731
            worst = lambda x, a, s, live, lookup=lookup: np.maximum(  # noqa: E731
                lookup.adversary_reply(x, a, s), 0
            )
            outcome = simulate_closed_loop(
                parameters, np.repeat(state, samples, axis=0), own, worst, rng, table.grid
            )
            row["monte_carlo"] = float(outcome.mean())
            row["monte_carlo_stderr"] = float(outcome.std(ddof=1) / np.sqrt(samples))
            row["monte_carlo_samples"] = samples
            rows.append(row)
            print(json.dumps(row), flush=True)
            del table, lookup
            gc.collect()
            if out is not None:
                write_json(out, {"machine": machine_info(), "refinement_by_reading": rows})
    if out is not None:
        write_json(out, {"machine": machine_info(), "refinement_by_reading": rows})
    return rows


def weather_reference() -> dict[str, Any]:
    """Case study 1 and 2 success probabilities for the readings of the storm's drift."""
    _core_path()
    from dataclasses import replace

    import numpy as np

    from atm_reach.models.weather import thesis_cell
    from atm_reach.problems import PROBLEMS
    from atm_reach.query import PolicyLookup

    minute = 60.0
    report: dict[str, Any] = {
        "cs1_state": [-60.0, -10.0, -0.1571],
        "cs2_state": [3620.0, 830.0, -0.0785],
        "cs1_thesis": THESIS["weather_cs1"],
        "cs2_thesis": THESIS["weather_cs2"],
    }
    cs1 = PROBLEMS["weather-cs1"]
    for name, drift in (
        ("drift_per_minute", (7.1 * KM / minute, 6.4 * KM / minute)),
        ("drift_per_5_min", (7.1 * KM / (5 * minute), 6.4 * KM / (5 * minute))),
        ("stationary_cell", (0.0, 0.0)),
    ):
        table = cs1.build(replace(cs1.defaults, drift=drift), None)
        answer = PolicyLookup(table).query(np.array([CS1_REFERENCE]), table.n_steps)
        report[f"cs1_{name}"] = float(answer.probability[0])
    cs2 = PROBLEMS["weather-cs2"]
    for name, per in (("drift_per_minute", "minute"), ("drift_per_5_min", "forecast_interval")):
        table = cs2.build(replace(cs2.defaults, cells=(thesis_cell(per),)), None)
        answer = PolicyLookup(table).query(np.array([CS2_REFERENCE]), table.n_steps)
        report[f"cs2_{name}"] = float(answer.probability[0])
    return report


# --------------------------------------------------------------------------- main


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", type=pathlib.Path, help="JSON results file")
    parser.add_argument(
        "--hj-python",
        default=None,
        help="interpreter of a venv holding hj-reachability (optional)",
    )
    parser.add_argument(
        "--refinement", action="store_true", help="also run the grid-refinement study (slow)"
    )
    parser.add_argument(
        "--mc-samples", type=int, default=20000, help="Monte Carlo runs at the reference state"
    )
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument(
        "--refinement-by-reading",
        type=pathlib.Path,
        metavar="JSON",
        help="only run the refinement study of every reading (1x, 1.5x, 2x, Monte Carlo) and "
        "write it to JSON (e.g. benchmarks/results/bench_reach_refinement.json)",
    )
    parser.add_argument(
        "--max-kernel-gb",
        type=float,
        default=8.0,
        help="refinement study: skip kernels estimated above this storage",
    )
    parser.add_argument(
        "--query-table",
        choices=("conflict", "game"),
        default="conflict",
        help="table the query benchmark asks: the probe (conflict) or the Model 1 game table",
    )
    parser.add_argument(
        "--scale-aircraft",
        type=int,
        nargs="*",
        default=[1000, 5000],
        help="aircraft counts of the pair-tick figures (none: skip them)",
    )
    parser.add_argument("--worker", choices=sorted(WORKERS), help=argparse.SUPPRESS)
    parser.add_argument("--worker-out", type=pathlib.Path, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.worker:
        emit_worker_result(WORKERS[args.worker](args.worker_out))
        return 0
    if args.refinement_by_reading is not None:
        refinement_by_reading(
            args.mc_samples, args.seed, args.max_kernel_gb, out=args.refinement_by_reading
        )
        return 0
    if args.out is None:
        parser.error("--out is required")
    meter = ContentionMeter()
    goals = {
        "conflict_build_s": 5.0,
        "conflict_peak_rss_mb": 1536,
        "weather_rebuild_s": 10.0,
        "query_p99_ms": 2.0,
        "pair_tick_100_ms": 10.0,
        "pair_tick_1000_ms": 50.0,
        "pair_tick_5000_ms": 250.0,
    }
    results: dict[str, Any] = {"machine": machine_info(), "goals": goals}
    failed = False
    with tempfile.TemporaryDirectory(prefix="bench_reach_") as temporary:
        workdir = pathlib.Path(temporary)
        conflict, run = run_worker("conflict", sys.executable, 600, workdir)
        if conflict is None or run.returncode != 0:
            failed = True
            results["conflict_error"] = run.tail()
        results["conflict_build_s"] = round(conflict["build_s"], 3) if conflict else None
        results["conflict_peak_rss_mb"] = round(run.peak_rss_mb, 1) if run.peak_rss_mb else None
        results["conflict_worker_wall_s"] = round(run.wall_s, 3)
        results["conflict_worker_cpu_s"] = round(run.cpu_s, 3) if run.cpu_s is not None else None
        results["conflict_details"] = conflict
        probe, run = run_worker("probe", sys.executable, 900, workdir)
        if probe is None or run.returncode != 0:
            failed = True
            results["probe_error"] = run.tail()
        results["probe_build_s"] = round(probe["build_s"], 3) if probe else None
        results["probe_peak_rss_mb"] = round(run.peak_rss_mb, 1) if run.peak_rss_mb else None
        results["probe_worker_wall_s"] = round(run.wall_s, 3)
        # with its pool
        results["probe_worker_cpu_s"] = round(run.cpu_s, 3) if run.cpu_s is not None else None
        results["probe_details"] = probe
        weather, run = run_worker("weather", sys.executable, 600, workdir)
        if weather is None or run.returncode != 0:
            failed = True
            results["weather_error"] = run.tail()
        results["weather_rebuild_s"] = round(weather["build_s"], 3) if weather else None
        results["weather_peak_rss_mb"] = round(run.peak_rss_mb, 1) if run.peak_rss_mb else None
        results["weather_worker_cpu_s"] = round(run.cpu_s, 3) if run.cpu_s is not None else None
        results["weather_details"] = weather
        hj_python = args.hj_python or sys.executable
        hj, run = run_worker("hj", hj_python, 900, workdir)
        if hj and hj.get("available"):
            results["hj_reachability_s"] = round(hj["solve_s"], 3)
        else:
            results["hj_reachability_s"] = None
            results["hj_reachability_note"] = (hj or {}).get("reason", run.tail(3))
        results["hj_details"] = hj
        from reach_node_figures import measure

        game = workdir / "conflict.atmr"
        node = (
            measure(
                workdir / "probe.atmr",
                log=workdir / "reach_avoid.log",
                game_table=game if game.exists() else None,
                query_table=args.query_table,
            )
            if (workdir / "probe.atmr").exists()
            else {"available": False, "reason": "no conflict-probe table"}
        )
        results["query_p99_ms"] = node.get("query_p99_ms")
        results["query_p50_ms"] = node.get("query_p50_ms")
        results["echo_p99_ms"] = node.get("echo_p99_ms")
        results["echo_p50_ms"] = node.get("echo_p50_ms")
        results["pair_tick_100_ms"] = node.get("pair_tick_ms_median")
        results["node_details"] = node
        scale: dict[str, Any] = {}
        if args.scale_aircraft and (workdir / "probe.atmr").exists():
            from reach_scale import measure as measure_scale

            print(f"[bench_reach] pair ticks at {args.scale_aircraft} aircraft ...", flush=True)
            scale = measure_scale(workdir / "probe.atmr", args.scale_aircraft, args.seed, workdir)
        for count in args.scale_aircraft:
            figures = scale.get(str(count), {})
            results[f"pair_tick_{count}_ms"] = figures.get("tick_ms_median")
            results[f"pairs_evaluated_{count}"] = figures.get("pairs_evaluated")
            results[f"states_decode_{count}_ms"] = figures.get("decode_ms_median")
            results[f"reach_peak_rss_{count}_mb"] = figures.get("peak_rss_mb")
            if not figures.get("available", False):
                results[f"pair_tick_{count}_reason"] = figures.get("reason", "not measured")
        results["scale_details"] = scale
        conflict_values = conflict_reference(workdir / "conflict.atmr", args.mc_samples, args.seed)
        results["reference"] = {"conflict": conflict_values, "weather": weather_reference()}
        if args.refinement:
            results["reference"]["conflict_refinement"] = refinement_study()
    results["contention"] = meter.report()
    write_json(args.out, results)
    conflict_ref = results["reference"]["conflict"]
    weather_ref = results["reference"]["weather"]
    node_rows = []
    details = results["node_details"] if results["node_details"].get("available") else {}
    if details:
        node_rows.append(
            (
                "  others' CPU share",
                f"{details['loaded']['cpu']['other_share']:.0%}",
                "of both CPUs, taken by other processes during those queries",
            )
        )
    for phase, how in (
        ("idle", "no aircraft"),
        ("rebuilding", "ticking and building a weather table"),
    ):
        figures = details.get(phase)
        if figures:
            node_rows.append(
                (
                    f"  {phase} p50/p99 ms",
                    f"{figures['node']['p50_ms']}/{figures['node']['p99_ms']}",
                    f"{how}; echo {figures['echo']['p50_ms']}/{figures['echo']['p99_ms']}, "
                    f"others {figures['cpu']['other_share']:.0%}",
                )
            )
    rows = [
        (
            "conflict_build_s",
            str(results["conflict_build_s"]),
            "goal <= 5 s (kernel + 25 DP steps, full grid)",
        ),
        (
            "conflict_peak_rss_mb",
            str(results["conflict_peak_rss_mb"]),
            "goal <= 1536 MiB (fresh worker)",
        ),
        (
            "probe_build_s",
            str(results["probe_build_s"]),
            "the node's conflict probe (probe, full grid)",
        ),
        (
            "probe_peak_rss_mb",
            str(results["probe_peak_rss_mb"]),
            "fresh worker: the largest of it and its pool's",
        ),
        (
            "weather_rebuild_s",
            str(results["weather_rebuild_s"]),
            "goal <= 10 s (covering + DP, 201x101x40)",
        ),
        ("hj_reachability_s", str(results["hj_reachability_s"]), "deterministic air3d, optional"),
        (
            "query_p99_ms",
            str(results["query_p99_ms"]),
            "goal <= 2 ms (service round trip through ROS, node ticking; table "
            f"{args.query_table})",
        ),
        ("  query_p50_ms", str(results["query_p50_ms"]), "same queries"),
        (
            "  echo_p99_ms",
            str(results["echo_p99_ms"]),
            "baseline: no-work service, alternated with the node",
        ),
        ("  echo_p50_ms", str(results["echo_p50_ms"]), "same"),
        *node_rows,
        (
            "pair_tick_100_ms",
            str(results["pair_tick_100_ms"]),
            "goal <= 10 ms (9900 ordered pairs, in the node)",
        ),
        *[
            (
                f"pair_tick_{count}_ms",
                str(results[f"pair_tick_{count}_ms"]),
                f"goal <= {goals.get(f'pair_tick_{count}_ms', math.nan):g} ms "
                f"({results[f'pairs_evaluated_{count}']} ordered pairs; decode "
                f"{results[f'states_decode_{count}_ms']} ms; peak RSS "
                f"{results[f'reach_peak_rss_{count}_mb']} MiB)",
            )
            for count in args.scale_aircraft
        ],
        (
            "conflict P(collision)",
            f"{conflict_ref['default_reading']:.4f}",
            f"thesis {THESIS['conflict']}",
        ),
        (
            "  other sigma readings",
            f"{conflict_ref['other_reading']:.4f}",
            "Brownian wind, per-step heading std",
        ),
        (
            "  sim heading noise",
            f"{conflict_ref['simulator_relative_heading_noise']:.4f}",
            "sqrt(2) x (two aircraft)",
        ),
        (
            "  exit value 1",
            f"{conflict_ref['exit_value_1']:.4f}",
            "conservative out-of-domain bound",
        ),
        (
            "  Monte Carlo",
            f"{conflict_ref['monte_carlo_policy_vs_table_adversary']:.4f}",
            "table policy vs table adversary, continuous dynamics",
        ),
        (
            "cs1 success",
            f"{weather_ref['cs1_drift_per_minute']:.4f}",
            f"thesis {THESIS['weather_cs1']}",
        ),
        ("  stationary cell", f"{weather_ref['cs1_stationary_cell']:.4f}", "b = 0"),
        (
            "cs2 success",
            f"{weather_ref['cs2_drift_per_minute']:.4f}",
            f"thesis {THESIS['weather_cs2']}",
        ),
        ("  drift per 5 min", f"{weather_ref['cs2_drift_per_5_min']:.4f}", "other reading of b"),
    ]
    for row in results["reference"].get("conflict_refinement", []):
        rows.append(
            (f"  grid x{row['factor']}", f"{row['value']:.4f}", "x".join(map(str, row["shape"])))
        )
    print(format_table(rows))
    print(f"contention: {results['contention']}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
