"""One registry of controllers: every name is designed, wired and simulated from it."""

import dataclasses

import numpy as np
import pytest

from tlfmctl import TLFM, simulate
from tlfmctl.closedloop import FAST_BLOCK, SLOW_BLOCK, closed_loop
from tlfmctl.registry import (CONTROLLERS, ControllerSpec, controller_spec, design_gains,
                              fast_design_grid, register_controller)

ARM = TLFM()


@pytest.mark.parametrize("name", list(CONTROLLERS))
def test_every_registered_controller_designs_and_wires(name):
    spec = controller_spec(name)
    gains = design_gains(ARM, name)
    assert gains.controller == name
    assert (gains.k is not None) == (spec.fast_block is not None)
    loop = closed_loop(ARM, gains, controller=name)
    assert {s.name for s in loop.syslist} >= {"arm", "reference", SLOW_BLOCK, FAST_BLOCK}


def test_a_new_controller_is_one_registration():
    """A slow law with a larger switching gain, registered once, is designed, wired and
    simulated by name; it really is the law in the loop (tau_s differs from the SMC's)."""
    base = controller_spec("rigid_only")

    def design(arm, gains, solver):
        gains.rho = 2 * gains.rho
        return gains

    spec = register_controller(dataclasses.replace(base, name="strong_smc", design=design))
    try:
        assert design_gains(ARM, "strong_smc").rho == 2 * design_gains(ARM, "rigid_only").rho
        strong = simulate("strong_smc", T=0.05)
        plain = simulate("rigid_only", T=0.05)
        assert strong.sysname == "strong_smc"
        assert not np.allclose(strong.outputs["tau_s[0]"], plain.outputs["tau_s[0]"])
        with pytest.raises(ValueError, match="already registered"):
            register_controller(spec)
    finally:
        del CONTROLLERS["strong_smc"]


def test_unknown_names_list_the_known_ones():
    with pytest.raises(ValueError, match=r"controller must be one of \['composite'"):
        simulate("pid", T=0.1)
    with pytest.raises(ValueError, match="spec must be a ControllerSpec"):
        register_controller("composite")
    with pytest.raises(ValueError, match="spec.name must be an identifier"):
        register_controller(ControllerSpec("a b", "", None, None, None))


def test_design_grid_follows_the_joint_limit():
    arm = TLFM(ARM.params.replace(joint_limit=(np.pi / 2, np.pi / 3)))
    grid = fast_design_grid(arm)
    assert grid[0] == 0.0 and grid[-1] == pytest.approx(np.pi / 3)
