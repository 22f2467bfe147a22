"""The ordered interconnection: python-control's own answer, one pass, loud when
python-control's internals move, and a clear error for a block that produces NaN."""

import control as ct
import numpy as np
import pytest

from tlfmctl.interconnect import NonFiniteSignal, OrderedInterconnect, check_internals


def _loop(gain=2.0, nan_after=None, law_first=False):
    def out(t, x, u, params):
        if nan_after is not None and t > nan_after:
            return np.array([np.nan])
        return gain * u

    plant = ct.nlsys(lambda t, x, u, p: -x + u, lambda t, x, u, p: x, inputs="u",
                     states="x", outputs="y", name="plant")
    law = ct.nlsys(None, out, inputs="y", outputs="u", name="law")
    return ct.interconnect([law, plant] if law_first else [plant, law], connections=[["plant.u", "law.u"],
                                                      ["law.y", "plant.y"]],
                           inplist=[], outlist=["plant.y", "law.u"])


def test_internals_it_reads_are_there():
    """Fails loudly on a python-control version whose interconnection internals moved
    (the versions it is tested against are pinned in pyproject.toml)."""
    check_internals()
    check_internals(_loop())


def test_a_moved_internal_is_named():
    system = _loop()
    del system.connect_map
    with pytest.raises(RuntimeError, match=r"no longer has \['connect_map'\]"):
        check_internals(system)


def test_ordered_pass_equals_python_controls_fixed_point():
    plain = _loop()
    fast = OrderedInterconnect.from_interconnect(plain, ["plant"])
    for x in (np.array([0.3]), np.array([-2.0])):
        np.testing.assert_array_equal(fast._rhs(0.1, x, np.zeros(0)),
                                      plain._rhs(0.1, x, np.zeros(0)))
        np.testing.assert_array_equal(fast._out(0.1, x, np.zeros(0)),
                                      plain._out(0.1, x, np.zeros(0)))


def test_a_block_with_feedthrough_declared_strictly_proper_is_caught():
    with pytest.raises(ValueError, match="has feedthrough|algebraic loop"):
        OrderedInterconnect.from_interconnect(_loop(law_first=True), ["plant", "law"])


def test_a_nan_names_its_block_where_python_control_says_algebraic_loop():
    plain = _loop(nan_after=0.5)
    with pytest.raises(RuntimeError, match="algebraic loop"):
        plain._rhs(1.0, np.array([0.1]), np.zeros(0))
    fast = OrderedInterconnect.from_interconnect(plain, ["plant"])
    with pytest.raises(NonFiniteSignal, match="block 'law' produced a non-finite u"):
        fast._rhs(1.0, np.array([0.1]), np.zeros(0))


def test_only_interconnections_are_wrapped():
    with pytest.raises(ValueError, match="system must be a control.InterconnectedSystem"):
        OrderedInterconnect.from_interconnect(ct.ss(-1, 1, 1, 0), [])
