"""Run tasks as Ray tasks on a Ray cluster: the same contract as
:func:`experiments.running.executor.run_tasks`.

:func:`run_tasks_on_ray` connects to the cluster at ``address`` (``"HOST:PORT"`` of a head
started with ``ray start --head``; ``"local"`` starts a private one on this machine with
``num_cpus`` CPUs; the connection is closed at the end), submits ``function(task)`` for every
task, at most a few per cluster CPU in flight (a task's arguments go through Ray's object
store), and hands each result to
``on_result(index, result)`` in this process as it completes, with one progress bar over the
whole cluster; a task that raised, or whose worker died, is ``on_crash(index, reason)``.  The
functions run in Ray's worker processes: every worker must import this package (on another
machine: the same version installed there).  Ctrl-C or SIGTERM cancels what is still queued
or running and raises :class:`experiments.running.executor.Interrupted`, every finished task handed
over.

A task has a time limit (``timeout`` s, None: none): the Ray worker stops it with an alarm
(``SIGALRM``, :class:`TaskTimedOut`) and, should the task not return to Python, the driver
cancels it (``ray.cancel(force=True)``, which kills its worker) once it has been in flight for
:data:`IN_FLIGHT_PER_CPU` times the limit plus :data:`CANCEL_GRACE_SECONDS` (a task waits for
at most that many ahead of it on its CPU); either way it is ``on_crash(index, "timed out after
N s")``. Connecting to a cluster has its own limit (``connect_timeout``).

Ray is optional (``pip install ".[ray]"``); without it :func:`run_tasks_on_ray` raises
:class:`RayUnavailable` with the command that installs it.
"""

from __future__ import annotations

import logging
import signal
import sys
import threading
import time
from collections.abc import Callable, Sequence

from tqdm import tqdm

from experiments.running.executor import (
    Executor,
    Interrupted,
    single_blas_thread,
    timeout_reason,
)

log = logging.getLogger(__name__)

#: Tasks in flight per cluster CPU: enough to keep every worker busy between two results.
IN_FLIGHT_PER_CPU = 2
#: Seconds past its in-flight bound after which the driver cancels a task that ignored its
#: alarm (see the module doc).
CANCEL_GRACE_SECONDS = 30.0
#: The default limit of a connection to a cluster, s.
CONNECT_TIMEOUT = 30.0


class TaskTimedOut(Exception):
    """A task ran past its time limit (raised in the task by its alarm)."""


def _one_blas_thread(function: Callable, task, timeout: float | None = None):
    """``function(task)`` with one BLAS thread, as the local workers run it, stopped by
    :class:`TaskTimedOut` after ``timeout`` s (an alarm; only in the main thread)."""
    single_blas_thread()
    if timeout is None or threading.current_thread() is not threading.main_thread():
        return function(task)

    def alarm(_signum, _frame):
        raise TaskTimedOut(timeout_reason(timeout))

    previous = signal.signal(signal.SIGALRM, alarm)
    signal.setitimer(signal.ITIMER_REAL, timeout)
    try:
        return function(task)
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


class RayUnavailable(RuntimeError):
    """Ray is not installed."""


def import_ray():
    """The ``ray`` module, or :class:`RayUnavailable` saying how to install it."""
    try:
        import ray
    except ImportError:
        raise RayUnavailable(
            'the Ray executor needs Ray 2.x: pip install ".[ray]" (or pip install "ray>=2.9,<3")'
        ) from None
    return ray


def connect(address: str, num_cpus: int | None = None,
            connect_timeout: float | None = None) -> int:  # fmt: skip
    """Connect to the cluster at ``address`` (``"local"``: start one here with ``num_cpus``
    CPUs); the number of CPUs of the cluster.  Raises ConnectionError when no cluster answers
    (with ``connect_timeout``: none within that many seconds, :func:`probe`; the jobs probe
    before any work, :func:`experiments.cli.executor_from_args`)."""
    ray = import_ray()
    if not ray.is_initialized():
        if address != "local" and connect_timeout is not None:
            probe(address, connect_timeout)
        try:
            if address == "local":
                ray.init(num_cpus=num_cpus, include_dashboard=False, log_to_driver=False)
            else:
                ray.init(address=address, log_to_driver=False)
        except ConnectionError:
            raise
        except Exception as exc:  # noqa: BLE001 - Ray wraps connection failures in several types
            raise ConnectionError(f"no Ray cluster at {address}: {exc}") from None
    return int(ray.cluster_resources().get("CPU", 1))


_PROBE = """
import sys, ray
ray.init(address=sys.argv[1], log_to_driver=False, include_dashboard=False)
ray.shutdown()
"""


def probe(address: str, timeout: float = CONNECT_TIMEOUT) -> None:
    """Raise ConnectionError unless a Ray cluster at ``address`` takes a connection within
    ``timeout`` s (tried in a child process, killed at the limit: ``ray.init`` retries a head
    that is not Ray for minutes and leaves threads behind)."""
    import subprocess

    try:
        done = subprocess.run([sys.executable, "-c", _PROBE, address], capture_output=True,
                              text=True, timeout=timeout)  # fmt: skip
    except subprocess.TimeoutExpired:
        raise ConnectionError(f"no Ray cluster answered at {address} within {timeout:g} s "
                              "(--connect-timeout)") from None  # fmt: skip
    if done.returncode != 0:
        lines = [line for line in done.stderr.splitlines() if line.strip()]
        raise ConnectionError(f"no Ray cluster at {address}: {lines[-1] if lines else ''}")


def run_tasks_on_ray(
    function: Callable,
    tasks: Sequence,
    address: str,
    on_result: Callable[[int, object], None],
    on_crash: Callable[[int, str], None],
    desc: str = "tasks",
    num_cpus: int | None = None,
    timeout: float | None = None,
    connect_timeout: float | None = None,
) -> None:
    """Run ``function(task)`` for every task on the Ray cluster at ``address`` (see the
    module docstring); ``num_cpus`` only for ``address="local"``; each task stopped after
    ``timeout`` s (None: no limit)."""
    if not tasks:
        return
    ray = import_ray()
    connected_here = not ray.is_initialized()
    cpus = connect(address, num_cpus, connect_timeout)
    remote = ray.remote(num_cpus=1, max_retries=0)(_one_blas_thread)
    pending: dict = {}  # object ref -> task index
    submitted_at: dict = {}  # object ref -> time.monotonic() at submission
    bound = None if timeout is None else IN_FLIGHT_PER_CPU * timeout + CANCEL_GRACE_SECONDS
    cancelled: set = set()
    submitted = finished = 0
    stop: list[str] = []

    def request_stop(signum, _frame):
        if stop:  # the second signal: out at once
            raise KeyboardInterrupt
        stop.append(signal.Signals(signum).name)

    previous = {s: signal.signal(s, request_stop) for s in (signal.SIGINT, signal.SIGTERM)}
    progress = tqdm(total=len(tasks), desc=f"{desc} ({cpus} CPUs on Ray)", file=sys.stderr)
    try:
        while (submitted < len(tasks) or pending) and not stop:
            while submitted < len(tasks) and len(pending) < IN_FLIGHT_PER_CPU * cpus:
                ref = remote.remote(function, tasks[submitted], timeout)
                pending[ref] = submitted
                submitted_at[ref] = time.monotonic()
                submitted += 1
            if bound is not None:
                for ref in pending:
                    if ref not in cancelled and time.monotonic() - submitted_at[ref] > bound:
                        ray.cancel(ref, force=True)
                        cancelled.add(ref)
            ready, _ = ray.wait(list(pending), num_returns=1, timeout=0.5)
            for ref in ready:
                index = pending.pop(ref)
                try:
                    result = ray.get(ref)
                except ray.exceptions.RayTaskError as exc:
                    cause = exc.cause if exc.cause is not None else exc
                    if isinstance(cause, TaskTimedOut):
                        on_crash(index, str(cause))
                    else:
                        on_crash(index, f"exception: {type(cause).__name__}: {cause}")
                except ray.exceptions.RayError as exc:
                    if ref in cancelled:  # cancelled at its time limit
                        on_crash(index, timeout_reason(timeout))
                    else:  # the worker died, the node was lost...
                        on_crash(index, f"ray: {type(exc).__name__}: "
                                        f"{str(exc).splitlines()[0]}")  # fmt: skip
                else:
                    on_result(index, result)
                finished += 1
                progress.update(1)
    finally:
        progress.close()
        for ref in pending:
            ray.cancel(ref, force=True)
        for signum, handler in previous.items():
            signal.signal(signum, handler)
        if connected_here:  # leave no Ray threads behind: the job forks workers after this
            ray.shutdown()
    if stop:
        raise Interrupted(stop[0], finished, len(tasks))


def ray_executor(address: str, num_cpus: int | None = None, timeout: float | None = None,
                 connect_timeout: float | None = None) -> Executor:  # fmt: skip
    """The Ray cluster at ``address`` as an :data:`experiments.running.executor.Executor`, each
    task stopped after ``timeout`` s."""

    def execute(function, tasks, on_result, on_crash, desc) -> None:
        run_tasks_on_ray(function, tasks, address, on_result, on_crash, desc, num_cpus,
                         timeout, connect_timeout)  # fmt: skip

    return execute

