"""Table builds in a child process: the reach-avoid node runs ``python -m atm_reach.build``.

A build is seconds of CPU-bound numpy/scipy work. Run on a thread of the node's own
interpreter, it holds the GIL in stretches of up to tens of milliseconds between numpy
calls, and every query served meanwhile waits for them. In a child process it shares
nothing with the node but the CPUs: the node's worker thread waits on a pipe (GIL
released), then reads the file the child wrote through :func:`atm_reach.tables.load_table`,
which checks its checksum, problem and parameters like those of any other table file.
A failed child (bad parameters, MemoryError, a crash, a kill) is an error reported to the
caller; the node's process and its served tables are untouched.

The child reads its parameters from a JSON file (``--parameters``, the ``to_dict`` form)
and runs with ``--exit-with-parent``: it exits when its standard input closes, so
:meth:`TableBuilder.stop` or the end of the node's process, however it ends, stops it.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import threading
from pathlib import Path
from typing import Any

from .tables import ReachTable, load_table

#: Environment of the child on top of the node's: one BLAS thread (the DP's sparse products
#: are single-threaded; idle BLAS threads spinning beside them only take CPU from the node).
CHILD_ENVIRONMENT = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
#: Lines of the child's output quoted in a BuildError.
QUOTED_LINES = 6


class BuildError(RuntimeError):
    """The child process did not produce a table (its exit status and last output lines say why)."""


class BuildCancelled(BuildError):
    """:meth:`TableBuilder.stop` was called before or while the build ran."""


class TableBuilder:
    """Runs one table build at a time in a child interpreter (``python -m atm_reach.build``).

    Thread-safe: :meth:`build` blocks its calling thread; :meth:`stop` may come from any
    other thread and ends the running build and every later one.
    """

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._process: subprocess.Popen | None = None
        self._stopped = False

    def build(self, problem: str, parameters: Any, out: Path | None = None) -> ReachTable:
        """Build ``problem`` with ``parameters`` (its parameter dataclass) into ``out`` and load it.

        Args:
            out: the table file to write; None: a temporary file, removed once loaded.

        Returns:
            The table read back from the file, verified to be of ``problem`` with ``parameters``.

        Raises:
            BuildCancelled: :meth:`stop` came first.
            BuildError: the child failed (exit status and output in the message).
            TableError: the written file did not pass the checks of ``load_table``.
        """
        document = parameters.to_dict()
        with tempfile.TemporaryDirectory(prefix="atm_reach_build_") as scratch:
            parameter_file = Path(scratch) / "parameters.json"
            parameter_file.write_text(json.dumps(document))
            out = Path(scratch) / "table.atmr" if out is None else out
            command = [sys.executable, "-m", "atm_reach.build", "--problem", problem, "--out", str(out),
                       "--parameters", str(parameter_file), "--no-progress", "--exit-with-parent"]
            with self._lock:
                if self._stopped:
                    raise BuildCancelled(f"{problem} build cancelled")
                process = subprocess.Popen(command, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                           stderr=subprocess.STDOUT, env={**os.environ, **CHILD_ENVIRONMENT})
                self._process = process
            try:
                output = process.stdout.read().decode("utf-8", "replace")
                status = process.wait()
            finally:
                with self._lock:
                    self._process = None
                process.stdin.close()
                process.stdout.close()
            if self._stopped:
                raise BuildCancelled(f"{problem} build cancelled")
            if status != 0:
                quoted = " | ".join(output.strip().splitlines()[-QUOTED_LINES:]) or "no output"
                raise BuildError(f"{problem} build exited with status {status}: {quoted}")
            return load_table(out, expected_problem=problem, expected_parameters=document)

    def stop(self, timeout_s: float = 2.0) -> None:
        """End the running build (standard input closed, then killed after ``timeout_s``) and refuse new ones."""
        with self._lock:
            self._stopped = True
            process = self._process
        if process is None:
            return
        try:
            process.stdin.close()
        except OSError:
            pass
        try:
            process.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()
