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
