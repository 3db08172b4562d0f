"""``mps validate --workers N``: the drives of :func:`sim.validation.validate` on worker processes.

Each drive (one controller on one episode of one terrain source: its grid run, the twin's verdict and
its physics drive) is one task of the sweep's local pool (:func:`sim.sweep.executors.run_local`:
``forkserver`` workers, at most twice the workers in flight, SIGINT left to this process, every
worker stopped on any exit). A worker runs the task as ``validate([controller], [source], cfg,
only={key})``: the serial code itself, on the same draws (a seed fixes them), with the generators
the serial loop gives that drive (they are seeded per drive by ``(seed, episode index, controller)``,
never passed from one drive to the next). So the records are the serial ones; they come back in
completion order and are put back in the serial order.

The fork server imports :mod:`sim.validation_warm` (the code and the fuzzy tau table, once for all
workers); :func:`start_server` starts it early, so that it warms up while this process draws the
episodes.

API: ``start_server()``; ``pooled_records(keys, cfg, workers=N, progress=None) -> list[dict]``;
``keys`` are ``(source, episode index, controller)`` in the serial order.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from models.errors import RunError

if TYPE_CHECKING:
    from sim.validation import ValidationConfig

Key = tuple[str, int, str]
"""One drive: ``(source, episode index, controller)``."""
PRELOAD = ("sim.validation_warm",)
"""What the fork server imports once for every worker (sim.validation and the fuzzy tau table)."""


@dataclass(frozen=True)
class DriveTask:
    """One drive for a worker (picklable)."""

    key: Key
    cfg: ValidationConfig


def start_server() -> None:
    """Start the fork server now (it imports :data:`PRELOAD` in the background); idempotent."""
    import multiprocessing as mp
    from multiprocessing import forkserver

    mp.get_context("forkserver").set_forkserver_preload(list(PRELOAD))
    forkserver.ensure_running()


def run_drive(task: DriveTask) -> dict[str, Any]:
    """Worker side: the one record of ``task.key``, made by :func:`sim.validation.validate`."""
    from sim.validation import validate

    source, _, name = task.key
    records = validate([name], [source], task.cfg, only=frozenset([task.key]))["episodes"]
    if len(records) != 1:  # the draws in the worker are the parent's: a key always names one drive
        raise RunError(f"drive {task.key} made {len(records)} records in its worker, expected 1")
    return records[0]


def _failed(task: DriveTask, error: str) -> dict[str, Any]:
    source, index, name = task.key
    raise RunError(f"validate --workers: drive {name} {Path(source).name} #{index} failed: {error}")


def pooled_records(
    keys: Sequence[Key],
    cfg: ValidationConfig,
    *,
    workers: int,
    progress: Callable[[int, int, str], None] | None = None,
) -> list[dict[str, Any]]:
    """Run the drives ``keys`` on ``workers`` processes; their records in the order of ``keys``.

    ``progress(done, total, label)`` is called in this process as each drive ends (completion
    order). A drive that raises, or kills its worker, raises RunError (the others are stopped); a bad
    ``workers`` is run_local's InputError, before any drive.
    """
    from sim.sweep.executors import run_local

    by_key: dict[Key, dict[str, Any]] = {}

    def on_row(rec: dict[str, Any]) -> None:
        key = (rec["source"], rec["index"], rec["controller"])
        by_key[key] = rec
        if progress is not None:
            progress(len(by_key), len(keys), f"{rec['controller']} {rec['tile']} #{rec['index']}")

    tasks = [DriveTask(k, cfg) for k in keys]
    run_local(tasks, on_row, workers=workers, fn=run_drive, preload=PRELOAD, failed=_failed)
    return [by_key[k] for k in keys]


__all__ = ["DriveTask", "Key", "pooled_records", "run_drive", "start_server"]
