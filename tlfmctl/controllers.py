"""The arm and its controllers as python-control IO systems (eqs. 11, 24, 34, 37, 42-43).

Each factory returns a `control.NonlinearIOSystem` with named signals, so that
`tlfmctl.closedloop` can wire them by name:

- `plant_system`: the full assumed-modes arm (eq. 4), torque and disturbance inputs.
- `reference_system`: the desired joint trajectories of eqs. (42)-(43) and derivatives.
- `disturbance_system`: the torque disturbance read from the paper's d(t).
- `smc_system`: the LMI sliding-mode law of eq. (34) on the slow subsystem.
- `reaching_law_system`: the sliding-mode law with Gao's discrete reaching law, for a
  digital controller.
- `computed_torque_system`: the computed-torque PD baseline for the slow subsystem.
- `fast_controller_system`: the state feedback tau_f = -k x_f of eq. (37).
- `saturation_system`: the rig's joint torque limits.
- `modal_sensor_system`: the plant's deflections in the controller's modes, when the
  plant is not the model the controller was designed on.
- `roll_off_system`: a first-order low-pass on the fast law's torque.

Static blocks remember their last input and output: python-control re-evaluates every
block's output function on each pass of its static-loop solve (up to n_blocks + 1 passes
per right-hand-side call), and a block whose input has not changed need not recompute.
Gains come from `tlfmctl.lmi`; wiring and simulation are in `tlfmctl.closedloop`.
"""

from __future__ import annotations

import math

import control as ct
import numpy as np

from .model import TLFM
from .modes import mode_projection
from .params import check_instance, check_real
from .perturbation import epsilon, slow_terms

__all__ = ["paper_reference", "ConstantReference", "StepReference", "plant_system",
           "reference_system", "disturbance_system", "DISTURBANCE_AMPLITUDE",
           "smc_system", "reaching_law_system", "computed_torque_system", "fast_controller_system",
           "saturation_system", "modal_map", "modal_sensor_system", "roll_off_system",
           "plant_labels",
           "signal_labels"]


def signal_labels(base, n):
    """python-control's indexed signal names ``base[0] .. base[n-1]``.

    Examples
    --------
    >>> signal_labels("tau", 2)
    ['tau[0]', 'tau[1]']
    """
    return [f"{base}[{i}]" for i in range(n)]


class _LastValue:
    """Output function wrapper that skips recomputation when the input repeats.

    The last (key, value) pair is kept as one tuple and read once per call, so a block
    shared between threads never pairs one input with another's output. The key holds
    the input's shape with its bytes: a column of a batch (4, 1) and the point (4,) it
    holds are the same bytes, and their outputs are not the same arrays.
    """

    def __init__(self, func, key_on_time=False):
        self.func = func
        self.key_on_time = key_on_time
        self._last = (None, None)

    def __call__(self, t, x, u, params):
        key = t if self.key_on_time else (u.shape, u.tobytes())
        last = self._last
        if last[0] == key:
            return last[1]
        value = self.func(t, x, u, params)
        self._last = (key, value)
        return value


def plant_labels(arm):
    """State labels of the plant: q then q' (``theta[i], eta[j], dtheta[i], deta[j]``).

    Examples
    --------
    >>> from tlfmctl import TLFM
    >>> plant_labels(TLFM())[:3]
    ['theta[0]', 'theta[1]', 'eta[0]']
    """
    m = arm.n_dof - 2
    return signal_labels("theta", 2) + signal_labels("eta", m) + signal_labels("dtheta", 2) + signal_labels("deta", m)


def plant_system(arm, name="arm"):
    """The full arm of eq. (4) as a `control.NonlinearIOSystem`.

    The disturbance enters as a joint torque: N q'' + h + K q + D q' = [I; 0] (tau + d).

    Parameters
    ----------
    arm : TLFM
    name : str

    Returns
    -------
    control.NonlinearIOSystem
        Inputs ``tau[0..1]``, ``d[0..1]`` (N m). States ``theta[i], eta[j], dtheta[i],
        deta[j]`` (rad, m, rad/s, m/s). Outputs the same signals and ``tip[0..1]``, the
        elastic tip deflection of each link (m).

    Examples
    --------
    >>> from tlfmctl import TLFM
    >>> sys = plant_system(TLFM())
    >>> sys.input_labels
    ['tau[0]', 'tau[1]', 'd[0]', 'd[1]']
    >>> sys.output_labels[-2:]
    ['tip[0]', 'tip[1]']
    """
    check_instance("arm", arm, TLFM)
    n = arm.n_dof
    labels = plant_labels(arm)
    out = np.zeros((2 * n + 2, 2 * n))
    out[:2 * n] = np.eye(2 * n)
    m1, m2 = arm.modes
    out[2 * n, 2:2 + m1.n_modes] = m1.tip_value
    out[2 * n + 1, 2 + m1.n_modes:n] = m2.tip_value

    def update(t, x, u, params):
        return np.concatenate([x[n:], arm.accelerations(x[:n], x[n:], u[:2] + u[2:], check=False)])

    def output(t, x, u, params):
        return out @ x

    return ct.nlsys(update, output, inputs=signal_labels("tau", 2) + signal_labels("d", 2),
                    states=labels, outputs=labels + signal_labels("tip", 2), name=name)


def paper_reference(t):
    """Desired joint angles of eqs. (42)-(43) and their first two derivatives.

    theta_1d = pi/4 - 7/6 e^{-1.5 t} + 7/19 e^{-2 t},
    theta_2d = pi/6 - 7/5 e^{-1.5 t} + 7/11 e^{-2 t}.

    Parameters
    ----------
    t : float or ndarray
        Time (s).

    Returns
    -------
    theta_d, dtheta_d, ddtheta_d : ndarray, shape (2,) + shape(t)
        rad, rad/s, rad/s^2.

    Examples
    --------
    >>> np.round(paper_reference(0.0)[0], 4)
    array([-0.0128, -0.24  ])
    """
    if np.ndim(t) == 0:  # the simulation's path: plain floats are several times faster
        v = _paper_reference_floats(t)
        return np.array(v[0:2]), np.array(v[2:4]), np.array(v[4:6])
    t = np.asarray(t, dtype=float)
    shape = (2,) + (1,) * t.ndim
    a, b, final = (np.array(c).reshape(shape) for c in (_REF_A, _REF_B, _REF_FINAL))
    e1, e2 = np.exp(-1.5 * t), np.exp(-2.0 * t)
    return (final - a * e1 + b * e2, 1.5 * a * e1 - 2.0 * b * e2, -2.25 * a * e1 + 4.0 * b * e2)


def _paper_reference_floats(t):
    """`paper_reference` at one time as six floats: theta_d, theta_d', theta_d''."""
    e1, e2 = math.exp(-1.5 * t), math.exp(-2.0 * t)
    (a1, a2), (b1, b2), (f1, f2) = _REF_A, _REF_B, _REF_FINAL
    return (f1 - a1 * e1 + b1 * e2, f2 - a2 * e1 + b2 * e2,
            1.5 * a1 * e1 - 2.0 * b1 * e2, 1.5 * a2 * e1 - 2.0 * b2 * e2,
            -2.25 * a1 * e1 + 4.0 * b1 * e2, -2.25 * a2 * e1 + 4.0 * b2 * e2)


def _paper_reference_signals(t, x, u, params):
    """The reference block's output for `paper_reference`: the six in one array."""
    return np.array(_paper_reference_floats(t))


_REF_A = (7 / 6, 7 / 5)
_REF_B = (7 / 19, 7 / 11)
_REF_FINAL = (math.pi / 4, math.pi / 6)


class ConstantReference:
    """A reference that holds the joints at `theta` (rad): for linearising at rest.

    Examples
    --------
    >>> ConstantReference([0.5, -0.2])(3.0)[0]
    array([ 0.5, -0.2])
    """

    def __init__(self, theta):
        self.theta = np.asarray(theta, dtype=float).reshape(2)
        self._zero = np.zeros(2)

    def __call__(self, t):
        return self.theta, self._zero, self._zero


class StepReference:
    """A step of the joint references: `start` (rad) before time `at` (s), `start` +
    `step` from then on, rates and accelerations zero (the step is the reference a rig
    lab gives its controller, as in the measured step responses of `tlfmctl.rig`).

    Examples
    --------
    >>> ref = StepReference([math.radians(20.0), 0.0], at=0.5)
    >>> ref(0.4)[0], ref(0.5)[0].round(4)
    (array([0., 0.]), array([0.3491, 0.    ]))
    """

    def __init__(self, step, at=0.0, start=(0.0, 0.0)):
        self.step = np.asarray(step, dtype=float).reshape(2)
        self.start = np.asarray(start, dtype=float).reshape(2)
        if not (np.isfinite(self.step).all() and np.isfinite(self.start).all()):
            raise ValueError(f"step and start must be finite (rad), got step={step!r}, "
                             f"start={start!r}")
        self.at = check_real("at", at)
        self._after = self.start + self.step
        self._zero = np.zeros(2)

    def __call__(self, t):
        return (self._after if t >= self.at else self.start), self._zero, self._zero


def reference_system(trajectory=paper_reference, name="reference"):
    """A reference trajectory as a static IO block of time.

    Parameters
    ----------
    trajectory : callable
        ``t -> (theta_d, dtheta_d, ddtheta_d)``, each of shape (2,); default eqs. (42)-(43).
    name : str

    Returns
    -------
    control.NonlinearIOSystem
        No inputs; outputs ``theta_d[i], dtheta_d[i], ddtheta_d[i]``.

    Examples
    --------
    >>> sys = reference_system()
    >>> sys.output_labels[:2], sys.ninputs
    (['theta_d[0]', 'theta_d[1]'], 0)
    """
    def output(t, x, u, params):
        return np.concatenate([np.asarray(v, dtype=float).ravel() for v in trajectory(t)])

    fast = _paper_reference_signals if trajectory is paper_reference else output
    return ct.nlsys(None, _LastValue(fast, key_on_time=True), inputs=[],
                    outputs=signal_labels("theta_d", 2) + signal_labels("dtheta_d", 2)
                    + signal_labels("ddtheta_d", 2), name=name)


DISTURBANCE_AMPLITUDE = 0.1
"""Amplitude (N m) of the paper's disturbance (`disturbance_system`)."""


def disturbance_system(amplitude=DISTURBANCE_AMPLITUDE, name="disturbance"):
    """The paper's disturbance d(t) = [0.1 sin(pi q) sin(pi q')], read per joint.

    d_i = amplitude sin(pi theta_i) sin(pi theta_i') (N m), a torque at joint i (the
    reading recorded in docs/model.md). Replace the block to study other disturbances.

    Returns
    -------
    control.NonlinearIOSystem
        Inputs ``theta[i], dtheta[i]``; outputs ``d[i]``.

    Examples
    --------
    >>> sys = disturbance_system()
    >>> sys.output(0.0, [], [0.5, 0.0, 0.5, 0.0]).round(4)
    array([0.1, 0. ])
    """
    if not np.isfinite(amplitude):
        raise ValueError(f"amplitude must be finite, got {amplitude!r}")

    amplitude = float(amplitude)

    def output(t, x, u, params):
        if u.ndim == 1:   # one state, on floats (two joints); a batch (4, B) in numpy
            th1, th2, w1, w2 = u.tolist()
            return np.array([amplitude * math.sin(math.pi * th1) * math.sin(math.pi * w1),
                             amplitude * math.sin(math.pi * th2) * math.sin(math.pi * w2)])
        return amplitude * np.sin(np.pi * u[:2]) * np.sin(np.pi * u[2:])

    return ct.nlsys(None, _LastValue(output), inputs=signal_labels("theta", 2) + signal_labels("dtheta", 2),
                    outputs=signal_labels("d", 2), name=name)


_SLOW_INPUTS = (signal_labels("theta", 2) + signal_labels("dtheta", 2) + signal_labels("theta_d", 2)
                + signal_labels("dtheta_d", 2) + signal_labels("ddtheta_d", 2))


def _check_gain(name, value, shape):
    array = np.asarray(value, dtype=float)
    if array.ndim == 0 and shape == (2, 2):
        array = float(array) * np.eye(2)
    if array.shape != shape or not np.all(np.isfinite(array)):
        raise ValueError(f"{name} must be a finite array of shape {shape}, got {value!r}")
    return array


def smc_system(arm, lam, rho=10.0, phi=1.0, name="smc"):
    """The LMI sliding-mode controller of eq. (34) for the slow subsystem.

    s = e' + lambda e (eq. 24), e = theta - theta_d, and
    tau_s = M_s P_s + h_s + D_1 theta' - rho tanh(s / phi),
    P_s = theta_d'' - lambda e'. This reads the paper's undefined c_s as lambda (docs/model.md):
    on the slow model (14) it gives s' = -M_s^-1 rho tanh(s / phi), the
    intended reaching law. M_s and h_s are evaluated at the measured theta, eta = 0.

    Parameters
    ----------
    arm : TLFM
    lam : array_like, shape (2, 2), or float
        Sliding-surface gain lambda (1/s), e.g. ``tlfmctl.lmi.sliding_surface(...).gain``.
    rho : float or array_like, shape (2,)
        Switching gain rho (N m), 10 in the paper.
    phi : float
        Boundary-layer width of tanh(s / phi) (rad/s), 1 in the paper.
    name : str

    Returns
    -------
    control.NonlinearIOSystem
        Inputs ``theta, dtheta, theta_d, dtheta_d, ddtheta_d`` (each ``[i]``); outputs
        ``tau_s[i]`` (N m) and ``s[i]`` (rad/s).

    Examples
    --------
    >>> from tlfmctl import TLFM
    >>> sys = smc_system(TLFM(), 11.8095)
    >>> sys.output_labels
    ['tau_s[0]', 'tau_s[1]', 's[0]', 's[1]']
    >>> sys.output(0.0, [], np.zeros(10))  # on the reference, at rest: no torque
    array([0., 0., 0., 0.])
    """
    terms = slow_terms(arm)
    lam = _check_gain("lam", lam, (2, 2))
    rho = np.broadcast_to(np.asarray(rho, dtype=float), (2,)).copy()
    if not np.all(np.isfinite(rho)) or np.any(rho < 0):
        raise ValueError(f"rho must be non-negative and finite, got {rho!r}")
    if not np.isfinite(phi) or phi <= 0:
        raise ValueError(f"phi must be positive and finite, got {phi!r}")
    rho1, rho2 = rho.tolist()
    phi = float(phi)
    return _sliding_law(terms, lam, name, torque=lambda s1, s2: (
        rho1 * math.tanh(s1 / phi), rho2 * math.tanh(s2 / phi)))


def _sliding_law(terms, lam, name, torque=None, acceleration=None, rate_gain=None,
                 error_gain=None):
    """The slow laws' block: s = e' + lambda e and
    tau_s = M_s (theta_d'' - G_1 e' - G_2 e - acceleration(s)) + h_s + D_1 theta'
    - torque(s), M_s, h_s at the measured theta, eta = 0, with G_1 = `rate_gain`
    (default lambda) and G_2 = `error_gain` (default none): the sliding-mode laws, and
    computed torque with (k_d, k_p). Written on floats (two joints: numpy on arrays of
    two would cost several times more); `torque` and `acceleration` take and return pairs
    of floats."""
    d1, d2 = terms.joint_damping.tolist()
    l11, l12, l21, l22 = lam.ravel().tolist()
    r11, r12, r21, r22 = (lam if rate_gain is None else rate_gain).ravel().tolist()
    p11, p12, p21, p22 = (0.0,) * 4 if error_gain is None else error_gain.ravel().tolist()

    def output(t, x, u, params):
        th1, th2, w1, w2, r1, r2, v1, v2, a1, a2 = u.tolist()
        e1, e2, de1, de2 = th1 - r1, th2 - r2, w1 - v1, w2 - v2
        s1, s2 = de1 + (l11 * e1 + l12 * e2), de2 + (l21 * e1 + l22 * e2)
        m11, m12, m21, m22, h1, h2 = terms.rigid_terms(th2, w1, w2)
        g1, g2 = a1 - (r11 * de1 + r12 * de2), a2 - (r21 * de1 + r22 * de2)
        if error_gain is not None:
            g1, g2 = g1 - (p11 * e1 + p12 * e2), g2 - (p21 * e1 + p22 * e2)
        if acceleration is not None:
            f1, f2 = acceleration(s1, s2)
            g1, g2 = g1 - f1, g2 - f2
        tau1 = (m11 * g1 + m12 * g2) + h1 + d1 * w1
        tau2 = (m21 * g1 + m22 * g2) + h2 + d2 * w2
        if torque is not None:
            f1, f2 = torque(s1, s2)
            tau1, tau2 = tau1 - f1, tau2 - f2
        return np.array([tau1, tau2, s1, s2])

    return ct.nlsys(None, _LastValue(output), inputs=_SLOW_INPUTS,
                    outputs=signal_labels("tau_s", 2) + signal_labels("s", 2), name=name)


def reaching_law_system(arm, lam, rate, eps, boundary, name="reaching_law"):
    """The sliding-mode law with a discrete reaching law, for a digital controller.

    Gao, Wang & Homaifa (1995, IEEE Trans. Ind. Electron. 42(2), 117-122) ask the sampled
    sliding variable to obey s(k+1) - s(k) = -q T s(k) - eps T sgn(s(k)), which reaches
    and stays in a band of width ~eps T when 0 < q T < 1. On the slow model (14) the law
    that gives s' = -q s - eps sat(s / boundary) at each sample is

    tau_s = M_s (theta_d'' - lambda e' - q s - eps sat(s / boundary)) + h_s + D_1 theta',

    with sgn smoothed to sat over the boundary layer (no chattering at the sample rate).
    Unlike eq. (34), whose rho tanh(s / phi) acts on the joints through their small
    high-frequency inertia (the loop's -3.3e5 1/s pole), the reaching rate is set in
    acceleration units, the same on both joints: the rule that picks q, eps and the
    boundary from the sample time is `tlfmctl.registry.digital_reaching_law`.

    Parameters
    ----------
    arm : TLFM
    lam : array_like, shape (2, 2), or float
        Sliding-surface gain lambda (1/s).
    rate : float
        q (1/s), positive.
    eps : float
        eps (rad/s^2), non-negative.
    boundary : float
        Width of the boundary layer of sat (rad/s), positive.
    name : str

    Returns
    -------
    control.NonlinearIOSystem
        The signals of `smc_system`.

    Examples
    --------
    >>> from tlfmctl import TLFM
    >>> sys = reaching_law_system(TLFM(), 11.8095, 50.0, 1.0, 0.02)
    >>> sys.output(0.0, [], np.zeros(10))  # on the reference, at rest: no torque
    array([0., 0., 0., 0.])
    """
    terms = slow_terms(arm)
    lam = _check_gain("lam", lam, (2, 2))
    for label, value, positive in (("rate", rate, True), ("eps", eps, False),
                                   ("boundary", boundary, True)):
        if (isinstance(value, bool) or not np.isfinite(value) or value < 0
                or (positive and value == 0)):
            raise ValueError(f"{label} must be {'positive' if positive else 'non-negative'} "
                             f"and finite, got {value!r}")
    rate, eps, boundary = float(rate), float(eps), float(boundary)
    return _sliding_law(terms, lam, name, acceleration=lambda s1, s2: (
        rate * s1 + eps * min(max(s1 / boundary, -1.0), 1.0),
        rate * s2 + eps * min(max(s2 / boundary, -1.0), 1.0)))


def computed_torque_system(arm, kp, kd, lam=None, name="computed_torque"):
    """Computed-torque PD baseline for the slow subsystem.

    tau_s = M_s (theta_d'' - kd e' - kp e) + h_s + D_1 theta' (the references' [17, 18]
    kind of slow law). It outputs s = e' + lam e too, for comparison with the SMC.

    Parameters
    ----------
    arm : TLFM
    kp, kd : array_like, shape (2, 2), or float
        Stiffness (1/s^2) and damping (1/s) gains of the error dynamics
        e'' + kd e' + kp e = 0.
    lam : array_like, optional
        Gain of the reported s; default kp kd^-1.
    name : str

    Returns
    -------
    control.NonlinearIOSystem
        The same signals as `smc_system`.

    Examples
    --------
    >>> from tlfmctl import TLFM
    >>> sys = computed_torque_system(TLFM(), kp=25.0, kd=10.0)
    >>> sys.output(0.0, [], np.zeros(10))
    array([0., 0., 0., 0.])
    """
    terms = slow_terms(arm)
    kp = _check_gain("kp", kp, (2, 2))
    kd = _check_gain("kd", kd, (2, 2))
    lam = kp @ np.linalg.inv(kd) if lam is None else _check_gain("lam", lam, (2, 2))
    return _sliding_law(terms, lam, name, rate_gain=kd, error_gain=kp)


def fast_controller_system(arm, k, name="sfc"):
    """The fast state feedback tau_f = -k x_f of eq. (37).

    x_f = [delta - delta-bar; sqrt(epsilon) delta'] with delta = eta / epsilon measured and
    delta-bar (eq. 12) computed from the measured theta, theta' and the slow torque.

    Parameters
    ----------
    arm : TLFM
    k : array_like, shape (2, 2 m)
        Gain on the fast time scale (from `tlfmctl.lmi` on `fast_subsystem(arm, ...)`).
    name : str

    Returns
    -------
    control.NonlinearIOSystem
        Inputs ``theta[i], dtheta[i], eta[j], deta[j], tau_s[i]``; outputs ``tau_f[i]``.

    Examples
    --------
    >>> from tlfmctl import TLFM
    >>> sys = fast_controller_system(TLFM(), np.zeros((2, 8)))
    >>> sys.input_labels[-2:], sys.output_labels
    (['tau_s[0]', 'tau_s[1]'], ['tau_f[0]', 'tau_f[1]'])
    """
    terms = slow_terms(arm)
    m = arm.n_dof - 2
    k = _check_gain("k", getattr(k, "gain", k), (2, 2 * m))
    eps = epsilon(arm)
    # -k x_f = -k1 (eta / eps - delta-bar) - k2 deta / sqrt(eps): scale once, not per call
    k_measured = np.hstack([k[:, :m] / eps, k[:, m:] / np.sqrt(eps)])
    # k1 delta-bar = (k1 Q) z, z from the joints' floats (SlowTerms.quasi_steady_basis)
    k1_q = k[:, :m] @ terms.quasi_steady_matrix

    def output(t, x, u, params):
        _, theta2, w1, w2 = u[:4].tolist()
        z = terms.quasi_steady_basis(theta2, w1, w2, float(u[-2]), float(u[-1]))
        return k1_q @ z - k_measured @ u[4:4 + 2 * m]

    inputs = (signal_labels("theta", 2) + signal_labels("dtheta", 2) + signal_labels("eta", m)
              + signal_labels("deta", m) + signal_labels("tau_s", 2))
    return ct.nlsys(None, _LastValue(output), inputs=inputs, outputs=signal_labels("tau_f", 2),
                    name=name)


def saturation_system(limits, name="saturation"):
    """Joint torque limits: tau = clip(tau_cmd, -limit, limit).

    Parameters
    ----------
    limits : array_like, shape (2,)
        Torque limit of each joint (N m), e.g. ``TLFMParams().torque_limit``.

    Returns
    -------
    control.NonlinearIOSystem
        Inputs ``tau_cmd[i]``; outputs ``tau[i]``.

    Examples
    --------
    >>> saturation_system((8.4, 0.82)).output(0.0, [], [10.0, -0.5])
    array([ 8.4, -0.5])
    """
    limits = np.asarray(limits, dtype=float)
    if limits.shape != (2,) or not np.all(np.isfinite(limits)) or np.any(limits <= 0):
        raise ValueError(f"limits must be two positive numbers, got {limits!r}")

    def output(t, x, u, params):
        return np.clip(u, -limits, limits)

    return ct.nlsys(None, _LastValue(output), inputs=signal_labels("tau_cmd", 2),
                    outputs=signal_labels("tau", 2), name=name)


def modal_map(design, plant, points=None):
    """The matrix T with eta_design = T eta_plant: the plant's deflections in the
    design model's modes.

    Per link, with ``points=None``, `tlfmctl.modes.mode_projection` of the plant's shapes
    onto the design model's: a mass-weighted least-squares fit of the whole deflection
    field (perfect distributed sensing), positions matched as fractions of the link
    length. When the two have the same parameters this is exactly the selection of the
    first modes of each link (the projection is that to round-off, ~1e-13: the higher
    modes are orthogonal, so they are not seen). With `points`, the deflection is
    measured at those fractions of each link's length, as many points as the design
    model has modes on the link, and the design model's coordinates are the ones that
    pass through the measurements: phi_design(x) T = phi_plant(x) at the points. Higher
    modes then leak into what the controller sees (observation spillover).

    Parameters
    ----------
    design, plant : TLFM
    points : sequence of float in (0, 1], optional
        Measuring positions (fraction of the link length), the same on both links;
        ``len(points)`` must equal the design model's modes on each link.

    Returns
    -------
    ndarray, shape (sum(design.n_modes), sum(plant.n_modes))

    Examples
    --------
    >>> modal_map(TLFM(n_modes=1), TLFM(n_modes=2))
    array([[1., 0., 0., 0.],
           [0., 0., 1., 0.]])
    >>> modal_map(TLFM(n_modes=1), TLFM(n_modes=2), points=[1.0]).round(3)  # tip values
    array([[ 1.   ,  0.584,  0.   ,  0.   ],
           [ 0.   ,  0.   ,  1.   , -0.1  ]])
    """
    for name, value in (("design", design), ("plant", plant)):
        check_instance(f"{name}", value, TLFM)
    if points is not None:
        points = np.asarray(points, dtype=float).ravel()
        if (points.size == 0 or not np.all(np.isfinite(points)) or np.any(points <= 0)
                or np.any(points > 1) or np.unique(points).size != points.size):
            raise ValueError(f"points must be distinct fractions of the link length in "
                             f"(0, 1], got {points!r}")
        if any(points.size != n for n in design.n_modes):
            raise ValueError(f"points must hold one position per design mode of each link "
                             f"({design.n_modes}), got {points.size}: {points!r}")
    blocks = []
    for target, source in zip(design.modes, plant.modes):
        if points is not None:
            at_target = target.shape(points * target.length).T
            if np.linalg.cond(at_target) > 1e10:
                raise ValueError(f"points {points!r} do not tell the design model's modes "
                                 f"apart (condition number {np.linalg.cond(at_target):.3g})")
            blocks.append(np.linalg.solve(at_target, source.shape(points * source.length).T))
        elif design.params == plant.params:
            blocks.append(np.eye(target.n_modes, source.n_modes))
        else:
            blocks.append(mode_projection(target, source))
    (c1, p1), (c2, p2) = (b.shape for b in blocks)
    out = np.zeros((c1 + c2, p1 + p2))
    out[:c1, :p1] = blocks[0]
    out[c1:, p1:] = blocks[1]
    return out


def modal_sensor_system(design, plant, points=None, name="modal_sensor"):
    """The plant's modal coordinates and rates as the design model's (`modal_map`).

    What a controller designed on `design` is fed when it runs on `plant`: each link's
    deflection and its rate, measured over the whole link (``points=None``: nothing is
    left out, but where the plant's shapes differ from the controller's, the fit is what
    the controller sees) or at `points`, expressed in the controller's own modes. Sensors
    that measure less (strain gauges, quantised encoders) are other blocks.

    Parameters
    ----------
    design, plant : TLFM
    points : sequence of float, optional
        See `modal_map`.
    name : str

    Returns
    -------
    control.NonlinearIOSystem
        Inputs the plant's ``eta[j], deta[j]``; outputs the design model's ``eta_c[j],
        deta_c[j]`` (m, m/s).

    Examples
    --------
    >>> sys = modal_sensor_system(TLFM(), TLFM(n_modes=3))
    >>> sys.ninputs, sys.output_labels[:2]
    (12, ['eta_c[0]', 'eta_c[1]'])
    """
    t = modal_map(design, plant, points)
    mp = t.shape[1]

    def output(tm, x, u, params):
        return np.concatenate([t @ u[:mp], t @ u[mp:]])

    return ct.nlsys(None, _LastValue(output),
                    inputs=signal_labels("eta", mp) + signal_labels("deta", mp),
                    outputs=signal_labels("eta_c", t.shape[0]) + signal_labels("deta_c", t.shape[0]),
                    name=name)


def roll_off_system(corner, name="roll_off"):
    """A first-order low-pass on the fast law's torque: tau_f' = 2 pi f_c (tau_f,cmd - tau_f).

    Rolling the fast loop off above the modes it was designed on keeps it from acting on
    (and being driven by) the modes it does not know: the classic cure of spillover.
    Its state is the applied fast torque, zero at the start.

    Parameters
    ----------
    corner : float
        Corner frequency f_c (Hz), positive.
    name : str

    Returns
    -------
    control.NonlinearIOSystem
        Inputs ``tau_f_cmd[i]``, states and outputs ``tau_f[i]`` (N m).

    Examples
    --------
    >>> sys = roll_off_system(100.0)
    >>> sys.nstates, sys.input_labels, sys.output_labels
    (2, ['tau_f_cmd[0]', 'tau_f_cmd[1]'], ['tau_f[0]', 'tau_f[1]'])
    """
    try:
        corner = float(corner)
    except (TypeError, ValueError):
        raise ValueError(f"corner must be a positive frequency (Hz), got {corner!r}") from None
    if isinstance(corner, bool) or not math.isfinite(corner) or corner <= 0:
        raise ValueError(f"corner must be a positive finite frequency (Hz), got {corner!r}")
    rate = 2 * math.pi * corner

    def update(t, x, u, params):
        return rate * (u - x)

    def output(t, x, u, params):
        return x

    return ct.nlsys(update, output, inputs=signal_labels("tau_f_cmd", 2),
                    states=signal_labels("tau_f", 2), outputs=signal_labels("tau_f", 2),
                    name=name)
