"""Worker processes end with the process that started them (issue 20: reproduce's
workers outlived their killed parent by 49 minutes)."""

import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest

from tlfmctl.workers import process_pool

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
    with pytest.raises(ValueError, match="workers must be an integer"):
        process_pool(bad)
