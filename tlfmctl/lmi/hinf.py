"""H-infinity state feedback by the bounded real lemma, with an independent check of the
closed loop's norm."""

from __future__ import annotations

import numpy as np
import picos
import scipy.linalg
from scipy.optimize import minimize_scalar

from .designs import TIGHTENING
from .plants import check_iterations, check_matrix, check_positive, check_sample_time
from .results import HinfResult
from .solver import DEFAULT_MAX_ITERATIONS, LMISolverError, solve, verify_lmis


def _hinf_norm(a, b, c, d, dt=None, points=4000):
    """H-infinity norm of (A, B, C, D) by a frequency sweep refined at its peak: the
    largest singular value of C (sI - A)^-1 B + D over s = j w (or z = e^{j w dt})."""
    n = a.shape[0]
    wn = np.abs(np.log(np.linalg.eigvals(a).astype(complex)) / dt) if dt else \
        np.abs(np.linalg.eigvals(a))
    wn = wn[np.isfinite(wn) & (wn > 0)]
    top = np.pi / dt if dt else (wn.max() if wn.size else 1.0) * 100
    low = (wn.min() if wn.size else 1.0) / 100

    def gain(w):
        w = np.atleast_1d(w)
        s = np.exp(1j * w * dt) if dt else 1j * w
        x = np.linalg.solve(s[:, None, None] * np.eye(n) - a, np.broadcast_to(
            b.astype(complex), (w.size,) + b.shape))
        return np.linalg.svd(c @ x + d, compute_uv=False)[:, 0]

    grid = np.unique(np.concatenate([np.geomspace(low, top, points), wn, [0.0],
                                     [top] if dt else []]))
    values = gain(grid)
    j = int(np.argmax(values))
    lo, hi = grid[max(j - 1, 0)], grid[min(j + 1, grid.size - 1)]
    best = values[j]
    if hi > lo:
        refine = minimize_scalar(lambda w: -gain(w)[0], bounds=(lo, hi), method="bounded",
                                 options={"xatol": 1e-12 * max(hi, 1.0)})
        best = max(best, -refine.fun)
    return float(best)


def hinf_state_feedback(A, Bw, Bu, Cz, Dzu=None, *, Dzw=None, dt=None, solver="clarabel",
                        margin=1e-9, max_iterations=DEFAULT_MAX_ITERATIONS):
    """H-infinity state feedback: u = -k x minimising gamma > ||T_zw||_inf.

    For x' = A x + Bw w + Bu u, z = Cz x + Dzw w + Dzu u (or x[k+1] = ... with ``dt``),
    the bounded real lemma with Q = P^-1, Y = k Q (Boyd et al. 1994):
    [[A_c Q + Q A_c^T, Bw, Q C_c^T], [Bw^T, -gamma I, Dzw^T], [C_c Q, Dzw, -gamma I]] < 0,
    A_c Q = A Q - Bu Y, C_c Q = Cz Q - Dzu Y; in discrete time
    [[Q, A_c Q, Bw, 0], [., Q, 0, Q C_c^T], [., ., gamma I, Dzw^T], [., ., ., gamma I]] > 0.
    gamma is minimised with the LMI posed as <= -(margin + `TIGHTENING` gamma) I, so the
    solver's point lies strictly inside it; the returned ``gamma`` is the solver's, or
    the least of gamma (1 + c `TIGHTENING`), c = 1, 10, 100, at which the LMI holds
    strictly when re-checked in NumPy. The problem is solved in the diagonally balanced
    coordinates of A and, in continuous time, in time scaled by omega0 = ||A_b||_2,
    which change neither the norm nor k; ``variables`` holds Q and Y of that problem
    with ``scale`` (T = diag(scale)) and ``omega0``. A plant that stays badly scaled can
    still end "AlmostSolved" with a bound above ``closed_loop_norm``: compare the two.

    Parameters
    ----------
    A : array_like, shape (n, n)
    Bw : array_like, shape (n, p)
        Disturbance input matrix.
    Bu : array_like, shape (n, m)
        Control input matrix.
    Cz : array_like, shape (q, n)
        Performance output matrix.
    Dzu : array_like, shape (q, m), optional
        Default zero.
    Dzw : array_like, shape (q, p), optional
        Default zero.
    dt : float, optional
        Sample time (s) for discrete time.
    solver : {"clarabel", "cvxopt"}
    margin : float
    max_iterations : int

    Returns
    -------
    HinfResult
        ``gain`` k, ``gamma`` (the verified bound) and ``closed_loop_norm`` (computed by a
        frequency sweep).

    Examples
    --------
    >>> A = np.array([[0.0, 1.0], [0.0, 0.0]]); B = np.array([[0.0], [1.0]])
    >>> res = hinf_state_feedback(A, B, B, np.array([[1.0, 0.0], [0.0, 0.0]]),
    ...                           np.array([[0.0], [1.0]]))
    >>> bool(res.closed_loop_norm <= res.gamma), bool(res.closed_loop_norm > 0.99 * res.gamma)
    (True, True)
    """
    dt = check_sample_time(dt)
    a, bw, bu, cz, dzu, dzw = _checked_hinf_plant(A, Bw, Bu, Cz, Dzu, Dzw)
    n, m = bu.shape
    margin = check_positive("margin", margin)
    max_iterations = check_iterations(max_iterations)

    # Solved in the diagonally balanced coordinates x = T x_b of A (A_b = T^-1 A T,
    # B_b = T^-1 B, C_b = C T) and, in continuous time, in time scaled by omega0 =
    # ||A_b||_2 (A_b, B_b / omega0: T_zw(s) becomes T_zw(omega0 s)); neither changes
    # ||T_zw||_inf or the static gain (k = k_b T^-1). As posed, the fast subsystem's
    # lemma has ||F|| ~ 2e7 with Q's eigenvalues 4e-6 to 4e2, and Clarabel's point
    # failed the check on some BLAS kernels (0.00125 above zero, gamma 1.06 for a
    # closed-loop norm of 1.0); scaled, it is verified with gamma within 1e-4 of it.
    a_plant, bw_plant, bu_plant, cz_plant = a, bw, bu, cz
    _, (scale, _) = scipy.linalg.matrix_balance(a, permute=False, separate=True)
    scale = np.asarray(scale, dtype=float)
    a, bw, bu, cz = ((a * scale) / scale[:, None], bw / scale[:, None], bu / scale[:, None],
                     cz * scale)
    omega0 = 1.0 if dt is not None else max(float(np.linalg.norm(a, 2)), 1e-12)
    a, bw, bu = a / omega0, bw / omega0, bu / omega0
    problem = picos.Problem()
    qv = picos.SymmetricVariable("Q", n)
    y = picos.RealVariable("Y", (m, n))
    gamma = picos.RealVariable("gamma")
    acq, ccq = a * qv - bu * y, cz * qv - dzu * y      # A_c Q and C_c Q, built once

    def brl(g):
        return _bounded_real_lemma(acq, ccq, qv, bw, dzw, g, dt)

    lemma = brl(gamma)
    problem.set_objective("min", gamma)
    problem.add_constraint(lemma << -(margin + TIGHTENING * gamma) * np.eye(lemma.shape[0]))
    problem.add_constraint(qv >> margin * np.eye(n))
    sol = solve(problem, solver, max_iterations=max_iterations)
    # The bound returned is the least of gamma (1 + c TIGHTENING), c = 0, 1, 10, 100, at
    # which the LMI holds strictly at the solver's (Q, Y).
    for back_off in (0, 1, 10, 100):
        gamma_bound = float(gamma.value) * (1 + back_off * TIGHTENING)
        check = {"bounded real lemma": brl(gamma_bound), "Q > 0": -qv}
        try:
            eigenvalues = verify_lmis(check, "hinf_state_feedback", {})
            break
        except LMISolverError:
            if back_off == 100:
                raise
    qm = np.atleast_2d(np.asarray(qv.np, dtype=float))
    ym = np.atleast_2d(np.asarray(y.np, dtype=float)).reshape(m, n)
    k = np.linalg.solve(qm.T, ym.T).T / scale
    a_c, c_c = a_plant - bu_plant @ k, cz_plant - dzu @ k
    norm = _hinf_norm(a_c, bw_plant, c_c, dzw, dt)
    return HinfResult(gain=k, status=sol.status, solver=sol.solver, iterations=sol.iterations,
                      solve_time=sol.solve_time, objective=gamma_bound,
                      variables={"Q": qm, "Y": ym, "scale": scale, "omega0": omega0},
                      lmi_max_eigenvalues=eigenvalues[0],
                      lmi_relative_margins=eigenvalues[1],
                      closed_loop_poles=np.linalg.eigvals(a_c), gamma=gamma_bound,
                      closed_loop_norm=norm,
                      design="H-infinity state feedback (bounded real lemma)"
                      + (f", dt {dt:g}" if dt is not None else ""))


def _checked_hinf_plant(A, Bw, Bu, Cz, Dzu, Dzw):
    """`hinf_state_feedback`'s (A, Bw, Bu, Cz, Dzu, Dzw) as float arrays of agreeing
    shapes (the D terms zero when None), or a ValueError naming the one that is not."""
    a = check_matrix("A", A)
    n = a.shape[0]
    if n == 0 or a.shape != (n, n):
        raise ValueError(f"A must be square with at least one state, got shape {a.shape}")
    bw = check_matrix("Bw", Bw)
    bu = check_matrix("Bu", Bu)
    cz = check_matrix("Cz", Cz)
    for name, mat in (("Bw", bw), ("Bu", bu)):
        if mat.shape[0] != n:
            raise ValueError(f"{name} must have {n} rows like A, got shape {mat.shape}")
    if cz.shape[1] != n:
        raise ValueError(f"Cz must have {n} columns like A, got shape {cz.shape}")
    q_out, m, p_in = cz.shape[0], bu.shape[1], bw.shape[1]
    dzu = np.zeros((q_out, m)) if Dzu is None else check_matrix("Dzu", Dzu, (q_out, m))
    dzw = np.zeros((q_out, p_in)) if Dzw is None else check_matrix("Dzw", Dzw, (q_out, p_in))
    return a, bw, bu, cz, dzu, dzw


def _bounded_real_lemma(acq, ccq, qv, bw, dzw, g, dt):
    """The lemma's matrix at gamma `g` from the PICOS expressions A_c Q = `acq` and
    C_c Q = `ccq` and the variable Q = `qv` (negative definite when the bound holds),
    continuous or, with `dt`, discrete."""
    (n, p_in), q_out = bw.shape, dzw.shape[0]
    bwc, dzwc = picos.Constant(bw), picos.Constant(dzw)
    if dt is None:
        return ((acq + acq.T & bwc & ccq.T)
                // (bwc.T & -g * np.eye(p_in) & dzwc.T)
                // (ccq & dzwc & -g * np.eye(q_out)))
    zero_np, zero_qn = np.zeros((n, q_out)), np.zeros((q_out, n))
    zero_pn = np.zeros((p_in, n))
    return -(((qv & acq & bwc & zero_np)
              // (acq.T & qv & zero_pn.T & ccq.T)
              // (bwc.T & zero_pn & g * np.eye(p_in) & dzwc.T)
              // (zero_qn & ccq & dzwc & g * np.eye(q_out))))
