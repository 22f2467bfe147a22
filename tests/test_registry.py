"""One registry of controllers: every name is designed, wired and simulated from it."""

import dataclasses

import numpy as np
import pytest

from tlfmctl import TLFM, simulate
from tlfmctl.closedloop import FAST_BLOCK, SLOW_BLOCK, closed_loop
from tlfmctl import closedloop, registry
from tlfmctl.registry import (CONTROLLERS, ControllerSpec, controller_spec, fast_design_grid,
                              lmi_gains, register_controller)

ARM = TLFM()


@pytest.mark.parametrize("name", list(CONTROLLERS))
def test_every_registered_controller_designs_and_wires(name):
    spec = controller_spec(name)
    gains = lmi_gains(ARM, name)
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
        assert lmi_gains(ARM, "strong_smc").rho == 2 * lmi_gains(ARM, "rigid_only").rho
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


def test_one_design_by_one_name():
    """registry.design_gains (deprecated) is the whole design, not its first stage: the
    digital rigid-only's reaching rate comes from the sampled-loop scan (6.25 1/s at
    2 ms), not the first stage's 50 1/s, whose sampled loop is unstable."""
    with pytest.warns(DeprecationWarning, match="registry.lmi_gains for its first stage"):
        old = registry.design_gains(ARM, "rigid_only", sample_time=0.002)
    whole = closedloop.design_gains(ARM, "rigid_only", sample_time=0.002)
    first = lmi_gains(ARM, "rigid_only", sample_time=0.002)
    assert old.reaching == whole.reaching and np.array_equal(old.lam, whole.lam)
    assert first.reaching[0] > whole.reaching[0]
    radius = np.abs(closedloop.linearize_sampled_loop(ARM, first, controller="rigid_only",
                                                      sample_time=0.002).poles()).max()
    assert radius > 1
    # the digital reaching law is the spec's choice, not the identity of its block
    assert all(controller_spec(c).reaching_law
               for c in ("composite", "rigid_only", "pole_placement", "lqr"))
    assert lmi_gains(ARM, "computed_torque", sample_time=0.002).reaching is None


def test_replace_must_be_a_flag_not_a_truthy_word():
    """register_controller(replace="no") replaced the controller: "no" is truthy."""
    from tlfmctl.registry import CONTROLLERS, controller_spec, register_controller

    before = CONTROLLERS["rigid_only"]
    with pytest.raises(ValueError, match="replace must be True or False, got 'no'"):
        register_controller(controller_spec("rigid_only"), replace="no")
    assert CONTROLLERS["rigid_only"] is before


@pytest.mark.parametrize("ts", [None, 0.002])
def test_the_lmi_sfc_says_what_it_buys_over_the_plants_own_decay(ts):
    """Issue 22: the composite's LMI result carries the fast subsystem's own slowest
    decay over the design grid and the one its gain gives: the plant's, below the
    target, comes from its modal damping alone (without it the fast poles are on the
    imaginary axis, no decay at all); the gain's meets the LMI's certified target."""
    from tlfmctl.perturbation import fast_matrices

    gains = lmi_gains(ARM, "composite", sample_time=ts)
    v = gains.results["k"].variables
    target = registry.FAST_DECAY if ts is None else registry._real_decay(ARM)
    assert 0 < v["open_loop_decay"] < target <= v["closed_loop_decay"] * (1 + 1e-6)
    plants = [registry._fast_plant(ARM, t, ts) for t in fast_design_grid(ARM)]
    assert v["open_loop_decay"] == registry.fast_decay(plants, sample_time=ts)
    undamped = np.linalg.eigvals(fast_matrices(ARM, 0.0, damping=False)[0])
    assert np.abs(undamped.real).max() < 1e-8 * np.abs(undamped).max()
    if ts is None:   # undamped: no decay of its own, and the LMI gain still gives one
        assert registry.fast_decay([fast_matrices(ARM, 0.0, damping=False)]) < 1e-8
