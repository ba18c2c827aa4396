"""Where sweep items run: in this process, on a pool of local processes, or on a Ray cluster.

Each engine is a generator over ``(index, record, seconds)`` in the order items *finish*; the
runner (:mod:`dbnimit.sweep.runner`) puts them back in item order. Every engine calls the same
:func:`call_item`, which seeds the global generators from the item (:class:`~.items.seeded`), so a
record depends on the item alone, never on the engine, the worker count or the finishing order.

What is shipped to workers: the item function by reference (module and name: it must be a top-level
function of an importable module), the ``shared`` object once per worker process (local pool: as an
initializer argument; Ray: one ``ray.put`` read by every task), and each item (a small dict).
Workers run single-threaded BLAS (``OMP_NUM_THREADS=OPENBLAS_NUM_THREADS=MKL_NUM_THREADS=1``) so
N workers use N cores and not N × the BLAS threads.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from contextlib import contextmanager
from multiprocessing.reduction import ForkingPickler
from types import MappingProxyType
from typing import Any, Callable, Iterator, Sequence

from ..errors import ConfigError
from .items import Item, seeded

__all__ = ["ItemFunction", "call_item", "serial", "processes", "ray_cluster", "SINGLE_THREAD_ENV"]

ItemFunction = Callable[[Item, Any], dict]
"""``fn(item, shared) -> record``: a top-level function returning a JSON-ready dict."""

SINGLE_THREAD_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


def call_item(fn: ItemFunction, item: Item, shared: Any) -> tuple[int, dict, float]:
    """Run ``fn`` on ``item`` with the generators seeded from it: (index, record, seconds)."""
    started = time.perf_counter()
    with seeded(item.seed):
        record = fn(item, shared)
    if not isinstance(record, dict):
        raise TypeError(f"sweep item function {fn.__name__} returned {type(record).__name__}; expected a dict")
    return item.index, record, time.perf_counter() - started


def serial(fn: ItemFunction, items: Sequence[Item], shared: Any) -> Iterator[tuple[int, dict, float]]:
    """The items one after another in this process."""
    for item in items:
        yield call_item(fn, item, shared)


# ------------------------------------------------------------------------------ local processes
_WORKER: dict[str, Any] = {}


def _mapping_proxy(values: dict) -> MappingProxyType:
    return MappingProxyType(values)


def _reduce_mapping_proxy(proxy: MappingProxyType) -> tuple:
    return _mapping_proxy, (dict(proxy),)


# Demonstrations hold their objects and metadata in read-only mapping proxies, which the standard
# pickler refuses; they are rebuilt from a plain dict copy (Ray's cloudpickle does the same by itself).
ForkingPickler.register(MappingProxyType, _reduce_mapping_proxy)


def _init_worker(fn: ItemFunction, shared: Any) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)     # Ctrl-C is the parent's to handle (it stops the pool)
    _WORKER["fn"], _WORKER["shared"] = fn, shared


def _run_in_worker(item: Item) -> tuple[int, dict, float]:
    return call_item(_WORKER["fn"], item, _WORKER["shared"])


@contextmanager
def _environment(values: dict[str, str]) -> Iterator[None]:
    """``os.environ`` with ``values`` set (inherited by processes started inside), restored after."""
    old = {k: os.environ.get(k) for k in values}
    os.environ.update(values)
    try:
        yield
    finally:
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def processes(fn: ItemFunction, items: Sequence[Item], shared: Any, workers: int) -> Iterator[tuple[int, dict, float]]:
    """The items on ``workers`` local processes, started fresh with ``spawn`` (no forked threads: gtsam's
    TBB pool, tqdm's monitor). A worker that dies raises ``BrokenProcessPool`` here instead of hanging;
    on any exception or Ctrl-C in this process the workers are stopped at once."""
    if workers < 1:
        raise ConfigError(f"--workers: expected at least 1 worker, got {workers}")
    with _environment(SINGLE_THREAD_ENV):
        pool = ProcessPoolExecutor(max_workers=min(workers, max(len(items), 1)), initializer=_init_worker,
                                   initargs=(fn, shared), mp_context=multiprocessing.get_context("spawn"))
        # all workers start now, while the single-thread environment is set
        futures = [pool.submit(_run_in_worker, item) for item in items]
    finished = False
    try:
        for future in as_completed(futures):
            yield future.result()
        finished = True
    finally:
        if not finished:
            for process in list(getattr(pool, "_processes", {}).values()):   # no public "terminate" (3.11)
                process.terminate()
        pool.shutdown(wait=True, cancel_futures=True)


# ------------------------------------------------------------------------------------------ Ray
def _ray():
    try:
        import ray
    except ImportError:
        raise ConfigError("--ray: expected the Ray package; install it with pip install 'dbnimit[ray]'") from None
    return ray


def _ray_call(fn: ItemFunction, item: Item, shared: Any) -> tuple[int, dict, float]:
    return call_item(fn, item, shared)


def ray_cluster(fn: ItemFunction, items: Sequence[Item], shared: Any, address: str | None,
                workers: int | None = None) -> Iterator[tuple[int, dict, float]]:
    """The items as Ray tasks of one CPU each: on the cluster at ``address`` (``"auto"``: the one this
    machine belongs to), or on a Ray started here with ``workers`` CPUs when ``address`` is None.
    Results are read as each task finishes (``ray.wait``); the Ray connection is closed at the end."""
    ray = _ray()
    env = {"env_vars": dict(SINGLE_THREAD_ENV)}
    if address is None:
        ray.init(num_cpus=workers or os.cpu_count() or 1, include_dashboard=False, runtime_env=env,
                 log_to_driver=False, configure_logging=False)
    else:
        ray.init(address=address, runtime_env=env, log_to_driver=False, configure_logging=False)
    try:
        remote = ray.remote(num_cpus=1)(_ray_call)
        shared_ref = ray.put(shared)
        pending = [remote.remote(fn, item, shared_ref) for item in items]
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            yield ray.get(done[0])
    finally:
        ray.shutdown()
