"""Worker processes end with the process that started them (issue 20: reproduce's
workers outlived their killed parent by 49 minutes); a long study shows its progress
(issue 21)."""

import os
import signal
import subprocess
import sys
import textwrap
import io
import time
from concurrent.futures import ThreadPoolExecutor

import pytest

from tlfmctl import studies
from tlfmctl.workers import Progress, process_pool

SCRIPT = textwrap.dedent("""
    import os, sys, time
    from tlfmctl.workers import process_pool

    pool = process_pool(2, poll=0.1)
    futures = [pool.submit(os.getpid) for _ in range(8)]
    pids = sorted({f.result() for f in futures})
    for _ in range(2):
        pool.submit(time.sleep, 60)      # the workers are busy when the parent dies
    print(" ".join(map(str, pids)), flush=True)
    time.sleep(60)
""")


def _alive(pid):
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    with open(f"/proc/{pid}/stat") as fh:   # a zombie is gone for our purpose
        return fh.read().split(")")[-1].split()[0] != "Z"


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_workers_exit_when_their_parent_is_killed():
    parent = subprocess.Popen([sys.executable, "-c", SCRIPT], stdout=subprocess.PIPE,
                              text=True)
    try:
        pids = [int(p) for p in parent.stdout.readline().split()]
        assert pids and all(_alive(p) for p in pids)
        parent.send_signal(signal.SIGKILL)
        parent.wait()
        deadline = time.monotonic() + 10.0   # the watch polls every 0.1 s
        while any(_alive(p) for p in pids) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert not any(_alive(p) for p in pids)
    finally:
        if parent.poll() is None:
            parent.kill()


def test_pool_runs_work_and_says_its_size():
    with process_pool(2) as pool:
        assert pool.workers == 2
        assert sorted(pool.map(abs, [-3, 1, -2])) == [1, 2, 3]


@pytest.mark.parametrize("bad", [0, -1, 1.5, True, "2"])
def test_pool_size_is_checked(bad):
    with pytest.raises(ValueError, match="workers must be a positive whole number"):
        process_pool(bad)


class _Terminal(io.StringIO):
    def isatty(self):
        return True


def test_progress_is_a_bar_in_a_terminal_lines_in_a_log_and_nothing_when_off():
    log = io.StringIO()
    with Progress(20, "demo", progress=True, stream=log) as bar:
        for _ in range(20):
            bar.update()
    lines = log.getvalue().splitlines()
    # one line at each tenth done, the last at the end
    assert len(lines) == 10 and lines[-1].startswith("demo: 20/20 (100 %) after ")
    assert lines[0].startswith("demo: 2/20 (10 %)")
    terminal = _Terminal()
    with Progress(5, "bar", progress=True, stream=terminal) as bar:
        bar.update(5)
    assert "bar: 100%" in terminal.getvalue() and "5/5" in terminal.getvalue()
    quiet = io.StringIO()
    with Progress(5, "off", progress=False, stream=quiet) as bar:
        bar.update(5)
    # and by default a study done within PROGRESS_DELAY says nothing
    with Progress(5, "short", stream=quiet) as bar:
        bar.update(5)
    assert quiet.getvalue() == "" and bar.done == 5
    said = []
    with Progress(4, "told", progress=said.append, stream=quiet) as bar:
        bar.update(4)
    assert quiet.getvalue() == "" and said == []     # done within PROGRESS_DELAY
    with pytest.raises(ValueError, match="progress must be None, True, False or a "
                                         "callable taking a line of text, got 'yes'"):
        Progress(5, "x", progress="yes")


def test_jobs_come_back_in_order_and_count_their_sizes(capsys):
    def slow_square(x):
        time.sleep(0.01 * (5 - x))      # the first jobs finish last
        return x * x

    jobs = [(x,) for x in range(5)]
    with ThreadPoolExecutor(3) as pool:
        got = studies.jobs.run_jobs(slow_square, jobs, pool, progress=True, desc="squares",
                                    sizes=[2] * 5)
    assert got == [0, 1, 4, 9, 16]
    err = capsys.readouterr().err.splitlines()
    assert err[-1].startswith("squares: 10/10 (100 %)")
    assert studies.jobs.run_jobs(slow_square, jobs, None) == got
