"""The PICOS -> Clarabel bridge, the errors of a solve, and the check of a solver's point
(`solve`, `solve_and_verify`)."""

from __future__ import annotations

import time
from dataclasses import dataclass

import clarabel
import numpy as np
import picos
import scipy.sparse as sp

from ..workers import one_blas_thread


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


def verify_lmis(strict, result_name, bounds=None, tolerance=1e-7):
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


def solve_and_verify(problem, strict, bounds, margin, solver, max_iterations, name,
                      check=None):
    """Pose strict LMIs F < 0 as F <= -margin I and bounds G <= 0, solve, and re-check
    at the returned point (`verify_lmis`) the LMIs `check` (default: `strict` themselves; a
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
            checked = verify_lmis(strict if check is None else check, name, bounds)
        except LMISolverError:
            raise error from None
        last.status = f"{last.status} (point verified)"
        return last, checked
    return sol, verify_lmis(strict if check is None else check, name, bounds)
