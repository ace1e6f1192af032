"""Worker processes of the readers: one pool per purpose, made on first use and kept for the run.

Parsing TextGrids and marker files holds the GIL, so threads cannot spread it over cores;
processes can. Children come from a forkserver (a clean process: safe beside DuckDB's and
featurize's threads, and fast to replace after a crash) with the reader modules preloaded.
"""

from __future__ import annotations

import atexit
import os
from concurrent.futures import ProcessPoolExecutor

_POOLS: dict[str, ProcessPoolExecutor] = {}


def reader_pool(name: str, *, workers: int, preload: tuple[str, ...]) -> ProcessPoolExecutor:
    """The pool ``name`` (``workers`` processes, ``preload`` modules imported by the server)."""
    if name not in _POOLS:
        from multiprocessing import get_context

        ctx = get_context("forkserver")
        ctx.set_forkserver_preload(list(preload))
        if not _POOLS:
            atexit.register(shutdown)
        _POOLS[name] = ProcessPoolExecutor(max_workers=workers, mp_context=ctx)
    return _POOLS[name]


def drop(name: str) -> None:
    """Forget pool ``name`` (after a crash broke it); the next call makes a new one."""
    pool = _POOLS.pop(name, None)
    if pool is not None:
        pool.shutdown(wait=False, cancel_futures=True)


def shutdown() -> None:
    while _POOLS:
        _POOLS.popitem()[1].shutdown(wait=True)


def cores() -> int:
    """Cores this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:       # not on Linux
        return os.cpu_count() or 1
