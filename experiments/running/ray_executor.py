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

Ray is optional (``pip install ".[ray]"``); without it :func:`run_tasks_on_ray` raises
:class:`RayUnavailable` with the command that installs it.
"""

from __future__ import annotations

import logging
import signal
import sys
from collections.abc import Callable, Sequence

from tqdm import tqdm

from experiments.running.executor import Executor, Interrupted, single_blas_thread

log = logging.getLogger(__name__)

#: Tasks in flight per cluster CPU: enough to keep every worker busy between two results.
IN_FLIGHT_PER_CPU = 2


def _one_blas_thread(function: Callable, task):
    """``function(task)`` with one BLAS thread, as the local workers run it."""
    single_blas_thread()
    return function(task)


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


def connect(address: str, num_cpus: int | None = None) -> int:
    """Connect to the cluster at ``address`` (``"local"``: start one here with ``num_cpus``
    CPUs); the number of CPUs of the cluster.  Raises ConnectionError when no cluster answers."""
    ray = import_ray()
    if not ray.is_initialized():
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


def run_tasks_on_ray(
    function: Callable,
    tasks: Sequence,
    address: str,
    on_result: Callable[[int, object], None],
    on_crash: Callable[[int, str], None],
    desc: str = "tasks",
    num_cpus: int | None = None,
) -> None:
    """Run ``function(task)`` for every task on the Ray cluster at ``address`` (see the
    module docstring); ``num_cpus`` only for ``address="local"``."""
    if not tasks:
        return
    ray = import_ray()
    connected_here = not ray.is_initialized()
    cpus = connect(address, num_cpus)
    remote = ray.remote(num_cpus=1, max_retries=0)(_one_blas_thread)
    pending: dict = {}  # object ref -> task index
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
                pending[remote.remote(function, tasks[submitted])] = submitted
                submitted += 1
            ready, _ = ray.wait(list(pending), num_returns=1, timeout=0.5)
            for ref in ready:
                index = pending.pop(ref)
                try:
                    result = ray.get(ref)
                except ray.exceptions.RayTaskError as exc:
                    cause = exc.cause if exc.cause is not None else exc
                    on_crash(index, f"exception: {type(cause).__name__}: {cause}")
                except ray.exceptions.RayError as exc:  # the worker died, the node was lost...
                    on_crash(index, f"ray: {type(exc).__name__}: {str(exc).splitlines()[0]}")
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


def ray_executor(address: str, num_cpus: int | None = None) -> Executor:
    """The Ray cluster at ``address`` as an :data:`experiments.running.executor.Executor`."""

    def execute(function, tasks, on_result, on_crash, desc) -> None:
        run_tasks_on_ray(function, tasks, address, on_result, on_crash, desc, num_cpus)

    return execute

