"""Table builds in a child process: the reach-avoid node keeps ``python -m atm_reach.build
--serve``.

A build is seconds of CPU-bound numpy/scipy work. Run on a thread of the node's own
interpreter, it holds the GIL in stretches of up to tens of milliseconds between numpy
calls, and every query served meanwhile waits for them. In a child process it shares
nothing with the node but the CPUs (and the child runs at a lower priority): the node's
worker thread waits on a pipe (GIL released), then reads the file the child wrote through
:func:`atm_reach.tables.load_table`, which checks its checksum, problem and parameters like
those of any other table file. A failed build (bad parameters, MemoryError) is an error
reported to the caller; a child that dies (a crash, a kill) too, and the next build starts
a new one; the node's process and its served tables are untouched.

One child serves every build of a :class:`TableBuilder`, one at a time: the interpreter
start and the imports (about 1 s of a 3 s weather table on these machines) are paid once.
Requests and replies are JSON lines on the child's standard input and output (see
``atm_reach.build``); the child exits as soon as its standard input closes, so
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
from typing import IO, Any

from .tables import ReachTable, load_table

#: Environment of the child on top of the node's: one BLAS thread (the DP's sparse products
#: are single-threaded; idle BLAS threads spinning beside them only take CPU from the node).
CHILD_ENVIRONMENT = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
#: Lines of the child's output quoted in a BuildError.
QUOTED_LINES = 6


class BuildError(RuntimeError):
    """The child process did not produce a table (its exit status and last output lines say
    why)."""


class BuildCancelled(BuildError):
    """:meth:`TableBuilder.stop` was called before or while the build ran."""


class TableBuilder:
    """Runs table builds, one at a time, in a child interpreter it keeps (``python -m
    atm_reach.build --serve``).

    Thread-safe: :meth:`build` blocks its calling thread; :meth:`stop` may come from any
    other thread and ends the running build and every later one.
    """

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._process: subprocess.Popen | None = None
        self._errors: IO[bytes] | None = None  # the child's standard error (a temporary file)
        self._stopped = False

    @property
    def child_pid(self) -> int | None:
        """Process id of the serving child (None before the first build or after it ended)."""
        process = self._process
        return process.pid if process is not None and process.poll() is None else None

    def _child(self) -> subprocess.Popen:
        """The serving child, started if there is none or it died (under the lock)."""
        if self._process is None or self._process.poll() is not None:
            if self._errors is not None:
                self._errors.close()
            self._errors = tempfile.TemporaryFile()
            self._process = subprocess.Popen(
                [sys.executable, "-m", "atm_reach.build", "--serve"],
                stdin=subprocess.PIPE,
                stdout=subprocess.PIPE,
                stderr=self._errors,
                env={**os.environ, **CHILD_ENVIRONMENT},
            )
        return self._process

    def _quoted_errors(self) -> str:
        errors = self._errors
        if errors is None:
            return "no output"
        try:
            errors.seek(0)
            text = errors.read().decode("utf-8", "replace")
        except (OSError, ValueError):
            return "no output"
        return " | ".join(text.strip().splitlines()[-QUOTED_LINES:]) or "no output"

    def build(self, problem: str, parameters: Any, out: Path | None = None) -> ReachTable:
        """Build ``problem`` with ``parameters`` (its parameter dataclass) into ``out`` and load
        it.

        Args:
            out: the table file to write; None: a temporary file, removed once loaded.

        Returns:
            The table read back from the file, verified to be of ``problem`` with ``parameters``.

        Raises:
            BuildCancelled: :meth:`stop` came first.
            BuildError: the build failed or the child died (status and reason in the message).
            TableError: the written file did not pass the checks of ``load_table``.
        """
        document = parameters.to_dict()
        with tempfile.TemporaryDirectory(prefix="atm_reach_build_") as scratch:
            out = Path(scratch) / "table.atmr" if out is None else out
            request = (
                json.dumps({"problem": problem, "parameters": document, "out": str(out)}) + "\n"
            )
            for attempt in range(2):  # a child found dead is replaced once
                with self._lock:
                    if self._stopped:
                        raise BuildCancelled(f"{problem} build cancelled")
                    process = self._child()
                assert process.stdin is not None and process.stdout is not None  # pipes
                try:
                    process.stdin.write(request.encode("utf-8"))
                    process.stdin.flush()
                    line = process.stdout.readline()
                except (OSError, ValueError):  # the child is gone, or stop() closed its pipe
                    line = b""
                if self._stopped:
                    raise BuildCancelled(f"{problem} build cancelled")
                if line:
                    break
                status = process.wait()
                if attempt:
                    raise BuildError(
                        f"{problem} build process exited with status {status}: "
                        f"{self._quoted_errors()}"
                    )
            reply = json.loads(line)
            if not reply.get("ok"):
                raise BuildError(
                    f"{problem} build failed with status {reply.get('status')}: "
                    f"{reply.get('error')}"
                )
            return load_table(out, expected_problem=problem, expected_parameters=document)

    def stop(self, timeout_s: float = 2.0) -> None:
        """End the child (standard input closed, then killed after ``timeout_s``) and refuse new
        builds."""
        with self._lock:
            self._stopped = True
            process = self._process
        if process is None:
            return
        assert process.stdin is not None  # a pipe (see _child)
        try:
            process.stdin.close()
        except OSError:
            pass
        try:
            process.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()
