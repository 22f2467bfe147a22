"""Worker processes that end with the process that started them, and computations held
to one BLAS thread.

`concurrent.futures.ProcessPoolExecutor` leaves its workers running when its parent is
killed (SIGKILL, a time limit): they wait on a queue nobody will write to. Measured on
0.2: `tlfmctl reproduce` stopped by its parent's time limit left its two workers running
for 49 minutes. `process_pool` gives each worker a watch on its parent.
"""

import functools
import os
import threading
import time
from concurrent.futures import ProcessPoolExecutor

from threadpoolctl import threadpool_limits

__all__ = ["process_pool", "PARENT_POLL", "one_blas_thread"]


def one_blas_thread(function):
    """Run `function` with BLAS held to one thread (threadpoolctl), then restore it.

    The designs' matrices (tens of states) gain nothing from BLAS threads, and lose a
    lot when processes share the cores: two digital designs at once on two cores took
    35 s each with OpenBLAS's default threads, 12 s each with one (12 s alone either
    way). One thread also keeps the round-off independent of the core count.

    Examples
    --------
    >>> from threadpoolctl import threadpool_info
    >>> @one_blas_thread
    ... def threads():
    ...     return {p["num_threads"] for p in threadpool_info() if p["user_api"] == "blas"}
    >>> threads() <= {1}
    True
    """
    @functools.wraps(function)
    def wrapper(*args, **kwargs):
        with threadpool_limits(limits=1, user_api="blas"):
            return function(*args, **kwargs)
    return wrapper


PARENT_POLL = 0.5
"""Seconds between a worker's checks that its parent is alive."""


def _watch_parent(parent, poll):
    while True:
        time.sleep(poll)
        if os.getppid() != parent:   # re-parented: the starting process is gone
            os._exit(1)


def _start_watch(poll):
    watch = threading.Thread(target=_watch_parent, args=(os.getppid(), poll),
                             name="tlfmctl-parent-watch", daemon=True)
    watch.start()


class _Pool(ProcessPoolExecutor):
    """A ProcessPoolExecutor whose size is public (``workers``)."""

    def __init__(self, workers, poll):
        super().__init__(max_workers=workers, initializer=_start_watch, initargs=(poll,))
        self.workers = workers


def process_pool(workers, *, poll=PARENT_POLL):
    """A `ProcessPoolExecutor` of `workers` processes, each of which exits within `poll`
    seconds of its parent's death.

    Parameters
    ----------
    workers : int
        At least 1.
    poll : float
        Seconds between checks (positive).

    Examples
    --------
    >>> with process_pool(2) as pool:
    ...     sorted(pool.map(abs, [-2, 1]))
    [1, 2]
    """
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers must be an integer of at least 1, got {workers!r}")
    if not (isinstance(poll, (int, float)) and poll > 0):
        raise ValueError(f"poll must be a positive number of seconds, got {poll!r}")
    return _Pool(workers, float(poll))
