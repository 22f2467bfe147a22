"""LMI designs that must return a verified gain, and the new ones (discrete time,
H-infinity, input bounds), each against an independent computation."""

import dataclasses
import pickle

import control as ct
import numpy as np
import pytest
from scipy.optimize import minimize_scalar

import tlfmctl
from tlfmctl import TLFM, TLFMParams, closedloop, lmi
from tlfmctl.lmi import (Disk, HalfPlane, LMIInfeasibleError, LMISolverError,
                         hinf_state_feedback, robust_state_feedback, sliding_surface,
                         state_feedback)
from tlfmctl.perturbation import fast_matrices, fast_subsystem

GRID_ANGLES = np.radians(np.arange(-90, 91, 15))
GRID_DECAYS = (0.05, 0.1, 0.2, 0.3, 0.5)
GRID_PAYLOADS = (0.05, 0.157, 0.5)


def _grid(n_modes):
    """Every (label, A, B, decay, objective) of the issue's grid."""
    for payload in GRID_PAYLOADS:
        arm = TLFM(TLFMParams(payload_mass=payload), n_modes=n_modes)
        for theta in GRID_ANGLES:
            for damping in (True, False):
                a, b = fast_matrices(arm, theta, damping=damping)
                for decay in GRID_DECAYS:
                    for objective in (None, "min_gain"):
                        label = (f"payload {payload}, theta2 {np.degrees(theta):.0f} deg, "
                                 f"damping {damping}, decay {decay}, {objective}")
                        yield label, a, b, decay, objective


def _verified(res, a, b, decay):
    """The checks of a returned design, redone here: margin positive, every pole of the
    whole closed loop left of -decay."""
    poles = np.linalg.eigvals(a - b @ res.gain)
    return res.margin > 0 and bool(np.all(poles.real < -decay))


@pytest.mark.slow
def test_every_design_of_the_two_mode_grid_returns_a_verified_gain():
    count, failed = 0, []
    for label, a, b, decay, objective in _grid(2):
        res = state_feedback(a, b, decay=decay, objective=objective)
        count += 1
        if not _verified(res, a, b, decay):
            failed.append(label)
    print(f"two-mode grid: {count - len(failed)} of {count} designs verified")
    assert count == 780 and not failed, failed[:5]


@pytest.mark.slow
def test_three_mode_grid_is_verified_or_names_the_mode_out_of_reach():
    counts = {"verified": 0, "infeasible": 0}
    for label, a, b, decay, objective in _grid(3):
        try:
            res = state_feedback(a, b, decay=decay, objective=objective)
        except LMIInfeasibleError as error:
            assert "out of the inputs' reach" in str(error) and "the mode at" in str(error)
            counts["infeasible"] += 1
            continue
        assert _verified(res, a, b, decay), label
        counts["verified"] += 1
    print(f"three-mode grid: {counts['verified']} verified, {counts['infeasible']} "
          "LMIInfeasibleError naming the mode")
    assert sum(counts.values()) == 780 and counts["verified"] >= 390


def test_a_left_out_mode_keeps_its_eigenvalue_exactly():
    a, b = fast_matrices(TLFM(n_modes=3), 0.0, damping=True)
    res = state_feedback(a, b, decay=0.2, objective="min_gain")
    left = res.variables["modes_left"]
    assert left.size >= 1
    poles = np.linalg.eigvals(a - b @ res.gain)
    for value in left:
        assert np.min(np.abs(poles - value)) < 1e-6 * abs(value)


def test_an_undamped_mode_out_of_reach_is_reported_by_name():
    a, b = fast_matrices(TLFM(n_modes=3), 0.0, damping=False)
    with pytest.raises(LMIInfeasibleError, match=r"the mode at .* out of the inputs' reach"):
        state_feedback(a, b, decay=0.1)


@pytest.mark.parametrize("alpha", [1e-6, 1e-4, 1e-3, 1.0, 10.0])
def test_sliding_surface_gives_half_inverse_alpha_over_decades(alpha):
    res = sliding_surface(alpha)
    np.testing.assert_allclose(res.gain, np.eye(2) / (2 * alpha), rtol=1e-6)
    assert res.margin > 0


def test_sliding_surface_of_the_issue():
    np.testing.assert_allclose(sliding_surface(1e-4).gain, 5000 * np.eye(2), rtol=1e-6)


def test_feasibility_with_a_high_decay_on_a_small_plant():
    a, b = np.array([[0.0, 1.0], [0.0, 0.0]]), np.array([[0.0], [1.0]])
    res = state_feedback(a, b, decay=1000.0)
    assert np.all(res.closed_loop_poles.real < -1000.0)


def test_cvxopt_design_returns_a_verified_gain_or_says_it_cannot():
    # CVXOPT's interior-point method stalls on the default arm's ten-plant fast design on
    # some machines and not on others (issue 19): what the toolbox owes is a verified gain
    # or its own clear error, never CVXOPT's ZeroDivisionError
    try:
        gains = closedloop.design_gains(TLFM(), solver="cvxopt")
    except LMISolverError as error:
        message = str(error)
        assert type(message) is str and "CVXOPT" in message and "clarabel" in message
        cause = error
        while cause is not None:   # no CVXOPT arithmetic error anywhere in the chain
            assert not isinstance(cause, ArithmeticError)
            cause = cause.__cause__
        pickle.loads(pickle.dumps(error))
        return
    res = gains.results["k"]
    assert res.solver == "cvxopt" and res.margin > 0
    arm = TLFM()
    for theta in np.linspace(0, np.pi / 2, 4):
        a, b = fast_matrices(arm, theta, damping=True)
        assert np.all(np.linalg.eigvals(a - b @ gains.k).real < -0.2)


def test_cvxopt_solves_a_well_conditioned_fast_design():
    # one plant, one mode per link: CVXOPT returns a gain the NumPy check verifies
    a, b = fast_matrices(TLFM(n_modes=1), 0.3, damping=True)
    by_cvxopt = state_feedback(a, b, decay=0.2, solver="cvxopt")
    assert by_cvxopt.solver == "cvxopt" and by_cvxopt.margin > 0
    assert np.all(by_cvxopt.closed_loop_poles.real < -0.2)


# -- more modes in the loop -----------------------------------------------------------------

def test_three_mode_arm_gets_a_gain_designed_on_two_and_zero_on_the_third():
    arm = TLFM(n_modes=3)
    gains = closedloop.design_gains(arm)
    assert gains.design_modes == (2, 2)
    eta_third = [2, 5]
    assert np.all(gains.k[:, eta_third] == 0) and np.all(gains.k[:, [6 + i for i in
                                                                      eta_third]] == 0)
    # the LMI gain is the two-mode arm's (the refinement then moves it on the three-mode
    # loop, the third modes' entries held at zero), and the whole linearised loop is stable
    two = closedloop.design_gains(TLFM(n_modes=2))
    np.testing.assert_allclose(gains.results["k"].gain, two.results["k"].gain, rtol=1e-9)
    assert gains.results["k_loop"].cost < gains.results["k_loop"].start_cost
    lin = closedloop.linearize_loop(arm, gains)
    assert np.all(lin.poles().real < 0)


@pytest.mark.parametrize("n_modes", [3, (1, 3)])
def test_simulate_runs_the_paper_scenario_with_more_modes(n_modes):
    resp = tlfmctl.simulate("composite", T=10.0, n_modes=n_modes)
    late = resp.time > 2.0
    tip = np.abs(np.vstack([resp.outputs["tip[0]"], resp.outputs["tip[1]"]])[:, late])
    # the two-mode run leaves 0.07 mm; the third modes must not make it grow
    assert tip.max() < 0.2e-3
    assert abs(resp.outputs["theta[1]"][-1] - resp.outputs["theta_d[1]"][-1]) < 0.01


# -- discrete time --------------------------------------------------------------------------

def _sampled_fast(dt):
    return ct.sample_system(fast_subsystem(TLFM(), 0.0, damping=True), dt)


def test_discrete_design_puts_every_pole_in_its_disk_with_a_stein_certificate():
    dt, decay = 0.01, 0.5
    plant = _sampled_fast(dt)
    res = state_feedback(plant.A, plant.B, dt=dt, decay=decay)
    radius = np.exp(-decay * dt)
    assert np.all(np.abs(res.closed_loop_poles) < radius)
    # independent: the returned P proves it (Stein inequality for the disk |z| < r)
    a_c, p = plant.A - plant.B @ res.gain, res.variables["P"]
    assert np.linalg.eigvalsh(a_c @ p @ a_c.T - radius**2 * p).max() < 0
    # a StateSpace with its own dt gives the same design without dt=
    again = robust_state_feedback([plant], decay=decay)
    np.testing.assert_allclose(again.gain, res.gain, rtol=1e-6, atol=1e-9)


def test_discrete_design_reaches_what_dlqr_proves_reachable():
    """control.dlqr's gain puts the poles within some radius r: a disk slightly larger
    than r is therefore feasible, and the LMI design must find a gain for it."""
    dt = 0.01
    plant = _sampled_fast(dt)
    k, _, poles = ct.dlqr(plant.A, plant.B, np.eye(8), np.eye(2))
    r = np.abs(poles).max()
    decay = -np.log(r) / dt * 0.99
    res = state_feedback(plant.A, plant.B, dt=dt, decay=decay)
    assert np.abs(res.closed_loop_poles).max() < np.exp(-decay * dt)


def test_discrete_regions_are_disks():
    plant = _sampled_fast(0.01)
    res = state_feedback(plant.A, plant.B, dt=0.01, region=Disk(0.2, 0.75))
    assert np.all(np.abs(res.closed_loop_poles - 0.2) < 0.75)
    with pytest.raises(ValueError, match="s-plane region"):
        state_feedback(plant.A, plant.B, dt=0.01, region=HalfPlane(-1.0))


# -- H-infinity -----------------------------------------------------------------------------

def _scalar_hinf_optimum(a):
    """x' = a x + w + u, z = (x, u), u = -k x: ||T_zw||_inf = sqrt(1 + k^2) / (k - a)
    (the peak is at w = 0). Its infimum over k > a: 1 / sqrt(1 + a^2) at k = -1 / a for
    a < 0; for a >= 0 it decreases towards 1 as k grows, never reached. Checked by a
    scalar search as well."""
    search = minimize_scalar(lambda k: np.sqrt(1 + k**2) / (k - a),
                             bounds=(a + 1e-9, a + 1e6), method="bounded",
                             options={"xatol": 1e-10}).fun
    exact = 1 / np.sqrt(1 + a**2) if a < 0 else 1.0
    assert search == pytest.approx(exact, rel=1e-5)
    return exact


@pytest.mark.parametrize("a", [-1.0, 0.5, 2.0])
def test_hinf_scalar_plant_reaches_the_optimum_found_by_search(a):
    res = hinf_state_feedback([[a]], [[1.0]], [[1.0]], [[1.0], [0.0]], [[0.0], [1.0]])
    optimum = _scalar_hinf_optimum(a)
    assert res.gamma == pytest.approx(optimum, rel=1e-5)
    assert res.closed_loop_norm <= res.gamma * (1 + 1e-9)
    assert res.closed_loop_norm == pytest.approx(res.gamma, rel=1e-5)


def _two_masses():
    a = np.array([[0, 1, 0, 0], [-2, -0.02, 1, 0.01], [0, 0, 0, 1], [1, 0.01, -1, -0.01]])
    return a, np.array([[0.0], [0.0], [0.0], [1.0]]), np.array([[0.0], [1.0], [0.0], [0.0]])


@pytest.mark.parametrize("dt", [None, 0.05])
def test_hinf_bound_is_the_norm_of_the_closed_loop_by_a_frequency_sweep(dt):
    a, bw, bu = _two_masses()
    cz, dzu = np.array([[0.0, 0, 1, 0], [0, 0, 0, 0]]), np.array([[0.0], [0.1]])
    if dt is not None:
        sampled = ct.sample_system(ct.ss(a, np.hstack([bw, bu]), cz, 0), dt)
        a, bw, bu = sampled.A, sampled.B[:, :1], sampled.B[:, 1:]
    res = hinf_state_feedback(a, bw, bu, cz, dzu, dt=dt)
    closed = ct.ss(a - bu @ res.gain, bw, cz - dzu @ res.gain, 0, 0 if dt is None else dt)
    top = 1e3 if dt is None else np.pi / dt
    w = np.concatenate([np.linspace(1e-4, 5.0, 200001), np.geomspace(5.0, top, 20000)])
    swept = np.abs(ct.frequency_response(closed, w).complex).max()
    assert swept <= res.gamma * (1 + 1e-9)
    assert res.closed_loop_norm == pytest.approx(swept, rel=1e-6)
    assert res.closed_loop_norm == pytest.approx(res.gamma, rel=1e-3)
    assert np.all(np.abs(closed.poles()) < 1) if dt else np.all(closed.poles().real < 0)


# -- input bounds ---------------------------------------------------------------------------

def test_input_bound_holds_along_simulated_runs_from_the_hull():
    a, b = fast_matrices(TLFM(), 0.0, damping=True)
    u_max = np.array([8.39, 1.04])
    x0 = np.zeros((4, 8))
    x0[0, 0], x0[1, 0], x0[2, 1], x0[3, 1] = 0.01, -0.01, 0.01, -0.01
    res = state_feedback(a, b, decay=0.1, input_bound=u_max, initial_states=x0)
    assert np.all(res.closed_loop_poles.real < -0.1)
    closed = ct.ss(a - b @ res.gain, np.zeros((8, 1)), -res.gain, 0)
    rng = np.random.default_rng(0)
    starts = list(x0) + [rng.dirichlet(np.ones(4)) @ x0 for _ in range(4)]
    t = np.linspace(0, 40, 40001)
    for start in starts:
        peak = np.abs(ct.initial_response(closed, t, start).outputs).max(axis=1)
        assert np.all(peak <= u_max), peak
    # and the ellipsoid holds the initial states: x0^T P^-1 x0 <= 1
    p = res.variables["P"]
    assert np.all(np.einsum("ij,ij->i", x0 @ np.linalg.inv(p), x0) <= 1 + 1e-7)


def test_input_bound_tighter_than_possible_is_not_a_gain():
    a, b = np.array([[0.0, 1.0], [0.0, 0.0]]), np.array([[0.0], [1.0]])
    with pytest.raises(lmi.LMIError):
        state_feedback(a, b, decay=5.0, input_bound=1e-3, initial_states=[[1.0, 0.0]])


# -- validation -----------------------------------------------------------------------------

A2, B2 = np.array([[0.0, 1.0], [0.0, 0.0]]), np.array([[0.0], [1.0]])


@pytest.mark.parametrize("call, words", [
    (lambda: state_feedback(A2, B2, margin=-1), "margin must be positive"),
    (lambda: state_feedback(A2, B2, margin=np.nan), "margin must be finite"),
    (lambda: HalfPlane(np.nan), "HalfPlane max_real must be finite"),
    (lambda: Disk(0.0, -1.0), "Disk radius must be positive"),
    (lambda: state_feedback(A2, B2, max_iterations=-5), "max_iterations must be a positive"),
    (lambda: state_feedback(A2, B2, max_iterations=2.5), "max_iterations must be a positive"),
    (lambda: state_feedback(np.zeros((0, 0)), np.zeros((0, 1))), "at least one state"),
    (lambda: robust_state_feedback(None), "systems must be a sequence"),
    (lambda: state_feedback(-np.eye(2), np.zeros((2, 1))), "B is zero"),
    (lambda: robust_state_feedback((A2, B2)), "use state_feedback"),
    (lambda: state_feedback(A2, B2, dt=0.0), "dt must be positive"),
    (lambda: state_feedback(A2, B2, input_bound=1.0), "input_bound needs initial_states"),
    (lambda: state_feedback(A2, B2, initial_states=[[1.0, 0.0]]), "only with input_bound"),
    (lambda: state_feedback(A2, B2, input_bound=-1.0, initial_states=[[1.0, 0.0]]),
     "input_bound must be positive"),
    (lambda: state_feedback(A2, B2, input_bound=1.0, initial_states=[[1.0, 0.0, 0.0]]),
     r"initial_states must have shape \(k, 2\)"),
    (lambda: state_feedback(A2, B2, input_bound=1.0, initial_states=[[1.0, 0.0]],
                            objective="min_gain"), "cannot be combined"),
    (lambda: hinf_state_feedback(A2, B2, B2, np.eye(3)), "Cz must have 2 columns"),
    (lambda: hinf_state_feedback(A2, B2[:1], B2, np.eye(2)), "Bw must have 2 rows"),
])
def test_every_option_is_checked(call, words):
    with pytest.raises(ValueError, match=words):
        call()


def test_unsolved_problem_says_which_mode_is_reached_least():
    a, b = fast_matrices(TLFM(), 0.0, damping=False)
    with pytest.raises(LMISolverError, match="reach the mode at"):
        state_feedback(a, b, decay=0.5, objective="min_gain", max_iterations=3)


def test_hinf_on_the_arms_fast_subsystem_is_verified_and_tight():
    # issue 19/20: as posed, the lemma on the fast subsystem at theta2 = 0 (||F|| ~ 2e7)
    # failed the check on some BLAS kernels (a point 0.00125 outside it), or was returned
    # with gamma 1.05 for a closed-loop norm of 1.04. Balanced and time-scaled, the bound
    # is verified and within 1 % of the norm computed by the sweep.
    a, b = fast_matrices(TLFM(), 0.0, damping=True)
    cz = np.vstack([np.eye(8), np.zeros((2, 8))])
    dzu = np.vstack([np.zeros((8, 2)), np.eye(2)])
    res = hinf_state_feedback(a, b, b, cz, dzu)
    assert res.margin > 0
    assert res.closed_loop_norm <= res.gamma <= 1.01 * res.closed_loop_norm
    assert np.all(np.linalg.eigvals(a - b @ res.gain).real < 0)


def test_the_default_fast_design_is_unique():
    """The default design's fast gain, with the payload mass changed by one part in 1e12,
    agrees to 1e-4 relative (issue 19's acceptance; measured 1.1e-7), although the LMI
    gains it starts from differ (the min-gain bound is an infimum the LMI does not
    attain: docs/model.md, 'Why the min-gain design moves with the machine')."""
    base = TLFMParams()
    gains = [closedloop.design_gains(TLFM(dataclasses.replace(
        base, payload_mass=base.payload_mass * (1 + e)))).k for e in (0.0, 1e-12)]
    assert np.linalg.norm(gains[1] - gains[0]) <= 1e-4 * np.linalg.norm(gains[0])


@pytest.mark.slow
def test_the_continuous_refinement_ends_at_one_gain_whatever_its_start():
    """`continuous_fast_gain` from k = 0 ends where the default design (from the LMI
    gain) ended, to 1e-6 relative; the refined gain lowers the whole-loop cost below the
    LMI gain's and rigid-only's and keeps every design loop stable; the cost's gradient
    is that of central differences (steps of 1e-3: the loop is stiff, a pole near
    -1.5e5 1/s from the sliding law's boundary layer, and its cost carries round-off of
    about 1e-10 relative)."""
    from tlfmctl.closedloop.refinement import (_checked_scales, _continuous_loops,
                                              _loop_cost, _loop_stacks)

    arm = TLFM()
    g = closedloop.design_gains(arm)
    d = g.results["k_loop"]
    assert d.cost < min(d.start_cost, d.slow_cost) and d.abscissa < 0
    other = closedloop.continuous_fast_gain(arm, dataclasses.replace(
        g, k=np.zeros_like(g.k)))
    assert np.linalg.norm(other.gain - g.k) <= 1e-6 * np.linalg.norm(g.k)
    parts = _loop_stacks(_continuous_loops(arm, g, _checked_scales(None))[:2])
    r = np.diag(1.0 / np.asarray(arm.params.torque_limit) ** 2)
    _, grad = _loop_cost(g.k, parts, r, False)
    for i, j in ((0, 0), (1, 3), (0, 6)):
        h = np.zeros_like(g.k)
        h[i, j] = 1e-3
        diff = (_loop_cost(g.k + h, parts, r, False)[0]
                - _loop_cost(g.k - h, parts, r, False)[0]) / 2e-3
        assert diff == pytest.approx(grad[i, j], rel=1e-4, abs=1e-6 * np.abs(grad).max())
