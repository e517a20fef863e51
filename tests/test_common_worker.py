"""atm_common.ros_common.CoalescingWorker: one run at a time, requests joined, errors survived."""

from __future__ import annotations

import queue
import threading

import pytest

from atm_common.ros_common import CoalescingWorker

pytestmark = pytest.mark.unit

WAIT = 60.0  # [s] a hang guard only: every wait below ends on an event


def test_requests_during_a_run_join_one_more_run_with_every_reason():
    started, release = queue.Queue(), threading.Event()
    runs: list[list[str]] = []

    def job(reasons: list[str]) -> None:
        started.put(reasons)
        assert release.wait(WAIT)
        runs.append(reasons)

    worker = CoalescingWorker("test_worker", job, on_error=lambda error: None)
    try:
        worker.request("first")
        assert started.get(timeout=WAIT) == ["first"]
        for reason in ("second", "third", "fourth"):  # while "first" runs
            worker.request(reason)
        release.set()
        assert started.get(timeout=WAIT) == ["second", "third", "fourth"]
    finally:
        worker.stop()
    assert runs == [["first"], ["second", "third", "fourth"]]
    assert worker.coalesced == 3
    assert started.empty()


def test_an_error_goes_to_on_error_and_the_worker_serves_on():
    errors: queue.Queue = queue.Queue()
    served: queue.Queue = queue.Queue()

    def job(reasons: list[str]) -> None:
        if reasons == ["bad"]:
            raise ValueError("bad input")
        served.put(reasons)

    worker = CoalescingWorker("test_worker", job, on_error=errors.put)
    try:
        worker.request("bad")
        error = errors.get(timeout=WAIT)
        assert isinstance(error, ValueError) and str(error) == "bad input"
        worker.request("good")
        assert served.get(timeout=WAIT) == ["good"]
    finally:
        worker.stop()


def test_stop_waits_for_the_run_under_way_and_ends_the_thread():
    started, release = threading.Event(), threading.Event()
    finished: list[str] = []

    def job(reasons: list[str]) -> None:
        started.set()
        assert release.wait(WAIT)
        finished.extend(reasons)

    worker = CoalescingWorker("test_worker", job, on_error=lambda error: None)
    worker.request("last")
    assert started.wait(WAIT)
    worker.request("never")  # pending when stop() comes: not run
    stopper = threading.Thread(target=worker.stop, kwargs={"timeout": WAIT})
    stopper.start()
    release.set()
    stopper.join(WAIT)
    assert not stopper.is_alive() and worker.stopping
    assert finished == ["last"]
