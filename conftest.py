"""Suite-wide pytest hooks (the tests' own fixtures are in tests/conftest.py).

A failure report travels from an xdist worker to the controller pickled. Pytest's long
tracebacks hold the repr of each frame's arguments, and PICOS returns its reprs as
`picos.glyphs.GlStr`, a str subclass that does not unpickle: one failing LMI test then
killed its worker with an INTERNALERROR that hid every other result. So a report whose
failure text does not survive a pickle round trip travels as plain text instead.

The suite runs on as many workers as cores (``-n auto``), so each worker, and each
process it starts (the notebooks' kernels, the CLI runs), holds BLAS to one thread:
with OpenBLAS's default (a thread per core) two workers' designs took three times as
long as one alone (35 s against 12 s each, measured on two cores; `tlfmctl.workers`)."""

import os
import pickle

import pytest
from threadpoolctl import threadpool_limits

for _name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_name, "1")     # for the processes the tests start
_ONE_THREAD = threadpool_limits(limits=1, user_api="blas")   # for this one, held to exit


def plain_longrepr(report):
    """Replace `report.longrepr` by its plain text when it does not round-trip through
    pickle; return the report."""
    longrepr = report.longrepr
    if longrepr is None or isinstance(longrepr, (str, tuple)):
        return report
    try:
        pickle.loads(pickle.dumps(longrepr))
    except Exception:  # any failure to travel: send the words, which always do
        report.longrepr = str.__str__(str(longrepr))
    return report


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    plain_longrepr(outcome.get_result())
