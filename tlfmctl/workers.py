"""Worker processes that end with the process that started them, computations held to
one BLAS thread, and the progress of a long study (`Progress`).

`concurrent.futures.ProcessPoolExecutor` leaves its workers running when its parent is
killed (SIGKILL, a time limit): they wait on a queue nobody will write to. Measured on
0.2: `tlfmctl reproduce` stopped by its parent's time limit left its two workers running
for 49 minutes. `process_pool` gives each worker a watch on its parent.
"""

import functools
import os
import sys
import threading
import time
from concurrent.futures import ProcessPoolExecutor

from threadpoolctl import ThreadpoolController

from .params import check_count

__all__ = ["process_pool", "PARENT_POLL", "one_blas_thread", "blas_held", "Progress",
           "check_progress", "PROGRESS_DELAY", "PROGRESS_LINE_EVERY"]

_CONTROLLER = {"modules": -1, "controller": None}


def blas_held():
    """A context that holds BLAS to one thread and restores it on leaving
    (threadpoolctl's ``limit(limits=1, user_api="blas")``).

    `threadpoolctl.threadpool_limits` looks for the loaded libraries on every entry, 1.4
    ms a time here (2026-12-21), which an LMI design pays on each of its hundreds of
    solves; the controller that found them is kept and found again only when a module
    was imported since (a new BLAS comes with a module), 0.02 ms an entry.

    Examples
    --------
    >>> from threadpoolctl import threadpool_info
    >>> with blas_held():
    ...     held = {p["num_threads"] for p in threadpool_info() if p["user_api"] == "blas"}
    >>> held <= {1}
    True
    """
    if _CONTROLLER["modules"] != len(sys.modules):
        _CONTROLLER["controller"] = ThreadpoolController()
        _CONTROLLER["modules"] = len(sys.modules)
    return _CONTROLLER["controller"].limit(limits=1, user_api="blas")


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
        with blas_held():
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
    workers = check_count("workers", workers)
    if not (isinstance(poll, (int, float)) and poll > 0):
        raise ValueError(f"poll must be a positive number of seconds, got {poll!r}")
    return _Pool(workers, float(poll))


PROGRESS_DELAY = 2.0
"""Seconds a study runs before its progress shows: a short one stays quiet."""

PROGRESS_LINE_EVERY = 30.0
"""Without a terminal, seconds between progress lines (and one at every tenth done)."""


def _in_notebook():
    try:
        from IPython import get_ipython
    except ImportError:
        return False
    shell = get_ipython()
    return shell is not None and "IPKernelApp" in getattr(shell, "config", {})


def check_progress(progress):
    """`progress` as a study takes it (`Progress`), or a ValueError naming it: None, True,
    False or a callable taking a line of text. A study checks it before its work."""
    if not (progress is None or isinstance(progress, bool) or callable(progress)):
        raise ValueError("progress must be None, True, False or a callable taking a "
                         f"line of text, got {progress!r}")
    return progress


class Progress:
    """How far a study has come: a tqdm bar in a terminal or a notebook, progress lines
    on stderr where there is none (a log, CI), or nothing.

    Parameters
    ----------
    total : int
        Units of work (runs, draws).
    desc : str
        What is being done, e.g. ``"monte_carlo"``.
    progress : bool, callable or None
        None (default): a bar in a terminal or a Jupyter kernel, lines on `stream`
        otherwise, and nothing at all for a study done within `PROGRESS_DELAY` s; True:
        show it from the start; False: never; a callable (``print``, a logger's
        method): called with each progress line.
    stream : file, optional
        Default ``sys.stderr``.

    Examples
    --------
    >>> with Progress(3, "demo", progress=False) as bar:
    ...     for _ in range(3):
    ...         bar.update()
    >>> bar.done
    3
    """

    def __init__(self, total, desc, progress=None, stream=None):
        check_progress(progress)
        self.total, self.desc, self.done = int(total), str(desc), 0
        self._stream = sys.stderr if stream is None else stream
        self._say = progress if callable(progress) else self._print
        self._start = time.monotonic()
        self._bar, self._lines, self._last, self._tenth = None, False, self._start, 0
        if progress is False or self.total <= 0:
            return
        delay = 0.0 if progress is True else PROGRESS_DELAY
        terminal = getattr(self._stream, "isatty", lambda: False)()
        if not callable(progress) and (terminal or _in_notebook()):
            from tqdm.std import tqdm
            self._bar = tqdm(total=self.total, desc=self.desc, file=self._stream,
                             delay=delay, dynamic_ncols=True, leave=True)
        else:
            self._lines, self._delay = True, delay

    def update(self, n=1):
        """Count `n` more units done."""
        self.done += n
        if self._bar is not None:
            self._bar.update(n)
        elif self._lines:
            now = time.monotonic()
            tenth = 10 * self.done // self.total
            if now - self._start >= self._delay and (
                    tenth > self._tenth or now - self._last >= PROGRESS_LINE_EVERY
                    or self.done == self.total):
                self._tenth, self._last = tenth, now
                self._say(f"{self.desc}: {self.done}/{self.total} "
                          f"({100 * self.done // self.total} %) after "
                          f"{now - self._start:.0f} s")

    def _print(self, line):
        print(line, file=self._stream, flush=True)

    def close(self):
        if self._bar is not None:
            self._bar.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
