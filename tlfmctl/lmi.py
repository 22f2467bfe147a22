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
import scipy.sparse as sp

__all__ = ["LMIError", "LMIInfeasibleError", "LMISolverError", "UnsupportedProblemError",
           "GainResult", "LMIResult", "BridgeSolution", "solve_clarabel", "solve",
           "plant_matrices", "HalfPlane", "Disk", "Sector", "sliding_surface",
           "state_feedback", "robust_state_feedback", "place_gain", "lqr_gain",
           "pole_placement", "lqr"]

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
    """What a solve returned: status, iterations, time (s), objective, primal vector."""

    status: str
    iterations: int
    solve_time: float
    objective: float | None
    x: np.ndarray
    solver: str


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
    return BridgeSolution(status=status, iterations=int(result.iterations),
                          solve_time=elapsed, objective=objective, x=x, solver="clarabel")


def _solve_cvxopt(problem, max_iterations, tolerance, verbose):
    start = time.perf_counter()
    try:
        solution = problem.solve(solver="cvxopt", max_iterations=int(max_iterations),
                                 verbosity=1 if verbose else 0, rel_prim_fsb_tol=tolerance,
                                 rel_dual_fsb_tol=tolerance, primals=None,
                                 abs_ipm_opt_tol=tolerance, rel_ipm_opt_tol=tolerance)
    except (picos.SolutionFailure, ArithmeticError, ValueError) as error:
        # CVXOPT signals numerical breakdown by raising (ZeroDivisionError, ValueError
        # "Rank(A) < p"), not by a status: report it as a failed solve.
        raise LMISolverError(f"CVXOPT through PICOS failed: {type(error).__name__}: "
                             f"{error}") from error
    elapsed = time.perf_counter() - start
    info = solution.info.get("cvxopt_sol", {}) if isinstance(solution.info, dict) else {}
    status = str(info.get("status", solution.claimedStatus))
    objective = None
    if problem.objective.function is not None and solution.primalStatus == "optimal":
        objective = float(problem.objective.function.value)
    return BridgeSolution(status=status, iterations=int(info.get("iterations", -1)),
                          solve_time=elapsed, objective=objective, x=np.zeros(0),
                          solver="cvxopt")


_SUCCESS = {"clarabel": ("Solved", "AlmostSolved"), "cvxopt": ("optimal",)}
_INFEASIBLE = {"clarabel": ("PrimalInfeasible", "AlmostPrimalInfeasible"),
               "cvxopt": ("primal infeasible",)}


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
        raise LMIInfeasibleError(
            f"the LMIs are infeasible: {solver} status {result.status!r} after "
            f"{result.iterations} iterations")
    if result.status not in _SUCCESS[solver]:
        raise LMISolverError(
            f"{solver} did not solve the LMIs: status {result.status!r} after "
            f"{result.iterations} iterations (cap {max_iterations})")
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
        For every LMI written F <= 0, the largest eigenvalue of F at the returned point,
        recomputed here: negative means satisfied strictly.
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

    @property
    def margin(self):
        """The verified margin: minus the largest LMI eigenvalue (positive when strict)."""
        if not self.lmi_max_eigenvalues:
            return float("nan")
        return -max(self.lmi_max_eigenvalues.values())

    def __repr__(self):
        return (f"LMIResult({self.design}: status={self.status!r}, solver={self.solver!r}, "
                f"iterations={self.iterations}, solve_time={self.solve_time * 1e3:.1f} ms, "
                f"margin={self.margin:.3g}, gain shape={self.gain.shape})")


def _verify(strict, result_name, bounds=None, tolerance=1e-7):
    """Largest eigenvalue of each LMI at the current variable values.

    `strict` maps names to F that must be negative definite (the paper's "< 0"): the
    largest eigenvalue must be negative. `bounds` maps names to G <= 0 (normalisations
    such as X >= I), allowed `tolerance` relative to the size of G. Raises
    `LMISolverError` on a violation; returns the eigenvalues of the strict ones.
    """
    eigenvalues = {}
    for name, expr in list(strict.items()) + list((bounds or {}).items()):
        value = np.atleast_2d(np.array(expr.value, dtype=float))
        worst = float(np.linalg.eigvalsh(0.5 * (value + value.T)).max())
        allowed = 0.0 if name in strict else tolerance * max(1.0, np.abs(value).max())
        if not worst < allowed or not np.isfinite(worst):
            raise LMISolverError(
                f"{result_name}: the solver's point violates LMI {name}: largest "
                f"eigenvalue {worst:.3g} is not below {allowed:.3g}")
        if name in strict:
            eigenvalues[name] = worst
    return eigenvalues


def _solve_and_verify(problem, strict, bounds, margin, solver, max_iterations, name):
    """Pose strict LMIs F < 0 as F <= -margin I and bounds G <= 0, solve, and re-check
    them at the returned point (`_verify`). Returns the solve and the strict LMIs'
    largest eigenvalues."""
    for expr in strict.values():
        problem.add_constraint(expr << -margin * np.eye(expr.shape[0]))
    for expr in bounds.values():
        problem.add_constraint(expr << 0)
    sol = solve(problem, solver, max_iterations=max_iterations)
    return sol, _verify(strict, name, bounds)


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
    alpha_m = np.asarray(alpha, dtype=float)
    if alpha_m.ndim == 0:
        if not np.isfinite(alpha_m) or alpha_m <= 0:
            raise ValueError(f"alpha must be positive and finite, got {alpha!r}")
        alpha_m = float(alpha_m) * np.eye(2)
    alpha_m = _check_matrix("alpha", alpha_m, (2, 2))
    if not np.allclose(alpha_m, alpha_m.T) or np.linalg.eigvalsh(alpha_m).min() <= 0:
        raise ValueError(f"alpha must be symmetric positive definite, got {alpha!r}")

    a11, a12 = np.zeros((2, 2)), np.eye(2)
    problem = picos.Problem()
    x = picos.SymmetricVariable("X", 2)
    y = (picos.SymmetricVariable("Y", 2) if objective == "min_trace"
         else picos.RealVariable("Y", (2, 2)))
    q = ((a11 * x - a12 * y + x * a11.T - y.T * a12.T) & x) // (x & -alpha_m)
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
    yv = np.array(y.value, dtype=float)
    lam = yv @ np.linalg.inv(xv)
    return LMIResult(gain=lam, status=sol.status, solver=sol.solver,
                     iterations=sol.iterations, solve_time=sol.solve_time,
                     objective=sol.objective, variables={"X": xv, "Y": yv},
                     lmi_max_eigenvalues=eigenvalues,
                     closed_loop_poles=np.linalg.eigvals(a11 - a12 @ lam),
                     design=f"sliding surface (27), objective {objective!r}")


# -- eq. (38) and regional pole placement --------------------------------------------------

@dataclass(frozen=True)
class HalfPlane:
    """The region Re(z) < max_real (Chilali & Gahinet 1996): decay rate -max_real."""

    max_real: float

    def lmi(self, p, acp):
        return acp + acp.T - 2 * self.max_real * p

    def contains(self, poles):
        return np.real(poles) < self.max_real


@dataclass(frozen=True)
class Disk:
    """The disk abs(z - center) < radius, center real (Chilali & Gahinet 1996): bounds the
    poles' speed, and so the gain and the bandwidth."""

    center: float
    radius: float

    def lmi(self, p, acp):
        return ((-self.radius * p) & (acp - self.center * p)) // (
            (acp.T - self.center * p) & (-self.radius * p))

    def contains(self, poles):
        return np.abs(poles - self.center) < self.radius


@dataclass(frozen=True)
class Sector:
    """The conic sector abs(Im z) < -Re z tan(theta), cos(theta) = min_damping: every pole
    has damping ratio at least min_damping (Chilali & Gahinet 1996)."""

    min_damping: float

    def lmi(self, p, acp):
        theta = np.arccos(self.min_damping)
        s, c = np.sin(theta), np.cos(theta)
        return ((s * (acp + acp.T)) & (c * (acp - acp.T))) // (
            (c * (acp.T - acp)) & (s * (acp + acp.T)))

    def contains(self, poles):
        tan = np.tan(np.arccos(self.min_damping))
        return -np.real(poles) * tan > np.abs(np.imag(poles))


def _regions(decay, region):
    regions = []
    if decay is not None:
        if not np.isfinite(decay) or decay < 0:
            raise ValueError(f"decay must be non-negative and finite, got {decay!r}")
        regions.append(HalfPlane(-float(decay)))
    if region is not None:
        items = region if isinstance(region, (list, tuple)) else [region]
        for item in items:
            if not isinstance(item, (HalfPlane, Disk, Sector)):
                raise ValueError(f"region must be HalfPlane, Disk, Sector or a list of "
                                 f"them, got {item!r}")
            if isinstance(item, Disk) and not item.radius > 0:
                raise ValueError(f"Disk radius must be positive, got {item.radius!r}")
            if isinstance(item, Sector) and not 0 < item.min_damping < 1:
                raise ValueError(f"Sector min_damping must be in (0, 1), got "
                                 f"{item.min_damping!r}")
            regions.append(item)
    return regions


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


def robust_state_feedback(systems, *, decay=None, gain_bound=None, region=None,
                          objective=None, solver="clarabel", margin=1e-6,
                          max_iterations=DEFAULT_MAX_ITERATIONS):
    """One state-feedback gain k = S P^-1 for several plants, with one P (eq. 38).

    For every plant (A_i, B_i): A_i P - B_i S + P A_i^T - S^T B_i^T < 0, which makes
    V = x^T P^-1 x a common Lyapunov function of all closed loops A_i - B_i k. Options:

    - ``decay``: all poles in Re z < -decay (half-plane region).
    - ``region``: `HalfPlane`, `Disk`, `Sector` or a list of them (Chilali & Gahinet
      1996): L (x) P + M (x) (A_c P) + M^T (x) (A_c P)^T < 0 for each region.
    - ``gain_bound``: ||S||_2 <= gain_bound with P >= I, so ||k||_2 <= gain_bound.
    - ``objective="min_gain"``: minimise that bound (the smallest gain that meets the
      rest); otherwise the design is a feasibility problem.

    (38) is homogeneous in (P, S): P >= I fixes the scale without loss of generality, and
    the strict inequalities are posed as <= -margin I.

    Parameters
    ----------
    systems : sequence of StateSpace or (A, B)
    decay, gain_bound : float, optional
    region : region or list of regions, optional
    objective : {None, "min_gain"}
    solver : {"clarabel", "cvxopt"}
    margin : float
    max_iterations : int

    Returns
    -------
    LMIResult
        ``gain`` is k (m x n); ``closed_loop_poles`` has one row per plant.

    Raises
    ------
    ValueError
        For malformed plants or options.
    LMIInfeasibleError, LMISolverError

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
    if isinstance(systems, ct.StateSpace) or (isinstance(systems, tuple) and len(systems) == 2
                                              and np.ndim(systems[0]) == 2):
        raise ValueError("systems must be a sequence of plants; use state_feedback(A, B) "
                         "for one")
    plants = [plant_matrices(s, i) for i, s in enumerate(systems)]
    if not plants:
        raise ValueError("systems must hold at least one plant")
    n, m = plants[0][1].shape
    for i, (_, b) in enumerate(plants):
        if b.shape != (n, m):
            raise ValueError(f"systems[{i}] has B of shape {b.shape}, expected {(n, m)}")
    if gain_bound is not None and (not np.isfinite(gain_bound) or gain_bound <= 0):
        raise ValueError(f"gain_bound must be positive and finite, got {gain_bound!r}")
    regions = _regions(decay, region)

    problem = picos.Problem()
    p = picos.SymmetricVariable("P", n)
    s = picos.RealVariable("S", (m, n))
    strict = {}
    bounds = {"P >= I": np.eye(n) - p}
    for i, (a, b) in enumerate(plants):
        acp = a * p - b * s
        tag = "" if len(plants) == 1 else f"[{i}]"
        strict[f"(38){tag}"] = acp + acp.T
        for reg in regions:
            strict[f"{reg}{tag}"] = reg.lmi(p, acp)
    kappa = None
    if gain_bound is not None or objective == "min_gain":
        kappa = picos.RealVariable("kappa") if objective == "min_gain" else float(gain_bound)
        bounds["||S|| <= kappa"] = -((kappa * np.eye(m) & s) // (s.T & kappa * np.eye(n)))
        if objective == "min_gain":
            problem.set_objective("min", kappa)
            if gain_bound is not None:
                problem.add_constraint(kappa <= float(gain_bound))
    sol, eigenvalues = _solve_and_verify(problem, strict, bounds, margin, solver,
                                         max_iterations, "state_feedback")
    pv = np.array(p.value, dtype=float)
    sv = np.atleast_2d(np.array(s.value, dtype=float)).reshape(m, n)
    k = np.linalg.solve(pv.T, sv.T).T
    poles = np.array([np.linalg.eigvals(a - b @ k) for a, b in plants])
    variables = {"P": pv, "S": sv}
    if objective == "min_gain":
        variables["kappa"] = float(kappa.value)
    options = [f"decay {decay}" if decay is not None else "",
               f"gain bound {gain_bound}" if gain_bound is not None else "",
               f"region {region}" if region is not None else "",
               f"objective {objective}" if objective else ""]
    words = ", ".join(w for w in options if w)
    return LMIResult(gain=k, status=sol.status, solver=sol.solver, iterations=sol.iterations,
                     solve_time=sol.solve_time, objective=sol.objective, variables=variables,
                     lmi_max_eigenvalues=eigenvalues, closed_loop_poles=poles,
                     design=f"state feedback (38) on {len(plants)} plant(s)"
                     + (f", {words}" if words else ""))


def state_feedback(A, B, *, decay=None, gain_bound=None, region=None, objective=None,
                   solver="clarabel", margin=1e-6, max_iterations=DEFAULT_MAX_ITERATIONS):
    """State-feedback gain k = S P^-1 from the LMI of eq. (38), u = -k x (eq. 37).

    P > 0 and A P - B S + P A^T - S^T B^T < 0, with the options of
    `robust_state_feedback` (decay rate, gain bound, pole regions, minimum gain). Without
    options this is the paper's pure feasibility problem, which returns whatever
    stabilising gain the solver stops at (often a tiny one).

    Parameters
    ----------
    A : array_like, shape (n, n)
    B : array_like, shape (n, m)
    decay, gain_bound, region, objective, solver, margin, max_iterations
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
    """
    result = robust_state_feedback([plant_matrices((A, B))], decay=decay, gain_bound=gain_bound,
                                   region=region, objective=objective, solver=solver,
                                   margin=margin, max_iterations=max_iterations)
    result.closed_loop_poles = result.closed_loop_poles[0]
    return result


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


def lqr_gain(A, B, Q=None, R=None):
    """Fast-subsystem baseline: k from `control.lqr` (identity weights by default).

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
    start = time.perf_counter()
    k, x, poles = ct.lqr(a, b, q, r)
    elapsed = time.perf_counter() - start
    return GainResult(gain=np.asarray(k), solver="control.lqr", solve_time=elapsed,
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
