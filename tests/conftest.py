"""Designs several test modules share: the digital composite's sampled-loop refinement
takes about 15 s, so the suite makes it once."""

import pytest

from tlfmctl import TLFM
from tlfmctl.closedloop import design_gains


@pytest.fixture(scope="session")
def digital_composite_gains():
    """The default arm's digital composite design at 2 ms (read-only: copy before
    changing it)."""
    return design_gains(TLFM(), "composite", sample_time=0.002)


def pytest_collection_modifyitems(config, items):
    """The slow tests (``@pytest.mark.slow``) first, the notebooks (1-2.5 min each) first
    among them, each group in its own order. Under xdist's work stealing the suite then
    ends on many short tests both workers share, not on one long test that one worker
    runs alone while the other waits (a notebook collected last ran its 3 minutes on one
    worker)."""
    items.sort(key=lambda item: (item.get_closest_marker("slow") is None,
                                 "test_notebooks.py" not in item.nodeid))
