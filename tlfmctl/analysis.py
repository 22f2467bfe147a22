"""Linear analysis of state-feedback loops: controllability, poles, loop transfer, margins.

The objects analysed are state-space plants (A, B), typically the fast subsystem of eq.
(15) from `tlfmctl.perturbation`, a state-feedback gain k (eq. 37) from `tlfmctl.lmi` or a
baseline, and loop transfers L(s) such as the composite loop broken at the plant input
(`tlfmctl.closedloop.loop_at_plant_input`). Frequency responses and margins are
python-control's (`frequency_response`, `stability_margins`, `disk_margins`).

Each computing function returns a result object with array fields; each ``*_plot``
function (and each result's ``plot()``) draws one, returns a `control.ControlPlot` and takes
``ax=``, as python-control's plots do. Nothing here simulates or sweeps: studies over the
workspace, payloads and random arms are in `tlfmctl.studies`. Delay margins are
`tlfmctl.delays`' (`delay_margin`, `sampled_delay_margin`), re-exported here.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import control as ct
import numpy as np
import scipy.linalg
from scipy.optimize import minimize_scalar

from ._plotting import axes_grid, control_plot
from .delays import (DelayMarginResult, SampledDelayMargin, channel_loops, delay_margin,
                     sampled_delay_margin, unit_feedback)
from .lmi import GainResult, plant_matrices

__all__ = ["ControllabilityResult", "controllability", "controllability_plot",
           "PoleResult", "closed_loop_poles", "poles_plot", "loop_transfer", "channel_loop",
           "MarginResult", "state_feedback_margins", "loop_margins", "margins_plot",
           "stability_margins", "DelayMarginResult", "delay_margin", "SampledDelayMargin",
           "sampled_delay_margin"]


def _gain_matrix(k, m, n):
    if isinstance(k, GainResult):
        k = k.gain
    array = np.asarray(k, dtype=float) if not isinstance(k, (str, bytes)) else None
    if array is None or array.shape != (m, n):
        raise ValueError(f"k must be a gain of shape {(m, n)}, got "
                         f"{np.shape(k) if array is not None else repr(k)}")
    if not np.all(np.isfinite(array)):
        raise ValueError("k must be finite, it holds NaN or inf")
    return array


# -- controllability ---------------------------------------------------------------------

@dataclass
class ControllabilityResult:
    """Kalman rank and PBH test of (A, B).

    Attributes
    ----------
    rank : int
        Numerical rank of the Kalman matrix [B, AB, ..., A^(n-1) B], with A scaled by its
        norm (rank-preserving) so the powers stay representable.
    n_states : int
    tolerance : float
        Singular values of the Kalman matrix below this count as zero: ``tol`` if given,
        else max(shape) * machine epsilon * largest singular value.
    kalman_singular_values : ndarray
        Descending, divided by the largest (all zero when B = 0).
    eigenvalues : ndarray
        Eigenvalues of A, one per PBH test.
    pbh : ndarray
        sigma_min([A - lambda_i I, B]) / ||[A, B]||_2 for each eigenvalue: zero for an
        uncontrollable mode, small for one the inputs barely reach.
    """

    rank: int
    n_states: int
    tolerance: float
    kalman_singular_values: np.ndarray
    eigenvalues: np.ndarray
    pbh: np.ndarray

    @property
    def controllable(self):
        """Full Kalman rank."""
        return self.rank == self.n_states

    @property
    def weakest(self):
        """Index of the mode with the smallest PBH value."""
        return int(np.argmin(self.pbh))

    def plot(self, ax=None):
        """Draw with `controllability_plot`."""
        return controllability_plot(self, ax=ax)


def controllability(A, B, tol=None):
    """Kalman rank and per-mode PBH test of (A, B).

    Parameters
    ----------
    A : array_like, shape (n, n)
    B : array_like, shape (n, m)
    tol : float, optional
        Rank tolerance on the singular values of the (scaled) Kalman matrix.

    Returns
    -------
    ControllabilityResult

    Examples
    --------
    >>> A = np.diag([-1.0, -2.0])
    >>> res = controllability(A, np.array([[1.0], [0.0]]))
    >>> res.rank, res.controllable, res.weakest
    (1, False, 1)
    >>> controllability(A, np.zeros((2, 1))).rank  # no input reaches anything
    0
    """
    a, b = plant_matrices((A, B))
    n = a.shape[0]
    if n == 0:
        raise ValueError("A must have at least one state, got shape (0, 0)")
    if tol is not None:
        if isinstance(tol, bool) or not np.isfinite(tol) or tol < 0:
            raise ValueError(f"tol must be non-negative and finite, got {tol!r}")
    scale = max(np.linalg.norm(a, 2), 1e-300)
    blocks = [b]
    for _ in range(n - 1):
        blocks.append((a / scale) @ blocks[-1])
    kalman = np.hstack(blocks)
    sv = np.linalg.svd(kalman, compute_uv=False)
    top = sv[0] if sv.size else 0.0
    if tol is None:
        tol = max(kalman.shape) * np.finfo(float).eps * top
    rank = int(np.sum(sv > tol)) if top > 0 else 0
    values = scipy.linalg.eigvals(a)
    norm_ab = np.linalg.norm(np.hstack([a, b]), 2)
    pbh = np.array([np.linalg.svd(np.hstack([a - lam * np.eye(n), b]),
                                  compute_uv=False)[-1] for lam in values])
    pbh = pbh / norm_ab if norm_ab > 0 else np.zeros(n)
    return ControllabilityResult(rank=rank, n_states=n, tolerance=float(tol),
                                 kalman_singular_values=sv / top if top > 0 else sv,
                                 eigenvalues=values, pbh=pbh)


def controllability_plot(result, ax=None):
    """Bar chart of the PBH value of each mode against its frequency.

    Parameters
    ----------
    result : ControllabilityResult
    ax : matplotlib.axes.Axes, optional

    Returns
    -------
    control.ControlPlot

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> cplt = controllability_plot(controllability(np.diag([-1.0, -2.0]), [[1.0], [1.0]]))
    >>> cplt.axes[0, 0].get_yscale()
    'log'
    """
    fig, axes = axes_grid(ax, (1, 1), (6, 3.5))
    a = axes[0, 0]
    freq = np.abs(result.eigenvalues)
    order = np.argsort(freq)
    labels = [f"{freq[i]:.3g}" + ("+" if result.eigenvalues[i].imag >= 0 else "-")
              for i in order]
    # a PBH value of exactly zero (uncontrollable) has no place on a log axis: draw it at
    # the bottom of the axis, in red
    floor = max(result.pbh[result.pbh > 0].min() / 10, 1e-18) if np.any(result.pbh > 0) else 1e-18
    shown = np.where(result.pbh[order] > 0, result.pbh[order], floor)
    colors = ["C0" if v > 0 else "C3" for v in result.pbh[order]]
    a.bar(range(len(order)), shown, color=colors)
    a.set_xticks(range(len(order)), labels, rotation=45, fontsize=8)
    a.set_yscale("log")
    a.set_xlabel("mode |lambda| (rad per time unit), +/- imaginary part")
    a.set_ylabel("PBH sigma_min / ||[A B]||")
    a.set_title(f"Controllability: Kalman rank {result.rank}/{result.n_states}; "
                f"weakest mode |lambda| = {freq[result.weakest]:.3g}")
    a.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    return control_plot(axes, fig)


# -- poles -------------------------------------------------------------------------------

@dataclass
class PoleResult:
    """Closed-loop poles of A - B k with damping ratios and natural frequencies."""

    poles: np.ndarray
    damping: np.ndarray
    natural_frequency: np.ndarray

    @property
    def stable(self):
        """Every pole in the open left half-plane."""
        return bool(np.all(self.poles.real < 0))

    @property
    def min_damping(self):
        """The least damping ratio over the poles."""
        return float(self.damping.min())

    def plot(self, ax=None, damping_lines=(0.02, 0.1, 0.3)):
        """Draw with `poles_plot`."""
        return poles_plot(self, ax=ax, damping_lines=damping_lines)


def poles_plot(result, ax=None, damping_lines=(0.02, 0.1, 0.3), label="closed-loop poles"):
    """Pole map of a `PoleResult` with rays of constant damping ratio.

    Parameters
    ----------
    result : PoleResult
    ax : matplotlib.axes.Axes, optional
    damping_lines : sequence of float
        Damping ratios whose rays are drawn.
    label : str
        Legend entry of the poles.

    Returns
    -------
    control.ControlPlot

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> res = closed_loop_poles([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]], [[1.0, 1.0]])
    >>> res.plot().axes[0, 0].get_xlabel()
    'real part'
    """
    fig, axes = axes_grid(ax, (1, 1), (5, 4.5))
    a = axes[0, 0]
    p = result.poles
    reach = max(np.abs(p).max(), 1e-12) * 1.1
    for zeta in damping_lines:
        angle = np.arccos(zeta)
        for sign in (1, -1):
            a.plot([0, -reach * np.cos(angle)], [0, sign * reach * np.sin(angle)], ":",
                   color="0.6", lw=0.8)
        a.text(-reach * np.cos(angle), reach * np.sin(angle), f"zeta {zeta:g}", fontsize=7,
               color="0.4")
    a.plot(p.real, p.imag, "x", ms=8, label=label)
    a.axvline(0, color="k", lw=0.8)
    a.set_xlabel("real part")
    a.set_ylabel("imaginary part")
    a.set_title(f"Poles: least damping {result.min_damping:.3g}, "
                f"slowest real part {p.real.max():.3g}")
    a.grid(True, alpha=0.3)
    legend = a.legend(fontsize=8)
    fig.tight_layout()
    cplt = control_plot(axes, fig)
    cplt.legend = np.array([[legend]], dtype=object)
    return cplt


def closed_loop_poles(A, B, k):
    """Poles of the fast loop A - B k (eq. 39), sorted by natural frequency.

    Parameters
    ----------
    A, B : array_like
    k : array_like or GainResult
        Gain of tau_f = -k x_f.

    Returns
    -------
    PoleResult

    Examples
    --------
    >>> res = closed_loop_poles([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]], [[1.0, 1.0]])
    >>> res.damping.round(3)
    array([0.5, 0.5])
    """
    a, b = plant_matrices((A, B))
    kk = _gain_matrix(k, b.shape[1], a.shape[0])
    poles = np.linalg.eigvals(a - b @ kk)
    wn = np.abs(poles)
    order = np.lexsort((poles.imag, wn))
    poles, wn = poles[order], wn[order]
    damping = np.where(wn > 0, -poles.real / np.where(wn > 0, wn, 1.0), -np.sign(poles.real))
    return PoleResult(poles=poles, damping=damping, natural_frequency=wn)


# -- loop transfer and margins -----------------------------------------------------------

def loop_transfer(system, k, name="L"):
    """The loop broken at the plant input: L(s) = k (sI - A)^-1 B, as a StateSpace.

    With u = -k x the loop closes as u = -L u; margins below are for that negative
    feedback. Inputs follow the plant's inputs (``tau_f[i]``); outputs are ``k_x[i]``,
    the feedback torque before its sign.

    Parameters
    ----------
    system : control.StateSpace or (A, B)
    k : array_like or GainResult
    name : str

    Returns
    -------
    control.StateSpace

    Examples
    --------
    >>> L = loop_transfer(([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]]), [[1.0, 2.0]])
    >>> L.input_labels, L.output_labels
    (['u[0]'], ['k_x[0]'])
    """
    a, b = plant_matrices(system)
    kk = _gain_matrix(k, b.shape[1], a.shape[0])
    inputs = (system.input_labels if isinstance(system, ct.StateSpace)
              else [f"u[{i}]" for i in range(b.shape[1])])
    outputs = [f"k_x[{i}]" for i in range(b.shape[1])]
    states = (system.state_labels if isinstance(system, ct.StateSpace) else None)
    return ct.ss(a, b, kk, np.zeros((b.shape[1], b.shape[1])), inputs=inputs,
                 outputs=outputs, states=states, name=name)


def _check_channel(channel, m):
    if (isinstance(channel, (bool, np.bool_)) or not isinstance(channel, (int, np.integer))
            or not 0 <= channel < m):
        raise ValueError(f"channel must be an integer in 0..{m - 1}, got {channel!r}")
    return int(channel)


def channel_loop(system, k, channel):
    """Loop-at-a-time transfer of one input channel, the other channels closed.

    L_i(s) = k_i (sI - A + B_j k_j)^-1 b_i for j != i: what the i-th actuator sees when
    its own loop is opened.

    Parameters
    ----------
    system : control.StateSpace or (A, B)
    k : array_like or GainResult
    channel : int

    Returns
    -------
    control.StateSpace
        SISO, named after the channel's input.

    Examples
    --------
    >>> L0 = channel_loop((np.eye(2) * -1.0, np.eye(2)), np.eye(2), 0)
    >>> L0.ninputs, L0.noutputs
    (1, 1)
    """
    a, b = plant_matrices(system)
    m = b.shape[1]
    kk = _gain_matrix(k, m, a.shape[0])
    channel = _check_channel(channel, m)
    others = [j for j in range(m) if j != channel]
    a_i = a - b[:, others] @ kk[others]
    return ct.ss(a_i, b[:, [channel]], kk[[channel]], [[0.0]], name=f"L{channel}")


@dataclass
class MarginResult:
    """Loop-at-a-time stability margins of each input channel of a loop.

    Attributes
    ----------
    gain_margin : ndarray
        Classical gain margin of each channel (factor; inf when the phase never crosses
        -180 deg), from `control.stability_margins`.
    phase_margin : ndarray
        Classical phase margin (deg; inf when abs(L) never crosses 1).
    gain_crossover, phase_crossover : ndarray
        Frequencies of those crossings (rad per time unit of the plant).
    disk_margin : ndarray
        Balanced disk margin alpha (Seiler, Packard & Gahinet 2020) from
        `control.disk_margins`'s balanced (skew 0) formula on `frequencies`, refined at its
        worst frequency; 0 if the closed loop is unstable.
    disk_gain_margin : ndarray, shape (m, 2)
        The gain interval [(2 - a) / (2 + a), (2 + a) / (2 - a)] the disk guarantees.
    disk_phase_margin : ndarray
        2 arctan(alpha / 2) (deg).
    frequencies : ndarray
        The grid used (rad per `time_unit`).
    loops : list of control.StateSpace
        The SISO channel loops.
    closed_loop_stable : bool
    channels : list of str
        Name of each channel (the input the loop is broken at).
    description : str
        Which loop this is, in words (used as the plot's title).
    time_unit : str
        The loop's unit of time: ``"s"`` (python-control's convention for a system,
        and what ``dt`` is in), or e.g. the fast time scale's for the fast subsystem.
    """

    gain_margin: np.ndarray
    phase_margin: np.ndarray
    gain_crossover: np.ndarray
    phase_crossover: np.ndarray
    disk_margin: np.ndarray
    disk_gain_margin: np.ndarray
    disk_phase_margin: np.ndarray
    frequencies: np.ndarray
    loops: list = field(default_factory=list)
    closed_loop_stable: bool = True
    channels: list = field(default_factory=list)
    description: str = ""
    time_unit: str = "s"

    def plot(self, ax=None):
        """Draw with `margins_plot`."""
        return margins_plot(self, ax=ax)


def _frequency_grid(a, points, dt=0):
    """Frequencies (rad/s) from the poles' natural frequencies / 100 to x 100, with
    points just either side of each; for a discrete-time A (sample time dt) the poles'
    equivalents abs(log z) / dt, the grid cut at the Nyquist frequency pi / dt."""
    if isinstance(points, bool) or not isinstance(points, (int, np.integer)) or points < 10:
        raise ValueError(f"points must be an integer of at least 10, got {points!r}")
    poles = np.linalg.eigvals(a)
    if dt:
        poles = np.log(poles[np.abs(poles) > 0].astype(complex)) / dt
    wn = np.abs(poles)
    wn = wn[wn > 0]
    low = (wn.min() if wn.size else 1.0) / 100
    high = (wn.max() if wn.size else 1.0) * 100
    grid = np.concatenate([np.geomspace(low, high, int(points)), wn * (1 + 1e-3),
                           wn * (1 - 1e-3)])
    if dt:
        nyquist = np.pi / dt
        grid = np.append(grid[grid < nyquist], nyquist)
    return np.unique(grid)


def _siso_response(loop, omega):
    """L(j omega) of a SISO StateSpace, C (j omega I - A)^-1 B + D, by one batched solve.

    The same computation as python-control's `frequency_response` without slycot (a
    solve per frequency, exact also for a defective A, unlike an eigendecomposition),
    with all frequencies in one LAPACK call: the sweeps evaluate thousands of loops."""
    a = np.asarray(loop.A, dtype=float)
    n = a.shape[0]
    point = 1j * np.asarray(omega, dtype=float)
    if loop.dt:  # a discrete loop on the unit circle, z = exp(j omega T)
        point = np.exp(point * loop.dt)
    shifted = point[:, None, None] * np.eye(n) - a
    rhs = np.broadcast_to(np.asarray(loop.B, dtype=complex), (len(omega), n, 1))
    x = np.linalg.solve(shifted, rhs)[..., 0]
    return x @ np.asarray(loop.C, dtype=float)[0] + float(np.asarray(loop.D)[0, 0])


def _disk_margin(loop, omega):
    """Balanced disk margin alpha = 1 / max |S - 1/2| of a SISO loop (the skew-0 margin of
    `control.disk_margins`, Seiler, Packard & Gahinet 2020) on the grid, refined at its
    peak by a bounded scalar search between the grid's neighbours."""
    def distance(w):
        return np.abs(1.0 / (1.0 + _siso_response(loop, w)) - 0.5)

    dist = distance(omega)
    j = int(np.argmax(dist))
    peak = dist[j]
    lo, hi = np.log(omega[max(j - 1, 0)]), np.log(omega[min(j + 1, omega.size - 1)])
    if hi > lo:
        refine = minimize_scalar(lambda lw: -distance(np.exp([lw]))[0], bounds=(lo, hi),
                                 method="bounded", options={"xatol": 1e-10})
        peak = max(peak, -refine.fun)
    return float(1.0 / peak)


def _siso_margins(loop, omega, stable):
    """Classical margins and the balanced disk margin of one SISO loop (negative
    feedback)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        gm, pm, _, wpc, wgc, _ = ct.stability_margins(loop)
    if not stable:
        return gm, pm, wgc, wpc, 0.0
    return gm, pm, wgc, wpc, _disk_margin(loop, omega)


def _time_unit(time_unit):
    if not isinstance(time_unit, str) or not time_unit.strip():
        raise ValueError(f"time_unit must be a non-empty string (e.g. 's'), got "
                         f"{time_unit!r}")
    return time_unit


def _margin_result(loops, omega, stable, channels, description, time_unit="s"):
    rows = np.array([_siso_margins(loop, omega, stable) for loop in loops], dtype=float)
    gm, pm, wg, wp, alpha = rows.T
    with np.errstate(divide="ignore", invalid="ignore"):
        low = np.where(alpha < 2, (2 - alpha) / (2 + alpha), 0.0)
        high = np.where(alpha < 2, (2 + alpha) / (2 - alpha), np.inf)
    return MarginResult(gain_margin=gm, phase_margin=pm, gain_crossover=wg,
                        phase_crossover=wp, disk_margin=alpha,
                        disk_gain_margin=np.stack([low, high], axis=1),
                        disk_phase_margin=np.degrees(2 * np.arctan(alpha / 2)),
                        frequencies=omega, loops=list(loops), closed_loop_stable=stable,
                        channels=list(channels), description=description,
                        time_unit=time_unit)


def state_feedback_margins(system, k, points=2000, *, time_unit="s"):
    """Gain, phase and disk margins of each input channel of the loop u = -k x.

    Loop-at-a-time: channel i is opened with the other channels closed (`channel_loop`).
    Classical margins come from `control.stability_margins`; the balanced disk margin is
    `control.disk_margins`'s skew-0 formula on a logarithmic grid spanning the loop's modes
    (and just either side of each), refined at its worst point, with the frequency
    response solved at all frequencies in one call (tests compare it with
    `control.disk_margins`). It is a loop-at-a-time margin, not the
    simultaneous multi-loop disk margin.

    Parameters
    ----------
    system : control.StateSpace or (A, B)
    k : array_like or GainResult
    points : int
        Grid points for the disk margin (at least 10).
    time_unit : str
        The plant's unit of time, for the frequencies' labels: ``"s"``, or for the
        fast subsystem (15) its fast time scale (``"fast time unit"``).

    Returns
    -------
    MarginResult

    Examples
    --------
    >>> res = state_feedback_margins(([[-1.0]], [[1.0]]), [[3.0]])
    >>> float(res.disk_margin[0].round(3)), bool(res.gain_margin[0] == np.inf)
    (2.0, True)
    """
    time_unit = _time_unit(time_unit)
    a, b = plant_matrices(system)
    m = b.shape[1]
    kk = _gain_matrix(k, m, a.shape[0])
    stable = bool(np.all(np.linalg.eigvals(a - b @ kk).real < 0))
    omega = _frequency_grid(a - b @ kk, points)
    channels = (list(system.input_labels) if isinstance(system, ct.StateSpace)
                else [f"u[{i}]" for i in range(m)])
    return _margin_result([channel_loop((a, b), kk, i) for i in range(m)], omega, stable,
                          channels, "state feedback u = -k x broken at each plant input "
                          "(other channels closed)", time_unit)


def stability_margins(system, k, points=2000):
    """Deprecated alias of `state_feedback_margins` (0.1 name, which shadowed
    `control.stability_margins` with another signature; removed in 0.3).

    Examples
    --------
    >>> import warnings
    >>> with warnings.catch_warnings(record=True):
    ...     res = stability_margins(([[-1.0]], [[1.0]]), [[3.0]])
    >>> bool(res.closed_loop_stable)
    True
    """
    warnings.warn("tlfmctl.analysis.stability_margins is deprecated: use "
                  "state_feedback_margins (control.stability_margins is another function)",
                  DeprecationWarning, stacklevel=2)
    return state_feedback_margins(system, k, points)


def loop_margins(loop, points=2000, *, time_unit="s"):
    """Loop-at-a-time margins of any square MIMO loop transfer L (negative feedback).

    Channel i's loop is L with the other channels closed through unit negative feedback,
    its (i, i) entry; margins as in `state_feedback_margins`. Use it on the composite loop
    broken at the plant input (`tlfmctl.closedloop.loop_at_plant_input`), or on a sampled
    one (`tlfmctl.closedloop.sampled_loop_at_plant_input`): a discrete-time loop (dt > 0)
    is evaluated at z = exp(j omega dt) up to the Nyquist frequency pi / dt, and is
    stable when its closed-loop poles are inside the unit circle.

    Parameters
    ----------
    loop : control.StateSpace
        Square, m inputs and m outputs.
    points : int
    time_unit : str
        The loop's unit of time for the labels (``"s"``: python-control's convention).

    Returns
    -------
    MarginResult

    Examples
    --------
    >>> res = loop_margins(ct.ss([[-1.0]], [[1.0]], [[3.0]], [[0.0]]))
    >>> float(res.disk_margin[0].round(3))
    2.0

    L(z) = 0.5 / (z - 0.5) sampled at 0.1 s: abs(S - 1/2) = abs(0.5 - 0.5 / z) peaks at
    1 at z = -1, the Nyquist frequency, so the disk margin is 1:

    >>> res = loop_margins(ct.ss([[0.5]], [[1.0]], [[0.5]], [[0.0]], 0.1))
    >>> bool(res.closed_loop_stable), float(res.disk_margin[0].round(3))
    (True, 1.0)
    """
    time_unit = _time_unit(time_unit)
    if not isinstance(loop, ct.StateSpace) or loop.ninputs != loop.noutputs:
        raise ValueError(f"loop must be a square StateSpace, got {loop!r}")
    if loop.dt is True:
        raise ValueError("loop must have a numeric timebase: dt = 0 (continuous) or the "
                         "sample time (s), got dt = True (unspecified)")
    closed, stable = unit_feedback(loop)
    omega = _frequency_grid(closed.A, points, loop.dt)
    return _margin_result(channel_loops(loop), omega, stable, list(loop.input_labels),
                          f"loop {loop.name!r} broken at each input (other channels closed)",
                          time_unit)


def readable_phase(response):
    """The phase (deg) of a frequency response, wrapped into (-315, 45] with a break (NaN)
    at each wrap: the -180 deg line, where the classical margins are read, lies inside
    the window, and so does a phase near 0 (a loop's low-frequency end). Unwrapped, a
    loop through lightly damped flexible modes climbs by 360 deg at each lost pair (the
    composite loop's joint-2 channel to +600 deg).

    Examples
    --------
    >>> readable_phase(np.exp(1j * np.radians([10.0, -90.0, -200.0, -300.0, -330.0])))
    array([  10.,  -90., -200., -300.,   nan])
    """
    phase = np.degrees(np.unwrap(np.angle(np.asarray(response, dtype=complex))))
    wrapped = 45.0 - np.mod(45.0 - phase, 360.0)
    wrapped[np.flatnonzero(np.abs(np.diff(wrapped)) > 180.0) + 1] = np.nan
    return wrapped


def margins_plot(result, ax=None):
    """Bode plot (magnitude and phase) of each channel loop with its margins marked.

    Parameters
    ----------
    result : MarginResult
    ax : array of matplotlib.axes.Axes, shape (2, n_channels), optional

    Returns
    -------
    control.ControlPlot
        ``axes`` has shape (2, n_channels): magnitude above phase.

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> cplt = margins_plot(state_feedback_margins(([[-1.0]], [[1.0]]), [[3.0]]))
    >>> cplt.axes.shape
    (2, 1)
    """
    m = len(result.loops)
    fig, axes = axes_grid(ax, (2, m), (5 * m, 5.5))
    w = result.frequencies
    names = result.channels or [f"channel {i}" for i in range(m)]
    for i, loop in enumerate(result.loops):
        resp = ct.frequency_response(loop, w)
        mag_ax, ph_ax = axes[0, i], axes[1, i]
        mag_ax.loglog(w, np.abs(resp.complex).ravel(), color="C0")
        mag_ax.axhline(1.0, color="k", lw=0.8, ls=":")
        ph_ax.semilogx(w, readable_phase(resp.complex.ravel()), color="C0")
        ph_ax.axhline(-180, color="k", lw=0.8, ls=":")
        gm, pm, dm = result.gain_margin[i], result.phase_margin[i], result.disk_margin[i]
        gm_text = "inf" if not np.isfinite(gm) else f"{20 * np.log10(gm):.1f}"
        mag_ax.set_title(f"loop at {names[i]}: GM {gm_text} dB, PM {pm:.1f} deg, "
                         f"disk {dm:.2f}", fontsize=9)
        if np.isfinite(result.gain_crossover[i]):
            ph_ax.axvline(result.gain_crossover[i], color="C1", lw=0.8, ls="--",
                          label="gain crossover")
        if np.isfinite(result.phase_crossover[i]):
            mag_ax.axvline(result.phase_crossover[i], color="C3", lw=0.8, ls="--",
                           label="phase crossover")
        mag_ax.set_ylabel("|L| (abs)")
        ph_ax.set_ylabel("phase L (deg)")
        unit = result.time_unit
        ph_ax.set_xlabel(f"frequency (rad/{unit})" if unit == "s"
                         else f"frequency (rad per {unit})")
        ph_ax.set_ylim(-320, 50)
        ph_ax.set_yticks(np.arange(-270, 1, 90))
        for a in (mag_ax, ph_ax):
            a.grid(True, which="both", alpha=0.3)
        if ph_ax.get_legend_handles_labels()[0]:
            ph_ax.legend(fontsize=8)
    fig.suptitle(result.description or "loop broken at each input")
    fig.tight_layout()
    return control_plot(axes, fig)
