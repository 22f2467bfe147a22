"""How much input delay a loop tolerates, one function for any design (issue 22):
`delay_margin` on a loop transfer L (whole samples of a discrete loop, the phase margin's
bound of a continuous one) and `sampled_delay_margin` on a sampled-data loop (a
continuous plant, its held input delayed by any part of a sample, under a digital
controller, exactly). `tlfmctl.analysis` re-exports both, and its margins close loops
with the helpers here (`unit_feedback`, `channel_loops`).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import control as ct
import numpy as np
import scipy.linalg

from ._plotting import axes_grid, control_plot

__all__ = ["DelayMarginResult", "delay_margin", "SampledDelayMargin", "sampled_delay_margin",
           "MAX_DELAY_SAMPLES"]

MAX_DELAY_SAMPLES = 50
"""The samples of input delay `sampled_delay_margin` scans by default."""


def unit_feedback(loop):
    """L closed through unit negative feedback, and whether that is stable (its poles
    inside the unit circle for a discrete loop, in the left half-plane otherwise)."""
    closed = ct.feedback(loop, np.eye(loop.ninputs))
    poles = closed.poles()
    return closed, bool(np.all(np.abs(poles) < 1) if loop.dt else np.all(np.real(poles) < 0))


def channel_loops(loop):
    """Loop at a time: channel i's SISO loop, L with the other channels closed through
    unit negative feedback, its (i, i) entry."""
    m = loop.ninputs
    channels = []
    for i in range(m):
        others = np.diag([0.0 if j == i else 1.0 for j in range(m)])
        with_others = ct.feedback(loop, others)
        channels.append(ct.ss(with_others.A, with_others.B[:, [i]], with_others.C[[i]],
                              with_others.D[[i]][:, [i]], loop.dt, name=f"L{i}"))
    return channels


@dataclass
class DelayMarginResult:
    """How much input delay a loop tolerates (`delay_margin`).

    Attributes
    ----------
    seconds : float
        The delay margin (s): for a discrete loop, `samples` x dt, exact for a delay of
        whole samples on every input at once; for a continuous loop, the smallest of
        `channel_seconds` (loop at a time). 0 when the loop is unstable undelayed, inf
        when no delay tried destabilises it. A delay of part of a sample (a computation
        that takes 0.6 ms of 2) is bounded by `channel_seconds` instead, which can be
        below dt even where one whole sample is tolerated: stability under delay need
        not be monotone in the delay.
    samples : int or None
        Discrete loops: the largest d such that every whole number of samples of delay
        up to d, the same on every input, leaves the closed loop stable (the delay as
        shift registers in the loop, its poles inside the unit circle); -1 if unstable
        undelayed; None for a continuous loop.
    channel_seconds : ndarray
        Loop at a time (the other channels closed), the classical bound min over every
        gain crossover of PM / omega_c (s): the delay one channel tolerates alone.
    closed_loop_stable : bool
        The undelayed loop.
    dt : float
        The loop's timebase (0: continuous).
    channels : list of str
    """

    seconds: float
    samples: int | None
    channel_seconds: np.ndarray
    closed_loop_stable: bool
    dt: float
    channels: list = field(default_factory=list)


def _delayed(loop, d):
    """L(z) with d samples of delay at each of its inputs, z^-d I in series before it."""
    m = loop.ninputs
    a = np.zeros((m * d, m * d))
    a[m:, :-m] = np.eye(m * (d - 1))
    b = np.zeros((m * d, m))
    b[:m] = np.eye(m)
    c = np.zeros((m, m * d))
    c[:, -m:] = np.eye(m)
    return ct.series(ct.ss(a, b, c, np.zeros((m, m)), loop.dt), loop)


def delay_margin(loop, max_samples=50):
    """The largest input delay a loop tolerates, one function for any design: the loop
    transfer L broken at the plant input (negative feedback), continuous or discrete.

    Parameters
    ----------
    loop : control.StateSpace
        Square, m inputs and m outputs, dt = 0 or the sample time (s); for instance
        `tlfmctl.closedloop.sampled_loop_at_plant_input` or
        `tlfmctl.closedloop.loop_at_plant_input`.
    max_samples : int
        Discrete loops: the most samples of delay tried.

    Returns
    -------
    DelayMarginResult

    Examples
    --------
    L(s) = 2 / s: phase margin 90 deg at omega_c = 2 rad/s, so pi / 4 s:

    >>> res = delay_margin(ct.ss([[0.0]], [[1.0]], [[2.0]], [[0.0]]))
    >>> round(res.seconds, 4), res.samples
    (0.7854, None)

    L(z) = 0.5 / (z - 1) at 0.1 s: z^d (z - 1) + 0.5 has its roots inside the unit circle
    for d = 0, 1 and 2 and not for d = 3:

    >>> res = delay_margin(ct.ss([[1.0]], [[1.0]], [[0.5]], [[0.0]], 0.1))
    >>> res.samples, round(res.seconds, 3)
    (2, 0.2)
    """
    if not isinstance(loop, ct.StateSpace) or loop.ninputs != loop.noutputs:
        raise ValueError(f"loop must be a square StateSpace, got {loop!r}")
    if loop.dt is True:
        raise ValueError("loop must have a numeric timebase: dt = 0 (continuous) or the "
                         "sample time (s), got dt = True (unspecified)")
    if not isinstance(max_samples, (int, np.integer)) or max_samples < 0:
        raise ValueError(f"max_samples must be a whole number >= 0, got {max_samples!r}")
    m, dt = loop.ninputs, float(loop.dt)
    undelayed = unit_feedback(loop)[1]
    per_channel = []
    for channel in channel_loops(loop):
        with warnings.catch_warnings():
            # a pole on the circle or the axis (python-control divides by zero there), and
            # its 'frd' fallback is what is wanted
            warnings.simplefilter("ignore", RuntimeWarning)
            warnings.filterwarnings("ignore", "stability_margins: Falling back")
            _, pm, _, _, wc, _ = ct.stability_margins(channel, returnall=True)
        bounds = [np.radians(p) / w for p, w in zip(np.atleast_1d(pm), np.atleast_1d(wc))
                  if np.isfinite(p) and w > 0 and p > 0]
        per_channel.append(min(bounds) if bounds else np.inf)
    per_channel = np.array(per_channel) if undelayed else np.zeros(m)
    samples = None
    if not undelayed:
        seconds, samples = 0.0, (-1 if dt else None)
    elif dt:
        samples = 0
        while samples < max_samples and unit_feedback(_delayed(loop, samples + 1))[1]:
            samples += 1
        seconds = np.inf if samples == max_samples else samples * dt
    else:
        seconds = float(per_channel.min())
    return DelayMarginResult(float(seconds), samples, per_channel, undelayed, dt,
                             list(loop.input_labels))


@dataclass
class SampledDelayMargin:
    """How much input delay a sampled-data loop tolerates, a part of a sample included
    (`sampled_delay_margin`).

    Attributes
    ----------
    seconds : float
        The smallest input delay (s), the same on every input, at which the loop is no
        longer stable: every delay below it (on the scan, then bisected to
        `tolerance`) leaves the closed loop's poles inside the unit circle. 0 when the
        loop is unstable undelayed; inf when no delay up to `max_delay` destabilises it.
    samples : int
        The most whole samples of delay such that every whole number up to it is
        stable (`delay_margin`'s ``samples`` for this loop; -1 unstable undelayed).
    delays, radius : ndarray
        The scan: delays tried (s) and the closed loop's largest abs(z) at each.
    dt : float
        The sample time (s).
    max_delay, tolerance : float
        The scan's end and the bisection's width (s).
    """

    seconds: float
    samples: int
    delays: np.ndarray
    radius: np.ndarray
    dt: float
    max_delay: float
    tolerance: float

    def plot(self, ax=None):
        """The scan: the closed loop's largest abs(z) against the input delay (ms), the
        margin marked.

        Returns
        -------
        control.ControlPlot
        """
        fig, axes = axes_grid(ax, (1, 1), (6, 3.5))
        a = axes[0, 0]
        a.plot(1e3 * self.delays, self.radius, color="C0")
        a.axhline(1.0, color="k", lw=0.8, ls=":")
        if np.isfinite(self.seconds):
            a.axvline(1e3 * self.seconds, color="C3", lw=1.0,
                      label=f"delay margin {1e3 * self.seconds:.3g} ms")
            a.legend(loc="best")
        a.set_xlabel("input delay (ms)")
        a.set_ylabel("largest |z| of the closed loop")
        a.set_title("sampled-data delay margin")
        return control_plot(axes, fig)


def _hold_integrals(a, b, times):
    """(e^{A t}, int_0^t e^{A s} ds B) at each of `times` (Van Loan's block exponential)."""
    n, m = b.shape
    block = np.zeros((n + m, n + m))
    block[:n, :n], block[:n, n:] = a, b
    out = []
    for t in times:
        e = scipy.linalg.expm(block * t)
        out.append((e[:n, :n], e[:n, n:]))
    return out


def _delayed_sampled_loop(parts, dt, tau):
    """The closed sampled-data loop's matrix with an input delay tau: the plant's input,
    the held command u[k] delayed by tau = d dt + delta (0 <= delta < dt), is u[k-d-1] on
    the first delta of each sample and u[k-d] on the rest, so

        x[k+1] = Phi x[k] + Gamma_1 u[k-d-1] + Gamma_0 u[k-d],
        Gamma_0 = int_0^(dt - delta) e^{A s} ds B,
        Gamma_1 = e^{A (dt - delta)} int_0^delta e^{A s} ds B,

    exact for the linear plant between samples; the commands of the last d + 1 samples
    are states (a shift register)."""
    a, b, c, ak, bk, ck, dk = parts
    n, m, nk = a.shape[0], b.shape[1], ak.shape[0]
    d = int(np.floor(tau / dt + 1e-12))
    delta = max(tau - d * dt, 0.0)
    (phi, _), (f_rest, g_rest), (_, g_first) = _hold_integrals(
        a, b, (dt, dt - delta, delta))
    gamma0, gamma1 = g_rest, f_rest @ g_first
    size = n + nk + m * (d + 1)
    mat = np.zeros((size, size))
    u_row = np.zeros((m, size))                  # u[k] = Dk C x + Ck xc
    u_row[:, :n], u_row[:, n:n + nk] = dk @ c, ck
    reg = n + nk                                 # r_j = u[k - j], j = 1 .. d + 1

    def block(j):
        return slice(reg + (j - 1) * m, reg + j * m)

    mat[:n, :n] = phi
    mat[:n, block(d + 1)] += gamma1
    if d == 0:
        mat[:n] += gamma0 @ u_row
    else:
        mat[:n, block(d)] += gamma0
    mat[n:n + nk, :n], mat[n:n + nk, n:n + nk] = bk @ c, ak
    mat[block(1)] = u_row
    for j in range(2, d + 2):
        mat[block(j), block(j - 1)] = np.eye(m)
    return mat


def sampled_delay_margin(plant, controller, *, max_delay=None, resolution=0.05,
                         tolerance=None):
    """The largest input delay a sampled-data loop tolerates, a part of a sample
    included: a continuous plant, its input held over each sample and delayed by tau,
    under a digital controller, exactly (the plant's discretisation with the delay,
    `_delayed_sampled_loop`), not bounded from the phase margin. One function for any
    design whose loop is linear at the point studied
    (`tlfmctl.studies.digital_delay_margin` builds the two parts for a controller of
    the arm). The delay is scanned from 0 in steps of `resolution` samples; the first
    unstable step is then bisected to `tolerance`. Stability under delay need not be
    monotone: the margin is the first delay that destabilises the loop, whatever
    follows it (the scan, ``radius``, shows what does).

    Parameters
    ----------
    plant : control.StateSpace
        Continuous (dt = 0): the plant from its inputs (the held commands) to what the
        controller reads.
    controller : control.StateSpace
        Discrete (its dt the sample time): from the plant's outputs to the commands,
        u[k] = K(y[k]) in its own sign (a state feedback u = -K x has D = -K).
    max_delay : float, optional
        The scan's end (s); default `MAX_DELAY_SAMPLES` samples.
    resolution : float
        The scan's step, in samples.
    tolerance : float, optional
        The bisection's width (s); default 1e-4 of a sample.

    Returns
    -------
    SampledDelayMargin

    Examples
    --------
    An integrator 1 / s under u = -k y, k = 20 1/s, sampled at 1 ms: continuous, the
    delay margin would be pi / (2 k) = 78.5 ms; the hold costs about half a sample:

    >>> p = ct.ss([[0.0]], [[1.0]], [[1.0]], [[0.0]])
    >>> k = ct.ss([[0.0]], [[0.0]], [[0.0]], [[-20.0]], 0.001)
    >>> res = sampled_delay_margin(p, k, max_delay=0.2, resolution=1.0)
    >>> round(1e3 * res.seconds, 1), res.samples
    (78.0, 78)
    """
    if not isinstance(plant, ct.StateSpace) or not plant.isctime(strict=True):
        raise ValueError(f"plant must be a continuous-time StateSpace (dt = 0), got "
                         f"{plant!r}")
    if (not isinstance(controller, ct.StateSpace) or not controller.isdtime(strict=True)
            or controller.dt is True):
        raise ValueError("controller must be a discrete-time StateSpace with its sample "
                         f"time as dt, got {controller!r}")
    if controller.ninputs != plant.noutputs or controller.noutputs != plant.ninputs:
        raise ValueError(f"controller must read the plant's {plant.noutputs} outputs and "
                         f"command its {plant.ninputs} inputs, got {controller.ninputs} "
                         f"inputs and {controller.noutputs} outputs")
    if np.any(plant.D):
        raise ValueError("plant must be strictly proper (D = 0): a sample's reading "
                         "cannot depend on the command of that sample")
    dt = float(controller.dt)
    max_delay = MAX_DELAY_SAMPLES * dt if max_delay is None else float(max_delay)
    resolution, tolerance = float(resolution), (1e-4 * dt if tolerance is None
                                                else float(tolerance))
    for name, value in (("max_delay", max_delay), ("resolution", resolution),
                        ("tolerance", tolerance)):
        if not np.isfinite(value) or value <= 0:
            raise ValueError(f"{name} must be positive and finite, got {value!r}")
    parts = tuple(np.asarray(v, dtype=float) for v in (
        plant.A, plant.B, plant.C, controller.A, controller.B, controller.C, controller.D))

    def radius(tau):
        return float(np.abs(np.linalg.eigvals(_delayed_sampled_loop(parts, dt, tau))).max())

    delays = np.arange(0.0, max_delay + 0.5 * resolution * dt, resolution * dt)
    radii, first = [], None
    for tau in delays:
        radii.append(radius(tau))
        if radii[-1] >= 1.0:
            first = len(radii) - 1
            break
    delays, radii = delays[:len(radii)], np.array(radii)
    if first is None:        # every delay scanned is stable, its whole samples too
        seconds = np.inf
        samples = sum(abs(tau / dt - round(tau / dt)) < 1e-9 for tau in delays) - 1
    elif first == 0:
        seconds, samples = 0.0, -1
    else:
        lo, hi = delays[first - 1], delays[first]
        while hi - lo > tolerance:
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if radius(mid) < 1.0 else (lo, mid)
        seconds = hi
        samples = int(np.floor(lo / dt + 1e-9))
    return SampledDelayMargin(float(seconds), int(samples), delays, radii, dt, max_delay,
                              tolerance)
