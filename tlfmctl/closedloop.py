"""The closed loop: gains, interconnection by signal names, and simulation (eq. 11).

`closed_loop` wires the blocks of `tlfmctl.controllers` with `control.interconnect`;
`simulate` runs the paper's scenario (or another) through `control.input_output_response`
and returns python-control's `TimeResponseData` with named signals. `design_gains`
computes the slow and fast gains each controller uses, from `tlfmctl.lmi`.

The closed loop is stiff: the SMC's switching term acting through the small hub inertias
puts closed-loop poles near -1e5 rad/s while the flexible modes ring at 5-60 Hz, so an
explicit integrator is unstable at any useful step. `simulate` uses an implicit method
(Radau by default) with the Jacobian of a fused right-hand side (`FusedClosedLoop`, the
same closed loop written as one function, which the tests check against the
interconnection), and stops with `SimulationDiverged` naming the time and signal when a
state leaves its plausible range. Figures, reports and the CLI are downstream.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import control as ct
import numpy as np
from threadpoolctl import threadpool_limits

from . import lmi
from .controllers import (ConstantReference, computed_torque_system, disturbance_system,
                          fast_controller_system, paper_reference, plant_labels,
                          plant_system, reference_system, saturation_system, smc_system)
from .model import TLFM
from .params import TLFMParams
from .perturbation import fast_matrices

__all__ = ["CONTROLLERS", "PAPER_ALPHA", "PAPER_RHO", "PAPER_INITIAL_ANGLE", "Gains",
           "design_gains", "OrderedInterconnect", "closed_loop", "FusedClosedLoop",
           "SimulationDiverged", "simulate", "linearize", "loop_at_plant_input"]

CONTROLLERS = ("composite", "rigid_only", "computed_torque", "pole_placement", "lqr")
"""Controllers `simulate` knows by name."""

_RIGID = ("rigid_only", "computed_torque")
"""Controllers without a fast loop (tau_f = 0). Computed torque is the classic rigid-arm
law; with the LMI-SFC gain added it is unstable on this arm (see docs/model.md)."""

PAPER_ALPHA = 1 / (2 * 11.8095)
"""alpha of eq. (27) for which the default objective gives the paper's lambda = 11.8095 I."""

PAPER_RHO = 10.0
"""Switching gain rho_1 = rho_2 = 10 N m of the paper's simulation."""

PAPER_INITIAL_ANGLE = 0.05
"""theta1(0) = 0.05 rad, all else zero (the paper lists 8 numbers for 6 coordinates)."""

FAST_DESIGN_GRID = np.radians(np.linspace(0.0, 90.0, 10))
"""Elbow angles of the robust fast design. A_f, B_f depend on cos(theta2) only, so
[0, 90] deg covers the +-90 deg workspace."""

FAST_DECAY = 0.2
"""Decay rate of the default LMI-SFC design, on the fast time scale (real time:
0.2 / sqrt(epsilon) = 1.6 1/s on the default arm)."""

FAST_DAMPING = True
"""Design the fast gains on (15) with the arm's modal damping kept. Without it the third
flexible mode, which the joint torques barely reach (PBH ~ 7e-7), sits on the imaginary
axis and any decay rate must be bought from it with a large gain."""


@dataclass
class Gains:
    """The gains a controller uses.

    Attributes
    ----------
    lam : ndarray, shape (2, 2)
        Sliding-surface gain (eq. 27), 1/s.
    rho : float
        Switching gain (N m).
    k : ndarray or None
        Fast gain of eq. (37) on the fast time scale, None for rigid-only.
    kp, kd : ndarray or None
        Computed-torque gains (computed_torque only).
    results : dict
        The `tlfmctl.lmi.LMIResult` of each design, by name ("lambda", "k").
    """

    lam: np.ndarray
    rho: float
    k: np.ndarray | None = None
    kp: np.ndarray | None = None
    kd: np.ndarray | None = None
    results: dict = field(default_factory=dict)


def _fast_poles_baseline(arm):
    """Target poles of the pole-placement baseline: each open-loop fast pole pair keeps
    its frequency and has its real part moved to at most -FAST_DECAY (the LMI design's
    half-plane), so the two fast designs ask for the same decay."""
    a, _ = fast_matrices(arm, 0.0, damping=FAST_DAMPING)
    poles = np.linalg.eigvals(a)
    poles = poles[poles.imag >= 0]
    wn = np.abs(poles)
    real = np.minimum(poles.real, -FAST_DECAY)
    imag = np.sqrt(np.maximum(wn**2 - real**2, 0.0))
    return np.concatenate([real + 1j * imag, real - 1j * imag])


def design_gains(arm, controller="composite", *, alpha=PAPER_ALPHA, rho=PAPER_RHO,
                 solver="clarabel"):
    """Gains of a controller by name, designed on `arm`.

    - lambda from `lmi.sliding_surface(alpha)` (default objective) for every controller.
    - composite: k from `lmi.robust_state_feedback` over
      `FAST_DESIGN_GRID` with decay `FAST_DECAY` and minimum gain, on the fast subsystem
      with its modal damping (`FAST_DAMPING`): one gain proven to stabilise the fast
      subsystem over the workspace, no larger than it must be.
    - pole_placement: `lmi.pole_placement` at theta2 = 0 to the poles that keep the
      open-loop frequencies and reach the same decay; lqr: `lmi.lqr` at theta2 = 0 with
      identity weights.
    - computed_torque: kp = lambda^2, kd = 2 lambda (critically damped at the sliding
      surface's rate), no fast gain.
    - rigid_only: lambda only (the SMC alone).

    Returns
    -------
    Gains

    Examples
    --------
    >>> from tlfmctl import TLFM
    >>> g = design_gains(TLFM(), "rigid_only")
    >>> g.lam.round(4), g.k
    (array([[11.8095,  0.    ],
           [ 0.    , 11.8095]]), None)
    """
    if controller not in CONTROLLERS:
        raise ValueError(f"controller must be one of {CONTROLLERS}, got {controller!r}")
    surface = lmi.sliding_surface(alpha, solver=solver)
    gains = Gains(lam=surface.gain, rho=float(rho), results={"lambda": surface})
    if controller == "composite":
        plants = [fast_matrices(arm, t, damping=FAST_DAMPING) for t in FAST_DESIGN_GRID]
        res = lmi.robust_state_feedback(plants, decay=FAST_DECAY, objective="min_gain",
                                        solver=solver)
        gains.k, gains.results["k"] = res.gain, res
    elif controller == "pole_placement":
        a, b = fast_matrices(arm, 0.0, damping=FAST_DAMPING)
        res = lmi.pole_placement(a, b, _fast_poles_baseline(arm))
        gains.k, gains.results["k"] = res.gain, res
    elif controller == "lqr":
        res = lmi.lqr(*fast_matrices(arm, 0.0, damping=FAST_DAMPING))
        gains.k, gains.results["k"] = res.gain, res
    if controller == "computed_torque":
        gains.kp = surface.gain @ surface.gain
        gains.kd = 2 * surface.gain
    return gains


def _blocks(arm, gains, controller, disturbance, saturate, trajectory, phi):
    """The blocks of a closed loop, by name. rigid_only and computed_torque keep the fast
    block with k = 0, so every closed loop has the same signals (tau_f = 0 exactly)."""
    if controller not in CONTROLLERS:
        raise ValueError(f"controller must be one of {CONTROLLERS}, got {controller!r}")
    if not isinstance(gains, Gains):
        raise ValueError(f"gains must be a Gains (from design_gains), got "
                         f"{type(gains).__name__}")
    m = arm.n_dof - 2
    k = gains.k
    if controller in _RIGID:
        k = np.zeros((2, 2 * m))
    elif k is None:
        raise ValueError(f"controller {controller!r} needs a fast gain, gains.k is None")
    blocks = {"arm": plant_system(arm), "reference": reference_system(trajectory)}
    if controller == "computed_torque":
        blocks["smc"] = computed_torque_system(arm, gains.kp, gains.kd, lam=gains.lam)
    else:
        blocks["smc"] = smc_system(arm, gains.lam, gains.rho, phi)
    blocks["sfc"] = fast_controller_system(arm, k)
    if disturbance is True:
        blocks["disturbance"] = disturbance_system()
    elif disturbance is not False:
        if not isinstance(disturbance, ct.NonlinearIOSystem):
            raise ValueError("disturbance must be True, False or a NonlinearIOSystem, got "
                             f"{type(disturbance).__name__}")
        blocks["disturbance"] = disturbance.copy(name="disturbance")
    if saturate:
        blocks["saturation"] = saturation_system(arm.params.torque_limit)
    return blocks


class OrderedInterconnect(ct.InterconnectedSystem):
    """An `InterconnectedSystem` that resolves its static signals in one ordered pass.

    python-control finds the signals of an interconnection by re-evaluating every block
    until the inputs stop changing, up to n_blocks + 1 passes per call (four passes over
    five blocks here, most of them on stale inputs). When the blocks without states form
    an acyclic graph and the blocks with states have no direct feedthrough, evaluating
    each block once in dependency order gives the same signals. This class does exactly
    that and nothing else: names, maps, `input_output_response` and `linearize` are
    python-control's own.

    Build it with `from_interconnect`, which checks the schedule against
    python-control's own solution.
    """

    @classmethod
    def from_interconnect(cls, system, strictly_proper, check_points=3, seed=0):
        """Wrap an interconnection built by `control.interconnect`.

        Parameters
        ----------
        system : control.InterconnectedSystem
        strictly_proper : iterable of str
            Names of blocks whose outputs do not depend on their current inputs.
        check_points : int
            Random (t, x) at which the ordered pass must equal python-control's.

        Raises
        ------
        ValueError
            If the static blocks form an algebraic loop, or the ordered pass disagrees
            with python-control's (a block declared strictly proper that is not).
        """
        new = cls.__new__(cls)
        new.__dict__.update(system.__dict__)
        new._schedule(set(strictly_proper))
        rng = np.random.default_rng(seed)
        for _ in range(check_points):
            t = float(rng.uniform(0, 1))
            x = 0.01 * rng.normal(size=new.nstates)
            u = rng.normal(size=new.ninputs)
            ours = new._compute_static_io(t, x, u)
            theirs = ct.InterconnectedSystem._compute_static_io(new, t, x, u)
            for a, b in zip(ours, theirs):
                if not np.allclose(a, b, rtol=1e-12, atol=1e-12):
                    raise ValueError("ordered evaluation differs from python-control's: a "
                                     "block declared strictly proper has feedthrough")
        return new

    def _schedule(self, strictly_proper):
        n_out = self.connect_map.shape[1]
        spans = []
        for j, sub in enumerate(self.syslist):
            spans.append((self.input_offset[j], sub.ninputs, self.output_offset[j],
                          sub.noutputs, self.state_offset[j], sub.nstates))
        depends = []
        for j, sub in enumerate(self.syslist):
            i0, ni = spans[j][:2]
            used = np.any(self.connect_map[i0:i0 + ni] != 0, axis=0)
            depends.append(set() if sub.name in strictly_proper else {
                k for k, sp in enumerate(spans) if used[sp[2]:sp[2] + sp[3]].any()})
        order, done = [], set()
        while len(order) < len(spans):
            ready = [j for j in range(len(spans)) if j not in done and depends[j] <= done]
            if not ready:
                loop = [self.syslist[j].name for j in range(len(spans)) if j not in done]
                raise ValueError(f"algebraic loop among blocks {loop}")
            order += ready
            done |= set(ready)
        self._plan = [self._feed(self.syslist[j], spans[j]) for j in order]
        self._n_out = n_out
        self._external = bool(np.any(self.input_map))

    def _feed(self, sub, span):
        """How a block's inputs are gathered: by index when each input is one output
        with unit gain (the usual case), else by the connection matrix rows."""
        i0, ni, o0, no, x0, nx = span
        rows = self.connect_map[i0:i0 + ni]
        external = self.input_map[i0:i0 + ni]
        simple = (not np.any(external) and np.all(np.count_nonzero(rows, axis=1) == 1)
                  and np.all(rows[rows != 0] == 1))
        gather = np.argmax(rows != 0, axis=1) if simple else None
        return sub, slice(o0, o0 + no), slice(x0, x0 + nx), gather, rows, external

    def _compute_static_io(self, t, x, u):
        y = np.zeros(self._n_out + self.connect_map.shape[0])
        outputs = y[:self._n_out]
        for sub, out, states, gather, rows, external in self._plan:
            if gather is not None:
                u_sub = outputs[gather]
            else:
                u_sub = rows @ outputs
                if self._external:
                    u_sub = u_sub + external @ u
            y[out] = sub._out(t, x[states], u_sub)
        ulist = self.connect_map @ outputs
        if self._external:
            ulist = ulist + self.input_map @ u
        y[self._n_out:] = ulist
        return ulist, y


def closed_loop(arm, gains, *, controller="composite", disturbance=True, saturate=False,
                trajectory=paper_reference, phi=1.0, name="closed_loop", ordered=True):
    """The closed loop of eq. (11), wired by signal names with `control.interconnect`.

    Parameters
    ----------
    arm : TLFM
    gains : Gains
        From `design_gains`.
    controller : str
        One of `CONTROLLERS`: the slow law (SMC, or computed torque) and the fast gain
        (k = 0 for rigid_only and computed_torque).
    disturbance : bool or control.NonlinearIOSystem
        True: the paper's disturbance block; False: none; or a block with inputs
        ``theta[i], dtheta[i]`` and outputs ``d[i]``.
    saturate : bool
        Clip the joint torques at the rig's limits (`TLFMParams.torque_limit`).
    trajectory : callable
        Reference ``t -> (theta_d, dtheta_d, ddtheta_d)``.
    phi : float
        SMC boundary-layer width (rad/s).
    ordered : bool
        Return an `OrderedInterconnect` (one evaluation per block per call) rather than
        python-control's plain `InterconnectedSystem`; the signals are the same.

    Returns
    -------
    control.InterconnectedSystem
        No external inputs. Outputs ``theta[i], dtheta[i], theta_d[i], eta[j], deta[j],
        tip[i], s[i], tau_s[i], tau_f[i], tau[i]`` and ``d[i]`` when disturbed.

    Examples
    --------
    >>> from tlfmctl import TLFM
    >>> arm = TLFM()
    >>> sys = closed_loop(arm, design_gains(arm))
    >>> sys.ninputs, sys.nstates, sys.output_labels[-4:]
    (0, 12, ['tau[0]', 'tau[1]', 'd[0]', 'd[1]'])
    """
    blocks = _blocks(arm, gains, controller, disturbance, saturate, trajectory, phi)
    m = arm.n_dof - 2
    connections = _controller_connections()
    if saturate:
        connections.append(["saturation.tau_cmd", "smc.tau_s", "sfc.tau_f"])
        connections.append(["arm.tau", "saturation.tau"])
        tau_out = ["saturation.tau"]
    else:
        connections.append(["arm.tau", "smc.tau_s", "sfc.tau_f"])
        tau_out = [[f"smc.tau_s[{i}]", f"sfc.tau_f[{i}]"] for i in range(2)]
    outlist = ["arm.theta", "arm.dtheta", "reference.theta_d", "arm.eta", "arm.deta",
               "arm.tip", "smc.s", "smc.tau_s", "sfc.tau_f"] + tau_out
    outputs = (_names("theta", 2) + _names("dtheta", 2) + _names("theta_d", 2)
               + _names("eta", m) + _names("deta", m) + _names("tip", 2) + _names("s", 2)
               + _names("tau_s", 2) + _names("tau_f", 2) + _names("tau", 2))
    if "disturbance" in blocks:
        connections += [["disturbance.theta", "arm.theta"],
                        ["disturbance.dtheta", "arm.dtheta"], ["arm.d", "disturbance.d"]]
        outlist.append("disturbance.d")
        outputs += _names("d", 2)
    unused = [] if "disturbance" in blocks else ["arm.d[0]", "arm.d[1]"]
    system = ct.interconnect(list(blocks.values()), connections=connections, inplist=[],
                             outlist=outlist, outputs=outputs, states=plant_labels(arm),
                             ignore_inputs=unused, name=name)
    return OrderedInterconnect.from_interconnect(system, ["arm"]) if ordered else system


def _controller_connections():
    """The wiring of the slow and fast laws to the plant and the reference, by name."""
    connections = [[f"smc.{s}", f"arm.{s}"] for s in ("theta", "dtheta")]
    connections += [[f"smc.{s}", f"reference.{s}"] for s in ("theta_d", "dtheta_d",
                                                             "ddtheta_d")]
    connections += [[f"sfc.{s}", f"arm.{s}"] for s in ("theta", "dtheta", "eta", "deta")]
    connections.append(["sfc.tau_s", "smc.tau_s"])
    return connections


def _names(base, n):
    return [f"{base}[{i}]" for i in range(n)]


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
                 saturate=False, trajectory=paper_reference, phi=1.0):
        self.blocks = _blocks(arm, gains, controller, disturbance, saturate, trajectory, phi)
        self.n = arm.n_dof
        self._saturate = saturate
        self._empty = np.zeros(0)

    def _pass(self, t, x):
        """Every block's output once, in signal-flow order; returns the plant input too."""
        b = self.blocks
        n = self.n
        y = b["arm"].outfcn(t, x, self._empty, None)
        joint = np.concatenate([y[0:2], y[n:n + 2]])
        ref = b["reference"].outfcn(t, self._empty, self._empty, None)
        slow = b["smc"].outfcn(t, self._empty, np.concatenate([joint, ref]), None)
        fast_in = np.concatenate([joint, y[2:n], y[n + 2:2 * n], slow[:2]])
        tau_f = b["sfc"].outfcn(t, self._empty, fast_in, None)
        tau = slow[:2] + tau_f
        if self._saturate:
            tau = b["saturation"].outfcn(t, self._empty, tau, None)
        d = (b["disturbance"].outfcn(t, self._empty, joint, None) if "disturbance" in b
             else None)
        return y, ref, slow, tau_f, tau, d

    def __call__(self, t, x):
        y, ref, slow, tau_f, tau, d = self._pass(t, x)
        u = np.concatenate([tau, np.zeros(2) if d is None else d])
        return self.blocks["arm"].updfcn(t, x, u, None)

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

    Ranges: joint angles within 2 pi rad, joint rates within 100 rad/s, tip deflections
    within 20 % of the link length (beyond which the small-deflection model means
    nothing). Records the earliest time and signal seen out of range.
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
        self._limits = np.concatenate([[2 * np.pi] * 2, [100.0] * 2,
                                       0.2 * np.asarray(arm.params.link_length)])
        self.names = ["theta[0]", "theta[1]", "dtheta[0]", "dtheta[1]", "tip[0]", "tip[1]"]
        self.time = None
        self.signal = None
        self.last_time = 0.0

    def __call__(self, t, x):
        self.last_time = t
        values = np.concatenate([x[self._index], self._tip @ x])
        ratio = np.abs(values) / self._limits
        if not np.all(np.isfinite(ratio)):
            ratio = np.where(np.isfinite(ratio), ratio, np.inf)
        worst = int(np.argmax(ratio))
        margin = 1.0 - ratio[worst]
        if margin <= 0 and (self.time is None or t < self.time):
            self.time, self.signal = float(t), self.names[worst]
        return margin if np.isfinite(margin) else -1.0


def simulate(controller="composite", T=10.0, params=None, *, n_modes=2, dt=1e-3, gains=None,
             theta0=None, disturbance=True, saturate=False, trajectory=paper_reference,
             phi=1.0, method="Radau", rtol=2e-4, atol=None, ordered=True):
    """Simulate a closed loop on the full nonlinear arm with `control.input_output_response`.

    The default is the paper's scenario: the composite LMI-SMC + LMI-SFC controller on the
    default arm, theta1(0) = 0.05 rad and everything else zero, the reference of eqs.
    (42)-(43), the disturbance of design notes section 3, 10 s at 1 kHz output.

    Parameters
    ----------
    controller : str
        One of `CONTROLLERS`.
    T : float
        Duration (s).
    params : TLFMParams, optional
    n_modes : int or tuple
    dt : float
        Output interval (s).
    gains : Gains, optional
        Default `design_gains(arm, controller)`.
    theta0 : array_like, shape (2,), optional
        Initial joint angles (rad); default (0.05, 0).
    disturbance, saturate, trajectory, phi
        See `closed_loop`.
    method : str
        solve_ivp method; an implicit one ("Radau", "BDF") for this stiff loop.
    rtol : float
    atol : float or array, optional
        Default: 1e-7 on the joint angles (rad) and rates (rad/s), 1e-9 on the modal
        coordinates (m) and rates (m/s). With rtol = 2e-4 the default run stays within
        1.1e-8 rad and 7.4e-9 m of Radau at rtol = 1e-9, atol = 1e-12 (measured; the
        tests hold it to 1e-6 rad and 1e-7 m against rtol = 1e-8, atol = 1e-11).
    ordered : bool
        Use `OrderedInterconnect` (same signals, fewer evaluations).

    Returns
    -------
    control.TimeResponseData
        Outputs ``theta[i], dtheta[i], theta_d[i], eta[j], deta[j], tip[i], s[i],
        tau_s[i], tau_f[i], tau[i]`` (and ``d[i]``), states q, q'.

    Raises
    ------
    SimulationDiverged
        When a signal leaves its plausible range or the integrator fails, with the time
        and the signal.

    Examples
    --------
    >>> r = simulate(T=0.05)
    >>> r.outputs.shape[1], r.output_labels[:2]
    (51, ['theta[0]', 'theta[1]'])
    """
    if controller not in CONTROLLERS:
        raise ValueError(f"controller must be one of {CONTROLLERS}, got {controller!r}")
    if not np.isfinite(T) or T <= 0:
        raise ValueError(f"T must be positive and finite, got {T!r}")
    if not np.isfinite(dt) or dt <= 0 or dt > T:
        raise ValueError(f"dt must be positive and at most T, got {dt!r}")
    arm = TLFM(TLFMParams() if params is None else params, n_modes)
    gains = design_gains(arm, controller) if gains is None else gains
    options = dict(controller=controller, disturbance=disturbance, saturate=saturate,
                   trajectory=trajectory, phi=phi)
    system = closed_loop(arm, gains, ordered=ordered, **options)
    fused = FusedClosedLoop(arm, gains, **options)
    x0 = np.zeros(2 * arm.n_dof)
    x0[:2] = (PAPER_INITIAL_ANGLE, 0.0) if theta0 is None else theta0
    if atol is None:
        atol = np.full(2 * arm.n_dof, 1e-9)
        atol[[0, 1, arm.n_dof, arm.n_dof + 1]] = 1e-7
    watch = _DivergenceWatch(arm)
    steps = int(round(T / dt))
    timepts = np.linspace(0.0, steps * dt, steps + 1)
    kwargs = dict(method=method, rtol=rtol, atol=atol, events=watch)
    if method in ("Radau", "BDF", "LSODA"):
        kwargs["jac"] = fused.jacobian
    try:
        # The loop has no external input: a two-point input grid spares python-control's
        # input interpolation a search over the 10,001 output times on every call.
        # BLAS is held to one thread: the run's matrices are far too small to gain from
        # threads, and a thread count changes round-off, which the adaptive step control
        # turns into differences of ~1e-5 between otherwise identical runs (say, on a
        # process pool and on a Dask worker, which sets its own thread count).
        with threadpool_limits(limits=1, user_api="blas"):
            response = ct.input_output_response(system, [0.0, timepts[-1]], 0, x0,
                                                evaluation_times=timepts,
                                                solve_ivp_kwargs=kwargs)
    except RuntimeError as error:
        raise SimulationDiverged(
            f"the integrator failed near t = {watch.last_time:.4f} s: {error}",
            watch.last_time, "integrator") from error
    if response.time[-1] < timepts[-1] - 0.5 * dt:
        t = watch.time if watch.time is not None else watch.last_time
        raise SimulationDiverged(
            f"simulation of {controller!r} diverged at t = {t:.4f} s: {watch.signal} left "
            f"its range (|theta| < 2 pi rad, |dtheta| < 100 rad/s, |tip| < 0.2 l)",
            t, watch.signal)
    return response


def linearize(arm, gains, theta=(np.pi / 4, np.pi / 6), *, controller="composite",
              disturbance=False, **options):
    """Linearise the full interconnected closed loop at rest at a configuration.

    Uses python-control's `linearize` on `closed_loop` with a reference held at `theta`
    (`ConstantReference`), at the state with those joint angles, no deflection and no
    motion: an equilibrium of the loop, whatever the configuration. The disturbance is
    left out by default: the paper's d depends on the state (d_i ~ 0.1 pi sin(pi theta_i)
    theta_i' at rest), so including it changes the linearised loop.

    Parameters
    ----------
    arm : TLFM
    gains : Gains
    theta : array_like, shape (2,)
        Joint angles (rad); default the paper's final configuration.
    controller : str
    disturbance : bool
    **options
        Passed to `closed_loop` (not ``trajectory``).

    Returns
    -------
    control.StateSpace
        States q, q'; outputs those of `closed_loop`.

    Examples
    --------
    >>> from tlfmctl import TLFM
    >>> arm = TLFM()
    >>> lin = linearize(arm, design_gains(arm))
    >>> bool(np.all(lin.poles().real < 0))
    True
    """
    system = closed_loop(arm, gains, controller=controller, disturbance=disturbance,
                         trajectory=ConstantReference(theta), **options)
    x0 = np.zeros(2 * arm.n_dof)
    x0[:2] = theta
    return system.linearize(x0, [], t=0.0)


def loop_at_plant_input(arm, gains, theta=(np.pi / 4, np.pi / 6), *, controller="composite",
                        phi=1.0):
    """The composite loop broken at the plant input and linearised at rest at theta.

    The connection tau <- tau_s + tau_f is cut: the plant takes an external torque
    ``tau_in[i]`` and the controllers' sum is an output. Linearised with python-control's
    `linearize` at joint angles theta, no deflection, the reference held there
    (`ConstantReference`), the transfer from tau_in to the controllers' torque is -L(s):
    L in the negative-feedback convention of `tlfmctl.analysis.loop_margins`. Without
    the disturbance, as in `linearize`.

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
    blocks = _blocks(arm, gains, controller, False, False, ConstantReference(theta), phi)
    connections = _controller_connections()
    system = ct.interconnect(list(blocks.values()), connections=connections,
                             inplist=["arm.tau"], inputs=_names("tau_in", 2),
                             outlist=[[f"smc.tau_s[{i}]", f"sfc.tau_f[{i}]"]
                                      for i in range(2)],
                             outputs=_names("tau_c", 2), ignore_inputs=["arm.d[0]", "arm.d[1]"],
                             ignore_outputs=["arm.tip[0]", "arm.tip[1]", "smc.s[0]", "smc.s[1]"],
                             states=plant_labels(arm), name="open_loop")
    x0 = np.zeros(2 * arm.n_dof)
    x0[:2] = theta
    lin = system.linearize(x0, np.zeros(2), t=0.0)
    return ct.ss(lin.A, lin.B, -lin.C, -lin.D, inputs=_names("tau_in", 2),
                 outputs=_names("tau_c", 2), states=plant_labels(arm), name="L")
