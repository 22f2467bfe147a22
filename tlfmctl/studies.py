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
import math
import warnings
from concurrent.futures import Executor, as_completed
from dataclasses import dataclass

import numpy as np
from threadpoolctl import threadpool_limits

from . import lmi
from ._plotting import axes_grid, control_plot
from .analysis import (GainResult, closed_loop_poles,
                       controllability, loop_margins, state_feedback_margins)
from .closedloop import (PAPER_INITIAL_ANGLE, FusedClosedLoop, SimulationDiverged,
                         design_gains, linearize_loop, linearize_sampled_loop,
                         loop_at_plant_input, simulate)
from .engine import sampled_runs
from .model import TLFM
from .modes import MAX_MODES
from .params import TLFMParams, check_bool, check_real
from .perturbation import epsilon, fast_matrices, quasi_steady_deflection
from .registry import FAST_DAMPING, controller_spec, fast_design_grid
from .workers import Progress

__all__ = ["SweepResult", "workspace_sweep", "CONTROLLER_MODELS", "closed_loop_sweep",
           "sweep_plot",
           "metric_fields", "METRIC_FIELDS", "run_metrics", "MONTE_CARLO_RANGES",
           "monte_carlo_plant", "MonteCarloResult", "monte_carlo", "monte_carlo_plot", "PAPER_TIP_CLAIMS",
           "initial_fast_state", "fast_design_family", "TradeoffResult",
           "fast_design_tradeoff", "tradeoff_plot", "SPILLOVER_SENSING", "SPILLOVER_ROLL_OFF",
           "SpilloverResult",
           "spillover_study", "spillover_plot", "MISMATCH_CASES", "MismatchResult",
           "model_mismatch", "mismatch_plot", "SampleTimeResult", "max_stable_sample_time",
           "step_settling", "reference_moves"]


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


def _run_jobs(func, jobs, executor, keep_errors=False, *, progress=False, desc=None,
              sizes=None):
    """func(*job) for every job, in order: serially, or submitted to an executor.

    With `keep_errors`, a job that raises gives its exception in its place and the others
    still return; otherwise the first error propagates. `progress` (see
    `tlfmctl.workers.Progress`) counts each job done as its entry of `sizes` (default 1),
    under the name `desc`."""
    _check_executor(executor)
    jobs = list(jobs)
    sizes = [1] * len(jobs) if sizes is None else list(sizes)
    results = [None] * len(jobs)
    with Progress(sum(sizes), desc or getattr(func, "__name__", "jobs"), progress) as bar:
        if executor is None:
            for i, job in enumerate(jobs):
                try:
                    results[i] = func(*job)
                except Exception as error:  # noqa: BLE001 - reported in the job's place
                    if not keep_errors:
                        raise
                    results[i] = error
                bar.update(sizes[i])
            return results
        futures = {executor.submit(func, *job): i for i, job in enumerate(jobs)}
        for future in as_completed(futures):
            i = futures[future]
            try:
                results[i] = future.result()
            except Exception as error:  # noqa: BLE001 - reported in the job's place
                if not keep_errors:
                    for other in futures:
                        other.cancel()
                    raise
                results[i] = error
            bar.update(sizes[i])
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


CONTROLLER_MODELS = ("nominal", "plant")
"""What a study's controller knows: ``"nominal"``, the nominal arm (its model terms and
gains stay the nominal arm's while the plant varies: the honest robustness question), or
``"plant"``, each plant's own parameters (gains still nominal; 0.1's optimistic reading,
kept for comparison)."""


def _check_controller_model(controller_model):
    if controller_model not in CONTROLLER_MODELS:
        raise ValueError(f"controller_model must be one of {list(CONTROLLER_MODELS)}, got "
                         f"{controller_model!r}")
    return controller_model


def _loop_sweep_payload(nominal, params, n_modes, grid, gains, controller, theta1,
                        controller_model):
    with threadpool_limits(limits=1, user_api="blas"):
        plant = TLFM(params, n_modes)
        design = TLFM(nominal, n_modes) if controller_model == "nominal" else plant
        rows = []
        for t in grid:
            a, b = fast_matrices(plant, t, "real", damping=True)
            ctrb = controllability(a, b)
            lin = linearize_loop(design, gains, (theta1, t), controller=controller,
                                 plant=plant)
            poles = lin.poles()
            wn = np.abs(poles)
            zeta = np.where(wn > 0, -poles.real / np.where(wn > 0, wn, 1), 1.0).min()
            mr = loop_margins(loop_at_plant_input(design, gains, (theta1, t),
                                                  controller=controller, plant=plant),
                              points=400)
            rows.append((ctrb.rank, ctrb.pbh.min(), poles[np.argsort(np.abs(poles))], zeta,
                         mr.gain_margin, mr.phase_margin, mr.disk_margin))
        return rows


def closed_loop_sweep(arm, gains, theta2=None, payload_mass=None, *,
                      controller="composite", theta1=np.pi / 4, executor=None,
                      controller_model="nominal", progress=None):
    """The full composite loop, linearised, over the workspace and payload masses.

    Where `workspace_sweep` judges a fast gain on the fast subsystem (15) alone, this
    linearises the whole interconnected loop (`tlfmctl.closedloop.linearize_loop`) at rest
    at (theta1, theta2) and breaks it at the plant input for the margins
    (`tlfmctl.closedloop.loop_at_plant_input`, `loop_margins`). The controller is the
    nominal arm's (`arm`: its gains and its model terms) and the plant is `arm` with each
    payload mass, which the controller does not know; ``controller_model="plant"`` gives
    the controller each plant's parameters instead (gains still nominal), for comparison.
    Rank and PBH columns are those of the plant's real-time fast subsystem.

    Parameters
    ----------
    arm : TLFM
        The nominal arm: the controller's design model.
    gains : tlfmctl.closedloop.Gains
    theta2 : array_like, optional
        Default 19 points over the arm's +-joint limit of theta2.
    payload_mass : array_like, optional
    controller : str
    theta1 : float
        Shoulder angle of the rest configurations (rad); the loop does not depend on it.
    executor : concurrent.futures.Executor, optional
        One payload mass per task.
    progress : bool or callable, optional
        A progress bar (`tlfmctl.workers.Progress`): None shows one for a study that
        runs more than a few seconds (a bar in a terminal or notebook, lines in a log);
        False none; a callable gets the lines.
    controller_model : {"nominal", "plant"}
        What the controller knows (`CONTROLLER_MODELS`).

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
    _check_controller_model(controller_model)
    _check_executor(executor)
    payloads = _payloads(arm, payload_mass)
    jobs = [(arm.params, arm.params.replace(payload_mass=float(p)), arm.n_modes, grid, gains,
             controller, float(theta1), controller_model) for p in payloads]
    return _sweep_result(grid, payloads, _run_jobs(_loop_sweep_payload, jobs, executor,
                                                   progress=progress,
                                                   desc="closed_loop_sweep"),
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
    fig, axes = axes_grid(ax, (2, 2), (10, 6.5))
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
    return control_plot(axes, fig)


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

MONTE_CARLO_RANGES = {"payload_mass": (0.05, 0.5), "payload_inertia": (1e-5, 1e-4),
                      "rigidity_scale_1": (0.8, 1.2), "rigidity_scale_2": (0.8, 1.2),
                      "elbow_mass_scale": (0.9, 1.1), "modal_damping": (0.005, 0.05),
                      "modes_1": (2, 4), "modes_2": (2, 4)}
"""Default ranges of a Monte-Carlo plant, each drawn uniformly and independently: payload
mass (kg) and rotary inertia (kg m^2; the rig's is 3.25e-5), a factor on each link's
flexural rigidity EI, a factor on the elbow drive's mass, the modal damping ratio
(0.005-0.05: lightly to well damped steel strips, docs/model.md) and the plant's modes on
each link (integers, both ends included)."""

_MODE_KEYS = ("modes_1", "modes_2")
_UNITS = {"payload_mass": "kg", "payload_inertia": "kg m^2", "rigidity_scale_1": "x EI_1",
          "rigidity_scale_2": "x EI_2", "elbow_mass_scale": "x m_h2", "modal_damping": "-",
          "modes_1": "modes", "modes_2": "modes"}


def monte_carlo_plant(params, draw):
    """The plant of one Monte-Carlo draw: `params` changed as `draw` says.

    Parameters
    ----------
    params : TLFMParams
        The nominal arm.
    draw : dict
        Keys of `MONTE_CARLO_RANGES` (missing keys keep the nominal value; modes
        default to 2).

    Returns
    -------
    TLFM

    Examples
    --------
    >>> monte_carlo_plant(TLFMParams(), {"payload_mass": 0.5, "modes_1": 3})
    TLFM(n_modes=(3, 2), n_dof=7)
    """
    if not isinstance(params, TLFMParams):
        raise ValueError(f"params must be a TLFMParams, got {type(params).__name__}")
    unknown = sorted(set(draw) - set(MONTE_CARLO_RANGES))
    if unknown:
        raise ValueError(f"draw has unknown keys {unknown}; known: {sorted(MONTE_CARLO_RANGES)}")
    ei = params.flexural_rigidity
    p = params.replace(
        payload_mass=draw.get("payload_mass", params.payload_mass),
        payload_inertia=draw.get("payload_inertia", params.payload_inertia),
        flexural_rigidity=(draw.get("rigidity_scale_1", 1.0) * ei[0],
                           draw.get("rigidity_scale_2", 1.0) * ei[1]),
        elbow_mass=draw.get("elbow_mass_scale", 1.0) * params.elbow_mass,
        modal_damping=draw.get("modal_damping", params.modal_damping))
    return TLFM(p, tuple(int(draw.get(k, 2)) for k in _MODE_KEYS))


@dataclass
class MonteCarloResult:
    """Metrics of a nominal controller on random plants, one row per draw.

    Attributes
    ----------
    draws : list of dict
        The drawn plant of each draw (keys of `MONTE_CARLO_RANGES`); `plant(i)` builds it.
    metrics : list of dict
        `run_metrics` of each draw's run (empty dict for a run that diverged).
    diverged : list of str or None
        The `SimulationDiverged` message of each draw (or the worker's error), or None.
    max_real : ndarray
        Largest real part (1/s) of the whole loop linearised at rest at the paper's final
        configuration (pi/4, pi/6), per draw (nan where it could not be computed).
    controller : str
    seed : int
    params : TLFMParams
        The nominal arm.
    n_modes : tuple of int
        The design model's modes per link.
    gains : Gains
        The nominal gains, kept for every draw.
    controller_model : str
        What the controller knew (`CONTROLLER_MODELS`).
    sample_time : float or None
        The digital controller's sample time (s), None for the continuous loop.
    delay : bool
        Digital runs with one sample of computation delay.
    """

    draws: list
    metrics: list
    diverged: list
    controller: str
    seed: int
    max_real: np.ndarray = None
    params: TLFMParams = None
    n_modes: tuple = (2, 2)
    gains: object = None
    controller_model: str = "nominal"
    sample_time: float = None
    delay: bool = False

    def column(self, name, index):
        """One metric of one joint/link over the draws (NaN where the run diverged)."""
        return np.array([m[name][index] if m else np.nan for m in self.metrics])

    def plant(self, i):
        """The plant of draw `i` (a `TLFM`): ``simulate(..., plant=result.plant(i))`` is
        the draw's run."""
        return monte_carlo_plant(self.params, self.draws[i])

    @property
    def stable(self):
        """Per draw: the run did not diverge and the linearised loop is stable."""
        ran = np.array([d is None for d in self.diverged])
        return ran & (np.asarray(self.max_real) < 0)

    @property
    def stable_fraction(self):
        """Fraction of the draws that are `stable`."""
        return float(np.mean(self.stable))

    def worst(self, name="max_abs_tip_deflection_after_2s_m"):
        """Index of the worst draw: an unstable one if any (the largest max_real), else
        the one with the largest `name` over both joints/links."""
        if not np.all(self.stable):
            score = np.where(self.stable, -np.inf, np.nan_to_num(self.max_real, nan=np.inf))
            return int(np.argmax(score))
        return int(np.argmax(np.maximum(self.column(name, 0), self.column(name, 1))))

    def correlations(self, name="max_abs_tip_deflection_after_2s_m"):
        """Spearman rank correlation, over the stable draws, between each drawn parameter
        and the worse joint/link of metric `name` (nan for a parameter held fixed or too
        few draws): which parameter the metric follows.

        Returns
        -------
        dict of str to float
        """
        from scipy.stats import spearmanr

        keep = self.stable
        y = np.maximum(self.column(name, 0), self.column(name, 1))[keep]
        out = {}
        for key in (self.draws[0] if self.draws else {}):
            x = np.array([d[key] for d in self.draws], dtype=float)[keep]
            out[key] = (float(spearmanr(x, y).statistic)
                        if y.size > 2 and np.ptp(x) > 0 and np.ptp(y) > 0 else float("nan"))
        return out

    def summary(self):
        """Distribution of each metric over the stable draws: per metric and joint/link,
        (median, 5th percentile, 95th percentile, max). Rows of (metric, index, median,
        p5, p95, max)."""
        keep = self.stable
        rows = []
        names = next((list(m) for m in self.metrics if m), [])
        for name in names:
            if name == "torque_limit_Nm":
                continue
            for i in range(2):
                v = self.column(name, i)[keep]
                v = v[np.isfinite(v)]
                if v.size:
                    rows.append((name, i, float(np.median(v)), float(np.percentile(v, 5)),
                                 float(np.percentile(v, 95)), float(v.max())))
        return rows

    def plot(self, ax=None):
        """Draw with `monte_carlo_plot`."""
        return monte_carlo_plot(self, ax=ax)


def _monte_carlo_draw(params, n_modes, draw, gains, controller, T, controller_model):
    with threadpool_limits(limits=1, user_api="blas"):
        plant = monte_carlo_plant(params, draw)
        design = TLFM(params if controller_model == "nominal" else plant.params, n_modes)
        try:
            lin = linearize_loop(design, gains, (np.pi / 4, np.pi / 6), controller=controller,
                                 plant=plant)
            max_real = float(lin.poles().real.max())
        except (ValueError, np.linalg.LinAlgError):
            max_real = float("nan")
    try:
        response = simulate(controller, T=T, arm=design, gains=gains, plant=plant)
    except SimulationDiverged as error:
        return {}, str(error), max_real
    return run_metrics(response, plant.params), None, max_real


def _monte_carlo_chunk(params, n_modes, draws, gains, controller, T, controller_model,
                       sample_time, delay, chunk):
    """The digital draws of one chunk through the batched engine: (metrics, diverged,
    max_real) per draw, as `_monte_carlo_draw` gives them."""
    with threadpool_limits(limits=1, user_api="blas"):
        plants = [monte_carlo_plant(params, draw) for draw in draws]
        nominal = TLFM(params, n_modes)
        designs = [nominal if controller_model == "nominal" else TLFM(p.params, n_modes)
                   for p in plants]
        rates = []
        for design, plant in zip(designs, plants):
            try:
                loop = linearize_sampled_loop(design, gains, (np.pi / 4, np.pi / 6),
                                              controller=controller, sample_time=sample_time,
                                              delay=delay, plant=plant)
                rates.append(float(np.log(np.abs(loop.poles()).max()) / sample_time))
            except (ValueError, np.linalg.LinAlgError):
                rates.append(float("nan"))
        runs = sampled_runs(controller, plants, arm=designs, gains=gains,
                            sample_time=sample_time, T=T, delay=delay, chunk=chunk,
                            keep_states=False)
    return [({}, str(run), rate) if isinstance(run, SimulationDiverged)
            else (run_metrics(run, plant.params), None, rate)
            for run, plant, rate in zip(runs, plants, rates)]


def _monte_carlo_bounds(ranges):
    bounds = dict(MONTE_CARLO_RANGES)
    for key, value in (ranges or {}).items():
        if key == "stiffness_scale":   # 0.1's one factor on both rigidities
            warnings.warn("ranges['stiffness_scale'] is deprecated: use 'rigidity_scale_1' "
                          "and 'rigidity_scale_2' (each link's EI is drawn on its own)",
                          DeprecationWarning, stacklevel=3)
            for k in ("rigidity_scale_1", "rigidity_scale_2"):
                bounds.update(_monte_carlo_bounds({k: value}))
            continue
        if key not in bounds:
            raise ValueError(f"ranges has unknown key {key!r}; known: {sorted(bounds)}")
        try:
            low, high = (check_real(f"ranges[{key!r}]", v) for v in value)
        except (TypeError, ValueError):
            raise ValueError(f"ranges[{key!r}] must be finite (low, high), got "
                             f"{value!r}") from None
        if low > high:
            raise ValueError(f"ranges[{key!r}] must have low <= high, got {value!r}")
        if key in _MODE_KEYS and not (low == int(low) and high == int(high)
                                      and 1 <= low and high <= MAX_MODES):
            raise ValueError(f"ranges[{key!r}] must be whole mode counts in [1, "
                             f"{MAX_MODES}], got {value!r}")
        bounds[key] = (low, high)
    return {k: bounds[k] for k in MONTE_CARLO_RANGES}


def monte_carlo(n_draws=16, *, seed=0, ranges=None, controller="composite", T=10.0,
                params=None, n_modes=2, gains=None, executor=None,
                controller_model="nominal", sample_time=None, delay=False, chunk=64,
                progress=None):
    """Robustness of a controller designed on the nominal arm, over random plants.

    The controller is designed once on the nominal arm (`params`, `n_modes`) and kept:
    its gains and its model terms (M_s, h_s, delta-bar) are the nominal arm's, and it is
    fed each plant's deflections in its own modes (`tlfmctl.closedloop.closed_loop`).
    Each draw is a plant it does not know (`monte_carlo_plant`: payload mass and inertia,
    each link's EI, the elbow mass, the modal damping and the plant's mode count, drawn
    uniformly within `ranges`), run in the paper's scenario and linearised at rest at
    the final configuration. Draw i is exactly ``simulate(controller, T=T,
    arm=TLFM(params, n_modes), gains=result.gains, plant=result.plant(i))``. All draws
    come from one seeded generator in the caller, so the numbers are the same whichever
    executor runs the draws.

    Parameters
    ----------
    n_draws : int
    seed : int
    ranges : dict, optional
        Keys of `MONTE_CARLO_RANGES` to (low, high); missing keys keep the defaults;
        (x, x) holds a parameter at x.
    controller : str
        One of `tlfmctl.closedloop.CONTROLLERS`.
    T : float
        Length of each run (s).
    params : TLFMParams, optional
        The nominal arm.
    n_modes : int or tuple
        Modes per link of the design model.
    gains : Gains, optional
        Default: designed on the nominal arm.
    executor : concurrent.futures.Executor, optional
        Serial when None; a `ProcessPoolExecutor`, or a Dask client's
        ``client.get_executor()``, runs draws in parallel.
    progress : bool or callable, optional
        A progress bar (`tlfmctl.workers.Progress`): None shows one for a study that
        runs more than a few seconds (a bar in a terminal or notebook, lines in a log);
        False none; a callable gets the lines.
    controller_model : {"nominal", "plant"}
        ``"plant"`` builds each draw's controller on the drawn parameters (the gains stay
        nominal): the optimistic reading of 0.1, for comparison (`CONTROLLER_MODELS`).
    sample_time : float, optional
        Run the controller digitally at this sample time (s), the rig's question: draw i
        is then ``simulate(..., sample_time=sample_time, delay=delay)`` (default gains:
        the digital design), run by the batched engine (`tlfmctl.engine.sampled_runs`)
        `chunk` draws at a time, and ``max_real`` is log(max abs(z)) / T of the sampled loop
        linearised at rest (`linearize_sampled_loop`: negative when it is stable).
    delay : bool
        With `sample_time`: one sample of computation delay.
    chunk : int
        With `sample_time`: draws per batch, and per job given to `executor` (the same
        numbers whatever runs them).

    Returns
    -------
    MonteCarloResult

    Examples
    --------
    >>> mc = monte_carlo(2, T=0.2, seed=1)
    >>> len(mc.metrics), mc.diverged, mc.stable_fraction
    (2, [None, None], 1.0)
    """
    if isinstance(n_draws, bool) or not isinstance(n_draws, (int, np.integer)) or n_draws < 1:
        raise ValueError(f"n_draws must be a positive integer, got {n_draws!r}")
    controller_spec(controller)
    _check_controller_model(controller_model)
    T = check_real("T", T)
    if T <= 0:
        raise ValueError(f"T must be positive (s), got {T!r}")
    _check_executor(executor)
    bounds = _monte_carlo_bounds(ranges)
    params = TLFMParams() if params is None else params
    if not isinstance(params, TLFMParams):
        raise ValueError(f"params must be a TLFMParams, got {type(params).__name__}")
    if sample_time is not None:
        sample_time = check_real("sample_time", sample_time)
        if sample_time <= 0:
            raise ValueError(f"sample_time must be positive (s), got {sample_time!r}")
    elif check_bool("delay", delay):
        raise ValueError("delay=True needs sample_time=: a continuous loop has no samples")
    if isinstance(chunk, bool) or not isinstance(chunk, (int, np.integer)) or chunk < 1:
        raise ValueError(f"chunk must be a positive integer, got {chunk!r}")
    design = TLFM(params, n_modes)
    if gains is None:
        gains = design_gains(design, controller, sample_time=sample_time)
    for key, c in zip(_MODE_KEYS, design.n_modes):
        if bounds[key][0] < c:
            raise ValueError(f"ranges[{key!r}] = {bounds[key]} allows plants with fewer modes "
                             f"than the design model's {c} on that link: start it at {c} or "
                             f"more")
    rng = np.random.default_rng(seed)
    draws = []
    for _ in range(int(n_draws)):
        draw = {}
        for key, (low, high) in bounds.items():
            draw[key] = (int(rng.integers(int(low), int(high) + 1)) if key in _MODE_KEYS
                         else float(rng.uniform(low, high)))
        draws.append(draw)
    if sample_time is None:
        jobs = [(params, design.n_modes, draw, gains, controller, T, controller_model)
                for draw in draws]
        # a draw whose worker fails (not a diverged run: a crash, a lost worker) is
        # reported in its place; the finished draws are kept
        results = [({}, f"the draw failed: {type(r).__name__}: {r}", float("nan"))
                   if isinstance(r, Exception) else r
                   for r in _run_jobs(_monte_carlo_draw, jobs, executor, keep_errors=True,
                                       progress=progress, desc="monte_carlo")]
    else:
        jobs = [(params, design.n_modes, draws[i:i + chunk], gains, controller, T,
                 controller_model, sample_time, delay, chunk)
                for i in range(0, len(draws), chunk)]
        results = []
        for job, rows in zip(jobs, _run_jobs(_monte_carlo_chunk, jobs, executor,
                                              keep_errors=True, progress=progress,
                                              desc="monte_carlo",
                                              sizes=[len(j[2]) for j in jobs])):
            if isinstance(rows, Exception):
                rows = [({}, f"the draw failed: {type(rows).__name__}: {rows}",
                         float("nan"))] * len(job[2])
            results.extend(rows)
    return MonteCarloResult(draws=draws, metrics=[r[0] for r in results],
                            diverged=[r[1] for r in results], controller=controller,
                            seed=seed, max_real=np.array([r[2] for r in results]),
                            params=params, n_modes=design.n_modes, gains=gains,
                            controller_model=controller_model, sample_time=sample_time,
                            delay=bool(delay))


def monte_carlo_plot(result, ax=None):
    """The Monte-Carlo study at a glance: distributions on top, the drawn parameters below.

    Row 1: histograms of the tip deflection after 2 s (both links, mm, against the
    paper's claims), the joint error after 2 s (rad) and the peak torque after 20 ms as a
    fraction of the rig's limit. Rows 2-3: the worse link's tip deflection after 2 s
    against each drawn parameter; unstable or diverged draws are red crosses at the top.

    Parameters
    ----------
    result : MonteCarloResult
    ax : array of matplotlib.axes.Axes, shape (3, 4), optional

    Returns
    -------
    control.ControlPlot
        ``axes`` has shape (3, 4).

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> monte_carlo_plot(monte_carlo(2, T=2.1, seed=3)).axes.shape
    (3, 4)
    """
    fig, axes = axes_grid(ax, (3, 4), (15, 10))
    tip_key = "max_abs_tip_deflection_after_2s_m"
    tips = 1e3 * np.vstack([result.column(tip_key, i) for i in range(2)])
    errors = np.vstack([result.column("max_abs_error_after_2s_rad", i) for i in range(2)])
    torque = np.vstack([result.column("max_abs_torque_after_20ms_Nm", i)
                        / result.column("torque_limit_Nm", i) for i in range(2)])
    stable = result.stable

    def hist(a, values, xlabel, claims=None, log=True):
        finite = values[np.isfinite(values) & (values > 0)] if log else values[
            np.isfinite(values)]
        if finite.size:
            low, high = finite.min(), finite.max() * 1.0001 + 1e-300
            bins = np.geomspace(low, high, 16) if log else np.linspace(low, high, 16)
            for i in range(2):
                v = values[i][stable]
                v = v[np.isfinite(v)]
                a.hist(v, bins=bins, alpha=0.6, label=f"{'link' if claims is not None else 'joint'} {i + 1}")
            if log:
                a.set_xscale("log")
        if claims is not None:
            for i, c in enumerate(claims):
                a.axvline(c, color=f"C{i}", ls="--", lw=1)
        a.set_xlabel(xlabel)
        a.set_ylabel("draws")
        a.legend(fontsize=7)

    hist(axes[0, 0], tips, "max |tip| after 2 s (mm); dashed: paper's claims",
         claims=[1e3 * c for c in PAPER_TIP_CLAIMS])
    hist(axes[0, 1], errors, "max |theta - theta_d| after 2 s (rad)")
    hist(axes[0, 2], torque, "peak |tau| after 20 ms / rig limit", log=False)
    axes[0, 2].axvline(1.0, color="r", ls="--", lw=1)
    summary = axes[0, 3]
    summary.axis("off")
    n = len(result.draws)
    lines = [f"{n} draws, controller {result.controller!r}",
             f"controller knows: the {result.controller_model} arm",
             f"stable: {int(np.sum(stable))} of {n} ({100 * result.stable_fraction:.0f} %)"]
    if n:
        w = result.worst()
        lines += ["", f"worst draw ({w}):"] + [
            f"  {k} = {v:.4g}" if isinstance(v, float) else f"  {k} = {v}"
            for k, v in result.draws[w].items()]
    summary.text(0.0, 1.0, "\n".join(lines), va="top", family="monospace", fontsize=8,
                 transform=summary.transAxes)
    worse = np.nanmax(tips, axis=0) if tips.size else tips
    top = np.nanmax(worse[stable]) * 1.5 if np.any(stable) else 1.0
    keys = list(result.draws[0]) if result.draws else []
    for a, key in zip(axes[1:].ravel(), keys):
        x = np.array([d[key] for d in result.draws], dtype=float)
        a.semilogy(x[stable], worse[stable], "o", ms=4, label="stable")
        if not np.all(stable):
            a.semilogy(x[~stable], np.full((~stable).sum(), top), "rx", ms=7,
                       label="unstable or diverged")
        a.set_xlabel(f"{key} ({_UNITS.get(key, '')})")
        a.set_ylabel("worse tip after 2 s (mm)")
        a.grid(True, which="both", alpha=0.3)
    for a in axes[1:].ravel()[len(keys):]:
        a.axis("off")
    if keys:
        axes[1, 0].legend(fontsize=7)
    fig.suptitle(f"Monte Carlo: a controller designed on the nominal arm on {n} plants it "
                 f"does not know (seed {result.seed})")
    fig.tight_layout()
    return control_plot(axes, fig)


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


def _with_fast_gain(base, name, k):
    """`base` (the default design's Gains) with the fast gain of ``designs[name]``."""
    shape = base.k.shape
    k = np.asarray(k, dtype=float)
    if k.shape != shape or not np.all(np.isfinite(k)):
        raise ValueError(f"designs[{name!r}] must be a finite gain of shape {shape}, "
                         f"got shape {k.shape}")
    return dataclasses.replace(base, k=k, results=dict(base.results))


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
                         claims=PAPER_TIP_CLAIMS, executor=None, progress=None):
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
    progress : bool or callable, optional
        A progress bar (`tlfmctl.workers.Progress`): None shows one for a study that
        runs more than a few seconds (a bar in a terminal or notebook, lines in a log);
        False none; a callable gets the lines.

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
    gains_of, errors = {}, {}
    for name, k in designs.items():
        if isinstance(k, Exception):
            errors[name] = f"the design failed: {k}"
            continue
        gains_of[name] = _with_fast_gain(base, name, k)
    jobs = [(arm.params, arm.n_modes, gains, T, after) for gains in gains_of.values()]
    runs = dict(zip(gains_of, _run_jobs(_tradeoff_run, jobs, executor, progress=progress,
                                          desc="fast_design_tradeoff")))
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
    fig, grid = axes_grid(ax, (1, 2), (11, 4.2))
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
    return control_plot(grid, fig)


# -- spillover: a design on two modes per link, on plants with more -------------------

SPILLOVER_SENSING = (None, (0.5, 1.0), (0.25, 0.5))
"""Default deflection sensing of `spillover_study`: the whole field (no observation
spillover), then two point pairs (fractions of each link's length): mid-span and tip,
where the third mode of link 1 leaks into the first two's coordinates with gains -7.6 and
12.8, and quarter- and mid-span, where it leaks with -51 and 33 (docs/model.md,
"Spillover")."""

SPILLOVER_ROLL_OFF = 200.0
"""Corner (Hz) of the roll-off tried on the default design in `spillover_study`: above
the design model's modes (the second clamped modes are at 22.9 and 61.2 Hz) and just
above the third (146 and 154 Hz). Lower corners destabilise the loop through their phase
lag at the leaked third mode (measured: 100 and 50 Hz do)."""


@dataclass
class SpilloverResult:
    """Fast designs made on the design model, run on plants with more modes per link.

    Arrays have leading shape (n_designs, n_sensing, n_plants).

    Attributes
    ----------
    designs : list of str
    sensing : list of str
        "whole field" (the plant's deflection projected on the design model's modes) or
        "points a, b" (`tlfmctl.controllers.modal_map`).
    plant_modes : list of int
        Modes per link of each plant.
    theta2 : ndarray
        Elbow angles of the linearisations (rad).
    gain_norm : ndarray, shape (n_designs,)
        ||k||_2 of each fast gain.
    roll_off : list of float or None
        Roll-off corner (Hz) of each design's fast loop, or None.
    max_real : ndarray
        Largest real part (1/s) of the whole loop linearised at rest over `theta2`.
    start_max_real : ndarray
        Largest real part (1/s) of the loop's Jacobian at the scenario's first instant
        (theta1 = 0.05 rad, the reference moving): a loop stable at rest can be unstable
        there, where the SMC's tanh is off its steepest slope.
    higher_modes : ndarray, object
        Per case, a list of (link, mode, open-loop Hz, structural damping, closed-loop
        Hz, closed-loop damping) for each plant mode the design model does not have, at
        the elbow angle where the loop's largest real part is largest.
    tip_after : ndarray, shape (..., 2)
        Largest tip deflection after 2 s of the paper's scenario (m); nan if it diverged.
    errors : ndarray, object
        Why a case has no run (`SimulationDiverged`), or None.
    """

    designs: list
    sensing: list
    plant_modes: list
    theta2: np.ndarray
    gain_norm: np.ndarray
    roll_off: list
    max_real: np.ndarray
    start_max_real: np.ndarray
    higher_modes: np.ndarray
    tip_after: np.ndarray
    errors: np.ndarray

    @property
    def stable(self):
        """Per case: the linearised loop is stable everywhere on the grid and the run
        did not diverge."""
        ran = np.vectorize(lambda e: e is None, otypes=[bool])(self.errors)
        return (self.max_real < 0) & ran

    def rows(self):
        """One dict per case, for tables and JSON."""
        out = []
        for index in np.ndindex(self.max_real.shape):
            d, s, p = index
            out.append({"design": self.designs[d], "sensing": self.sensing[s],
                        "plant_modes": self.plant_modes[p],
                        "gain_norm": float(self.gain_norm[d]),
                        "roll_off_Hz": self.roll_off[d],
                        "max_real": float(self.max_real[index]),
                        "start_max_real": float(self.start_max_real[index]),
                        "stable": bool(self.stable[index]),
                        "tip_after_2s_m": self.tip_after[index].tolist(),
                        "higher_modes": [[int(m[0]), int(m[1])] + [float(v) for v in m[2:]]
                                         for m in self.higher_modes[index]],
                        "error": self.errors[index]})
        return out

    def plot(self, ax=None):
        """Draw with `spillover_plot`."""
        return spillover_plot(self, ax=ax)


def _higher_mode_poles(lin, design, plant):
    """The closed-loop pole each plant mode beyond the design model's moves to: the
    eigenvalue (upper half-plane) whose eigenvector is most in that modal coordinate.
    Rows (link, mode, open Hz, open damping, closed Hz, closed damping)."""
    values, vectors = np.linalg.eig(lin.A)
    n = plant.n_dof
    upper = values.imag > 0
    q = np.abs(vectors[:n])
    share = q / np.maximum(np.linalg.norm(q, axis=0), 1e-300)
    rows = []
    offset = 2
    for link, (modes, c) in enumerate(zip(plant.modes, design.n_modes)):
        for j in range(c, modes.n_modes):
            k = offset + j
            pick = int(np.argmax(np.where(upper, share[k], -1.0)))
            s = values[pick]
            rows.append((link + 1, j + 1, modes.omega[j] / (2 * np.pi),
                         plant.params.modal_damping, abs(s) / (2 * np.pi), -s.real / abs(s)))
        offset += modes.n_modes
    return rows


def _spillover_case(params, design_modes, gains, roll_off, plant_modes, points, grid, T):
    with threadpool_limits(limits=1, user_api="blas"):
        design = TLFM(params, design_modes)
        plant = TLFM(params, plant_modes)
        loop = dict(plant=plant, sensor_points=points, roll_off=roll_off)
        worst, worst_lin = -np.inf, None
        for t in grid:
            lin = linearize_loop(design, gains, (np.pi / 4, t), **loop)
            m = float(lin.poles().real.max())
            if m > worst:
                worst, worst_lin = m, lin
        higher = _higher_mode_poles(worst_lin, design, plant)
        fused = FusedClosedLoop(design, gains, **loop)
        x0 = np.zeros(2 * plant.n_dof + (0 if roll_off is None else 2))
        x0[0] = PAPER_INITIAL_ANGLE
        start = float(np.linalg.eigvals(fused.jacobian(0.0, x0)).real.max())
    try:
        response = simulate("composite", T=T, arm=design, gains=gains, **loop)
    except SimulationDiverged as error:
        return worst, start, higher, np.full(2, np.nan), str(error)
    metrics = run_metrics(response, params)
    return worst, start, higher, np.array(metrics["max_abs_tip_deflection_after_2s_m"]), None


def spillover_study(arm=None, designs=None, *, plant_modes=(2, 3, 4),
                    sensor_points=SPILLOVER_SENSING, theta2=None, T=10.0, executor=None,
                    progress=None):
    """Control and observation spillover: fast designs made on the design model's modes,
    run on plants with more modes per link.

    Each case is one fast design (a gain kept with the default design's SMC, with or
    without a roll-off), one sensing of the deflections (`sensor_points` entry: None,
    the whole field, which leaves no observation spillover; or points, which the higher
    modes leak into) and one plant (the same parameters with `plant_modes` modes per
    link). Each case is linearised at rest over `theta2` (the whole loop,
    `tlfmctl.closedloop.linearize_loop`), its Jacobian taken at the scenario's first
    instant, and simulated in the paper's scenario.

    Parameters
    ----------
    arm : TLFM, optional
        The design model; default the rig with two modes per link.
    designs : dict of str to array_like or (array_like, float), optional
        Name to fast gain, or to (gain, roll-off corner in Hz). Default: the default
        design ("min-gain decay 0.2"), the same with a `SPILLOVER_ROLL_OFF` roll-off, an
        aggressive one ("min-gain decay 2"), an H-infinity tip design ("H-infinity tip
        r 1") and "no fast loop", from `fast_design_family`.
    plant_modes : sequence of int
        Modes per link of the plants, each at least the design model's.
    sensor_points : sequence of (None or sequence of float)
    theta2 : array_like, optional
        Elbow angles of the linearisations (rad); default 7 over the joint range.
    T : float
        Length of each run (s), more than 2.
    executor : concurrent.futures.Executor, optional
    progress : bool or callable, optional
        A progress bar (`tlfmctl.workers.Progress`): None shows one for a study that
        runs more than a few seconds (a bar in a terminal or notebook, lines in a log);
        False none; a callable gets the lines.

    Returns
    -------
    SpilloverResult

    Examples
    --------
    >>> res = spillover_study(designs={"none": np.zeros((2, 8))}, plant_modes=(3,),
    ...                       sensor_points=(None,), theta2=[0.0], T=2.1)
    >>> res.max_real.shape, bool(res.stable.all())
    ((1, 1, 1), True)
    """
    arm = TLFM() if arm is None else arm
    if not isinstance(arm, TLFM):
        raise ValueError(f"arm must be a TLFM, got {type(arm).__name__}")
    T = check_real("T", T)
    if T <= 2.0:
        raise ValueError(f"T must be more than 2 s (the tip is measured after 2 s), got {T!r}")
    grid = _workspace_grid(arm, theta2, 7)
    counts = []
    for n in plant_modes:
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or not (
                min(arm.n_modes) <= n <= MAX_MODES):
            raise ValueError(f"plant_modes must hold mode counts from the design model's "
                             f"{max(arm.n_modes)} to {MAX_MODES}, got {plant_modes!r}")
        counts.append(int(n))
    if not counts:
        raise ValueError("plant_modes must not be empty")
    _check_executor(executor)
    base = design_gains(arm)
    if designs is None:
        family = fast_design_family(arm, decays=(0.2, 2.0), bounded_decays=(),
                                    hinf_weights=(1.0,))
        designs = {name: k for name, k in family.items() if not isinstance(k, Exception)}
        default = "min-gain decay 0.2"
        if default in designs:
            designs = {default: designs[default],
                       f"{default} + roll-off {SPILLOVER_ROLL_OFF:g} Hz":
                       (designs[default], SPILLOVER_ROLL_OFF),
                       **{n: k for n, k in designs.items() if n != default}}
    gains_of, roll_offs = {}, {}
    for name, k in designs.items():
        roll_offs[name] = None
        if isinstance(k, tuple):
            if len(k) != 2:
                raise ValueError(f"designs[{name!r}] must be a gain or (gain, roll-off Hz), "
                                 f"got a tuple of {len(k)}")
            k, roll_offs[name] = k[0], check_real(f"designs[{name!r}] roll-off", k[1])
        gains_of[name] = _with_fast_gain(base, name, k)
    sensing = [None if p is None else tuple(float(v) for v in np.ravel(p))
               for p in sensor_points]
    if not sensing:
        raise ValueError("sensor_points must not be empty")
    labels = ["whole field" if p is None else "points " + ", ".join(f"{v:g}" for v in p)
              for p in sensing]
    cases = [(d, s, p) for d in range(len(gains_of)) for s in range(len(sensing))
             for p in range(len(counts))]
    names = list(gains_of)
    jobs = [(arm.params, arm.n_modes, gains_of[names[d]], roll_offs[names[d]], counts[p],
             sensing[s], grid, T) for d, s, p in cases]
    results = _run_jobs(_spillover_case, jobs, executor, progress=progress,
                       desc="spillover_study")
    shape3 = (len(names), len(sensing), len(counts))
    max_real, start = np.empty(shape3), np.empty(shape3)
    higher = np.empty(shape3, dtype=object)
    tips = np.empty(shape3 + (2,))
    errors = np.empty(shape3, dtype=object)
    for case, (worst, first, modes, tip, error) in zip(cases, results):
        max_real[case], start[case], tips[case], errors[case] = worst, first, tip, error
        higher[case] = modes
    return SpilloverResult(designs=names, sensing=labels, plant_modes=counts, theta2=grid,
                           gain_norm=np.array([np.linalg.norm(gains_of[n].k, 2)
                                               for n in names]),
                           roll_off=[roll_offs[n] for n in names], max_real=max_real,
                           start_max_real=start, higher_modes=higher, tip_after=tips,
                           errors=errors)


def spillover_plot(result, ax=None):
    """Where spillover bites: the loop's largest real part at rest against the plant's
    modes per link, one panel per sensing, one line per design; a crossing of zero is a
    design the unmodelled modes destabilise at rest, a black square one whose run in the
    paper's scenario diverges although it is stable at rest.

    Parameters
    ----------
    result : SpilloverResult
    ax : array of matplotlib.axes.Axes, one per sensing, optional

    Returns
    -------
    control.ControlPlot
        ``axes`` has shape (1, n_sensing).

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> res = SpilloverResult(["a"], ["whole field"], [2, 3], np.zeros(1), np.ones(1),
    ...     [None], np.array([[[-1.0, -0.5]]]), np.array([[[-1.0, -0.5]]]),
    ...     np.empty((1, 1, 2), dtype=object),
    ...     np.zeros((1, 1, 2, 2)), np.full((1, 1, 2), None, dtype=object))
    >>> spillover_plot(res).axes.shape
    (1, 1)
    """
    n = len(result.sensing)
    fig, grid = axes_grid(ax, (1, n), (5.5 * n, 4.2))
    for s, a in enumerate(grid[0]):
        for d, name in enumerate(result.designs):
            values = result.max_real[d, s]
            line, = a.plot(result.plant_modes, values, "o-",
                           label=f"{name} (||k|| {result.gain_norm[d]:.3g})")
            modes = np.array(result.plant_modes)
            unstable = values >= 0
            diverged = ~result.stable[d, s] & ~unstable
            a.plot(modes[unstable], values[unstable], "x", ms=10, color="r")
            a.plot(modes[diverged], values[diverged], "s", ms=11, mfc="none", color="k")
        a.axhline(0, color="k", lw=0.8)
        a.set_yscale("symlog", linthresh=1.0)
        a.set_xticks(result.plant_modes)
        a.set_xlabel("plant's modes per link (the design has 2)")
        a.set_ylabel("largest real part of the loop over theta2 (1/s)")
        a.set_title(f"deflections sensed: {result.sensing[s]}", fontsize=10)
        a.grid(True, alpha=0.3)
    grid[0, -1].legend(fontsize=7)
    fig.suptitle("Spillover: designs on two modes per link, plants with more (red x: "
                 "unstable at rest; black square: stable at rest, the run diverged)")
    fig.tight_layout()
    return control_plot(grid, fig)


# -- the controller's model against the plant: a table over controllers -------------

MISMATCH_CASES = {
    "nominal": {},
    "payload 0.5 kg, unknown": {"plant": {"payload_mass": 0.5}},
    "payload 0.5 kg, known": {"plant": {"payload_mass": 0.5}, "design": {"payload_mass": 0.5}},
    "3 modes per link": {"plant_modes": 3},
}
"""The plants of `model_mismatch`, by name: ``plant`` changes the plant's parameters,
``design`` the controller's (its gains redesigned there), ``plant_modes`` the plant's
modes per link (the controller keeps two)."""


@dataclass
class MismatchResult:
    """Each controller on each plant of `MISMATCH_CASES` (or the caller's).

    Attributes
    ----------
    controllers : list of str
    cases : list of str
    metrics : dict
        (controller, case) -> `run_metrics` of the run, or {} when it diverged.
    errors : dict
        (controller, case) -> the `SimulationDiverged` message, or None.
    gain_norm : dict
        (controller, case) -> ||k||_2 of the fast gain the controller was designed with
        (0 without a fast loop).
    """

    controllers: list
    cases: list
    metrics: dict
    errors: dict
    gain_norm: dict = None

    def value(self, name, controller, case, reduce=max):
        """A metric of one run reduced over its two joints/links (nan if it diverged)."""
        m = self.metrics[(controller, case)]
        return float(reduce(m[name])) if m else float("nan")

    def rows(self):
        """One dict per run, for tables and JSON."""
        return [{"controller": c, "case": k, "metrics": self.metrics[(c, k)],
                 "error": self.errors[(c, k)],
                 "fast_gain_norm": (self.gain_norm or {}).get((c, k))}
                for c in self.controllers for k in self.cases]

    def plot(self, ax=None):
        """Draw with `mismatch_plot`."""
        return mismatch_plot(self, ax=ax)


def _mismatch_run(params, controller, case, T):
    with threadpool_limits(limits=1, user_api="blas"):
        design = TLFM(params.replace(**case.get("design", {})))
        plant = TLFM(params.replace(**case.get("plant", {})), case.get("plant_modes", 2))
        gains = design_gains(design, controller)
    norm = 0.0 if gains.k is None else float(np.linalg.norm(gains.k, 2))
    try:
        response = simulate(controller, T=T, arm=design, gains=gains, plant=plant)
    except SimulationDiverged as error:
        return {}, str(error), norm
    return run_metrics(response, plant.params), None, norm


def model_mismatch(params=None, controllers=None, cases=None, *, T=10.0, executor=None,
                   progress=None):
    """Controllers in the paper's scenario on plants they do (not) know.

    Each controller is designed on its case's design model (the nominal arm unless the
    case says ``design``) and run on the case's plant.

    Parameters
    ----------
    params : TLFMParams, optional
        The nominal arm.
    controllers : sequence of str, optional
        Default every controller of `tlfmctl.registry.CONTROLLERS`.
    cases : dict, optional
        Name to case, as `MISMATCH_CASES` (the default).
    T : float
    executor : concurrent.futures.Executor, optional
    progress : bool or callable, optional
        A progress bar (`tlfmctl.workers.Progress`): None shows one for a study that
        runs more than a few seconds (a bar in a terminal or notebook, lines in a log);
        False none; a callable gets the lines.

    Returns
    -------
    MismatchResult

    Examples
    --------
    >>> res = model_mismatch(controllers=["rigid_only"], cases={"3 modes": {"plant_modes": 3}},
    ...                      T=0.2)
    >>> res.errors
    {('rigid_only', '3 modes'): None}
    """
    from .registry import CONTROLLERS

    params = TLFMParams() if params is None else params
    if not isinstance(params, TLFMParams):
        raise ValueError(f"params must be a TLFMParams, got {type(params).__name__}")
    controllers = list(CONTROLLERS) if controllers is None else list(controllers)
    for c in controllers:
        controller_spec(c)
    cases = dict(MISMATCH_CASES if cases is None else cases)
    for name, case in cases.items():
        unknown = set(case) - {"plant", "design", "plant_modes"}
        if not isinstance(case, dict) or unknown:
            raise ValueError(f"cases[{name!r}] must be a dict with keys 'plant', 'design', "
                             f"'plant_modes', got {case!r}")
    T = check_real("T", T)
    if T <= 0:
        raise ValueError(f"T must be positive (s), got {T!r}")
    keys = [(c, k) for c in controllers for k in cases]
    results = _run_jobs(_mismatch_run, [(params, c, cases[k], T) for c, k in keys], executor,
                       progress=progress, desc="model_mismatch")
    return MismatchResult(controllers=controllers, cases=list(cases),
                          metrics={key: r[0] for key, r in zip(keys, results)},
                          errors={key: r[1] for key, r in zip(keys, results)},
                          gain_norm={key: r[2] for key, r in zip(keys, results)})


def mismatch_plot(result, ax=None):
    """Tip vibration and tracking error after 2 s, per controller and case (log bars;
    a diverged run is marked above its group).

    Parameters
    ----------
    result : MismatchResult
    ax : array of two matplotlib.axes.Axes, optional

    Returns
    -------
    control.ControlPlot
        ``axes`` has shape (1, 2).

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> res = MismatchResult(["a"], ["nominal"], {("a", "nominal"): {}},
    ...                      {("a", "nominal"): "diverged"})
    >>> mismatch_plot(res).axes.shape
    (1, 2)
    """
    fig, grid = axes_grid(ax, (1, 2), (13, 4.5))
    width = 0.8 / max(len(result.cases), 1)
    x = np.arange(len(result.controllers))
    panels = (("max_abs_tip_deflection_after_2s_m", 1e3, "worse tip after 2 s (mm)"),
              ("max_abs_error_after_2s_rad", 1.0, "worse joint error after 2 s (rad)"))
    for a, (name, scale, label) in zip(grid[0], panels):
        for j, case in enumerate(result.cases):
            values = np.array([result.value(name, c, case) * scale
                               for c in result.controllers])
            a.bar(x + (j - (len(result.cases) - 1) / 2) * width,
                  np.where(np.isfinite(values), values, 0.0), width, label=case,
                  color=f"C{j}")
            for i in np.nonzero(~np.isfinite(values))[0]:
                a.annotate("diverged", (x[i] + (j - (len(result.cases) - 1) / 2) * width, 0),
                           xycoords=("data", "axes fraction"), xytext=(0, 4),
                           textcoords="offset points", rotation=90, fontsize=7,
                           color=f"C{j}", ha="center")
        if any(b.get_height() > 0 for b in a.patches):
            a.set_yscale("log")
        a.set_xticks(x)
        a.set_xticklabels(result.controllers, rotation=15)
        a.set_ylabel(label)
        a.grid(True, axis="y", which="both", alpha=0.3)
    grid[0, 0].legend(fontsize=7)
    fig.suptitle("Each controller on plants it knows and does not know")
    fig.tight_layout()
    return control_plot(grid, fig)


# -- how slowly can a design be sampled? ----------------------------------------------

@dataclass
class SampleTimeResult:
    """The largest sample time at which a design's sampled loop is stable.

    Attributes
    ----------
    sample_time : float or None
        The largest stable T found (s): the end of the first stable stretch of the scan,
        refined by bisection; None when even the shortest T of the scan is unstable.
    bounded : bool
        False when every T of the scan is stable (`sample_time` is then the scan's end).
    scan : list of (float, float)
        (T, largest abs(z) over the elbow angles) of the scan and the bisection.
    """

    sample_time: float | None
    bounded: bool
    scan: list


def max_stable_sample_time(arm=None, gains=None, *, controller="composite", theta2=None,
                           low=1e-7, high=0.05, points=31, rtol=1e-3, delay=False,
                           rate_filter=None):
    """The largest T at which a given design's sampled loop is stable.

    The design (`gains`, fixed) is run as `tlfmctl.closedloop.digital_controller` at T;
    its loop is linearised at rest (`tlfmctl.closedloop.linearize_sampled_loop`) at each
    elbow angle, and stable means every pole inside the unit circle. T is scanned over
    `points` geometric steps from `low` to `high`; the first stable-to-unstable step is
    then bisected to `rtol`.

    Parameters
    ----------
    arm : TLFM, optional
    gains : Gains, optional
        Default the continuous design (`tlfmctl.closedloop.design_gains(arm, controller)`):
        the paper's design sampled.
    controller : str
    theta2 : array_like, optional
        Elbow angles (rad); default 7 over the joint range.
    low, high : float
        The scan's ends (s), 0 < low < high.
    points : int
    rtol : float
        Relative width of the final bisection bracket.
    delay, rate_filter
        As `tlfmctl.closedloop.digital_controller`.

    Returns
    -------
    SampleTimeResult

    Examples
    --------
    >>> res = max_stable_sample_time(theta2=[0.0], points=9, rtol=0.1)
    >>> res.bounded, res.sample_time < 1e-4
    (True, True)
    """
    from .closedloop import linearize_sampled_loop

    arm = TLFM() if arm is None else arm
    if not isinstance(arm, TLFM):
        raise ValueError(f"arm must be a TLFM, got {type(arm).__name__}")
    gains = design_gains(arm, controller) if gains is None else gains
    grid = _workspace_grid(arm, theta2, 7)
    low, high, rtol = (check_real(n, v) for n, v in (("low", low), ("high", high),
                                                     ("rtol", rtol)))
    if not 0 < low < high:
        raise ValueError(f"low and high must satisfy 0 < low < high (s), got {low!r}, {high!r}")
    if not 0 < rtol < 1:
        raise ValueError(f"rtol must be in (0, 1), got {rtol!r}")
    if isinstance(points, bool) or not isinstance(points, (int, np.integer)) or points < 2:
        raise ValueError(f"points must be an integer of at least 2, got {points!r}")
    scan = []

    def radius(ts):
        r = max(float(np.abs(linearize_sampled_loop(
            arm, gains, (np.pi / 4, t), controller=controller, sample_time=ts, delay=delay,
            rate_filter=rate_filter).poles()).max()) for t in grid)
        scan.append((float(ts), r))
        return r

    times = np.geomspace(low, high, int(points))
    if radius(times[0]) >= 1:
        return SampleTimeResult(None, True, scan)
    stable = times[0]
    for ts in times[1:]:
        if radius(ts) >= 1:
            unstable = ts
            break
        stable = ts
    else:
        return SampleTimeResult(float(stable), False, scan)
    while unstable - stable > rtol * stable:
        mid = np.sqrt(stable * unstable)
        if radius(mid) < 1:
            stable = mid
        else:
            unstable = mid
    return SampleTimeResult(float(stable), True, scan)


def reference_moves(references, tolerance=1e-12):
    """Where a reference moves: True at each sample at which any row of `references`,
    shape (joints, samples), differs from the sample before by more than `tolerance`.

    Examples
    --------
    >>> reference_moves([[0.0, 0.0, 1.0, 1.0], [0.0, 0.0, 0.0, 2.0]]).tolist()
    [False, False, True, True]
    """
    ref = np.atleast_2d(np.asarray(references, dtype=float))
    out = np.zeros(ref.shape[1], dtype=bool)
    out[1:] = np.any(np.abs(np.diff(ref, axis=1)) > tolerance, axis=0)
    return out


def step_settling(response, tolerance=math.radians(0.5)):
    """How long the joints take to settle after each step of a stepped reference (s).

    A step is where either joint's reference starts to move; joint i has settled after
    it once abs(theta_i - final_i) <= `tolerance` until the next step, final_i its reference
    just before that next step (or the run's end).

    Returns
    -------
    list of (float, list of float)
        (step time, [settling time of joint 0, joint 1]); a joint that never settles
        before the next step gets the whole interval.

    Examples
    --------
    >>> import control as ct
    >>> t = np.arange(0.0, 4.0, 0.01)
    >>> ref = np.where(t >= 1.0, 0.1, 0.0)
    >>> theta = np.where(t >= 1.5, 0.1, 0.0)
    >>> r = ct.TimeResponseData(t, np.array([theta, theta, ref, ref]),
    ...     output_labels=["theta[0]", "theta[1]", "theta_d[0]", "theta_d[1]"],
    ...     issiso=False)
    >>> step_settling(r)
    [(1.0, [0.5, 0.5])]
    """
    tolerance = check_real("tolerance", tolerance)
    if tolerance <= 0:
        raise ValueError(f"tolerance must be positive (rad), got {tolerance!r}")
    labels = list(response.output_labels)
    missing = [s for s in ("theta[0]", "theta_d[0]") if s not in labels]
    if missing:
        raise ValueError(f"response lacks the outputs {missing}")
    t = np.asarray(response.time)
    ref = np.array([response.outputs[labels.index(f"theta_d[{i}]")] for i in range(2)])
    theta = np.array([response.outputs[labels.index(f"theta[{i}]")] for i in range(2)])
    moving = reference_moves(ref)
    starts = np.nonzero(moving & ~np.r_[False, moving[:-1]])[0]
    out = []
    for k, s0 in enumerate(starts):
        s1 = starts[k + 1] if k + 1 < len(starts) else len(t)
        times = []
        for i in range(2):
            off = np.nonzero(np.abs(theta[i, s0:s1] - ref[i, s1 - 1]) > tolerance)[0]
            settled = s0 if not len(off) else min(s0 + off[-1] + 1, s1 - 1)
            times.append(round(float(t[settled] - t[s0]), 6))
        out.append((round(float(t[s0]), 6), times))
    return out
