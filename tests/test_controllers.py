"""IO blocks: signals, shapes and the laws they implement (eqs. 24, 34, 37, 42-43)."""

import control as ct
import numpy as np
import pytest

from tlfmctl import TLFM, TLFMParams
from tlfmctl.controllers import (computed_torque_system, disturbance_system,
                                 fast_controller_system, paper_reference, plant_system,
                                 reaching_law_system, reference_system, saturation_system,
                                 smc_system)
from tlfmctl.perturbation import (epsilon, quasi_steady_deflection, slow_bias_forces,
                                  slow_mass_matrix, slow_system)

ARM = TLFM(TLFMParams(joint_damping=(0.02, 0.01)))
LAM = 11.8095 * np.eye(2)


def test_plant_signals_and_dynamics():
    sys = plant_system(ARM)
    assert sys.input_labels == ["tau[0]", "tau[1]", "d[0]", "d[1]"]
    assert sys.state_labels[:3] == ["theta[0]", "theta[1]", "eta[0]"]
    assert sys.output_labels[-2:] == ["tip[0]", "tip[1]"]
    assert sys.nstates == 12 and sys.noutputs == 14
    rng = np.random.default_rng(0)
    x = np.concatenate([rng.normal(size=2), 1e-3 * rng.normal(size=4), rng.normal(size=6)])
    u = rng.normal(size=4)
    xdot = sys.dynamics(0.0, x, u)
    np.testing.assert_allclose(xdot[:6], x[6:])
    np.testing.assert_allclose(xdot[6:], ARM.accelerations(x[:6], x[6:], u[:2] + u[2:]))
    y = sys.output(0.0, x, u)
    np.testing.assert_allclose(y[-2:], ARM.tip_deflections(x[:6]))


def test_reference_derivatives_are_consistent():
    t = np.linspace(0.0, 5.0, 501)
    th, dth, ddth = paper_reference(t)
    np.testing.assert_allclose(np.gradient(th, t, axis=1)[:, 1:-1], dth[:, 1:-1], atol=1e-4)
    np.testing.assert_allclose(np.gradient(dth, t, axis=1)[:, 1:-1], ddth[:, 1:-1], atol=2e-4)
    np.testing.assert_allclose(th[:, -1], [np.pi / 4, np.pi / 6], atol=1e-3)
    sys = reference_system()
    assert sys.ninputs == 0
    np.testing.assert_allclose(sys.output(2.0, [], []), np.concatenate(paper_reference(2.0)))


def test_disturbance_reads_design_notes():
    sys = disturbance_system()
    u = np.array([0.3, -0.2, 1.5, 0.25])
    expected = 0.1 * np.sin(np.pi * u[:2]) * np.sin(np.pi * u[2:])
    np.testing.assert_allclose(sys.output(0.0, [], u), expected)
    # a batch of one column after the point it holds (the same bytes): each its own shape
    column = sys.outfcn(0.0, np.zeros(0), u[:, None], None)
    assert column.shape == (2, 1)
    assert sys.outfcn(0.0, np.zeros(0), u, None).shape == (2,)


def _slow_loop(controller):
    """Slow subsystem (14) under a slow law, the reference from its block."""
    return ct.interconnect(
        [slow_system(ARM), controller.copy(name="smc"), reference_system()],
        connections=[["slow.tau_s", "smc.tau_s"], ["smc.theta", "slow.theta"],
                     ["smc.dtheta", "slow.dtheta"], ["smc.theta_d", "reference.theta_d"],
                     ["smc.dtheta_d", "reference.dtheta_d"],
                     ["smc.ddtheta_d", "reference.ddtheta_d"]],
        inplist=[], outlist=["smc.s", "slow.theta"], outputs=["s[0]", "s[1]", "th[0]", "th[1]"])


def test_smc_reaching_law_on_the_slow_model():
    """On (14), eq. (34) with P_s = theta_d'' - lambda e' gives s' = -M_s^-1 rho tanh(s/phi)."""
    rho, phi = 10.0, 1.0
    loop = _slow_loop(smc_system(ARM, LAM, rho, phi))
    options = dict(solve_ivp_kwargs=dict(method="LSODA", rtol=1e-11, atol=1e-12))
    # s on joint 2 moves at ~rho / M_s22 ~ 800 1/s: a 10 us grid resolves it for the
    # finite-difference derivative (error ~ (800 h)^2 ~ 1e-4 relative).
    t = np.linspace(0.0, 0.05, 5001)
    r = ct.input_output_response(loop, t, 0, [0.05, 0.0, 0.0, 0.0], **options)
    s = r.outputs[:2]
    ds = np.gradient(s, t, axis=1)
    predicted = np.array([-np.linalg.solve(slow_mass_matrix(ARM, r.outputs[3, i]),
                                           rho * np.tanh(s[:, i] / phi))
                          for i in range(t.size)]).T
    scale = np.abs(predicted).max()
    np.testing.assert_allclose(ds[:, 2:-2], predicted[:, 2:-2], atol=1e-3 * scale)
    late = ct.input_output_response(loop, [0.0, 1.0], 0, [0.05, 0.0, 0.0, 0.0], **options)
    assert np.abs(late.outputs[:2, -1]).max() < 1e-6 * np.abs(s[:, 0]).max()


def test_computed_torque_gives_linear_error_dynamics():
    kp, kd = 25.0 * np.eye(2), 10.0 * np.eye(2)   # critically damped at 5 rad/s
    loop = _slow_loop(computed_torque_system(ARM, kp, kd))
    t = np.linspace(0.0, 2.0, 201)
    r = ct.input_output_response(loop, t, 0, [0.05, 0.0, 0.0, 0.0],
                                 solve_ivp_kwargs=dict(method="LSODA", rtol=1e-11,
                                                       atol=1e-12))
    e = r.outputs[2:] - paper_reference(t)[0]
    e0 = e[:, 0]
    de0 = -paper_reference(0.0)[1]
    expected = (e0[:, None] + (de0 + 5 * e0)[:, None] * t) * np.exp(-5 * t)
    np.testing.assert_allclose(e, expected, atol=1e-7)


def test_fast_law_is_minus_k_x_f():
    rng = np.random.default_rng(3)
    k = rng.normal(size=(2, 8))
    sys = fast_controller_system(ARM, k)
    theta, dtheta, tau_s = rng.normal(size=2), rng.normal(size=2), rng.normal(size=2)
    eta, deta = 1e-3 * rng.normal(size=4), 1e-2 * rng.normal(size=4)
    eps = epsilon(ARM)
    xf = np.concatenate([eta / eps - quasi_steady_deflection(ARM, theta, dtheta, tau_s),
                         np.sqrt(eps) * deta / eps])
    u = np.concatenate([theta, dtheta, eta, deta, tau_s])
    np.testing.assert_allclose(sys.output(0.0, [], u), -k @ xf, rtol=1e-12)
    assert sys.input_labels[-2:] == ["tau_s[0]", "tau_s[1]"]


@pytest.mark.parametrize("arm", [ARM, TLFM(TLFMParams(payload_mass=0.5), n_modes=(3, 2))],
                         ids=["default", "heavy, 3+2 modes"])
def test_the_laws_on_floats_are_their_equations_from_the_full_model(arm):
    """The slow laws and the fast law compute on floats, written out by hand: each is its
    equation with M_s the Schur complement of eq. (6), h_s the full model's bias forces
    at eta = 0 and delta-bar eq. (12) from the full model, over random states."""
    rng = np.random.default_rng(7)
    lam = np.array([[11.8, 0.7], [-0.4, 9.3]])
    rho, phi = np.array([10.0, 4.0]), 0.6
    kp, kd = np.array([[25.0, 1.0], [0.5, 20.0]]), np.array([[10.0, 0.2], [0.1, 9.0]])
    m = arm.n_dof - 2
    k = rng.normal(size=(2, 2 * m))
    eps = epsilon(arm)
    blocks = dict(smc=smc_system(arm, lam, rho, phi),
                  reaching=reaching_law_system(arm, lam, 40.0, 2.0, 0.05),
                  torque=computed_torque_system(arm, kp, kd, lam=lam))
    fast = fast_controller_system(arm, k)
    for _ in range(50):
        u = rng.normal(size=10) * [1, 2, 3, 3, 1, 1, 1, 1, 5, 5]
        u[6:8] = u[2:4] - 0.03 * rng.normal(size=2)   # inside and outside the layer
        theta, dtheta, e, de = u[0:2], u[2:4], u[0:2] - u[4:6], u[2:4] - u[6:8]
        s = de + lam @ e
        m_s, h_s = slow_mass_matrix(arm, theta[1]), slow_bias_forces(arm, theta, dtheta)
        friction = np.diag(arm.damping_matrix)[:2] * dtheta
        want = {"smc": m_s @ (u[8:10] - lam @ de) + h_s + friction - rho * np.tanh(s / phi),
                "reaching": m_s @ (u[8:10] - lam @ de - 40.0 * s
                                   - 2.0 * np.clip(s / 0.05, -1, 1)) + h_s + friction,
                "torque": m_s @ (u[8:10] - kd @ de - kp @ e) + h_s + friction}
        for name, block in blocks.items():
            np.testing.assert_allclose(block.output(0.0, [], u), np.concatenate(
                [want[name], s]), rtol=1e-10, atol=1e-12, err_msg=name)
        tau_s, eta, deta = rng.normal(size=2), 1e-3 * rng.normal(size=m), rng.normal(size=m)
        xf = np.concatenate([eta / eps - quasi_steady_deflection(arm, theta, dtheta, tau_s),
                             deta / np.sqrt(eps)])
        got = fast.output(0.0, [], np.concatenate([theta, dtheta, eta, deta, tau_s]))
        np.testing.assert_allclose(got, -k @ xf, rtol=1e-9, atol=1e-9 * np.abs(k @ xf).max())


def test_saturation_clips_each_joint():
    sys = saturation_system((8.4, 0.82))
    np.testing.assert_allclose(sys.output(0.0, [], [10.0, -1.0]), [8.4, -0.82])
    np.testing.assert_allclose(sys.output(0.0, [], [1.0, 0.5]), [1.0, 0.5])


@pytest.mark.parametrize("call, words", [
    (lambda: smc_system(ARM, np.eye(3)), r"lam must be a finite array of shape \(2, 2\)"),
    (lambda: smc_system(ARM, LAM, rho=-1.0), "rho must be non-negative"),
    (lambda: smc_system(ARM, LAM, phi=0.0), "phi must be positive"),
    (lambda: fast_controller_system(ARM, np.zeros((2, 6))), r"k must be .* shape \(2, 8\)"),
    (lambda: saturation_system((1.0, -1.0)), "limits must be two positive numbers"),
    (lambda: plant_system("arm"), "arm must be a TLFM"),
])
def test_bad_inputs(call, words):
    with pytest.raises(ValueError, match=words):
        call()
