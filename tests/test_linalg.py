"""tlfmctl._linalg makes the LAPACK calls numpy and scipy make, without their checks: its
results are theirs bit for bit, on the matrices the inner loops give it; its paired
Lyapunov solver is scipy's to round-off."""

import numpy as np
import pytest
import scipy.linalg as sl

from tlfmctl import TLFM, _linalg


def _stable(rng, n, radius):
    a = rng.normal(size=(n, n))
    return a * radius / np.abs(np.linalg.eigvals(a)).max()


@pytest.mark.parametrize("n", [4, 14])
def test_complex_eigvals_are_numpys_bit_for_bit(n):
    """A loop with a complex torque multiplier (a disk margin's phase) is complex: its
    spectrum as numpy gives it."""
    rng = np.random.default_rng(100 + n)
    for _ in range(5):
        a = _stable(rng, n, 0.97) * np.exp(0.5j) + 0.05j * rng.normal(size=(n, n))
        assert np.array_equal(_linalg.eigvals(a), np.linalg.eigvals(a))


def test_eigvals_solve_and_lu_are_numpys_and_scipys_bit_for_bit():
    rng = np.random.default_rng(1)
    a = rng.normal(size=(5, 3, 12, 12)) + 12 * np.eye(12)
    b = rng.normal(size=(5, 3, 12, 1))
    assert np.array_equal(_linalg.solve(a, b), np.linalg.solve(a, b))
    assert np.array_equal(_linalg.solve(a[0, 0], b[0, 0, :, 0]),
                          np.linalg.solve(a[0, 0], b[0, 0, :, 0]))
    m = _stable(rng, 20, 1.1)
    assert np.array_equal(np.sort_complex(_linalg.eigvals(m)),
                          np.sort_complex(np.linalg.eigvals(m).astype(complex)))
    lu = _linalg.lu_factor(a[0, 0])
    ref = sl.lu_factor(a[0, 0])
    assert np.array_equal(lu[0], ref[0]) and np.array_equal(lu[1], ref[1])
    v = b[0, 0, :, 0].copy()
    assert np.array_equal(_linalg.lu_solve(lu, v), sl.lu_solve(ref, v))
    assert np.array_equal(v, b[0, 0, :, 0])          # the right-hand side is left alone


def test_the_unchecked_single_call_and_the_checked_one_agree_bit_for_bit():
    """TLFM.accelerations with check=False (the unchecked gesv) against the same call
    with its checks (numpy's solve), state by state. (The engine's batched arm is the
    compiled kernel now: tests/test_kernels.py.)"""
    arm = TLFM()
    rng = np.random.default_rng(2)
    q = 0.01 * rng.normal(size=(4, arm.n_dof))
    q[:, :2] = rng.uniform(-1, 1, size=(4, 2))
    qd = rng.normal(size=(4, arm.n_dof))
    tau = rng.normal(size=(4, 2))
    for i in range(4):
        assert np.array_equal(arm.accelerations(q[i], qd[i], tau[i], check=False),
                              arm.accelerations(q[i], qd[i], tau[i]))


@pytest.mark.parametrize("discrete", [True, False])
@pytest.mark.parametrize("complex_", [False, True])
def test_lyapunov_pairs_solve_both_equations_of_each_loop(discrete, complex_):
    """One Schur form a loop serves the value matrix and the Gramian: each solves its own
    equation and is the one-at-a-time solvers' answer to round-off."""
    rng = np.random.default_rng(7 + discrete + 2 * complex_)
    n, count = 14, 4
    a = np.stack([_stable(rng, n, 0.97) for _ in range(count)])
    if complex_:
        a = a * np.exp(0.4j)
    if not discrete:
        a = a - 1.5 * np.eye(n)          # Hurwitz: the spectrum inside |s + 1.5| < 0.97
    w = rng.normal(size=(count, n, n))
    q = w @ w.swapaxes(1, 2)
    v = rng.normal(size=(count, n, n))
    gram_w = v @ v.swapaxes(1, 2)
    p, g = _linalg.lyapunov_pairs(a, q, gram_w, discrete)
    for i in range(count):
        ah = a[i].conj().T
        if discrete:
            res_p = ah @ p[i] @ a[i] - p[i] + q[i]
            res_g = a[i] @ g[i] @ ah - g[i] + gram_w[i]
            one_p, one_g = (sl.solve_discrete_lyapunov(ah, q[i]),
                            sl.solve_discrete_lyapunov(a[i], gram_w[i]))
        else:
            res_p = ah @ p[i] + p[i] @ a[i] + q[i]
            res_g = a[i] @ g[i] + g[i] @ ah + gram_w[i]
            one_p, one_g = (sl.solve_continuous_lyapunov(ah, -q[i]),
                            sl.solve_continuous_lyapunov(a[i], -gram_w[i]))
        for x, res, one in ((p[i], res_p, one_p), (g[i], res_g, one_g)):
            assert np.abs(res).max() <= 1e-10 * np.abs(x).max()
            assert np.abs(x - one).max() <= 1e-10 * np.abs(x).max()
            assert np.abs(x - x.conj().T).max() <= 1e-10 * np.abs(x).max()
    # asked to check stability on the way, the same solutions bit for bit
    checked = _linalg.lyapunov_pairs(a, q, gram_w, discrete, stable=True)
    assert checked is not None
    assert np.array_equal(checked[0], p) and np.array_equal(checked[1], g)


@pytest.mark.parametrize("discrete", [True, False])
def test_lyapunov_pairs_say_none_when_a_loop_is_not_stable(discrete):
    """``stable=True`` reads stability off the Schur forms it computes anyway: None when
    one loop of the stack has an eigenvalue on or outside the unit circle (discrete) or
    on or right of the imaginary axis (continuous); a radius or an abscissa just inside
    is still solved. An eigenvalue at z = -1 exactly is on the circle: not stable (numpy's
    eigvals gives its modulus as 0.9999999999999994 here)."""
    rng = np.random.default_rng(3)
    n = 6
    eye = np.eye(n)
    # (eigenvalue put in, unstable): continuous loops take it less 1
    cases = ((1.0 + 1e-9, True), (1.0 - 1e-6, False),
             (-1.0, discrete))                        # continuous: -2, stable
    for edge, unstable in cases:
        base = np.diag(np.r_[edge, np.linspace(0.1, 0.5, n - 1)])
        m = rng.normal(size=(n, n)) + 3 * eye
        a1 = m @ base @ np.linalg.inv(m)
        if not discrete:
            a1 = a1 - eye
        a = np.stack([np.diag(np.full(n, 0.3 if discrete else -0.7)), a1])
        pair = _linalg.lyapunov_pairs(a, np.stack([eye, eye]), np.stack([eye, eye]),
                                      discrete, stable=True)
        assert (pair is None) == unstable, edge
