"""The Kalman filter of the arm's state from encoders and gauges, and the composite law
on its estimates: convergence, optimality, separation, spillover, sensors in the loop."""

import math

import control as ct
import numpy as np
import pytest

from tlfmctl import TLFM
from tlfmctl.closedloop import (design_gains, digital_controller, linearize_sampled_loop,
                                sampled_loop_at_plant_input, simulate)
from tlfmctl.controllers import plant_system
from tlfmctl.estimation import design_estimator, rest_linearisation
from tlfmctl.params import GAUGE_NOISE_RMS
from tlfmctl.sensors import Sensors

ARM = TLFM()
TS = 0.002


@pytest.fixture(scope="module")
def estimator():
    return design_estimator(ARM, TS)


@pytest.fixture(scope="module")
def single():
    """Designed at theta2 = 0 only: its matrices do not move with the linear model's
    theta2, so the error recursion is exact."""
    return design_estimator(ARM, TS, grid=1)


@pytest.fixture(scope="module")
def digital_gains(digital_composite_gains):
    return digital_composite_gains


def test_the_rest_linearisation_is_the_plant_systems_at_any_theta1():
    """The hand-built (A, B) against python-control's numerical linearisation of the
    plant block at rest (theta1 = 0.3, which must not matter): agreement to its
    finite-difference error, 1e-7 of the largest entry."""
    a, b = rest_linearisation(ARM, 0.7)
    x0 = np.zeros(2 * ARM.n_dof)
    x0[:2] = 0.3, 0.7
    lin = plant_system(ARM).linearize(x0, np.zeros(4))
    assert np.abs(lin.A - a).max() < 1e-7 * np.abs(a).max()
    assert np.abs(lin.B[:, :2] - b).max() < 1e-7 * np.abs(b).max()


def test_the_filter_gain_is_the_kalman_filter_of_dlqes_predictor(estimator):
    """control.dlqe returns the predictor gain L; the filter's M must satisfy L = A M
    (Kalman 1960): an independent call of dlqe at one schedule point."""
    i = 7
    a, c = estimator.a[i], estimator.c
    n = ARM.n_dof
    g = np.zeros((a.shape[0], a.shape[0] - 2 * n + 2))
    g[:, :2] = estimator.b[i]
    g[2 * n:, 2:] = np.eye(a.shape[0] - 2 * n)
    walks = [estimator.bias_drift**2] * 2 + [estimator.disturbance_drift**2] * 2
    w = g @ np.diag(list(np.square(estimator.torque_noise)) + walks) @ g.T
    rn = np.diag(np.square(estimator.measurement_noise))
    lp, _, _ = ct.dlqe(a, np.eye(a.shape[0]), c, (w + w.T) / 2, rn)
    assert np.abs(lp - a @ estimator.m[i]).max() < 1e-8 * np.abs(lp).max()


def _linear_run(estimator, theta2, samples, rng, noise):
    """The ZOH linear model at theta2 (a schedule point) with torque and bias noise as
    designed (and a constant 0.1 / -0.05 N m input disturbance besides), read by C with
    (or without) measurement noise; returns the true states and the filter's
    predictions."""
    a, b, _ = estimator.matrices(theta2)
    n = ARM.n_dof
    x = np.zeros(estimator.nstates)
    x[:2] = 0.2, theta2
    x[2:n] = 1e-3 * rng.standard_normal(n - 2)
    x[2 * n:2 * n + 2] = 2e-3, -1e-3
    x[2 * n + 2:] = 0.1, -0.05
    prior = np.zeros(estimator.nstates)
    prior[1] = theta2
    xs, priors = [], []
    for _ in range(samples):
        y = estimator.c @ x + (noise * np.array(estimator.measurement_noise)
                               * rng.standard_normal(4))
        post = estimator.correct(prior, y)
        tau = 0.2 * rng.standard_normal(2)
        xs.append(x.copy())
        priors.append(prior.copy())
        w = np.array(estimator.torque_noise) * rng.standard_normal(2) * noise
        x = a @ x + b @ (tau + w)
        x[2 * n:2 * n + 2] += noise * estimator.bias_drift * rng.standard_normal(2)
        x[2 * n + 2:] += noise * estimator.disturbance_drift * rng.standard_normal(2)
        prior = estimator.predict(post, tau, y[1])
    return np.array(xs), np.array(priors)


def test_the_estimator_converges_on_the_noise_free_linear_model(single):
    """From a wrong start (deflections, rates, biases and disturbances unknown) on the
    noise-free linear model, driven by random torques: the error follows
    e(k+1) = A (I - M C) e(k) exactly (to round-off), and shrinks as the error poles
    predict: 30,000 samples at
    spectral radius rho leave rho^30000 of it (here 6e-11), down to the round-off floor:
    the linear model's joint angles drift to 1.4e4 rad under the random torques, and the
    recursion sums each step's round-off eps |x| over 1 / (1 - rho) = 1270 steps (seen:
    1e-10 to 9e-9 over the last 1,000 samples; the 1e-8 x 0.2 bound the test had before
    sat inside that floor and failed on one machine at 2.2e-9)."""
    rng = np.random.default_rng(3)
    xs, priors = _linear_run(single, 0.0, 30000, rng, noise=0.0)
    err = xs - priors
    a, _, m = single.matrices(0.0)
    step = a @ (np.eye(single.nstates) - m @ single.c)
    scale = np.abs(err[0]).max()
    assert np.abs(err[1:50] - err[:49] @ step.T).max() < 1e-12 * scale
    rho = np.abs(single.error_poles()).max()
    assert rho**len(err) < 1e-10
    floor = 10 * np.finfo(float).eps * np.abs(xs).max() / (1 - rho)
    assert floor < 1e-6 * scale      # so the check below still proves a decay
    assert np.abs(err[-1]).max() < rho**len(err) * scale + floor


def test_the_error_covariance_is_the_designed_one(single):
    """With the noise it is designed for (torque, bias drift, quantisation-sized encoder
    noise, the gauges' noise), the filter's prediction error on the linear model has the
    covariance P that dlqe promised: an independent Monte-Carlo check of optimality
    (20,000 samples after 20,000 to settle: the sample variance of each deflection and
    joint-angle error within 15 % of P's diagonal; its standard error is about 5 % for
    this correlated sequence)."""
    rng = np.random.default_rng(11)
    xs, priors = _linear_run(single, 0.0, 40000, rng, noise=1.0)
    err = (xs - priors)[20000:]
    p = single.covariance[0]
    for i in range(ARM.n_dof):
        ratio = err[:, i].var() / p[i, i]
        assert 0.85 < ratio < 1.15, (i, ratio)


def test_estimator_system_is_the_step_by_step_filter(estimator):
    """Estimator.system() run by python-control's own input_output_response on a
    discrete timebase gives the same estimates as correct/predict by hand."""
    sys = estimator.system()
    rng = np.random.default_rng(5)
    k = 40
    u = np.vstack([0.1 * rng.standard_normal((2, k)).cumsum(axis=1),
                   1e-3 * rng.standard_normal((2, k)), rng.standard_normal((2, k))])
    resp = ct.input_output_response(sys, np.arange(k) * TS, u,
                                    estimator.initial_state(u[:4, 0]))
    prior = estimator.initial_state(u[:4, 0])
    for j in range(k):
        post = estimator.correct(prior, u[:4, j])
        assert np.allclose(resp.outputs[:, j], post, rtol=1e-12, atol=1e-15)
        prior = estimator.predict(post, u[4:, j], u[1, j])


def test_the_observer_based_loop_has_the_state_feedback_and_observer_poles(estimator,
                                                                           digital_gains):
    """Separation: at rest at (pi/4, pi/6), a point of the filter's schedule, the
    output-feedback loop's linearised poles are those of the state-feedback loop and the
    filter's error poles, each matched to 1e-6 (the linearisations are central
    differences)."""
    theta = (math.pi / 4, math.pi / 6)
    assert np.isclose(estimator.theta2, math.pi / 6).any()
    out = linearize_sampled_loop(ARM, digital_gains, theta, feedback="output",
                                 estimator=estimator).poles()
    state = linearize_sampled_loop(ARM, digital_gains, theta).poles()
    union = np.concatenate([state, estimator.error_poles(math.pi / 6)])
    assert len(out) == len(union)
    left = list(out)
    for p in sorted(union, key=abs):
        j = int(np.argmin(np.abs(np.array(left) - p)))
        assert abs(left[j] - p) < 1e-6, (p, left[j])
        left.pop(j)
    assert np.abs(out).max() < 1


def test_output_feedback_margins_are_a_discrete_loop_closing_to_the_loop(estimator,
                                                                         digital_gains):
    """L(z) broken at the plant input of the observer-based loop, closed with unit
    negative feedback, has the poles of linearize_sampled_loop(feedback='output')."""
    theta = (math.pi / 4, math.pi / 6)
    lz = sampled_loop_at_plant_input(ARM, digital_gains, theta, feedback="output",
                                     estimator=estimator)
    closed = ct.feedback(lz, np.eye(2)).poles()
    direct = linearize_sampled_loop(ARM, digital_gains, theta, feedback="output",
                                    estimator=estimator).poles()
    assert lz.dt == TS
    assert np.abs(np.sort_complex(closed) - np.sort_complex(direct)).max() < 1e-6


def test_a_three_mode_plant_keeps_the_two_mode_observer_loop_stable(estimator,
                                                                   digital_gains):
    """Observation spillover: the filter and the law know two modes per link, the plant
    has three; the gauges see the third mode too. The linearised loop at the design grid
    stays inside the unit circle (its radius reported by the assert)."""
    plant = TLFM(n_modes=3)
    for theta2 in (0.0, math.pi / 6, math.pi / 2):
        poles = linearize_sampled_loop(ARM, digital_gains, (0.3, theta2), plant=plant,
                                       feedback="output", estimator=estimator).poles()
        assert np.abs(poles).max() < 1, (theta2, np.abs(poles).max())


@pytest.mark.slow
def test_output_feedback_tracks_the_paper_reference_on_the_rigs_sensors(digital_gains):
    """The composite law on a filter's estimates, on quantised encoders and gauges with
    the rig's noise and a bias, 10 s of the paper's scenario (saturated): joints within
    0.01 rad after 2 s; the tip deflections the filter's estimates give within 10 % of
    the largest (the second modes, which one gauge per link separates from the first
    only through the model, are found to about a third); the bias to 5 % of itself."""
    r = simulate("composite", arm=ARM, gains=digital_gains, T=10.0, sample_time=TS,
                 saturate=True, sensors=Sensors(seed=2))

    def sig(name):
        return np.asarray(r.outputs[r.output_labels.index(name)])

    late = r.time >= 2.0
    for i in range(2):
        assert np.abs(sig(f"theta[{i}]") - sig(f"theta_d[{i}]"))[late].max() < 0.01
        assert abs(sig(f"bias_hat[{i}]")[-1] - Sensors().gauge_bias[i]) < 0.05 * 5e-3
    start = 0
    for i, modes in enumerate(ARM.modes):
        rows = range(start, start + modes.n_modes)
        tip_hat = sum(v * sig(f"eta_hat[{j}]") for v, j in zip(modes.tip_value, rows))
        tip = sig(f"tip[{i}]")
        assert np.abs(tip_hat - tip).max() < 0.1 * np.abs(tip).max()
        start += modes.n_modes
    # the readings are held from each sample; outputs every 1 ms, samples every 2 ms
    noise = (sig("defl_m[0]") - sig("defl[0]"))[::2]
    assert noise.mean() == pytest.approx(5e-3, abs=1e-5)
    assert noise.std() == pytest.approx(GAUGE_NOISE_RMS[0], rel=0.05)


def test_sensors_are_seeded_and_reproducible():
    read_a, read_b = Sensors(seed=4).reader(ARM), Sensors(seed=4).reader(ARM)
    q = np.zeros(ARM.n_dof)
    q[:2] = 0.123456, -0.5
    a, b = read_a(q), read_b(q)
    assert np.array_equal(a[1], b[1]) and np.array_equal(a[0], b[0])
    assert not np.array_equal(a[1], Sensors(seed=5).reader(ARM)(q)[1])
    resolution = 2 * math.pi / (4096 * np.array(ARM.params.gear_ratio))
    assert np.allclose(a[0] / resolution, np.round(a[0] / resolution))
    assert np.abs(a[0] - q[:2]).max() <= resolution.max() / 2


def test_bad_sensor_and_feedback_arguments_name_what_is_wrong(estimator):
    with pytest.raises(ValueError, match="sensors= needs sample_time="):
        simulate(T=0.01, sensors=Sensors())
    with pytest.raises(ValueError, match="sensors must be"):
        simulate(T=0.01, sample_time=TS, sensors="rig")
    with pytest.raises(ValueError, match="feedback must be 'state' or 'output'"):
        digital_controller(ARM, feedback="full")
    with pytest.raises(ValueError, match="delay=True is for state feedback"):
        digital_controller(ARM, feedback="output", delay=True)
    with pytest.raises(ValueError, match="gauge_noise must be positive"):
        design_estimator(ARM, sensors=Sensors.exact())
    with pytest.raises(ValueError, match="grid must be a positive whole number"):
        design_estimator(ARM, grid=0)
    other = design_estimator(TLFM(n_modes=3), TS, grid=1)
    with pytest.raises(ValueError, match="another model"):
        digital_controller(ARM, feedback="output", estimator=other)
    full = digital_controller(ARM, "rigid_only")
    with pytest.raises(ValueError, match="may read only theta"):
        simulate(full, T=0.01, sensors=Sensors())


@pytest.mark.parametrize("controller", ["rigid_only", "lqr", "composite"])
def test_every_law_has_an_output_feedback_form_with_named_signals(controller, estimator,
                                                                   digital_gains):
    """The baselines as the composite: discrete time, the rig's readings and the
    reference in, the torques and the named estimates out, the filter's states."""
    gains = (digital_gains if controller == "composite"
             else design_gains(ARM, controller, sample_time=TS))
    ctrl = digital_controller(ARM, controller, TS, gains, feedback="output",
                              estimator=estimator)
    assert ctrl.isdtime(strict=True) and ctrl.dt == TS and ctrl.estimator is estimator
    assert ctrl.input_labels == ["theta[0]", "theta[1]", "defl[0]", "defl[1]",
                                 "theta_d[0]", "theta_d[1]", "dtheta_d[0]", "dtheta_d[1]",
                                 "ddtheta_d[0]", "ddtheta_d[1]"]
    assert ctrl.output_labels[:2] == ["tau[0]", "tau[1]"]
    assert ctrl.output_labels[8:] == estimator.state_labels
    assert ctrl.state_labels == estimator.state_labels + ["dtheta_f[0]", "dtheta_f[1]"]


def test_a_filter_designed_on_an_arm_with_coulomb_friction_serves_its_twin():
    """A Kalman filter leaves Coulomb friction out (`rest_linearisation`), so one designed
    on the identified arm serves the controller of its friction-free twin (the sampled
    loop's linearisation is made on it) and the same numbers come out; a filter of
    another arm is still refused."""
    from tlfmctl.rig import identified_params

    arm = TLFM(identified_params())
    gains = design_gains(arm, "rigid_only", sample_time=0.002)
    given = linearize_sampled_loop(arm, gains, controller="rigid_only", feedback="output",
                                   estimator=design_estimator(arm))
    default = linearize_sampled_loop(arm, gains, controller="rigid_only", feedback="output")
    np.testing.assert_array_equal(given.A, default.A)
    with pytest.raises(ValueError, match="designed on another model than arm"):
        linearize_sampled_loop(arm, gains, controller="rigid_only", feedback="output",
                               estimator=design_estimator(TLFM()))
