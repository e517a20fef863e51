"""A bounded pool of planning processes for many aircraft at once.

Each worker is a child process (``spawn``: no rclpy state is inherited) that holds an
:class:`~online.OnlinePlanner` - its own compiled CasADi solvers and the last plan of every
callsign it planned - so that one solve never holds the node and two aircraft are planned
in parallel on two cores. A callsign stays with the worker that planned it first (its warm
starts and re-checks need that worker's plan); a new callsign goes to the first free worker.

Jobs are :class:`Ticket` objects queued in submission order. Per callsign:

* a new action goal preempts the callsign's running job (it is asked to stop between
  Algorithm 2.1 stages) and replaces its queued ones;
* a re-plan or re-check replaces the callsign's queued re-plans, and is dropped when an
  action goal of that callsign is already queued;
* jobs of other callsigns are never touched.

The job's inputs are taken when a worker is free (``Ticket.prepare``), so that a plan
starts from the ownship's latest state; the outcome is handed to ``Ticket.on_done`` in the
pool's dispatch thread; Algorithm 2.1 progress to ``Ticket.on_iteration``. A worker that
dies is restarted; its job ends SOLVER_FAILED and its callsigns start cold elsewhere.
"""

from __future__ import annotations

import multiprocessing
import signal
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from multiprocessing.connection import Connection
from multiprocessing.process import BaseProcess

from .algorithm import IterationRecord
from .online import JobOutcome, OnlinePlanner, PlanningJob
from .planner import PlannerSettings, PlanStatus

POLL_PERIOD = 0.05  # wall seconds between checks of a running job's stop flag
# wall seconds the workers get to exit before they are terminated (they hold nothing)
EXIT_TIMEOUT = 2.0


@dataclass(eq=False)
class Ticket:
    """One job for the pool.

    Attributes:
        callsign: the aircraft (jobs of one callsign never run at once).
        prepare: called when a worker is free; returns the job, a JobOutcome (the job
            failed before solving, e.g. no state of the ownship) or None (nothing to do).
        on_done: called with the outcome (None when ``prepare`` gave None).
        on_iteration: called with each Algorithm 2.1 pass of the job.
        is_goal: an action goal (it preempts the callsign's other jobs).
    """

    callsign: str
    prepare: Callable[[], PlanningJob | JobOutcome | None]
    on_done: Callable[[JobOutcome | None], None]
    on_iteration: Callable[[IterationRecord], None] | None = None
    is_goal: bool = False
    stop: threading.Event = field(default_factory=threading.Event)
    done: threading.Event = field(default_factory=threading.Event)
    outcome: JobOutcome | None = None
    preempted: bool = False


def _worker_main(connection, settings: PlannerSettings, warm_up: bool) -> None:
    """A planning process: warm up, then run jobs until told to exit or the parent goes away."""
    from threadpoolctl import threadpool_limits

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent stops its workers itself
    threadpool_limits(limits=1, user_api="blas")
    online = OnlinePlanner(settings)
    backlog: list[tuple] = []
    stopped = False

    def should_stop() -> bool:
        nonlocal stopped
        while connection.poll():
            message = connection.recv()
            if message[0] == "stop":
                stopped = True
            else:
                backlog.append(message)
        return stopped or any(m[0] == "exit" for m in backlog)

    try:
        if warm_up:
            started = time.perf_counter()
            plan = online.warm_up(should_stop=lambda: connection.poll())
            connection.send(
                (
                    "ready",
                    time.perf_counter() - started,
                    "".join(str(q) for q in plan.mode_sequence),
                    float(plan.cost),
                )
            )
        else:
            connection.send(("ready", 0.0, "", float("nan")))
        while True:
            message = backlog.pop(0) if backlog else connection.recv()
            if message[0] == "exit":
                return
            if message[0] == "forget":
                online.forget(message[1])
                continue
            if message[0] != "job":
                continue
            stopped = False
            job: PlanningJob = message[1]
            try:
                outcome = online.run(
                    job,
                    on_iteration=lambda record: connection.send(("iteration", record)),
                    should_stop=should_stop,
                )
            except Exception as error:  # noqa: BLE001 - one bad job must not end the worker
                outcome = JobOutcome(
                    job.callsign,
                    None,
                    PlanStatus.SOLVER_FAILED,
                    f"{type(error).__name__}: {error}",
                )
            connection.send(("done", outcome))
    except (EOFError, OSError, KeyboardInterrupt):
        return


class _Worker:
    """The parent's end of one planning process."""

    def __init__(
        self,
        context,
        index: int,
        settings: PlannerSettings,
        warm_up: bool,
        log: Callable[[str, str], None],
        closing: Callable[[], bool],
    ) -> None:
        self.context, self.index, self.settings, self.warm_up, self.log = (
            context,
            index,
            settings,
            warm_up,
            log,
        )
        self.closing = closing
        # the dispatch thread and forget() both write to the pipe
        self.sending = threading.Lock()
        # set by start()
        self.process: BaseProcess
        self.connection: Connection
        self.ready = False
        self.start()

    def start(self) -> None:
        parent, child = self.context.Pipe()
        self.process = self.context.Process(
            target=_worker_main,
            args=(child, self.settings, self.warm_up),
            name=f"trajectory_planner_worker_{self.index}",
            daemon=True,
        )
        self.process.start()
        child.close()
        self.connection, self.ready = parent, False

    def _note(self, message: tuple) -> None:
        if message[0] == "ready":
            self.ready = True
            _, seconds, modes, cost = message
            self.log(
                "info",
                f"worker {self.index} ready: solvers built on thesis case 1 in {seconds:.1f} s "
                f"(modes {modes or '-'}, cost {cost:.2f})"
                if self.warm_up
                else f"worker {self.index} ready",
            )

    def poll_ready(self) -> None:
        """Read the warm-up report if it has arrived (idle worker)."""
        try:
            while not self.ready and self.connection.poll():
                self._note(self.connection.recv())
        except (EOFError, OSError):
            pass  # noticed by the next job

    def run(self, job: PlanningJob, ticket: Ticket) -> JobOutcome:
        """Send ``job``, relay its progress and stop request, return its outcome (restart if the
        process died)."""
        try:
            self.send(("job", job))
            stop_sent = False
            while True:
                if ticket.stop.is_set() and not stop_sent:
                    self.send(("stop",))
                    stop_sent = True
                if not self.connection.poll(POLL_PERIOD):
                    if not self.process.is_alive():
                        raise EOFError
                    continue
                message = self.connection.recv()
                if message[0] == "done":
                    return message[1]
                if message[0] == "iteration" and ticket.on_iteration is not None:
                    ticket.on_iteration(message[1])
                else:
                    self._note(message)
        except (EOFError, OSError, BrokenPipeError):
            code = self.process.exitcode
            if self.closing():
                return JobOutcome(
                    job.callsign, None, PlanStatus.PREEMPTED, "the planner is shutting down"
                )
            self.log(
                "error",
                f"planning worker {self.index} died (exit code {code}) during the job for "
                f"{job.callsign}; restarting it",
            )
            self.close(timeout=1.0)
            self.start()
            return JobOutcome(
                job.callsign,
                None,
                PlanStatus.SOLVER_FAILED,
                f"the planning process died (exit code {code})",
            )

    def send(self, message: tuple) -> None:
        with self.sending:
            self.connection.send(message)

    def request_exit(self) -> None:
        try:
            self.send(("exit",))
        except (OSError, ValueError):
            pass

    def close(self, timeout: float = EXIT_TIMEOUT) -> None:
        """Ask the process to exit; terminate it if it has not within ``timeout`` (a solve is not
        waited for)."""
        self.request_exit()
        self.process.join(timeout)
        if self.process.is_alive():
            self.process.terminate()
            self.process.join(timeout)
        if self.process.is_alive():
            self.process.kill()
            self.process.join()
        self.connection.close()


class PlannerPool:
    """A bounded pool of planning processes; see the module docstring.

    Args:
        settings: planner settings of every worker.
        workers: number of processes (>= 1).
        warm_up: each worker plans thesis case 1 once at start (its solvers are built
            before the first request; a job arriving first interrupts it).
        log: ``log(level, text)`` with level "info", "warning" or "error".
    """

    def __init__(
        self,
        settings: PlannerSettings,
        workers: int = 2,
        warm_up: bool = True,
        log: Callable[[str, str], None] = lambda level, text: None,
    ) -> None:
        if workers < 1:
            raise ValueError(f"a pool needs at least one worker, not {workers}")
        self._log = log
        self._condition = threading.Condition()
        self._queue: list[Ticket] = []
        self._running: dict[int, Ticket] = {}
        self._pins: dict[str, int] = {}
        self._closing = False
        context = multiprocessing.get_context("spawn")
        self._workers = [
            _Worker(context, k, settings, warm_up, log, lambda: self._closing)
            for k in range(workers)
        ]
        self._threads = [
            threading.Thread(target=self._serve, args=(k,), name=f"planner_pool_{k}", daemon=True)
            for k in range(workers)
        ]
        for thread in self._threads:
            thread.start()

    @property
    def size(self) -> int:
        return len(self._workers)

    @property
    def ready(self) -> bool:
        """Every worker has built its solvers (or was started without warm-up)."""
        return all(worker.ready for worker in self._workers)

    def counts(self) -> tuple[int, int]:
        """(jobs queued, jobs running)."""
        with self._condition:
            return len(self._queue), len(self._running)

    def submit(self, ticket: Ticket) -> None:
        """Queue ``ticket`` under the per-callsign rules of the module docstring."""
        dropped = []
        with self._condition:
            if self._closing:
                dropped.append(ticket)
            else:
                same = [t for t in self._queue if t.callsign == ticket.callsign]
                if not ticket.is_goal and any(t.is_goal for t in same):
                    dropped.append(ticket)
                else:
                    for old in same:
                        if ticket.is_goal or not old.is_goal:
                            self._queue.remove(old)
                            dropped.append(old)
                    if ticket.is_goal:
                        for running in self._running.values():
                            if running.callsign == ticket.callsign:
                                running.preempted = True
                                running.stop.set()
                    self._queue.append(ticket)
                    self._condition.notify_all()
        for old in dropped:
            old.preempted = True
            self._finish(
                old,
                JobOutcome(
                    old.callsign, None, PlanStatus.PREEMPTED, "replaced by a newer request"
                ),
            )

    def forget(self, callsign: str) -> None:
        """Drop the callsign's plan from its worker (the aircraft has left); its next job may go to
        any worker."""
        with self._condition:
            index = self._pins.pop(callsign, None)
        if index is not None:
            try:
                self._workers[index].send(("forget", callsign))
            except (OSError, ValueError):
                pass  # a dead worker has forgotten everything

    def _take(self, index: int) -> Ticket | None:
        busy = {t.callsign for t in self._running.values()}
        for ticket in self._queue:
            if ticket.callsign not in busy and self._pins.get(ticket.callsign, index) == index:
                self._queue.remove(ticket)
                return ticket
        return None

    def _serve(self, index: int) -> None:
        worker = self._workers[index]
        while True:
            with self._condition:
                ticket = None
                while not self._closing and (ticket := self._take(index)) is None:
                    self._condition.wait(None if worker.ready else POLL_PERIOD * 4)
                    if not worker.ready:
                        worker.poll_ready()
                if self._closing:
                    return
                assert ticket is not None  # the wait ends on closing or a ticket
                self._running[index] = ticket
                self._pins[ticket.callsign] = index
            try:
                outcome = self._run(worker, ticket)
            except Exception as error:  # noqa: BLE001 - the pool must survive any one job
                outcome = JobOutcome(
                    ticket.callsign,
                    None,
                    PlanStatus.SOLVER_FAILED,
                    f"{type(error).__name__}: {error}",
                )
            with self._condition:
                del self._running[index]
                if outcome is not None and outcome.message.startswith("the planning process died"):
                    self._pins = {c: k for c, k in self._pins.items() if k != index}
                self._condition.notify_all()
            self._finish(ticket, outcome)

    def _run(self, worker: _Worker, ticket: Ticket) -> JobOutcome | None:
        if ticket.stop.is_set():
            return JobOutcome(
                ticket.callsign,
                None,
                PlanStatus.PREEMPTED,
                "preempted by a newer goal" if ticket.preempted else "canceled",
            )
        job = ticket.prepare()
        if job is None or isinstance(job, JobOutcome):
            return job
        outcome = worker.run(job, ticket)
        if ticket.stop.is_set() and not outcome.planned:
            return JobOutcome(
                ticket.callsign,
                None,
                PlanStatus.PREEMPTED,
                "preempted by a newer goal" if ticket.preempted else "canceled",
                outcome.solve_time,
            )
        return outcome

    def _finish(self, ticket: Ticket, outcome: JobOutcome | None) -> None:
        ticket.outcome = outcome
        try:
            ticket.on_done(outcome)
        # a failing callback must not stop the dispatcher
        except Exception as error:  # noqa: BLE001
            self._log(
                "error",
                f"handling the outcome for {ticket.callsign} failed: {type(error).__name__}: "
                f"{error}",
            )
        finally:
            ticket.done.set()

    def close(self) -> None:
        """Stop every job, end the workers and the dispatch threads."""
        with self._condition:
            self._closing = True
            queued, self._queue = self._queue, []
            for running in self._running.values():
                running.stop.set()
            self._condition.notify_all()
        for ticket in queued:
            ticket.outcome = JobOutcome(
                ticket.callsign, None, PlanStatus.PREEMPTED, "the planner is shutting down"
            )
            ticket.done.set()
        # all at once: a worker in a solve is not waited for
        for worker in self._workers:
            worker.request_exit()
        deadline = time.monotonic() + EXIT_TIMEOUT
        for worker in self._workers:
            worker.process.join(max(deadline - time.monotonic(), 0.0))
        for worker in self._workers:
            worker.close(timeout=1.0)
        for thread in self._threads:
            thread.join(EXIT_TIMEOUT)
