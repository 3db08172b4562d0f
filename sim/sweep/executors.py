"""Where the runs of a sweep execute: a local process pool (default) or Ray tasks on a cluster.

Both take the list of :class:`~sim.sweep.spec.RunTask` and call ``on_row(row)`` in the main process
as each run finishes (in completion order), so results stream to disk. Both keep only a bounded
number of runs in flight (twice the workers), so an interrupt loses little and memory stays flat.

Local pool: ``concurrent.futures.ProcessPoolExecutor`` with ``forkserver`` workers: no state
inherited from the parent's threads (as with a Ray worker), and the planning stack is imported
once in the fork server (:data:`PRELOAD`), so a new pool starts in a fraction of a second. A run
that kills its worker (a segfault in a native library) breaks the pool: the pool is rebuilt and
the runs that were in flight go again, one at a time; one that kills its worker running alone is
recorded as failed (``WorkerCrashed``), and the others go on. Workers ignore SIGINT: a terminal's
Ctrl-C reaches the whole process group, and the parent (models.signals) stops them itself, with no
traceback from each worker. ``mps validate --workers`` drives its episodes on the same pool
(sim.validation_pool: its own ``preload`` and ``failed``).
"""

from __future__ import annotations

import multiprocessing as mp
import os
import signal
from collections import deque
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from typing import Any

from models.errors import InputError
from sim.sweep.runners import execute_run
from sim.sweep.spec import RunTask

OnRow = Callable[[dict[str, Any]], None]
PRELOAD = ("sim.sweep.runners", "mission.plan", "mission.optimum")
RAY_HINT = "install it with: pip install 'mps-sim[cluster]' (or: pip install 'ray>=2.40' pyarrow)"


def default_workers() -> int:
    """Worker processes by default: the cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not Linux
        return max(1, os.cpu_count() or 1)


def failed_row(task: RunTask, error: str) -> dict[str, Any]:
    """The row of a run that died outside :func:`execute_run` (worker crash, Ray task lost)."""
    from sim.sweep.runners import param_value

    return {
        "run_id": task.run_id,
        "cell": task.cell,
        "seed": task.seed,
        **{k: param_value(v) for k, v in task.params.items()},
        "status": "failed",
        "error": error,
        "wall_s": None,
    }


def run_inline(tasks: Sequence[RunTask], on_row: OnRow) -> None:
    """Run every task in this process, in order (``--workers 0``: debugging, profiling)."""
    for t in tasks:
        on_row(execute_run(t))


def check_workers(workers: object) -> int:
    """``workers`` when it is a whole number of worker processes >= 1; the ``--workers`` error else."""
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise InputError(f"expected a number of worker processes >= 1, got {workers!r}", field="--workers")
    return workers


def run_local(
    tasks: Sequence[Any],  # RunTask for a sweep; any picklable task ``fn`` takes
    on_row: OnRow,
    *,
    workers: int,
    fn: Callable[[Any], dict[str, Any]] = execute_run,
    preload: Sequence[str] = PRELOAD,
    failed: Callable[[Any, str], dict[str, Any]] = failed_row,
) -> None:
    """Run the tasks on ``workers`` local processes (module docstring); ``fn`` runs one task.

    ``preload``: the modules the fork server imports once (if this process has not started it yet);
    ``failed(task, error)``: the row of a task that raised or killed its worker (it may raise instead).
    """
    check_workers(workers)
    queue: deque[Any] = deque(tasks)
    suspects: deque[Any] = deque()  # in flight when a worker died: each goes again, alone
    ctx = mp.get_context("forkserver")
    ctx.set_forkserver_preload(list(preload))
    while queue or suspects:
        pool = ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_ignore_sigint)
        inflight: dict[Future, tuple[Any, bool]] = {}
        broken = False
        try:
            while (queue or suspects or inflight) and not broken:
                if suspects:
                    if not inflight:
                        t = suspects.popleft()
                        inflight[pool.submit(fn, t)] = (t, True)
                else:
                    while queue and len(inflight) < 2 * workers:
                        t = queue.popleft()
                        inflight[pool.submit(fn, t)] = (t, False)
                done, _ = wait(inflight, return_when=FIRST_COMPLETED)
                for fut in done:
                    t, alone = inflight.pop(fut)
                    try:
                        row = fut.result()
                    except BrokenProcessPool:
                        broken = True
                        if alone:
                            on_row(failed(t, "WorkerCrashed: the worker process died during this run"))
                        else:
                            suspects.append(t)
                        continue
                    except Exception as exc:  # e.g. a result that does not pickle
                        row = failed(t, f"{type(exc).__name__}: {exc}")
                    on_row(row)
            if broken:
                suspects.extend(t for t, _ in inflight.values())
                inflight.clear()
        except BaseException:
            _terminate(pool)
            raise
        finally:
            pool.shutdown(wait=not broken, cancel_futures=True)


def _ignore_sigint() -> None:
    """A worker's initializer: SIGINT is the parent's to handle (module docstring)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _terminate(pool: ProcessPoolExecutor) -> None:
    """Stop the pool's worker processes now (an interrupted sweep must not leave runs behind)."""
    procs = getattr(pool, "_processes", None) or {}  # CPython keeps them here; no public API
    for p in list(procs.values()):
        if p.is_alive():
            p.terminate()
    pool.shutdown(wait=False, cancel_futures=True)


def import_ray():
    """Import Ray or raise InputError with the install hint (Ray is the optional ``cluster`` extra)."""
    try:
        import ray
    except ImportError:
        raise InputError(f"--ray needs Ray, which is not installed; {RAY_HINT}", field="--ray") from None
    return ray


def connect_ray(address: str, *, num_cpus: int | None = None) -> Any:
    """Connect to Ray at ``address``; ``auto`` falls back to a new local Ray, ``local`` starts one."""
    ray = import_ray()
    if ray.is_initialized():
        return ray
    kwargs: dict[str, Any] = {
        "include_dashboard": False,
        "log_to_driver": False,
        "configure_logging": False,
    }
    if address == "local":
        ray.init(num_cpus=num_cpus, **kwargs)
        return ray
    try:
        ray.init(address=address, **kwargs)
    except ConnectionError:
        if address != "auto":
            raise InputError(f"no Ray cluster answers at {address!r}", field="--ray") from None
        ray.init(num_cpus=num_cpus, **kwargs)  # no running cluster: a local one, for this sweep
    return ray


def run_ray(
    tasks: Sequence[RunTask],
    on_row: OnRow,
    *,
    address: str,
    num_cpus: int | None = None,
    shutdown: bool = True,
) -> None:
    """Run the tasks as Ray tasks (one CPU each) on the cluster at ``address``."""
    ray = connect_ray(address, num_cpus=num_cpus)
    inflight: dict[Any, RunTask] = {}
    try:
        remote = ray.remote(num_cpus=1, max_retries=1)(execute_run)
        capacity = max(1, int(ray.cluster_resources().get("CPU", 1)))
        queue = deque(tasks)
        while queue or inflight:
            while queue and len(inflight) < 2 * capacity:
                t = queue.popleft()
                inflight[remote.remote(t)] = t
            ready, _ = ray.wait(list(inflight), num_returns=1)
            for ref in ready:
                t = inflight.pop(ref)
                try:
                    row = ray.get(ref)
                except Exception as exc:  # a lost task is a failed run
                    row = failed_row(t, f"RayTaskFailed: {type(exc).__name__}: {str(exc).splitlines()[0]}")
                on_row(row)
    except BaseException:
        for ref in inflight:
            ray.cancel(ref, force=True)
        raise
    finally:
        if shutdown:
            ray.shutdown()
