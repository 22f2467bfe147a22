"""Quanser's lab controller for the 2DSFL as a discrete-time system (`quanser_lqr`)."""

from __future__ import annotations

import math

import control as ct
import numpy as np

from ..params import TLFMParams, check_positive
from .runs import RigRun


QUANSER_SAMPLE_TIME = 0.002
"""The rig's controller step (s): fixed-step ode1, 500 Hz (``q_2dsfl_pos_cntrl.mdl``)."""


QUANSER_GAINS = ((math.sqrt(250.0), -42.931266036, 2.182528322, -0.706541350),
                 (math.sqrt(250.0), -40.334902216, 0.423884660, -0.710902600))
"""K_i of I_i = sat(K_i (x_ref - x_i)), x_i = [joint, deflection, joint rate, deflection
rate] (A/rad, A s/rad): Quanser's ``ct.lqr`` on its lumped stage models, Q1 = diag(2500,
1, 1, 100), Q2 = diag(2500, 1, 1, 50), R = 10 (``setup_2dsfl.m``), so K_i1 = sqrt(2500 / 10).
The digits beyond the five of Quanser's listing are the least-squares fit of the shipped
run's logged commands to its logged signals (encoders snapped to whole counts), which
rebuilds them to 6e-9 A (docs/rig.md)."""


QUANSER_RATE_FILTER = (40.0, 0.9)
"""(Hz, damping) of the joint-rate filter s w^2 / (s^2 + 2 z w s + w^2) on each encoder."""


QUANSER_GAUGE_FILTER = (2.0, 0.9)
"""(Hz, damping) of the low-pass w^2 / (s^2 + 2 z w s + w^2) on each gauge; its state's
derivative is the deflection rate fed back."""


QUANSER_BIAS_WINDOW = (1.0, 0.2)
"""Bias removal on each gauge (s): output zero until then, afterwards the input less its
mean over that window."""


def check_feedback(feedback):
    if feedback not in ("full", "partial"):
        raise ValueError(f"feedback must be 'full' or 'partial', got {feedback!r}")
    return feedback


def check_run(run):
    """`run` when it is a `RigRun` sampled at the loop's `QUANSER_SAMPLE_TIME`, or a
    ValueError that says which it is not."""
    if not isinstance(run, RigRun):
        raise ValueError(f"run must be a RigRun, got {type(run).__name__}")
    if abs(run.sample_time - QUANSER_SAMPLE_TIME) > 1e-9:
        raise ValueError(f"run's sample time is {run.sample_time:g} s; the rig's loop runs "
                         f"at {QUANSER_SAMPLE_TIME:g} s")
    return run


def quanser_gains(gains, feedback):
    """K of the loop as a (2, 4) array, the deflection and its rate masked (zero) for
    Quanser's partial-state switch, as `quanser_lqr`, `replay_batch` and
    `tlfmctl.export.quanser_c_code` use it."""
    feedback = check_feedback(feedback)
    k = np.asarray(gains, dtype=float)
    if k.shape != (2, 4):
        raise ValueError(f"gains must have shape (2, 4), got shape {k.shape}")
    return k * np.array([1.0, 0.0, 1.0, 0.0]) if feedback == "partial" else k


def quanser_filters(ts):
    """(w_r, z_r, w_g, z_g, counts): the rate and gauge filters' corners (rad/s) and
    dampings, and the bias windows in samples at sample time `ts`."""
    wr, zr = 2 * math.pi * QUANSER_RATE_FILTER[0], QUANSER_RATE_FILTER[1]
    wg, zg = 2 * math.pi * QUANSER_GAUGE_FILTER[0], QUANSER_GAUGE_FILTER[1]
    return wr, zr, wg, zg, np.round(np.asarray(QUANSER_BIAS_WINDOW, dtype=float) / ts)


def quanser_law(k, limit, ts):
    """(output, update) of Quanser's loop as array kernels: x (10,) or (10, B), u (6,)
    or (6, B), `limit` (2,) or (2, B); `quanser_lqr` is a batch of one, `replay_batch`
    a batch of B. States: rate filter (position, rate) x 2, gauge filter (output, rate)
    x 2, bias sums x 2."""
    wr, zr, wg, zg, counts = quanser_filters(ts)

    def output(t, x, u):
        theta, ref = u[0:2], u[4:6]
        rate, defl, ddefl = x[2:4], x[4:6], x[6:8]
        err = np.stack([ref - theta, -defl, -rate, -ddefl])
        current = np.clip(np.einsum("ij,ji...->i...", k, err), -limit, limit)
        return np.concatenate([current, rate, defl, ddefl])

    def update(t, x, u):
        theta, gauge = u[0:2], u[2:4]
        pos, rate, defl, ddefl, total = x[0:2], x[2:4], x[4:6], x[6:8], x[8:10]
        window = counts.reshape((2,) + (1,) * (u.ndim - 1))
        inside = np.round(t / ts) < window
        removed = np.where(inside, 0.0, gauge - total / window)
        return np.concatenate([
            pos + ts * rate, rate + ts * (wr**2 * (theta - pos) - 2 * zr * wr * rate),
            defl + ts * ddefl, ddefl + ts * (wg**2 * (removed - defl) - 2 * zg * wg * ddefl),
            np.where(inside, total + gauge, total)])

    return output, update


def quanser_lqr(params=None, *, sample_time=QUANSER_SAMPLE_TIME, feedback="full",
                gains=QUANSER_GAINS, name="quanser_lqr"):
    """Quanser's lab controller for the 2DSFL as a discrete-time python-control system.

    Per stage i, at each sample: the joint rate from the encoder angle by the filter of
    `QUANSER_RATE_FILTER`; the gauge angle through the bias removal of
    `QUANSER_BIAS_WINDOW` and the low-pass of `QUANSER_GAUGE_FILTER`, whose output and
    derivative are the deflection and its rate; I_i = sat(K_i (x_ref - x_i)) with
    x_ref = [theta_ref, 0, 0, 0] and the current limits of `params`. The continuous
    filters are forward Euler at the sample time (Simulink's ode1), their outputs at a
    sample from the inputs up to the one before; the bias window counts from t = 0, the
    first sample. ``feedback="partial"`` is Quanser's
    partial-state switch: the deflection and its rate are masked (zero in x_i).

    Parameters
    ----------
    params : TLFMParams, optional
        For the current limits (default the rig's, 0.94 and 1.2 A).
    sample_time : float
    feedback : {"full", "partial"}
    gains : pair of 4-sequences
        Default `QUANSER_GAINS`.
    name : str

    Returns
    -------
    control.NonlinearIOSystem
        ``dt = sample_time``; inputs ``theta[i]`` (encoder angle, rad), ``defl[i]`` (gauge
        angle, rad), ``theta_ref[i]`` (rad); outputs ``current_cmd[i]`` (A),
        ``dtheta_f[i]``, ``defl_f[i]``, ``ddefl_f[i]`` (the rates and deflections it
        feeds back); states the filters' and the bias sums.

    Examples
    --------
    >>> lqr = quanser_lqr()
    >>> lqr.dt, lqr.input_labels[:2], lqr.output_labels[:2]
    (0.002, ['theta[0]', 'theta[1]'], ['current_cmd[0]', 'current_cmd[1]'])
    >>> float(lqr.output(0.0, np.zeros(lqr.nstates), [0, 0, 0, 0, 0.01, 0])[0].round(5))
    0.15811
    """
    p = params if isinstance(params, TLFMParams) else TLFMParams() if params is None else None
    if p is None:
        raise ValueError(f"params must be a TLFMParams, got {type(params).__name__}")
    ts = check_positive("sample_time", sample_time, "s")
    k = quanser_gains(gains, feedback)
    output, update = quanser_law(k, np.asarray(p.current_limit, dtype=float), ts)

    def labels(base):
        return [f"{base}[{i}]" for i in range(2)]

    return ct.nlsys(lambda t, x, u, params_: update(t, x, u),
                    lambda t, x, u, params_: output(t, x, u), dt=ts, name=name,
                    inputs=labels("theta") + labels("defl") + labels("theta_ref"),
                    outputs=labels("current_cmd") + labels("dtheta_f") + labels("defl_f")
                    + labels("ddefl_f"),
                    states=labels("theta_f") + labels("dtheta_f") + labels("defl_f")
                    + labels("ddefl_f") + labels("bias_sum"))


class QuanserBatch:
    """Quanser's lab loop (`quanser_lqr`) for B members, as the batched engine's law on
    the sensors' readings (`tlfmctl.engine.sampled_batch_response` with ``sensors=``):
    `quanser_law`'s kernels over the batch axis, the same operations as the single
    controller's, which `simulate(quanser_lqr(params), sample_time=..., sensors=...)`
    steps (a member is its single run: bit for bit where measured, tested to 1e-9).

    Its outputs are the drives' current commands (``commands = "current"``: the engine
    clips them to each plant's current limits with ``saturate`` and gives the plant's
    torque), the rates and deflections it feeds back.

    Parameters
    ----------
    params : TLFMParams, optional
        For the current limits (default the rig's), as `quanser_lqr`.
    size : int
        B.
    sample_time : float
    feedback : {"full", "partial"}
    gains : pair of 4-sequences

    Examples
    --------
    >>> law = QuanserBatch(size=3)
    >>> law.initial_state(np.zeros((3, 4))).shape, law.record[1][:2]
    ((3, 10), ['current_cmd[0]', 'current_cmd[1]'])
    """

    reads_sensors = True
    commands = "current"
    designs = None

    def __init__(self, params=None, size=1, *, sample_time=QUANSER_SAMPLE_TIME,
                 feedback="full", gains=QUANSER_GAINS):
        p = TLFMParams() if params is None else params
        if not isinstance(p, TLFMParams):
            raise ValueError(f"params must be a TLFMParams, got {type(params).__name__}")
        if isinstance(size, bool) or not isinstance(size, (int, np.integer)) or size < 1:
            raise ValueError(f"size must be a positive integer, got {size!r}")
        self.size = int(size)
        self.sample_time = check_positive("sample_time", sample_time, "s")
        limit = np.asarray(p.current_limit, dtype=float)[:, None]
        self._output, self._update = quanser_law(quanser_gains(gains, feedback), limit,
                                                 self.sample_time)
        names = [f"{g}[{i}]" for g in ("current_cmd", "dtheta_f", "defl_f", "ddefl_f")
                 for i in range(2)]
        self.record = (tuple(range(8)), names)
        self.n_states = 10

    def initial_state(self, y):
        """The states at t = 0 (the filters and bias sums): zero, as `simulate` starts a
        controller system of one's own."""
        return np.zeros((self.size, self.n_states))

    def step(self, xc, y, ref, t):
        """(outputs [current_cmd, dtheta_f, defl_f, ddefl_f] (B, 8), next states) at the
        sample of time `t` from the states xc (B, 10), the readings y (B, 4) and the
        reference (its angles)."""
        u = np.concatenate([y.T, np.broadcast_to(ref[0], (self.size, 2)).T])
        x = xc.T
        return self._output(t, x, u).T, self._update(t, x, u).T

