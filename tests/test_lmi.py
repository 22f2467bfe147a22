"""LMI synthesis: the PICOS -> Clarabel bridge, eq. (27), eq. (38) and its regions."""

import numpy as np
import picos
import pytest

from tlfmctl import TLFM
from tlfmctl.lmi import (Disk, HalfPlane, LMIInfeasibleError, LMISolverError, Sector,
                         UnsupportedProblemError, lqr_gain, place_gain,
                         robust_state_feedback, sliding_surface, solve, solve_clarabel,
                         state_feedback)
from tlfmctl.lmi.solver import verify_lmis
from tlfmctl.perturbation import fast_matrices

A_F, B_F = fast_matrices(TLFM(), 0.0)


# -- the bridge ---------------------------------------------------------------------------

def test_bridge_lp_with_equality():
    x = picos.RealVariable("x", 3)
    p = picos.Problem()
    p.add_constraint(x >= 0)
    p.add_constraint(x[0] + x[1] + x[2] == 1)
    p.set_objective("max", 2 * x[0] + 3 * x[1] + x[2])
    sol = solve_clarabel(p)
    assert sol.status == "Solved"
    np.testing.assert_allclose(np.array(x.value).ravel(), [0, 1, 0], atol=1e-7)
    assert sol.objective == pytest.approx(3.0, abs=1e-7)


@pytest.mark.parametrize("seed", range(4))
def test_bridge_psd_triangle_gives_largest_eigenvalue(seed):
    """min t s.t. t I - M >= 0 is lambda_max(M): off-diagonal scaling and ordering of the
    PSD-triangle vector must both be right for this to hold."""
    rng = np.random.default_rng(seed)
    m = rng.normal(size=(5, 5))
    m = m + m.T
    t = picos.RealVariable("t")
    p = picos.Problem()
    p.add_constraint(t * np.eye(5) - m >> 0)
    p.set_objective("min", t)
    sol = solve_clarabel(p)
    assert float(t.value) == pytest.approx(np.linalg.eigvalsh(m).max(), abs=1e-7)
    assert sol.objective == pytest.approx(float(t.value), abs=1e-9)


def test_bridge_matches_cvxopt_on_a_matrix_variable_sdp():
    rng = np.random.default_rng(1)
    c = rng.normal(size=(4, 4))
    c = c @ c.T + np.eye(4)
    values = {}
    for solver in ("clarabel", "cvxopt"):
        x = picos.SymmetricVariable("X", 4)
        p = picos.Problem()
        p.add_constraint(x >> 0)
        p.add_constraint(picos.trace(x) == 1)
        p.set_objective("min", (picos.Constant(c) | x))
        values[solver] = (solve(p, solver).objective, np.array(x.value))
    assert values["clarabel"][0] == pytest.approx(np.linalg.eigvalsh(c).min(), abs=1e-7)
    assert values["clarabel"][0] == pytest.approx(values["cvxopt"][0], abs=1e-6)
    np.testing.assert_allclose(values["clarabel"][1], values["cvxopt"][1], atol=1e-4)


def test_bridge_refuses_what_it_cannot_translate():
    x = picos.RealVariable("x", 2)
    p = picos.Problem()
    p.add_constraint(abs(x) <= 1)  # a second-order cone
    with pytest.raises(UnsupportedProblemError, match="AbsoluteValueConstraint|SOC"):
        solve_clarabel(p)
    z = picos.IntegerVariable("z", 1)
    q = picos.Problem()
    q.add_constraint(z >= 1)
    with pytest.raises(UnsupportedProblemError, match="IntegerVariable"):
        solve_clarabel(q)


def test_infeasible_and_capped_solves_raise_with_status():
    x = picos.RealVariable("x")
    p = picos.Problem()
    p.add_constraint(x >= 1)
    p.add_constraint(x <= 0)
    with pytest.raises(LMIInfeasibleError, match="PrimalInfeasible"):
        solve(p)
    m = picos.SymmetricVariable("M", 3)
    q = picos.Problem()
    q.add_constraint(m >> np.eye(3))
    q.set_objective("min", picos.trace(m))
    with pytest.raises(LMISolverError, match="MaxIterations"):
        solve(q, max_iterations=1)
    with pytest.raises(ValueError, match="solver must be 'clarabel' or 'cvxopt'"):
        solve(q, solver="mosek")


def test_verification_catches_a_violated_lmi():
    with pytest.raises(LMISolverError, match="violates LMI bad"):
        verify_lmis({"bad": picos.Constant(np.diag([1.0, -1.0]))}, "test", tolerance=1e-9)


# -- eq. (27) -----------------------------------------------------------------------------

@pytest.mark.parametrize("solver", ["clarabel", "cvxopt"])
def test_sliding_surface_reproduces_paper_lambda(solver):
    res = sliding_surface(1 / (2 * 11.8095), solver=solver)
    np.testing.assert_allclose(res.gain, 11.8095 * np.eye(2), atol=5e-5)
    assert res.margin > 0
    np.testing.assert_allclose(np.sort(res.closed_loop_poles.real), [-11.8095] * 2, atol=5e-5)


def test_sliding_surface_matrix_alpha_gives_half_inverse():
    alpha = np.array([[0.05, 0.01], [0.01, 0.02]])
    res = sliding_surface(alpha)
    np.testing.assert_allclose(res.gain, np.linalg.inv(alpha) / 2, rtol=1e-5)


def test_sliding_surface_feasibility_is_stable_but_arbitrary():
    res = sliding_surface(0.05, objective="feasibility")
    assert np.all(res.closed_loop_poles.real < 0)
    # the LMI of (27) holds at the returned point
    x, y = res.variables["X"], res.variables["Y"]
    q = np.block([[-(y + y.T), x], [x, -0.05 * np.eye(2)]])
    assert np.linalg.eigvalsh(q).max() < 0


@pytest.mark.parametrize("alpha, words", [(0.0, "alpha must be positive"),
                                          (np.nan, "alpha must be finite"),
                                          (np.array([[1, 2], [0, 1.0]]), "symmetric positive"),
                                          (np.eye(3), r"shape \(2, 2\)")])
def test_sliding_surface_bad_alpha(alpha, words):
    with pytest.raises(ValueError, match=words):
        sliding_surface(alpha)


# -- eq. (38) -----------------------------------------------------------------------------

def _lyapunov_holds(a, b, k, p):
    ac = a - b @ k
    return np.linalg.eigvalsh(ac @ p + p @ ac.T).max() < 0


def test_feasibility_design_stabilises_with_certificate():
    res = state_feedback(A_F, B_F)
    assert res.status == "Solved"
    assert np.all(res.closed_loop_poles.real < 0)
    assert _lyapunov_holds(A_F, B_F, res.gain, res.variables["P"])
    assert res.gain.shape == (2, 8)


@pytest.mark.parametrize("solver", ["clarabel", "cvxopt"])
def test_decay_and_gain_bound_are_met(solver):
    res = state_feedback(A_F, B_F, decay=0.1, gain_bound=100.0, solver=solver)
    assert np.all(res.closed_loop_poles.real < -0.1)
    assert np.linalg.norm(res.gain, 2) <= 100.0
    assert res.iterations <= 200


def test_min_gain_meets_its_bound():
    res = state_feedback(A_F, B_F, decay=0.1, objective="min_gain")
    assert np.linalg.norm(res.gain, 2) <= res.variables["kappa"] * (1 + 1e-6)
    assert np.all(res.closed_loop_poles.real < -0.1 + 1e-6)
    looser = state_feedback(A_F, B_F, decay=0.1, gain_bound=2 * res.variables["kappa"])
    assert np.all(looser.closed_loop_poles.real < -0.1)


def test_regions_place_the_poles():
    a = np.array([[0.0, 1.0, 0.0], [-4.0, -0.1, 1.0], [0.0, 0.0, -1.0]])
    b = np.array([[0.0], [0.0], [1.0]])
    regions = [Sector(0.5), Disk(-3.0, 2.9), HalfPlane(-0.5)]
    res = state_feedback(a, b, region=regions)
    for reg in regions:
        assert np.all(reg.contains(res.closed_loop_poles)), (reg, res.closed_loop_poles)


def test_impossible_region_is_infeasible_with_a_checked_certificate():
    # x'' = u with both poles left of -5 needs k1 = p1 p2 > 25: ||k|| <= 1 cannot do it
    a, b = np.array([[0.0, 1.0], [0.0, 0.0]]), np.array([[0.0], [1.0]])
    with pytest.raises(LMIInfeasibleError, match="Farkas certificate checked"):
        state_feedback(a, b, decay=5.0, gain_bound=1.0)
    # the LMI bound ||S|| <= kappa with P >= I is conservative: min_gain finds kappa 505
    state_feedback(a, b, decay=5.0, gain_bound=510.0)


def test_robust_gain_stabilises_every_configuration_of_the_grid():
    arm = TLFM()
    grid = np.radians(np.linspace(-90, 90, 7))
    plants = [fast_matrices(arm, t) for t in grid]
    res = robust_state_feedback(plants, decay=0.05)
    assert res.closed_loop_poles.shape == (7, 8)
    assert np.all(res.closed_loop_poles.real < -0.05)
    for a, b in plants:  # one P certifies them all
        assert _lyapunov_holds(a, b, res.gain, res.variables["P"])


def test_baselines_have_the_same_shape():
    poles = np.concatenate([-0.5 + 1j * np.arange(1, 5), -0.5 - 1j * np.arange(1, 5)])
    pp = place_gain(A_F, B_F, poles)
    by_frequency = lambda z: z[np.argsort(z.imag)]
    np.testing.assert_allclose(by_frequency(pp.closed_loop_poles), by_frequency(poles),
                               atol=1e-6)
    lq = lqr_gain(A_F, B_F)
    assert lq.gain.shape == pp.gain.shape == (2, 8)
    assert np.all(lq.closed_loop_poles.real < 0)


@pytest.mark.parametrize("call, words", [
    (lambda: state_feedback(np.eye(3), np.ones((2, 1))), "B must have 3 rows"),
    (lambda: state_feedback(np.ones((2, 3)), np.ones((2, 1))), "A must be square"),
    (lambda: state_feedback(A_F, B_F, decay=-1.0), "decay must be non-negative"),
    (lambda: state_feedback(A_F, B_F, gain_bound=0.0), "gain_bound must be positive"),
    (lambda: state_feedback(A_F, B_F, region="lhp"), "region must be HalfPlane"),
    (lambda: state_feedback(A_F, B_F, region=Sector(1.5)), "min_damping must be in"),
    (lambda: state_feedback(A_F, B_F, objective="fast"), "objective must be None"),
    (lambda: state_feedback(A_F * np.nan, B_F), "A must be finite, it holds NaN"),
    (lambda: robust_state_feedback([]), "at least one plant"),
    (lambda: robust_state_feedback([(A_F, B_F), "x"]), r"systems\[1\] must be"),
    (lambda: place_gain(A_F, B_F, [-1, -2]), "poles must have 8 entries"),
])
def test_bad_inputs(call, words):
    with pytest.raises(ValueError, match=words):
        call()


def test_robust_design_refuses_plants_of_mixed_timebases():
    # issue 20 (BAD): one continuous and one discrete plant were both designed on as
    # discrete, "Solved", with a gain that left the continuous one unstable
    import control as ct

    from tlfmctl.lmi import robust_state_feedback

    c = ct.ss([[0.0, 1.0], [-1.0, -0.1]], [[0.0], [1.0]], np.eye(2), 0)
    d = ct.sample_system(c, 0.01)
    with pytest.raises(ValueError, match=r"mix timebases: systems\[0\] continuous"):
        robust_state_feedback([c, d])
    with pytest.raises(ValueError, match=r"dt=0.01 with continuous systems\[0\]"):
        robust_state_feedback([c], dt=0.01)
    both = robust_state_feedback([d, d])     # alike, they design
    assert np.all(np.abs(np.linalg.eigvals(d.A - d.B @ both.gain)) < 1)
