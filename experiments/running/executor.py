"""Run independent tasks in worker processes so that a run loses nothing.

:func:`run_tasks` gives each task to one of ``jobs`` worker processes and hands every result
to the caller as soon as it arrives (the caller writes it down at once). What it guarantees:

* **One task's crash is that task's result.** An exception in the task, or the death of its
  worker (``kill -9``, a segfault in native code, the OOM killer), is reported through
  ``on_crash`` with the reason; a new worker takes the place of a dead one and the run goes on.
* **A task has a time limit** (``timeout`` s, None: none). A task still running after it is
  killed with its worker and reported through ``on_crash`` as ``"timed out after N s"``; a
  new worker takes its place.
* **Ctrl-C and SIGTERM stop cleanly.** The first stops dispatching, kills the running tasks'
  workers (a task is a simulation: finishing it could take minutes, and it will be rerun on
  resume), waits at most :data:`STOP_SECONDS` for them, and raises :class:`Interrupted`; every
  result that arrived before it has been handed over. A second signal exits at once (status
  130).
* **No worker outlives the parent.** Workers ask the kernel for SIGKILL when their parent dies
  (Linux ``PR_SET_PDEATHSIG``) and also exit when the parent's end of their pipe closes, so
  ``kill -9`` of the parent leaves none behind stuck in a pipe write.
* Workers ignore SIGINT: a Ctrl-C in a terminal reaches the whole process group, and the
  parent alone decides what stops.

Workers are forked on Linux (they start at once and share the parent's loaded modules), spawned
elsewhere; tasks and results must be picklable.
"""

from __future__ import annotations

import contextlib
import ctypes
import gc
import logging
import multiprocessing
import multiprocessing.connection
import os
import signal
import sys
import time
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import threadpoolctl
from tqdm import tqdm

log = logging.getLogger(__name__)

#: The longest a first Ctrl-C or SIGTERM waits for the running tasks' workers to exit, s.
STOP_SECONDS = 2.0
#: The jobs' default time limit of one fit (a training group's fit and its reproductions), s:
#: the longest fit of the full benchmark took 1.2 s on a 2-core machine (MCCB, push;
#: reports/rail/*/results.csv, fit_seconds), so a limit 500 times that stops only a method
#: that hangs (``--fit-timeout``).
FIT_TIMEOUT = 600.0
#: The jobs' default time limit of one episode, s: the longest episode of the full benchmark
#: took 0.53 s of wall time (WRITING, 15 s simulated; episode_seconds), so a limit over 500
#: times that stops only an episode that hangs (``--episode-timeout``).
EPISODE_TIMEOUT = 300.0
#: Exit status after an interrupt (128 + SIGINT, as shells report Ctrl-C).
INTERRUPT_EXIT_STATUS = 130
_PR_SET_PDEATHSIG = 1


class Interrupted(Exception):
    """The run was stopped by a signal; every result that arrived was handed over."""

    def __init__(self, signal_name: str, finished: int, total: int) -> None:
        super().__init__(f"{signal_name}: stopped after {finished} of {total} tasks")
        self.signal_name = signal_name
        self.finished = finished
        self.total = total


@dataclass
class _Worker:
    process: multiprocessing.Process
    connection: multiprocessing.connection.Connection
    task: int | None = None  # index of the running task, None when idle
    started: float = 0.0  # time.monotonic() when the running task was sent


@dataclass
class _StopRequest:
    """Set by the signal handler; its pipe wakes the dispatcher's wait."""

    wake_read: int
    wake_write: int
    signal_name: str | None = None
    workers: list[_Worker] = field(default_factory=list)


def _context() -> multiprocessing.context.BaseContext:
    method = "fork" if sys.platform.startswith("linux") else "spawn"
    return multiprocessing.get_context(method)


def _die_with_parent(parent_pid: int) -> None:
    """Ask Linux to SIGKILL this process when its parent dies; exit if it is already gone."""
    if sys.platform.startswith("linux"):
        with contextlib.suppress(OSError, AttributeError):
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL)
    if os.getppid() != parent_pid:
        os._exit(1)


def single_blas_thread() -> None:
    """Limit BLAS (OpenBLAS, MKL...) to one thread in this process, for good.

    Called by every job and every worker. The workers already fill the cores, and BLAS threads
    competing for them spin: an MCCB fit of the RAIL reach skill took 67 s instead of 5 s with
    two workers on two cores. And a multi-threaded BLAS rounds differently with the number of
    threads (MCCB's LASA results moved by 1e-6 between 1 and 2), so results would depend on
    the machine's core count; with one thread they do not."""
    threadpoolctl.threadpool_limits(1)


def _worker_main(function: Callable, connection, parent_pid: int) -> None:
    """A worker's loop: receive ``(index, task)``, send ``(index, ok, result or reason)``."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    _die_with_parent(parent_pid)
    single_blas_thread()
    while True:
        try:
            message = connection.recv()
        except (EOFError, OSError):  # the parent is gone
            return
        if message is None:
            return
        index, task = message
        try:
            reply = (index, True, function(task))
        except Exception as exc:  # noqa: BLE001 - a task's failure is its result
            reply = (index, False, f"exception: {type(exc).__name__}: {exc}")
        try:
            connection.send(reply)
        except (BrokenPipeError, EOFError, OSError):
            return
        except Exception as exc:  # noqa: BLE001 - e.g. a result that cannot be pickled
            connection.send((index, False, f"exception: result not sendable: {exc}"))


def _exit_reason(process: multiprocessing.Process) -> str:
    code = process.exitcode
    if code is not None and code < 0:
        try:
            name = signal.Signals(-code).name
        except ValueError:
            name = f"signal {-code}"
        return f"worker killed by {name}"
    return f"worker exited with status {code}"


def timeout_reason(seconds: float) -> str:
    """The reason of a task stopped at its time limit: ``"timed out after N s"``."""
    return f"timed out after {seconds:g} s"


def _start_worker(context, function: Callable) -> _Worker:
    parent_end, child_end = context.Pipe(duplex=True)
    process = context.Process(
        target=_worker_main, args=(function, child_end, os.getpid()), daemon=True
    )
    # A forked child must never collect the parent's garbage: a finaliser of an object the
    # parent left behind (a Ray client's, after a Ray run in the same process) can wait on a
    # lock held by a thread the child does not have, and the worker hangs (seen in the slow
    # tests: a fit's worker stuck in a collection until its 600 s limit). Frozen objects are
    # never collected in the child; the parent unfreezes at once.
    gc.freeze()
    try:
        process.start()
    finally:
        gc.unfreeze()
    child_end.close()
    return _Worker(process, parent_end)


def _stop_workers(workers: Sequence[_Worker], gracefully: bool) -> None:
    """End every worker: idle ones are asked to exit (``gracefully``) or all are terminated;
    the ones still alive after :data:`STOP_SECONDS` are killed."""
    for worker in workers:
        with contextlib.suppress(OSError):
            if gracefully:
                worker.connection.send(None)
            elif worker.process.is_alive():
                worker.process.terminate()
    for worker in workers:
        worker.process.join(STOP_SECONDS / max(len(workers), 1))
    for worker in workers:
        if worker.process.is_alive():
            worker.process.kill()
            worker.process.join(1.0)
        worker.connection.close()


class _Dispatcher:
    """The state of one :func:`run_tasks` call: who runs what, and what has come back."""

    def __init__(self, function, tasks, jobs, on_result, on_crash, stop: _StopRequest,
                 desc: str, timeout: float | None = None) -> None:  # fmt: skip
        self.context = _context()
        self.timeout = timeout
        self.function = function
        self.tasks = tasks
        self.on_result = on_result
        self.on_crash = on_crash
        self.stop = stop
        self.pending = deque(range(len(tasks)))
        self.workers = stop.workers
        self.finished = 0
        # Workers start before the progress bar does: no thread of tqdm's is forked.
        for _ in range(min(jobs, len(tasks))):
            self.workers.append(_start_worker(self.context, function))
        self.progress = tqdm(total=len(tasks), desc=desc, file=sys.stderr)

    def busy(self) -> list[_Worker]:
        return [w for w in self.workers if w.task is not None]

    def dispatch(self) -> None:
        for worker in list(self.workers):
            if worker.task is None and self.pending:
                worker.task = self.pending.popleft()
                worker.started = time.monotonic()
                try:
                    worker.connection.send((worker.task, self.tasks[worker.task]))
                except OSError:  # it died while idle: the task was never started
                    self.pending.appendleft(worker.task)
                    worker.task = None
                    self.replace(worker)

    def replace(self, worker: _Worker) -> None:
        worker.process.join(1.0)
        worker.connection.close()
        self.workers.remove(worker)
        if self.pending:
            self.workers.append(_start_worker(self.context, self.function))

    def collect(self, ready: set, waiting: bool) -> None:
        """Hand over what the busy workers sent (``ready``: what the wait returned; after a
        stop, ``waiting`` is False and only what has already arrived is read)."""
        for worker in self.busy():
            reply = None
            if worker.connection in ready or (not waiting and worker.connection.poll(0)):
                with contextlib.suppress(EOFError, OSError):
                    reply = worker.connection.recv()
            elif not waiting or worker.process.sentinel not in ready:
                continue
            index, worker.task = worker.task, None
            self.finished += 1
            self.progress.update()
            if reply is not None:
                _, ok, payload = reply
                (self.on_result if ok else self.on_crash)(index, payload)
                continue
            worker.process.join(1.0)
            reason = _exit_reason(worker.process)
            log.warning("task %d: %s", index, reason)
            self.on_crash(index, reason)
            self.replace(worker)

    def wait_seconds(self) -> float | None:
        """How long the dispatcher may wait before the first running task's time is up."""
        if self.timeout is None or not self.busy():
            return None
        first = min(w.started for w in self.busy())
        return max(0.0, first + self.timeout - time.monotonic())

    def expire(self) -> None:
        """Kill the workers whose task ran past the time limit; each task is a crash."""
        if self.timeout is None:
            return
        now = time.monotonic()
        for worker in self.busy():
            if now - worker.started < self.timeout or worker.connection.poll(0):
                continue
            index, worker.task = worker.task, None
            worker.process.kill()
            self.finished += 1
            self.progress.update()
            reason = timeout_reason(self.timeout)
            log.warning("task %d: %s", index, reason)
            self.on_crash(index, reason)
            self.replace(worker)

    def run(self) -> None:
        while (self.pending or self.busy()) and self.stop.signal_name is None:
            self.dispatch()
            busy = self.busy()
            waitables = [
                self.stop.wake_read,
                *(w.connection for w in busy),
                *(w.process.sentinel for w in busy),
            ]
            ready = multiprocessing.connection.wait(waitables, self.wait_seconds())
            self.collect(set(ready), waiting=True)
            self.expire()
        if self.stop.signal_name is not None:
            self.collect(set(), waiting=False)


def run_tasks(
    function: Callable,
    tasks: Sequence,
    jobs: int,
    on_result: Callable[[int, object], None],
    on_crash: Callable[[int, str], None],
    desc: str = "tasks",
    timeout: float | None = None,
) -> None:
    """Run ``function(task)`` for every task on ``min(jobs, len(tasks))`` workers, each task
    killed after ``timeout`` s (None: no limit).

    ``on_result(index, result)`` or ``on_crash(index, reason)`` is called in this process, in
    order of completion, once per finished task (``reason``: ``"exception: Type: message"``,
    ``"worker killed by SIGKILL"``, ``"timed out after 300 s"``...). Raises
    :class:`Interrupted` after a first SIGINT or SIGTERM (see the module doc); the callbacks'
    own exceptions propagate after the workers are stopped.
    """
    if not tasks:
        return
    wake_read, wake_write = os.pipe()
    os.set_blocking(wake_write, False)
    stop = _StopRequest(wake_read, wake_write)

    def request_stop(signum, _frame):
        if stop.signal_name is not None:  # the second signal: out at once
            for worker in stop.workers:
                with contextlib.suppress(Exception):
                    worker.process.kill()
            os._exit(INTERRUPT_EXIT_STATUS)
        stop.signal_name = signal.Signals(signum).name
        with contextlib.suppress(OSError):
            os.write(stop.wake_write, b"!")

    previous = {s: signal.signal(s, request_stop) for s in (signal.SIGINT, signal.SIGTERM)}
    dispatcher = None
    try:
        dispatcher = _Dispatcher(function, tasks, jobs, on_result, on_crash, stop, desc, timeout)
        dispatcher.run()
    finally:
        if dispatcher is not None:
            dispatcher.progress.close()
        _stop_workers(stop.workers, gracefully=stop.signal_name is None)
        for signum, handler in previous.items():
            signal.signal(signum, handler)
        os.close(wake_read)
        os.close(wake_write)
    if stop.signal_name is not None:
        raise Interrupted(stop.signal_name, dispatcher.finished, len(tasks))


#: What runs a job's tasks: ``executor(function, tasks, on_result, on_crash, desc)``, the
#: contract of :func:`run_tasks` without its worker count (:func:`local_executor`,
#: :func:`experiments.running.ray_executor.ray_executor`).
Executor = Callable[[Callable, Sequence, Callable[[int, object], None],
                     Callable[[int, str], None], str], None]  # fmt: skip


def local_executor(jobs: int, timeout: float | None = None) -> Executor:
    """The process pool of this machine with ``jobs`` workers, each task killed after
    ``timeout`` s (:func:`run_tasks`)."""

    def execute(function, tasks, on_result, on_crash, desc) -> None:
        run_tasks(function, tasks, jobs, on_result, on_crash, desc=desc, timeout=timeout)

    return execute

