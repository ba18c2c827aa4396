"""Run a list of sweep items on an engine, stream each record to the journal, return them in order.

:func:`run_items` is the one entry point the benchmarks and ``dbnimit sweep`` use: records already
in the journal (same key and fingerprint) are reused, the rest run on the chosen engine with a
progress bar over items, each finished record is journaled at once, and the records come back as
a list in item order (the order of ``items``, whatever order they finished in).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Sequence

from .engines import ItemFunction, processes, ray_cluster, serial
from .items import Item
from .journal import Journal

__all__ = ["run_items", "default_workers", "engine_name"]


def default_workers() -> int:
    """All cores this process may use (the CPU affinity mask where the platform has one)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:      # pragma: no cover - not Linux
        return os.cpu_count() or 1


def engine_name(workers: int | None, ray: str | None) -> str:
    """A readable label of the engine: ``"serial"``, ``"processes x N"``, ``"ray (local, N CPUs)"``, ``"ray ADDRESS"``."""
    n = workers or default_workers()
    if ray is not None:
        return f"ray (local, {n} CPUs)" if ray == "local" else f"ray {ray}"
    return "serial" if n == 1 else f"processes x {n}"


def run_items(fn: ItemFunction, items: Sequence[Item], shared: Any = None, *, workers: int | None = None,
              ray: str | None = None, journal: str | os.PathLike | None = None, progress: bool = True,
              desc: str = "items") -> list[dict]:
    """The records of ``fn(item, shared)`` for every item, in item order.

    Parameters
    ----------
    fn
        Top-level function ``fn(item, shared) -> dict`` (JSON-ready values); its random draws are seeded
        from the item (:func:`~dbnimit.sweep.engines.call_item`).
    items
        From :func:`~dbnimit.sweep.items.make_items` (unique keys, indices 0..n-1 in order).
    shared
        Read-only data every item needs (skills, demonstrations), shipped once per worker.
    workers
        Local processes (default: all cores); 1 runs the items in this process. With ``ray``, the CPUs of
        a locally started Ray.
    ray
        None: local processes; ``"local"``: start a Ray on this machine; else the address of a running
        Ray cluster (``"auto"``, ``"ray://HOST:10001"``).
    journal
        JSON-lines file the records are streamed to; an existing one is resumed (:class:`~.journal.Journal`).

    Each record gets ``seconds``, the item's wall time in its worker (the one field that differs between
    runs).
    """
    items = list(items)
    for i, item in enumerate(items):
        if item.index != i:
            raise ValueError(f"sweep items: item {item.key!r} has index {item.index}, expected {i}")
    log = Journal(journal) if journal is not None else None
    records: dict[int, dict] = log.done(items) if log is not None else {}
    todo = [item for item in items if item.index not in records]
    n = workers or default_workers()
    if ray is not None:
        stream = ray_cluster(fn, todo, shared, None if ray == "local" else ray, n)
    elif n == 1 or len(todo) <= 1:
        stream = serial(fn, todo, shared)
    else:
        stream = processes(fn, todo, shared, n)
    from tqdm import tqdm

    bar = tqdm(total=len(items), initial=len(records), desc=desc, unit="item", disable=not progress or not todo,
               dynamic_ncols=True)
    try:
        for index, record, seconds in stream:
            record = {**record, "seconds": float(seconds)}
            records[index] = record
            if log is not None:
                log.add(items[index], record)
            bar.update(1)
    finally:
        close = getattr(stream, "close", None)
        if close is not None:
            close()
        bar.close()
    return [records[i] for i in range(len(items))]


def journal_path(out: str | os.PathLike) -> Path:
    """The journal file of an output folder."""
    return Path(out) / "items.jsonl"
