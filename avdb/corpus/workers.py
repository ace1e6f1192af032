"""Worker processes of the readers: one pool per purpose, made on first use and kept for the run.

Parsing TextGrids and marker files holds the GIL, so threads cannot spread it over cores;
processes can. Children come from a forkserver (a clean process: safe beside DuckDB's and
featurize's threads, and fast to replace after a crash) with the reader modules preloaded.

Stopping is the parent's decision: the workers ignore Ctrl-C (a terminal sends it to them too;
``avdb/corpus/_forkserver.py``), :func:`pool_map` cancels the jobs not yet started when the parent
stops early, for whatever reason, and lets the workers finish the ones in hand, and the pool's own
bookkeeping is never cut in the middle (:func:`signals_deferred`). (Left to the interpreter's exit, a
Ctrl-C'd import hung for good: the workers blocked on a full result pipe nobody read.)
"""

from __future__ import annotations

import atexit
import contextlib
import os
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import ProcessPoolExecutor

_POOLS: dict[str, ProcessPoolExecutor] = {}


def reader_pool(name: str, *, workers: int, preload: tuple[str, ...]) -> ProcessPoolExecutor:
    """The pool ``name`` (``workers`` processes, ``preload`` modules imported by the server)."""
    if name not in _POOLS:
        from multiprocessing import get_context

        ctx = get_context("forkserver")
        ctx.set_forkserver_preload(["avdb.corpus._forkserver", *preload])     # (Ctrl-C ignored from the fork on)
        if not _POOLS:
            atexit.register(shutdown)
        _POOLS[name] = ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_end_with_parent)
    return _POOLS[name]


def _end_with_parent() -> None:
    """In each worker: end when the avdb process that asked for it is gone, however it ended. (Killed
    with ``kill -9``, it left its workers waiting for work for good, and they kept the forkserver.)"""
    import threading
    from multiprocessing import parent_process

    parent = parent_process()
    if parent is None:
        return

    def watch() -> None:
        parent.join()            # returns when the parent's end of its pipe closes: the parent is gone
        os._exit(1)

    threading.Thread(target=watch, name="avdb-parent-watch", daemon=True).start()


@contextlib.contextmanager
def signals_deferred():
    """Ctrl-C and SIGTERM wait until the block is done (then they act as usual): for the pool's own
    bookkeeping — starting workers, queueing jobs, shutting down — which an interrupt in the middle
    could leave waiting for a worker that never started."""
    import signal

    stops = {signal.SIGINT, signal.SIGTERM}
    try:
        before = signal.pthread_sigmask(signal.SIG_BLOCK, stops)
    except (AttributeError, OSError):         # no POSIX signal masks: as before
        yield
        return
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, before)


def pool_map(name: str, fn: Callable, jobs: Iterable, *, workers: int, preload: tuple[str, ...],
             chunksize: int = 1) -> Iterator:
    """``fn(job)`` for every job on pool ``name``, results in order (as ``map``). Stopped early (a
    job's error, the caller's, Ctrl-C, SIGTERM, or a caller that stops reading), the jobs not yet
    started are cancelled and the ones in hand finished before the error goes on."""
    with signals_deferred():
        results = reader_pool(name, workers=workers, preload=preload).map(fn, jobs, chunksize=chunksize)
    try:
        yield from results
    except BaseException:
        stop(name)
        raise


def stop(name: str) -> None:
    """End pool ``name`` now: cancel its waiting jobs, wait for the running ones and the workers."""
    pool = _POOLS.pop(name, None)
    if pool is not None:
        with signals_deferred():
            pool.shutdown(wait=True, cancel_futures=True)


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
