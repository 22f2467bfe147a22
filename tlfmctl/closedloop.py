"""The closed loop: interconnection by signal names, and simulation (eq. 11).

`closed_loop` wires the blocks of a controller (looked up in `tlfmctl.registry`) to the
plant, the reference and the disturbance with `control.interconnect`; `simulate` runs the
paper's scenario (or another) through `control.input_output_response` and returns
python-control's `TimeResponseData` with named signals.

The closed loop is stiff: the SMC's switching term rho tanh(s / phi) acting on joint rates
through the small effective inertias puts a closed-loop pole far out on the negative real
axis (`tlfmctl reproduce` reports where), while the flexible modes ring at a few to some
tens of Hz, so an explicit integrator is unstable at any useful step. `simulate` uses an
implicit method (Radau by default) with the Jacobian of a fused right-hand side
(`FusedClosedLoop`, the same closed loop written as one function, which the tests check
against the interconnection), and stops with `SimulationDiverged` naming the time and
signal when a state leaves its plausible range. Designs are upstream (`tlfmctl.registry`);
figures, reports and the CLI are downstream.
"""

from __future__ import annotations

import warnings

import control as ct
import numpy as np
from threadpoolctl import threadpool_limits

from .controllers import (ConstantReference, disturbance_system, fast_controller_system,
                          modal_sensor_system, paper_reference, plant_system,
                          reference_system, roll_off_system, saturation_system,
                          signal_labels)
from .interconnect import NonFiniteSignal, OrderedInterconnect
from .model import SMALL_DEFLECTION_RANGE, TLFM
from .params import TLFMParams, check_array, check_bool, check_real
from . import registry
from .lmi import LMISolverError
from .registry import (CONTROLLERS, FAST_DAMPING, FAST_DECAY, PAPER_ALPHA, PAPER_RHO,
                       Gains, controller_spec, fast_design_grid)

# CONTROLLERS, PAPER_ALPHA, PAPER_RHO, FAST_DECAY and FAST_DAMPING are importable from
# here as in 0.1; they live in (and are documented with) tlfmctl.registry.
__all__ = ["PAPER_INITIAL_ANGLE", "SLOW_BLOCK", "FAST_BLOCK", "SENSOR_BLOCK", "ROLL_OFF_BLOCK",
           "DIVERGENCE_LIMITS", "Gains", "design_gains", "design_arm", "plant_arm",
           "closed_loop", "FusedClosedLoop",
           "SimulationDiverged", "simulate", "linearize_loop", "loop_at_plant_input",
           "linearize"]

PAPER_INITIAL_ANGLE = 0.05
"""theta1(0) = 0.05 rad, all else zero (the paper lists 8 numbers for 6 coordinates)."""

SLOW_BLOCK = "slow_law"
"""Name of the slow law's block in every closed loop."""

FAST_BLOCK = "fast_law"
"""Name of the fast law's block in every closed loop (k = 0 without a fast loop)."""

SENSOR_BLOCK = "modal_sensor"
"""Name of the block that gives the fast law the plant's deflections in its own modes
(`tlfmctl.controllers.modal_sensor_system`), in a loop whose plant is not the design
model."""

ROLL_OFF_BLOCK = "roll_off"
"""Name of the low-pass on the fast law's torque (`tlfmctl.controllers.roll_off_system`)
in a loop built with ``roll_off=f_c``."""


def design_gains(arm, controller="composite", **options):
    """`tlfmctl.registry.design_gains`, and for a fast gain designed on fewer modes than
    the arm has (`registry.FAST_DESIGN_MODES`) a proof that the whole loop holds: the
    closed loop linearised at rest (`linearize_loop`) at every elbow angle of
    `registry.fast_design_grid` (and its mirror image, theta2 -> -theta2) must have
    every pole in the open left half-plane, or `tlfmctl.lmi.LMISolverError` says where
    it does not.

    Parameters
    ----------
    arm : TLFM
    controller : str
    **options
        ``alpha``, ``rho``, ``solver`` of `tlfmctl.registry.design_gains`.

    Returns
    -------
    Gains

    Examples
    --------
    >>> g = design_gains(TLFM(n_modes=3))
    >>> g.design_modes, g.k.shape
    ((2, 2), (2, 12))
    """
    gains = registry.design_gains(arm, controller, **options)
    if gains.design_modes is None:
        return gains
    grid = fast_design_grid(arm)
    for theta2 in np.unique(np.concatenate([grid, -grid])):
        poles = linearize_loop(arm, gains, (np.pi / 4, theta2),
                               controller=gains.controller).poles()
        if not np.all(poles.real < 0):
            worst = poles[np.argmax(poles.real)]
            raise LMISolverError(
                f"the {gains.controller!r} loop with its fast gain designed on "
                f"{gains.design_modes} modes per link is not stable on the arm's "
                f"{arm.n_modes}: linearised at theta2 = {theta2:.3g} rad it has a pole at "
                f"{worst:.4g} 1/s")
    return gains


def design_arm(arm=None, n_modes=None):
    """The arm a run is designed on, from a `TLFM`, a `TLFMParams` or None (the rig).

    Parameters
    ----------
    arm : TLFM, TLFMParams or None
    n_modes : int or tuple, optional
        Modes per link when `arm` is not a `TLFM` (default 2); with a `TLFM` it must
        match the arm's own or be None.

    Returns
    -------
    TLFM

    Examples
    --------
    >>> design_arm(None, 1)
    TLFM(n_modes=(1, 1), n_dof=4)
    """
    if isinstance(arm, TLFM):
        if n_modes is not None and TLFM(arm.params, n_modes).n_modes != arm.n_modes:
            raise ValueError(f"n_modes={n_modes!r} contradicts the arm given, which has "
                             f"n_modes={arm.n_modes}; pass one or the other")
        return arm
    if arm is None or isinstance(arm, TLFMParams):
        return TLFM(TLFMParams() if arm is None else arm, 2 if n_modes is None else n_modes)
    raise ValueError(f"arm must be a TLFM, a TLFMParams or None, got {type(arm).__name__}")


def plant_arm(arm, plant=None):
    """The arm a loop integrates: `plant`, checked against the design model `arm`, or
    `arm` itself when `plant` is None.

    The plant is the truth the controller does not know: its own parameters and mode
    count. It must have at least the design model's modes on each link (the controller's
    fast state is made of them; a plant coarser than the controller's model is a model
    error, not a mismatch study).

    Parameters
    ----------
    arm : TLFM
        The controller's design model.
    plant : TLFM or None

    Returns
    -------
    TLFM

    Examples
    --------
    >>> plant_arm(TLFM(), TLFM(n_modes=3)).n_modes
    (3, 3)
    >>> plant_arm(TLFM(n_modes=3), TLFM())
    Traceback (most recent call last):
    ...
    ValueError: plant has n_modes=(2, 2), fewer than the design model's (3, 3) on a link: the controller's fast state needs at least its own modes of the plant; give the plant more modes or design on fewer
    """
    if not isinstance(arm, TLFM):
        raise ValueError(f"arm must be a TLFM, got {type(arm).__name__}")
    if plant is None:
        return arm
    if not isinstance(plant, TLFM):
        raise ValueError(f"plant must be a TLFM (its own TLFMParams and n_modes) or None, "
                         f"got {type(plant).__name__}")
    if any(p < c for p, c in zip(plant.n_modes, arm.n_modes)):
        raise ValueError(f"plant has n_modes={plant.n_modes}, fewer than the design model's "
                         f"{arm.n_modes} on a link: the controller's fast state needs at "
                         f"least its own modes of the plant; give the plant more modes or "
                         f"design on fewer")
    return plant


def _same_model(arm, plant):
    """The plant is the design model itself (same parameters, same modes)."""
    return plant is arm or (plant.params == arm.params and plant.n_modes == arm.n_modes)


def _blocks(arm, gains, controller, disturbance, saturate, trajectory, phi, plant=None,
            sensor_points=None, roll_off=None):
    """The blocks of a closed loop, by name. A controller without a fast loop gets a fast
    block with k = 0, so every closed loop has the same signals (tau_f = 0 exactly). The
    controller's blocks are built on `arm`, the plant block on `plant`; a modal sensor
    block goes between them when the two differ."""
    spec = controller_spec(controller)
    plant = plant_arm(arm, plant)
    if not isinstance(gains, Gains):
        raise ValueError(f"gains must be a Gains (from design_gains), got "
                         f"{type(gains).__name__}")
    shape = (2, 2 * (arm.n_dof - 2))
    if gains.k is not None and np.shape(gains.k) != shape:
        raise ValueError(f"gains have a fast gain of shape {np.shape(gains.k)}, but the design "
                         f"model arm has n_modes={arm.n_modes} (a fast gain of shape {shape}): "
                         f"design the gains on the arm the controller is built on")
    saturate = check_bool("saturate", saturate)
    blocks = {"arm": plant_system(plant), "reference": reference_system(trajectory),
              SLOW_BLOCK: spec.slow_block(arm, gains, phi, SLOW_BLOCK)}
    if sensor_points is not None or not _same_model(arm, plant):
        blocks[SENSOR_BLOCK] = modal_sensor_system(arm, plant, sensor_points, SENSOR_BLOCK)
    if spec.fast_block is None:
        blocks[FAST_BLOCK] = fast_controller_system(arm, np.zeros((2, 2 * (arm.n_dof - 2))),
                                                    name=FAST_BLOCK)
    else:
        blocks[FAST_BLOCK] = spec.fast_block(arm, gains, FAST_BLOCK)
    if disturbance is True:
        blocks["disturbance"] = disturbance_system()
    elif disturbance is not False:
        if not isinstance(disturbance, ct.NonlinearIOSystem):
            raise ValueError("disturbance must be True, False or a NonlinearIOSystem, got "
                             f"{disturbance!r}")
        blocks["disturbance"] = disturbance.copy(name="disturbance")
    if saturate:
        blocks["saturation"] = saturation_system(plant.params.torque_limit)
    if roll_off is not None:
        blocks[ROLL_OFF_BLOCK] = roll_off_system(roll_off, ROLL_OFF_BLOCK)
    return blocks


def _state_labels(blocks):
    """States of a loop: the plant's q, q', then the roll-off's, if any."""
    labels = list(blocks["arm"].state_labels)
    if ROLL_OFF_BLOCK in blocks:
        labels += [f"{ROLL_OFF_BLOCK}.{s}" for s in blocks[ROLL_OFF_BLOCK].state_labels]
    return labels


def closed_loop(arm, gains, *, controller="composite", disturbance=True, saturate=False,
                trajectory=paper_reference, phi=1.0, name="closed_loop", ordered=True,
                plant=None, sensor_points=None, roll_off=None):
    """The closed loop of eq. (11), wired by signal names with `control.interconnect`.

    What the controller knows: `arm`, its design model. The SMC's model terms (M_s, h_s,
    D_1 of eq. 34) and the fast law's quasi-steady deflection (eq. 12) and modal scaling
    epsilon are computed from `arm`, and `gains` were designed on it. What it measures:
    the plant's joint angles and rates exactly, and each link's deflection field and its
    rate, expressed in the design model's modes (`SENSOR_BLOCK`,
    `tlfmctl.controllers.modal_map`: the first modes of each link when the plant has the
    design model's parameters, a least-squares fit of the plant's deflection otherwise;
    or, with `sensor_points`, the modes through the deflections at those points, which
    the plant's higher modes leak into).

    Parameters
    ----------
    arm : TLFM
        The controller's design model.
    gains : Gains
        From `design_gains` on `arm`.
    controller : str
        A name of `CONTROLLERS` (`tlfmctl.registry`): which slow and fast blocks go in
        (a controller without a fast loop gets k = 0).
    disturbance : bool or control.NonlinearIOSystem
        True: the paper's disturbance block; False: none; or a block with inputs
        ``theta[i], dtheta[i]`` and outputs ``d[i]``.
    saturate : bool
        Clip the joint torques at the plant's limits (`TLFMParams.torque_limit`).
    trajectory : callable
        Reference ``t -> (theta_d, dtheta_d, ddtheta_d)``.
    phi : float
        SMC boundary-layer width (rad/s).
    ordered : bool
        Return an `OrderedInterconnect` (one evaluation per block per call) rather than
        python-control's plain `InterconnectedSystem`; the signals are the same.
    plant : TLFM, optional
        The arm the loop integrates, with its own parameters and modes (at least the
        design model's on each link); default `arm` itself.
    sensor_points : sequence of float, optional
        Fractions of each link's length where its deflection is measured, one per design
        mode (`tlfmctl.controllers.modal_map`); default the whole deflection field.
    roll_off : float, optional
        Corner frequency (Hz) of a first-order low-pass on the fast law's torque
        (`ROLL_OFF_BLOCK`); default none. ``tau_f`` is then the filtered torque.

    Returns
    -------
    control.InterconnectedSystem
        No external inputs. States the plant's q, q' (then the roll-off's). Outputs ``theta[i], dtheta[i],
        theta_d[i], eta[j], deta[j], tip[i], s[i], tau_s[i], tau_f[i], tau[i]`` and
        ``d[i]`` when disturbed; ``eta``, ``deta`` and ``tip`` are the plant's (all its
        modes).

    Examples
    --------
    >>> from tlfmctl import TLFM
    >>> arm = TLFM()
    >>> sys = closed_loop(arm, design_gains(arm))
    >>> sys.ninputs, sys.nstates, sys.output_labels[-4:]
    (0, 12, ['tau[0]', 'tau[1]', 'd[0]', 'd[1]'])
    """
    ordered = check_bool("ordered", ordered)
    blocks = _blocks(arm, gains, controller, disturbance, saturate, trajectory, phi, plant,
                     sensor_points, roll_off)
    m = blocks["arm"].nstates // 2 - 2
    slow = SLOW_BLOCK
    fast = ROLL_OFF_BLOCK if ROLL_OFF_BLOCK in blocks else FAST_BLOCK
    connections = _controller_connections(blocks)
    if "saturation" in blocks:
        connections.append(["saturation.tau_cmd", f"{slow}.tau_s", f"{fast}.tau_f"])
        connections.append(["arm.tau", "saturation.tau"])
        tau_out = ["saturation.tau"]
    else:
        connections.append(["arm.tau", f"{slow}.tau_s", f"{fast}.tau_f"])
        tau_out = [[f"{slow}.tau_s[{i}]", f"{fast}.tau_f[{i}]"] for i in range(2)]
    outlist = ["arm.theta", "arm.dtheta", "reference.theta_d", "arm.eta", "arm.deta",
               "arm.tip", f"{slow}.s", f"{slow}.tau_s", f"{fast}.tau_f"] + tau_out
    outputs = [label for base, n in (("theta", 2), ("dtheta", 2), ("theta_d", 2), ("eta", m),
                                     ("deta", m), ("tip", 2), ("s", 2), ("tau_s", 2),
                                     ("tau_f", 2), ("tau", 2))
               for label in signal_labels(base, n)]
    if "disturbance" in blocks:
        connections += [["disturbance.theta", "arm.theta"],
                        ["disturbance.dtheta", "arm.dtheta"], ["arm.d", "disturbance.d"]]
        outlist.append("disturbance.d")
        outputs += signal_labels("d", 2)
    unused = [] if "disturbance" in blocks else ["arm.d[0]", "arm.d[1]"]
    system = ct.interconnect(list(blocks.values()), connections=connections, inplist=[],
                             outlist=outlist, outputs=outputs, states=_state_labels(blocks),
                             ignore_inputs=unused, name=name)
    return (OrderedInterconnect.from_interconnect(system, ["arm", ROLL_OFF_BLOCK]) if ordered
            else system)


def _controller_connections(blocks):
    """The wiring of the slow and fast laws to the plant and the reference, by name: the
    fast law's modal inputs through `SENSOR_BLOCK` and its torque through
    `ROLL_OFF_BLOCK` when the loop has them."""
    slow, fast = SLOW_BLOCK, FAST_BLOCK
    sensed = SENSOR_BLOCK in blocks
    connections = [[f"{slow}.{s}", f"arm.{s}"] for s in ("theta", "dtheta")]
    connections += [[f"{slow}.{s}", f"reference.{s}"]
                    for s in ("theta_d", "dtheta_d", "ddtheta_d")]
    connections += [[f"{fast}.{s}", f"arm.{s}"] for s in ("theta", "dtheta")]
    if sensed:
        connections += [[f"{SENSOR_BLOCK}.{s}", f"arm.{s}"] for s in ("eta", "deta")]
        connections += [[f"{fast}.{s}", f"{SENSOR_BLOCK}.{s}_c"] for s in ("eta", "deta")]
    else:
        connections += [[f"{fast}.{s}", f"arm.{s}"] for s in ("eta", "deta")]
    connections.append([f"{fast}.tau_s", f"{slow}.tau_s"])
    if ROLL_OFF_BLOCK in blocks:
        connections.append([f"{ROLL_OFF_BLOCK}.tau_f_cmd", f"{fast}.tau_f"])
    return connections


class FusedClosedLoop:
    """The same closed loop as `closed_loop`, evaluated as one right-hand side.

    It calls the very blocks that `closed_loop` wires, once each in signal-flow order
    (plant outputs, reference, slow law, fast law, disturbance, plant dynamics), instead
    of python-control's repeated passes. It gives `simulate` its Jacobian and the
    benchmark its reference speed; a test checks it equals the interconnection.

    Parameters
    ----------
    Same as `closed_loop`.
    """

    def __init__(self, arm, gains, *, controller="composite", disturbance=True,
                 saturate=False, trajectory=paper_reference, phi=1.0, plant=None,
                 sensor_points=None, roll_off=None):
        self.blocks = _blocks(arm, gains, controller, disturbance, saturate, trajectory, phi,
                              plant, sensor_points, roll_off)
        self.n = self.blocks["arm"].nstates // 2
        self._roll_off = self.blocks.get(ROLL_OFF_BLOCK)
        self._saturate = "saturation" in self.blocks
        self._sensor = self.blocks.get(SENSOR_BLOCK)
        self._empty = np.zeros(0)

    def _pass(self, t, x):
        """Every block's output once, in signal-flow order; returns the plant input too."""
        b = self.blocks
        n = self.n
        y = b["arm"].outfcn(t, x[:2 * n], self._empty, None)
        joint = np.concatenate([y[0:2], y[n:n + 2]])
        ref = b["reference"].outfcn(t, self._empty, self._empty, None)
        slow = b[SLOW_BLOCK].outfcn(t, self._empty, np.concatenate([joint, ref]), None)
        modal = np.concatenate([y[2:n], y[n + 2:2 * n]])
        if self._sensor is not None:
            modal = self._sensor.outfcn(t, self._empty, modal, None)
        fast_in = np.concatenate([joint, modal, slow[:2]])
        tau_f = b[FAST_BLOCK].outfcn(t, self._empty, fast_in, None)
        if self._roll_off is not None:
            self._tau_f_cmd = tau_f
            tau_f = x[2 * n:]
        tau = slow[:2] + tau_f
        if self._saturate:
            tau = b["saturation"].outfcn(t, self._empty, tau, None)
        d = (b["disturbance"].outfcn(t, self._empty, joint, None) if "disturbance" in b
             else None)
        return y, ref, slow, tau_f, tau, d

    def __call__(self, t, x):
        y, ref, slow, tau_f, tau, d = self._pass(t, x)
        u = np.concatenate([tau, np.zeros(2) if d is None else d])
        n2 = 2 * self.n
        dx = self.blocks["arm"].updfcn(t, x[:n2], u, None)
        if self._roll_off is None:
            return dx
        return np.concatenate([dx, self._roll_off.updfcn(t, x[n2:], self._tau_f_cmd, None)])

    def signals(self, t, x):
        """The outputs of `closed_loop` at (t, x), in the same order, from one pass.

        Examples
        --------
        >>> from tlfmctl import TLFM
        >>> arm = TLFM()
        >>> fused = FusedClosedLoop(arm, design_gains(arm))
        >>> fused.signals(0.0, np.zeros(12)).shape
        (26,)
        """
        y, ref, slow, tau_f, tau, d = self._pass(t, x)
        n = self.n
        parts = [y[0:2], y[n:n + 2], ref[:2], y[2:n], y[n + 2:2 * n], y[2 * n:], slow[2:],
                 slow[:2], tau_f, tau]
        return np.concatenate(parts if d is None else parts + [d])

    def jacobian(self, t, x):
        """d(x')/dx by central differences (step sqrt(machine eps) x scale).

        Examples
        --------
        >>> from tlfmctl import TLFM
        >>> arm = TLFM()
        >>> fused = FusedClosedLoop(arm, design_gains(arm))
        >>> fused.jacobian(0.0, np.zeros(12)).shape
        (12, 12)
        """
        x = np.asarray(x, dtype=float)
        step = 6e-6 * np.maximum(np.abs(x), 1e-3)
        jac = np.empty((x.size, x.size))
        for i in range(x.size):
            e = np.zeros_like(x)
            e[i] = step[i]
            jac[:, i] = (self(t, x + e) - self(t, x - e)) / (2 * step[i])
        return jac


class SimulationDiverged(RuntimeError):
    """A closed-loop run left the model's range or the integrator failed.

    Attributes
    ----------
    time : float
        When (s).
    signal : str
        Which signal went out of range (or "integrator").
    """

    def __init__(self, message, time, signal):
        super().__init__(message)
        self.time = time
        self.signal = signal


class _DivergenceWatch:
    """Terminal event of solve_ivp: zero when the first signal leaves its range.

    Ranges (`DIVERGENCE_LIMITS`): joint angles within 2 pi rad, joint rates within
    100 rad/s, tip deflections within `tlfmctl.model.SMALL_DEFLECTION_RANGE` of the
    link length (beyond which the small-deflection model means nothing). Records the
    earliest time and signal seen out of range.
    """

    terminal = True
    direction = -1

    def __init__(self, arm):
        n = arm.n_dof
        m1, m2 = arm.modes
        self._tip = np.zeros((2, 2 * n))
        self._tip[0, 2:2 + m1.n_modes] = m1.tip_value
        self._tip[1, 2 + m1.n_modes:n] = m2.tip_value
        self._index = np.r_[0:2, n:n + 2]
        self._limits = np.concatenate([[DIVERGENCE_LIMITS["theta"]] * 2,
                                       [DIVERGENCE_LIMITS["dtheta"]] * 2,
                                       SMALL_DEFLECTION_RANGE
                                       * np.asarray(arm.params.link_length)])
        self.names = ["theta[0]", "theta[1]", "dtheta[0]", "dtheta[1]", "tip[0]", "tip[1]"]
        self.time = None
        self.signal = None
        self.last_time = 0.0

    def __call__(self, t, x):
        self.last_time = t
        values = np.concatenate([x[self._index], self._tip @ x[:self._tip.shape[1]]])
        ratio = np.abs(values) / self._limits
        if not np.all(np.isfinite(ratio)):
            ratio = np.where(np.isfinite(ratio), ratio, np.inf)
        worst = int(np.argmax(ratio))
        margin = 1.0 - ratio[worst]
        if margin <= 0 and (self.time is None or t < self.time):
            self.time, self.signal = float(t), self.names[worst]
        return margin if np.isfinite(margin) else -1.0


DIVERGENCE_LIMITS = {"theta": 2 * np.pi, "dtheta": 100.0}
"""Where `simulate` calls a run diverged: the largest abs(theta_i) (rad) and abs(theta_i')
(rad/s); the tip deflections are held to `tlfmctl.model.SMALL_DEFLECTION_RANGE` x the link
length."""

_IMPLICIT = ("Radau", "BDF", "LSODA")
_METHODS = _IMPLICIT + ("RK45", "RK23", "DOP853")


def _deprecated_keyword(old, new, value):
    warnings.warn(f"simulate({old}=...) is deprecated: use {new}= (python-control uses "
                  f"'{old}' for {'update-function parameters' if old == 'params' else 'the timebase'})",
                  DeprecationWarning, stacklevel=3)
    return value


def simulate(controller="composite", T=10.0, arm=None, *, n_modes=None, output_dt=1e-3,
             gains=None, theta0=None, disturbance=True, saturate=False,
             trajectory=paper_reference, phi=1.0, method="Radau", rtol=2e-4, atol=None,
             ordered=True, plant=None, sensor_points=None, roll_off=None, params=None,
             dt=None):
    """Simulate a closed loop on the full nonlinear arm with `control.input_output_response`.

    The default is the paper's scenario: the composite LMI-SMC + LMI-SFC controller on the
    default arm, theta1(0) = 0.05 rad and everything else zero, the reference of eqs.
    (42)-(43), the disturbance of docs/model.md ("Controllers and the closed loop"), 10 s
    with outputs every 1 ms.

    The controller knows `arm` (with `n_modes`): its gains are designed on it and its
    model terms computed from it. The plant it runs on is `plant`, by default the same
    arm; a different one (another payload, stiffness, damping, more modes) is a model the
    controller does not know, and the controller is fed the plant's joint states and the
    plant's deflections in the design model's modes (see `closed_loop`).

    Parameters
    ----------
    controller : str
        A name of `CONTROLLERS`.
    T : float
        Duration (s).
    arm : TLFM, TLFMParams or None
        The controller's design model (a `TLFMParams` is built with `n_modes`); default
        the rig.
    n_modes : int or tuple, optional
        Modes per link of the design model when `arm` is not a `TLFM` (default 2).
    output_dt : float
        Interval of the returned time points (s); the integrator picks its own steps.
    gains : Gains, optional
        Default `design_gains(arm, controller)`.
    theta0 : array_like, shape (2,), optional
        Initial joint angles (rad); default (0.05, 0).
    disturbance, saturate, trajectory, phi
        See `closed_loop`.
    method : str
        solve_ivp method; an implicit one ("Radau", "BDF") for this stiff loop.
    rtol : float
        Relative tolerance, in [1e-10, 0.1).
    atol : float or array, optional
        Default: 1e-7 on the joint angles (rad) and rates (rad/s), 1e-9 on the modal
        coordinates (m) and rates (m/s). With rtol = 2e-4 the default run stays within
        1.1e-8 rad and 7.4e-9 m of Radau at rtol = 1e-9, atol = 1e-12 (measured; the
        tests hold it to 1e-6 rad and 1e-7 m against rtol = 1e-8, atol = 1e-11).
    ordered : bool
        Use `tlfmctl.interconnect.OrderedInterconnect` (same signals, fewer evaluations).
    plant : TLFM, optional
        The arm integrated, with its own parameters and mode count (at least the design
        model's per link); default the design model.
    sensor_points, roll_off : optional
        See `closed_loop`.
    params, dt
        Deprecated names of `arm` and `output_dt` (0.1; removed in 0.3).

    Returns
    -------
    control.TimeResponseData
        Outputs ``theta[i], dtheta[i], theta_d[i], eta[j], deta[j], tip[i], s[i],
        tau_s[i], tau_f[i], tau[i]`` (and ``d[i]``), states the plant's q, q' (``eta``,
        ``deta``, ``tip`` are the plant's, all its modes); ``sysname`` is the controller's
        name, ``n_modes`` the plant's modes per link and ``design_modes`` the design
        model's.

    Raises
    ------
    SimulationDiverged
        When a signal leaves its plausible range, a block produces NaN or infinity, or
        the integrator fails, with the time and the signal.
    ValueError
        For a bad argument, naming it and the value.

    Examples
    --------
    >>> r = simulate(T=0.05)
    >>> r.outputs.shape[1], r.output_labels[:2], r.sysname
    (51, ['theta[0]', 'theta[1]'], 'composite')
    """
    if params is not None:
        if arm is not None:
            raise ValueError("pass arm= only (params= is its deprecated name)")
        arm = _deprecated_keyword("params", "arm", params)
    if dt is not None:
        output_dt = _deprecated_keyword("dt", "output_dt", dt)
    spec = controller_spec(controller)
    T = check_real("T", T)
    if T <= 0:
        raise ValueError(f"T must be positive, got {T!r}")
    output_dt = check_real("output_dt", output_dt)
    if output_dt <= 0 or output_dt > T:
        raise ValueError(f"output_dt must be positive and at most T = {T:g}, got {output_dt!r}")
    rtol = check_real("rtol", rtol)
    if not 1e-10 <= rtol < 0.1:
        raise ValueError(f"rtol must be in [1e-10, 0.1), got {rtol!r} (a smaller one "
                         "makes the implicit solver crawl)")
    if method not in _METHODS:
        raise ValueError(f"method must be one of {list(_METHODS)}, got {method!r}")
    design = design_arm(arm, n_modes)
    plant = plant_arm(design, plant)
    gains = design_gains(design, spec.name) if gains is None else gains
    options = dict(controller=spec.name, disturbance=disturbance, saturate=saturate,
                   trajectory=trajectory, phi=phi, plant=plant, sensor_points=sensor_points,
                   roll_off=roll_off)
    system = closed_loop(design, gains, ordered=ordered, name=spec.name, **options)
    fused = FusedClosedLoop(design, gains, **options)
    extra = system.nstates - 2 * plant.n_dof   # the roll-off's torques (N m), from 0
    x0 = np.zeros(system.nstates)
    x0[:2] = ((PAPER_INITIAL_ANGLE, 0.0) if theta0 is None
              else check_array("theta0", theta0, (2,)))
    if atol is None:
        atol = np.concatenate([np.full(2 * plant.n_dof, 1e-9), np.full(extra, 1e-6)])
        atol[[0, 1, plant.n_dof, plant.n_dof + 1]] = 1e-7
    else:
        atol = check_array("atol", atol)
        if atol.shape not in ((), (system.nstates,)) or np.any(atol <= 0):
            raise ValueError(f"atol must be positive, a number or {system.nstates} of them, "
                             f"got {atol!r}")
    watch = _DivergenceWatch(plant)
    steps = int(round(T / output_dt))
    timepts = np.linspace(0.0, steps * output_dt, steps + 1)
    kwargs = dict(method=method, rtol=rtol, atol=atol, events=watch)
    if method in _IMPLICIT:
        kwargs["jac"] = fused.jacobian
    try:
        # The loop has no external input: a two-point input grid spares python-control's
        # input interpolation a search over the 10,001 output times on every call.
        # BLAS is held to one thread: the run's matrices are far too small to gain from
        # threads, and a thread count changes round-off, which the adaptive step control
        # turns into differences of ~1e-5 between otherwise identical runs (say, on a
        # process pool and on a Dask worker, which sets its own thread count).
        with threadpool_limits(limits=1, user_api="blas"), np.errstate(all="ignore"):
            response = ct.input_output_response(system, [0.0, timepts[-1]], 0, x0,
                                                evaluation_times=timepts,
                                                solve_ivp_kwargs=kwargs)
    except NonFiniteSignal as error:
        raise SimulationDiverged(f"simulation of {spec.name!r} diverged: {error}",
                                 error.time, error.block) from error
    except RuntimeError as error:
        raise SimulationDiverged(
            f"the integrator failed near t = {watch.last_time:.4f} s: {error}",
            watch.last_time, "integrator") from error
    if response.time[-1] < timepts[-1] - 0.5 * output_dt:
        t = watch.time if watch.time is not None else watch.last_time
        raise SimulationDiverged(
            f"simulation of {spec.name!r} diverged at t = {t:.4f} s: {watch.signal} left "
            f"its range (|theta| < 2 pi rad, |dtheta| < 100 rad/s, |tip| < "
            f"{SMALL_DEFLECTION_RANGE:g} l)", t, watch.signal)
    response.n_modes = plant.n_modes
    response.design_modes = design.n_modes
    return response


def linearize_loop(arm, gains, theta=(np.pi / 4, np.pi / 6), *, controller="composite",
                   disturbance=False, plant=None, **options):
    """Linearise the full interconnected closed loop at rest at a configuration.

    Uses python-control's `linearize` on `closed_loop` with a reference held at `theta`
    (`ConstantReference`), at the state with those joint angles, no deflection and no
    motion: an equilibrium of the loop, whatever the configuration. The disturbance is
    left out by default: the paper's d depends on the state (d_i ~ 0.1 pi sin(pi theta_i)
    theta_i' at rest), so including it changes the linearised loop.

    Parameters
    ----------
    arm : TLFM
        The controller's design model.
    gains : Gains
    theta : array_like, shape (2,)
        Joint angles (rad); default the paper's final configuration.
    controller : str
    disturbance : bool
    plant : TLFM, optional
        The arm linearised under the controller (see `closed_loop`); default `arm`.
    **options
        Passed to `closed_loop` (not ``trajectory``).

    Returns
    -------
    control.StateSpace
        States the plant's q, q'; outputs those of `closed_loop`.

    Examples
    --------
    >>> from tlfmctl import TLFM
    >>> arm = TLFM()
    >>> lin = linearize_loop(arm, design_gains(arm))
    >>> bool(np.all(lin.poles().real < 0))
    True
    """
    theta = check_array("theta", theta, (2,))
    plant = plant_arm(arm, plant)
    system = closed_loop(arm, gains, controller=controller, disturbance=disturbance,
                         trajectory=ConstantReference(theta), plant=plant, **options)
    x0 = np.zeros(system.nstates)
    x0[:2] = theta
    return system.linearize(x0, [], t=0.0)


def linearize(arm, gains, theta=(np.pi / 4, np.pi / 6), **options):
    """Deprecated alias of `linearize_loop` (0.1 name, which shadowed
    `control.linearize` with another signature; removed in 0.3).

    Examples
    --------
    >>> import warnings
    >>> from tlfmctl import TLFM
    >>> arm = TLFM()
    >>> with warnings.catch_warnings(record=True):
    ...     lin = linearize(arm, design_gains(arm, "rigid_only"), controller="rigid_only")
    >>> lin.nstates
    12
    """
    warnings.warn("tlfmctl.closedloop.linearize is deprecated: use linearize_loop",
                  DeprecationWarning, stacklevel=2)
    return linearize_loop(arm, gains, theta, **options)


def loop_at_plant_input(arm, gains, theta=(np.pi / 4, np.pi / 6), *, controller="composite",
                        phi=1.0, plant=None, sensor_points=None, roll_off=None):
    """The composite loop broken at the plant input and linearised at rest at theta.

    The connection tau <- tau_s + tau_f is cut: the plant takes an external torque
    ``tau_in[i]`` and the controllers' sum is an output. Linearised with python-control's
    `linearize` at joint angles theta, no deflection, the reference held there
    (`ConstantReference`), the transfer from tau_in to the controllers' torque is -L(s):
    L in the negative-feedback convention of `tlfmctl.analysis.loop_margins`. Without
    the disturbance, as in `linearize_loop`. With `plant`, the controller designed on
    `arm` is broken at the input of that plant (see `closed_loop`, also for
    `sensor_points` and `roll_off`).

    Returns
    -------
    control.StateSpace
        L(s), inputs ``tau_in[i]``, outputs ``tau_c[i]``.

    Examples
    --------
    >>> from tlfmctl import TLFM
    >>> arm = TLFM()
    >>> L = loop_at_plant_input(arm, design_gains(arm))
    >>> L.input_labels, L.nstates
    (['tau_in[0]', 'tau_in[1]'], 12)
    """
    theta = check_array("theta", theta, (2,))
    plant = plant_arm(arm, plant)
    blocks = _blocks(arm, gains, controller, False, False, ConstantReference(theta), phi,
                     plant, sensor_points, roll_off)
    fast = ROLL_OFF_BLOCK if ROLL_OFF_BLOCK in blocks else FAST_BLOCK
    connections = _controller_connections(blocks)
    system = ct.interconnect(list(blocks.values()), connections=connections,
                             inplist=["arm.tau"], inputs=signal_labels("tau_in", 2),
                             outlist=[[f"{SLOW_BLOCK}.tau_s[{i}]", f"{fast}.tau_f[{i}]"]
                                      for i in range(2)],
                             outputs=signal_labels("tau_c", 2),
                             ignore_inputs=["arm.d[0]", "arm.d[1]"],
                             ignore_outputs=["arm.tip[0]", "arm.tip[1]", f"{SLOW_BLOCK}.s[0]",
                                             f"{SLOW_BLOCK}.s[1]"],
                             states=_state_labels(blocks), name="open_loop")
    x0 = np.zeros(system.nstates)
    x0[:2] = theta
    lin = system.linearize(x0, np.zeros(2), t=0.0)
    return ct.ss(lin.A, lin.B, -lin.C, -lin.D, inputs=signal_labels("tau_in", 2),
                 outputs=signal_labels("tau_c", 2), states=_state_labels(blocks), name="L")
