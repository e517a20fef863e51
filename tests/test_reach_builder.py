"""Table builds in a child process (atm_reach.builder, ``python -m atm_reach.build --serve``).

The child's table must be bit-for-bit the one an in-process build gives (every array;
the content hash differs only by the build timings in the metadata), parameters that do not
survive the trip must fail loudly, one child must serve many builds (and a dead one be
replaced), and a build must end when it is stopped or when its parent dies -- no orphan
keeps a core busy.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import threading
from dataclasses import replace
from pathlib import Path

import numpy as np
import psutil
import pytest
from ros_helpers import wait_for

from atm_reach.builder import BuildCancelled, BuildError, TableBuilder
from atm_reach.problems import PROBLEMS
from atm_reach.tables import load_table

pytestmark = pytest.mark.unit


def alive(pid: int | None) -> bool:
    """Whether process ``pid`` runs (a zombie does not)."""
    if pid is None:
        return False
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


@pytest.mark.slow
@pytest.mark.parametrize(
    "name, parameters",
    [
        ("conflict-small", PROBLEMS["conflict-small"].defaults),
        # the default thesis cell: the forecast cells must survive the JSON trip exactly
        (
            "weather-cs2",
            replace(
                PROBLEMS["weather-cs2"].defaults,
                shape=(41, 21, 16),
                n_rotation_samples=32,
                horizon_steps=8,
            ),
        ),
    ],
)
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

    builder = TableBuilder()
    with pytest.raises(BuildError, match=r"status 2: .*bad --parameters"):
        builder.build("conflict-small", Garbled(), tmp_path / "never.atmr")
    assert not (tmp_path / "never.atmr").exists()
    # The same child goes on serving.
    pid = builder.child_pid
    assert alive(pid)
    table = builder.build(
        "conflict-small", PROBLEMS["conflict-small"].defaults, tmp_path / "after.atmr"
    )
    assert table.problem == "conflict-small" and builder.child_pid == pid
    builder.stop()


@pytest.mark.slow
def test_one_child_serves_many_builds_and_a_dead_one_is_replaced(tmp_path):
    builder = TableBuilder()
    parameters = PROBLEMS["conflict-small"].defaults
    first = builder.build("conflict-small", parameters, tmp_path / "1.atmr")
    pid = builder.child_pid
    second = builder.build("conflict-small", parameters, tmp_path / "2.atmr")
    assert builder.child_pid == pid
    for key, array in first.arrays().items():
        assert np.array_equal(second.arrays()[key], array), key
    os.kill(pid, signal.SIGKILL)
    wait_for(lambda: not alive(pid), 30.0, "the child to die")
    third = builder.build("conflict-small", parameters, tmp_path / "3.atmr")
    assert builder.child_pid not in (None, pid)
    for key, array in first.arrays().items():
        assert np.array_equal(third.arrays()[key], array), key
    builder.stop()
    assert not alive(builder.child_pid)


def test_stop_ends_a_running_build_and_refuses_new_ones(tmp_path):
    builder = TableBuilder()
    out = tmp_path / "stopped.atmr"
    outcome: list[BaseException] = []

    def run() -> None:
        try:
            builder.build("weather-cs2", PROBLEMS["weather-cs2"].defaults, out)
        except BaseException as error:  # noqa: BLE001 -- recorded for the assertion
            outcome.append(error)

    worker = threading.Thread(target=run)
    worker.start()
    wait_for(lambda: builder.child_pid is not None, 60.0, "the child to start")
    pid = builder.child_pid
    # into the build (the default table takes seconds of CPU)
    child = psutil.Process(pid)
    wait_for(lambda: sum(child.cpu_times()[:2]) > 0.5, 120.0, "the child to be building")
    builder.stop()
    worker.join(timeout=60.0)
    assert not worker.is_alive(), "stop() must end the build"
    assert len(outcome) == 1 and isinstance(outcome[0], BuildCancelled)
    assert not out.exists()
    assert not alive(pid)
    with pytest.raises(BuildCancelled):
        builder.build(
            "conflict-small", PROBLEMS["conflict-small"].defaults, tmp_path / "later.atmr"
        )


@pytest.mark.slow
def test_build_dies_with_its_parent(tmp_path):
    """SIGKILL of the process that started a build ends the build: its standard input closes."""
    out = tmp_path / "orphan.atmr"
    parent = subprocess.Popen(
        [
            sys.executable,
            "-c",
            textwrap.dedent(f"""
        import threading, time
        from pathlib import Path
        from atm_reach.builder import TableBuilder
        from atm_reach.problems import PROBLEMS
        builder = TableBuilder()
        problem = PROBLEMS["weather-cs2"]
        threading.Thread(target=builder.build, daemon=True,
                         args=("weather-cs2", problem.defaults, Path({str(out)!r}))).start()
        while builder.child_pid is None:
            time.sleep(0.01)
        print(builder.child_pid, flush=True)
        time.sleep(600)
        """),
        ],
        stdout=subprocess.PIPE,
        text=True,
    )
    child = None
    try:
        child = int(parent.stdout.readline())  # the child has started the build
        assert alive(child)
        os.kill(parent.pid, signal.SIGKILL)
        parent.wait()
        wait_for(lambda: not alive(child), 30.0, "the build to end with its parent")
        assert not out.exists()
    finally:
        if alive(child):
            os.kill(child, signal.SIGKILL)
