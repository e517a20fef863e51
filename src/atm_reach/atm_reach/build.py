"""Table builder: ``atm-reach-build --problem NAME --out FILE``.

Installed as the ``build_tables`` executable of the ``atm_reach`` package
(``ros2 run atm_reach build_tables --problem conflict --out conflict.atmr``; without the
ROS command line, ``install/lib/atm_reach/build_tables``). ament_python cannot install a
second, top-level console script, so ``atm-reach-build`` is ``python -m atm_reach.build``.

Examples::

    python -m atm_reach.build --list
    python -m atm_reach.build --problem conflict --out tables/conflict.atmr
    python -m atm_reach.build --problem conflict --out /tmp/c.atmr --set integration='"cell"' --set
        exit_value=1
    python -m atm_reach.build --problem weather-cs2 --out /tmp/cs2.atmr --set n_rotation_samples=64

``--parameters FILE`` starts from a complete parameter set in the JSON form a table file
stores (``ReachTable.parameters``, the ``to_dict`` of the problem's parameters) instead of
the defaults; ``--set KEY=VALUE`` then overrides a parameter; VALUE is JSON (``1``, ``0.5``,
``"cell"``, ``[90, 67, 65]``), bare words are taken as strings; dotted keys reach nested
groups (``aircraft.speed=100``). ``--exit-with-parent`` makes the build stop as soon as its
standard input closes, so that a build never outlives the process that started it. Exit
status 0 on success, 2 on bad arguments, 1 on a failed build, 3 when stopped by
``--exit-with-parent``.

``--serve`` keeps one interpreter for many builds (the reach-avoid node's builders,
``atm_reach.builder``): it reads one JSON request per line on standard input,
``{"problem": NAME, "parameters": {...}, "out": FILE}``, writes the table and answers one
JSON line on standard output, ``{"ok": true, "seconds": S}`` or ``{"ok": false, "status":
2 (bad parameters) | 1 (failed build), "error": TEXT}``; anything else it prints goes to
standard error. It runs at a lower CPU priority (``SERVE_NICENESS``) than the node it
builds for, and exits (status 3) the moment standard input closes, mid-build or idle.
"""

from __future__ import annotations

import argparse
import json
import os
import queue
import sys
import threading
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

#: Niceness of a ``--serve`` process: its builds take the CPU the node's queries leave.
SERVE_NICENESS = 10


def _parse_overrides(items: Sequence[str]) -> dict[str, Any]:
    overrides: dict[str, Any] = {}
    for item in items:
        if "=" not in item:
            raise argparse.ArgumentTypeError(f"--set needs KEY=VALUE, got {item!r}")
        key, text = item.split("=", 1)
        try:
            overrides[key.strip()] = json.loads(text)
        except json.JSONDecodeError:
            overrides[key.strip()] = text
    return overrides


def _watch_stdin(lines: queue.Queue | None = None) -> None:
    """Exit the process (status 3) once standard input reaches end of file: the parent is gone or
    done.

    With ``lines``, each line read (one ``--serve`` request) is put on it; without, input is
    discarded.
    """

    def watch() -> None:
        pending = b""
        try:
            # the raw descriptor: no lock held at interpreter shutdown
            while chunk := os.read(0, 65536):
                if lines is None:
                    continue
                pending += chunk
                while b"\n" in pending:
                    line, pending = pending.split(b"\n", 1)
                    lines.put(line)
        except OSError:
            pass
        os._exit(3)

    threading.Thread(target=watch, name="parent-watch", daemon=True).start()


def serve() -> int:
    """Build tables on request until standard input closes (``--serve``, see the module
    docstring)."""
    from .problems import PROBLEMS
    from .tables import save_table

    replies = os.fdopen(os.dup(1), "w", buffering=1)
    os.dup2(2, 1)  # prints of the builds go to standard error
    sys.stdout = sys.stderr
    try:
        os.nice(SERVE_NICENESS)
    except OSError:
        pass
    requests: queue.Queue = queue.Queue()
    _watch_stdin(requests)
    while True:
        started = time.perf_counter()
        try:
            request = json.loads(requests.get())
            problem = PROBLEMS[request["problem"]]
            out = Path(request["out"])
            parameters = problem.from_dict(request["parameters"])
        except (json.JSONDecodeError, KeyError, TypeError, ValueError, AttributeError) as error:
            reply = {
                "ok": False,
                "status": 2,
                "error": f"bad --parameters: {type(error).__name__}: {error}",
            }
        else:
            try:
                save_table(problem.build(parameters, None), out)
                reply = {"ok": True, "seconds": round(time.perf_counter() - started, 3)}
            except (MemoryError, OSError, ValueError) as error:
                reply = {
                    "ok": False,
                    "status": 1,
                    "error": f"{request['problem']} failed: {error}",
                }
        replies.write(json.dumps(reply) + "\n")


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``build_tables`` / ``python -m atm_reach.build``."""
    from .problems import PROBLEMS
    from .tables import save_table

    parser = argparse.ArgumentParser(
        prog="atm-reach-build", description="Build a stochastic reach-avoid policy table."
    )
    parser.add_argument("--problem", choices=sorted(PROBLEMS), help="which problem to solve")
    parser.add_argument("--out", type=Path, help="table file to write (.atmr)")
    parser.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a parameter (repeatable)",
    )
    parser.add_argument(
        "--parameters",
        type=Path,
        metavar="FILE",
        help="start from this complete parameter set (JSON, as stored in a table file)",
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument(
        "--exit-with-parent", action="store_true", help="stop the build when standard input closes"
    )
    parser.add_argument(
        "--list", action="store_true", help="list the problems and their default parameters"
    )
    parser.add_argument(
        "--serve",
        action="store_true",
        help="build on requests read from standard input until it closes (JSON lines)",
    )
    args = parser.parse_args(argv)
    if args.serve:
        return serve()
    if args.list:
        for name, problem in PROBLEMS.items():
            print(f"{name:24s} {problem.description}")
        return 0
    if args.problem is None or args.out is None:
        parser.error("--problem and --out are required (or --list)")
    try:
        overrides = _parse_overrides(args.overrides)
    except argparse.ArgumentTypeError as error:
        parser.error(str(error))
    if args.exit_with_parent:
        _watch_stdin()
    problem = PROBLEMS[args.problem]
    base = problem.defaults
    if args.parameters is not None:
        try:
            base = problem.from_dict(json.loads(args.parameters.read_text()))
        except (OSError, json.JSONDecodeError, KeyError, TypeError, ValueError) as error:
            parser.error(f"bad --parameters {args.parameters}: {type(error).__name__}: {error}")
    try:
        from .problems import parameters_with

        parameters = parameters_with(problem, overrides, base) if overrides else base
    except (KeyError, TypeError, ValueError) as error:
        parser.error(f"bad --set: {error}")
    bar = None
    progress = None
    if not args.no_progress:
        from tqdm import tqdm

        bar = tqdm(
            total=problem.steps(parameters), desc=args.problem, unit="step", file=sys.stderr
        )
        progress = bar.update
    started = time.perf_counter()
    try:
        table = problem.build(parameters, progress)
        digest = save_table(table, args.out)
    except (MemoryError, OSError, ValueError) as error:
        if bar is not None:
            bar.close()
        print(f"atm-reach-build: {args.problem} failed: {error}", file=sys.stderr)
        return 1
    if bar is not None:
        bar.close()
    wall = time.perf_counter() - started
    size_mb = args.out.stat().st_size / 1e6
    print(
        f"{args.problem}: grid {'x'.join(map(str, table.grid.shape))}, {table.n_steps} steps, "
        f"built and written in {wall:.2f} s -> {args.out} ({size_mb:.1f} MB, content "
        f"{digest[:16]})"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
