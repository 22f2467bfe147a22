"""What the rig measures and how a current becomes a torque.

The Quanser 2DSFL measures each joint with an encoder on its motor shaft (quantised angle)
and each link with one strain gauge at its clamped base, read as a deflection angle; its
amplifiers turn a current command into a joint torque through the motor constant, the
gearhead and its efficiency, within current limits (design notes section 6,
docs/rig.md). Here are those maps as functions of the arm's coordinates and as static IO
blocks with named signals, and `Sensors`, what a sampled controller reads of the arm
(quantised encoders, gauges with noise and bias, seeded), which
`tlfmctl.closedloop.simulate(sensors=)` feeds it. The filters, estimators and laws that
use the readings are the controllers' (`tlfmctl.estimation`, `tlfmctl.rig.quanser_lqr`).
"""

from __future__ import annotations

import dataclasses
import math

import control as ct
import numpy as np

from .model import TLFM
from .params import GAUGE_BIAS, GAUGE_NOISE_RMS, TLFMParams, check_array, check_bool, check_instance

__all__ = ["encoder_resolution", "quantise", "gauge_matrix", "encoder_system",
           "gauge_system", "drive_system", "Sensors"]


def _labels(base, n):
    return [f"{base}[{i}]" for i in range(n)]


def _params(value, name="params"):
    if isinstance(value, TLFM):
        return value.params
    if value is None:
        return TLFMParams()
    if not isinstance(value, TLFMParams):
        raise ValueError(f"{name} must be a TLFMParams or a TLFM, got {type(value).__name__}")
    return value


def encoder_resolution(params=None):
    """One encoder count at each joint, 2 pi / (counts x gear_ratio) (rad).

    Examples
    --------
    >>> [f"{r:.4g}" for r in encoder_resolution()]
    ['1.534e-05', '3.068e-05']
    """
    p = _params(params)
    return np.array([2 * math.pi / (c * g) for c, g in zip(p.encoder_counts, p.gear_ratio)])


def quantise(theta, resolution):
    """Angles as an encoder reads them: the nearest whole count, resolution x
    round(theta / resolution) (rad).

    Examples
    --------
    >>> float(quantise(1e-4, 3e-5) / 3e-5)
    3.0
    """
    resolution = np.asarray(resolution, dtype=float)
    return resolution * np.round(np.asarray(theta, dtype=float) / resolution)


def gauge_matrix(arm):
    """G, shape (2, n_dof): the gauge deflection angles theta_defl = G q (rad).

    Quanser calibrates the base strain e = (T / 2) u''(0) of each link into
    theta_defl = (2 / 3) (L / T) e = (L / 3) u''(0), the tip deflection over L of a
    statically tip-loaded cantilever (L the gauge-to-tip distance, here the link length:
    the gauge sits at the clamped base; Quanser's 106 and 151 rad per unit strain give
    L = 0.202 and 0.201 m). In the modes, u''(0) = sum_j phi_j''(0) eta_j; each row is
    scaled by `TLFMParams.gauge_gain` (1: Quanser's calibration).

    Examples
    --------
    >>> arm = TLFM()
    >>> G = gauge_matrix(arm)
    >>> G.shape, bool(np.all(G[:, :2] == 0))
    ((2, 6), True)
    """
    check_instance("arm", arm, TLFM)
    g = np.zeros((2, arm.n_dof))
    start = 2
    for i, (modes, length, gain) in enumerate(zip(arm.modes, arm.params.link_length,
                                                 arm.params.gauge_gain)):
        g[i, start:start + modes.n_modes] = gain * length / 3 * modes.shape(0.0, 2)
        start += modes.n_modes
    return g


def encoder_system(params=None, name="encoder"):
    """The joint encoders as a static block: ``theta[i]`` in, ``theta_enc[i]`` out
    (`quantise` at `encoder_resolution`).

    Examples
    --------
    >>> enc = encoder_system()
    >>> enc.output(0.0, [], [1e-5, 1e-5]) / encoder_resolution()
    array([1., 0.])
    """
    resolution = encoder_resolution(params)
    return ct.nlsys(None, lambda t, x, u, p: quantise(u, resolution), inputs=_labels("theta", 2),
                    outputs=_labels("theta_enc", 2), name=name)


def gauge_system(arm, name="gauge"):
    """The strain gauges as a static block: ``eta[j]`` in, ``defl[i]`` (rad) out
    (`gauge_matrix`).

    Examples
    --------
    >>> arm = TLFM()
    >>> gauge_system(arm).output(0.0, [], np.zeros(4))
    array([0., 0.])
    """
    g = gauge_matrix(arm)[:, 2:]
    return ct.nlsys(None, lambda t, x, u, p: g @ u, inputs=_labels("eta", arm.n_dof - 2),
                    outputs=_labels("defl", 2), name=name)


def drive_system(params=None, name="drive"):
    """The drives as a static block: ``current[i]`` (A) in, ``tau[i]`` (N m) out,
    tau = torque_per_amp x clip(current, +-current_limit).

    Examples
    --------
    >>> drive_system().output(0.0, [], [0.1, 2.0]).round(4)
    array([0.8925, 1.053 ])
    """
    p = _params(params)
    gain = np.array(p.torque_per_amp)
    limit = np.array(p.current_limit)
    return ct.nlsys(None, lambda t, x, u, q: gain * np.clip(u, -limit, limit),
                    inputs=_labels("current", 2), outputs=_labels("tau", 2), name=name)


def _pair(name, value, *, positive=False):
    values = check_array(name, value, (2,))
    if positive and np.any(values < 0):
        raise ValueError(f"{name} must not be negative, got {value!r}")
    return tuple(float(v) for v in values)


@dataclasses.dataclass(frozen=True)
class Sensors:
    """What a sampled controller reads of the arm at each sample.

    Encoder angles, quantised to whole counts of the plant's encoders (`quantise` at
    `encoder_resolution`); gauge deflection angles as the plant's gauges read them
    (`gauge_matrix`, with the plant's `gauge_gain`) plus a constant bias and white
    Gaussian noise, drawn from ``numpy.random.default_rng(seed)`` afresh for each run
    (so a run is reproducible).

    Parameters
    ----------
    quantised : bool
        Quantise the encoder angles.
    gauge_noise : pair of float
        RMS of the noise on each gauge angle (rad); default the level measured in the
        shipped rig run, `tlfmctl.params.GAUGE_NOISE_RMS`.
    gauge_bias : pair of float
        Offset of each gauge angle (rad); default `tlfmctl.params.GAUGE_BIAS`.
    seed : int
        Seed of the noise.

    Examples
    --------
    >>> from tlfmctl import TLFM
    >>> arm = TLFM()
    >>> read = Sensors(seed=1).reader(arm)
    >>> theta, defl = read(np.zeros(arm.n_dof))
    >>> theta.tolist(), bool(abs(defl[0] - 5e-3) < 1e-3)
    ([0.0, 0.0], True)
    >>> Sensors(gauge_noise=(-1e-4, 0.0))
    Traceback (most recent call last):
    ...
    ValueError: gauge_noise must not be negative, got (-0.0001, 0.0)
    """

    quantised: bool = True
    gauge_noise: tuple = GAUGE_NOISE_RMS
    gauge_bias: tuple = GAUGE_BIAS
    seed: int = 0

    def __post_init__(self):
        check_bool("quantised", self.quantised)
        object.__setattr__(self, "gauge_noise", _pair("gauge_noise", self.gauge_noise,
                                                      positive=True))
        object.__setattr__(self, "gauge_bias", _pair("gauge_bias", self.gauge_bias))
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)):
            raise ValueError(f"seed must be an integer, got {self.seed!r}")

    @classmethod
    def exact(cls):
        """Sensors that read the arm as it is: no quantisation, noise or bias."""
        return cls(quantised=False, gauge_noise=(0.0, 0.0), gauge_bias=(0.0, 0.0))

    def reader(self, plant):
        """``read(q) -> (theta, defl)``: the readings of the plant at coordinates q, with
        a fresh noise generator (one reader per run)."""
        check_instance("plant", plant, TLFM)
        resolution = encoder_resolution(plant) if self.quantised else None
        gauge = gauge_matrix(plant)
        bias = np.array(self.gauge_bias)
        rms = np.array(self.gauge_noise)
        rng = np.random.default_rng(self.seed)

        def read(q):
            theta = q[:2] if resolution is None else quantise(q[:2], resolution)
            return theta, gauge @ q + bias + rms * rng.standard_normal(2)
        return read
