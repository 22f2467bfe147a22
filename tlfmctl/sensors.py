"""What the rig measures and how a current becomes a torque.

The Quanser 2DSFL measures each joint with an encoder on its motor shaft (quantised angle)
and each link with one strain gauge at its clamped base, read as a deflection angle; its
amplifiers turn a current command into a joint torque through the motor constant, the
gearhead and its efficiency, within current limits (design notes section 6,
docs/rig.md). Here are those maps as functions of the arm's coordinates and as static IO
blocks with named signals. The filters and the law that use them are the controller's
(`tlfmctl.rig.quanser_lqr`); noise is left to the caller.
"""

from __future__ import annotations

import math

import control as ct
import numpy as np

from .model import TLFM
from .params import TLFMParams

__all__ = ["encoder_resolution", "quantise", "gauge_matrix", "encoder_system",
           "gauge_system", "drive_system"]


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
    if not isinstance(arm, TLFM):
        raise ValueError(f"arm must be a TLFM, got {type(arm).__name__}")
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
