"""The singular-perturbation split is right, not only running: eq. (6), eq. (15), Tikhonov."""

import control as ct
import numpy as np
import pytest
from scipy.optimize import linear_sum_assignment

from tlfmctl import TLFM, TLFMParams
from tlfmctl.perturbation import (epsilon, fast_matrices, fast_subsystem, partition,
                                  quasi_steady_deflection, scaled_stiffness, slow_bias_forces,
                                  slow_mass_matrix, slow_system)

ARM = TLFM()


def test_epsilon_is_inverse_smallest_modal_stiffness():
    k2 = np.diag(ARM.stiffness_matrix)[2:]
    assert epsilon(ARM) == pytest.approx(1 / k2.min())
    assert np.diag(scaled_stiffness(ARM)).min() == pytest.approx(1.0)
    # stiffer links, smaller epsilon, in proportion
    stiff = TLFM(TLFMParams().replace(flexural_rigidity=(26.9045, 4.61412)))
    assert epsilon(stiff) == pytest.approx(epsilon(ARM) / 10, rel=1e-3)


@pytest.mark.parametrize("theta2", [0.0, 0.6, np.pi / 2, -1.2])
def test_slow_inertia_is_schur_complement_identity(theta2):
    """(B11 - B12 B22^-1 B21)^-1 equals the joint block of N (block inversion, eq. 6)."""
    n = ARM.mass_matrix(ARM.rest_state(theta2))
    np.testing.assert_allclose(slow_mass_matrix(ARM, theta2), n[:2, :2], rtol=1e-9)


@pytest.mark.parametrize("theta2", [0.0, np.pi / 4, np.pi / 2, -np.pi / 3])
@pytest.mark.parametrize("n_modes", [1, 2, 3])
def test_open_loop_fast_frequencies_are_free_joint_frequencies(theta2, n_modes):
    arm = TLFM(TLFMParams(), n_modes)
    sys = fast_subsystem(arm, theta2, timescale="real")
    omega = np.sort(np.abs(np.linalg.eigvals(sys.A)))
    np.testing.assert_allclose(omega[::2], arm.natural_frequencies(theta2, "free"), rtol=1e-9)
    np.testing.assert_allclose(omega[1::2], omega[::2], rtol=1e-9)  # +-j pairs, undamped
    fast = fast_subsystem(arm, theta2)
    np.testing.assert_allclose(np.sort(np.abs(np.linalg.eigvals(fast.A))),
                               omega * np.sqrt(epsilon(arm)), rtol=1e-9)


def test_named_signals():
    slow = slow_system(ARM)
    assert slow.input_labels == ["tau_s[0]", "tau_s[1]"]
    assert slow.state_labels == ["theta[0]", "theta[1]", "dtheta[0]", "dtheta[1]"]
    fast = fast_subsystem(ARM, 0.3)
    assert fast.input_labels == ["tau_f[0]", "tau_f[1]"]
    assert fast.state_labels[:4] == ["x1[0]", "x1[1]", "x1[2]", "x1[3]"]
    assert fast.state_labels[4:] == ["x2[0]", "x2[1]", "x2[2]", "x2[3]"]
    assert fast.nstates == 8


def test_slow_system_is_rigid_arm_dynamics():
    """Eq. (14) is M_s theta'' + h_s + D_1 theta' = tau_s with the full model's joint
    inertia and bias forces at eta = 0, on random states."""
    arm = TLFM(TLFMParams(joint_damping=(0.03, 0.01)))
    slow = slow_system(arm)
    rng = np.random.default_rng(4)
    for _ in range(5):
        x = rng.normal(size=4)
        u = rng.normal(size=2)
        xdot = slow.dynamics(0.0, x, u)
        lhs = (slow_mass_matrix(arm, x[1]) @ xdot[2:] + slow_bias_forces(arm, x[:2], x[2:])
               + np.array([0.03, 0.01]) * x[2:])
        np.testing.assert_allclose(lhs, u, atol=1e-12)
        np.testing.assert_allclose(xdot[:2], x[2:])


def test_quasi_steady_deflection_is_the_slow_manifold():
    """With the modal accelerations and the damping set to zero, eq. (8) holds at
    eta = epsilon delta-bar: the links carry exactly the deflection the slow motion needs."""
    arm = TLFM(TLFMParams(modal_damping=0.0, joint_damping=(0.02, 0.0)))
    rng = np.random.default_rng(9)
    theta, dtheta, tau = rng.normal(size=2), rng.normal(size=2), rng.normal(size=2)
    dbar = quasi_steady_deflection(arm, theta, dtheta, tau)
    # eq. (10) at epsilon -> 0: 0 = -B21 (D1 th' + h_s) - B22 (h_f + K_s dbar) + B21 tau
    q = np.concatenate([theta, np.zeros(4)])
    qd = np.concatenate([dtheta, np.zeros(4)])
    b = np.linalg.inv(arm.mass_matrix(q))
    h = arm.bias_forces(q, qd)
    residual = (-b[2:, :2] @ (np.array([0.02, 0.0]) * dtheta + h[:2])
                - b[2:, 2:] @ (h[2:] + scaled_stiffness(arm) @ dbar) + b[2:, :2] @ tau)
    np.testing.assert_allclose(residual, 0.0, atol=1e-10 * np.abs(b[2:, :2] @ tau).max())


def _composite_poles(arm, theta0, kp, kd, k):
    """Poles of the full model linearised at rest under tau = tau_s + tau_f with
    tau_s = -kp (theta - theta0) - kd theta' and tau_f = -k x_f (eqs. 11, 12, 37)."""
    eps = epsilon(arm)
    n = arm.n_dof
    m = n - 2
    _, _, b21, b22 = partition(arm, theta0)
    d1 = np.diag(arm.damping_matrix)[:2]
    slow = np.zeros((2, 2 * n))          # tau_s as a row map of z = (q, q')
    slow[:, :2] = -kp
    slow[:, n:n + 2] = -kd
    no_friction = slow.copy()
    no_friction[:, n:n + 2] -= np.diag(d1)
    dbar = np.linalg.solve(scaled_stiffness(arm), np.linalg.solve(b22, b21)) @ no_friction
    x1 = -dbar
    x1[:, 2:n] += np.eye(m) / eps       # delta = eta / epsilon
    x2 = np.zeros((m, 2 * n))
    x2[:, n + 2:] = np.eye(m) / np.sqrt(eps)   # sqrt(eps) delta' = eta' / sqrt(eps)
    tau = slow - k[:, :m] @ x1 - k[:, m:] @ x2
    mass = arm.mass_matrix(arm.rest_state(theta0))
    a = np.zeros((2 * n, 2 * n))
    a[:n, n:] = np.eye(n)
    a[n:, :n] = np.linalg.solve(mass, arm.input_matrix @ tau[:, :n] - arm.stiffness_matrix)
    a[n:, n:] = np.linalg.solve(mass, arm.input_matrix @ tau[:, n:] - arm.damping_matrix)
    return np.linalg.eigvals(a)


def test_tikhonov_composite_poles_converge_as_links_stiffen():
    """Slow poles of (14) under the PD law and fast poles of (15) under k, divided by
    sqrt(epsilon), approach the full closed loop's poles like a power of epsilon."""
    theta0 = 0.5
    base = TLFMParams(modal_damping=0.0, joint_damping=(0.01, 0.005))
    kp = np.diag([2.0, 0.2])
    kd = np.diag([1.0, 0.08])
    scales = [1e1, 1e2, 1e3, 1e4]
    eps_list, slow_err, fast_err = [], [], []
    k = None
    for s in scales:
        arm = TLFM(base.replace(flexural_rigidity=tuple(s * v for v in
                                                        base.flexural_rigidity)))
        a_f, b_f = fast_matrices(arm, theta0)
        if k is None:  # fixed on the fast time scale, where (A_f, B_f) do not depend on s
            k, _, _ = ct.lqr(a_f, b_f, np.eye(8), 0.1 * np.eye(2))
        m_s = slow_mass_matrix(arm, theta0)
        d1 = np.diag(arm.damping_matrix)[:2]
        a_s = np.block([[np.zeros((2, 2)), np.eye(2)],
                        [-np.linalg.solve(m_s, kp), -np.linalg.solve(m_s, kd + np.diag(d1))]])
        eps = epsilon(arm)
        expected = np.concatenate([np.linalg.eigvals(a_s),
                                   np.linalg.eigvals(a_f - b_f @ k) / np.sqrt(eps)])
        actual = _composite_poles(arm, theta0, kp, kd, k)
        cost = np.abs(actual[:, None] - expected[None, :]) / np.abs(expected[None, :])
        rows, cols = linear_sum_assignment(cost)
        err = cost[rows, cols]
        eps_list.append(eps)
        slow_err.append(err[cols < 4].max())
        fast_err.append(err[cols >= 4].max())
    for errors in (slow_err, fast_err):
        assert np.all(np.diff(errors) < 0)
        # the expansion parameter of the flexible arm is sqrt(epsilon): expect order ~1/2
        order = np.polyfit(np.log(eps_list[1:]), np.log(errors[1:]), 1)[0]
        assert 0.4 < order < 1.2, order
        assert errors[-1] < 0.03


@pytest.mark.parametrize("call, words", [
    (lambda: fast_subsystem(ARM, 0.0, timescale="slow"), "timescale must be 'fast' or 'real'"),
    (lambda: fast_subsystem(ARM, np.nan), "theta2 must be finite"),
    (lambda: epsilon("arm"), "arm must be a TLFM"),
    (lambda: quasi_steady_deflection(ARM, [0, 0, 0], [0, 0], [0, 0]), "theta must have shape"),
    (lambda: quasi_steady_deflection(ARM, [0, 0], [0, 0], [np.inf, 0]), "tau_s must be finite"),
])
def test_bad_inputs(call, words):
    with pytest.raises(ValueError, match=words):
        call()


def test_slow_terms_match_the_full_model_at_zero_deflection():
    """The controller-side shortcut (block-inversion form of eq. 12) equals eq. (12)
    written with B = N^-1, and its N and h are the model's at eta = 0."""
    from tlfmctl.perturbation import SlowTerms

    arm = TLFM(TLFMParams(joint_damping=(0.02, 0.01)), (2, 3))
    terms = SlowTerms(arm)
    rng = np.random.default_rng(12)
    for _ in range(4):
        theta, dtheta, tau = rng.normal(size=2), rng.normal(size=2), rng.normal(size=2)
        q = np.concatenate([theta, np.zeros(5)])
        qd = np.concatenate([dtheta, np.zeros(5)])
        np.testing.assert_allclose(terms.joint_columns(theta[1]), arm.mass_matrix(q)[:, :2],
                                   rtol=1e-13)
        np.testing.assert_allclose(terms.bias(theta[1], dtheta), arm.bias_forces(q, qd),
                                   atol=1e-13)
        np.testing.assert_allclose(terms.quasi_steady(theta, dtheta, tau),
                                   quasi_steady_deflection(arm, theta, dtheta, tau),
                                   rtol=1e-9)


# -- regressions of the 0.1 API probe (issue 8) -------------------------------------------

def test_slow_terms_memo_does_not_write_into_the_arm():
    from tlfmctl.perturbation import slow_terms

    arm = TLFM()
    terms = slow_terms(arm)
    assert terms is slow_terms(arm)
    assert not any(name.startswith("_slow") for name in vars(arm))


def test_flags_must_be_booleans():
    with pytest.raises(ValueError, match="damping must be True or False, got 'no'"):
        fast_matrices(TLFM(), 0.0, damping="no")
