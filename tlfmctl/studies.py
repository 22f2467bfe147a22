"""Studies of a design: sweeps over the workspace and payloads, run metrics, Monte Carlo.

A study asks one question of many linearisations or runs: does one gain hold across the
workspace (`workspace_sweep`, on the fast subsystem; `closed_loop_sweep`, on the whole
linearised loop), how well does a run track and how much does it vibrate (`run_metrics`),
how robust is a design over random arms (`monte_carlo`). It composes `tlfmctl.analysis`
(the linear tools) and `tlfmctl.closedloop` (the loop and its simulation), and computes
nothing they do not. Every study takes any `concurrent.futures.Executor` and returns the
same numbers whichever runs it.
"""

from __future__ import annotations

import dataclasses
from concurrent.futures import Executor
from dataclasses import dataclass

import numpy as np
from threadpoolctl import threadpool_limits

from . import lmi
from .analysis import (GainResult, _axes_grid, _control_plot, closed_loop_poles,
                       controllability, loop_margins, state_feedback_margins)
from .closedloop import (SimulationDiverged, design_gains, linearize_loop,
                         loop_at_plant_input, simulate)
from .model import TLFM
from .params import TLFMParams, check_bool, check_real
from .perturbation import epsilon, fast_matrices, quasi_steady_deflection
from .registry import FAST_DAMPING, controller_spec, fast_design_grid

__all__ = ["SweepResult", "workspace_sweep", "closed_loop_sweep", "sweep_plot",
           "metric_fields", "METRIC_FIELDS", "run_metrics", "MONTE_CARLO_RANGES",
           "MonteCarloResult", "monte_carlo", "monte_carlo_plot", "PAPER_TIP_CLAIMS",
           "initial_fast_state", "fast_design_family", "TradeoffResult",
           "fast_design_tradeoff", "tradeoff_plot"]


# -- sweeps over the workspace -----------------------------------------------------------

@dataclass
class SweepResult:
    """A design evaluated over a grid of elbow angles and payload masses.

    Arrays have leading shape (n_payload, n_theta2).

    Attributes
    ----------
    theta2 : ndarray
        Elbow angles (rad).
    payload_mass : ndarray
        Payload masses (kg).
    rank : ndarray of int
        Kalman rank of (A_f, B_f).
    weakest_pbh : ndarray
        Smallest PBH value over the modes.
    poles : ndarray, complex
        Closed-loop poles, last axis the modes.
    max_real : ndarray
        Largest real part of the closed-loop poles (negative = stable).
    min_damping : ndarray
    gain_margin, phase_margin, disk_margin : ndarray
        Per channel, last axis the channel.
    timescale : str
        "fast" or "real", the time unit of poles and frequencies.
    kind : str
        What was linearised: "fast subsystem" (`workspace_sweep`) or "whole loop"
        (`closed_loop_sweep`).
    """

    theta2: np.ndarray
    payload_mass: np.ndarray
    rank: np.ndarray
    weakest_pbh: np.ndarray
    poles: np.ndarray
    max_real: np.ndarray
    min_damping: np.ndarray
    gain_margin: np.ndarray
    phase_margin: np.ndarray
    disk_margin: np.ndarray
    timescale: str = "fast"
    kind: str = "fast subsystem"

    @property
    def stable_everywhere(self):
        return bool(np.all(self.max_real < 0))

    def table(self):
        """Rows of (theta2 deg, payload kg, rank, weakest PBH, max Re, min damping,
        min gain margin, min phase margin, min disk margin) for printing."""
        rows = []
        for p in range(self.payload_mass.size):
            for t in range(self.theta2.size):
                rows.append((np.degrees(self.theta2[t]), self.payload_mass[p],
                             int(self.rank[p, t]), self.weakest_pbh[p, t],
                             self.max_real[p, t], self.min_damping[p, t],
                             self.gain_margin[p, t].min(), self.phase_margin[p, t].min(),
                             self.disk_margin[p, t].min()))
        return rows

    def plot(self, ax=None):
        """Draw with `sweep_plot`."""
        return sweep_plot(self, ax=ax)


def _payloads(arm, payload_mass):
    """Payload masses of a sweep (kg): the arm's own by default, validated."""
    payloads = (np.array([arm.params.payload_mass]) if payload_mass is None
                else np.atleast_1d(np.asarray(payload_mass, dtype=float)))
    if payloads.ndim != 1 or not np.all(np.isfinite(payloads)) or np.any(payloads < 0):
        raise ValueError(f"payload_mass must be non-negative and finite, got {payload_mass!r}")
    return payloads


def _sweep_point(arm, theta2, gain, timescale, damping, margins):
    a, b = fast_matrices(arm, theta2, timescale, damping)
    k = gain(a, b) if callable(gain) else gain
    if isinstance(k, GainResult):
        k = k.gain
    ctrb = controllability(a, b)
    poles = closed_loop_poles(a, b, k)
    if margins:
        mr = state_feedback_margins((a, b), k, points=400)
        gm, pm, dm = mr.gain_margin, mr.phase_margin, mr.disk_margin
    else:
        gm = pm = dm = np.full(b.shape[1], np.nan)
    return ctrb.rank, ctrb.pbh.min(), poles.poles, poles.min_damping, gm, pm, dm


def _sweep_payload(params, n_modes, grid, gain, timescale, damping, margins):
    # one BLAS thread, as in `tlfmctl.simulate`: identical numbers on every executor
    with threadpool_limits(limits=1, user_api="blas"):
        arm = TLFM(params, n_modes)
        return [_sweep_point(arm, t, gain, timescale, damping, margins) for t in grid]


def _workspace_grid(arm, theta2, points):
    """Elbow angles of a sweep (rad): `points` over the arm's +-joint limit by default."""
    if theta2 is None:
        limit = arm.params.joint_limit[1]
        return np.linspace(-limit, limit, points)
    try:
        grid = np.atleast_1d(np.asarray(theta2, dtype=float))
    except (TypeError, ValueError):
        raise ValueError(f"theta2 must be a 1-D array of angles (rad), got {theta2!r}") from None
    if grid.ndim != 1 or grid.size == 0 or not np.all(np.isfinite(grid)):
        raise ValueError(f"theta2 must be a non-empty finite 1-D array (rad), got {theta2!r}")
    return grid


def workspace_sweep(arm, gain, theta2=None, payload_mass=None, *, timescale="fast",
                    damping=FAST_DAMPING, margins=True, executor=None):
    """Evaluate a fast-loop design over the workspace.

    For each elbow angle (and payload mass) the fast subsystem (eq. 15) is rebuilt and
    its controllability, the closed-loop poles under the gain, and the loop-at-a-time
    margins are computed.

    Parameters
    ----------
    arm : TLFM
        The arm; its payload is replaced by each entry of `payload_mass`.
    gain : array_like, GainResult or callable
        One fixed gain k for every point (the usual case: does one design hold across the
        workspace?), or a function ``(A, B) -> k`` to redesign at each point.
    theta2 : array_like, optional
        Elbow angles (rad); default 91 points over the arm's +-joint limit of theta2.
    payload_mass : array_like, optional
        Payload masses (kg); default the arm's own.
    timescale : {"fast", "real"}
    damping : bool
        Keep the modal damping in A_f (see `tlfmctl.perturbation.fast_matrices`); the
        default is the default design's (`tlfmctl.registry.FAST_DAMPING`), so a gain is
        judged on the plant it was designed on.
    margins : bool
        Compute the margins (most of the cost).
    executor : concurrent.futures.Executor, optional
        Runs one payload mass per task; serial when None.

    Returns
    -------
    SweepResult

    Examples
    --------
    >>> arm = TLFM()
    >>> a, b = fast_matrices(arm, 0.0, damping=True)
    >>> from tlfmctl.lmi import lqr_gain
    >>> sweep = workspace_sweep(arm, lqr_gain(a, b), theta2=[0.0, 0.5], margins=False)
    >>> sweep.stable_everywhere
    True
    """
    if not isinstance(arm, TLFM):
        raise ValueError(f"arm must be a TLFM, got {type(arm).__name__}")
    grid = _workspace_grid(arm, theta2, 91)
    damping = check_bool("damping", damping)
    margins = check_bool("margins", margins)
    if timescale not in ("fast", "real"):
        raise ValueError(f"timescale must be 'fast' or 'real', got {timescale!r}")
    _check_executor(executor)
    payloads = _payloads(arm, payload_mass)
    jobs = [(arm.params.replace(payload_mass=float(p)), arm.n_modes, grid, gain, timescale,
             damping, margins) for p in payloads]
    return _sweep_result(grid, payloads, _run_jobs(_sweep_payload, jobs, executor), timescale)


def _check_executor(executor):
    if executor is not None and not (isinstance(executor, Executor)
                                     or callable(getattr(executor, "submit", None))):
        raise ValueError(f"executor must be None or a concurrent.futures.Executor (e.g. "
                         f"ProcessPoolExecutor(2), or a Dask client's get_executor()), got "
                         f"{executor!r}")


def _run_jobs(func, jobs, executor, keep_errors=False):
    """func(*job) for every job, in order: serially, or submitted to an executor.

    With `keep_errors`, a job that raises gives its exception in its place and the others
    still return; otherwise the first error propagates."""
    _check_executor(executor)
    if executor is None:
        futures = None
        calls = [(lambda job=job: func(*job)) for job in jobs]
    else:
        futures = [executor.submit(func, *job) for job in jobs]
        calls = [future.result for future in futures]
    results = []
    for call in calls:
        try:
            results.append(call())
        except Exception as error:  # noqa: BLE001 - reported in the job's place
            if not keep_errors:
                raise
            results.append(error)
    return results


def _sweep_result(grid, payloads, rows, timescale, kind="fast subsystem"):
    """A SweepResult from per-payload lists of per-theta2 rows
    (rank, weakest PBH, poles, least damping, GM, PM, disk margin)."""
    rank, pbh, poles, zeta, gm, pm, dm = (np.array(f) for f in
                                          zip(*[list(zip(*row)) for row in rows]))
    return SweepResult(theta2=grid, payload_mass=payloads, rank=rank, weakest_pbh=pbh,
                       poles=poles, max_real=poles.real.max(axis=-1), min_damping=zeta,
                       gain_margin=gm, phase_margin=pm, disk_margin=dm, timescale=timescale,
                       kind=kind)


def _loop_sweep_payload(params, n_modes, grid, gains, controller, theta1):
    with threadpool_limits(limits=1, user_api="blas"):
        arm = TLFM(params, n_modes)
        rows = []
        for t in grid:
            a, b = fast_matrices(arm, t, "real", damping=True)
            ctrb = controllability(a, b)
            lin = linearize_loop(arm, gains, (theta1, t), controller=controller)
            poles = lin.poles()
            wn = np.abs(poles)
            zeta = np.where(wn > 0, -poles.real / np.where(wn > 0, wn, 1), 1.0).min()
            mr = loop_margins(loop_at_plant_input(arm, gains, (theta1, t),
                                                  controller=controller), points=400)
            rows.append((ctrb.rank, ctrb.pbh.min(), poles[np.argsort(np.abs(poles))], zeta,
                         mr.gain_margin, mr.phase_margin, mr.disk_margin))
        return rows


def closed_loop_sweep(arm, gains, theta2=None, payload_mass=None, *,
                      controller="composite", theta1=np.pi / 4, executor=None):
    """The full composite loop, linearised, over the workspace and payload masses.

    Where `workspace_sweep` judges a fast gain on the fast subsystem (15) alone, this
    linearises the whole interconnected loop (`tlfmctl.closedloop.linearize`) at rest at
    (theta1, theta2) and breaks it at the plant input for the margins
    (`tlfmctl.closedloop.loop_at_plant_input`, `loop_margins`). The gains stay those
    given (designed on the nominal arm); the model-based terms of the controllers follow
    each arm. Rank and PBH columns are those of the real-time fast subsystem.

    Parameters
    ----------
    arm : TLFM
    gains : tlfmctl.closedloop.Gains
    theta2 : array_like, optional
        Default 19 points over the arm's +-joint limit of theta2.
    payload_mass : array_like, optional
    controller : str
    theta1 : float
        Shoulder angle of the rest configurations (rad); the loop does not depend on it.
    executor : concurrent.futures.Executor, optional
        One payload mass per task.

    Returns
    -------
    SweepResult
        With ``timescale="real"``: poles in 1/s.

    Examples
    --------
    >>> from tlfmctl.closedloop import design_gains
    >>> arm = TLFM()
    >>> sweep = closed_loop_sweep(arm, design_gains(arm), theta2=[0.0, 1.0])
    >>> sweep.stable_everywhere, sweep.max_real.shape
    (True, (1, 2))
    """
    if not isinstance(arm, TLFM):
        raise ValueError(f"arm must be a TLFM, got {type(arm).__name__}")
    controller_spec(controller)
    grid = _workspace_grid(arm, theta2, 19)
    theta1 = check_real("theta1", theta1)
    _check_executor(executor)
    payloads = _payloads(arm, payload_mass)
    jobs = [(arm.params.replace(payload_mass=float(p)), arm.n_modes, grid, gains, controller,
             float(theta1)) for p in payloads]
    return _sweep_result(grid, payloads, _run_jobs(_loop_sweep_payload, jobs, executor),
                         "real", kind="whole loop")


def sweep_plot(result, ax=None):
    """Plot a workspace sweep against theta2: controllability, poles, margins.

    Parameters
    ----------
    result : SweepResult
    ax : array of matplotlib.axes.Axes, shape (2, 2), optional

    Returns
    -------
    control.ControlPlot
        Four axes: weakest PBH, largest real part and least damping, least phase margin,
        least disk margin; one line per payload mass. (Gain margins are in `table()`:
        on the whole loop they are mostly downward margins, better read as numbers.)

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> arm = TLFM()
    >>> sweep = workspace_sweep(arm, np.zeros((2, 8)), theta2=[0.0], margins=False)
    >>> sweep_plot(sweep).axes.shape
    (2, 2)
    """
    fig, axes = _axes_grid(ax, (2, 2), (10, 6.5))
    deg = np.degrees(result.theta2)
    unit = "1/time unit" if result.timescale == "fast" else "1/s"
    for p, mass in enumerate(result.payload_mass):
        tag = f"M_p = {mass:.3g} kg"
        axes[0, 0].semilogy(deg, result.weakest_pbh[p], label=tag)
        axes[0, 1].plot(deg, result.max_real[p], label=f"max Re, {tag}")
        axes[1, 0].plot(deg, result.phase_margin[p].min(axis=-1), label=tag)
        axes[1, 1].plot(deg, result.disk_margin[p].min(axis=-1), label=tag)
    twin = axes[0, 1].twinx()
    for p in range(result.payload_mass.size):
        twin.plot(deg, result.min_damping[p], ls="--", color=f"C{p}")
    twin.set_ylabel("least damping ratio (dashed)")
    axes[0, 0].set_title("weakest mode's PBH value")
    axes[0, 1].set_title("closed-loop poles")
    axes[0, 1].axhline(0, color="k", lw=0.8)
    axes[0, 1].set_ylabel(f"largest real part ({unit})")
    axes[1, 0].set_title("least phase margin over channels")
    axes[1, 0].set_ylabel("deg")
    axes[1, 1].set_title("least disk margin over channels")
    axes[1, 1].set_ylabel("alpha")
    for a in axes[1]:
        a.set_xlabel("theta2 (deg)")
    for a in axes.ravel():
        a.grid(True, alpha=0.3)
        a.legend(fontsize=7)
    fig.suptitle(f"One design across the workspace: {result.kind}"
                 + (", fast time scale" if result.timescale == "fast" else ", real time"))
    fig.tight_layout()
    return _control_plot(axes, fig)


# -- metrics of a closed-loop run --------------------------------------------------------

def metric_fields(after=2.0):
    """The per-run metrics of `run_metrics` with an "after" window starting at `after` (s),
    name -> meaning. The window's start is part of the names (``..._after_2s_...``).

    Examples
    --------
    >>> [k for k in metric_fields(3.0) if "after" in k][:1]
    ['max_abs_error_after_3s_rad']
    """
    after = check_real("after", after)
    tag = f"{after:g}s".replace(".", "p")
    return {
        "settling_time_s": "last time |theta_i - theta_di| >= band (s), per joint; 0 if never",
        f"max_abs_error_after_{tag}_rad": f"max |theta_i - theta_di| for t >= {after:g} s "
                                          "(rad), per joint",
        "torque_min_Nm": "min of the applied joint torque tau_i (N m), per joint",
        "torque_max_Nm": "max of tau_i (N m), per joint",
        "rms_torque_Nm": "RMS of tau_i over the run (N m), per joint",
        "max_abs_torque_after_20ms_Nm": "max |tau_i| for t >= 20 ms, past the initial spike "
                                        "(N m), per joint",
        "torque_limit_Nm": "the rig's continuous torque at the joint (N m), per joint",
        "time_over_torque_limit_s": "time with |tau_i| above the rig's limit (s), per joint",
        f"max_abs_tip_deflection_after_{tag}_m": f"max |u_i(l_i)| for t >= {after:g} s (m), "
                                                 "per link",
        "rms_tip_deflection_m": "RMS of u_i(l_i) over the run (m), per link",
    }


METRIC_FIELDS = metric_fields(2.0)
"""Per-run metrics of `run_metrics` (default window, after 2 s), each a list of two
numbers, and what they mean."""


def _max_abs(values):
    """max |values|, NaN for an empty window (a run shorter than the window's start)."""
    return float(np.abs(values).max()) if values.size else float("nan")


def run_metrics(response, params=None, band=0.01, after=2.0):
    """Tracking, torque and vibration metrics of a closed-loop run.

    Parameters
    ----------
    response : control.TimeResponseData
        From `tlfmctl.simulate`, with outputs ``theta, theta_d, tau, tip``.
    params : TLFMParams, optional
        The arm whose torque limits are reported; default the rig's.
    band : float
        Settling band on the joint error (rad), positive.
    after : float
        Start of the "after" window (s), non-negative; it names the window's keys.

    Returns
    -------
    dict
        The fields of `metric_fields(after)`, each a list of two floats (NaN for a window
        the run does not reach).

    Examples
    --------
    >>> from tlfmctl import simulate
    >>> m = run_metrics(simulate(T=2.5))
    >>> sorted(m)[:2], len(m["settling_time_s"])
    (['max_abs_error_after_2s_rad', 'max_abs_tip_deflection_after_2s_m'], 2)
    """
    params = TLFMParams() if params is None else params
    if not isinstance(params, TLFMParams):
        raise ValueError(f"params must be a TLFMParams, got {type(params).__name__}")
    band = check_real("band", band)
    if band <= 0:
        raise ValueError(f"band must be positive (rad), got {band!r}")
    after = check_real("after", after)
    if after < 0:
        raise ValueError(f"after must be non-negative (s), got {after!r}")
    missing = [name for name in ("theta[0]", "theta_d[0]", "tau[0]", "tip[0]")
               if name not in response.output_labels]
    if missing:
        raise ValueError(f"response must have the outputs of tlfmctl.simulate; it lacks "
                         f"{missing}")
    fields = metric_fields(after)
    error_key, tip_key = [k for k in fields if "_after_" in k and "20ms" not in k]
    t = np.asarray(response.time)
    dt = np.diff(t, prepend=t[0])
    late = t >= after
    out = {key: [] for key in fields}
    for i in range(2):
        e = np.asarray(response.outputs[f"theta[{i}]"] - response.outputs[f"theta_d[{i}]"])
        outside = np.nonzero(np.abs(e) >= band)[0]
        out["settling_time_s"].append(float(t[outside[-1]]) if outside.size else 0.0)
        out[error_key].append(_max_abs(e[late]))
        tau = np.asarray(response.outputs[f"tau[{i}]"])
        out["torque_min_Nm"].append(float(tau.min()))
        out["torque_max_Nm"].append(float(tau.max()))
        out["rms_torque_Nm"].append(float(np.sqrt(np.mean(tau**2))))
        out["max_abs_torque_after_20ms_Nm"].append(_max_abs(tau[t >= 0.02]))
        limit = params.torque_limit[i]
        out["torque_limit_Nm"].append(float(limit))
        out["time_over_torque_limit_s"].append(float(np.sum(dt[np.abs(tau) > limit])))
        tip = np.asarray(response.outputs[f"tip[{i}]"])
        out[tip_key].append(_max_abs(tip[late]))
        out["rms_tip_deflection_m"].append(float(np.sqrt(np.mean(tip**2))))
    return out


# -- Monte-Carlo robustness of the closed loop -------------------------------------------

@dataclass
class MonteCarloResult:
    """Metrics of the closed loop over random arms, one row per draw.

    Attributes
    ----------
    draws : list of dict
        The drawn ``payload_mass`` (kg), ``stiffness_scale`` (x EI) and
        ``modal_damping`` of each draw.
    metrics : list of dict
        `run_metrics` of each draw's run (empty dict for a run that diverged).
    diverged : list of str or None
        The `SimulationDiverged` message of each draw, or None.
    controller : str
    seed : int
    """

    draws: list
    metrics: list
    diverged: list
    controller: str
    seed: int

    def column(self, name, index):
        """One metric of one joint/link over the draws (NaN where the run diverged)."""
        return np.array([m[name][index] if m else np.nan for m in self.metrics])

    def plot(self, ax=None):
        """Draw with `monte_carlo_plot`."""
        return monte_carlo_plot(self, ax=ax)


MONTE_CARLO_RANGES = {"payload_mass": (0.05, 0.5), "stiffness_scale": (0.8, 1.2),
                      "modal_damping": (0.01, 0.07)}
"""Default uniform ranges of a Monte-Carlo draw: payload mass (kg), a factor on both
flexural rigidities, and the modal damping ratio (0.01-0.07, typical of steel strips:
docs/model.md)."""


def _monte_carlo_draw(params, n_modes, draw, gains, controller, T):
    p = params.replace(payload_mass=draw["payload_mass"],
                       flexural_rigidity=tuple(draw["stiffness_scale"] * v
                                               for v in params.flexural_rigidity),
                       modal_damping=draw["modal_damping"])
    try:
        response = simulate(controller, T=T, arm=p, n_modes=n_modes, gains=gains)
    except SimulationDiverged as error:
        return {}, str(error)
    return run_metrics(response, p), None


def monte_carlo(n_draws=16, *, seed=0, ranges=None, controller="composite", T=10.0,
                params=None, n_modes=2, gains=None, executor=None):
    """Robustness of a closed loop designed on the nominal arm, over random arms.

    The gains are designed once on the nominal arm (`closedloop.design_gains`) and kept;
    each draw changes the payload mass, scales both flexural rigidities and sets the modal
    damping, all uniform within `ranges`, and runs the paper's scenario on that arm. All
    draws come from one seeded generator in the caller, so the numbers are the same
    whichever executor runs the draws.

    Parameters
    ----------
    n_draws : int
    seed : int
    ranges : dict, optional
        Keys of `MONTE_CARLO_RANGES` to (low, high); missing keys keep the defaults.
    controller : str
        One of `tlfmctl.closedloop.CONTROLLERS`.
    T : float
        Length of each run (s).
    params : TLFMParams, optional
        The nominal arm.
    n_modes : int
    gains : Gains, optional
        Default: designed on the nominal arm.
    executor : concurrent.futures.Executor, optional
        Serial when None; a `ProcessPoolExecutor`, or a Dask client's
        ``client.get_executor()``, runs draws in parallel.

    Returns
    -------
    MonteCarloResult

    Examples
    --------
    >>> mc = monte_carlo(2, T=0.2, seed=1)
    >>> len(mc.metrics), mc.diverged
    (2, [None, None])
    """
    if isinstance(n_draws, bool) or not isinstance(n_draws, (int, np.integer)) or n_draws < 1:
        raise ValueError(f"n_draws must be a positive integer, got {n_draws!r}")
    controller_spec(controller)
    T = check_real("T", T)
    if T <= 0:
        raise ValueError(f"T must be positive (s), got {T!r}")
    _check_executor(executor)
    bounds = dict(MONTE_CARLO_RANGES)
    for key, value in (ranges or {}).items():
        if key not in bounds:
            raise ValueError(f"ranges has unknown key {key!r}; known: {sorted(bounds)}")
        try:
            low, high = (check_real(f"ranges[{key!r}]", v) for v in value)
        except (TypeError, ValueError):
            raise ValueError(f"ranges[{key!r}] must be finite (low, high), got "
                             f"{value!r}") from None
        if low > high:
            raise ValueError(f"ranges[{key!r}] must have low <= high, got {value!r}")
        bounds[key] = (low, high)
    params = TLFMParams() if params is None else params
    if gains is None:
        gains = design_gains(TLFM(params, n_modes), controller)
    rng = np.random.default_rng(seed)
    draws = [{key: float(rng.uniform(*bounds[key])) for key in sorted(bounds)}
             for _ in range(int(n_draws))]
    jobs = [(params, n_modes, draw, gains, controller, T) for draw in draws]
    # a draw whose worker fails (not a diverged run: a crash, a lost worker) is reported
    # in its place; the finished draws are kept
    results = [({}, f"the draw failed: {type(r).__name__}: {r}") if isinstance(r, Exception)
               else r for r in _run_jobs(_monte_carlo_draw, jobs, executor, keep_errors=True)]
    return MonteCarloResult(draws=draws, metrics=[r[0] for r in results],
                            diverged=[r[1] for r in results], controller=controller,
                            seed=seed)


def monte_carlo_plot(result, ax=None):
    """Scatter of the tip deflection after 2 s against each drawn parameter.

    Parameters
    ----------
    result : MonteCarloResult
    ax : array of matplotlib.axes.Axes, one per drawn parameter, optional

    Returns
    -------
    control.ControlPlot
        ``axes`` has shape (1, n_parameters).

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> monte_carlo_plot(monte_carlo(2, T=2.1, seed=3)).axes.shape
    (1, 3)
    """
    keys = sorted(result.draws[0]) if result.draws else []
    fig, grid = _axes_grid(ax, (1, max(len(keys), 1)), (4 * max(len(keys), 1), 3.4))
    axes = grid[0]
    units = {"payload_mass": "kg", "stiffness_scale": "x EI", "modal_damping": "-"}
    for a, key in zip(axes, keys):
        x = np.array([d[key] for d in result.draws])
        for i in range(2):
            a.semilogy(x, 1e3 * result.column("max_abs_tip_deflection_after_2s_m", i), "o",
                       label=f"link {i + 1}")
        a.set_xlabel(f"{key} ({units.get(key, '')})")
        a.set_ylabel("max |tip| after 2 s (mm)")
        a.grid(True, which="both", alpha=0.3)
        a.legend(fontsize=8)
    fig.suptitle(f"Monte Carlo, {len(result.draws)} draws, controller {result.controller!r}, "
                 f"seed {result.seed}")
    fig.tight_layout()
    return _control_plot(grid, fig)


# -- the fast design's trade-off: tip vibration against torque --------------------------

PAPER_TIP_CLAIMS = (0.05e-3, 0.005e-3)
"""The paper's claimed tip deflections after 2 s, links 1 and 2 (m)."""


def initial_fast_state(arm):
    """The fast state x_f(0) = [delta - delta-bar; sqrt(epsilon) delta'] the fast law sees
    at t = 0 of the paper's scenario: the links are straight (delta = 0, delta' = 0), so
    x_f(0) = [-delta-bar(0); 0], with delta-bar (eq. 12) from the initial joint state and
    the SMC's first torque, which no fast gain changes. Its size is what the start-up
    spike tau_f(0) = -k x_f(0) is made of.

    Examples
    --------
    >>> x0 = initial_fast_state(TLFM())
    >>> x0.shape, bool(np.all(x0[4:] == 0))
    ((8,), True)
    """
    probe = simulate("rigid_only", T=2e-3, arm=arm)
    first = {name: probe.outputs[name][0] for name in probe.output_labels}
    theta = np.array([first["theta[0]"], first["theta[1]"]])
    dtheta = np.array([first["dtheta[0]"], first["dtheta[1]"]])
    tau_s = np.array([first["tau_s[0]"], first["tau_s[1]"]])
    dbar = quasi_steady_deflection(arm, theta, dtheta, tau_s)
    return np.concatenate([-dbar, np.zeros_like(dbar)])


def fast_design_family(arm, decays=(0.05, 0.1, 0.2, 0.3, 0.5, 1.0, 2.0),
                       bounded_decays=(0.2, 0.5, 1.0), hinf_weights=(0.1, 1.0)):
    """A family of fast gains for the composite law, all on the damped fast subsystem.

    - ``"min-gain decay d"``: `lmi.robust_state_feedback` over `fast_design_grid` with
      decay d and ``objective="min_gain"`` (d = 0.2 is the default design);
    - ``"input-bounded decay d"``: the same decay with ``input_bound`` = the rig's torque
      limits from the initial states +-`initial_fast_state` (the invariant ellipsoid bounds
      tau_f = -k x_f along the fast subsystem from the start-up state);
    - ``"H-infinity tip r"``: `lmi.hinf_state_feedback` at theta2 = 0 from torque
      disturbances (Bw = B) to z = (tip deflections in mm, r tau_f);
    - ``"no fast loop"``: k = 0 (the SMC alone).

    Returns
    -------
    dict of str to ndarray or Exception
        Name to gain (2 x 2m), or the error of a design that could not be made.

    Examples
    --------
    >>> family = fast_design_family(TLFM(), decays=(0.2,), bounded_decays=(),
    ...                             hinf_weights=())
    >>> sorted(family)
    ['min-gain decay 0.2', 'no fast loop']
    """
    plants = [fast_matrices(arm, t, damping=FAST_DAMPING) for t in fast_design_grid(arm)]
    family = {}

    def attempt(name, design):
        try:
            family[name] = design().gain
        except lmi.LMIError as error:
            family[name] = error

    for decay in decays:
        attempt(f"min-gain decay {decay:g}", lambda d=decay: lmi.robust_state_feedback(
            plants, decay=d, objective="min_gain"))
    if bounded_decays:
        x0 = initial_fast_state(arm)
        for decay in bounded_decays:
            attempt(f"input-bounded decay {decay:g}", lambda d=decay: lmi.robust_state_feedback(
                plants, decay=d, input_bound=arm.params.torque_limit,
                initial_states=np.vstack([x0, -x0])))
    if hinf_weights:
        a, b = plants[0]
        n1, n2 = arm.n_modes
        eps = epsilon(arm)
        tip = np.zeros((2, a.shape[0]))   # tip deflection (mm) of eta = eps x_1
        tip[0, :n1] = 1e3 * eps * arm.modes[0].shape(arm.modes[0].length)
        tip[1, n1:n1 + n2] = 1e3 * eps * arm.modes[1].shape(arm.modes[1].length)
        cz = np.vstack([tip, np.zeros((2, a.shape[0]))])
        for r in hinf_weights:
            dzu = np.vstack([np.zeros((2, 2)), r * np.eye(2)])
            attempt(f"H-infinity tip r {r:g}",
                    lambda d=dzu: lmi.hinf_state_feedback(a, b, b, cz, d))
    family["no fast loop"] = np.zeros_like(plants[0][1].T)
    return family


@dataclass
class TradeoffResult:
    """Tip vibration against torque over a family of fast designs, on the full arm.

    Attributes
    ----------
    names : list of str
    gain_norm : ndarray, shape (n,)
        ||k||_2 (nan where the design failed).
    tip_after : ndarray, shape (n, 2)
        Largest tip deflection after `after` s, links 1 and 2 (m); nan where no run.
    peak_torque : ndarray, shape (n, 2)
        Largest joint torque after the first output sample (N m).
    errors : list of str or None
        Why a design has no run (the design failed, or the run diverged).
    claims : ndarray, shape (2,)
        The paper's tip claims (m).
    limits : ndarray, shape (2,)
        The rig's torque limits (N m).
    after : float
    """

    names: list
    gain_norm: np.ndarray
    tip_after: np.ndarray
    peak_torque: np.ndarray
    errors: list
    claims: np.ndarray
    limits: np.ndarray
    after: float = 2.0

    @property
    def meets_claims(self):
        """Both tips within the paper's claims (nan rows: False)."""
        return np.all(self.tip_after <= self.claims, axis=1)

    @property
    def within_limits(self):
        """Both peak torques within the rig's limits."""
        return np.all(self.peak_torque <= self.limits, axis=1)

    @property
    def best(self):
        """Index of the design within the limits whose worse tip, relative to its claim,
        is least; None when no design stays within the limits."""
        score = np.max(self.tip_after / self.claims, axis=1)   # nan where no run
        score = np.where(self.within_limits & np.isfinite(score), score, np.inf)
        return None if not np.isfinite(score.min()) else int(np.argmin(score))

    def rows(self):
        """One dict per design, for tables and JSON."""
        return [{"name": n, "gain_norm": float(g), "tip_after_m": t.tolist(),
                 "peak_torque_Nm": p.tolist(), "meets_claims": bool(c),
                 "within_limits": bool(w), "error": e}
                for n, g, t, p, c, w, e in zip(self.names, self.gain_norm, self.tip_after,
                                               self.peak_torque, self.meets_claims,
                                               self.within_limits, self.errors)]

    def plot(self, ax=None):
        """Draw with `tradeoff_plot`."""
        return tradeoff_plot(self, ax=ax)


def _tradeoff_run(params, n_modes, gains, T, after):
    try:
        response = simulate("composite", T=T, arm=params, n_modes=n_modes, gains=gains)
    except SimulationDiverged as error:
        return None, None, str(error)
    metrics = run_metrics(response, params, after=after)
    torque = np.vstack([response.outputs["tau[0]"], response.outputs["tau[1]"]])[:, 1:]
    key = next(k for k in metric_fields(after) if k.startswith("max_abs_tip_deflection"))
    return np.array(metrics[key]), np.abs(torque).max(axis=1), None


def fast_design_tradeoff(arm=None, designs=None, *, T=10.0, after=2.0,
                         claims=PAPER_TIP_CLAIMS, executor=None):
    """Tip deflection after `after` s against peak torque, for fast designs on the full arm.

    Each design keeps the composite law's SMC (lambda, rho of the default design) and
    replaces its fast gain; each runs the paper's scenario on the full nonlinear arm.
    The peak torque is the largest ``|tau_i|`` after the first output sample (t = 0 is the
    instant the fast state jumps; the sample after it is what a drive would be asked for).

    Parameters
    ----------
    arm : TLFM, optional
        Default the rig with two modes per link.
    designs : dict of str to array_like or Exception, optional
        Name to fast gain; default `fast_design_family(arm)`. An Exception value is a
        design that could not be made (kept in the result, without a run).
    T : float
        Length of each run (s), more than `after`.
    after : float
    claims : (float, float)
        Tip deflections to meet after `after` s (m); default the paper's.
    executor : concurrent.futures.Executor, optional

    Returns
    -------
    TradeoffResult

    Examples
    --------
    >>> arm = TLFM()
    >>> res = fast_design_tradeoff(arm, {"none": np.zeros((2, 8))}, T=2.2)
    >>> res.names, res.peak_torque.shape
    (['none'], (1, 2))
    """
    arm = TLFM() if arm is None else arm
    if not isinstance(arm, TLFM):
        raise ValueError(f"arm must be a TLFM, got {type(arm).__name__}")
    T, after = check_real("T", T), check_real("after", after)
    if not 0 < after < T:
        raise ValueError(f"after must be in (0, T) = (0, {T!r}), got {after!r}")
    claims = np.array([check_real("claims", c) for c in claims], dtype=float)
    if claims.shape != (2,) or np.any(claims <= 0):
        raise ValueError(f"claims must be two positive tip deflections (m), got {claims!r}")
    _check_executor(executor)
    designs = fast_design_family(arm) if designs is None else designs
    if not isinstance(designs, dict) or not designs:
        raise ValueError(f"designs must be a non-empty dict of name to gain, got {designs!r}")
    base = design_gains(arm)
    shape = (2, 2 * (arm.n_dof - 2))
    gains_of, errors = {}, {}
    for name, k in designs.items():
        if isinstance(k, Exception):
            errors[name] = f"the design failed: {k}"
            continue
        k = np.asarray(k, dtype=float)
        if k.shape != shape or not np.all(np.isfinite(k)):
            raise ValueError(f"designs[{name!r}] must be a finite gain of shape {shape}, "
                             f"got shape {k.shape}")
        gains_of[name] = dataclasses.replace(base, k=k, results=dict(base.results))
    jobs = [(arm.params, arm.n_modes, gains, T, after) for gains in gains_of.values()]
    runs = dict(zip(gains_of, _run_jobs(_tradeoff_run, jobs, executor)))
    names = list(designs)
    nan2 = np.full(2, np.nan)
    tip = np.array([runs[n][0] if n in runs and runs[n][0] is not None else nan2
                    for n in names])
    peak = np.array([runs[n][1] if n in runs and runs[n][1] is not None else nan2
                     for n in names])
    errs = [errors.get(n) or (runs[n][2] if n in runs else None) for n in names]
    norms = np.array([np.linalg.norm(gains_of[n].k, 2) if n in gains_of else np.nan
                      for n in names])
    return TradeoffResult(names=names, gain_norm=norms, tip_after=tip, peak_torque=peak,
                          errors=errs, claims=claims,
                          limits=np.array(arm.params.torque_limit, dtype=float), after=after)


def tradeoff_plot(result, ax=None):
    """Tip deflection after 2 s against peak torque, one panel per link, with the
    paper's claims (horizontal) and the rig's torque limits (vertical) drawn in: a design
    meeting both sits in the lower-left box of both panels.

    Parameters
    ----------
    result : TradeoffResult
    ax : array of two matplotlib.axes.Axes, optional

    Returns
    -------
    control.ControlPlot
        ``axes`` has shape (1, 2).

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> res = TradeoffResult(names=["a"], gain_norm=np.array([1.0]),
    ...     tip_after=np.array([[1e-4, 1e-4]]), peak_torque=np.array([[2.0, 0.5]]),
    ...     errors=[None], claims=np.array([5e-5, 5e-6]), limits=np.array([8.39, 1.04]))
    >>> tradeoff_plot(res).axes.shape
    (1, 2)
    """
    fig, grid = _axes_grid(ax, (1, 2), (11, 4.2))
    markers = {"min-gain": "o", "input-bounded": "s", "H-infinity": "^", "no fast loop": "x"}
    for i, a in enumerate(grid[0]):
        for j, name in enumerate(result.names):
            if not np.isfinite(result.tip_after[j, i]):
                continue
            marker = next((m for key, m in markers.items() if name.startswith(key)), "d")
            a.semilogy(result.peak_torque[j, i], 1e3 * result.tip_after[j, i], marker,
                       label=name, ms=7)
            a.annotate(name, (result.peak_torque[j, i], 1e3 * result.tip_after[j, i]),
                       fontsize=6, xytext=(3, 3), textcoords="offset points")
        a.axhline(1e3 * result.claims[i], color="k", ls="--", lw=1)
        a.axvline(result.limits[i], color="r", ls="--", lw=1)
        a.set_xlabel(f"peak |tau_{i + 1}| after the first sample (N m); "
                     f"rig limit {result.limits[i]:g}")
        a.set_ylabel(f"max |tip {i + 1}| after {result.after:g} s (mm); "
                     f"paper {1e3 * result.claims[i]:g}")
        a.set_title(f"link {i + 1}", fontsize=10)
        a.grid(True, which="both", alpha=0.3)
    grid[0, 1].legend(fontsize=6, loc="center left", bbox_to_anchor=(1.02, 0.5))
    fig.suptitle("Fast designs on the full arm: meeting the paper's claim within the rig's "
                 "limit means below the black line and left of the red one")
    fig.tight_layout()
    return _control_plot(grid, fig)
