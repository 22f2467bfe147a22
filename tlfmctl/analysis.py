"""Linear analysis of the fast loop: controllability, poles, loop transfer, margins, sweeps.

The objects analysed are state-space plants (A, B), typically the fast subsystem of eq.
(15) from `tlfmctl.perturbation`, and a state-feedback gain k (eq. 37) from `tlfmctl.lmi`
or a baseline. Functions named ``*_response`` or after the quantity compute and return a
plain result object with array fields; ``*_plot`` functions (and each result's ``plot()``)
draw it with matplotlib and return the figure and axes, never computing anything new.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import warnings

import control as ct
import numpy as np
import scipy.linalg
from scipy.optimize import minimize_scalar
from threadpoolctl import threadpool_limits

from .closedloop import SimulationDiverged, design_gains, linearize, loop_at_plant_input, simulate
from .lmi import LMIResult, _check_matrix, _plant_matrices
from .model import TLFM
from .params import TLFMParams
from .perturbation import fast_matrices

__all__ = ["ControllabilityResult", "controllability", "controllability_plot",
           "PoleResult", "closed_loop_poles", "poles_plot", "loop_transfer", "channel_loop",
           "MarginResult", "stability_margins", "loop_margins", "margins_plot",
           "SweepResult", "closed_loop_sweep",
           "workspace_sweep", "sweep_plot", "METRIC_FIELDS", "run_metrics",
           "MONTE_CARLO_RANGES", "MonteCarloResult", "monte_carlo", "monte_carlo_plot"]


def _gain_matrix(k, m, n):
    if isinstance(k, LMIResult):
        k = k.gain
    return _check_matrix("k", k, (m, n))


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
        Descending, divided by the largest.
    eigenvalues : ndarray
        Eigenvalues of A, one per PBH test.
    pbh : ndarray
        sigma_min([A - lambda_i I, B]) / ||[A, B]||_2 for each eigenvalue: zero for an
        uncontrollable mode, small for one the inputs barely reach.
    modal_input : ndarray
        ||w_i^H B|| / (||w_i|| ||B||) with w_i the left eigenvector: how well aligned the
        inputs are with mode i (1 = fully, 0 = not at all).
    """

    rank: int
    n_states: int
    tolerance: float
    kalman_singular_values: np.ndarray
    eigenvalues: np.ndarray
    pbh: np.ndarray
    modal_input: np.ndarray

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
    """
    a, b = _plant_matrices((A, B))
    n = a.shape[0]
    scale = max(np.linalg.norm(a, 2), 1e-300)
    blocks = [b]
    for _ in range(n - 1):
        blocks.append((a / scale) @ blocks[-1])
    kalman = np.hstack(blocks)
    sv = np.linalg.svd(kalman, compute_uv=False)
    if tol is None:
        tol = max(kalman.shape) * np.finfo(float).eps * sv[0]
    elif not np.isfinite(tol) or tol < 0:
        raise ValueError(f"tol must be non-negative and finite, got {tol!r}")
    rank = int(np.sum(sv > tol))
    values, left = scipy.linalg.eig(a, left=True, right=False)
    norm_ab = np.linalg.norm(np.hstack([a, b]), 2)
    pbh = np.array([np.linalg.svd(np.hstack([a - lam * np.eye(n), b]),
                                  compute_uv=False)[-1] for lam in values]) / norm_ab
    modal = (np.linalg.norm(left.conj().T @ b, axis=1)
             / (np.linalg.norm(left, axis=0) * np.linalg.norm(b, 2)))
    return ControllabilityResult(rank=rank, n_states=n, tolerance=float(tol),
                                 kalman_singular_values=sv / sv[0], eigenvalues=values,
                                 pbh=pbh, modal_input=modal)


def controllability_plot(result, ax=None):
    """Bar chart of the PBH value of each mode against its frequency.

    Returns
    -------
    fig, ax

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> fig, ax = controllability_plot(controllability(np.diag([-1.0, -2.0]), [[1.0], [1.0]]))
    >>> ax.get_yscale()
    'log'
    """
    import matplotlib.pyplot as plt

    fig, ax = (plt.subplots(figsize=(6, 3.5)) if ax is None else (ax.figure, ax))
    freq = np.abs(result.eigenvalues)
    order = np.argsort(freq)
    labels = [f"{freq[i]:.3g}" + ("+" if result.eigenvalues[i].imag >= 0 else "-")
              for i in order]
    ax.bar(range(len(order)), result.pbh[order], color="C0")
    ax.set_xticks(range(len(order)), labels, rotation=45, fontsize=8)
    ax.set_yscale("log")
    ax.set_xlabel("mode |lambda| (rad per time unit), +/- imaginary part")
    ax.set_ylabel("PBH sigma_min / ||[A B]||")
    ax.set_title(f"Controllability: Kalman rank {result.rank}/{result.n_states}; "
                 f"weakest mode |lambda| = {freq[result.weakest]:.3g}")
    ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    return fig, ax


# -- poles -------------------------------------------------------------------------------

@dataclass
class PoleResult:
    """Closed-loop poles of A - B k with damping ratios and natural frequencies."""

    poles: np.ndarray
    damping: np.ndarray
    natural_frequency: np.ndarray

    @property
    def stable(self):
        return bool(np.all(self.poles.real < 0))

    @property
    def min_damping(self):
        return float(self.damping.min())

    def plot(self, ax=None):
        """Draw with `poles_plot`."""
        return poles_plot(self, ax=ax)


def poles_plot(result, ax=None, damping_lines=(0.02, 0.1, 0.3)):
    """Pole map of a `PoleResult` with rays of constant damping ratio.

    Returns
    -------
    fig, ax

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> res = closed_loop_poles([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]], [[1.0, 1.0]])
    >>> fig, ax = res.plot()
    >>> ax.get_xlabel()
    'real part'
    """
    import matplotlib.pyplot as plt

    fig, ax = (plt.subplots(figsize=(5, 4.5)) if ax is None else (ax.figure, ax))
    p = result.poles
    reach = max(np.abs(p).max(), 1e-12) * 1.1
    for zeta in damping_lines:
        angle = np.arccos(zeta)
        for sign in (1, -1):
            ax.plot([0, -reach * np.cos(angle)], [0, sign * reach * np.sin(angle)], ":",
                    color="0.6", lw=0.8)
        ax.text(-reach * np.cos(angle), reach * np.sin(angle), f"zeta {zeta:g}", fontsize=7,
                color="0.4")
    ax.plot(p.real, p.imag, "x", color="C3", ms=8, label="closed-loop poles")
    ax.axvline(0, color="k", lw=0.8)
    ax.set_xlabel("real part")
    ax.set_ylabel("imaginary part")
    ax.set_title(f"Poles: least damping {result.min_damping:.3g}, "
                 f"slowest real part {p.real.max():.3g}")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig, ax


def closed_loop_poles(A, B, k):
    """Poles of the fast loop A - B k (eq. 39), sorted by natural frequency.

    Parameters
    ----------
    A, B : array_like
    k : array_like or LMIResult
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
    a, b = _plant_matrices((A, B))
    kk = _gain_matrix(k, b.shape[1], a.shape[0])
    poles = np.linalg.eigvals(a - b @ kk)
    wn = np.abs(poles)
    order = np.lexsort((poles.imag, wn))
    poles, wn = poles[order], wn[order]
    damping = np.where(wn > 0, -poles.real / np.where(wn > 0, wn, 1.0), -np.sign(poles.real))
    return PoleResult(poles=poles, damping=damping, natural_frequency=wn)


# -- loop transfer and margins -----------------------------------------------------------

def loop_transfer(system, k, name="L"):
    """The fast loop broken at the plant input: L(s) = k (sI - A)^-1 B, as a StateSpace.

    With u = -k x the loop closes as u = -L u; margins below are for that negative
    feedback. Input and output names follow the plant's inputs (``tau_f[i]`` ->
    ``k_x[i]``, the feedback torque before its sign).

    Parameters
    ----------
    system : control.StateSpace or (A, B)
    k : array_like or LMIResult

    Returns
    -------
    control.StateSpace

    Examples
    --------
    >>> L = loop_transfer(([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]]), [[1.0, 2.0]])
    >>> L.input_labels, L.output_labels
    (['u[0]'], ['k_x[0]'])
    """
    a, b = _plant_matrices(system)
    kk = _gain_matrix(k, b.shape[1], a.shape[0])
    inputs = (system.input_labels if isinstance(system, ct.StateSpace)
              else [f"u[{i}]" for i in range(b.shape[1])])
    outputs = [f"k_x[{i}]" for i in range(b.shape[1])]
    states = (system.state_labels if isinstance(system, ct.StateSpace) else None)
    return ct.ss(a, b, kk, np.zeros((b.shape[1], b.shape[1])), inputs=inputs,
                 outputs=outputs, states=states, name=name)


def channel_loop(system, k, channel):
    """Loop-at-a-time transfer of one input channel, the other channels closed.

    L_i(s) = k_i (sI - A + B_j k_j)^-1 b_i for j != i: what the i-th actuator sees when
    its own loop is opened.

    Returns
    -------
    control.StateSpace
        SISO.

    Examples
    --------
    >>> L0 = channel_loop((np.eye(2) * -1.0, np.eye(2)), np.eye(2), 0)
    >>> L0.ninputs, L0.noutputs
    (1, 1)
    """
    a, b = _plant_matrices(system)
    m = b.shape[1]
    kk = _gain_matrix(k, m, a.shape[0])
    if channel not in range(m):
        raise ValueError(f"channel must be an integer in 0..{m - 1}, got {channel!r}")
    others = [j for j in range(m) if j != channel]
    a_i = a - b[:, others] @ kk[others]
    return ct.ss(a_i, b[:, [channel]], kk[[channel]], [[0.0]], name=f"L{channel}")


@dataclass
class MarginResult:
    """Loop-at-a-time stability margins of each input channel of a state-feedback loop.

    Attributes
    ----------
    gain_margin : ndarray
        Classical gain margin of each channel (factor; inf when the phase never crosses
        -180 deg).
    phase_margin : ndarray
        Classical phase margin (deg; inf when |L| never crosses 1).
    gain_crossover, phase_crossover : ndarray
        Frequencies of those crossings (rad per time unit of the plant).
    disk_margin : ndarray
        Balanced disk margin alpha = 1 / max_w |S(jw) - 1/2| (Seiler, Packard & Gahinet
        2020), evaluated on `frequencies` and refined at its peak; 0 if the loop is
        unstable.
    disk_gain_margin : ndarray, shape (m, 2)
        The gain interval [(2 - a) / (2 + a), (2 + a) / (2 - a)] the disk guarantees.
    disk_phase_margin : ndarray
        2 arctan(alpha / 2) (deg).
    frequencies : ndarray
        The grid used (rad per time unit).
    loops : list of control.StateSpace
        The SISO channel loops.
    closed_loop_stable : bool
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

    def plot(self, axes=None):
        """Draw with `margins_plot`."""
        return margins_plot(self, axes=axes)


def _frequency_grid(a, points):
    wn = np.abs(np.linalg.eigvals(a))
    wn = wn[wn > 0]
    low = (wn.min() if wn.size else 1.0) / 100
    high = (wn.max() if wn.size else 1.0) * 100
    return np.unique(np.concatenate([np.geomspace(low, high, points), wn * (1 + 1e-3),
                                     wn * (1 - 1e-3)]))


def _siso_response(sys, omega):
    """Frequency response of a SISO StateSpace on a grid, by one eigendecomposition."""
    values, vectors = np.linalg.eig(sys.A)
    cv = (sys.C @ vectors).ravel()
    vb = np.linalg.solve(vectors, sys.B).ravel()
    return (cv * vb) @ (1.0 / (1j * omega[None, :] - values[:, None])) + sys.D[0, 0]


def _siso_margins(loop, omega, stable):
    """Classical margins and the balanced disk margin of one SISO loop (negative
    feedback) on a frequency grid, refined at the disk margin's peak."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        gm, pm, _, wpc, wgc, _ = ct.stability_margins(loop)
    if not stable:
        return gm, pm, wgc, wpc, 0.0
    dist = np.abs(1.0 / (1.0 + _siso_response(loop, omega)) - 0.5)
    j = int(np.argmax(dist))
    lo, hi = np.log(omega[max(j - 1, 0)]), np.log(omega[min(j + 1, omega.size - 1)])
    peak = dist[j]
    if hi > lo:
        refine = minimize_scalar(
            lambda lw: -abs(1.0 / (1.0 + _siso_response(loop, np.exp([lw]))[0]) - 0.5),
            bounds=(lo, hi), method="bounded", options={"xatol": 1e-10})
        peak = max(peak, -refine.fun)
    return gm, pm, wgc, wpc, 1.0 / peak


def _margin_result(loops, omega, stable):
    rows = np.array([_siso_margins(loop, omega, stable) for loop in loops], dtype=float)
    gm, pm, wg, wp, alpha = rows.T
    with np.errstate(divide="ignore", invalid="ignore"):
        low = np.where(alpha < 2, (2 - alpha) / (2 + alpha), 0.0)
        high = np.where(alpha < 2, (2 + alpha) / (2 - alpha), np.inf)
    return MarginResult(gain_margin=gm, phase_margin=pm, gain_crossover=wg,
                        phase_crossover=wp, disk_margin=alpha,
                        disk_gain_margin=np.stack([low, high], axis=1),
                        disk_phase_margin=np.degrees(2 * np.arctan(alpha / 2)),
                        frequencies=omega, loops=list(loops), closed_loop_stable=stable)


def stability_margins(system, k, points=2000):
    """Gain, phase and disk margins of each input channel of the loop u = -k x.

    Loop-at-a-time: channel i is opened with the other channels closed (`channel_loop`).
    Classical margins come from `control.stability_margins`; the balanced disk margin is
    computed from the sensitivity S_i = 1 / (1 + L_i) on a logarithmic grid spanning the
    loop's modes (and just either side of each), refined at its peak. It is a
    loop-at-a-time margin, not the simultaneous multi-loop disk margin.

    Parameters
    ----------
    system : control.StateSpace or (A, B)
    k : array_like or LMIResult
    points : int
        Grid points for the disk margin.

    Returns
    -------
    MarginResult

    Examples
    --------
    >>> res = stability_margins(([[-1.0]], [[1.0]]), [[3.0]])
    >>> float(res.disk_margin[0].round(3)), bool(res.gain_margin[0] == np.inf)
    (2.0, True)
    """
    a, b = _plant_matrices(system)
    m = b.shape[1]
    kk = _gain_matrix(k, m, a.shape[0])
    stable = bool(np.all(np.linalg.eigvals(a - b @ kk).real < 0))
    omega = _frequency_grid(a - b @ kk, points)
    return _margin_result([channel_loop((a, b), kk, i) for i in range(m)], omega, stable)


def loop_margins(loop, points=2000):
    """Loop-at-a-time margins of any square MIMO loop transfer L (negative feedback).

    Channel i's loop is L with the other channels closed through unit negative feedback,
    its (i, i) entry; margins as in `stability_margins`. Use it on the composite loop
    broken at the plant input (`tlfmctl.closedloop.loop_at_plant_input`).

    Parameters
    ----------
    loop : control.StateSpace
        Square, m inputs and m outputs.
    points : int

    Returns
    -------
    MarginResult

    Examples
    --------
    >>> import control as ct
    >>> res = loop_margins(ct.ss([[-1.0]], [[1.0]], [[3.0]], [[0.0]]))
    >>> float(res.disk_margin[0].round(3))
    2.0
    """
    if not isinstance(loop, ct.StateSpace) or loop.ninputs != loop.noutputs:
        raise ValueError(f"loop must be a square StateSpace, got {loop!r}")
    m = loop.ninputs
    closed = ct.feedback(loop, np.eye(m))
    stable = bool(np.all(np.real(closed.poles()) < 0))
    channels = []
    for i in range(m):
        others = np.diag([0.0 if j == i else 1.0 for j in range(m)])
        with_others = ct.feedback(loop, others)
        channels.append(ct.ss(with_others.A, with_others.B[:, [i]], with_others.C[[i]],
                              with_others.D[[i]][:, [i]], name=f"L{i}"))
    omega = _frequency_grid(closed.A, points)
    return _margin_result(channels, omega, stable)


def margins_plot(result, axes=None):
    """Bode plot (magnitude and phase) of each channel loop with its margins marked.

    Returns
    -------
    fig, axes
        axes has shape (2, n_channels).

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> fig, axes = margins_plot(stability_margins(([[-1.0]], [[1.0]]), [[3.0]]))
    >>> axes.shape
    (2, 1)
    """
    import matplotlib.pyplot as plt

    m = len(result.loops)
    if axes is None:
        fig, axes = plt.subplots(2, m, figsize=(5 * m, 5.5), sharex=True, squeeze=False)
    else:
        axes = np.asarray(axes).reshape(2, m)
        fig = axes[0, 0].figure
    w = result.frequencies
    for i, loop in enumerate(result.loops):
        resp = _siso_response(loop, w)
        mag_ax, ph_ax = axes[0, i], axes[1, i]
        mag_ax.loglog(w, np.abs(resp), color="C0")
        mag_ax.axhline(1.0, color="k", lw=0.8, ls=":")
        ph_ax.semilogx(w, np.degrees(np.unwrap(np.angle(resp))), color="C0")
        ph_ax.axhline(-180, color="k", lw=0.8, ls=":")
        gm, pm, dm = result.gain_margin[i], result.phase_margin[i], result.disk_margin[i]
        mag_ax.set_title(f"channel tau_f[{i}]: GM {20 * np.log10(gm):.1f} dB, "
                         f"PM {pm:.1f} deg, disk {dm:.2f}", fontsize=9)
        if np.isfinite(result.gain_crossover[i]):
            ph_ax.axvline(result.gain_crossover[i], color="C1", lw=0.8, ls="--",
                          label="gain crossover")
        if np.isfinite(result.phase_crossover[i]):
            mag_ax.axvline(result.phase_crossover[i], color="C3", lw=0.8, ls="--",
                           label="phase crossover")
        mag_ax.set_ylabel("|L| (abs)")
        ph_ax.set_ylabel("phase L (deg)")
        ph_ax.set_xlabel("frequency (rad per time unit)")
        for ax in (mag_ax, ph_ax):
            ax.grid(True, which="both", alpha=0.3)
        if ph_ax.get_legend_handles_labels()[0]:
            ph_ax.legend(fontsize=8)
    fig.suptitle("Fast loop broken at each plant input (other channel closed)")
    fig.tight_layout()
    return fig, axes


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

    def plot(self, axes=None):
        """Draw with `sweep_plot`."""
        return sweep_plot(self, axes=axes)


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
    if isinstance(k, LMIResult):
        k = k.gain
    ctrb = controllability(a, b)
    poles = closed_loop_poles(a, b, k)
    if margins:
        mr = stability_margins((a, b), k, points=400)
        gm, pm, dm = mr.gain_margin, mr.phase_margin, mr.disk_margin
    else:
        gm = pm = dm = np.full(b.shape[1], np.nan)
    return ctrb.rank, ctrb.pbh.min(), poles.poles, poles.min_damping, gm, pm, dm


def _sweep_payload(params, n_modes, grid, gain, timescale, damping, margins):
    # one BLAS thread, as in `tlfmctl.simulate`: identical numbers on every executor
    with threadpool_limits(limits=1, user_api="blas"):
        arm = TLFM(params, n_modes)
        return [_sweep_point(arm, t, gain, timescale, damping, margins) for t in grid]


def workspace_sweep(arm, gain, theta2=None, payload_mass=None, *, timescale="fast",
                    damping=False, margins=True, executor=None):
    """Evaluate a fast-loop design over the workspace.

    For each elbow angle (and payload mass) the fast subsystem (eq. 15) is rebuilt and
    its controllability, the closed-loop poles under the gain, and the loop-at-a-time
    margins are computed.

    Parameters
    ----------
    arm : TLFM
        The arm; its payload is replaced by each entry of `payload_mass`.
    gain : array_like, LMIResult or callable
        One fixed gain k for every point (the usual case: does one design hold across the
        workspace?), or a function ``(A, B) -> k`` to redesign at each point.
    theta2 : array_like, optional
        Elbow angles (rad); default 91 points over +-90 deg.
    payload_mass : array_like, optional
        Payload masses (kg); default the arm's own.
    timescale : {"fast", "real"}
    damping : bool
        Keep the modal damping in A_f (see `tlfmctl.perturbation.fast_matrices`).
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
    >>> a, b = fast_matrices(arm, 0.0)
    >>> from tlfmctl.lmi import lqr
    >>> sweep = workspace_sweep(arm, lqr(a, b), theta2=[0.0, 0.5], margins=False)
    >>> sweep.stable_everywhere
    True
    """
    if not isinstance(arm, TLFM):
        raise ValueError(f"arm must be a TLFM, got {type(arm).__name__}")
    grid = (np.radians(np.linspace(-90, 90, 91)) if theta2 is None
            else np.atleast_1d(np.asarray(theta2, dtype=float)))
    if grid.ndim != 1 or not np.all(np.isfinite(grid)):
        raise ValueError(f"theta2 must be a finite 1-D array, got {theta2!r}")
    payloads = _payloads(arm, payload_mass)
    jobs = [(arm.params.replace(payload_mass=float(p)), arm.n_modes, grid, gain, timescale,
             damping, margins) for p in payloads]
    return _sweep_result(grid, payloads, _run_jobs(_sweep_payload, jobs, executor), timescale)


def _run_jobs(func, jobs, executor):
    """func(*job) for every job, in order: serially, or submitted to an executor."""
    if executor is None:
        return [func(*job) for job in jobs]
    return [future.result() for future in [executor.submit(func, *job) for job in jobs]]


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
            lin = linearize(arm, gains, (theta1, t), controller=controller)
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
        Default 19 points over +-90 deg.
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
    grid = (np.radians(np.linspace(-90, 90, 19)) if theta2 is None
            else np.atleast_1d(np.asarray(theta2, dtype=float)))
    payloads = _payloads(arm, payload_mass)
    jobs = [(arm.params.replace(payload_mass=float(p)), arm.n_modes, grid, gains, controller,
             float(theta1)) for p in payloads]
    return _sweep_result(grid, payloads, _run_jobs(_loop_sweep_payload, jobs, executor),
                         "real", kind="whole loop")


def sweep_plot(result, axes=None):
    """Plot a workspace sweep against theta2: controllability, poles, margins.

    Returns
    -------
    fig, axes
        Four axes: weakest PBH, largest real part and least damping, least phase margin,
        least disk margin; one line per payload mass. (Gain margins are in `table()`:
        on the whole loop they are mostly downward margins, better read as numbers.)

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> arm = TLFM()
    >>> sweep = workspace_sweep(arm, np.zeros((2, 8)), theta2=[0.0], damping=True, margins=False)
    >>> fig, axes = sweep_plot(sweep)
    >>> axes.shape
    (2, 2)
    """
    import matplotlib.pyplot as plt

    if axes is None:
        fig, axes = plt.subplots(2, 2, figsize=(10, 6.5), sharex=True)
    else:
        fig = np.asarray(axes).ravel()[0].figure
    axes = np.asarray(axes).reshape(2, 2)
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
    for ax in axes[1]:
        ax.set_xlabel("theta2 (deg)")
    for ax in axes.ravel():
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle(f"One design across the workspace: {result.kind}"
                 + (", fast time scale" if result.timescale == "fast" else ", real time"))
    fig.tight_layout()
    return fig, axes


# -- metrics of a closed-loop run --------------------------------------------------------

METRIC_FIELDS = {
    "settling_time_s": "last time |theta_i - theta_di| >= band (s), per joint; 0 if never",
    "max_abs_error_after_2s_rad": "max |theta_i - theta_di| for t >= 2 s (rad), per joint",
    "torque_min_Nm": "min of the applied joint torque tau_i (N m), per joint",
    "torque_max_Nm": "max of tau_i (N m), per joint",
    "rms_torque_Nm": "RMS of tau_i over the run (N m), per joint",
    "max_abs_torque_after_20ms_Nm": "max |tau_i| for t >= 20 ms, past the initial spike "
                                    "(N m), per joint",
    "torque_limit_Nm": "the rig's continuous torque at the joint (N m), per joint",
    "time_over_torque_limit_s": "time with |tau_i| above the rig's limit (s), per joint",
    "max_abs_tip_deflection_after_2s_m": "max |u_i(l_i)| for t >= 2 s (m), per link",
    "rms_tip_deflection_m": "RMS of u_i(l_i) over the run (m), per link",
}
"""Per-run metrics of `run_metrics`, each a list of two numbers, and what they mean."""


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
        For the torque limits; default the rig's.
    band : float
        Settling band on the joint error (rad).
    after : float
        Start of the "after" window (s).

    Returns
    -------
    dict
        The fields of `METRIC_FIELDS`, each a list of two floats (NaN for a window the
        run does not reach).

    Examples
    --------
    >>> from tlfmctl import simulate
    >>> m = run_metrics(simulate(T=2.5))
    >>> sorted(m)[:2], len(m["settling_time_s"])
    (['max_abs_error_after_2s_rad', 'max_abs_tip_deflection_after_2s_m'], 2)
    """
    params = TLFMParams() if params is None else params
    labels = list(response.output_labels)

    def signal(name):
        return np.asarray(response.outputs[labels.index(name)])

    t = np.asarray(response.time)
    dt = np.diff(t, prepend=t[0])
    late = t >= after
    out = {key: [] for key in METRIC_FIELDS}
    for i in range(2):
        e = signal(f"theta[{i}]") - signal(f"theta_d[{i}]")
        outside = np.nonzero(np.abs(e) >= band)[0]
        out["settling_time_s"].append(float(t[outside[-1]]) if outside.size else 0.0)
        out["max_abs_error_after_2s_rad"].append(_max_abs(e[late]))
        tau = signal(f"tau[{i}]")
        out["torque_min_Nm"].append(float(tau.min()))
        out["torque_max_Nm"].append(float(tau.max()))
        out["rms_torque_Nm"].append(float(np.sqrt(np.mean(tau**2))))
        out["max_abs_torque_after_20ms_Nm"].append(_max_abs(tau[t >= 0.02]))
        limit = params.torque_limit[i]
        out["torque_limit_Nm"].append(float(limit))
        out["time_over_torque_limit_s"].append(float(np.sum(dt[np.abs(tau) > limit])))
        tip = signal(f"tip[{i}]")
        out["max_abs_tip_deflection_after_2s_m"].append(_max_abs(tip[late]))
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

    def plot(self, axes=None):
        """Draw with `monte_carlo_plot`."""
        return monte_carlo_plot(self, axes=axes)


MONTE_CARLO_RANGES = {"payload_mass": (0.05, 0.5), "stiffness_scale": (0.8, 1.2),
                      "modal_damping": (0.01, 0.07)}
"""Default uniform ranges of a Monte-Carlo draw: payload mass (kg), a factor on both
flexural rigidities, and the modal damping ratio (design notes section 1's 0.01-0.07)."""


def _monte_carlo_draw(params, n_modes, draw, gains, controller, T):
    p = params.replace(payload_mass=draw["payload_mass"],
                       flexural_rigidity=tuple(draw["stiffness_scale"] * v
                                               for v in params.flexural_rigidity),
                       modal_damping=draw["modal_damping"])
    try:
        response = simulate(controller, T=T, params=p, n_modes=n_modes, gains=gains)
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
    bounds = dict(MONTE_CARLO_RANGES)
    for key, value in (ranges or {}).items():
        if key not in bounds:
            raise ValueError(f"ranges has unknown key {key!r}; known: {sorted(bounds)}")
        low, high = value
        if not (np.isfinite(low) and np.isfinite(high) and low <= high):
            raise ValueError(f"ranges[{key!r}] must be finite (low, high), got {value!r}")
        bounds[key] = (float(low), float(high))
    params = TLFMParams() if params is None else params
    if gains is None:
        gains = design_gains(TLFM(params, n_modes), controller)
    rng = np.random.default_rng(seed)
    draws = [{key: float(rng.uniform(*bounds[key])) for key in sorted(bounds)}
             for _ in range(int(n_draws))]
    jobs = [(params, n_modes, draw, gains, controller, T) for draw in draws]
    results = _run_jobs(_monte_carlo_draw, jobs, executor)
    return MonteCarloResult(draws=draws, metrics=[r[0] for r in results],
                            diverged=[r[1] for r in results], controller=controller,
                            seed=seed)


def monte_carlo_plot(result, axes=None):
    """Scatter of the tip deflection after 2 s against each drawn parameter.

    Returns
    -------
    fig, axes

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> fig, axes = monte_carlo_plot(monte_carlo(2, T=2.1, seed=3))
    >>> len(axes)
    3
    """
    import matplotlib.pyplot as plt

    keys = sorted(result.draws[0]) if result.draws else []
    if axes is None:
        fig, axes = plt.subplots(1, len(keys), figsize=(4 * len(keys), 3.4), squeeze=False)
        axes = axes[0]
    else:
        fig = np.asarray(axes).ravel()[0].figure
    units = {"payload_mass": "kg", "stiffness_scale": "x EI", "modal_damping": "-"}
    for ax, key in zip(axes, keys):
        x = np.array([d[key] for d in result.draws])
        for i in range(2):
            ax.semilogy(x, 1e3 * result.column("max_abs_tip_deflection_after_2s_m", i), "o",
                        label=f"link {i + 1}")
        ax.set_xlabel(f"{key} ({units.get(key, '')})")
        ax.set_ylabel("max |tip| after 2 s (mm)")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(f"Monte Carlo, {len(result.draws)} draws, controller {result.controller!r}, "
                 f"seed {result.seed}")
    fig.tight_layout()
    return fig, axes
