"""The controllers by name: how each one's gains are designed and which blocks it puts in
the loop.

Every controller of the toolbox is a `ControllerSpec` in `CONTROLLERS`: a gain design
(arm -> `Gains`, from `tlfmctl.lmi` on the subsystems of `tlfmctl.perturbation`), a slow
block (the law on the joints) and a fast block (the law on the flexible modes, or none).
`lmi_gains` (the first stage of `tlfmctl.closedloop.design_gains`),
`tlfmctl.closedloop.closed_loop` and `tlfmctl.closedloop.simulate` look
controllers up here and nowhere else, so a new controller is one `register_controller`
call. Wiring and simulation are downstream, in `tlfmctl.closedloop`.

The constants of the paper's design (alpha of eq. 27, rho of eq. 34) and of the default
fast design (decay rate, design grid, modal damping kept) live here too.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import control as ct
import numpy as np

from . import lmi
from .controllers import (computed_torque_system, fast_controller_system, reaching_law_system,
                          smc_system)
from .model import TLFM
from .params import check_bool, check_instance, check_positive, check_real
from .perturbation import epsilon, fast_matrices

__all__ = ["PAPER_ALPHA", "PAPER_RHO", "FAST_DECAY", "FAST_DAMPING", "FAST_DESIGN_MODES",
           "FAST_DESIGN_POINTS", "REACHING_RATE", "REACHING_STEP", "REACHING_EPS",
           "digital_reaching_law", "fast_design_grid", "Gains", "ControllerSpec",
           "CONTROLLERS", "controller_spec", "register_controller", "lmi_gains",
           "embed_fast_gain", "fast_decay"]

PAPER_ALPHA = 1 / (2 * 11.8095)
"""alpha of eq. (27) for which the default objective gives the paper's lambda = 11.8095 I."""

PAPER_RHO = 10.0
"""Switching gain rho_1 = rho_2 = 10 N m of the paper's simulation."""

FAST_DECAY = 0.2
"""Decay rate of the default LMI-SFC design, on the fast time scale (real time:
0.2 / sqrt(epsilon) = 1.6 1/s on the default arm)."""

FAST_DAMPING = True
"""Design the fast gains on (15) with the arm's modal damping kept. Without it the third
flexible mode, which the joint torques barely reach (PBH ~ 7e-7), sits on the imaginary
axis and any decay rate must be bought from it with a large gain."""

FAST_DESIGN_MODES = 2
"""Modes per link the fast gains are designed on. An arm modelled with more has its fast
gain designed on the Galerkin truncation to the first two modes of each link (the same
assumed-mode shapes), zero on the others, which are left to their structural damping: on
the default arm the torques reach the third modes about 1e-4 times as well as the first
(`tlfmctl.lmi.designs._modal_reach`), so moving them would take gains 1e4 times larger, and the
singular-perturbation split the fast design rests on is weakest there. `lmi_gains`
checks the fast closed loop of the whole arm over the design grid, and
`tlfmctl.closedloop.design_gains` the whole linearised loop, before returning."""

FAST_DESIGN_POINTS = 10
"""Elbow angles of the robust fast design, evenly spaced over [0, joint limit]."""

REACHING_RATE = 50.0
"""Largest reaching rate q of a digital sliding-mode law (1/s): about the paper's SMC's
rate on joint 1's slow model (rho / phi / M_s,11 ~ 30-60 1/s)."""

REACHING_STEP = 0.25
"""Largest q T of a digital sliding-mode law: Gao's reaching law needs 0 < q T < 1; a
quarter keeps the sampled reaching monotone with margin."""

REACHING_EPS = 1.0
"""eps of the digital reaching law (rad/s^2): the constant part of the reaching law, which
rejects a bounded disturbance; the paper's 0.1 N m on the rig's slow inertias is at most
about 0.1 / 0.02 = 5 rad/s^2 on joint 2 and 0.4 rad/s^2 on joint 1, and the linear part
q s takes what eps does not."""


def digital_reaching_law(sample_time):
    """(q, eps, boundary) of the digital sliding-mode law at sample time T:
    q = min(`REACHING_RATE`, `REACHING_STEP` / T), eps = `REACHING_EPS` and the boundary
    layer eps / q (so that sat's slope inside it, eps / boundary, equals q: the linear
    gain near s = 0 is 2 q, and q T stays within Gao's 0 < q T < 1).

    Examples
    --------
    >>> digital_reaching_law(0.002)
    (50.0, 1.0, 0.02)
    >>> digital_reaching_law(0.01)[0]
    25.0
    """
    ts = check_positive("sample_time", sample_time, "s")
    rate = min(REACHING_RATE, REACHING_STEP / ts)
    return rate, REACHING_EPS, REACHING_EPS / rate


def fast_design_grid(arm, points=FAST_DESIGN_POINTS):
    """Elbow angles (rad) of the robust fast design: [0, theta2 limit] of the arm.

    A_f and B_f depend on cos(theta2) only, so [0, limit] covers [-limit, limit].

    Examples
    --------
    >>> np.degrees(fast_design_grid(TLFM(), 4)).round(1)
    array([ 0., 30., 60., 90.])
    """
    check_instance("arm", arm, TLFM)
    return np.linspace(0.0, arm.params.joint_limit[1], int(points))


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
        Fast gain of eq. (37) on the fast time scale, None without a fast loop.
    kp, kd : ndarray or None
        Computed-torque gains (computed_torque only).
    results : dict
        The `tlfmctl.lmi.GainResult` of each design, by name ("lambda", "k").
    controller : str
        The controller they were designed for ("" when built by hand).
    design_modes : tuple of int or None
        Modes per link the fast gain was designed on, when fewer than the arm's
        (`FAST_DESIGN_MODES`); k is zero on the others.
    sample_time : float or None
        The sample time of a digital design (s); None for the continuous design.
    reaching : tuple of float or None
        (q, eps, boundary) of the digital sliding-mode law (`digital_reaching_law`);
        with it the slow law is `reaching_law_system` instead of eq. (34).
    integral : ndarray, shape (2, 2), or None
        lambda_I (1/s^2) of the digital reaching law's integral action: the sliding
        variable s = e' + lambda e + lambda_I z, z the sum of T e over the past samples
        (a state of the digital law), so that a joint held off its reference by a torque
        the model leaves out (Coulomb friction) is driven back to it; None without
        (``design_gains(..., integral=True)``).
    design_model : str or None
        The `tlfmctl.TLFM.fingerprint` of the arm they were designed on, its Coulomb
        friction left out (`tlfmctl.TLFM.without_coulomb`; None when built by hand);
        `check_model` refuses a digital run on another arm.
    """

    lam: np.ndarray
    rho: float
    k: np.ndarray | None = None
    kp: np.ndarray | None = None
    kd: np.ndarray | None = None
    results: dict = field(default_factory=dict)
    controller: str = ""
    design_modes: tuple | None = None
    sample_time: float | None = None
    reaching: tuple | None = None
    design_model: str | None = None
    integral: np.ndarray | None = None

    _FIELDS = ("controller", "sample_time", "lam", "rho", "k", "kp", "kd", "reaching",
               "design_modes", "design_model", "integral")

    def check_model(self, arm, remodel=False):
        """Refuse to run a digital design on another design model than its own (its
        reaching rate and refined fast gain are tuned to that arm's sampled loop): a
        ValueError that says so, unless `remodel` (the controller's model changed on
        purpose). A plant the controller does not know goes in as ``plant=``, not as the
        arm. Continuous designs, and gains that carry no model (built by hand, or read
        from a gains file that has none), run on any arm. An arm's Coulomb friction is
        not part of its design model (`tlfmctl.TLFM.without_coulomb`): gains designed on
        an arm run on it with or without that friction.

        Examples
        --------
        >>> from tlfmctl import TLFM, TLFMParams
        >>> g = Gains(np.eye(2), 10.0, sample_time=0.002, design_model=TLFM().fingerprint)
        >>> g.check_model(TLFM(TLFMParams(payload_mass=0.5)))
        Traceback (most recent call last):
            ...
        ValueError: gains were designed on another arm (design model ...
        """
        own = self.design_model
        if (own is None or self.sample_time is None or remodel
                or own in (arm.fingerprint, arm.without_coulomb().fingerprint)):
            return
        name = self.controller or "composite"
        raise ValueError(f"gains were designed on another arm (design model {own}, this "
                         f"arm {arm.fingerprint}, n_modes={arm.n_modes}): design them on "
                         f"it (design_gains(arm, {name!r}, sample_time={self.sample_time:g}"
                         "), run the arm they were designed on with this one as plant=, "
                         "or pass remodel=True to change the controller's model on "
                         "purpose")

    def check_sample_time(self, sample_time, resample=False):
        """Refuse to run a digital design at another sample time than its own (its reaching
        rate and fast gain are tuned to it), or in a continuous run (`sample_time` None): a
        ValueError that names both, unless `resample` (running a design at other sample
        times on purpose, as `tlfmctl.studies.max_stable_sample_time` does). Continuous
        designs (no ``sample_time``) run at any sample time.

        Examples
        --------
        >>> Gains(np.eye(2), 10.0, sample_time=0.002).check_sample_time(0.004)
        Traceback (most recent call last):
            ...
        ValueError: gains were designed for sample_time = 0.002 s, not 0.004 s: ...
        """
        own = self.sample_time
        name = self.controller or "composite"
        if own is not None and sample_time is None:
            raise ValueError(f"gains were designed for sample_time = {own:g} s (a digital "
                             f"design): run them with sample_time={own:g}, or design "
                             f"continuous gains (design_gains(arm, {name!r}))")
        if own is None or resample or abs(own - sample_time) <= 1e-9 * sample_time:
            return
        raise ValueError(f"gains were designed for sample_time = {own:g} s, not "
                         f"{sample_time:g} s: design them for it (design_gains(arm, "
                         f"{name!r}, sample_time={sample_time:g})), or pass resample=True to "
                         "run them at another sample time on purpose (as "
                         "max_stable_sample_time does)")

    def to_dict(self):
        """The gains as plain JSON values (arrays as nested lists); ``results`` (the
        designs' solver records) is left out, its ``"delay"`` flag kept. `from_dict`
        gives them back exactly (floats written by ``json`` round-trip).

        Examples
        --------
        >>> g = Gains(lam=np.eye(2), rho=10.0, k=np.ones((2, 8)), controller="composite")
        >>> back = Gains.from_dict(g.to_dict())
        >>> np.array_equal(back.k, g.k), back.rho, back.controller
        (True, 10.0, 'composite')
        """
        out = {}
        for name in self._FIELDS:
            value = getattr(self, name)
            out[name] = (np.asarray(value, dtype=float).tolist()
                         if isinstance(value, np.ndarray) else
                         list(value) if isinstance(value, tuple) else value)
        out["designed_for_delay"] = bool(self.results.get("delay", False))
        return out

    @classmethod
    def from_dict(cls, data):
        """Gains from `to_dict`'s values, or a clear error naming what is missing."""
        if not isinstance(data, dict):
            raise ValueError(f"data must be a dict of Gains.to_dict, got "
                             f"{type(data).__name__}")
        missing = [name for name in ("lam", "rho") if name not in data]
        unknown = sorted(set(data) - set(cls._FIELDS) - {"designed_for_delay"})
        if missing or unknown:
            raise ValueError(f"data is not a Gains record: missing {missing}, unknown "
                             f"{unknown}")

        def array(name, shape=None):
            value = data.get(name)
            if value is None:
                return None
            value = np.array(value, dtype=float)
            if shape is not None and value.shape != shape:
                raise ValueError(f"data[{name!r}] must have shape {shape}, got "
                                 f"{value.shape}")
            return value

        reaching, modes = data.get("reaching"), data.get("design_modes")
        model = data.get("design_model")
        gains = cls(lam=array("lam", (2, 2)), rho=float(data["rho"]), k=array("k"),
                    kp=array("kp"), kd=array("kd"), controller=str(data.get("controller")
                                                              or ""),
                    design_modes=None if modes is None else tuple(int(m) for m in modes),
                    sample_time=(None if data.get("sample_time") is None
                                 else float(data["sample_time"])),
                    reaching=None if reaching is None else tuple(float(v) for v in reaching),
                    design_model=None if model is None else str(model),
                    integral=array("integral", (2, 2)))
        if gains.k is not None and (gains.k.ndim != 2 or gains.k.shape[0] != 2):
            raise ValueError(f"data['k'] must have shape (2, n), got {gains.k.shape}")
        if data.get("designed_for_delay"):
            gains.results["delay"] = True
        return gains


@dataclass(frozen=True)
class ControllerSpec:
    """A controller by name: its gain design and the blocks it puts in the loop.

    Attributes
    ----------
    name : str
    description : str
        One line, for tables and error messages.
    design : callable
        ``design(arm, gains, solver) -> Gains``: completes `gains` (which holds lambda
        and rho, designed for every controller) with what this controller needs, solving
        any LMI with `solver`.
    slow_block : callable
        ``slow_block(arm, gains, phi, name) -> NonlinearIOSystem`` with the inputs of
        `tlfmctl.controllers.smc_system` and outputs ``tau_s[i]``, ``s[i]``.
    fast_block : callable or None
        ``fast_block(arm, gains, name) -> NonlinearIOSystem`` with the inputs of
        `tlfmctl.controllers.fast_controller_system` and outputs ``tau_f[i]``; None for
        a controller without a fast loop (the loop then carries tau_f = 0).
    sampled_design : bool
        In a digital design, refine the fast gain on the whole sampled loop
        (`tlfmctl.closedloop.sampled_fast_gain`, from `design` 's gain) after choosing the
        reaching rate for the slow law alone; otherwise the reaching rate is chosen with
        `design` 's gain in the loop. In a continuous design, refine it on the whole
        continuous loop (`tlfmctl.closedloop.continuous_fast_gain`).
    reaching_law : bool
        In a digital design the slow law is Gao's discrete reaching law
        (`digital_reaching_law` into ``Gains.reaching``; the slow block must read it,
        as the SMC's does).
    slow_kernel, fast_kernel : str or None
        The array kernel of the batched engine (`tlfmctl.laws.DigitalLawBatch`) that
        computes the same law as the blocks: slow ``"sliding"`` (eq. 34, or Gao's
        reaching law when ``Gains.reaching`` is set) or ``"computed_torque"``, fast
        ``"state_feedback"`` (eq. 37). None (a block of one's own): the engine has no
        kernel for it, and such a controller runs through `simulate` alone.
    """

    name: str
    description: str
    design: Callable
    slow_block: Callable
    fast_block: Callable | None
    sampled_design: bool = False
    reaching_law: bool = False
    slow_kernel: str | None = None
    fast_kernel: str | None = None


def _no_fast_design(arm, gains, solver):
    return gains


def _fast_plant(arm, theta2, sample_time):
    """(A_f, B_f) of the damped fast subsystem at theta2: on the fast time scale, or with
    a sample time its zero-order-hold discretisation on real time (`control.sample_system`;
    the state x_f is the same, so the gain applies to the same signals)."""
    if sample_time is None:
        return fast_matrices(arm, theta2, damping=FAST_DAMPING)
    a, b = fast_matrices(arm, theta2, "real", damping=FAST_DAMPING)
    sampled = ct.sample_system(ct.ss(a, b, np.eye(a.shape[0]), 0), sample_time, "zoh")
    return sampled.A, sampled.B


def _real_decay(arm):
    """FAST_DECAY in real time (1/s)."""
    return FAST_DECAY / np.sqrt(epsilon(arm))


def fast_decay(plants, k=None, sample_time=None):
    """The slowest decay rate of the fast subsystems `plants` ((A_f, B_f) pairs) under
    tau_f = -k x_f, or alone (k None): min over the plants of -max Re(eig) (the fast
    time scale), or with a sample time -log(max abs(z)) / T (1/s, real time). What the
    LMI-SFC's decay target is measured against: the plant's own decay (its modal
    damping) and the one the gain gives (issue 22; the composite's ``gains.results["k"]``
    carries both, ``variables["open_loop_decay"]`` and ``["closed_loop_decay"]``).

    Examples
    --------
    >>> a, b = np.array([[0.0, 1.0], [-4.0, -0.4]]), np.array([[0.0], [1.0]])
    >>> round(fast_decay([(a, b)]), 3), round(fast_decay([(a, b)], np.array([[0.0, 2.0]])), 3)
    (0.2, 1.2)
    """
    rates = []
    for a, b in plants:
        poles = np.linalg.eigvals(a if k is None else a - b @ k)
        rates.append(-float(poles.real.max()) if sample_time is None else
                     -float(np.log(np.abs(poles).max())) / sample_time)
    return min(rates)


def _composite_design(arm, gains, solver):
    ts = gains.sample_time
    plants = [_fast_plant(arm, t, ts) for t in fast_design_grid(arm)]
    decay = FAST_DECAY if ts is None else _real_decay(arm)
    res = lmi.robust_state_feedback(plants, dt=ts, decay=decay, objective="min_gain",
                                    solver=solver)
    res.variables["open_loop_decay"] = fast_decay(plants, sample_time=ts)
    res.variables["closed_loop_decay"] = fast_decay(plants, res.gain, ts)
    gains.k, gains.results["k"] = res.gain, res
    return gains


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


def _pole_placement_design(arm, gains, solver):
    ts = gains.sample_time
    poles = _fast_poles_baseline(arm)
    if ts is not None:  # the same poles in real time, mapped by z = exp(s T)
        poles = np.exp(poles / np.sqrt(epsilon(arm)) * ts)
    res = lmi.place_gain(*_fast_plant(arm, 0.0, ts), poles)
    gains.k, gains.results["k"] = res.gain, res
    return gains


def _lqr_design(arm, gains, solver):
    res = lmi.lqr_gain(*_fast_plant(arm, 0.0, gains.sample_time), dt=gains.sample_time)
    gains.k, gains.results["k"] = res.gain, res
    return gains


def _computed_torque_design(arm, gains, solver):
    gains.kp = gains.lam @ gains.lam
    gains.kd = 2 * gains.lam
    return gains


def _smc_block(arm, gains, phi, name):
    if gains.reaching is not None:
        return reaching_law_system(arm, gains.lam, *gains.reaching, name=name)
    return smc_system(arm, gains.lam, gains.rho, phi, name=name)


def _computed_torque_block(arm, gains, phi, name):
    return computed_torque_system(arm, gains.kp, gains.kd, lam=gains.lam, name=name)


def _sfc_block(arm, gains, name):
    if gains.k is None:
        raise ValueError(f"this controller needs a fast gain, but gains.k is None (gains "
                         f"designed for {gains.controller or 'another controller'!r})")
    return fast_controller_system(arm, gains.k, name=name)


CONTROLLERS: dict = {}
"""Every controller the toolbox knows, name -> `ControllerSpec` (iterating gives names)."""


def register_controller(spec, *, replace=False):
    """Add a controller to `CONTROLLERS`, so that `tlfmctl.design_gains`, `closed_loop`
    and `simulate` know it by name.

    Parameters
    ----------
    spec : ControllerSpec
    replace : bool
        Allow replacing a controller of the same name.

    Examples
    --------
    >>> spec = controller_spec("rigid_only")
    >>> register_controller(spec, replace=True) is spec
    True
    """
    if not isinstance(spec, ControllerSpec):
        raise ValueError(f"spec must be a ControllerSpec, got {type(spec).__name__}")
    if not isinstance(spec.name, str) or not spec.name.isidentifier():
        raise ValueError(f"spec.name must be an identifier, got {spec.name!r}")
    if spec.name in CONTROLLERS and not check_bool("replace", replace):
        raise ValueError(f"controller {spec.name!r} is already registered; pass "
                         "replace=True to replace it")
    CONTROLLERS[spec.name] = spec
    return spec


def controller_spec(controller):
    """The `ControllerSpec` of a controller name, or a ValueError listing the known ones.

    Examples
    --------
    >>> controller_spec("composite").fast_block is not None
    True
    >>> controller_spec("pid")
    Traceback (most recent call last):
    ...
    ValueError: controller must be one of ['composite', 'rigid_only', 'computed_torque', 'pole_placement', 'lqr'], got 'pid'
    """
    spec = CONTROLLERS.get(controller) if isinstance(controller, str) else None
    if spec is None:
        raise ValueError(f"controller must be one of {list(CONTROLLERS)}, got {controller!r}")
    return spec


for _spec in (
        ControllerSpec("composite", "LMI-SMC (34) + robust LMI-SFC (38), the paper's design",
                       _composite_design, _smc_block, _sfc_block, sampled_design=True,
                       reaching_law=True, slow_kernel="sliding", fast_kernel="state_feedback"),
        ControllerSpec("rigid_only", "LMI-SMC (34) alone, tau_f = 0",
                       _no_fast_design, _smc_block, None, reaching_law=True,
                       slow_kernel="sliding"),
        ControllerSpec("computed_torque", "computed-torque PD on the slow subsystem, "
                       "kp = lambda^2, kd = 2 lambda, tau_f = 0",
                       _computed_torque_design, _computed_torque_block, None,
                       slow_kernel="computed_torque"),
        ControllerSpec("pole_placement", "LMI-SMC + fast gain by pole placement at theta2 = 0",
                       _pole_placement_design, _smc_block, _sfc_block, reaching_law=True,
                       slow_kernel="sliding", fast_kernel="state_feedback"),
        ControllerSpec("lqr", "LMI-SMC + fast gain by LQR at theta2 = 0 (identity weights)",
                       _lqr_design, _smc_block, _sfc_block, reaching_law=True,
                       slow_kernel="sliding", fast_kernel="state_feedback")):
    register_controller(_spec)


def lmi_gains(arm, controller="composite", *, alpha=PAPER_ALPHA, rho=PAPER_RHO,
              solver="clarabel", sample_time=None):
    """The first stage of a design by name on `arm`: the gains the LMIs and baselines
    give, before the steps that need the loop (`tlfmctl.closedloop.design_gains` takes
    these, chooses the digital reaching rate on the sampled loop and refines the
    composite's fast gain; use that one, ``tlfmctl.design_gains``, for a design).

    - lambda from `lmi.sliding_surface(alpha)` (default objective) for every controller.
    - composite: k from `lmi.robust_state_feedback` over `fast_design_grid(arm)` with
      decay `FAST_DECAY` and minimum gain, on the fast subsystem with its modal damping
      (`FAST_DAMPING`): one gain proven to stabilise the fast subsystem over the
      workspace, with the least gain bound the LMI certifies (not the least gain that
      reaches the decay: see `lmi.robust_state_feedback`). Its result says what the gain
      buys over the plant: ``variables["open_loop_decay"]``, the fast subsystem's own
      slowest decay over the grid (its modal damping), and ``["closed_loop_decay"]``,
      the gain's (`fast_decay`); on the datasheet arm 0.147 -> 0.739 on the fast time
      scale against the target 0.2, on the identified arm's model 0.137 -> 0.965. Where
      the plant alone met the target (the arm fitted before 2026-12-21's stepper fix,
      modal damping 0.044) the minimum-gain LMI returned ||k|| = 5e-10: the two decays
      side by side say so.
    - pole_placement: `lmi.place_gain` at theta2 = 0 to the poles that keep the
      open-loop frequencies and reach the same decay; lqr: `lmi.lqr_gain` at theta2 = 0
      with identity weights.
    - computed_torque: kp = lambda^2, kd = 2 lambda (critically damped at the sliding
      surface's rate), no fast gain.
    - rigid_only: lambda only (the SMC alone).
    - With ``sample_time`` T, the digital design of the same controller: the SMC's
      reaching law becomes Gao's discrete one (`digital_reaching_law`,
      `controllers.reaching_law_system`), and the fast gains are designed on the
      zero-order-hold discretisation of the real-time fast subsystem: the LMI-SFC with
      the discrete-time LMI (`lmi.robust_state_feedback(dt=T)`, poles in
      abs(z) < exp(-FAST_DECAY / sqrt(epsilon) T), the same decay in real time, over the
      same grid), pole placement at the continuous targets mapped by z = exp(s T), LQR by
      `control.dlqr`. computed_torque keeps its gains. (The composite's fast gain is
      then refined on the whole sampled loop by `tlfmctl.closedloop.design_gains`, which
      needs the loop: ``ControllerSpec.sampled_design``; without ``sample_time`` it is
      refined on the whole continuous loop, `tlfmctl.closedloop.continuous_fast_gain`.)
    - An arm with more than `FAST_DESIGN_MODES` modes per link has its fast gain designed
      on the first `FAST_DESIGN_MODES` of each link and zero on the others
      (``Gains.design_modes``), checked on the whole arm's fast subsystem.

    Parameters
    ----------
    arm : TLFM
        The controller's design model.
    controller : str
        A name of `CONTROLLERS`.
    alpha : float
        alpha of eq. (27).
    rho : float
        Switching gain (N m).
    solver : {"clarabel", "cvxopt"}
    sample_time : float, optional
        The digital design for this sample time (s).

    Returns
    -------
    Gains

    Examples
    --------
    >>> lmi_gains(TLFM(), sample_time=0.002).reaching   # before the sampled-loop scan
    (50.0, 1.0, 0.02)
    >>> g = lmi_gains(TLFM(), "rigid_only")
    >>> g.lam.round(4), g.k
    (array([[11.8095,  0.    ],
           [ 0.    , 11.8095]]), None)
    """
    spec = controller_spec(controller)
    check_instance("arm", arm, TLFM)
    rho = check_real("rho", rho)
    if rho < 0:
        raise ValueError(f"rho must be non-negative, got {rho!r}")
    surface = lmi.sliding_surface(alpha, solver=solver)
    gains = Gains(lam=surface.gain, rho=rho, results={"lambda": surface},
                  controller=spec.name, design_model=arm.without_coulomb().fingerprint)
    if sample_time is not None:
        if spec.reaching_law:
            gains.reaching = digital_reaching_law(sample_time)
        gains.sample_time = float(sample_time)
    design_modes = tuple(min(n, FAST_DESIGN_MODES) for n in arm.n_modes)
    if spec.fast_block is None or design_modes == arm.n_modes:
        return spec.design(arm, gains, solver)
    gains = spec.design(TLFM(arm.params, design_modes), gains, solver)
    if gains.k is None:
        return gains
    gains.k = embed_fast_gain(gains.k, design_modes, arm.n_modes)
    gains.design_modes = design_modes
    ts = gains.sample_time
    if ts is None:
        worst, where = max((float(np.linalg.eigvals(a - b @ gains.k).real.max()), t)
                           for t in fast_design_grid(arm)
                           for a, b in [_fast_plant(arm, t, None)])
    else:  # abs(z) < 1, written as a real part: log abs(z) / T
        worst, where = max((float(np.log(np.abs(np.linalg.eigvals(a - b @ gains.k)).max()))
                            / ts, t) for t in fast_design_grid(arm)
                           for a, b in [_fast_plant(arm, t, ts)])
    if not worst < 0:
        raise lmi.LMISolverError(
            f"the fast gain of {spec.name!r}, designed on {design_modes} modes per link, "
            f"does not stabilise the fast subsystem of the arm's {arm.n_modes} modes: "
            f"pole at real part {worst:.3g} at theta2 = {where:.3g} rad")
    return gains


def embed_fast_gain(k, design_modes, n_modes):
    """A fast gain on the fast state of `design_modes` per link (eta then eta', link 1's
    modes then link 2's) as one on `n_modes` per link, zero on the extra modes."""
    (d1, d2), (n1, n2) = design_modes, n_modes
    eta = list(range(d1)) + [n1 + j for j in range(d2)]
    columns = eta + [n1 + n2 + i for i in eta]
    full = np.zeros((k.shape[0], 2 * (n1 + n2)))
    full[:, columns] = k
    return full
