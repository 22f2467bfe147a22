"""Identification from measured runs: `fit`, its sensitivity, provenance and the identified
arm (`identified_params`)."""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np

from ..closedloop import SimulationDiverged
from ..params import IDENTIFIED_PARAMS, TLFMParams, check_count, check_instance, check_real
from .quanser import check_feedback
from .replays import replay, replay_batch
from .runs import COLUMNS, FIT_COLUMNS, RigRun


FIT_PARAMETERS = {
    "rigidity_scale_1": ("flexural_rigidity", 0, "scale", (0.2, 1.5)),
    "rigidity_scale_2": ("flexural_rigidity", 1, "scale", (0.2, 1.5)),
    "modal_damping": ("modal_damping", None, "value", (0.002, 0.3)),
    "joint_damping_1": ("joint_damping", 0, "value", (0.0, 5.0)),
    "joint_damping_2": ("joint_damping", 1, "value", (0.0, 2.0)),
    "joint_coulomb_1": ("joint_coulomb", 0, "value", (0.0, 2.0)),
    "joint_coulomb_2": ("joint_coulomb", 1, "value", (0.0, 1.0)),
    "torque_scale_1": ("drive_efficiency", 0, "scale", (0.1, 1.5)),
    "torque_scale_2": ("drive_efficiency", 1, "scale", (0.1, 1.5)),
    "hub_inertia_scale_1": ("hub_inertia", 0, "scale", (0.3, 5.0)),
    "hub_inertia_scale_2": ("hub_inertia", 1, "scale", (0.3, 5.0)),
    "gauge_gain_1": ("gauge_gain", 0, "value", (0.3, 3.0)),
    "gauge_gain_2": ("gauge_gain", 1, "value", (0.3, 3.0)),
}
"""What `fit` can estimate: name -> (TLFMParams field, link index or None, "scale" (a
factor on the base's value) or "value" (the field itself), bounds). The hub inertias are
the alternative to the torque scales (one run cannot tell a weaker drive from a heavier
one), so `DEFAULT_FIT` leaves them out."""


DEFAULT_FIT = tuple(n for n in FIT_PARAMETERS if not n.startswith("hub_inertia"))
"""What `fit` estimates by default: stiffnesses, modal damping, joint friction, torque
scales and gauge gains."""


FIT_STEP = 0.05
"""Relative step of `fit` 's central differences. The encoders' counts make the replay a
step function of the parameters at the finest scale (a 1e-6 change of one parameter moves
joint 2's current command by up to 1 % of its spread, where a count flips), so 2 % central
steps measure that and stop a synthetic fit's torque scale 2 4 % off its truth; 5 % steps
land each of the eleven parameters within 0.6 % of it (the forward 5 % steps of before
landed within 3 %: their O(step) error). Until 2026-12-21 a 1e-6 change moved the
misfits by a whole spread: the stepper's chaos, not the arm's (`ROSENBROCK_STEP`)."""


HAND_CALIBRATION = {"rigidity_scale_1": 0.5, "rigidity_scale_2": 0.8, "modal_damping": 0.05,
                    "joint_damping_1": 0.85, "joint_damping_2": 0.18,
                    "joint_coulomb_1": 0.43, "joint_coulomb_2": 0.18,
                    "torque_scale_1": 0.46, "torque_scale_2": 0.71}
"""The hand calibration of the shipped run (rig-data README), `fit`'s default start (the
gauges start at Quanser's calibration, gain 1)."""


def check_parameters(names):
    """`names` as a list when each is a name of `FIT_PARAMETERS`, or a ValueError naming
    the first that is not."""
    names = list(names)
    for name in names:
        if name not in FIT_PARAMETERS:
            raise ValueError(f"unknown parameter {name!r}; known: {list(FIT_PARAMETERS)}")
    return names


def apply_parameters(base, values):
    """`base` (TLFMParams) with the parameters of `FIT_PARAMETERS` set to `values`: a
    "scale" multiplies `base` 's own value (so scales are relative to the base, the
    datasheet arm in `fit` by default), a "value" replaces it.

    Examples
    --------
    >>> p = apply_parameters(TLFMParams(), {"rigidity_scale_2": 0.5, "joint_coulomb_1": 0.4})
    >>> round(p.flexural_rigidity[1] / TLFMParams().flexural_rigidity[1], 3), p.joint_coulomb
    (0.5, (0.4, 0.0))
    """
    check_instance("base", base, TLFMParams)
    values = dict(values)
    check_parameters(values)
    changes = {}
    for name, value in values.items():
        field, index, kind, _ = FIT_PARAMETERS[name]
        value = check_real(name, value)
        current = changes.get(field, getattr(base, field))
        start = getattr(base, field)
        if index is None:
            changes[field] = value * start if kind == "scale" else value
        else:
            pair = list(current)
            pair[index] = value * start[index] if kind == "scale" else value
            changes[field] = tuple(pair)
    return base.replace(**changes)


@dataclasses.dataclass
class FitResult:
    """What `fit` found.

    Attributes
    ----------
    values : dict
        The estimated parameters (`FIT_PARAMETERS` names).
    params : TLFMParams
        The base parameters with them applied.
    start : dict
    fit_before, fit_after : list of dict
        Per run, NRMSE fit (%) per column of `FIT_COLUMNS` at the start and at the end.
    std : dict
        One-sigma uncertainty of each parameter from the Jacobian at the optimum,
        s^2 (J^T J)^-1 with s^2 the residual variance: a sensitivity, optimistic because
        the residuals are correlated in time.
    correlation : ndarray
        The parameters' correlation matrix (same order as `values`).
    inseparable : list of (str, str, float)
        Pairs whose estimates correlate beyond 0.95 in magnitude: the data cannot tell
        them apart.
    cost : float
        Half the sum of squared residuals, each column normalised by its spread.
    nfev : int
    seconds : float
    message : str
    """

    values: dict
    params: TLFMParams
    start: dict
    fit_before: list
    fit_after: list
    std: dict
    correlation: np.ndarray
    inseparable: list
    cost: float
    nfev: int
    seconds: float
    message: str

    def table(self):
        """Rows (column, before, after) of the first run's fit, for printing."""
        return [(c, self.fit_before[0][c], self.fit_after[0][c]) for c in FIT_COLUMNS]


def run_feedbacks(runs, feedback):
    """The loop that produced each of `runs` (a list): `feedback` is one of "full" and
    "partial" for all of them, or a sequence of them, one per run.

    Examples
    --------
    >>> from tlfmctl.rig import load_run
    >>> run = load_run("quanser_2dsfl_fsf")
    >>> run_feedbacks([run, run], ("full", "partial"))
    ['full', 'partial']
    """
    if isinstance(feedback, str):
        return [check_feedback(feedback)] * len(runs)
    try:
        given = list(feedback)
    except TypeError:
        given = None
    if given is None or len(given) != len(runs):
        raise ValueError(f"feedback must be 'full' or 'partial', or one of them per run "
                         f"({len(runs)} runs), got {feedback!r}")
    return [check_feedback(f) for f in given]


def _residuals(runs, base, names, v, n_modes, feedbacks, columns=FIT_COLUMNS):
    return _batch_residuals(runs, base, names, [v], n_modes, feedbacks, columns)[0]


def _batch_residuals(runs, base, names, vs, n_modes, feedbacks, columns=FIT_COLUMNS):
    """The fit's residual vector at each parameter vector of `vs` (None where a replay
    diverges), every run replayed under its own loop (`feedbacks`, one per run) for all
    of them in one batch (`replay_batch`)."""
    params = [apply_parameters(base, dict(zip(names, v))) for v in vs]
    out = [[] for _ in vs]
    for run, feedback in zip(runs, feedbacks):
        spreads = [np.std(run[c]) or 1.0 for c in columns]
        for i, sim in enumerate(replay_batch(run, params, n_modes=n_modes,
                                             feedback=feedback)):
            if out[i] is None:
                continue
            if isinstance(sim, SimulationDiverged):
                out[i] = None
                continue
            out[i] += [(sim[c] - run[c]) / (s * math.sqrt(len(run.t)))
                       for c, s in zip(columns, spreads)]
    return [None if r is None else np.concatenate(r) for r in out]


def _points(args):
    """The residuals at a chunk of parameter vectors, one batch."""
    runs, base, names, vs, n_modes, feedbacks, columns = args
    return _batch_residuals(runs, base, names, vs, n_modes, feedbacks, columns)


def _diverged(runs):
    """The residual given to every sample of a diverging replay: 10 spreads, a fit far
    worse than any converging one."""
    return 10.0 / math.sqrt(len(runs[0].t))


def _bounds(names):
    """(lower, upper): the bounds of `FIT_PARAMETERS` for `names`, as arrays."""
    return tuple(np.array([FIT_PARAMETERS[n][3][k] for n in names]) for k in (0, 1))


def _difference_jacobian(mapper, runs, base, names, v, steps, n_modes, feedbacks, columns,
                         chunks=1):
    """Central differences of `_residuals` at v, a column per parameter: parameter j at
    v_j +- steps_j within its bounds (`FIT_PARAMETERS`; one-sided at a bound), the 2 len(v)
    points in `chunks` batches (`replay_batch`) run by ``mapper`` (`map`, or an
    executor's, one chunk per worker)."""
    lower, upper = _bounds(names)
    v = np.asarray(v, dtype=float)
    # (a bound clips one side; a value outside its bounds, as `sensitivity` may
    # take, keeps the other side a step away)
    plus = np.minimum(v + steps, np.maximum(upper, v))
    minus = np.maximum(v - steps, np.minimum(lower, v))
    points = []
    for j in range(len(v)):
        for end in (plus, minus):
            w = v.copy()
            w[j] = end[j]
            points.append(w)
    order = np.array_split(np.arange(len(points)), max(1, min(int(chunks), len(points))))
    tasks = [(runs, base, names, [points[i] for i in part], n_modes, feedbacks, columns)
             for part in order if len(part)]
    size = sum(len(r.t) for r in runs) * len(columns)
    f = [np.full(size, _diverged(runs)) if c is None else c
         for part in mapper(_points, tasks) for c in part]
    return np.stack([(f[2 * j] - f[2 * j + 1]) / (plus[j] - minus[j])
                     for j in range(len(v))], axis=1)


def check_runs(runs):
    """`runs` (a RigRun, or a sequence of them) as a non-empty list, or a ValueError."""
    runs = [runs] if isinstance(runs, RigRun) else list(runs)
    if not runs or not all(isinstance(r, RigRun) for r in runs):
        raise ValueError("runs must be a RigRun or a non-empty list of them")
    return runs


def fit(runs, params=None, *, parameters=DEFAULT_FIT, start=None, n_modes=2,
        feedback="full", columns=FIT_COLUMNS, max_nfev=40, jobs=1, diff_step=FIT_STEP):
    """Identify arm parameters from measured runs by simulation-error least squares.

    Each evaluation replays every run (`replay`: Quanser's loop on the model with the
    run's references) and compares `FIT_COLUMNS`, each normalised by its spread (so the
    cost is the NRMSE's square, summed); `scipy.optimize.least_squares` (trust-region
    reflective, within the bounds of `FIT_PARAMETERS`) moves the parameters, with a
    central-difference Jacobian of relative step `diff_step` (the encoders' counts make
    the cost rough at small steps: `FIT_STEP`), its 2 x len(parameters) points replayed
    as one batch (`replay_batch`), or as `jobs` batches on as many processes.

    Parameters
    ----------
    runs : RigRun or list of RigRun
    params : TLFMParams, optional
        The base the parameters apply to (default the datasheet arm).
    parameters : sequence of str
        Names of `FIT_PARAMETERS`.
    start : dict, optional
        Starting values; default `HAND_CALIBRATION` where it has them, else the base's
        (1 for a scale).
    n_modes : int
    feedback : {"full", "partial"} or sequence of them
        The loop that produced the runs, Quanser's full- or partial-state feedback: one
        for all, or one per run (runs of both loops fitted at once).
    columns : sequence of str
        The columns compared (default `FIT_COLUMNS`). The commanded currents are Quanser's
        law of the readings: on a measured run they weigh the readings' errors through
        its rate filters; on a run without noise (the model's own) every encoder count
        that flips between two nearby arms is a current spike, and the cost has a floor
        there (1e-4 against 1e-7 from the readings on 3.5 s of the shipped run's
        references), so fit such a run on the readings, ``FIT_COLUMNS[:4]``.
    max_nfev : int
        Most least-squares iterations' function evaluations (each replays every run).
    jobs : int
        Processes for the Jacobian's columns.
    diff_step : float

    Returns
    -------
    FitResult
    """
    from scipy.optimize import least_squares

    runs = check_runs(runs)
    base = TLFMParams() if params is None else params
    check_instance("params", base, TLFMParams)
    names = check_parameters(parameters)
    feedbacks = run_feedbacks(runs, feedback)
    columns = list(columns)
    unknown = [c for c in columns if c not in COLUMNS or c == "t_s"]
    if unknown or not columns:
        raise ValueError(f"columns must be names of {list(COLUMNS[1:])}, got {columns!r}")
    start = {} if start is None else dict(start)
    unknown = sorted(set(start) - set(names))
    if unknown:   # a typo would be ignored, and the fit start where the user did not ask
        raise ValueError(f"start names {unknown}, which are not among the parameters "
                         f"fitted: {names}")
    diff_step = check_real("diff_step", diff_step)
    if not 0 < diff_step < 1:
        raise ValueError(f"diff_step must be a relative step in (0, 1), got {diff_step!r}")
    max_nfev, jobs = check_count("max_nfev", max_nfev), check_count("jobs", jobs)
    begin = {**default_start(names, base), **start}
    lower, upper = _bounds(names)
    x0 = np.clip([begin[n] for n in names], lower, upper)
    clock = time.perf_counter()
    state = {}

    def residuals(v):
        key = np.asarray(v, dtype=float).tobytes()
        if state.get("key") == key:       # least_squares asks f(v), then J(v): once
            return state["value"]
        r = _residuals(runs, base, names, v, n_modes, feedbacks, columns)
        if r is None:  # a diverging replay: a fit far worse than any converging one
            r = np.full(state.get("size", sum(len(x.t) for x in runs) * len(columns)),
                        _diverged(runs))
        state.update(size=r.size, key=key, value=r)
        return r

    executor = None
    if jobs > 1:
        from ..workers import process_pool
        executor = process_pool(int(jobs))

    def jacobian(v):
        steps = diff_step * np.maximum(np.abs(v), 1e-2)
        return _difference_jacobian(executor.map if executor else map, runs, base, names,
                                    v, steps, n_modes, feedbacks, columns, chunks=int(jobs))

    try:
        res = least_squares(residuals, x0, jac=jacobian, bounds=(lower, upper),
                            x_scale="jac", max_nfev=int(max_nfev), method="trf")
    finally:
        if executor:
            executor.shutdown()
    values = dict(zip(names, (float(v) for v in res.x)))
    fitted = apply_parameters(base, values)
    before = [replay(r, apply_parameters(base, dict(zip(names, x0))), n_modes=n_modes,
                     feedback=f).nrmse(r) for r, f in zip(runs, feedbacks)]
    after = [replay(r, fitted, n_modes=n_modes, feedback=f).nrmse(r)
             for r, f in zip(runs, feedbacks)]
    # (a diverging replay at the start or the end raises here, naming when)
    sd, corr, pairs = _spread(res.jac, res.fun, names)
    return FitResult(values=values, params=fitted, start=dict(zip(names, map(float, x0))),
                     fit_before=before, fit_after=after, std=sd, correlation=corr,
                     inseparable=pairs, cost=float(res.cost), nfev=int(res.nfev),
                     seconds=time.perf_counter() - clock, message=str(res.message))


SEPARABLE = 0.95
"""Largest magnitude of a correlation between two estimates that still lets the data tell
the parameters apart (`FitResult.inseparable`)."""


def default_start(names, params=None):
    """`fit`'s start for `names`: `HAND_CALIBRATION` where it has them, else the base's
    value (1 for a scale)."""
    base = TLFMParams() if params is None else params
    return {n: HAND_CALIBRATION.get(n, 1.0 if FIT_PARAMETERS[n][2] == "scale" else
                                    _current(base, n)) for n in names}


def _spread(jac, fun, names):
    """One-sigma spreads s^2 (J^T J)^-1, the correlation matrix and the pairs beyond
    `SEPARABLE`, from a residual Jacobian."""
    dof = max(fun.size - len(names), 1)
    s2 = float(fun @ fun) / dof
    with np.errstate(all="ignore"):
        cov = s2 * np.linalg.pinv(jac.T @ jac)
        sd = np.sqrt(np.abs(np.diag(cov)))
        corr = cov / np.outer(sd, sd)
    pairs = [(names[i], names[j], float(corr[i, j])) for i in range(len(names))
             for j in range(i + 1, len(names)) if abs(corr[i, j]) > SEPARABLE]
    return dict(zip(names, map(float, sd))), corr, pairs


def sensitivity(runs, params=None, *, parameters=tuple(FIT_PARAMETERS), n_modes=2,
                feedback="full", jobs=1, diff_step=FIT_STEP):
    """The fit's local picture at `params` without fitting: the residual Jacobian of
    `fit` (central differences, relative step `diff_step`, on `jobs` processes) for
    `parameters` taken as values of `params` (a scale is 1 there), and from it each
    parameter's one-sigma spread, their correlations and the pairs the data cannot
    separate. Default every parameter of `FIT_PARAMETERS`, the hub inertias included;
    `feedback` as in `fit` (one loop for all runs, or one per run).

    Returns
    -------
    dict
        ``names``, ``std`` (dict), ``correlation`` (ndarray), ``inseparable`` (list of
        (name, name, correlation)).
    """
    runs = check_runs(runs)
    base = TLFMParams() if params is None else params
    names = check_parameters(parameters)
    v = np.array([1.0 if FIT_PARAMETERS[n][2] == "scale" else _current(base, n)
                  for n in names])
    feedbacks = run_feedbacks(runs, feedback)
    f0 = _residuals(runs, base, names, v, n_modes, feedbacks)
    if f0 is None:
        raise SimulationDiverged("the replay diverges at the parameters given", 0.0, "state")
    steps = diff_step * np.maximum(np.abs(v), 1e-2)
    options = (runs, base, names, v, steps, n_modes, feedbacks, FIT_COLUMNS)
    if jobs > 1:
        from ..workers import process_pool
        with process_pool(int(jobs)) as pool:
            jac = _difference_jacobian(pool.map, *options, chunks=int(jobs))
    else:
        jac = _difference_jacobian(map, *options)
    sd, corr, pairs = _spread(jac, f0, names)
    return {"names": names, "std": sd, "correlation": corr, "inseparable": pairs}


def _current(base, name):
    field, index, kind, _ = FIT_PARAMETERS[name]
    value = getattr(base, field)
    return float(value if index is None else value[index])


def fit_provenance(result, runs, command):
    """The provenance of a fitted arm, for `TLFMParams.to_file`: the runs it was fitted
    on (name, source, samples, `RigRun.checksum`), the command, and the fit's table
    (values, one-sigma spreads, start, NRMSE fits before and after per run, cost,
    evaluations, the optimiser's message, inseparable pairs).

    Parameters
    ----------
    result : FitResult
    runs : RigRun or sequence of RigRun
    command : str
        What made it, as a user would type it again.

    Returns
    -------
    dict
    """
    if not isinstance(result, FitResult):
        raise ValueError(f"result must be a FitResult, got {type(result).__name__}")
    runs = [runs] if isinstance(runs, RigRun) else list(runs)
    for i, run in enumerate(runs):
        if not isinstance(run, RigRun):
            raise ValueError(f"runs[{i}] must be a RigRun, got {type(run).__name__}")
    return {"command": str(command),
            "runs": [{"name": r.name, "source": r.source, "samples": int(len(r.t)),
                      "sha256": r.checksum} for r in runs],
            "fit": {"values": {k: float(v) for k, v in result.values.items()},
                    "std": {k: float(v) for k, v in result.std.items()},
                    "start": {k: float(v) for k, v in result.start.items()},
                    "fit_before": result.fit_before, "fit_after": result.fit_after,
                    "cost": float(result.cost), "nfev": int(result.nfev),
                    "seconds": float(result.seconds), "message": str(result.message),
                    "inseparable": [[a, b, float(c)] for a, b, c in result.inseparable]}}


def identified_params():
    """The arm identified on the shipped run (`tlfmctl.params.IDENTIFIED_PARAMS`, with the
    command that reproduces it): the datasheet arm with the fitted stiffnesses, modal
    damping, joint friction and torque scales.

    Examples
    --------
    >>> p = identified_params()
    >>> p.joint_coulomb[0] > 0, p.flexural_rigidity[0] < TLFMParams().flexural_rigidity[0]
    (True, True)
    """
    return IDENTIFIED_PARAMS
