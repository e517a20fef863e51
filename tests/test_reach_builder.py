"""Table builds in a child process (atm_reach.builder, ``python -m atm_reach.build --parameters``).

The child's table must be bit-for-bit the one an in-process build gives (every array;
the content hash differs only by the build timings in the metadata), parameters that do not survive the trip must fail loudly, and a build must end
when it is stopped or when its parent dies -- no orphan keeps a core busy.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import threading
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from atm_reach.builder import BuildCancelled, BuildError, TableBuilder
from atm_reach.problems import PROBLEMS
from atm_reach.tables import load_table
from ros_helpers import wait_for


def processes_mentioning(text: str) -> list[int]:
    """Pids of live processes whose command line contains ``text``."""
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            command = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode("utf-8", "replace")
            state = (entry / "stat").read_text().rsplit(")", 1)[1].split()[0]
        except OSError:
            continue
        if text in command and state != "Z":
            found.append(int(entry.name))
    return found


@pytest.mark.parametrize("name, parameters", [
    ("conflict-small", PROBLEMS["conflict-small"].defaults),
    # the default thesis cell: the forecast cells must survive the JSON trip exactly
    ("weather-cs2", replace(PROBLEMS["weather-cs2"].defaults, shape=(41, 21, 16), n_rotation_samples=32,
                            horizon_steps=8)),
])
def test_child_build_equals_in_process_build(tmp_path, name, parameters):
    table = TableBuilder().build(name, parameters, tmp_path / "child.atmr")
    reference = PROBLEMS[name].build(parameters, None)
    assert table.problem == name
    assert table.parameters == json.loads(json.dumps(parameters.to_dict()))
    assert table.parameters == reference.parameters
    for key, array in reference.arrays().items():
        assert np.array_equal(table.arrays()[key], array), key
    assert load_table(tmp_path / "child.atmr").content_hash == table.content_hash


def test_parameters_that_do_not_load_fail_with_the_childs_reason(tmp_path):
    class Garbled:
        def to_dict(self):
            return {"shape": "three by four"}

    with pytest.raises(BuildError, match=r"status 2: .*bad --parameters"):
        TableBuilder().build("conflict-small", Garbled(), tmp_path / "never.atmr")
    assert not (tmp_path / "never.atmr").exists()


def test_stop_ends_a_running_build_and_refuses_new_ones(tmp_path):
    builder = TableBuilder()
    out = tmp_path / "stopped.atmr"
    outcome: list[BaseException] = []

    def run() -> None:
        try:
            builder.build("weather-cs2", PROBLEMS["weather-cs2"].defaults, out)
        except BaseException as error:      # noqa: BLE001 -- recorded for the assertion
            outcome.append(error)

    worker = threading.Thread(target=run)
    worker.start()
    wait_for(lambda: processes_mentioning(str(out)), 10.0, "the child to start")
    started = time.monotonic()
    builder.stop()
    worker.join(timeout=10.0)
    assert not worker.is_alive()
    assert time.monotonic() - started < 3.0
    assert len(outcome) == 1 and isinstance(outcome[0], BuildCancelled)
    assert not out.exists()
    assert not processes_mentioning(str(out))
    with pytest.raises(BuildCancelled):
        builder.build("conflict-small", PROBLEMS["conflict-small"].defaults, tmp_path / "later.atmr")


def test_build_dies_with_its_parent(tmp_path):
    """SIGKILL of the process that started a build ends the build: its standard input closes."""
    out = tmp_path / "orphan.atmr"
    parent = subprocess.Popen([sys.executable, "-c", textwrap.dedent(f"""
        from pathlib import Path
        from atm_reach.builder import TableBuilder
        from atm_reach.problems import PROBLEMS
        TableBuilder().build("weather-cs2", PROBLEMS["weather-cs2"].defaults, Path({str(out)!r}))
        """)])
    try:
        wait_for(lambda: len(processes_mentioning(str(out))) == 2, 15.0, "the build to start")
        os.kill(parent.pid, signal.SIGKILL)
        parent.wait()
        wait_for(lambda: not processes_mentioning(str(out)), 3.0, "the build to end with its parent")
        assert not out.exists()
    finally:
        for pid in processes_mentioning(str(out)):
            os.kill(pid, signal.SIGKILL)
