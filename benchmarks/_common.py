"""Helpers shared by the benchmarks: machine facts, measured child processes, result files.

Standard library only, so that a benchmark can re-run itself as a worker in another
interpreter (for example a virtual environment holding a reference simulator).
"""

from __future__ import annotations

import datetime
import json
import os
import pathlib
import platform
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

#: The workspace root (the folder holding benchmarks/, scripts/, src/).
REPO_ROOT = pathlib.Path(__file__).resolve().parents[1]
#: Runs a command inside the workspace environment (venv, install/ overlay, loopback DDS).
WITH_ENV = REPO_ROOT / "scripts" / "with_env.sh"
#: Marks the line on which a worker process prints its JSON result.
RESULT_MARKER = "BENCH_RESULT "

MIB = 1024.0 * 1024.0


@dataclass
class ProcessRun:
    """The outcome of one measured child process.

    Attributes:
        returncode: exit code (negative: killed by that signal), None if never reaped.
        wall_s: wall time from launch to exit [s].
        peak_rss_mb: peak resident set size of the child [MiB], from wait4's rusage
            (the largest of the process and of the descendants it waited for).
        cpu_s: user + system CPU time of the child and its waited-for descendants [s].
        timed_out: the child overran its time limit and was stopped.
        output: what it wrote on stdout and stderr.
    """

    returncode: int | None
    wall_s: float
    peak_rss_mb: float | None
    cpu_s: float | None
    timed_out: bool
    output: str

    def tail(self, lines: int = 15) -> str:
        """The last ``lines`` lines of the output, for error messages."""
        return "\n".join(self.output.rstrip().splitlines()[-lines:])


def stop_process_group(
    pgid: int, still_running: Callable[[], bool], grace_s: float = 10.0
) -> None:
    """Stop a process group started with ``start_new_session=True``: SIGINT, then SIGTERM, then
    SIGKILL.

    Args:
        pgid: the group id (the pid of the process that leads it).
        still_running: tells whether the leader has not exited yet; nothing is sent once it has.
        grace_s: how long each signal is given before the next one [s].
    """
    for sig, wait_s in (
        (signal.SIGINT, grace_s),
        (signal.SIGTERM, grace_s / 2),
        (signal.SIGKILL, grace_s / 2),
    ):
        if not still_running():
            return
        try:
            os.killpg(pgid, sig)
        except ProcessLookupError:
            return
        deadline = time.monotonic() + wait_s
        while still_running() and time.monotonic() < deadline:
            time.sleep(0.05)


def run_measured(
    command: Sequence[str],
    *,
    timeout_s: float,
    log_path: pathlib.Path,
    env: dict[str, str] | None = None,
    cwd: pathlib.Path | None = None,
) -> ProcessRun:
    """Run a command in its own process group and measure its wall time, CPU time and peak RSS.

    The child is reaped with ``os.wait4`` so that its own resource usage is known exactly
    (``getrusage(RUSAGE_CHILDREN)`` would mix all children of this process). Its output
    goes to ``log_path`` (a file, so that a chatty child never blocks on a full pipe).
    A child that overruns ``timeout_s`` is stopped with SIGINT (then SIGTERM, SIGKILL)
    sent to its process group.
    """
    outcome: dict[str, Any] = {}
    with open(log_path, "wb") as log:
        started = time.perf_counter()
        process = subprocess.Popen(
            list(command),
            stdin=subprocess.DEVNULL,
            stdout=log,
            stderr=subprocess.STDOUT,
            env=env,
            cwd=cwd,
            start_new_session=True,
        )

        reaped = threading.Event()

        def reap() -> None:
            _, status, usage = os.wait4(process.pid, 0)
            outcome.update(wall_s=time.perf_counter() - started, status=status, usage=usage)
            reaped.set()

        def running() -> bool:
            return not reaped.is_set()

        threading.Thread(target=reap, name=f"wait4-{process.pid}", daemon=True).start()
        try:
            reaped.wait(timeout_s)
        except KeyboardInterrupt:  # the child has its own session, so it did not get the SIGINT
            stop_process_group(process.pid, running)
            raise
        timed_out = running()
        if timed_out:
            stop_process_group(process.pid, running)
            reaped.wait(5.0)
    output = pathlib.Path(log_path).read_text(errors="replace")
    if "status" not in outcome:
        return ProcessRun(None, time.perf_counter() - started, None, None, True, output)
    returncode = os.waitstatus_to_exitcode(outcome["status"])
    process.returncode = returncode  # reaped here, so Popen must not wait for it again
    usage = outcome["usage"]
    return ProcessRun(
        returncode=returncode,
        wall_s=outcome["wall_s"],
        peak_rss_mb=usage.ru_maxrss * 1024.0 / MIB,
        cpu_s=usage.ru_utime + usage.ru_stime,
        timed_out=timed_out,
        output=output,
    )


def worker_result(output: str) -> dict | None:
    """The JSON result a worker printed after RESULT_MARKER (the last such line), or None."""
    for line in reversed(output.splitlines()):
        if line.startswith(RESULT_MARKER):
            try:
                return json.loads(line[len(RESULT_MARKER) :])
            except json.JSONDecodeError:
                return None
    return None


def emit_worker_result(result: dict) -> None:
    """Print a worker's result on one line for ``worker_result`` to find."""
    sys.stdout.flush()
    print(RESULT_MARKER + json.dumps(result), flush=True)


def _cpu_model() -> str:
    try:
        for line in pathlib.Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def _memory_total_mb() -> float | None:
    try:
        for line in pathlib.Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemTotal:"):
                return int(line.split()[1]) * 1024.0 / MIB
    except (OSError, ValueError, IndexError):
        pass
    return None


def _git_commit() -> str | None:
    try:
        result = subprocess.run(
            ["git", "-C", str(REPO_ROOT), "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            timeout=10,
            check=False,
        )
    except (OSError, subprocess.TimeoutExpired):
        return None
    if result.returncode != 0:
        return None
    return result.stdout.strip() or None


def load_average() -> list[float] | None:
    """The 1, 5 and 15 minute load averages, or None where the system has none."""
    try:
        return [round(value, 2) for value in os.getloadavg()]
    except OSError:
        return None


def busy_cpu_seconds() -> float | None:
    """CPU time all processes of this machine have used since boot [s] (/proc/stat), or None."""
    try:
        fields = pathlib.Path("/proc/stat").read_text().splitlines()[0].split()
    except (OSError, IndexError):
        return None
    if fields[0] != "cpu":
        return None
    # user nice system idle iowait irq softirq steal ...: all but idle and iowait are busy.
    ticks = [int(value) for value in fields[1:9]]
    busy = sum(ticks) - ticks[3] - ticks[4]
    return busy / os.sysconf("SC_CLK_TCK")


def own_cpu_seconds() -> float:
    """CPU time of this process and of its reaped children [s]."""
    import resource

    total = 0.0
    for who in (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN):
        usage = resource.getrusage(who)
        total += usage.ru_utime + usage.ru_stime
    return total


class ContentionMeter:
    """How much CPU time processes other than this one and its children took meanwhile.

    Every figure of a wall-time benchmark drops when other work shares the CPUs; this
    tells the reader whether it did.
    """

    def __init__(self) -> None:
        self._wall = time.perf_counter()
        self._busy = busy_cpu_seconds()
        self._own = own_cpu_seconds()

    def report(self) -> dict[str, Any]:
        """{'other_cpu_s', 'other_share'} since construction (share of all CPUs' time), or
        Nones."""
        busy = busy_cpu_seconds()
        wall = time.perf_counter() - self._wall
        if busy is None or self._busy is None or wall <= 0:
            return {"other_cpu_s": None, "other_share": None, "wall_s": wall}
        other = max((busy - self._busy) - (own_cpu_seconds() - self._own), 0.0)
        return {
            "other_cpu_s": round(other, 2),
            "other_share": round(other / (wall * (os.cpu_count() or 1)), 3),
            "wall_s": round(wall, 2),
        }


def machine_info() -> dict[str, Any]:
    """Facts about this machine and interpreter that a benchmark figure depends on."""
    usable: int | None
    try:
        usable = len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        usable = os.cpu_count()
    return {
        "cpu_count": os.cpu_count(),
        "cpus_usable": usable,
        "cpu_model": _cpu_model(),
        "memory_total_mb": _memory_total_mb(),
        "python": platform.python_version(),
        "python_executable": sys.executable,
        "platform": platform.platform(),
        "timestamp_utc": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "git_commit": _git_commit(),
        "load_average_at_start": load_average(),
    }


def write_json(path: pathlib.Path, data: dict) -> None:
    """Write ``data`` as indented JSON, creating the parent folder."""
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(data, indent=2, sort_keys=False) + "\n")


def format_table(
    rows: Sequence[tuple[str, str, str]],
    headers: tuple[str, str, str] = ("figure", "value", "how"),
) -> str:
    """A plain-text table of (name, value, note) rows."""
    widths = [max(len(str(row[i])) for row in [headers, *rows]) for i in range(2)]
    lines = [
        f"{headers[0]:<{widths[0]}}  {headers[1]:>{widths[1]}}  {headers[2]}",
        f"{'-' * widths[0]}  {'-' * widths[1]}  {'-' * len(headers[2])}",
    ]
    lines += [f"{name:<{widths[0]}}  {value:>{widths[1]}}  {note}" for name, value, note in rows]
    return "\n".join(lines)
