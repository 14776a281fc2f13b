"""The offline estimate's independent pieces of work (a segment's refit, a switch's relocation)
on the machine's cores: a small thread pool whose map keeps the order of its inputs.

Each task is a pure function of its input (the same arithmetic as in one thread, numba's
passes compiled with nogil, BLAS limited to one thread by the caller), and the results are
used in the inputs' order, so the outputs are the same bits whatever the number of threads
(tests/test_offline_threads.py). `SLPV_OFFLINE_THREADS` sets the number (1: all in the
calling thread); by default two, or one on a single core.
"""

from __future__ import annotations

import os
import threading
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import ThreadPoolExecutor
from typing import TypeVar

T = TypeVar("T")
R = TypeVar("R")

ENV = "SLPV_OFFLINE_THREADS"
DEFAULT = 2  # the causal pipeline's windowed least squares run on every core too (prange)

_pools: dict[int, ThreadPoolExecutor] = {}
_inside = threading.local()  # set in the pool's threads: a nested map runs in its caller


def thread_count() -> int:
    """Threads for the offline estimate's independent tasks (`SLPV_OFFLINE_THREADS`, else two,
    never more than the cores this process may use)."""
    env = os.environ.get(ENV, "").strip()
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    if env:
        try:
            return max(1, int(env))
        except ValueError:
            pass
    return max(1, min(DEFAULT, cores or 1))


def ordered_map(fn: Callable[[T], R], items: Iterable[T]) -> Iterator[R]:
    """fn over items, the results yielded in the items' order (in the calling thread when one
    thread is asked, there is at most one item, or the caller is one of the pool's threads)."""
    work = list(items)
    k = thread_count()
    if k <= 1 or len(work) <= 1 or getattr(_inside, "flag", False):
        return (fn(x) for x in work)
    return _pool(k).map(fn, work)


def _mark() -> None:
    _inside.flag = True


def background(fn: Callable[[], R]) -> Callable[[], R]:
    """fn started on the pool now, its result when the returned function is called (with one
    thread, or from the pool's own threads: fn runs then, in the caller)."""
    k = thread_count()
    if k <= 1 or getattr(_inside, "flag", False):
        return fn
    return _pool(k).submit(fn).result


def _pool(k: int) -> ThreadPoolExecutor:
    pool = _pools.get(k)
    if pool is None:
        pool = _pools[k] = ThreadPoolExecutor(
            k, thread_name_prefix="slpv-offline", initializer=_mark
        )
    return pool
