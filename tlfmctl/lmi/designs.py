"""The paper's LMIs: the sliding surface (27) and the robust state feedback (38), with
regional pole placement, gain and input bounds."""

from __future__ import annotations

import control as ct
import numpy as np
import picos
import scipy.linalg

from .plants import (check_initial_states, check_input_bound, check_iterations,
                     check_matrix, check_positive, check_sample_time, plant_matrices)
from .regions import design_regions, describe_region, region_speed, scaled_region
from .results import LMIResult
from .solver import (DEFAULT_MAX_ITERATIONS, LMIInfeasibleError, LMISolverError,
                     solve_and_verify)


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
        alpha_m = check_positive("alpha", alpha) * np.eye(2)
    else:
        alpha_m = alpha
    alpha_m = check_matrix("alpha", alpha_m, (2, 2))
    if not np.allclose(alpha_m, alpha_m.T) or np.linalg.eigvalsh(alpha_m).min() <= 0:
        raise ValueError(f"alpha must be symmetric positive definite, got {alpha!r}")

    margin = check_positive("margin", margin)
    max_iterations = check_iterations(max_iterations)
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
    sol, eigenvalues = solve_and_verify(problem, strict, bounds, margin, solver,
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
            f"{REACH_RATIO:g}) and outside region {describe_region(reg, dt)}: no gain of "
            f"reasonable size can move it there. {hint}"
            + ("" if unstable else ", or give the mode more damping (it is left to its "
               "own otherwise)"))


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
                         max(region_speed(reg) for reg in regions), 1e-12)
        _, (scale, _) = scipy.linalg.matrix_balance(plants[0][0], permute=False,
                                                    separate=True)
        scale = np.asarray(scale, dtype=float)
        columns = np.linalg.norm(plants[0][1] / scale[:, None], axis=0)
        beta = np.where(columns > 0, omega0 / np.where(columns > 0, columns, 1.0), 1.0)
    # x = T x_b (T = diag(scale)), u = diag(beta) u_b, time / omega0
    work = [((a * scale) / scale[:, None] / omega0, b * beta / scale[:, None] / omega0)
            for a, b in plants]
    work_regions = [scaled_region(reg, omega0) for reg in regions]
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
            name = f"{describe_region(original, dt)}{tag}"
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
    sol, eigenvalues = solve_and_verify(problem, synth, bounds, margin, solver,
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
    - ``objective="min_gain"``: minimise that bound kappa, the smallest the LMI can
      certify with P >= I, not the smallest gain that meets the rest (see
      `tlfmctl.studies.fast_design_family`); otherwise a feasibility problem.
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
    plants, dt = _checked_plants(systems, dt)
    n, m = plants[0][1].shape
    margin = check_positive("margin", margin)
    max_iterations = check_iterations(max_iterations)
    if gain_bound is not None:
        gain_bound = check_positive("gain_bound", gain_bound)
    regions = design_regions(decay, region, dt)
    bounds_in = _checked_input_bound(input_bound, initial_states, gain_bound, objective, n, m)
    found, left_out, fallback = _reach_plan(plants, regions, dt)
    k, sol, eigenvalues, variables, kappa, reduction = _solve_reduced(
        plants, regions, dt, found, left_out, fallback, gain_bound=gain_bound,
        objective=objective, bounds_in=bounds_in, margin=margin, solver=solver,
        max_iterations=max_iterations)
    poles = np.array([np.linalg.eigvals(a - b @ k) for a, b in plants])
    if reduction is not None:
        _check_left_out_poles(poles, regions, dt, *reduction)
    if objective == "min_gain":
        variables["kappa"] = float(kappa.value)
    options = [f"dt {dt:g}" if dt is not None else "",
               f"decay {decay}" if decay is not None else "",
               f"gain bound {gain_bound}" if gain_bound is not None else "",
               f"region {region}" if region is not None else "",
               (f"input bound {bounds_in[0].tolist()} from {len(bounds_in[1])} initial states"
                if bounds_in is not None else ""),
               f"objective {objective}" if objective else ""]
    if reduction is not None:
        options.append(f"on {reduction[0].shape[0]} of {n} modal coordinates "
                       f"({len(reduction[1])} modes out of reach left where they are)")
    words = ", ".join(w for w in options if w)
    return LMIResult(gain=k, status=sol.status, solver=sol.solver, iterations=sol.iterations,
                     solve_time=sol.solve_time, objective=sol.objective, variables=variables,
                     lmi_max_eigenvalues=eigenvalues[0], lmi_relative_margins=eigenvalues[1],
                     closed_loop_poles=poles,
                     design=f"state feedback (38) on {len(plants)} plant(s)"
                     + (f", {words}" if words else ""))


def _checked_plants(systems, dt):
    """`robust_state_feedback`'s plants as (A, B) pairs of one shape, and their sample
    time: `dt`, or the one the sampled `StateSpace` plants carry; a mix of timebases, an
    empty list or a plant no input reaches is refused by name."""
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
    dt = check_sample_time(dt)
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
    return plants, dt


def _checked_input_bound(input_bound, initial_states, gain_bound, objective, n, m):
    """(u_max, x0) of an input-bounded design, checked, or None without `input_bound`."""
    if input_bound is None:
        if initial_states is not None:
            raise ValueError("initial_states is used only with input_bound")
        return None
    if initial_states is None:
        raise ValueError("input_bound needs initial_states: the rows whose convex hull "
                         "the bound must hold from")
    if gain_bound is not None or objective == "min_gain":
        raise ValueError("input_bound cannot be combined with gain_bound or "
                         "objective='min_gain' (the ellipsoid fixes P's scale)")
    return check_input_bound(input_bound, m), check_initial_states(initial_states, n)


def _reach_plan(plants, regions, dt):
    """Which modes of the first plant the design leaves out (`REACH_RATIO`) and which it
    may leave out if the solve fails (`FALLBACK_RATIO`), weakest reached first:
    (`_modal_reach`'s answer or None, left_out, fallback). A mode out of reach outside a
    region asked for is an `LMIInfeasibleError`."""
    found = _modal_reach(*plants[0])
    left_out, fallback = [], []
    if found is not None:
        lam, reach = found[:2]
        for mode in np.argsort(reach):
            reg = _outside(lam[mode], regions)
            if reach[mode] < REACH_RATIO:
                if reg is not None:
                    raise LMIInfeasibleError(
                        _unreached_message(lam[mode], reach[mode], reg, dt))
                left_out.append(mode)
            elif reach[mode] < FALLBACK_RATIO and reg is None:
                fallback.append(mode)
    return found, left_out, fallback


def _solve_reduced(full_plants, regions, dt, found, left_out, fallback, *, bounds_in,
                   **options):
    """(38) solved on the modes not left out, with the fallback's modes left out one at a
    time while it fails: (k on the full state, solution, eigenvalues, variables, kappa,
    reduction), reduction (W_R, left-out eigenvalues) or None.

    Modes the inputs do not reach are left out of the design when they already lie in
    every region: the design is made on the other modes, in the real modal coordinates
    of the first plant (x_R = W_R x), and k = k_R W_R. On that plant the closed loop is
    block triangular, so the left-out modes keep their eigenvalues exactly; on the others
    the coupling is checked by the poles (`_check_left_out_poles`). A feasibility problem
    is tried as posed, then scaled if that fails (a proof of infeasibility,
    LMIInfeasibleError, is not caught: it ends the design); a problem with a gain norm
    only as posed (the norm is not invariant under scaling)."""
    plain = options["gain_bound"] is None and options["objective"] is None
    attempts = (False, True) if plain else (False,)
    left_out, fallback = list(left_out), list(fallback)
    first_error = None
    while True:
        reduction = None
        plants, x0 = full_plants, None if bounds_in is None else bounds_in[1]
        if left_out:
            lam, _, t_modal, w_modal, groups = found
            kept = [c for mode, cols in enumerate(groups) if mode not in left_out
                    for c in cols]
            # orthonormal rows for the same subspace, so that ||k|| = ||k_R|| (gain bounds)
            q, r = np.linalg.qr(w_modal[kept].T)
            w_r, t_r = q.T, t_modal[:, kept] @ r.T
            reduction = (w_r, [lam[mode] for mode in left_out])
            plants = [(w_r @ a @ t_r, w_r @ b) for a, b in full_plants]
            x0 = None if x0 is None else x0 @ w_r.T
        for scaled in attempts:
            try:
                sol, eigenvalues, k, variables, kappa = _pose_and_solve(
                    plants, regions, dt, bounds_in=(None if bounds_in is None
                                                    else (bounds_in[0], x0)),
                    scaled=scaled, **options)
            except LMISolverError as error:
                first_error = first_error or error
                continue
            if reduction is not None:
                variables.update(P_coordinates=reduction[0], modes_left=np.array(reduction[1]))
                k = k @ reduction[0]
            return k, sol, eigenvalues, variables, kappa, reduction
        if not fallback:
            raise LMISolverError(f"{first_error}. {_reach_hint(found)}") from first_error
        left_out.append(fallback.pop(0))


def _check_left_out_poles(poles, regions, dt, w_r, left):
    """An `LMISolverError` when a plant's closed loop, designed on the reached modes
    `w_r`, has a pole outside a region: the left-out modes `left` couple back on it."""
    for i, row in enumerate(poles):
        for reg in regions:
            bad = row[~reg.contains(row)]
            if bad.size:
                raise LMISolverError(
                    f"state_feedback: designed on the {w_r.shape[0]} reached modal "
                    f"coordinates, the closed loop of systems[{i}] has a pole at "
                    f"{bad[0]:.4g} outside {describe_region(reg, dt)}: the left-out modes "
                    f"{np.round(np.array(left), 4).tolist()} couple back on it; design "
                    "each plant on its own, or on fewer plants")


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
