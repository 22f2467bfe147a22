"""LMI synthesis: the paper's LMIs posed in PICOS and solved by Clarabel (eqs. 27, 38).

PICOS lets an LMI read like the paper; PICOS 2.6 cannot call Clarabel, so this module
carries a small bridge (`solve_clarabel`): it reads a PICOS problem's affine equalities,
affine inequalities and LMIs and its linear objective, builds Clarabel's conic form (zero,
nonnegative and PSD-triangle cones), solves, and writes the values back into the PICOS
variables. CVXOPT through PICOS stays available (``solver="cvxopt"``), always with a
bounded iteration count.

Designs return an `LMIResult` whose gain has been checked: the largest eigenvalue of every
LMI at the returned point and the closed-loop poles are recomputed here in NumPy, and a
gain from an infeasible or failed solve is never returned (`LMIInfeasibleError`,
`LMISolverError`). The plants come from `tlfmctl.perturbation`; the controllers that use
the gains are in `tlfmctl.controllers`.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass, field

import clarabel
import control as ct
import numpy as np
import picos
import scipy.linalg
import scipy.sparse as sp
from scipy.optimize import minimize_scalar

from .params import check_array, check_real
from .workers import one_blas_thread

__all__ = ["LMIError", "LMIInfeasibleError", "LMISolverError", "UnsupportedProblemError",
           "GainResult", "LMIResult", "BridgeSolution", "solve_clarabel", "solve",
           "plant_matrices", "HalfPlane", "Disk", "Sector", "sliding_surface",
           "state_feedback", "robust_state_feedback", "hinf_state_feedback", "HinfResult",
           "CERTIFICATE_TOLERANCE", "CERTIFICATE_RADIUS", "TIGHTENING", "REACH_RATIO",
           "FALLBACK_RATIO", "place_gain", "lqr_gain", "pole_placement", "lqr"]

CERTIFICATE_TOLERANCE = 1e-7
"""Relative residual ||A^T z||_inf / (max|A| ||z||_inf) below which Clarabel's claim of
infeasibility is accepted as proof (`_farkas_residual`)."""

CERTIFICATE_RADIUS = 1e8
"""A certificate that excludes solutions only up to ||x||_1 below this is not taken as
proof of infeasibility (`_farkas_residual`): the LMI variables' entries are of order one
to a few thousand in every design here, so a certificate of that reach is."""

DEFAULT_MAX_ITERATIONS = 200
"""Iteration cap for every solver: an interior-point method that has not converged in 200
steps will not, and CVXOPT unbounded has run for minutes on small LMIs."""


class LMIError(RuntimeError):
    """Base class of the errors of an LMI design."""


class LMIInfeasibleError(LMIError):
    """The solver proved the LMIs infeasible (its status is in the message)."""


class LMISolverError(LMIError):
    """The solver failed, stopped early, or returned a point that violates the LMIs."""


class UnsupportedProblemError(ValueError):
    """The PICOS problem holds something the Clarabel bridge does not translate."""


# -- the PICOS -> Clarabel bridge ---------------------------------------------------------

@dataclass
class BridgeSolution:
    """What a solve returned: status, iterations, time (s), objective, primal vector, and
    for a claimed primal infeasibility the relative residual of its certificate and the
    radius it proves (no feasible point with ||x||_1 below it; see `_farkas_residual`),
    None when there is none to check."""

    status: str
    iterations: int
    solve_time: float
    objective: float | None
    x: np.ndarray
    solver: str
    certificate_residual: float | None = None
    certificate_radius: float | None = None


def _triangle_selector(n):
    """Map vec(M) (column-major) to Clarabel's PSD-triangle vector: the upper triangle
    column by column, off-diagonal entries scaled by sqrt(2)."""
    rows, cols, vals = [], [], []
    k = 0
    for j in range(n):
        for i in range(j + 1):
            rows.append(k)
            if i == j:
                cols.append(i + j * n)
                vals.append(1.0)
            else:  # average M_ij and M_ji so a slightly asymmetric M is read symmetric
                cols += [i + j * n, j + i * n]
                rows.append(k)
                vals += [np.sqrt(2) / 2, np.sqrt(2) / 2]
            k += 1
    return sp.csc_matrix((vals, (rows, cols)), shape=(n * (n + 1) // 2, n * n))


def _conic_form(problem):
    """Clarabel data (q, A, b, cones) and variable offsets of a PICOS problem."""
    unsupported_vars = (picos.IntegerVariable, picos.BinaryVariable, picos.ComplexVariable,
                        picos.HermitianVariable)
    offsets = {}
    size = 0
    for var in problem.variables.values():
        if isinstance(var, unsupported_vars):
            raise UnsupportedProblemError(
                f"variable {var.name!r} is a {type(var).__name__}; the Clarabel bridge "
                "takes real continuous variables only")
        if var.bound_constraint is not None:
            raise UnsupportedProblemError(
                f"variable {var.name!r} has bounds; write them as constraints")
        offsets[var] = size
        size += var.dim
    blocks = {"zero": [], "nonneg": [], "psd": []}
    for con in problem.constraints.values():
        if isinstance(con, picos.constraints.AffineConstraint):
            expr = con.lhs - con.rhs if con.is_equality() else con.smaller - con.greater
            a, b = expr.scipy_sparse_matrix_form(offsets, dense_b=True)
            # expr(x) = a x + b must be = 0 or <= 0; Clarabel wants A x + s = b, s in K.
            blocks["zero" if con.is_equality() else "nonneg"].append((a, -b, a.shape[0]))
        elif isinstance(con, picos.constraints.LMIConstraint):
            expr = con.psd
            n = expr.shape[0]
            a, b = expr.scipy_sparse_matrix_form(offsets, dense_b=True)
            t = _triangle_selector(n)
            blocks["psd"].append((-(t @ a), t @ b, n))
        else:
            raise UnsupportedProblemError(
                f"constraint {con} is a {type(con).__name__}; the Clarabel bridge takes "
                "affine equalities, affine inequalities and LMIs")
    rows_a, rows_b, cones = [], [], []
    for kind, cone in (("zero", clarabel.ZeroConeT), ("nonneg", clarabel.NonnegativeConeT),
                       ("psd", clarabel.PSDTriangleConeT)):
        for a, b, dim in blocks[kind]:
            rows_a.append(sp.csc_matrix(a))
            rows_b.append(np.asarray(b, dtype=float).ravel())
            cones.append(cone(dim))
    a = sp.vstack(rows_a, format="csc") if rows_a else sp.csc_matrix((0, size))
    b = np.concatenate(rows_b) if rows_b else np.zeros(0)

    q = np.zeros(size)
    constant = 0.0
    objective = problem.objective
    if objective.function is not None:
        func = objective.function
        if not isinstance(func, picos.expressions.AffineExpression) or func.shape != (1, 1):
            raise UnsupportedProblemError(
                f"objective {func} is not a scalar affine expression")
        fa, fb = func.scipy_sparse_matrix_form(offsets, dense_b=True)
        sign = -1.0 if objective.direction == "max" else 1.0
        q = sign * np.asarray(fa.todense()).ravel()
        constant = float(np.asarray(fb).ravel()[0])
    return q, a, b, cones, offsets, constant


def solve_clarabel(problem, *, max_iterations=DEFAULT_MAX_ITERATIONS, tolerance=1e-9,
                   verbose=False):
    """Solve a PICOS problem with Clarabel and write the solution into its variables.

    Parameters
    ----------
    problem : picos.Problem
        Affine equalities and inequalities, LMIs, and a linear (or no) objective.
    max_iterations : int
        Interior-point iteration cap.
    tolerance : float
        Clarabel's gap and feasibility tolerances.
    verbose : bool
        Print Clarabel's log.

    Returns
    -------
    BridgeSolution

    Raises
    ------
    UnsupportedProblemError
        For integer or complex variables, variable bounds, other constraint types, or a
        non-affine objective.

    Examples
    --------
    >>> import picos
    >>> x = picos.RealVariable("x", 2)
    >>> P = picos.Problem()
    >>> _ = P.add_constraint(x >= 1)
    >>> P.set_objective("min", x[0] + 2 * x[1])
    >>> solve_clarabel(P).status
    'Solved'
    >>> np.round(np.array(x.value).ravel(), 6)
    array([1., 1.])
    """
    q, a, b, cones, offsets, constant = _conic_form(problem)
    settings = clarabel.DefaultSettings()
    settings.verbose = verbose
    settings.max_iter = int(max_iterations)
    settings.tol_gap_abs = settings.tol_gap_rel = tolerance
    settings.tol_feas = tolerance
    n = q.size
    start = time.perf_counter()
    solver = clarabel.DefaultSolver(sp.csc_matrix((n, n)), q, a, b, cones, settings)
    result = solver.solve()
    elapsed = time.perf_counter() - start
    x = np.asarray(result.x, dtype=float)
    status = str(result.status).split(".")[-1]
    if x.size == n and np.all(np.isfinite(x)):
        for var, offset in offsets.items():
            var.internal_value = x[offset:offset + var.dim]
    objective = None
    if problem.objective.function is not None and status in ("Solved", "AlmostSolved"):
        sign = -1.0 if problem.objective.direction == "max" else 1.0
        objective = sign * float(result.obj_val) + constant
    residual = radius = None
    if status in ("PrimalInfeasible", "AlmostPrimalInfeasible"):
        residual, radius = _farkas_residual(a, b, cones, np.asarray(result.z, dtype=float))
    return BridgeSolution(status=status, iterations=int(result.iterations),
                          solve_time=elapsed, objective=objective, x=x, solver="clarabel",
                          certificate_residual=residual, certificate_radius=radius)


def _farkas_residual(a, b, cones, z):
    """Check a claimed proof that {x : A x + s = b, s in K} is empty (Farkas' lemma for
    cones). Returns (relative residual, radius).

    z is first projected onto the dual cone K* (zero cones: free; nonnegative and PSD
    cones: self-dual, so negative parts and negative eigenvalues are clipped), which makes
    s^T z >= 0 for every s in K exactly. Then for every feasible x,
    b^T z = x^T (A^T z) + s^T z >= -||x||_1 ||A^T z||_inf, so no feasible x has
    ||x||_1 < radius = -b^T z / ||A^T z||_inf: that is what the certificate proves
    (radius inf: infeasible outright; nothing when b^T z >= 0). The relative residual is
    ||A^T z||_inf / (max|A| ||z||_inf); `solve` accepts a proof below
    `CERTIFICATE_TOLERANCE`."""
    if z.size != b.size or not np.all(np.isfinite(z)):
        return float("inf"), 0.0
    z = z.copy()
    start = 0
    for cone in cones:
        dim = cone.dim
        kind = type(cone).__name__
        if kind == "ZeroConeT":
            pass
        elif kind == "NonnegativeConeT":
            z[start:start + dim] = np.maximum(z[start:start + dim], 0.0)
        else:  # PSDTriangleConeT(n): n (n + 1) / 2 entries, column by column, upper part
            n = dim
            dim = n * (n + 1) // 2
            rows, cols = np.triu_indices(n)
            order = np.lexsort((rows, cols))
            rows, cols = rows[order], cols[order]
            scale = np.where(rows == cols, 1.0, np.sqrt(2))
            m = np.zeros((n, n))
            m[rows, cols] = z[start:start + dim] / scale
            m = m + np.triu(m, 1).T
            values, vectors = np.linalg.eigh(m)
            m = (vectors * np.maximum(values, 0.0)) @ vectors.T
            z[start:start + dim] = m[rows, cols] * scale
        start += dim
    gap = -float(b @ z)
    if not gap > 0:
        return float("inf"), 0.0
    violation = float(np.abs(a.T @ z).max()) if a.shape[1] else 0.0
    size = float(abs(a).max()) * float(np.abs(z).max()) if a.nnz else 1.0
    radius = gap / violation if violation > 0 else float("inf")
    return violation / max(size, 1e-300), radius


def _solve_cvxopt(problem, max_iterations, tolerance, verbose):
    start = time.perf_counter()
    try:
        solution = problem.solve(solver="cvxopt", max_iterations=int(max_iterations),
                                 verbosity=1 if verbose else 0, rel_prim_fsb_tol=tolerance,
                                 rel_dual_fsb_tol=tolerance, primals=None,
                                 abs_ipm_opt_tol=tolerance, rel_ipm_opt_tol=tolerance)
    except (picos.SolutionFailure, ArithmeticError, ValueError) as error:
        # CVXOPT signals numerical breakdown by raising, not by a status. On the arm's
        # fast designs the chain is: PICOS's first attempt (CHOL KKT solver) ends with an
        # unknown status, its primal residual stalled far above tolerance (the LMIs hold
        # entries of order omega^2 ~ 1e5 beside P >= I); PICOS retries with LDL, whose
        # scaling update meets an iterate on a cone's boundary and divides by zero
        # (cvxopt.misc.update_scaling). It fails so on the minimum-gain problem of a single
        # 4-state plant too. Only the message travels (plain str, no solver objects).
        if isinstance(error, ArithmeticError):
            why = ("its interior-point iteration broke down (" + type(error).__name__
                   + " in CVXOPT's scaling update: an iterate reached the boundary of a "
                   "cone), after its CHOL and LDL KKT solves both stalled")
        else:
            why = type(error).__name__ + ": " + str(error)
        raise LMISolverError(
            "CVXOPT through PICOS could not solve this problem: " + why + ". CVXOPT "
            "cannot reach these LMIs at their conditioning; use solver='clarabel' (the "
            "default), or a smaller design (fewer plants, a smaller decay)") from None
    elapsed = time.perf_counter() - start
    info = solution.info.get("cvxopt_sol", {}) if isinstance(solution.info, dict) else {}
    status = str(info.get("status", solution.claimedStatus))
    objective = None
    if problem.objective.function is not None and solution.primalStatus == "optimal":
        objective = float(problem.objective.function.value)
    # the primal point PICOS applied, whatever the status (primals=None), for the check
    try:
        x = np.concatenate([np.ravel(np.asarray(var.np, dtype=float))
                            for var in problem.variables.values()])
    except (TypeError, ValueError, picos.expressions.NotValued):
        x = np.zeros(0)
    return BridgeSolution(status=status, iterations=int(info.get("iterations", -1)),
                          solve_time=elapsed, objective=objective, x=x, solver="cvxopt")


_SUCCESS = {"clarabel": ("Solved", "AlmostSolved"), "cvxopt": ("optimal",)}
_INFEASIBLE = {"clarabel": ("PrimalInfeasible", "AlmostPrimalInfeasible"),
               "cvxopt": ("primal infeasible",)}


@one_blas_thread
def solve(problem, solver="clarabel", *, max_iterations=DEFAULT_MAX_ITERATIONS,
          tolerance=1e-9, verbose=False):
    """Solve a PICOS problem with ``"clarabel"`` (the bridge) or ``"cvxopt"``, or raise.

    Raises
    ------
    LMIInfeasibleError
        The solver certified primal infeasibility.
    LMISolverError
        Any other status than solved (iteration cap, numerical trouble, unbounded).
    ValueError
        For an unknown solver name.

    Examples
    --------
    >>> import picos
    >>> x = picos.RealVariable("x")
    >>> P = picos.Problem()
    >>> _ = P.add_constraint(x >= 1); _ = P.add_constraint(x <= 0)
    >>> solve(P)
    Traceback (most recent call last):
    ...
    tlfmctl.lmi.LMIInfeasibleError: the LMIs are infeasible: clarabel status ...
    """
    if solver == "clarabel":
        result = solve_clarabel(problem, max_iterations=max_iterations,
                                tolerance=tolerance, verbose=verbose)
    elif solver == "cvxopt":
        result = _solve_cvxopt(problem, max_iterations, tolerance, verbose)
    else:
        raise ValueError(f"solver must be 'clarabel' or 'cvxopt', got {solver!r}")
    if result.status in _INFEASIBLE[solver]:
        residual, radius = result.certificate_residual, result.certificate_radius
        if solver == "clarabel" and not (residual is not None
                                         and residual < CERTIFICATE_TOLERANCE):
            raise LMISolverError(
                f"clarabel suspects the LMIs are infeasible (status {result.status!r}) but "
                f"its certificate does not check out (relative residual {residual}): not "
                "proven; relax the design or rescale the plant")
        if solver == "clarabel" and radius < CERTIFICATE_RADIUS:
            raise LMISolverError(
                f"clarabel reports the LMIs infeasible (status {result.status!r}), but its "
                f"certificate only excludes solutions with ||x||_1 < {radius:.3g} (x the "
                "LMI variables' entries; residual "
                f"{residual:.1e}): not proven; a solution may need larger variables, so "
                "rescale the plant or relax the design")
        if solver == "clarabel":
            reach = ("at all" if np.isinf(radius) else
                     f"with ||x||_1 < {radius:.3g} (x the LMI variables' entries)")
            proof = (f", Farkas certificate checked (relative residual {residual:.1e}): "
                     f"no solution {reach}")
        else:
            proof = " (CVXOPT's certificate)"
        raise LMIInfeasibleError(
            f"the LMIs are infeasible: {solver} status {result.status!r} after "
            f"{result.iterations} iterations{proof}")
    if result.status not in _SUCCESS[solver]:
        error = LMISolverError(
            f"{solver} did not solve the LMIs: status {result.status!r} after "
            f"{result.iterations} iterations (cap {max_iterations})")
        error.solution = result
        raise error
    return result


# -- results ------------------------------------------------------------------------------

@dataclass(kw_only=True)
class GainResult:
    """A state-feedback gain u = -gain x and what is known about it.

    Attributes
    ----------
    gain : ndarray
    solver : str
        What computed it ("control.place", "control.lqr", "clarabel", ...).
    solve_time : float
        Wall time of the computation (s).
    closed_loop_poles : ndarray
        Poles of A - B gain, recomputed here.
    variables : dict of str to ndarray
        Other matrices of the design (a Riccati solution, LMI variables, ...).
    design : str
        What was asked, in words.
    """

    gain: np.ndarray
    solver: str
    solve_time: float
    closed_loop_poles: np.ndarray = field(default_factory=lambda: np.zeros(0))
    variables: dict = field(default_factory=dict)
    design: str = ""

    def __repr__(self):
        return (f"{type(self).__name__}({self.design}: solver={self.solver!r}, "
                f"solve_time={self.solve_time * 1e3:.1f} ms, gain shape={self.gain.shape})")


@dataclass(kw_only=True)
class LMIResult(GainResult):
    """A gain from an LMI design, with what was checked about it.

    Attributes
    ----------
    gain : ndarray
        lambda of eq. (27) or k of eq. (38).
    status : str
        The solver's status ("Solved", "AlmostSolved", "optimal").
    solver : str
    iterations : int
    solve_time : float
        Wall time of the solve (s).
    objective : float or None
    variables : dict of str to ndarray
        Values of the LMI variables (X, Y or P, S, ...).
    lmi_max_eigenvalues : dict of str to float
        For every strict LMI F < 0, the largest eigenvalue of F at the returned point,
        recomputed here: negative means satisfied strictly.
    lmi_relative_margins : dict of str to float
        -lambda_max(F) / ||F||_2 of each: how deep inside the LMI the point is, relative
        to the LMI's size (0 on its boundary, 1 at most).
    closed_loop_poles : ndarray
        Poles of A - B gain (eq. 26 or eq. 39); for a robust design, shape
        (n_systems, n_states).
    design : str
        What was asked, in words.
    """

    status: str
    iterations: int
    objective: float | None
    lmi_max_eigenvalues: dict = field(default_factory=dict)
    lmi_relative_margins: dict = field(default_factory=dict)

    @property
    def margin(self):
        """The verified margin: the least `lmi_relative_margins` entry, -lambda_max(F) /
        ||F||_2 over the strict LMIs F (positive: every one holds strictly; the factor by
        which the least satisfied F may be perturbed, relative to its size, before it
        fails)."""
        if not self.lmi_relative_margins:
            return float("nan")
        return min(self.lmi_relative_margins.values())

    def __repr__(self):
        return (f"LMIResult({self.design}: status={self.status!r}, solver={self.solver!r}, "
                f"iterations={self.iterations}, solve_time={self.solve_time * 1e3:.1f} ms, "
                f"margin={self.margin:.3g}, gain shape={self.gain.shape})")


def _verify(strict, result_name, bounds=None, tolerance=1e-7):
    """Largest eigenvalue of each LMI at the current variable values.

    `strict` maps names to F that must be negative definite (the paper's "< 0"): the
    largest eigenvalue must be negative by more than the rounding of its own computation,
    100 n eps ||F||. `bounds` maps names to G <= 0 (normalisations such as X >= I),
    allowed `tolerance` relative to the size of G. Raises `LMISolverError` on a violation;
    returns the largest eigenvalue and the relative margin -lambda_max(F) / ||F||_2 of each
    strict one.
    """
    eigenvalues, margins = {}, {}
    for name, expr in list(strict.items()) + list((bounds or {}).items()):
        value = np.atleast_2d(np.asarray(expr.np, dtype=float))
        sym = 0.5 * (value + value.T)
        spectrum = np.linalg.eigvalsh(sym)
        worst = float(spectrum.max())
        size = float(np.abs(spectrum).max())
        if name in strict:
            allowed = -100 * value.shape[0] * np.finfo(float).eps * size
        else:
            allowed = tolerance * max(1.0, np.abs(value).max())
        if not worst < allowed or not np.isfinite(worst):
            raise LMISolverError(
                f"{result_name}: the solver's point violates LMI {name}: largest "
                f"eigenvalue {worst:.3g} is not below {allowed:.3g}")
        if name in strict:
            eigenvalues[name] = worst
            margins[name] = -worst / size if size > 0 else float("inf")
    return eigenvalues, margins


def _solve_and_verify(problem, strict, bounds, margin, solver, max_iterations, name,
                      check=None):
    """Pose strict LMIs F < 0 as F <= -margin I and bounds G <= 0, solve, and re-check
    at the returned point (`_verify`) the LMIs `check` (default: `strict` themselves; a
    design synthesised on tightened LMIs is checked on the ones asked for). Returns the
    solve and (largest eigenvalues, relative margins) of the checked strict LMIs."""
    for expr in strict.values():
        problem.add_constraint(expr << -margin * np.eye(expr.shape[0]))
    for expr in bounds.values():
        problem.add_constraint(expr << 0)
    try:
        sol = solve(problem, solver, max_iterations=max_iterations)
    except LMISolverError as error:
        # An interior-point method can stall (Clarabel: InsufficientProgress) at a point
        # that is a perfectly good answer. What makes a gain trustworthy is the check
        # below, not the solver's status: keep such a point if it passes, say so.
        last = getattr(error, "solution", None)
        if last is None or last.x.size == 0 or not np.all(np.isfinite(last.x)):
            raise
        try:
            checked = _verify(strict if check is None else check, name, bounds)
        except LMISolverError:
            raise error from None
        last.status = f"{last.status} (point verified)"
        return last, checked
    return sol, _verify(strict if check is None else check, name, bounds)


def _check_matrix(name, value, shape=None):
    array = np.asarray(value, dtype=float)
    if array.ndim != 2 or (shape is not None and array.shape != shape):
        want = "a 2-D array" if shape is None else f"shape {shape}"
        raise ValueError(f"{name} must be {want}, got shape {array.shape}")
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name} must be finite, it holds NaN or inf")
    return array


# -- eq. (27): the sliding surface --------------------------------------------------------

_SURFACE_OBJECTIVES = ("min_trace", "feasibility")


def sliding_surface(alpha, objective="min_trace", solver="clarabel", *, margin=1e-7,
                    max_iterations=DEFAULT_MAX_ITERATIONS):
    """Sliding-surface gain lambda = Y X^-1 from the LMI of eq. (27).

    With A11 = 0 and A12 = I (eq. 18), eq. (27) reads
    [[-(Y + Y^T), X], [X, -alpha]] < 0, X > 0, and gives e1' = -lambda e1 (eq. 26).

    (27) alone does not fix lambda: every lambda = c I with c > 0 is feasible for some
    X, and the skew part of Y never enters. So an objective picks one:

    - ``"min_trace"`` (default): X >= I, Y symmetric, minimise trace(Y). The optimum is
      X = I, Y = I / (2 alpha), so lambda = I / (2 alpha): alpha = 1 / (2 * 11.8095)
      reproduces the paper's lambda = 11.8095 I.
    - ``"feasibility"``: X > 0 only, Y a general matrix: whatever point the solver stops at
      (the paper's reading, for comparison).

    Parameters
    ----------
    alpha : float or array_like, shape (2, 2)
        The paper's alpha, a positive scalar or symmetric positive definite matrix.
    objective : {"min_trace", "feasibility"}
    solver : {"clarabel", "cvxopt"}
    margin : float
        The strict inequalities are posed as <= -margin I (and X >= margin I).
    max_iterations : int

    Returns
    -------
    LMIResult
        ``gain`` is lambda (2x2); ``closed_loop_poles`` are the eigenvalues of -lambda.

    Raises
    ------
    ValueError
        For a non-positive or non-symmetric alpha, or an unknown objective.
    LMIInfeasibleError, LMISolverError

    Examples
    --------
    >>> res = sliding_surface(1 / (2 * 11.8095))
    >>> res.gain.round(4)
    array([[11.8095,  0.    ],
           [ 0.    , 11.8095]])
    >>> res.status
    'Solved'
    """
    if objective not in _SURFACE_OBJECTIVES:
        raise ValueError(f"objective must be one of {_SURFACE_OBJECTIVES}, got {objective!r}")
    if np.ndim(alpha) == 0:
        alpha_m = _positive("alpha", alpha) * np.eye(2)
    else:
        alpha_m = alpha
    alpha_m = _check_matrix("alpha", alpha_m, (2, 2))
    if not np.allclose(alpha_m, alpha_m.T) or np.linalg.eigvalsh(alpha_m).min() <= 0:
        raise ValueError(f"alpha must be symmetric positive definite, got {alpha!r}")

    margin = _positive("margin", margin)
    max_iterations = _check_iterations(max_iterations)
    # Posed through the congruence D (27) D, D = diag(sqrt(s) I, alpha^-1/2), s = ||alpha||,
    # with Y_s = s Y: [[-(Y_s + Y_s^T), sqrt(s) X alpha^-1/2], [., -I]] < 0. It has the
    # same solutions (congruence keeps the inertia) and entries of order one whatever
    # alpha is; (27) as written mixes 1 / alpha with alpha (1e8 apart at alpha = 1e-4).
    values, vectors = np.linalg.eigh(alpha_m)
    root_inv = vectors @ np.diag(values ** -0.5) @ vectors.T
    s = float(values.max())
    problem = picos.Problem()
    x = picos.SymmetricVariable("X", 2)
    y = (picos.SymmetricVariable("Y_s", 2) if objective == "min_trace"
         else picos.RealVariable("Y_s", (2, 2)))
    off = np.sqrt(s) * (x * root_inv)
    q = ((-(y + y.T)) & off.T) // (off & -np.eye(2))
    strict = {"(27)": q}
    bounds = {}
    if objective == "min_trace":
        bounds["X >= I"] = np.eye(2) - x
        problem.set_objective("min", picos.trace(y))
    else:
        strict["X > 0"] = -x
    sol, eigenvalues = _solve_and_verify(problem, strict, bounds, margin, solver,
                                         max_iterations, "sliding_surface")
    xv = np.array(x.value, dtype=float)
    yv = np.array(y.value, dtype=float) / s
    lam = yv @ np.linalg.inv(xv)
    a11, a12 = np.zeros((2, 2)), np.eye(2)
    return LMIResult(gain=lam, status=sol.status, solver=sol.solver,
                     iterations=sol.iterations, solve_time=sol.solve_time,
                     objective=None if sol.objective is None else sol.objective / s,
                     variables={"X": xv, "Y": yv},
                     lmi_max_eigenvalues=eigenvalues[0],
                     lmi_relative_margins=eigenvalues[1],
                     closed_loop_poles=np.linalg.eigvals(a11 - a12 @ lam),
                     design=f"sliding surface (27), objective {objective!r}")


# -- eq. (38) and regional pole placement --------------------------------------------------

TIGHTENING = 1e-6
"""Relative tightening of every strict LMI at synthesis (see `robust_state_feedback`)."""

REACH_RATIO = 1e-3
"""A mode whose modal input (`_modal_reach`) is below this fraction of the best reached
mode's is out of the inputs' numerical reach: moving it by a fraction of its own frequency
would take a gain about 1 / REACH_RATIO times the others'. Such modes are left out of a
design (kept where they are) when they already lie in the requested regions."""

FALLBACK_RATIO = 3e-2
"""Modes reached below this fraction that already lie in the requested regions are left
out too, weakest first, when a design that includes them fails numerically."""


def _positive(name, value, *, allow_zero=False):
    number = check_real(name, value)
    if number < 0 or (number == 0 and not allow_zero):
        raise ValueError(f"{name} must be {'non-negative' if allow_zero else 'positive'}, "
                         f"got {value!r}")
    return number


@dataclass(frozen=True)
class HalfPlane:
    """The region Re(z) < max_real of the s-plane (Chilali & Gahinet 1996): decay rate
    -max_real. Continuous time only."""

    max_real: float

    def __post_init__(self):
        object.__setattr__(self, "max_real", check_real("HalfPlane max_real", self.max_real))

    discrete = False

    def lmi(self, p, acp, tighten=0.0):
        """M(P, A_c P) < 0 of the region, shrunk by `tighten` (the half-plane moved left)."""
        return acp + acp.T - 2 * (self.max_real - tighten) * p

    def contains(self, poles):
        return np.real(poles) < self.max_real


@dataclass(frozen=True)
class Disk:
    """The disk ``|z - center| < radius``, center real (Chilali & Gahinet 1996): in the s-plane
    it bounds the poles' speed, and so the gain and the bandwidth; in the z-plane (with
    ``dt``) Disk(0, r) is a decay rate -ln(r) / dt."""

    center: float
    radius: float

    def __post_init__(self):
        object.__setattr__(self, "center", check_real("Disk center", self.center))
        object.__setattr__(self, "radius", check_real("Disk radius", self.radius))
        if not self.radius > 0:
            raise ValueError(f"Disk radius must be positive, got {self.radius!r}")

    discrete = True

    def lmi(self, p, acp, tighten=0.0):
        radius = self.radius - tighten
        return ((-radius * p) & (acp - self.center * p)) // (
            (acp.T - self.center * p) & (-radius * p))

    def contains(self, poles):
        return np.abs(poles - self.center) < self.radius


@dataclass(frozen=True)
class Sector:
    """The conic sector ``|Im z| < -Re z tan(theta)``, cos(theta) = min_damping, of the s-plane:
    every pole has damping ratio at least min_damping (Chilali & Gahinet 1996).
    Continuous time only."""

    min_damping: float

    def __post_init__(self):
        value = check_real("Sector min_damping", self.min_damping)
        if not 0 < value < 1:
            raise ValueError(f"Sector min_damping must be in (0, 1), got {self.min_damping!r}")
        object.__setattr__(self, "min_damping", value)

    discrete = False

    def lmi(self, p, acp, tighten=0.0):
        # tightened: the sector's apex moved left to -tighten, inside the sector itself
        acp = acp + tighten * p
        theta = np.arccos(self.min_damping)
        s, c = np.sin(theta), np.cos(theta)
        return ((s * (acp + acp.T)) & (c * (acp - acp.T))) // (
            (c * (acp.T - acp)) & (s * (acp + acp.T)))

    def contains(self, poles):
        tan = np.tan(np.arccos(self.min_damping))
        return -np.real(poles) * tan > np.abs(np.imag(poles))


def _sample_time(dt):
    if dt is None:
        return None
    dt = check_real("dt", dt)
    if dt <= 0:
        raise ValueError(f"dt must be positive (s), got {dt!r}; None is continuous time")
    return dt


def _regions(decay, region, dt=None):
    """The regions of a design: the stability region itself first (Re z < 0, or ``|z| < 1``
    with `dt`), then the decay rate, then the user's."""
    regions = [HalfPlane(0.0) if dt is None else Disk(0.0, 1.0)]
    if decay is not None:
        decay = _positive("decay", decay, allow_zero=True)
        regions.append(HalfPlane(-decay) if dt is None else Disk(0.0, float(np.exp(-decay * dt))))
    if region is not None:
        items = region if isinstance(region, (list, tuple)) else [region]
        for item in items:
            if not isinstance(item, (HalfPlane, Disk, Sector)):
                raise ValueError(f"region must be HalfPlane, Disk, Sector or a list of "
                                 f"them, got {item!r}")
            if dt is not None and not item.discrete:
                raise ValueError(f"region {item!r} is an s-plane region; with dt the "
                                 "regions are z-plane disks (Disk(center, radius))")
            regions.append(item)
    return regions


def _region_speed(region):
    """How far from the origin a region reaches (1/time unit), for scaling time."""
    if isinstance(region, HalfPlane):
        return abs(region.max_real)
    if isinstance(region, Disk):
        return abs(region.center) + region.radius
    return 0.0


def _scaled(region, omega0):
    """The region in time scaled by omega0 (s -> s / omega0)."""
    if omega0 == 1.0 or isinstance(region, Sector):
        return region
    if isinstance(region, HalfPlane):
        return HalfPlane(region.max_real / omega0)
    return Disk(region.center / omega0, region.radius / omega0)


def _describe(region, dt):
    if dt is None and isinstance(region, HalfPlane) and region.max_real == 0:
        return "(38)"
    if dt is not None and isinstance(region, Disk) and (region.center, region.radius) == (0, 1):
        return "(38) discrete"
    return repr(region)


def _check_initial_states(initial_states, n):
    x0 = np.atleast_2d(check_array("initial_states", initial_states))
    if x0.ndim != 2 or x0.shape[1] != n or x0.shape[0] == 0:
        raise ValueError(f"initial_states must have shape (k, {n}) (one initial state a "
                         f"row), got shape {np.shape(initial_states)}")
    return x0


def _check_input_bound(input_bound, m):
    bound = np.broadcast_to(check_array("input_bound", input_bound), (m,)) \
        if np.ndim(input_bound) == 0 else check_array("input_bound", input_bound, (m,))
    if np.any(bound <= 0):
        raise ValueError(f"input_bound must be positive, got {input_bound!r}")
    return np.array(bound, dtype=float)


def _check_iterations(max_iterations):
    if (isinstance(max_iterations, bool) or not isinstance(max_iterations, (int, np.integer))
            or max_iterations < 1):
        raise ValueError(f"max_iterations must be a positive integer, got {max_iterations!r}")
    return int(max_iterations)


def _modal_reach(a, b):
    """How well the inputs reach each mode of (A, B), and a real modal basis.

    For each eigenvalue lambda_i with unit right eigenvector v_i and left eigenvector
    w_i (w_i^H v_i = 1), c_i = ||w_i^H B|| / max(|lambda_i|, 1): the input's gain into
    the mode relative to the mode's own speed, so that 1 / c_i is the order of the
    feedback gain that moves the mode by its own frequency. Returns (eigenvalues,
    c / max c, T, W, groups): T the real modal basis (a complex pair spans two columns,
    Re v and Im v), W = T^-1, and groups[i] the columns of mode i. None when A is not
    diagonalisable in floating point (an eigenvector matrix with condition number above
    1e10, e.g. a double integrator), in which case every mode counts as reached."""
    lam, v = np.linalg.eig(a)
    if not np.all(np.isfinite(v)) or np.linalg.cond(v) > 1e10:
        return None
    v = v / np.linalg.norm(v, axis=0)
    w = np.linalg.inv(v)
    reach = np.linalg.norm(w @ b, axis=1) / np.maximum(np.abs(lam), 1.0)
    reach = reach / reach.max()   # B != 0 (checked by the caller) reaches some mode
    columns, groups, done = [], [], set()
    for i in range(lam.size):
        if i in done:
            continue
        if abs(lam[i].imag) > 1e-12 * max(abs(lam[i]), 1.0):
            distance = np.abs(lam - lam[i].conjugate())
            distance[list(done) + [i]] = np.inf
            j = int(np.argmin(distance))
            done.update((i, j))
            start = len(columns)
            columns += [v[:, i].real, v[:, i].imag]
            groups.append((i, [start, start + 1]))
        else:
            done.add(i)
            groups.append((i, [len(columns)]))
            columns.append(v[:, i].real)
    t = np.array(columns).T
    order = np.array([g[0] for g in groups])
    return lam[order], reach[order], t, np.linalg.inv(t), [g[1] for g in groups]


def _outside(lam, regions):
    """The first of `regions` that does not contain the eigenvalue, or None."""
    for reg in regions:
        if not reg.contains(np.array([lam]))[0]:
            return reg
    return None


def _unreached_message(lam, reach, reg, dt):
    unit = "1/time unit" if dt is None else "z-plane"
    unstable = lam.real >= 0 if dt is None else abs(lam) >= 1
    if unstable:
        hint = ("The mode is not asymptotically stable on its own, so no gain stabilises "
                "the plant: actuate it")
    elif dt is None:
        hint = f"Relax the decay below {-lam.real:.3g} (the mode's own)"
    else:
        hint = f"Relax the decay so that the disk holds |z| = {abs(lam):.4g}"
    return (f"the mode at {lam:.4g} ({unit}) is out of the inputs' reach (modal "
            f"input {reach:.1e} of the best-reached mode's, below REACH_RATIO "
            f"{REACH_RATIO:g}) and outside region {_describe(reg, dt)}: no gain of "
            f"reasonable size can move it there. {hint}"
            + ("" if unstable else ", or give the mode more damping (it is left to its "
               "own otherwise)"))


def plant_matrices(system, index=None):
    """(A, B) of a `control.StateSpace` or an (A, B) pair, checked: finite, A square, B
    with as many rows as A. `index` names the plant in a list in the messages.

    Examples
    --------
    >>> a, b = plant_matrices(([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]]))
    >>> a.shape, b.shape
    ((2, 2), (2, 1))
    """
    where = "" if index is None else f"[{index}]"
    if isinstance(system, ct.StateSpace):
        a, b = system.A, system.B
    else:
        try:
            a, b = system
        except (TypeError, ValueError):
            raise ValueError(f"systems{where} must be a StateSpace or an (A, B) pair, got "
                             f"{type(system).__name__}") from None
    a = _check_matrix(f"A{where}", a)
    if a.shape[0] != a.shape[1]:
        raise ValueError(f"A{where} must be square, got shape {a.shape}")
    b = _check_matrix(f"B{where}", b)
    if b.shape[0] != a.shape[0]:
        raise ValueError(f"B{where} must have {a.shape[0]} rows like A, got shape {b.shape}")
    return a, b


def _pose_and_solve(plants, regions, dt, *, gain_bound, objective, bounds_in, margin,
                    solver, max_iterations, scaled):
    """Scale, pose and solve (38) with its options for (A_i, B_i); returns the solve,
    the checked eigenvalues and margins, k, the variables and kappa. `bounds_in` is
    None or (u_max, x0) of an input-bounded design."""
    n, m = plants[0][1].shape
    bounded = bounds_in is not None
    if bounded:
        u_max, x0 = bounds_in
    # With `scaled`: time by omega0 (continuous: A, B / omega0, the regions with them; k
    # and the inertia of every LMI unchanged), the states by the diagonal balancing of A
    # (x = T x_b; k = k_b T^-1; the regions and the input bounds are invariant under it)
    # and each input to unit size. Gain norms are not invariant under state and input
    # scaling, so the caller scales only problems without one.
    omega0 = 1.0
    scale, beta = np.ones(n), np.ones(m)
    if scaled:
        if dt is None:
            omega0 = max(max(np.linalg.norm(a, 2) for a, _ in plants),
                         max(_region_speed(reg) for reg in regions), 1e-12)
        _, (scale, _) = scipy.linalg.matrix_balance(plants[0][0], permute=False,
                                                    separate=True)
        scale = np.asarray(scale, dtype=float)
        columns = np.linalg.norm(plants[0][1] / scale[:, None], axis=0)
        beta = np.where(columns > 0, omega0 / np.where(columns > 0, columns, 1.0), 1.0)
    # x = T x_b (T = diag(scale)), u = diag(beta) u_b, time / omega0
    work = [((a * scale) / scale[:, None] / omega0, b * beta / scale[:, None] / omega0)
            for a, b in plants]
    work_regions = [_scaled(reg, omega0) for reg in regions]
    tighten = TIGHTENING * (1.0 if dt is not None else
                            max(max(np.linalg.norm(a, 2) for a, _ in work), 1e-12))
    problem = picos.Problem()
    p = picos.SymmetricVariable("P", n)
    s = picos.RealVariable("S", (m, n))
    synth, strict = {}, {}
    bounds = {} if bounded else {"P >= I": np.eye(n) - p}
    for i, (a, b) in enumerate(work):
        acp = a * p - b * s
        tag = "" if len(plants) == 1 else f"[{i}]"
        for reg, original in zip(work_regions, regions):
            name = f"{_describe(original, dt)}{tag}"
            synth[name] = reg.lmi(p, acp, tighten)
            strict[name] = reg.lmi(p, acp, 0.0)
    if bounded:
        for j, row in enumerate(x0 / scale):
            col = row.reshape(n, 1)
            bounds[f"x0[{j}] in E"] = -((picos.Constant(1.0) & col.T) // (col & p))
        for i in range(m):
            bounds[f"|u[{i}]| <= {u_max[i]:g} on E"] = -(
                (picos.Constant((u_max[i] / beta[i]) ** 2) & s[i, :]) // (s[i, :].T & p))
    kappa = None
    if gain_bound is not None or objective == "min_gain":
        kappa = picos.RealVariable("kappa") if objective == "min_gain" else float(gain_bound)
        bounds["||S|| <= kappa"] = -((kappa * np.eye(m) & s) // (s.T & kappa * np.eye(n)))
        if objective == "min_gain":
            problem.set_objective("min", kappa)
            if gain_bound is not None:
                problem.add_constraint(kappa <= float(gain_bound))
    sol, eigenvalues = _solve_and_verify(problem, synth, bounds, margin, solver,
                                         max_iterations, "state_feedback", check=strict)
    pb = np.atleast_2d(np.asarray(p.np, dtype=float))
    sb = np.atleast_2d(np.asarray(s.np, dtype=float)).reshape(m, n)
    k = beta[:, None] * np.linalg.solve(pb.T, sb.T).T / scale
    pv = pb * scale[:, None] * scale           # P = T P_b T^T
    variables = {"P": pv, "S": k @ pv}
    return sol, eigenvalues, k, variables, kappa


def robust_state_feedback(systems, *, dt=None, decay=None, gain_bound=None, region=None,
                          objective=None, input_bound=None, initial_states=None,
                          solver="clarabel", margin=1e-6,
                          max_iterations=DEFAULT_MAX_ITERATIONS):
    """One state-feedback gain k = S P^-1 for several plants, with one P (eq. 38).

    Continuous time (``dt=None``): for every plant (A_i, B_i),
    A_i P - B_i S + P A_i^T - S^T B_i^T < 0, which makes V = x^T P^-1 x a common Lyapunov
    function of all closed loops x' = (A_i - B_i k) x. Discrete time (``dt`` = the sample
    time, x[k+1] = A x[k] + B u[k]): [[-P, A_c P], [P A_c^T, -P]] < 0 (``|z| < 1``).
    Options:

    - ``decay``: all poles in Re z < -decay, or with ``dt`` in ``|z| < exp(-decay dt)``.
    - ``region``: `HalfPlane`, `Disk`, `Sector` or a list of them (Chilali & Gahinet
      1996): L (x) P + M (x) (A_c P) + M^T (x) (A_c P)^T < 0 for each region. With ``dt``
      only disks (z-plane).
    - ``gain_bound``: ||S||_2 <= gain_bound with P >= I, so ||k||_2 <= gain_bound.
    - ``objective="min_gain"``: minimise that bound kappa: the smallest gain bound the
      LMI can certify with P >= I, not the smallest gain that meets the rest (on the
      default arm's ten fast plants, decay 0.2 gives ||k|| = 5.69 this way, while the
      input-bounded design of `tlfmctl.studies.fast_design_family` meets the same decay
      with ||k|| = 0.055); otherwise the design is a feasibility problem.
    - ``input_bound`` (one per input or one for all) with ``initial_states`` (rows): the
      ellipsoid E = {x : x^T P^-1 x <= 1} contains every initial state ([[1, x0^T],
      [x0, P]] >= 0) and on E every input stays within its bound ([[u_i^2, S_i],
      [S_i^T, P]] >= 0). E is invariant (V decreases), so from any initial state in the
      convex hull of the rows, ``|k_i x(t)| <= u_i`` for all t along every closed loop. P is
      then not normalised (P >= I); no gain bound.

    Numerics: (38) is homogeneous in (P, S), so P >= I fixes the scale. An optimum sits on
    the boundary of the strict set, where the solver's rounding puts it on either side; so
    every strict LMI is synthesised on its region shrunk by sigma = `TIGHTENING` x
    max_i ||A_i||_2 of the plants as solved (continuous; `TIGHTENING` in the z-plane) and
    posed as <= -margin I, and then re-checked in NumPy on the region asked for. The
    returned `LMIResult.margin` is that check's least -lambda_max(F) / ||F||_2 over the
    strict LMIs F: how far inside them the gain is, relative to their size. Before
    solving, the modes are sorted by how well the inputs reach them (`REACH_RATIO`): one
    out of reach that lies outside a requested region is reported with
    `LMIInfeasibleError` naming it; those inside every region are left out of the design
    and stay where they are (the design is made on the other modes' real modal
    coordinates, with orthonormal rows ``variables["P_coordinates"]``, so that
    ||k||_2 = ||k_R||_2; ``variables["modes_left"]`` lists the left-out eigenvalues), and
    every plant's whole closed loop is then checked pole by pole against the regions.

    Parameters
    ----------
    systems : sequence of StateSpace or (A, B)
    dt : float, optional
        Sample time (s) of discrete-time plants; None for continuous time. A
        `control.StateSpace` with ``dt > 0`` gives its own.
    decay, gain_bound : float, optional
    region : region or list of regions, optional
    objective : {None, "min_gain"}
    input_bound : float or array_like, shape (m,), optional
    initial_states : array_like, shape (k, n), optional
        Required with `input_bound`.
    solver : {"clarabel", "cvxopt"}
    margin : float
        Positive: strict LMIs F < 0 are posed as F <= -margin I.
    max_iterations : int

    Returns
    -------
    LMIResult
        ``gain`` is k (m x n); ``closed_loop_poles`` has one row per plant.

    Raises
    ------
    ValueError
        For malformed plants or options, naming the argument and the value.
    LMIInfeasibleError
        When the solver proves the LMIs infeasible (a checked Farkas certificate), or a
        mode out of the inputs' reach lies outside a requested region.
    LMISolverError
        When the solver fails or its point does not pass the check.

    Examples
    --------
    >>> A1 = np.array([[0.0, 1.0], [-1.0, 0.0]])
    >>> A2 = np.array([[0.0, 1.0], [-2.0, 0.0]])
    >>> B = np.array([[0.0], [1.0]])
    >>> res = robust_state_feedback([(A1, B), (A2, B)], decay=0.2)
    >>> bool(np.all(res.closed_loop_poles.real < -0.2))
    True
    """
    if objective not in (None, "min_gain"):
        raise ValueError(f"objective must be None or 'min_gain', got {objective!r}")
    if systems is None or isinstance(systems, (str, bytes)):
        raise ValueError(f"systems must be a sequence of plants (StateSpace or (A, B)), got "
                         f"{systems!r}")
    if isinstance(systems, ct.StateSpace) or (isinstance(systems, tuple) and len(systems) == 2
                                              and np.ndim(systems[0]) == 2):
        raise ValueError("systems must be a sequence of plants; use state_feedback(A, B) "
                         "for one")
    try:
        systems = list(systems)
    except TypeError:
        raise ValueError(f"systems must be a sequence of plants, got {systems!r}") from None
    if not systems:
        raise ValueError("systems must hold at least one plant")
    dt = _sample_time(dt)
    own = {float(s.dt) for s in systems
           if isinstance(s, ct.StateSpace) and s.dt not in (0, None, True)}
    continuous = [i for i, s in enumerate(systems)
                  if isinstance(s, ct.StateSpace) and s.dt == 0]
    if own and continuous:
        # a continuous plant's (A, B) designed on as a z-plane plant gets a gain for
        # another system (issue 20: "Solved", and its own loop unstable)
        raise ValueError(f"systems mix timebases: systems{continuous} continuous (dt=0), "
                         f"the others sampled (dt {sorted(own)}); discretise them "
                         "alike (control.sample_system) or design them apart")
    if continuous and dt is not None:
        raise ValueError(f"dt={dt!r} with continuous systems{continuous} (dt=0): "
                         "discretise them (control.sample_system) or leave dt out")
    if own:
        if len(own) > 1 or (dt is not None and own != {dt}):
            raise ValueError(f"systems have sample times {sorted(own)}, dt={dt!r}: give one")
        dt = own.pop()
    plants = [plant_matrices(s, i) for i, s in enumerate(systems)]
    n, m = plants[0][1].shape
    if n == 0 or m == 0:
        raise ValueError(f"A and B must have at least one state and one input, got B of "
                         f"shape {(n, m)}")
    for i, (_, b) in enumerate(plants):
        if b.shape != (n, m):
            raise ValueError(f"systems[{i}] has B of shape {b.shape}, expected {(n, m)}")
        if not np.any(b):
            raise ValueError(f"B{'' if len(plants) == 1 else f'[{i}]'} is zero: no input "
                             "reaches the plant, so there is no gain to design")
    margin = _positive("margin", margin)
    max_iterations = _check_iterations(max_iterations)
    if gain_bound is not None:
        gain_bound = _positive("gain_bound", gain_bound)
    regions = _regions(decay, region, dt)
    bounded = input_bound is not None
    if bounded:
        if initial_states is None:
            raise ValueError("input_bound needs initial_states: the rows whose convex hull "
                             "the bound must hold from")
        if gain_bound is not None or objective == "min_gain":
            raise ValueError("input_bound cannot be combined with gain_bound or "
                             "objective='min_gain' (the ellipsoid fixes P's scale)")
        u_max = _check_input_bound(input_bound, m)
        x0 = _check_initial_states(initial_states, n)
    elif initial_states is not None:
        raise ValueError("initial_states is used only with input_bound")
    # Modes the inputs do not reach (REACH_RATIO) are left out of the design when they
    # already lie in every region: the design is made on the other modes, in the real
    # modal coordinates of the first plant (x_R = W_R x), and k = k_R W_R. On that plant
    # the closed loop is block triangular, so the left-out modes keep their eigenvalues
    # exactly; on the others the coupling is checked by the poles below. If the solve
    # fails, the weakest-reached of the remaining modes that already lie in every region
    # (modal input below FALLBACK_RATIO) are left out too, one at a time.
    full_plants, full_x0 = plants, (x0 if bounded else None)
    found = _modal_reach(*plants[0])
    left_out, fallback = [], []
    if found is not None:
        lam, reach, t_modal, w_modal, groups = found
        for mode in np.argsort(reach):
            reg = _outside(lam[mode], regions)
            if reach[mode] < REACH_RATIO:
                if reg is not None:
                    raise LMIInfeasibleError(
                        _unreached_message(lam[mode], reach[mode], reg, dt))
                left_out.append(mode)
            elif reach[mode] < FALLBACK_RATIO and reg is None:
                fallback.append(mode)
    # A feasibility problem is tried as posed, then scaled if that fails (a proof of
    # infeasibility, LMIInfeasibleError, is not caught: it ends the design); a problem
    # with a gain norm only as posed (the norm is not invariant under scaling).
    attempts = (False, True) if gain_bound is None and objective is None else (False,)
    first_error = None
    while True:
        reduction = None
        plants = full_plants
        if left_out:
            kept = [c for mode, cols in enumerate(groups) if mode not in left_out
                    for c in cols]
            # orthonormal rows for the same subspace, so that ||k|| = ||k_R|| (gain bounds)
            q, r = np.linalg.qr(w_modal[kept].T)
            w_r, t_r = q.T, t_modal[:, kept] @ r.T
            reduction = (w_r, [lam[mode] for mode in left_out])
            plants = [(w_r @ a @ t_r, w_r @ b) for a, b in full_plants]
        solved = None
        for scaled in attempts:
            try:
                solved = _pose_and_solve(
                    plants, regions, dt, gain_bound=gain_bound, objective=objective,
                    bounds_in=((u_max, full_x0 if reduction is None else full_x0 @ w_r.T)
                               if bounded else None), margin=margin, solver=solver,
                    max_iterations=max_iterations, scaled=scaled)
                break
            except LMISolverError as error:
                first_error = first_error or error
        if solved is not None:
            sol, eigenvalues, k, variables, kappa = solved
            break
        if not fallback:
            raise LMISolverError(f"{first_error}. {_reach_hint(found)}") from first_error
        left_out.append(fallback.pop(0))
    n = plants[0][0].shape[0]
    if reduction is not None:
        w_r, left = reduction
        variables.update(P_coordinates=w_r, modes_left=np.array(left))
        k = k @ w_r
    poles = np.array([np.linalg.eigvals(a - b @ k) for a, b in full_plants])
    if reduction is not None:
        for i, row in enumerate(poles):
            for reg in regions:
                bad = row[~reg.contains(row)]
                if bad.size:
                    raise LMISolverError(
                        f"state_feedback: designed on the {n} reached modal coordinates, "
                        f"the closed loop of systems[{i}] has a pole at {bad[0]:.4g} "
                        f"outside {_describe(reg, dt)}: the left-out modes "
                        f"{np.round(np.array(left), 4).tolist()} couple back on it; design "
                        "each plant on its own, or on fewer plants")
    if objective == "min_gain":
        variables["kappa"] = float(kappa.value)
    options = [f"dt {dt:g}" if dt is not None else "",
               f"decay {decay}" if decay is not None else "",
               f"gain bound {gain_bound}" if gain_bound is not None else "",
               f"region {region}" if region is not None else "",
               f"input bound {u_max.tolist()} from {len(x0)} initial states" if bounded else "",
               f"objective {objective}" if objective else ""]
    if reduction is not None:
        options.append(f"on {n} of {full_plants[0][0].shape[0]} modal coordinates "
                       f"({len(reduction[1])} modes out of reach left where they are)")
    words = ", ".join(w for w in options if w)
    return LMIResult(gain=k, status=sol.status, solver=sol.solver, iterations=sol.iterations,
                     solve_time=sol.solve_time, objective=sol.objective, variables=variables,
                     lmi_max_eigenvalues=eigenvalues[0], lmi_relative_margins=eigenvalues[1],
                     closed_loop_poles=poles,
                     design=f"state feedback (38) on {len(full_plants)} plant(s)"
                     + (f", {words}" if words else ""))


def _reach_hint(found):
    """Which mode the inputs reach least, in words, for a failed solve (`found`: what
    `_modal_reach` returned for the first plant)."""
    if found is None:
        return "A has repeated, defective eigenvalues: the reach of each mode is undefined"
    lam, reach = found[0], found[1]
    j = int(np.argmin(reach))
    return (f"The inputs reach the mode at {lam[j]:.4g} least (modal input {reach[j]:.1e} "
            "of the best-reached mode's); if it must move, relax the decay or region for "
            "it, raise the gain bound, or leave it out of the design")


def state_feedback(A, B, *, dt=None, decay=None, gain_bound=None, region=None,
                   objective=None, input_bound=None, initial_states=None, solver="clarabel",
                   margin=1e-6, max_iterations=DEFAULT_MAX_ITERATIONS):
    """State-feedback gain k = S P^-1 from the LMI of eq. (38), u = -k x (eq. 37).

    P > 0 and A P - B S + P A^T - S^T B^T < 0 (with ``dt``, the discrete-time
    [[-P, A_c P], [P A_c^T, -P]] < 0), with the options of `robust_state_feedback`
    (decay rate, gain bound, pole regions, minimum gain, input bounds). Without options
    this is the paper's pure feasibility problem, which returns whatever stabilising gain
    the solver stops at (often a tiny one).

    Parameters
    ----------
    A : array_like, shape (n, n)
    B : array_like, shape (n, m)
    dt, decay, gain_bound, region, objective, input_bound, initial_states, solver, margin, max_iterations
        See `robust_state_feedback`.

    Returns
    -------
    LMIResult
        ``gain`` is k (m x n); ``closed_loop_poles`` the eigenvalues of A - B k.

    Examples
    --------
    >>> A = np.array([[0.0, 1.0], [-1.0, 0.0]])
    >>> B = np.array([[0.0], [1.0]])
    >>> res = state_feedback(A, B, decay=0.5, objective="min_gain")
    >>> bool(np.all(res.closed_loop_poles.real < -0.5))
    True
    >>> Ad, Bd = np.array([[1.0, 0.01], [-0.01, 1.0]]), np.array([[0.0], [0.01]])
    >>> res = state_feedback(Ad, Bd, dt=0.01, decay=0.5)
    >>> bool(np.all(np.abs(res.closed_loop_poles) < np.exp(-0.5 * 0.01)))
    True
    """
    result = robust_state_feedback([plant_matrices((A, B))], dt=dt, decay=decay,
                                   gain_bound=gain_bound, region=region, objective=objective,
                                   input_bound=input_bound, initial_states=initial_states,
                                   solver=solver, margin=margin, max_iterations=max_iterations)
    result.closed_loop_poles = result.closed_loop_poles[0]
    return result


@dataclass(kw_only=True)
class HinfResult(LMIResult):
    """An H-infinity state-feedback gain and its bound.

    Attributes
    ----------
    gamma : float
        The verified bound: the LMI of the bounded real lemma holds at the returned point
        with this gamma, so ||T_zw||_inf < gamma.
    closed_loop_norm : float
        ||T_zw||_inf of the closed loop with the returned gain, computed independently
        by a frequency sweep refined at its peak.
    """

    gamma: float
    closed_loop_norm: float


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
    dt = _sample_time(dt)
    a = _check_matrix("A", A)
    n = a.shape[0]
    if n == 0 or a.shape != (n, n):
        raise ValueError(f"A must be square with at least one state, got shape {a.shape}")
    bw = _check_matrix("Bw", Bw)
    bu = _check_matrix("Bu", Bu)
    cz = _check_matrix("Cz", Cz)
    for name, mat in (("Bw", bw), ("Bu", bu)):
        if mat.shape[0] != n:
            raise ValueError(f"{name} must have {n} rows like A, got shape {mat.shape}")
    if cz.shape[1] != n:
        raise ValueError(f"Cz must have {n} columns like A, got shape {cz.shape}")
    q_out, m, p_in = cz.shape[0], bu.shape[1], bw.shape[1]
    dzu = np.zeros((q_out, m)) if Dzu is None else _check_matrix("Dzu", Dzu, (q_out, m))
    dzw = np.zeros((q_out, p_in)) if Dzw is None else _check_matrix("Dzw", Dzw, (q_out, p_in))
    margin = _positive("margin", margin)
    max_iterations = _check_iterations(max_iterations)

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
    acq = a * qv - bu * y
    ccq = cz * qv - dzu * y

    bwc, dzwc = picos.Constant(bw), picos.Constant(dzw)

    def brl(g):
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
            eigenvalues = _verify(check, "hinf_state_feedback", {})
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


# -- baselines with the same call shape ----------------------------------------------------

def place_gain(A, B, poles):
    """Fast-subsystem baseline: k from `control.place`, so that eig(A - B k) = poles.

    Returns
    -------
    GainResult
        ``closed_loop_poles`` recomputed.

    Examples
    --------
    >>> A = np.array([[0.0, 1.0], [-1.0, 0.0]])
    >>> B = np.array([[0.0], [1.0]])
    >>> np.sort(place_gain(A, B, [-1, -2]).closed_loop_poles.real).round(6)
    array([-2., -1.])
    """
    a, b = plant_matrices((A, B))
    poles = np.asarray(poles, dtype=complex).ravel()
    if poles.size != a.shape[0]:
        raise ValueError(f"poles must have {a.shape[0]} entries, got {poles.size}")
    start = time.perf_counter()
    k = np.asarray(ct.place(a, b, poles))
    elapsed = time.perf_counter() - start
    return GainResult(gain=k, solver="control.place", solve_time=elapsed,
                      closed_loop_poles=np.linalg.eigvals(a - b @ k), design="pole placement")


def lqr_gain(A, B, Q=None, R=None, *, dt=None):
    """Fast-subsystem baseline: k from `control.lqr` (identity weights by default), or
    with ``dt`` (the sample time of a discrete-time (A, B)) from `control.dlqr`.

    Returns
    -------
    GainResult
        The Riccati solution is in ``variables["X"]``.

    Examples
    --------
    >>> A = np.array([[0.0, 1.0], [0.0, 0.0]])
    >>> B = np.array([[0.0], [1.0]])
    >>> lqr_gain(A, B).gain.round(3)  # k = [1, sqrt(3)] for identity weights
    array([[1.   , 1.732]])
    """
    a, b = plant_matrices((A, B))
    q = np.eye(a.shape[0]) if Q is None else _check_matrix("Q", Q, a.shape)
    r = np.eye(b.shape[1]) if R is None else _check_matrix("R", R, (b.shape[1],) * 2)
    if dt is not None:
        dt = check_real("dt", dt)
        if dt <= 0:
            raise ValueError(f"dt must be a positive sample time (s), got {dt!r}")
    start = time.perf_counter()
    k, x, poles = (ct.lqr if dt is None else ct.dlqr)(a, b, q, r)
    elapsed = time.perf_counter() - start
    return GainResult(gain=np.asarray(k), solver="control.lqr" if dt is None else "control.dlqr",
                      solve_time=elapsed,
                      variables={"X": np.asarray(x)},
                      closed_loop_poles=np.linalg.eigvals(a - b @ np.asarray(k)), design="LQR")


def pole_placement(A, B, poles):
    """Deprecated alias of `place_gain` (0.1 name; removed in 0.3).

    Examples
    --------
    >>> import warnings
    >>> with warnings.catch_warnings(record=True):
    ...     res = pole_placement([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]], [-1, -2])
    >>> res.solver
    'control.place'
    """
    warnings.warn("tlfmctl.lmi.pole_placement is deprecated: use tlfmctl.lmi.place_gain",
                  DeprecationWarning, stacklevel=2)
    return place_gain(A, B, poles)


def lqr(A, B, Q=None, R=None):
    """Deprecated alias of `lqr_gain` (0.1 name, which shadowed `control.lqr` with another
    signature and return; removed in 0.3).

    Examples
    --------
    >>> import warnings
    >>> with warnings.catch_warnings(record=True):
    ...     res = lqr([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]])
    >>> res.solver
    'control.lqr'
    """
    warnings.warn("tlfmctl.lmi.lqr is deprecated: use tlfmctl.lmi.lqr_gain (control.lqr "
                  "returns (K, S, E); this returns a GainResult)", DeprecationWarning,
                  stacklevel=2)
    return lqr_gain(A, B, Q, R)
