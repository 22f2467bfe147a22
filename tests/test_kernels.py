"""The compiled inner loop (`tlfmctl._kernels`): q'' and the RK4 and ROS2 steps under a
held torque, against the numpy model and steppers they replace, an independent
computation (numpy's LAPACK solve and matmul order, the kernel's loops)."""

import numpy as np
import pytest

from tlfmctl import TLFM, TLFMParams
from tlfmctl.controllers import DISTURBANCE_AMPLITUDE
from tlfmctl.stepping import (ROSENBROCK_STEP, ArmBatch, friction_rate, held_batch_stepper,
                              held_stepper, is_stiff)


def _state(arm, seed):
    rng = np.random.default_rng(seed)
    x = np.concatenate([rng.uniform(-1, 1, 2), 1e-3 * rng.normal(size=arm.n_dof - 2),
                        rng.normal(size=2), 0.05 * rng.normal(size=arm.n_dof - 2)])
    return x, rng.normal(size=2)


def _numpy_rhs(arm, amp):
    n = arm.n_dof

    def rhs(t, x, tau):
        q, qd = x[:n], x[n:]
        push = amp * np.sin(np.pi * q[:2]) * np.sin(np.pi * qd[:2])
        return np.concatenate([qd, arm.accelerations(q, qd, tau + push)])
    return rhs


def test_compiled_accelerations_are_the_model_s():
    arms = [TLFM(), TLFM(TLFMParams(joint_coulomb=(0.3, 0.1), payload_mass=0.4)),
            TLFM(n_modes=(3, 4))]
    for i, arm in enumerate(arms):
        x, tau = _state(arm, i)
        n = arm.n_dof
        got = ArmBatch([arm]).accelerations(x[None, :n], x[None, n:], tau[None])[0]
        ref = arm.accelerations(x[:n], x[n:], tau)
        np.testing.assert_allclose(got, ref, rtol=1e-12, atol=1e-12 * np.abs(ref).max())


@pytest.mark.parametrize("params, h, stiff, rtol", [
    (TLFMParams(), 5e-4, False, 1e-11),                                  # RK4
    (TLFMParams(modal_damping=0.3), 1.0e-4, False, 1e-11),               # heavy damping
    # ROS2: its central-difference Jacobian (step 1e-7) divides the two computations'
    # round-off in q'' by 1e-7, so the steps agree to about 1e-9
    (TLFMParams(joint_coulomb=(0.3, 0.1)), ROSENBROCK_STEP, True, 1e-8)])
def test_compiled_steps_are_the_numpy_steppers(params, h, stiff, rtol):
    arm = TLFM(params)
    assert is_stiff(friction_rate(arm), h) == stiff
    x, tau = _state(arm, 3)
    for amp in (0.0, DISTURBANCE_AMPLITUDE):
        ref = held_stepper(arm, h, _numpy_rhs(arm, amp))(0.0, x, tau)(0.0, x, 8)
        got = held_batch_stepper(ArmBatch([arm]), h, amp)(0.0, x[None], tau[None])
        got = got(0.0, x[None], 8)[0]
        np.testing.assert_allclose(got, ref, rtol=rtol, atol=1e-13)
        assert not np.array_equal(got, x)


def test_a_member_steps_the_same_bit_for_bit_in_any_batch():
    arms = [TLFM(), TLFM(TLFMParams(payload_mass=0.3)), TLFM(TLFMParams(modal_damping=0.05))]
    states = [_state(a, 10 + i) for i, a in enumerate(arms)]
    x = np.stack([s[0] for s in states])
    tau = np.stack([s[1] for s in states])
    together = held_batch_stepper(ArmBatch(arms), 5e-4, 0.1)(0.0, x, tau)(0.0, x, 4)
    skip = np.array([False, True, False])
    skipped = held_batch_stepper(ArmBatch(arms), 5e-4, 0.1)(0.0, x, tau)(0.0, x, 4, skip)
    assert np.array_equal(skipped[1], x[1])           # a skipped member is left where it is
    for i, arm in enumerate(arms):
        alone = held_batch_stepper(ArmBatch([arm]), 5e-4, 0.1)(0.0, x[i:i + 1], tau[i:i + 1])
        assert np.array_equal(alone(0.0, x[i:i + 1], 4)[0], together[i])
        if not skip[i]:
            assert np.array_equal(skipped[i], together[i])


def test_a_joint_that_sticks_within_a_sample_is_stepped_as_by_finer_steps():
    """Joint 2 slipping at -0.3 rad/s under a torque below its Coulomb friction sticks
    within the sample. ROS2's 8 steps of `ROSENBROCK_STEP` end its rate within 1e-4 rad/s
    of 160 steps of a twentieth (measured 1.4e-6; the sample's first matrix for every
    step, before 2026-12-21, 0.015, and a matrix per step without finer steps 0.009),
    and the compiled and the numpy steppers agree."""
    arm = TLFM(TLFMParams(joint_coulomb=(0.3, 0.2)))
    n = arm.n_dof
    x = np.zeros(2 * n)
    x[:2], x[n:n + 2] = (0.3, -0.2), (0.4, -0.3)
    tau = np.array([0.1, -0.05])
    h = ROSENBROCK_STEP

    def steps(h, count):
        return held_batch_stepper(ArmBatch([arm]), h, 0.0)(0.0, x[None], tau[None])(
            0.0, x[None], count)[0]

    coarse, fine = steps(h, 8), steps(h / 20, 160)
    assert abs(fine[n + 1]) < 1e-3 < abs(x[n + 1])           # it stuck
    assert np.abs(coarse - fine)[n:].max() < 1e-4
    ref = held_stepper(arm, h, _numpy_rhs(arm, 0.0))(0.0, x, tau)(0.0, x, 8)
    np.testing.assert_allclose(coarse, ref, rtol=1e-8, atol=1e-11)
