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

import dataclasses
import itertools
import math
import threading
import warnings

import control as ct
import numpy as np
from threadpoolctl import threadpool_limits

from .controllers import (ConstantReference, disturbance_system, fast_controller_system,
                          modal_map, modal_sensor_system, paper_reference, plant_system,
                          reference_system, roll_off_system, saturation_system,
                          signal_labels)
from .estimation import Estimator, design_estimator
from .sensors import Sensors, gauge_matrix
from .interconnect import NonFiniteSignal, OrderedInterconnect
from .model import SMALL_DEFLECTION_RANGE, TLFM
from .params import TLFMParams, check_array, check_bool, check_real
from . import registry
from .lmi import LMISolverError
from .registry import (CONTROLLERS, FAST_DAMPING, FAST_DECAY, PAPER_ALPHA, PAPER_RHO,
                       Gains, controller_spec, fast_design_grid)
from .stepping import (ROSENBROCK_GAMMA, ROSENBROCK_STEP, SUBSTEP_PHASE, held_stepper,
                       run_times, sample_grid, sample_substeps)
from .workers import one_blas_thread

# CONTROLLERS, PAPER_ALPHA, PAPER_RHO, FAST_DECAY and FAST_DAMPING are importable from
# here as in 0.1; they live in (and are documented with) tlfmctl.registry.
__all__ = ["PAPER_INITIAL_ANGLE", "SLOW_BLOCK", "FAST_BLOCK", "SENSOR_BLOCK", "ROLL_OFF_BLOCK",
           "DIVERGENCE_LIMITS", "Gains", "design_gains", "design_arm", "plant_arm",
           "closed_loop", "FusedClosedLoop", "RATE_FILTER", "digital_controller",
           "SUBSTEP_PHASE",
           "SimulationDiverged", "simulate", "linearize_loop", "loop_at_plant_input",
           "linearize_sampled_loop", "sampled_loop_at_plant_input", "SAMPLED_DESIGN_SCALES",
           "SAMPLED_DESIGN_RATES", "SampledDesign", "sampled_fast_gain", "ROSENBROCK_GAMMA",
           "ROSENBROCK_STEP",
           "sample_substeps", "held_stepper", "linearize"]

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


REACHING_SCAN = 18
"""The digital reaching rate q is chosen on the grid q_j = `registry.REACHING_RATE`
2^(-j/3), j = 0 .. REACHING_SCAN - 1 (50 down to 0.8 1/s): the largest q_j whose sampled
loop is stable at twice the rate as well (q_(j-3) = 2 q_j), a 6 dB margin on q."""


def _mirrored_grid(arm):
    """`registry.fast_design_grid` and its mirror image theta2 -> -theta2 (rad)."""
    grid = fast_design_grid(arm)
    return np.unique(np.concatenate([grid, -grid]))


def _digital_reaching(arm, gains, controller, delays=(False,)):
    """The reaching rate of `REACHING_SCAN`, from `linearize_sampled_loop` at every
    elbow angle of the design grid and its mirror; (q, eps, eps / q) into `gains`, the
    scan (q, largest abs(z)) into ``gains.results["reaching"]``."""
    grid = _mirrored_grid(arm)
    top, eps, _ = gains.reaching
    scan = []
    for j in range(REACHING_SCAN):
        q = top * 2.0 ** (-j / 3)
        trial = dataclasses.replace(gains, reaching=(q, eps, eps / q))
        radius = max(float(np.abs(linearize_sampled_loop(
            arm, trial, (np.pi / 4, t), controller=controller, delay=late,
            sample_time=gains.sample_time).poles()).max()) for t in grid for late in delays)
        scan.append((q, radius))
        if j >= 3 and radius < 1 and scan[j - 3][1] < 1:
            gains.reaching = trial.reaching
            gains.results["reaching"] = scan
            return gains
    raise LMISolverError(
        f"no digital reaching rate from {top:g} down to {scan[-1][0]:.3g} 1/s keeps the "
        f"sampled {controller!r} loop stable at twice the rate, at T = "
        f"{gains.sample_time:g} s (largest |z| per rate: "
        + ", ".join(f"{q:.3g}: {r:.4g}" for q, r in scan) + "); try a shorter sample time")


DESIGN_MEMO_SIZE = 32
"""How many designs `design_gains` remembers (most recently used kept)."""

_DESIGN_MEMO = {}
_DESIGN_MEMO_LOCK = threading.Lock()


def _memo_key(arm, controller, options):
    """The memo key of a design, or None when an argument cannot be hashed (it is then
    designed afresh). The controller's spec is part of it: a controller registered again
    under the same name is a new design."""
    if not isinstance(arm, TLFM):
        return None
    try:
        key = (arm.params, arm.n_modes, controller_spec(controller),
               tuple(sorted(options.items())))
        hash(key)
    except (TypeError, ValueError):
        return None
    return key


def _gains_copy(gains):
    """A copy the caller may change without changing the remembered design."""
    def copy(a):
        return None if a is None else np.array(a, dtype=float)
    return dataclasses.replace(gains, lam=copy(gains.lam), k=copy(gains.k), kp=copy(gains.kp),
                               kd=copy(gains.kd), results=dict(gains.results))


def design_gains(arm, controller="composite", **options):
    """A controller's gains by name: `tlfmctl.registry.lmi_gains`, and for a fast gain
    designed on fewer modes than the arm has (`registry.FAST_DESIGN_MODES`) a proof that
    the whole loop holds: the closed loop linearised at rest (`linearize_loop`) at every
    elbow angle of `registry.fast_design_grid` (and its mirror image, theta2 -> -theta2)
    must have every pole in the open left half-plane, or `tlfmctl.lmi.LMISolverError`
    says where it does not.

    With ``sample_time`` T (a digital design), the sliding-mode law's reaching rate is
    then chosen from the sampled loop: the largest q of `REACHING_SCAN` for which
    `linearize_sampled_loop` is stable at every grid angle and its mirror at q and at
    2 q, with the digital controller's `RATE_FILTER` on the joint rates (docs/model.md,
    "Digital control"). For a controller whose spec asks for it
    (``ControllerSpec.sampled_design``: the composite), q is chosen for the slow law
    alone (tau_f = 0, as digital rigid-only) and the fast gain is then refined on the
    whole sampled loop from the LMI gain (`sampled_fast_gain`; the LMI gain stays in
    ``gains.results["k"]``, the refinement in ``gains.results["k_sampled"]``).

    ``delay=True`` designs for up to one sample of computation delay: the reaching rate
    and the composite's refined fast gain are chosen on the sampled loop both without
    and with one sample of delay (``simulate(..., delay=True)``), so both are stable at
    every grid angle (``gains.results["delay"]`` is True). At T = 2 ms it takes
    q = 1.56 1/s (6.25 without it): a slower slow law, the price of the delay. It is an
    option, not yet the default (issue 22): its balanced disk margins at the joints'
    torques are 0.40 / 0.46 without delay and 0.22 / 0.18 with it, short of 0.5.

    A design is remembered: the last `DESIGN_MEMO_SIZE` by the arm's parameters and
    mode count, the controller's spec and the options; a repeated design returns a copy
    of the first one (a digital design takes about 12 s). ``design_gains.cache_clear()``
    forgets them.

    Parameters
    ----------
    arm : TLFM
    controller : str
    **options
        ``alpha``, ``rho``, ``solver``, ``sample_time`` of
        `tlfmctl.registry.lmi_gains`, and ``delay`` (bool, with ``sample_time``).

    Returns
    -------
    Gains

    Examples
    --------
    >>> g = design_gains(TLFM(n_modes=3))
    >>> g.design_modes, g.k.shape
    ((2, 2), (2, 12))
    """
    key = _memo_key(arm, controller, options)
    if key is not None:
        with _DESIGN_MEMO_LOCK:
            gains = _DESIGN_MEMO.pop(key, None)
            if gains is not None:
                _DESIGN_MEMO[key] = gains          # now the most recently used
                return _gains_copy(gains)
    gains = _design_gains(arm, controller, **options)
    if key is not None:
        with _DESIGN_MEMO_LOCK:
            _DESIGN_MEMO[key] = _gains_copy(gains)
            while len(_DESIGN_MEMO) > DESIGN_MEMO_SIZE:
                _DESIGN_MEMO.pop(next(iter(_DESIGN_MEMO)))
    return gains


design_gains.cache_clear = _DESIGN_MEMO.clear


@one_blas_thread
def _design_gains(arm, controller="composite", **options):
    """The design behind `design_gains`, made afresh."""
    delay = check_bool("delay", options.pop("delay", False))
    if delay and options.get("sample_time") is None:
        raise ValueError("delay=True designs for one sample of computation delay and "
                         "needs sample_time=: a continuous design has no samples")
    delays = (False, True) if delay else (False,)
    gains = registry.lmi_gains(arm, controller, **options)
    if gains.reaching is not None and controller_spec(gains.controller).sampled_design:
        start = gains.k
        gains.k = np.zeros_like(start)
        gains = _digital_reaching(arm, gains, gains.controller, delays)
        gains.k = start
        design = sampled_fast_gain(arm, gains, delays=delays)
        gains.k, gains.results["k_sampled"] = design.gain, design
    elif gains.reaching is not None:
        gains = _digital_reaching(arm, gains, gains.controller, delays)
    if delay:
        gains.results["delay"] = True
    if gains.design_modes is None or gains.sample_time is not None:
        return gains
    for theta2 in _mirrored_grid(arm):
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


def same_model(arm, plant):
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
    if sensor_points is not None or not same_model(arm, plant):
        blocks[SENSOR_BLOCK] = modal_sensor_system(arm, plant, sensor_points, SENSOR_BLOCK)
    if spec.fast_block is None:
        blocks[FAST_BLOCK] = fast_controller_system(arm, np.zeros((2, 2 * (arm.n_dof - 2))),
                                                    name=FAST_BLOCK)
    else:
        blocks[FAST_BLOCK] = spec.fast_block(arm, gains, FAST_BLOCK)
    block = _disturbance_block(disturbance)
    if block is not None:
        blocks["disturbance"] = block
    if saturate:
        blocks["saturation"] = saturation_system(plant.params.torque_limit)
    if roll_off is not None:
        blocks[ROLL_OFF_BLOCK] = roll_off_system(roll_off, ROLL_OFF_BLOCK)
    return blocks


def _disturbance_block(disturbance):
    """The disturbance block of a loop: the paper's (True), none (False) or the
    caller's NonlinearIOSystem, named "disturbance"."""
    if disturbance is True:
        return disturbance_system()
    if disturbance is False:
        return None
    if not isinstance(disturbance, ct.NonlinearIOSystem):
        raise ValueError("disturbance must be True, False or a NonlinearIOSystem, got "
                         f"{disturbance!r}")
    return disturbance.copy(name="disturbance")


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
        self._tip = np.hstack([arm.tip_matrix, np.zeros((2, n))])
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


def _out_of_range(what, t, signal):
    """The `SimulationDiverged` of a run whose `signal` left its range at `t`."""
    return SimulationDiverged(
        f"{what} diverged at t = {t:.4f} s: {signal} left its range (|theta| < 2 pi rad, "
        f"|dtheta| < 100 rad/s, |tip| < {SMALL_DEFLECTION_RANGE:g} l)", t, signal)


DIVERGENCE_LIMITS = {"theta": 2 * np.pi, "dtheta": 100.0}
"""Where `simulate` calls a run diverged: the largest abs(theta_i) (rad) and abs(theta_i')
(rad/s); the tip deflections are held to `tlfmctl.model.SMALL_DEFLECTION_RANGE` x the link
length."""

_IMPLICIT = ("Radau", "BDF", "LSODA")
_METHODS = _IMPLICIT + ("RK45", "RK23", "DOP853")


def initial_angles(theta0):
    """theta(0) of a run (rad): `theta0`, or the paper's (0.05, 0)."""
    return (PAPER_INITIAL_ANGLE, 0.0) if theta0 is None else check_array("theta0", theta0, (2,))


def _deprecated_keyword(old, new, value):
    warnings.warn(f"simulate({old}=...) is deprecated: use {new}= (python-control uses "
                  f"'{old}' for {'update-function parameters' if old == 'params' else 'the timebase'})",
                  DeprecationWarning, stacklevel=3)
    return value


def simulate(controller="composite", T=10.0, arm=None, *, n_modes=None, output_dt=1e-3,
             gains=None, theta0=None, disturbance=True, saturate=False,
             trajectory=paper_reference, phi=1.0, method="Radau", rtol=2e-4, atol=None,
             ordered=True, plant=None, sensor_points=None, roll_off=None, sample_time=None,
             delay=False, sensors=None, params=None, dt=None):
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
    controller : str or control.NonlinearIOSystem
        A name of `CONTROLLERS`, or (with `sample_time`) a discrete-time controller of
        one's own (say `tlfmctl.rig.quanser_lqr`), fed by its input names (``theta[i]``,
        ``dtheta[i]``, ``eta[j]``, ``deta[j]``, ``defl[i]``, ``theta_d[i]`` or
        ``theta_ref[i]``, ``dtheta_d[i]``, ``ddtheta_d[i]``) and read by ``tau[i]`` or,
        through the drives, ``current_cmd[i]``.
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
    disturbance, trajectory, phi
        See `closed_loop`.
    saturate : bool or "current"
        Clip the torques to the plant's `torque_limit` (True), or (with `sample_time`)
        run them through its drives ("current"): the controller's torque becomes the
        current of its model's drives, clipped to the plant's current limits, then the
        plant's torque (`TLFMParams.torque_per_amp`).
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
    sample_time : float, optional
        Run the controller digitally at this sample time T (s): `digital_controller`
        evaluated at t = k T from the plant's signals (and the reference) at that
        instant, its torque held until the next sample (zero-order hold), the plant
        integrated in between (RK4, `SUBSTEP_PHASE`; `method`, `rtol`, `atol` and
        `ordered` do not apply). Default gains: the digital design for T
        (`design_gains(sample_time=T)`); pass the continuous design's to sample it as
        it is. T and `output_dt` must be whole multiples of one another,
        T a whole number of samples.
    delay : bool
        With `sample_time`: apply each sample's torque one sample late.
    sensors : tlfmctl.sensors.Sensors, optional
        With `sample_time`: the controller sees only what the rig measures, the encoder
        and gauge angles as these sensors read the plant (quantised, noisy, biased,
        seeded); a controller of `CONTROLLERS` becomes its output-feedback form on a
        Kalman filter designed on `arm` for these sensors' noise (for the rig's measured
        level when they have none: a filter designed for exact gauges would trust them
        exactly) (``digital_controller(feedback="output")``). The response adds the true gauge
        angles ``defl[i]`` (always, with `sample_time`), the readings ``theta_m[i]``,
        ``defl_m[i]`` and the controller's estimates.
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
        the integrator fails, with the time and the signal (with `sample_time`, checked
        at every sample).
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
    own = isinstance(controller, ct.InputOutputSystem)
    if own:
        if not ct.isdtime(controller, strict=True):
            raise ValueError(f"controller {controller.name!r} must be discrete-time (a dt), "
                             f"got dt = {controller.dt!r}")
        if sample_time is None:
            sample_time = controller.dt
        elif abs(check_real("sample_time", sample_time) - controller.dt) > 1e-12:
            raise ValueError(f"sample_time = {sample_time!r} is not the controller's "
                             f"dt = {controller.dt!r}")
        if delay:
            raise ValueError("delay=True is for controllers of CONTROLLERS")
        label = controller.name
    else:
        spec = controller_spec(controller)
        label = spec.name
    T, output_dt = run_times(T, output_dt)
    rtol = check_real("rtol", rtol)
    if not 1e-10 <= rtol < 0.1:
        raise ValueError(f"rtol must be in [1e-10, 0.1), got {rtol!r} (a smaller one "
                         "makes the implicit solver crawl)")
    if method not in _METHODS:
        raise ValueError(f"method must be one of {list(_METHODS)}, got {method!r}")
    design = design_arm(arm, n_modes)
    plant = plant_arm(design, plant)
    if sensors is not None and not isinstance(sensors, Sensors):
        raise ValueError(f"sensors must be a tlfmctl.sensors.Sensors, got {sensors!r}")
    if sample_time is not None:
        if roll_off is not None:
            raise ValueError("roll_off= filters the continuous fast law; with sample_time= "
                             "design the roll-off into the digital law instead")
        if saturate != "current":
            saturate = check_bool("saturate", saturate)
        ts = check_real("sample_time", sample_time)
        if ts <= 0:
            raise ValueError(f"sample_time must be positive (s), got {sample_time!r}")
        sample_grid(T, output_dt, ts)   # before a design that may take seconds
        if own:
            if gains is not None:
                raise ValueError("gains= designs a controller of CONTROLLERS; a controller "
                                 "system brings its own")
            ctrl = controller
        elif sensors is not None:
            noisy = min(sensors.gauge_noise) > 0
            ctrl = digital_controller(design, spec.name, sample_time, gains, phi=phi,
                                      feedback="output", sensors=sensors if noisy else None)
        else:
            ctrl = digital_controller(design, spec.name, sample_time, gains, phi=phi,
                                      delay=delay)
        x0 = np.zeros(2 * plant.n_dof)
        x0[:2] = initial_angles(theta0)
        response = _sampled_response(ctrl, design, plant, T=T, output_dt=output_dt, x0=x0,
                                     trajectory=trajectory, disturbance=disturbance,
                                     saturate=saturate, sensor_points=sensor_points,
                                     name=label, sensors=sensors)
        response.n_modes = plant.n_modes
        response.design_modes = design.n_modes
        return response
    if check_bool("delay", delay):
        raise ValueError("delay=True needs sample_time=: a continuous loop has no samples")
    if sensors is not None:
        raise ValueError("sensors= needs sample_time=: the rig's sensors are read at samples")
    gains = design_gains(design, spec.name) if gains is None else gains
    options = dict(controller=spec.name, disturbance=disturbance, saturate=saturate,
                   trajectory=trajectory, phi=phi, plant=plant, sensor_points=sensor_points,
                   roll_off=roll_off)
    system = closed_loop(design, gains, ordered=ordered, name=spec.name, **options)
    fused = FusedClosedLoop(design, gains, **options)
    extra = system.nstates - 2 * plant.n_dof   # the roll-off's torques (N m), from 0
    x0 = np.zeros(system.nstates)
    x0[:2] = initial_angles(theta0)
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
        raise _out_of_range(f"simulation of {spec.name!r}", t, watch.signal)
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


# -- digital control: the controller at a sample time, the arm in between ------------


def _digital_inputs(m):
    return (signal_labels("theta", 2) + signal_labels("dtheta", 2) + signal_labels("eta", m)
            + signal_labels("deta", m) + signal_labels("theta_d", 2)
            + signal_labels("dtheta_d", 2) + signal_labels("ddtheta_d", 2))


def _digital_outputs():
    return (signal_labels("tau", 2) + signal_labels("tau_s", 2) + signal_labels("tau_f", 2)
            + signal_labels("s", 2))


RATE_FILTER = 20.0
"""Corner (Hz) of the first-order low-pass on the joint rates of a digital design. Why a
filter: the elbow drive's torque acts on an instantaneous inertia of only 6.8e-5 kg m^2
(1 / (N^-1)_22 at rest: its reaction is taken up by link 1's tip rotation), so an
unfiltered rate gain above about 2 x 6.8e-5 / T = 0.07 N m s/rad on joint 2 makes the
sampled loop unstable at T = 2 ms. Why 20 Hz, not the 40 Hz of Quanser's lab controller:
with 40 Hz the largest stable reaching rate at 2 ms is about 5 1/s, which leaves joint 2
0.1 rad off the paper's reference after 2 s (docs/model.md, "Digital control")."""


def digital_controller(arm, controller="composite", sample_time=0.002, gains=None, *,
                       phi=1.0, delay=False, rate_filter=None, feedback="state",
                       estimator=None, sensors=None, name=None):
    """A controller of `CONTROLLERS` as a discrete-time `control.NonlinearIOSystem`.

    At each sample it computes tau = tau_s + tau_f from the joint angles and rates, the
    modal coordinates and rates (in `arm`'s modes) and the reference at that instant;
    `simulate(sample_time=...)` holds it until the next sample (zero-order hold). With the
    default gains it is the controller's digital design for the sample time
    (`design_gains(sample_time=)`: Gao's discrete reaching law for the
    sliding-mode law, fast gains designed on the zero-order-hold fast subsystem, joint
    rates through a `RATE_FILTER` low-pass); with the continuous design's gains
    (``design_gains(arm, controller)``) it is that design evaluated at the samples, eq.
    (34) and all, unfiltered.

    With ``feedback="output"`` it reads what the rig measures instead, the encoder and
    gauge angles, and runs the same law on the estimates of a Kalman filter designed on
    `arm` (`tlfmctl.estimation.design_estimator`): at each sample the filter corrects
    its prediction with the readings, the law acts on the corrected estimate, the
    filter's estimate of the joints' input-disturbance torque (what the model leaves out:
    Coulomb friction) is subtracted (tau = tau_s + tau_f - dist_hat, no steady offset
    from a constant disturbance), the torque is clipped to `arm`'s torque limits (what
    the controller knows its drives can give) and the filter predicts the next sample
    from it. The system's ``estimator`` attribute is the filter; start its states at
    ``estimator.initial_state(y0)`` (`simulate` does).

    Parameters
    ----------
    arm : TLFM
        The controller's design model.
    controller : str
        A name of `CONTROLLERS`.
    sample_time : float
        T (s), the system's ``dt``.
    gains : Gains, optional
        Default the digital design, `design_gains(arm, controller, sample_time=T)`.
    phi : float
        Boundary layer of eq. (34)'s tanh (continuous gains only).
    delay : bool
        Apply each sample's torque one sample late (a computation delay): states hold
        the previous sample's outputs (state feedback only).
    rate_filter : float or False, optional
        Corner (Hz) of a first-order low-pass on the joint rates the laws see
        (r(k) = a r(k-1) + (1 - a) theta'(k), a = exp(-2 pi f_c T)); default
        `RATE_FILTER` for a digital design, none (False) for continuous gains.
    feedback : {"state", "output"}
        What it reads: the arm's state, or its encoders and gauges.
    estimator : tlfmctl.estimation.Estimator, optional
        With ``feedback="output"``: default ``design_estimator(arm, sample_time,
        sensors=sensors)``.
    sensors : tlfmctl.sensors.Sensors, optional
        The noise the default estimator is designed for (default the rig's).
    name : str, optional
        Default "digital_<controller>" (state feedback), "output_<controller>" (output).

    Returns
    -------
    control.NonlinearIOSystem
        ``dt == sample_time``. State feedback: inputs ``theta[i], dtheta[i], eta[j],
        deta[j], theta_d[i], dtheta_d[i], ddtheta_d[i]``; outputs ``tau[i], tau_s[i],
        tau_f[i], s[i]``; states the filtered rates ``dtheta_f[i]`` (with a filter) and
        the previous sample's outputs ``last_<output>`` (with `delay`). Output feedback:
        inputs ``theta[i]`` (encoder angle), ``defl[i]`` (gauge angle) and the
        reference; outputs those four and the estimates ``theta_hat[i], eta_hat[j],
        dtheta_hat[i], deta_hat[j], bias_hat[i]`` (and ``dist_hat[i]``); states the
        estimator's prediction (the same names) and ``dtheta_f[i]``.

    Examples
    --------
    >>> from tlfmctl import TLFM
    >>> ctrl = digital_controller(TLFM(), "rigid_only")
    >>> ctrl.dt, ctrl.ninputs, ctrl.output_labels[:2], ctrl.state_labels
    (0.002, 18, ['tau[0]', 'tau[1]'], ['dtheta_f[0]', 'dtheta_f[1]'])
    >>> out = digital_controller(TLFM(), "rigid_only", feedback="output")
    >>> out.input_labels[:4], out.nstates
    (['theta[0]', 'theta[1]', 'defl[0]', 'defl[1]'], 18)
    """
    spec = controller_spec(controller)
    if not isinstance(arm, TLFM):
        raise ValueError(f"arm must be a TLFM, got {type(arm).__name__}")
    ts = check_real("sample_time", sample_time)
    if ts <= 0:
        raise ValueError(f"sample_time must be positive (s), got {sample_time!r}")
    delay = check_bool("delay", delay)
    if feedback not in ("state", "output"):
        raise ValueError(f"feedback must be 'state' or 'output', got {feedback!r}")
    if feedback == "output":
        if delay:
            raise ValueError("delay=True is for state feedback; an output-feedback "
                             "controller's estimator would need the delayed torque too")
        estimator = _checked_estimator(arm, ts, estimator, sensors)
    elif estimator is not None or sensors is not None:
        raise ValueError("estimator= and sensors= are for feedback='output'")
    if gains is None:
        gains = design_gains(arm, spec.name, sample_time=ts)
    if rate_filter is None:
        rate_filter = RATE_FILTER if gains.sample_time is not None else False
    if rate_filter is not False:
        rate_filter = check_real("rate_filter", rate_filter)
        if rate_filter <= 0:
            raise ValueError(f"rate_filter must be a positive corner (Hz) or False, got "
                             f"{rate_filter!r}")
    blocks = _blocks(arm, gains, spec.name, False, False, paper_reference, phi)
    slow, fast = blocks[SLOW_BLOCK].outfcn, blocks[FAST_BLOCK].outfcn
    m = arm.n_dof - 2
    slow_index = np.r_[0:4, 4 + 2 * m:10 + 2 * m]
    empty = np.zeros(0)
    filtered = rate_filter is not False
    a = math.exp(-2 * math.pi * rate_filter * ts) if filtered else 0.0
    nf = 2 if filtered else 0
    outputs = _digital_outputs()

    def rates(x, u):
        return a * x[:2] + (1 - a) * u[2:4] if filtered else u[2:4]

    def law(x, u):
        u = u.copy()
        u[2:4] = rates(x, u)
        out = slow(0.0, empty, u[slow_index], None)
        tau_f = fast(0.0, empty, np.concatenate([u[:4 + 2 * m], out[:2]]), None)
        return np.concatenate([out[:2] + tau_f, out[:2], tau_f, out[2:]])

    if feedback == "output":
        name = f"output_{spec.name}" if name is None else name
        return _output_feedback(arm, law, rates, nf, estimator, name)

    def update(t, x, u, params):
        parts = [rates(x, u)] if filtered else []
        if delay:
            parts.append(law(x, u))
        return np.concatenate(parts)

    def output(t, x, u, params):
        return x[nf:] if delay else law(x, u)

    states = (signal_labels("dtheta_f", 2) if filtered else []) + (
        [f"last_{o}" for o in outputs] if delay else [])
    name = f"digital_{spec.name}" if name is None else name
    if not states:
        return ct.nlsys(None, output, inputs=_digital_inputs(m), outputs=outputs, dt=ts,
                        name=name)
    return ct.nlsys(update, output, inputs=_digital_inputs(m), outputs=outputs,
                    states=states, dt=ts, name=name)


def _checked_estimator(arm, ts, estimator, sensors):
    """`estimator` if it fits the controller (designed on `arm` at `ts`), or the default
    one designed for `sensors`."""
    if estimator is None:
        return design_estimator(arm, ts, sensors=sensors)
    if not isinstance(estimator, Estimator):
        raise ValueError(f"estimator must be an Estimator, got {type(estimator).__name__}")
    if estimator.arm is not arm and not same_model(estimator.arm, arm):
        raise ValueError("estimator was designed on another model than arm")
    if abs(estimator.sample_time - ts) > 1e-12 * ts:
        raise ValueError(f"estimator's sample time is {estimator.sample_time:g} s, the "
                         f"controller's {ts:g} s")
    return estimator


def _output_feedback(arm, law, rates, nf, estimator, name):
    """The state-feedback `law` on a Kalman filter's estimates (`digital_controller`)."""
    n = arm.n_dof
    nx = estimator.nstates
    limit = np.asarray(arm.params.torque_limit)
    est_labels = estimator.state_labels
    cache = {}

    def step(x, u):
        key = (x.tobytes(), u.tobytes())
        if cache.get("key") != key:
            post = estimator.correct(x[:nx], u[:4])
            full = np.concatenate([post[0:2], post[n:n + 2], post[2:n], post[n + 2:2 * n],
                                   u[4:10]])
            out = law(x[nx:], full)
            if estimator.disturbance:   # cancel the torque the model leaves out
                out[:2] -= post[-2:]
            out[:2] = np.clip(out[:2], -limit, limit)
            cache.update(key=key, post=post, full=full, out=out)
        return cache["post"], cache["full"], cache["out"]

    def output(t, x, u, params):
        post, _, out = step(x, u)
        return np.concatenate([out, post])

    def update(t, x, u, params):
        post, full, out = step(x, u)
        parts = [estimator.predict(post, out[:2], u[1])]
        if nf:
            parts.append(rates(x[nx:], full))
        return np.concatenate(parts)

    inputs = (signal_labels("theta", 2) + signal_labels("defl", 2) + signal_labels("theta_d", 2)
              + signal_labels("dtheta_d", 2) + signal_labels("ddtheta_d", 2))
    system = ct.nlsys(update, output, inputs=inputs, outputs=_digital_outputs() + est_labels,
                      states=est_labels + (signal_labels("dtheta_f", 2) if nf else []),
                      dt=estimator.sample_time, name=name)
    system.estimator = estimator
    return system


def _groups(labels, what, known):
    """[(base, count)] of signal labels ``base[i]`` in order, each base from `known`."""
    groups = []
    for label in labels:
        base, _, rest = label.partition("[")
        index = int(rest[:-1]) if rest.endswith("]") and rest[:-1].isdigit() else None
        if base not in known or index is None:
            raise ValueError(f"the controller's {what} {label!r} is not a signal the "
                             f"sampled-data driver knows ({sorted(known)}, as base[i])")
        if groups and groups[-1][0] == base and index == groups[-1][1]:
            groups[-1][1] += 1
        elif index == 0 and base not in (g[0] for g in groups):
            groups.append([base, 1])
        else:
            raise ValueError(f"the controller's {what} {label!r} is out of order")
    return [tuple(g) for g in groups]


_READS = ("theta", "dtheta", "eta", "deta", "defl", "theta_d", "dtheta_d", "ddtheta_d",
          "theta_ref")
"""What the sampled-data driver can feed a controller: the plant's joint angles and rates
(the encoders' with `sensors`), modal coordinates and rates in the design model's
modes, the gauge angles, and the reference (``theta_ref`` is ``theta_d``)."""

def _torque_command(ctrl, design, plant, saturate):
    """``command(out) -> (tau, current or None)``: the torque the plant gets from the
    controller's output: its ``tau`` or, through the drives, its ``current_cmd``; with
    ``saturate=True`` clipped to the plant's torque limits, with ``"current"`` to its
    drives' current limits (a torque command becomes the current of the design model's
    drives, then the plant's torque)."""
    labels = list(ctrl.output_labels)
    if "tau[0]" in labels:
        start, current = labels.index("tau[0]"), False
    elif "current_cmd[0]" in labels:
        start, current = labels.index("current_cmd[0]"), True
    else:
        raise ValueError(f"the controller {ctrl.name!r} has neither tau[i] nor "
                         f"current_cmd[i] among its outputs {labels}")
    p, d = plant.params, design.params
    gain = np.asarray(p.torque_per_amp)
    limits = np.asarray(p.torque_limit)
    amps = np.asarray(p.current_limit)
    design_gain = np.asarray(d.torque_per_amp)

    def command(out):
        u = out[start:start + 2]
        if saturate == "current":
            amp = np.clip(u if current else u / design_gain, -amps, amps)
            return gain * amp, amp
        if current:
            amp = np.clip(u, -amps, amps) if saturate else u
            return gain * amp, amp
        return (np.clip(u, -limits, limits) if saturate else u), None
    return command


def _sampled_response(ctrl, design, plant, *, T, output_dt, x0, trajectory, disturbance,
                      saturate, sensor_points, name, sensors=None):
    """The sampled-data run: the discrete controller at t = k T fed by name (`_READS`)
    from the plant's signals or, with `sensors`, its readings, its torque held, the arm
    integrated between samples (`held_stepper`, `SUBSTEP_PHASE`)."""
    ts = ctrl.dt
    n = plant.n_dof
    m_p = n - 2
    per_output, every, samples = sample_grid(T, output_dt, ts)
    reads = _groups(ctrl.input_labels, "input", _READS)
    if sensors is not None and any(g in ("dtheta", "eta", "deta") for g, _ in reads):
        raise ValueError(f"with sensors= the controller may read only theta[i], defl[i] and "
                         f"the reference; {ctrl.name!r} reads "
                         f"{[g for g, _ in reads]}: use digital_controller(feedback='output')")
    command = _torque_command(ctrl, design, plant, saturate)
    sub = sample_substeps(plant, ts, per_output)
    h = ts / sub
    record = sub // per_output           # steps between recorded points
    sensed = (sensor_points is not None or not same_model(design, plant))
    tmap = modal_map(design, plant, sensor_points) if sensed else None
    gauge = gauge_matrix(plant)
    read = None if sensors is None else sensors.reader(plant)
    block = _disturbance_block(disturbance)
    dist = None if block is None else block.outfcn
    empty = np.zeros(0)
    watch = _DivergenceWatch(plant)
    accelerations = plant.accelerations

    def reference(t):
        return [np.asarray(v, dtype=float).ravel() for v in trajectory(t)]

    def rhs(t, x, tau):
        q, qd = x[:n], x[n:]
        force = tau if dist is None else tau + dist(t, empty, np.concatenate(
            [q[:2], qd[:2]]), None)
        return np.concatenate([qd, accelerations(q, qd, force, check=False)])

    def signals(x, ref):
        values = {"theta_d": ref[0], "dtheta_d": ref[1], "ddtheta_d": ref[2],
                  "theta_ref": ref[0], "dtheta": x[n:n + 2]}
        if read is None:
            values["theta"], values["defl"] = x[:2], gauge @ x[:n]
        else:
            values["theta"], values["defl"] = read(x[:n])
        eta, deta = x[2:n], x[n + 2:]
        if tmap is not None:
            eta, deta = tmap @ eta, tmap @ deta
        values["eta"], values["deta"] = eta, deta
        return values

    hold = held_stepper(plant, h, rhs)
    tip = plant.tip_matrix
    extra = [i for i, label in enumerate(ctrl.output_labels) if not label.startswith("tau[")]
    order = {"s": 0, "tau_s": 1, "tau_f": 2}
    extra.sort(key=lambda i: order.get(ctrl.output_labels[i].partition("[")[0], 3))
    measured = sensors is not None
    x = np.array(x0, dtype=float)
    times, rows, states, sample_times = [], [], [], ts * np.arange(samples)
    first = signals(x, reference(0.0))
    u0 = np.concatenate([first[g] for g, _ in reads])
    estimator = getattr(ctrl, "estimator", None)
    xc = np.zeros(ctrl.nstates)
    if estimator is not None:
        xc[:estimator.nstates] = estimator.initial_state(u0[:4])
    current = None

    def keep(t, x, out, tau, current, values, ref):
        d = (np.zeros(2) if dist is None
             else dist(t, empty, np.concatenate([x[:2], x[n:n + 2]]), None))
        parts = [x[:2], x[n:n + 2], ref[0], x[2:n], x[n + 2:], tip @ x[:n], gauge @ x[:n],
                 out[extra], tau]
        if measured:
            parts += [values["theta"], values["defl"]]
        if current is not None:
            parts.append(current)
        times.append(t)
        states.append(x.copy())
        rows.append(np.concatenate(parts + [d]))

    with np.errstate(all="ignore"):
        for k in range(samples + 1):
            t = k * ts
            ref = reference(t)
            margin = watch(t, x)
            if margin <= 0 or not np.all(np.isfinite(x)):
                raise _out_of_range(f"sampled simulation of {name!r}", t,
                                    watch.signal or "state")
            values = first if k == 0 else signals(x, ref)   # one reading per sample
            u = np.concatenate([values[g] for g, _ in reads])
            out = np.asarray(ctrl.outfcn(t, xc, u, None), dtype=float)
            if ctrl.nstates:
                xc = ctrl.updfcn(t, xc, u, None)
            if not np.all(np.isfinite(out)):
                raise SimulationDiverged(f"the digital controller {ctrl.name!r} produced a "
                                         f"non-finite output at t = {t:.4f} s", t, ctrl.name)
            tau, current = command(out)
            if k == samples:
                if (k % every) == 0:
                    keep(t, x, out, tau, current, values, ref)
                break
            step = hold(t, x, tau)
            for j in range(sub):
                tj = t + j * h
                if (k % every) == 0 and j % record == 0:
                    keep(tj, x, out, tau, current, values, ref if j == 0 else reference(tj))
                x = step(tj, x)
    labels = (signal_labels("theta", 2) + signal_labels("dtheta", 2)
              + signal_labels("theta_d", 2) + signal_labels("eta", m_p)
              + signal_labels("deta", m_p) + signal_labels("tip", 2) + signal_labels("defl", 2)
              + [ctrl.output_labels[i] for i in extra] + signal_labels("tau", 2)
              + (signal_labels("theta_m", 2) + signal_labels("defl_m", 2) if measured else [])
              + (signal_labels("current", 2) if current is not None else [])
              + signal_labels("d", 2))
    outputs = np.array(rows).T
    if dist is None:
        outputs, labels = outputs[:-2], labels[:-2]
    response = ct.TimeResponseData(np.array(times), outputs, np.array(states).T,
                                   output_labels=labels,
                                   state_labels=list(plant.state_names)
                                   + signal_labels("dtheta", 2) + signal_labels("deta", m_p),
                                   sysname=name, issiso=False)
    response.sample_times = sample_times
    response.sample_time = ts
    response.substeps = sub
    return response


def linearize_sampled_loop(arm, gains=None, theta=(np.pi / 4, np.pi / 6), *,
                           controller="composite", sample_time=0.002, delay=False,
                           rate_filter=None, plant=None, sensor_points=None, phi=1.0,
                           feedback="state", estimator=None):
    """The sampled loop linearised at rest at a configuration: the plant's linearisation
    discretised with a zero-order hold (`control.sample_system`), closed by the digital
    controller's linearisation (`digital_controller`, central differences of its output
    and update at the rest point, the reference held there).

    With ``feedback="output"`` the controller reads the plant's encoder and gauge angles
    (exactly: the linearisation has no quantisation, noise or bias) through its Kalman
    filter (`estimator`, default designed on `arm`), whose states, at rest with the arm,
    are the controller's. When the filter's model is the plant's ZOH linearisation (the
    plant is `arm`, at a theta2 of the filter's schedule) the poles are those of the
    state-feedback loop and the filter's error poles (separation; tests/test_estimation.py).

    Parameters
    ----------
    feedback : {"state", "output"}
    estimator : tlfmctl.estimation.Estimator, optional
        With ``feedback="output"``.

    Other parameters are those of `simulate` and `digital_controller`.

    Returns
    -------
    control.StateSpace
        Discrete time, ``dt = sample_time``; states the plant's q, q' then the
        controller's; no inputs; outputs the states.

    Examples
    --------
    >>> from tlfmctl import TLFM
    >>> loop = linearize_sampled_loop(TLFM(), controller="rigid_only", sample_time=0.002)
    >>> loop.dt, loop.nstates
    (0.002, 14)
    """
    sampled, ctrl, jac, labels = _sampled_parts(
        arm, gains, theta, controller=controller, sample_time=sample_time, delay=delay,
        rate_filter=rate_filter, plant=plant, sensor_points=sensor_points, phi=phi,
        feedback=feedback, estimator=estimator)
    n2 = sampled.nstates
    a = np.zeros((len(labels), len(labels)))
    a[:n2, :n2] = sampled.A + sampled.B @ jac[:2, :n2]
    a[:n2, n2:] = sampled.B @ jac[:2, n2:]
    a[n2:] = jac[2:]
    return ct.ss(a, np.zeros((a.shape[0], 0)), np.eye(a.shape[0]), np.zeros((a.shape[0], 0)),
                 dt=ctrl.dt, states=labels, outputs=labels, name="sampled_loop")


def _sampled_parts(arm, gains, theta, *, controller, sample_time, delay=False,
                   rate_filter=None, plant=None, sensor_points=None, phi=1.0,
                   feedback="state", estimator=None):
    """The pieces of the sampled loop linearised at rest at theta: the plant's ZOH
    discretisation (A_d, B_d on its states q, q'), the digital controller, and the
    Jacobians of its torque and update with respect to [plant state, controller state]
    (central differences at the rest point, the reference held there)."""
    theta = check_array("theta", theta, (2,))
    plant = plant_arm(arm, plant)
    if gains is None:
        gains = design_gains(arm, controller, sample_time=sample_time)
    output = feedback == "output"
    ctrl = digital_controller(arm, controller, sample_time, gains, phi=phi, delay=delay,
                              rate_filter=rate_filter, feedback=feedback,
                              **({"estimator": estimator} if output else {}))
    n = plant.n_dof
    nc = ctrl.nstates
    x0 = np.zeros(2 * n)
    x0[:2] = theta
    gauge = gauge_matrix(plant)
    lin = plant_system(plant).linearize(x0, np.zeros(4))
    sampled = ct.sample_system(ct.ss(lin.A, lin.B[:, :2], np.eye(2 * n), 0), ctrl.dt, "zoh")
    sensed = sensor_points is not None or not same_model(arm, plant)
    tmap = modal_map(arm, plant, sensor_points) if sensed else np.eye(n - 2)
    ref = np.concatenate([theta, np.zeros(4)])

    def step(z):
        x, xc = z[:2 * n], z[2 * n:]
        if output:
            u = np.concatenate([x[:2], gauge @ x[:n], ref])
        else:
            u = np.concatenate([x[:2], x[n:n + 2], tmap @ x[2:n], tmap @ x[n + 2:], ref])
        tau = ctrl.outfcn(0.0, xc, u, None)[:2]
        nxt = ctrl.updfcn(0.0, xc, u, None) if nc else np.zeros(0)
        return np.concatenate([tau, nxt])

    xc0 = np.zeros(nc)
    if output:   # the estimator at rest with the arm: its prediction the arm's state
        xc0[:2] = theta
    z0 = np.concatenate([x0, xc0])
    jac = np.empty((2 + nc, 2 * n + nc))
    for i in range(2 * n + nc):
        h = 1e-6 if (i in (0, 1, n, n + 1) or i >= 2 * n) else 1e-9
        e = np.zeros_like(z0)
        e[i] = h
        jac[:, i] = (step(z0 + e) - step(z0 - e)) / (2 * h)
    labels = list(plant_system(plant).state_labels) + [f"{ctrl.name}_{s}"
                                                       for s in ctrl.state_labels]
    return sampled, ctrl, jac, labels


def sampled_loop_at_plant_input(arm, gains=None, theta=(np.pi / 4, np.pi / 6), *,
                                controller="composite", sample_time=0.002, delay=False,
                                rate_filter=None, plant=None, sensor_points=None, phi=1.0,
                                feedback="state", estimator=None):
    """The sampled loop broken at the plant input and linearised at rest at theta:
    L(z) from a held torque ``tau_in[i]`` through the zero-order-hold plant and the
    digital controller to the torque it commands, in the negative-feedback convention of
    `tlfmctl.analysis.loop_margins` (which gives its margins; its frequency grid ends at
    the Nyquist frequency pi / T). Closing L with unit negative feedback gives
    `linearize_sampled_loop`; ``feedback="output"`` (and `estimator`) breaks the
    observer-based loop there, as `linearize_sampled_loop` closes it.

    Returns
    -------
    control.StateSpace
        Discrete time, ``dt = sample_time``; inputs ``tau_in[i]``, outputs ``tau_c[i]``.

    Examples
    --------
    >>> from tlfmctl import TLFM
    >>> L = sampled_loop_at_plant_input(TLFM(), controller="rigid_only", sample_time=0.002)
    >>> L.dt, L.input_labels, L.nstates
    (0.002, ['tau_in[0]', 'tau_in[1]'], 14)
    """
    sampled, ctrl, jac, labels = _sampled_parts(
        arm, gains, theta, controller=controller, sample_time=sample_time, delay=delay,
        rate_filter=rate_filter, plant=plant, sensor_points=sensor_points, phi=phi,
        feedback=feedback, estimator=estimator)
    n2, nz = sampled.nstates, len(labels)
    a = np.zeros((nz, nz))
    a[:n2, :n2] = sampled.A
    a[n2:] = jac[2:]
    b = np.zeros((nz, 2))
    b[:n2] = sampled.B
    return ct.ss(a, b, -jac[:2], np.zeros((2, 2)), dt=ctrl.dt, states=labels,
                 inputs=signal_labels("tau_in", 2), outputs=signal_labels("tau_c", 2),
                 name="L")


SAMPLED_DESIGN_RATES = (0.5, 1.0, 2.0)
"""Multiples of the reaching rate q at which `sampled_fast_gain` holds the sampled loop
stable and sums its cost. Gao's law q s + eps sat(s / phi), phi = eps / q, has slope 2 q
inside its boundary layer and q outside it, where a large error puts it: 1 is the
linearisation at rest (slope 2 q), 0.5 the law outside the layer (slope q), 2 the 6 dB
margin on q that `design_gains` asks of the slow law. Without 0.5 (as in 0.2's first
digital design) the refined loop was unstable outside the layer: radius 1.0006 on the
datasheet arm and 1.03 on the identified one, where it diverged from a 0.01 rad offset
(docs/model.md, "Digital control", "The reaching law outside its boundary layer")."""

SAMPLED_DESIGN_SCALES = {"tip": 1e-3, "error": 0.01, "initial_error": 0.05, "kick": 1.0}
"""Scales of the cost `sampled_fast_gain` minimises (Bryson's rule: each term divided
by its acceptable size): tip deflection 1 mm, joint error 0.01 rad, the fast torque by
the joint's torque limit; the loop started from a 0.05 rad error at each joint and, in
turn, kicked by a torque of 1 N m at each joint held over one sample."""


@dataclasses.dataclass
class SampledDesign:
    """The fast gain of a digital composite design, refined on the sampled loop.

    Attributes
    ----------
    gain : ndarray, shape (2, 2 m)
        The fast gain k (tau_f = -k x_f, x_f as in eq. 37).
    cost, start_cost, slow_cost : float
        The cost of `sampled_fast_gain` at the refined gain, at the gain it started from
        (the LMI gain, or zero when the LMI gain does not keep the sampled loop stable)
        and with no fast loop (k = 0, digital rigid-only's slow law); inf where a loop
        is unstable.
    start : str
        "lmi" or "zero".
    radius : float
        Largest abs(z) of the refined sampled loop over the design grid, at the rates of
        `SAMPLED_DESIGN_RATES`.
    iterations : int
    message : str
        The optimiser's (`scipy.optimize.minimize`, L-BFGS-B).
    """

    gain: np.ndarray
    cost: float
    start_cost: float
    slow_cost: float
    start: str
    radius: float
    iterations: int
    message: str


def _gain_parts(arm, gains, theta, controller, ts, delay):
    """The sampled loop at rest at theta as an affine function of the fast gain,
    A(k) = a0 - bk k x: the controller is linear in k, and tau_f = -k x z is its fast
    torque on the loop's state z. b is where a torque held on the plant enters. Without
    delay tau_f acts through the torque (bk = b); with one sample of delay it enters the
    stored command (the controller's ``last_tau`` and ``last_tau_f``). x and bk come from
    unit perturbations of k: each enters the controller's Jacobian with coefficient 1."""
    def parts(k):
        sampled, _, jac, _ = _sampled_parts(arm, dataclasses.replace(gains, k=k), theta,
                                            controller=controller, sample_time=ts,
                                            delay=delay)
        return sampled, jac

    zero = np.zeros_like(gains.k)
    sampled, jac0 = parts(zero)
    n2, nz = sampled.nstates, jac0.shape[1]
    steps = []
    for j in range(zero.shape[1]):
        unit = zero.copy()
        unit[0, j] = 1.0
        steps.append(jac0 - parts(unit)[1])        # c[:, 0] x[j] (rank one)
    j0 = int(np.argmax([np.abs(d).max() for d in steps]))
    r0, c0 = np.unravel_index(np.argmax(np.abs(steps[j0])), steps[j0].shape)
    x = np.array([d[r0] for d in steps])
    c = np.zeros((jac0.shape[0], 2))
    c[:, 0] = steps[j0][:, c0] / x[j0, c0]
    unit = zero.copy()
    unit[1, j0] = 1.0
    c[:, 1] = (jac0 - parts(unit)[1])[:, c0] / x[j0, c0]
    c = np.round(c, 6)                               # entries are 0 or 1
    a0 = np.zeros((nz, nz))
    a0[:n2, :n2] = sampled.A + sampled.B @ jac0[:2, :n2]
    a0[:n2, n2:] = sampled.B @ jac0[:2, n2:]
    a0[n2:] = jac0[2:]
    b = np.zeros((nz, 2))
    b[:n2] = sampled.B
    bk = np.zeros((nz, 2))
    bk[:n2] = sampled.B @ c[:2]
    bk[n2:] = c[2:]
    return a0, b, bk, x


@one_blas_thread
def sampled_fast_gain(arm, gains, scales=None, delays=(False,)):
    """The fast gain of a digital design refined on the whole sampled loop.

    The LMI-SFC designed on the ZOH fast subsystem (15) alone ignores what the sampled
    loop adds: the rate filter, the slow law's coupling through the elbow and the hold.
    Here k of tau_f = -k x_f is the static structured gain minimising the quadratic cost
    sum over theta2 of trace(P W), A' P A - P + Q + X' k' R k X = 0, of the sampled
    loop linearised at rest (`linearize_sampled_loop`, A(k) = A_0 - B k X exactly: the
    controller is linear in k) at every elbow angle of the design grid and its mirror,
    each at the multiples of the design's reaching rate q of `SAMPLED_DESIGN_RATES` (the
    law outside its boundary layer, at rest, and the 6 dB margin on q that
    `design_gains` asks of the slow law), with the weights of `SAMPLED_DESIGN_SCALES` (Q
    on tips and joint errors, R on the fast torque, W the starting errors and kicks). This is discrete-time optimal static
    output feedback (Levine and Athans 1970, IEEE TAC 15(1); its discrete form, e.g.
    Makila and Toivonen 1987, Automatica 23(6)), solved by L-BFGS-B from the LMI gain
    with the exact gradient (two Lyapunov equations per angle); every accepted iterate
    keeps the loop stable at every angle (abs(z) < 1).

    Parameters
    ----------
    arm : TLFM
        The design model.
    gains : Gains
        A digital design (``sample_time``, ``reaching`` and the starting ``k`` set).
    scales : dict, optional
        Entries replacing those of `SAMPLED_DESIGN_SCALES` (a larger "tip" trades tip
        deflection for margin and tracking).
    delays : tuple of bool
        The loops designed on, each at every angle and rate: without delay (False) and
        with one sample of computation delay (True); the cost is summed over them.

    Returns
    -------
    SampledDesign

    Examples
    --------
    >>> from tlfmctl import TLFM
    >>> g = design_gains(TLFM(), sample_time=0.002)
    >>> d = g.results["k_sampled"]
    >>> d.start, bool(d.cost < d.start_cost), bool(d.radius < 1)
    ('lmi', True, True)
    """
    from scipy.linalg import solve_discrete_lyapunov
    from scipy.optimize import minimize

    if gains.sample_time is None or gains.k is None:
        raise ValueError("gains must be a digital design with a fast gain (sample_time "
                         f"and k set), got sample_time={gains.sample_time!r}, k "
                         f"{'None' if gains.k is None else 'set'}")
    ts, controller = gains.sample_time, gains.controller or "composite"
    n = arm.n_dof
    m = n - 2
    given = {} if scales is None else dict(scales)
    scales = dict(SAMPLED_DESIGN_SCALES)
    for key, value in given.items():
        if key not in scales:
            raise ValueError(f"scales has unknown entry {key!r}; known: "
                             f"{list(SAMPLED_DESIGN_SCALES)}")
        scales[key] = check_real(f"scales[{key!r}]", value)
        if scales[key] <= 0:
            raise ValueError(f"scales[{key!r}] must be positive, got {value!r}")
    limits = np.asarray(arm.params.torque_limit, dtype=float)
    r = np.diag(1.0 / limits**2)
    free = (np.ones_like(gains.k, dtype=bool) if gains.design_modes is None
            else registry.embed_fast_gain(np.ones((2, 2 * sum(gains.design_modes))),
                                           gains.design_modes, arm.n_modes) != 0)
    tip = arm.tip_matrix
    q, eps, _ = gains.reaching
    parts = []
    for theta2, rate, late in itertools.product(
            _mirrored_grid(arm), [f * q for f in SAMPLED_DESIGN_RATES], delays):
        model = dataclasses.replace(gains, reaching=(rate, eps, eps / rate))
        a0, b, bk, x = _gain_parts(arm, model, (np.pi / 4, theta2), controller, ts, late)
        nz = a0.shape[0]
        c = np.zeros((4, nz))
        c[:2, :n] = tip / scales["tip"]
        c[2, 0] = c[3, 1] = 1.0 / scales["error"]
        start = np.zeros((nz, 2))
        start[0, 0] = start[1, 1] = scales["initial_error"]
        w = b @ b.T * scales["kick"]**2 + start @ start.T
        parts.append((a0, bk, x, c.T @ c, w))

    def radius(k):
        return max(float(np.abs(np.linalg.eigvals(a0 - b @ k @ x)).max())
                   for a0, b, x, _, _ in parts)

    def cost(k):
        total, grad = 0.0, np.zeros_like(k)
        for a0, b, x, q, w in parts:
            a = a0 - b @ k @ x
            if np.abs(np.linalg.eigvals(a)).max() >= 1.0:
                return math.inf, grad
            p = solve_discrete_lyapunov(a.T, q + x.T @ k.T @ r @ k @ x)
            gram = solve_discrete_lyapunov(a, w)
            total += float(np.trace(p @ w))
            grad += 2 * r @ k @ x @ gram @ x.T - 2 * b.T @ p @ a @ gram @ x.T
        return total, grad

    zero = np.zeros_like(gains.k)
    slow_cost = cost(zero)[0]
    begin, where = (gains.k, "lmi") if math.isfinite(cost(gains.k)[0]) else (zero, "zero")
    start_cost = cost(begin)[0]
    barrier = 1e3 * start_cost

    def objective(v):
        k = zero.copy()
        k[free] = v
        value, grad = cost(k)
        return (barrier, np.zeros(v.size)) if not math.isfinite(value) else (value,
                                                                            grad[free])

    res = minimize(objective, begin[free], jac=True, method="L-BFGS-B")
    k = zero.copy()
    k[free] = res.x
    value = cost(k)[0]
    if not value <= start_cost:
        k, value = begin.copy(), start_cost
    return SampledDesign(gain=k, cost=value, start_cost=start_cost, slow_cost=slow_cost,
                         start=where, radius=radius(k), iterations=int(res.nit),
                         message=str(res.message))
