"""Suite-wide pytest hooks (the tests' own fixtures are in tests/conftest.py).

A failure report travels from an xdist worker to the controller pickled. Pytest's long
tracebacks hold the repr of each frame's arguments, and PICOS returns its reprs as
`picos.glyphs.GlStr`, a str subclass that does not unpickle: one failing LMI test then
killed its worker with an INTERNALERROR that hid every other result. So a report whose
failure text does not survive a pickle round trip travels as plain text instead."""

import pickle

import pytest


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
