"""The closed loop wired by signal names (`closed_loop`, `control.interconnect`), the same
loop fused into one right-hand side with its Jacobian (`FusedClosedLoop`), and the
design model and plant of a run (`design_arm`, `plant_arm`)."""

from __future__ import annotations

import control as ct
import numpy as np

from .. import _kernels
from ..controllers import (disturbance_system, fast_controller_system, modal_sensor_system,
                           paper_reference, plant_system, reference_system, roll_off_system,
                           saturation_system, signal_labels)
from ..interconnect import NonFiniteSignal, OrderedInterconnect
from ..laws import DigitalLawBatch, has_kernel
from ..model import TLFM
from ..params import TLFMParams, check_array, check_bool, check_instance
from ..registry import Gains, controller_spec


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
    check_instance("arm", arm, TLFM)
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


def loop_blocks(arm, gains, controller, disturbance, saturate, trajectory, phi, plant=None,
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
    block = disturbance_block(disturbance)
    if block is not None:
        blocks["disturbance"] = block
    if saturate:
        blocks["saturation"] = saturation_system(plant.params.torque_limit)
    if roll_off is not None:
        blocks[ROLL_OFF_BLOCK] = roll_off_system(roll_off, ROLL_OFF_BLOCK)
    return blocks


def disturbance_block(disturbance):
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


def state_labels(blocks):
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
    >>> from tlfmctl import TLFM, design_gains
    >>> arm = TLFM()
    >>> sys = closed_loop(arm, design_gains(arm))
    >>> sys.ninputs, sys.nstates, sys.output_labels[-4:]
    (0, 12, ['tau[0]', 'tau[1]', 'd[0]', 'd[1]'])
    """
    ordered = check_bool("ordered", ordered)
    blocks = loop_blocks(arm, gains, controller, disturbance, saturate, trajectory, phi, plant,
                     sensor_points, roll_off)
    m = blocks["arm"].nstates // 2 - 2
    slow = SLOW_BLOCK
    fast = ROLL_OFF_BLOCK if ROLL_OFF_BLOCK in blocks else FAST_BLOCK
    connections = controller_connections(blocks)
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
                             outlist=outlist, outputs=outputs, states=state_labels(blocks),
                             ignore_inputs=unused, name=name)
    return (OrderedInterconnect.from_interconnect(system, ["arm", ROLL_OFF_BLOCK]) if ordered
            else system)


def controller_connections(blocks):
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
    (plant outputs, reference, slow law, fast law, disturbance), instead of
    python-control's repeated passes, and the plant's dynamics compiled
    (`tlfmctl._kernels.state_derivative`, the plant block's equations to round-off). It
    is what `simulate` integrates, with its Jacobian; tests check it equals the
    interconnection (its signals bit for bit, its right-hand side to 1e-13).

    Parameters
    ----------
    Same as `closed_loop`.
    """

    def __init__(self, arm, gains, *, controller="composite", disturbance=True,
                 saturate=False, trajectory=paper_reference, phi=1.0, plant=None,
                 sensor_points=None, roll_off=None):
        self.blocks = loop_blocks(arm, gains, controller, disturbance, saturate, trajectory, phi,
                              plant, sensor_points, roll_off)
        self.n = self.blocks["arm"].nstates // 2
        # the plant's x' compiled (`_kernels.state_derivative`): the plant block's
        # equations to round-off, at a sixth of its numpy cost a call
        self._tables = tuple(t[0] for t in _kernels.tables([plant_arm(arm, plant)]))
        self._roll_off = self.blocks.get(ROLL_OFF_BLOCK)
        self._saturate = "saturation" in self.blocks
        self._sensor = self.blocks.get(SENSOR_BLOCK)
        self._empty = np.zeros(0)
        # the laws as the batched kernel, for `signals_at` (None: a law of one's own, or
        # gains the kernel does not take, which the blocks then judge point by point);
        # its sample time is not used without a rate filter
        self._law = None
        if has_kernel(controller_spec(controller)) and gains.sample_time is None:
            try:
                self._law = DigitalLawBatch(arm, gains, controller, 1.0, phi=phi,
                                            rate_filter=False)
            except ValueError:
                pass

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
        n2 = 2 * self.n
        force = tau if d is None else tau + d
        dx = _kernels.state_derivative(*self._tables, x[:n2], force[0], force[1])
        if self._roll_off is None:
            return dx
        return np.concatenate([dx, self._roll_off.updfcn(t, x[n2:], self._tau_f_cmd, None)])

    def system(self, loop):
        """This loop as a `control.NonlinearIOSystem` with the states and name of `loop`
        (its `closed_loop`): what `simulate` integrates, python-control's
        `input_output_response` calling one pass per evaluation. Its outputs are the
        states where the laws have the batched kernel (`response` then gives the run its
        signals, all times at once), else `loop`'s signals, one pass a time. A NaN or
        infinity is named by block (`NonFiniteSignal`) as `loop`'s own evaluation names
        it.

        Examples
        --------
        >>> import control as ct
        >>> from tlfmctl import TLFM, design_gains
        >>> arm, gains = TLFM(), design_gains(TLFM())
        >>> loop, fused = closed_loop(arm, gains), FusedClosedLoop(arm, gains)
        >>> sys = fused.system(loop)
        >>> sys.nstates, sys.noutputs
        (12, 12)
        >>> x0 = np.zeros(12); x0[0] = 0.05
        >>> run = ct.input_output_response(sys, [0.0, 0.01], 0, x0,
        ...                                evaluation_times=[0.0, 0.005, 0.01])
        >>> res = fused.response(loop, run)
        >>> res.outputs.shape, res.output_labels[-2:]
        ((26, 3), ['d[0]', 'd[1]'])
        """
        empty = np.zeros(0)

        def screened(values, t, x):
            if not np.isfinite(values.sum()):   # one sum screens them all
                loop._out(t, x, empty)          # names the block (NonFiniteSignal)
                raise NonFiniteSignal(f"the loop's right-hand side is not finite at t = "
                                      f"{t:.6g} s", "arm", float(t))
            return values

        rhs = lambda t, x, u, p: screened(self(t, x), t, x)   # noqa: E731
        if self._law is not None:   # outputs the states; `response` adds the signals
            return ct.nlsys(rhs, None, inputs=0, states=loop.state_labels, name=loop.name)
        return ct.nlsys(rhs, lambda t, x, u, p: screened(self.signals(t, x), t, x),
                        inputs=0, outputs=loop.output_labels, states=loop.state_labels,
                        name=loop.name)

    def response(self, loop, run):
        """The response of `loop` from `run`, python-control's `input_output_response` of
        `system(loop)`: with the laws' batched kernel, the system's outputs are its states
        and the signals are computed here for every time at once (`signals_at`), a NaN or
        infinity named by block as `system`'s screen names it; without it, `run` itself.
        Computing 10,001 outputs point by point was half the passes of a 10 s run."""
        if self._law is None:
            return run
        y = self.signals_at(run.t, run.x)
        bad = ~np.isfinite(y).all(axis=0)
        if bad.any():
            i = int(np.argmax(bad))
            t = float(run.t[i])
            loop._out(t, run.x[:, i], np.zeros(0))   # names the block (NonFiniteSignal)
            raise NonFiniteSignal(f"the loop's signals are not finite at t = {t:.6g} s",
                                  "arm", t)
        return ct.TimeResponseData(
            run.t, y, run.x, run.u, params=run.params, issiso=False,
            output_labels=loop.output_labels, input_labels=loop.input_labels,
            state_labels=loop.state_labels, sysname=loop.name, title=run.title,
            transpose=run.transpose, return_x=run.return_x, squeeze=run.squeeze,
            success=run.success, message=run.message)

    def signals(self, t, x):
        """The outputs of `closed_loop` at (t, x), in the same order, from one pass.

        Examples
        --------
        >>> from tlfmctl import TLFM, design_gains
        >>> arm = TLFM()
        >>> fused = FusedClosedLoop(arm, design_gains(arm))
        >>> fused.signals(0.0, np.zeros(12)).shape
        (26,)
        """
        y, ref, slow, tau_f, tau, d = self._pass(t, x)
        return self._in_order(y, ref, slow[2:], slow[:2], tau_f, tau, d)

    def _in_order(self, y, ref, s, tau_s, tau_f, tau, d):
        """`closed_loop`'s outputs from the blocks' (one point, or a column each)."""
        n = self.n
        parts = [y[0:2], y[n:n + 2], ref[:2], y[2:n], y[n + 2:2 * n], y[2 * n:], s, tau_s,
                 tau_f, tau]
        return np.concatenate(parts if d is None else parts + [d])

    def signals_at(self, times, states, reference=None):
        """`signals` at many points at once: times (N,) and states (nstates, N) give the
        outputs (noutputs, N), or None when a law of the loop is one's own (no batched
        kernel: `signals` point by point then). The slow and fast laws are the batched
        kernel `tlfmctl.laws.DigitalLawBatch` on the loop's own rates (no filter), the
        other blocks their own functions on arrays, the reference its block point by
        point (or `reference`, its outputs (6, N) at `times`, where the caller has them):
        `signals` to round-off (1e-11 relative: the kernel and the IO blocks are
        written apart, tests/test_digital.py), at a fraction of the cost. The right-hand
        side the integrator follows is `__call__` either way.

        Examples
        --------
        >>> from tlfmctl import TLFM, design_gains
        >>> arm = TLFM()
        >>> fused = FusedClosedLoop(arm, design_gains(arm))
        >>> x = np.zeros((12, 3)); x[0] = [0.1, 0.2, 0.3]
        >>> y = fused.signals_at(np.zeros(3), x)
        >>> y.shape, bool(np.allclose(y[:, 2], fused.signals(0.0, x[:, 2]), rtol=1e-11))
        ((26, 3), True)
        """
        if self._law is None:
            return None
        b, n, empty = self.blocks, self.n, self._empty
        y = b["arm"].outfcn(0.0, states[:2 * n], empty, None)      # C x, every column
        if reference is None:
            block = b["reference"].outfcn
            reference = np.array([block(t, empty, empty, None) for t in times]).T
        ref = reference
        joint = np.concatenate([y[0:2], y[n:n + 2]])
        modal = np.concatenate([y[2:n], y[n + 2:2 * n]])
        if self._sensor is not None:
            modal = self._sensor.outfcn(0.0, empty, modal, None)
        _, law = self._law.law(None, y[0:2].T, y[n:n + 2].T, modal.T,
                               (ref[0:2].T, ref[2:4].T, ref[4:6].T))
        tau_s, tau_f, s = law[:, 2:4].T, law[:, 4:6].T, law[:, 6:8].T
        if self._roll_off is not None:
            tau_f = states[2 * n:]
        tau = tau_s + tau_f
        if self._saturate:
            tau = b["saturation"].outfcn(0.0, empty, tau.T, None).T
        d = (b["disturbance"].outfcn(0.0, empty, joint, None) if "disturbance" in b
             else None)
        return self._in_order(y, ref, s, tau_s, tau_f, tau, d)

    def jacobian(self, t, x):
        """d(x')/dx by central differences (step sqrt(machine eps) x scale).

        Examples
        --------
        >>> from tlfmctl import TLFM, design_gains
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


def initial_angles(theta0):
    """theta(0) of a run (rad): `theta0`, or the paper's (0.05, 0)."""
    return (PAPER_INITIAL_ANGLE, 0.0) if theta0 is None else check_array("theta0", theta0, (2,))


def member_angles(theta0, b):
    """theta(0) of each of b members, shape (b, 2): the paper's by default, one pair for
    all or one per member."""
    if theta0 is None:
        return np.broadcast_to(initial_angles(None), (b, 2))
    try:
        angles = np.broadcast_to(np.asarray(theta0, dtype=float), (b, 2))
    except (TypeError, ValueError):
        raise ValueError(f"theta0 must be one pair of angles (rad) or one per member, shape "
                         f"(2,) or ({b}, 2), got {theta0!r}") from None
    if not np.all(np.isfinite(angles)):
        raise ValueError(f"theta0 must be finite, got {theta0!r}")
    return angles
