"""Sweeps over the workspace and the payload: one gain on the fast subsystem
(`workspace_sweep`) or on the whole linearised loop (`closed_loop_sweep`)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._plotting import axes_grid, control_plot
from ..analysis import (GainResult, closed_loop_poles,
                       controllability, loop_margins, state_feedback_margins)
from ..closedloop import linearize_loop, loop_at_plant_input
from ..model import TLFM
from ..params import check_bool, check_instance, check_real
from ..perturbation import fast_matrices
from ..registry import FAST_DAMPING, controller_spec
from ..workers import blas_held
from .jobs import check_executor, run_jobs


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
    with blas_held():
        arm = TLFM(params, n_modes)
        return [_sweep_point(arm, t, gain, timescale, damping, margins) for t in grid]


def workspace_grid(arm, theta2, points):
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
    check_instance("arm", arm, TLFM)
    grid = workspace_grid(arm, theta2, 91)
    damping = check_bool("damping", damping)
    margins = check_bool("margins", margins)
    if timescale not in ("fast", "real"):
        raise ValueError(f"timescale must be 'fast' or 'real', got {timescale!r}")
    check_executor(executor)
    payloads = _payloads(arm, payload_mass)
    jobs = [(arm.params.replace(payload_mass=float(p)), arm.n_modes, grid, gain, timescale,
             damping, margins) for p in payloads]
    return _sweep_result(grid, payloads, run_jobs(_sweep_payload, jobs, executor), timescale)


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


def check_controller_model(controller_model):
    if controller_model not in CONTROLLER_MODELS:
        raise ValueError(f"controller_model must be one of {list(CONTROLLER_MODELS)}, got "
                         f"{controller_model!r}")
    return controller_model


def _loop_sweep_payload(nominal, params, n_modes, grid, gains, controller, theta1,
                        controller_model):
    with blas_held():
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
    check_instance("arm", arm, TLFM)
    controller_spec(controller)
    grid = workspace_grid(arm, theta2, 19)
    theta1 = check_real("theta1", theta1)
    check_controller_model(controller_model)
    check_executor(executor)
    payloads = _payloads(arm, payload_mass)
    jobs = [(arm.params, arm.params.replace(payload_mass=float(p)), arm.n_modes, grid, gains,
             controller, float(theta1), controller_model) for p in payloads]
    return _sweep_result(grid, payloads, run_jobs(_loop_sweep_payload, jobs, executor,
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
