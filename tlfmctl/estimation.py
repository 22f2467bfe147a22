"""Observers of the flexible states from what the rig measures.

The rig measures a quantised angle per joint and one strain-gauge angle per link
(`tlfmctl.sensors`); the laws need the joint rates and every modal coordinate and rate.
`design_estimator` makes a discrete-time steady-state Kalman filter of them on the
controller's model (`control.dlqe` on its zero-order-hold linearisation at rest), with a
bias state per gauge and, by default, an input-disturbance torque per joint (what the
model leaves out, the joints' Coulomb friction first), its gain scheduled in theta2; `Estimator` is the result, usable
step by step, as a `control.NonlinearIOSystem` (`Estimator.system`), or inside the
output-feedback controllers of `tlfmctl.closedloop.digital_controller`. The laws are the
controllers'; the sampled-data driver is `tlfmctl.closedloop.simulate`.
"""

from __future__ import annotations

import dataclasses
import math

import control as ct
import numpy as np

from .model import TLFM
from .params import (IDENTIFIED_PARAMS, check_array, check_count, check_instance, check_positive,
                     check_real)
from .sensors import Sensors, encoder_resolution, gauge_matrix

__all__ = ["rest_linearisation", "design_estimator", "Estimator", "ESTIMATOR_GRID",
           "TORQUE_NOISE", "BIAS_DRIFT", "DISTURBANCE_DRIFT"]

ESTIMATOR_GRID = 24
"""Points of the theta2 schedule over one turn (15 deg apart). The estimator's model
changes with theta2 through the mass matrix; between grid points its matrices and gain
are interpolated linearly (periodic in theta2). docs/model.md ("Output feedback")
gives what a single point costs instead."""

TORQUE_NOISE = IDENTIFIED_PARAMS.joint_coulomb
"""Default RMS (N m) of the process noise on the joint torques: the torque the
controller's model leaves out, the Coulomb friction identified on the rig (0.36 and
0.23 N m), held over a sample as the torque is."""

BIAS_DRIFT = 1e-6
"""Default RMS (rad) per sample of the random walk of each gauge's bias: 2.2e-5 rad over
the rig's 19 s run, a slow drift against the 1.3e-4 rad gauge noise."""


DISTURBANCE_DRIFT = 0.02
"""Default RMS (N m) per sample of the random walk of each joint's input-disturbance
torque. Coulomb friction flips by 2 F (0.7 and 0.5 N m on the identified arm) when a
joint reverses; at 0.02 N m per sample the filter designed on the identified arm follows
such a step (on its noise-free linear model) to 75 % (joint 1) and 88 % (joint 2) in 25
samples (50 ms), to 94 and 99 % in 50. docs/model.md ("Output feedback") gives what it
buys."""


def rest_linearisation(arm, theta2=0.0):
    """(A, B) of the arm linearised at rest at theta2, states q, q', inputs the joint
    torques: N q'' + D q' + K q = [I; 0] tau with N = N(q) at q = (0, theta2, 0, ...)
    (h is quadratic in q' and vanishes with its derivative at rest). Exact for any
    theta1, which does not enter the dynamics. Coulomb friction is left out: its smoothed
    slope F / v_s would lock the joints (docs/rig.md).

    Examples
    --------
    >>> a, b = rest_linearisation(TLFM())
    >>> a.shape, b.shape
    ((12, 12), (12, 2))
    """
    check_instance("arm", arm, TLFM)
    n = arm.n_dof
    inverse = np.linalg.inv(arm.mass_matrix(arm.rest_state(check_real("theta2", theta2))))
    a = np.zeros((2 * n, 2 * n))
    a[:n, n:] = np.eye(n)
    a[n:, :n] = -inverse @ arm.stiffness_matrix
    a[n:, n:] = -inverse @ arm.damping_matrix
    b = np.zeros((2 * n, 2))
    b[n:] = inverse @ arm.input_matrix
    return a, b


def _labels(base, n):
    return [f"{base}[{i}]" for i in range(n)]


@dataclasses.dataclass(frozen=True)
class Estimator:
    """A discrete-time steady-state Kalman filter of the arm's state from encoders and
    gauges, scheduled in theta2 (`design_estimator` makes it).

    The state is x = [q, q', b, d] (the arm's coordinates and rates in the design
    model's modes, the gauges' biases and, with `disturbance`, a torque at each joint
    that the model leaves out, entering as tau does), the measurement
    y = [theta_enc, defl] = C x. Each sample k the filter corrects its prediction with
    the reading, then predicts:

        x(k|k) = x(k|k-1) + M(theta2) (y(k) - C x(k|k-1))
        x(k+1|k) = A(theta2) x(k|k) + B(theta2) tau(k)

    with theta2 the encoder's reading, A, B the zero-order-hold model and M the Kalman
    filter gain (the predictor gain of `control.dlqe` is L = A M).

    Attributes
    ----------
    arm : TLFM
        The model it is designed on.
    sample_time : float
    theta2 : ndarray, shape (g,)
        The schedule's points (rad), ascending over one turn.
    a, b, m : ndarray, shape (g, nx, nx), (g, nx, 2), (g, nx, 4)
        A, B and M at the points.
    c : ndarray, shape (4, nx)
    covariance : ndarray, shape (g, nx, nx)
        The steady-state prediction error covariance at the points.
    torque_noise, bias_drift, measurement_noise, disturbance_drift
        The noise it is designed for (N m, rad, rad, N m; `disturbance_drift` None
        without disturbance states).
    """

    arm: TLFM
    sample_time: float
    theta2: np.ndarray
    a: np.ndarray
    b: np.ndarray
    m: np.ndarray
    c: np.ndarray
    covariance: np.ndarray
    torque_noise: tuple
    bias_drift: float
    measurement_noise: tuple
    disturbance_drift: float = None

    @property
    def nstates(self):
        return self.a.shape[1]

    @property
    def disturbance(self):
        """Whether it estimates the joints' input-disturbance torques (``dist_hat[i]``,
        the last two states)."""
        return self.disturbance_drift is not None

    @property
    def state_labels(self):
        """``theta_hat[i], eta_hat[j], dtheta_hat[i], deta_hat[j], bias_hat[i]`` and,
        with `disturbance`, ``dist_hat[i]`` (N m)."""
        m = self.arm.n_dof - 2
        return (_labels("theta_hat", 2) + _labels("eta_hat", m) + _labels("dtheta_hat", 2)
                + _labels("deta_hat", m) + _labels("bias_hat", 2)
                + (_labels("dist_hat", 2) if self.disturbance else []))

    def check_fits(self, arm, sample_time, name="estimator", model="arm",
                   owner="the controller's"):
        """A ValueError (naming `name`) unless the filter serves a controller designed on
        `arm` at `sample_time`: designed on that arm or on its friction-free twin (a
        filter leaves Coulomb friction out: `rest_linearisation`), at that sample time."""
        mine, theirs = self.arm.without_coulomb(), arm.without_coulomb()
        if self.arm is not arm and not (mine.params == theirs.params
                                        and mine.n_modes == theirs.n_modes):
            raise ValueError(f"{name} was designed on another model than {model}")
        if abs(self.sample_time - sample_time) > 1e-12 * sample_time:
            raise ValueError(f"{name}'s sample time is {self.sample_time:g} s, {owner} "
                             f"{sample_time:g} s")

    def _weights(self, theta2):
        grid = self.theta2
        if len(grid) == 1:
            return 0, 0, 0.0
        turn = 2 * math.pi
        x = (theta2 - grid[0]) % turn
        step = turn / len(grid)
        k = min(int(x / step), len(grid) - 1)
        return k, (k + 1) % len(grid), x / step - k

    def matrices(self, theta2):
        """(A, B, M) at theta2 (rad): linear interpolation between the schedule's points."""
        i, j, w = self._weights(theta2)
        if w == 0.0:
            return self.a[i], self.b[i], self.m[i]
        return ((1 - w) * self.a[i] + w * self.a[j], (1 - w) * self.b[i] + w * self.b[j],
                (1 - w) * self.m[i] + w * self.m[j])

    def correct(self, prior, y):
        """x(k|k) from the prediction x(k|k-1) and the reading y = [theta_enc, defl]."""
        _, _, m = self.matrices(y[1])
        return prior + m @ (y - self.c @ prior)

    def predict(self, posterior, tau, theta2):
        """x(k+1|k) from x(k|k) and the torque held over the sample."""
        a, b, _ = self.matrices(theta2)
        return a @ posterior + b @ tau

    def initial_state(self, y):
        """The prediction to start from, the arm at rest at its first reading: q's joint
        angles the encoders', deflections and rates zero, the biases the gauges'
        readings (a deflected link at rest is not an equilibrium of the model)."""
        x = np.zeros(self.nstates)
        n = self.arm.n_dof
        x[:2] = y[:2]
        x[2 * n:2 * n + 2] = y[2:4]
        return x

    def error_poles(self, theta2=0.0):
        """Eigenvalues of the prediction error's dynamics, A (I - M C), at theta2."""
        a, _, m = self.matrices(check_real("theta2", theta2))
        return np.linalg.eigvals(a @ (np.eye(self.nstates) - m @ self.c))

    def system(self, name="estimator"):
        """The filter as a discrete-time `control.NonlinearIOSystem`: inputs
        ``theta[i]`` (encoder angle), ``defl[i]`` (gauge angle), ``tau[i]`` (the torque
        held over the sample); states x(k|k-1) (`state_labels`, start it at
        `initial_state`); outputs x(k|k) under the same names.

        Examples
        --------
        >>> est = design_estimator(TLFM(), grid=1)
        >>> sys = est.system()
        >>> sys.dt, sys.input_labels[2:], sys.nstates
        (0.002, ['defl[0]', 'defl[1]', 'tau[0]', 'tau[1]'], 16)
        """
        def output(t, x, u, params):
            return self.correct(x, u[:4])

        def update(t, x, u, params):
            return self.predict(self.correct(x, u[:4]), u[4:6], u[1])

        return ct.nlsys(update, output, dt=self.sample_time, name=name,
                        inputs=_labels("theta", 2) + _labels("defl", 2) + _labels("tau", 2),
                        outputs=self.state_labels, states=self.state_labels)


def _positive_pair(name, value):
    values = check_array(name, value, (2,))
    if np.any(values <= 0):
        raise ValueError(f"{name} must be positive, got {value!r}")
    return tuple(float(v) for v in values)


def design_estimator(arm, sample_time=0.002, *, sensors=None, torque_noise=None,
                     bias_drift=BIAS_DRIFT, disturbance=True,
                     disturbance_drift=DISTURBANCE_DRIFT, grid=ESTIMATOR_GRID):
    """The steady-state Kalman filter of the arm's state from its encoders and gauges,
    designed on `arm` (the controller's model, never the plant).

    At each of `grid` values of theta2 over one turn: the rest linearisation
    (`rest_linearisation`), discretised with a zero-order hold (`control.sample_system`),
    augmented with one random-walk bias per gauge and (`disturbance`) one random-walk
    torque per joint entering as the joint torque does (an input disturbance: the
    filter then estimates what the model leaves out, and a law that subtracts it has no
    steady offset, as offset-free model-predictive control does; Muske and Badgwell 2002,
    J. Process Control 12(5)); process noise on the held joint torques
    (`torque_noise`), the biases (`bias_drift`) and the disturbances
    (`disturbance_drift`); measurement noise the
    encoders' quantisation (resolution^2 / 12) and the gauges' noise (`sensors`);
    `control.dlqe` gives the prediction covariance P and the filter gain is
    M = P C^T (C P C^T + R)^-1 (Kalman 1960).

    Parameters
    ----------
    arm : TLFM
        The controller's design model (its encoders and gauge gains are what it assumes).
    sample_time : float
        T (s).
    sensors : Sensors, optional
        The noise it is designed for; default `Sensors()` (the rig's measured gauge noise).
        Gauges without noise need an explicit positive level here.
    torque_noise : pair of float, optional
        RMS (N m) of the unknown torque on each joint; default `TORQUE_NOISE`.
    bias_drift : float
        RMS (rad) per sample of the gauges' bias random walk.
    disturbance : bool
        Estimate an input-disturbance torque per joint (``dist_hat[i]``).
    disturbance_drift : float
        RMS (N m) per sample of its random walk; default `DISTURBANCE_DRIFT`.
    grid : int
        Points of the theta2 schedule over one turn; 1 designs at theta2 = 0 only.

    Returns
    -------
    Estimator

    Raises
    ------
    ValueError
        For a bad argument, or sensors without gauge noise (the filter would trust the
        gauges exactly).

    Examples
    --------
    >>> est = design_estimator(TLFM(), grid=4)
    >>> est.theta2.round(3).tolist(), bool(np.abs(est.error_poles(0.3)).max() < 1)
    ([-3.142, -1.571, 0.0, 1.571], True)
    """
    check_instance("arm", arm, TLFM)
    ts = check_positive("sample_time", sample_time, "s")
    sensors = Sensors() if sensors is None else sensors
    if not isinstance(sensors, Sensors):
        raise ValueError(f"sensors must be a Sensors, got {type(sensors).__name__}")
    if min(sensors.gauge_noise) <= 0:
        raise ValueError(f"sensors.gauge_noise must be positive to design an estimator, got "
                         f"{sensors.gauge_noise!r}: pass the noise level to design for")
    torque = _positive_pair("torque_noise", TORQUE_NOISE if torque_noise is None
                            else torque_noise)
    drift = check_positive("bias_drift", bias_drift, "rad")
    if not isinstance(disturbance, bool):
        raise ValueError(f"disturbance must be True or False, got {disturbance!r}")
    dd = check_real("disturbance_drift", disturbance_drift) if disturbance else None
    if disturbance and dd <= 0:
        raise ValueError(f"disturbance_drift must be positive (N m), got "
                         f"{disturbance_drift!r}")
    check_count("grid", grid)
    n = arm.n_dof
    nd = 2 if disturbance else 0
    nx = 2 * n + 2 + nd
    c = np.zeros((4, nx))
    c[0, 0] = c[1, 1] = 1.0
    c[2:, :n] = gauge_matrix(arm)
    c[2:, 2 * n:2 * n + 2] = np.eye(2)
    resolution = encoder_resolution(arm)
    noise = np.concatenate([resolution / math.sqrt(12), sensors.gauge_noise])
    rn = np.diag(noise**2)
    walks = [drift**2] * 2 + ([dd**2] * nd if nd else [])
    qn = np.diag(np.concatenate([np.square(torque), walks]))
    points = -math.pi + 2 * math.pi * np.arange(grid) / grid if grid > 1 else np.zeros(1)
    out = {"a": [], "b": [], "m": [], "covariance": []}
    for theta2 in points:
        a_c, b_c = rest_linearisation(arm, theta2)
        zoh = ct.sample_system(ct.ss(a_c, b_c, np.eye(2 * n), 0), ts, "zoh")
        a = np.eye(nx)
        a[:2 * n, :2 * n] = zoh.A
        b = np.zeros((nx, 2))
        b[:2 * n] = zoh.B
        if nd:
            a[:2 * n, 2 * n + 2:] = zoh.B   # the disturbance enters as tau does
        g = np.zeros((nx, 4 + nd))
        g[:, :2] = b
        g[2 * n:, 2:] = np.eye(2 + nd)
        w = g @ qn @ g.T
        _, p, _ = ct.dlqe(a, np.eye(nx), c, (w + w.T) / 2, rn)   # symmetric to round-off
        p = (p + p.T) / 2
        out["a"].append(a)
        out["b"].append(b)
        out["m"].append(p @ c.T @ np.linalg.inv(c @ p @ c.T + rn))
        out["covariance"].append(p)
    return Estimator(arm=arm, sample_time=ts, theta2=points,
                     **{k: np.array(v) for k, v in out.items()}, c=c, torque_noise=torque,
                     bias_drift=drift, measurement_noise=tuple(float(v) for v in noise),
                     disturbance_drift=dd)
