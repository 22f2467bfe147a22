"""The batched sampled-data engine: B digital closed loops advanced together.

A rig-world question (is this design stable on 1,000 plants it does not know? where is
the trade-off front?) needs many runs of one loop. Here the loop advances B members at
once:

- `ArmBatch` (from `tlfmctl.stepping`) stacks the model tables of B arms of one mode
  count (each with its own parameters); between samples `held_batch_stepper` advances
  them all by a chunk of RK4 or ROS2 sub-steps in one call of the compiled kernels
  (`tlfmctl._kernels`), which a single run (`simulate(sample_time=...)`) and
  `tlfmctl.rig.replay` take too, as a batch of one;
- `DigitalLawBatch` is the digital state-feedback law of a controller of `CONTROLLERS`
  (its sliding-mode or computed-torque slow law, its fast gain, the rate filter, the
  computation delay) as one array kernel over the members, each with its own design
  model and gains;
- `sampled_batch_response` runs them: the same zero-order hold, saturation (torque or
  current), disturbance, sub-steps (`tlfmctl.stepping`'s rules) and divergence watch as
  `tlfmctl.closedloop.simulate`. A member that diverges is stopped and reported, the
  others go on. Each member's plant is stepped bit for bit as in its single run; the
  law's batched matrix products sum in another order than the single controller's, so
  a member's result is its single run's to round-off (the tests hold it to 1e-9
  relative).

What it does not do yet: output feedback (the Kalman filter on the rig's sensors), a
controller system of one's own (say `tlfmctl.rig.quanser_lqr`), and a slow or fast law
registered by a user; those run through `simulate` one at a time.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from .closedloop import (DIVERGENCE_LIMITS, RATE_FILTER, LoopResponse, SimulationDiverged,
                         design_arm, design_gains, initial_angles, same_model)
from .controllers import (DISTURBANCE_AMPLITUDE, disturbance_system, modal_map,
                          paper_reference, signal_labels)
from .model import SMALL_DEFLECTION_RANGE, TLFM
from .params import check_bool, check_instance, check_positive, check_real
from .perturbation import epsilon, scaled_stiffness
from .registry import Gains, controller_spec
from .sensors import gauge_matrix
from .stepping import (ArmBatch, arms_of_one_count, held_batch_stepper, run_times,
                       sample_grid, sample_substeps, substep_plan)

__all__ = ["ArmBatch", "DigitalLawBatch", "BatchResponse", "held_batch_stepper",
           "sampled_batch_response", "sampled_runs"]


def _slow_kind(spec, gains):
    """How a controller's slow law enters the kernel: "sliding" (eq. 34), "reaching"
    (Gao's reaching law) or "computed_torque"; a user's block has no kernel."""
    if spec.slow_kernel == "sliding":
        return "sliding" if gains.reaching is None else "reaching"
    if spec.slow_kernel == "computed_torque":
        return "computed_torque"
    raise ValueError(f"controller {spec.name!r} has a slow law the batched engine has no "
                     "kernel for (a registered block of one's own): run it with simulate()")


class DigitalLawBatch:
    """The digital state-feedback law of a controller of `CONTROLLERS` for B members, as
    one array kernel: `tlfmctl.closedloop.digital_controller`'s law (state feedback),
    member b with its own design model and gains.

    Per member: s = e' + lambda e on the rates the law sees (filtered or not),
    tau_s = M_s (theta_d'' - G_1 e' - G_2 e - a(s)) + h_s + D_1 theta' - r(s) with
    (G_1, G_2, a, r) = (lambda, 0, 0, rho tanh(s / phi)) for eq. (34),
    (lambda, 0, q s + eps sat(s / boundary), 0) for the digital reaching law and
    (k_d, k_p, 0, 0) for computed torque; tau_f = k_1 delta-bar - k x_f measured
    (`tlfmctl.controllers.fast_controller_system`), zero without a fast loop.

    Parameters
    ----------
    designs : TLFM or sequence of TLFM
        The design models (one for all, or one per member; one mode count).
    gains : Gains or sequence of Gains
        One for all or one per member, all digital designs or all continuous ones.
    controller : str
        A name of `CONTROLLERS`.
    sample_time : float
    phi : float
        Boundary layer of eq. (34)'s tanh.
    delay : bool
        Each sample's torque applied one sample late.
    rate_filter : float or False, optional
        As in `digital_controller` (default `RATE_FILTER` for digital gains).
    size : int, optional
        B, when both designs and gains are one for all.
    remodel : bool
        Run digital gains on another design model than their own on purpose; without
        it that is a ValueError (`tlfmctl.registry.Gains.check_model`).
    """

    def __init__(self, designs, gains, controller="composite", sample_time=0.002, *,
                 phi=1.0, delay=False, rate_filter=None, size=None, remodel=False):
        spec = controller_spec(controller)
        remodel = check_bool("remodel", remodel)
        designs = arms_of_one_count("designs", designs)
        gains = tuple(gains) if isinstance(gains, (list, tuple)) else (gains,)
        for i, g in enumerate(gains):
            if not isinstance(g, Gains):
                raise ValueError(f"gains[{i}] must be a Gains (from design_gains), got "
                                 f"{type(g).__name__}")
        counts = {len(designs), len(gains), 1 if size is None else int(size)} - {1}
        if len(counts) > 1:
            raise ValueError(f"designs ({len(designs)}), gains ({len(gains)}) and size "
                             f"({size}) must agree on the number of members (or be one)")
        b = counts.pop() if counts else 1
        self.size = b
        self.sample_time = ts = check_positive("sample_time", sample_time, "s")
        self.delay = check_bool("delay", delay)
        if not np.isfinite(phi) or phi <= 0:
            raise ValueError(f"phi must be positive and finite, got {phi!r}")
        for g in gains:
            g.check_sample_time(ts)
        for i in range(b):
            gains[i % len(gains)].check_model(designs[i % len(designs)], remodel)
        digital = {g.sample_time is not None for g in gains}
        if len(digital) > 1:
            raise ValueError("gains mix digital and continuous designs: the rate filter "
                             "would differ between members")
        if rate_filter is None:
            rate_filter = RATE_FILTER if digital.pop() else False
        if rate_filter is not False:
            rate_filter = check_real("rate_filter", rate_filter)
            if rate_filter <= 0:
                raise ValueError(f"rate_filter must be a positive corner (Hz) or False, "
                                 f"got {rate_filter!r}")
        self.filtered = rate_filter is not False
        self._a = math.exp(-2 * math.pi * rate_filter * ts) if self.filtered else 0.0
        designs = designs * b if len(designs) == 1 else designs
        gains = gains * b if len(gains) == 1 else gains
        self.designs = designs
        n = self.n_dof = designs[0].n_dof
        m = self.n_flex = n - 2
        shape = (2, 2 * m)
        kinds = {_slow_kind(spec, g) for g in gains}
        if len(kinds) > 1:
            raise ValueError(f"gains mix slow laws {sorted(kinds)}")
        self.kind = kinds.pop()
        eye = np.eye(2)
        lam, g1, g2, rho, rate, eps_r, boundary = [], [], [], [], [], [], []
        k1, kmeas, n0, p, t, d1, ks = [], [], [], [], [], [], []
        terms = {}
        for i, (arm, g) in enumerate(zip(designs, gains)):
            lam_i = np.asarray(g.lam, dtype=float) * (eye if np.ndim(g.lam) == 0 else 1)
            lam.append(lam_i)
            if self.kind == "computed_torque":
                g1.append(np.asarray(g.kd, dtype=float) * np.ones((2, 2)) if np.ndim(g.kd) else
                          g.kd * eye)
                g2.append(np.asarray(g.kp, dtype=float) * np.ones((2, 2)) if np.ndim(g.kp) else
                          g.kp * eye)
            else:
                g1.append(lam_i)
                g2.append(np.zeros((2, 2)))
            rho.append(np.broadcast_to(g.rho, (2,)) if self.kind == "sliding" else np.zeros(2))
            q, e, bd = g.reaching if self.kind == "reaching" else (0.0, 0.0, 1.0)
            rate.append(q)
            eps_r.append(e)
            boundary.append(bd)
            fast = spec.fast_block is not None
            if fast and spec.fast_kernel != "state_feedback":
                raise ValueError(f"controller {spec.name!r} has a fast law the batched "
                                 "engine has no kernel for: run it with simulate()")
            if fast and g.k is None:
                raise ValueError(f"gains[{i}] has no fast gain (k is None) for "
                                 f"{spec.name!r}")
            k = np.zeros(shape) if not fast else np.asarray(getattr(g.k, "gain", g.k), float)
            if k.shape != shape:
                raise ValueError(f"gains[{i}] has a fast gain of shape {k.shape}; the design "
                                 f"model has n_modes={arm.n_modes} (shape {shape})")
            if id(arm) not in terms:      # each design model's terms once
                cols, pm, _ = arm.mass_matrix_terms()
                terms[id(arm)] = (epsilon(arm), cols[:, :2], pm[:, :2],
                                  arm.rest_bias_tensor()[:, :2, :2].reshape(n, 4),
                                  np.diag(arm.damping_matrix)[:2],
                                  np.diag(scaled_stiffness(arm)))
            ep, n0_i, p_i, t_i, d1_i, ks_i = terms[id(arm)]
            k1.append(k[:, :m])
            kmeas.append(np.hstack([k[:, :m] / ep, k[:, m:] / np.sqrt(ep)]))
            n0.append(n0_i)
            p.append(p_i)
            t.append(t_i)
            d1.append(d1_i)
            ks.append(ks_i)
        stack = np.stack
        self._lam, self._g1, self._g2 = stack(lam), stack(g1), stack(g2)
        self._rho, self._phi = stack(rho), float(phi)
        self._rate = np.array(rate)[:, None]
        self._eps = np.array(eps_r)[:, None]
        self._boundary = np.array(boundary)[:, None]
        self._k1, self._kmeas = stack(k1), stack(kmeas)
        self._n0, self._p, self._t = stack(n0), stack(p), stack(t)
        self._d1, self._ks = stack(d1), stack(ks)
        self.n_states = (2 if self.filtered else 0) + (8 if self.delay else 0)

    def initial_state(self):
        """The law's states at t = 0: filtered rates and (with delay) last outputs, zero."""
        return np.zeros((self.size, self.n_states))

    def law(self, xf, theta, dtheta, x_fast, ref):
        """(rates seen, [tau, tau_s, tau_f, s]) of every member: xf the filter states
        (B, 2), theta and dtheta (B, 2), x_fast = [eta; eta'] in the design model's modes
        (B, 2 m), ref the reference (theta_d, theta_d', theta_d'') each (2,) or (B, 2)."""
        r = self._a * xf + (1 - self._a) * dtheta if self.filtered else dtheta
        e = theta - ref[0]
        de = r - ref[1]
        s = de + _mv(self._lam, e)
        c, sn = np.cos(theta[:, 1:2, None]), np.sin(theta[:, 1:2])
        cols = self._n0 + c * self._p
        a, bb = r[:, 0:1], r[:, 1:2]
        h = sn * _mv(self._t, np.concatenate([a * a, a * bb, a * bb, bb * bb], axis=1))
        wanted = ref[2] - _mv(self._g1, de) - _mv(self._g2, e)
        wanted = wanted - (self._rate * s + self._eps * np.clip(s / self._boundary, -1, 1))
        tau_s = _mv(cols[:, :2], wanted) + h[:, :2] + self._d1 * r
        tau_s = tau_s - self._rho * np.tanh(s / self._phi)
        inner = _solve2(cols[:, :2], self._d1 * r + h[:, :2] - tau_s)
        dbar = (_mv(cols[:, 2:], inner) - h[:, 2:]) / self._ks
        tau_f = _mv(self._k1, dbar) - _mv(self._kmeas, x_fast)
        return r, np.concatenate([tau_s + tau_f, tau_s, tau_f, s], axis=1)

    def step(self, xc, theta, dtheta, x_fast, ref):
        """(outputs at this sample, next states), as the controller system's output and
        update functions."""
        xf = xc[:, :2] if self.filtered else None
        r, out = self.law(xf, theta, dtheta, x_fast, ref)
        parts = [r] if self.filtered else []
        if self.delay:
            parts.append(out)
            out = xc[:, -8:]
        return out, (np.concatenate(parts, axis=1) if parts else xc)


def _member_angles(theta0, b):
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


def _mv(a, v):
    """a[b] @ v[b] for every member."""
    return (a @ v[..., None])[..., 0]


def _solve2(m, v):
    """`tlfmctl.perturbation._solve2` over members: m (B, 2, 2), v (B, 2)."""
    det = m[:, 0, 0] * m[:, 1, 1] - m[:, 0, 1] * m[:, 1, 0]
    return np.stack([m[:, 1, 1] * v[:, 0] - m[:, 0, 1] * v[:, 1],
                     m[:, 0, 0] * v[:, 1] - m[:, 1, 0] * v[:, 0]], axis=1) / det[:, None]


@dataclasses.dataclass
class BatchResponse:
    """The runs of one batch, arrays with a leading member axis.

    Attributes
    ----------
    time : ndarray, shape (n_t,)
    outputs : ndarray, shape (B, n_outputs, n_t)
        ``output_labels`` in `simulate`'s order; a diverged member's columns after it
        stopped are NaN.
    states : ndarray, shape (B, 2 n_dof, n_t) or None
    output_labels, state_labels : list of str
    diverged : list of SimulationDiverged or None
        Per member: why and when it stopped, None for a member that ran to the end.
    sysname : str
    sample_time : float
    substeps : int
    samples : int
        Controller samples in the run (the last at t = T excluded).
    """

    time: np.ndarray
    outputs: np.ndarray
    states: np.ndarray | None
    output_labels: list
    state_labels: list
    diverged: list
    sysname: str
    sample_time: float
    substeps: int
    samples: int = 0

    @property
    def size(self):
        return self.outputs.shape[0]

    def response(self, i):
        """Member i as a `tlfmctl.closedloop.LoopResponse`, as `simulate` returns it (its
        modes and design model are `sampled_runs`' to fill in: the batch does not hold
        the arms); a diverged member raises its `SimulationDiverged`."""
        if self.diverged[i] is not None:
            raise self.diverged[i]
        states = None if self.states is None else self.states[i]
        return LoopResponse(self.time, self.outputs[i], states,
                            output_labels=self.output_labels,
                            state_labels=self.state_labels if states is not None else None,
                            sysname=self.sysname, issiso=False, sample_time=self.sample_time,
                            sample_times=self.sample_time * np.arange(self.samples),
                            substeps=self.substeps)


def sampled_batch_response(law, plants, *, T=10.0, output_dt=1e-3, theta0=None,
                           trajectory=paper_reference, disturbance=True, saturate=False,
                           sensor_points=None, substeps=None, keep_states=False,
                           name=None):
    """Run B digital closed loops together: `law` (a `DigitalLawBatch`) on `plants` (an
    `ArmBatch`), as `simulate(sample_time=law.sample_time)` runs each one.

    Parameters
    ----------
    law : DigitalLawBatch
    plants : ArmBatch
        One plant per member (its parameters; one mode count, at least the design's).
    T, output_dt, trajectory, saturate, sensor_points
        As in `simulate`; the trajectory is shared.
    theta0 : array_like, shape (2,) or (B, 2), optional
        Initial joint angles, default the paper's.
    disturbance : bool
        The paper's disturbance (the same block as `simulate`'s) or none.
    substeps : int, optional
        Integration steps per sample, default the largest `sample_substeps` of the
        members (a member's single run takes its own: `sampled_runs` groups by it).
    keep_states : bool
        Return the plant's states too.
    name : str, optional

    Returns
    -------
    BatchResponse

    Examples
    --------
    >>> from tlfmctl import TLFM, TLFMParams
    >>> from tlfmctl.closedloop import design_gains
    >>> arm = TLFM()
    >>> law = DigitalLawBatch(arm, design_gains(arm, "rigid_only", sample_time=0.002),
    ...                       "rigid_only", 0.002, size=2)
    >>> plants = ArmBatch([arm, TLFM(TLFMParams(payload_mass=0.3))])
    >>> runs = sampled_batch_response(law, plants, T=0.1, theta0=[[0.05, 0], [0.1, 0]])
    >>> runs.outputs.shape, runs.diverged
    ((2, 28, 101), [None, None])
    """
    if not isinstance(law, DigitalLawBatch):
        raise ValueError(f"law must be a DigitalLawBatch, got {type(law).__name__}")
    if not isinstance(plants, ArmBatch):
        raise ValueError(f"plants must be an ArmBatch, got {type(plants).__name__}")
    if plants.size != law.size:
        raise ValueError(f"plants hold {plants.size} members, law {law.size}")
    for i, (d, p) in enumerate(zip(law.designs, plants.arms)):
        if any(cp < cd for cp, cd in zip(p.n_modes, d.n_modes)):
            raise ValueError(f"plants[{i}] has n_modes={p.n_modes}, fewer than its design "
                             f"model's {d.n_modes}")
    T, output_dt = run_times(T, output_dt)
    if saturate != "current":
        saturate = check_bool("saturate", saturate)
    disturbance = check_bool("disturbance", disturbance)
    ts = law.sample_time
    per_output, every, samples = sample_grid(T, output_dt, ts)
    b, n = plants.size, plants.n_dof
    m_p, m_d = n - 2, law.n_flex
    if substeps is None:
        sub = max(sample_substeps(p, ts, per_output) for p in plants.arms)
    else:
        sub = int(substeps)
        if sub < 1 or sub != substeps or sub % per_output:
            raise ValueError(f"substeps must be a positive multiple of {per_output}, got "
                             f"{substeps!r}")
    h = ts / sub
    record = sub // per_output
    theta0 = _member_angles(theta0, b)
    maps = []
    for d, p in zip(law.designs, plants.arms):
        sensed = sensor_points is not None or not same_model(d, p)
        maps.append(modal_map(d, p, sensor_points) if sensed else np.eye(m_d))
    tmap = np.stack(maps)
    gauge = np.stack([gauge_matrix(p) for p in plants.arms])
    tip = np.stack([p.tip_matrix for p in plants.arms])
    limits = np.concatenate([np.full((b, 2), DIVERGENCE_LIMITS["theta"]),
                             np.full((b, 2), DIVERGENCE_LIMITS["dtheta"]),
                             SMALL_DEFLECTION_RANGE * np.array([p.params.link_length
                                                                for p in plants.arms])], 1)
    torque_limit = np.array([p.params.torque_limit for p in plants.arms], dtype=float)
    amps = np.array([p.params.current_limit for p in plants.arms], dtype=float)
    gain = np.array([p.params.torque_per_amp for p in plants.arms], dtype=float)
    design_gain = np.array([d.params.torque_per_amp for d in law.designs], dtype=float)
    dist = disturbance_system().outfcn if disturbance else None
    empty = np.zeros(0)

    def push(q, qd):
        return dist(0.0, empty, np.concatenate([q, qd], axis=1).T, None).T

    def command(out):
        u = out[:, :2]
        if saturate == "current":
            amp = np.clip(u / design_gain, -amps, amps)
            return gain * amp, amp
        return (np.clip(u, -torque_limit, torque_limit) if saturate else u), None

    hold = held_batch_stepper(plants, h, DISTURBANCE_AMPLITUDE if disturbance else 0.0)
    x0 = np.zeros((b, 2 * n))
    x0[:, :2] = theta0
    x = x0.copy()
    xc = law.initial_state()
    n_rec = sum(per_output for k in range(samples) if k % every == 0) + (samples % every == 0)
    labels = (signal_labels("theta", 2) + signal_labels("dtheta", 2)
              + signal_labels("theta_d", 2) + signal_labels("eta", m_p)
              + signal_labels("deta", m_p) + signal_labels("tip", 2) + signal_labels("defl", 2)
              + signal_labels("s", 2) + signal_labels("tau_s", 2) + signal_labels("tau_f", 2)
              + signal_labels("tau", 2) + (signal_labels("current", 2)
                                          if saturate == "current" else [])
              + (signal_labels("d", 2) if dist is not None else []))
    outputs = np.full((b, len(labels), n_rec), np.nan)
    states = np.full((b, 2 * n, n_rec), np.nan) if keep_states else None
    times = np.empty(n_rec)
    stopped = np.zeros(b, dtype=bool)
    diverged = [None] * b
    what = f"sampled simulation of {name or 'batch'!r}"
    column = [0]

    def reference(t):
        return [np.asarray(v, dtype=float).ravel() for v in trajectory(t)]

    def keep(t, x, out, tau, current, ref):
        i = column[0]
        q, qd = x[:, :n], x[:, n:]
        parts = [q[:, :2], qd[:, :2], np.broadcast_to(ref[0], (b, 2)), q[:, 2:], qd[:, 2:],
                 _mv(tip, q), _mv(gauge, q), out[:, 6:8], out[:, 2:4], out[:, 4:6], tau]
        if current is not None:
            parts.append(current)
        if dist is not None:
            parts.append(push(q[:, :2], qd[:, :2]))
        row = np.concatenate(parts, axis=1)
        row[stopped] = np.nan
        outputs[:, :, i] = row
        if states is not None:
            states[:, :, i] = np.where(stopped[:, None], np.nan, x)
        times[i] = t
        column[0] += 1

    def stop(members, t, signal):
        for i in members:
            diverged[i] = SimulationDiverged(
                f"{what} diverged at t = {t:.4f} s: member {i}: {signal[i]} left its range "
                f"(|theta| < 2 pi rad, |dtheta| < 100 rad/s, |tip| < "
                f"{SMALL_DEFLECTION_RANGE:g} l)", t, signal[i])
        stopped[members] = True

    names = ["theta[0]", "theta[1]", "dtheta[0]", "dtheta[1]", "tip[0]", "tip[1]"]
    with np.errstate(all="ignore"):
        for k in range(samples + 1):
            t = k * ts
            ref = reference(t)
            q, qd = x[:, :n], x[:, n:]
            ratio = np.abs(np.concatenate([q[:, :2], qd[:, :2], _mv(tip, q)], 1)) / limits
            ratio = np.where(np.isfinite(ratio), ratio, np.inf)
            bad = ((ratio.max(axis=1) >= 1.0) | ~np.all(np.isfinite(x), axis=1)) & ~stopped
            if bad.any():
                stop(np.nonzero(bad)[0], t, [names[j] for j in ratio.argmax(axis=1)])
            if stopped.any():          # a stopped member holds a harmless state
                x[stopped] = x0[stopped]
                xc[stopped] = 0.0
            x_fast = np.concatenate([_mv(tmap, q[:, 2:]), _mv(tmap, qd[:, 2:])], axis=1)
            out, xc_next = law.step(xc, q[:, :2], qd[:, :2], x_fast, ref)
            bad = ~np.all(np.isfinite(out), axis=1) & ~stopped
            if bad.any():
                for i in np.nonzero(bad)[0]:
                    diverged[i] = SimulationDiverged(
                        f"the digital controller of member {i} produced a non-finite output "
                        f"at t = {t:.4f} s", t, "controller")
                stopped[bad] = True
                out[bad] = 0.0
            xc = xc_next
            tau, current = command(out)
            if k == samples:
                if k % every == 0:
                    keep(t, x, out, tau, current, ref)
                break
            step = hold(t, x, tau)
            if k % every:
                x = step(t, x, sub, stopped)
                continue
            for j in range(0, sub, record):
                tj = t + j * h
                keep(tj, x, out, tau, current, ref if j == 0 else reference(tj))
                x = step(tj, x, record, stopped)
    state_labels = (list(plants.arms[0].state_names) + signal_labels("dtheta", 2)
                    + signal_labels("deta", m_p))
    return BatchResponse(times, outputs, states, labels, state_labels, diverged,
                         name or "batch", ts, sub, samples)


def sampled_runs(controller="composite", plants=None, *, arm=None, gains=None,
                 sample_time=0.002, T=10.0, output_dt=1e-3, theta0=None,
                 trajectory=paper_reference, disturbance=True, saturate=False, delay=False,
                 phi=1.0, sensor_points=None, chunk=64, keep_states=True, remodel=False):
    """Many digital runs of one controller, batched: member i is
    ``simulate(controller, T=T, arm=arm, gains=gains, plant=plants[i],
    sample_time=sample_time, ...)`` to round-off.

    Members are grouped by what their single runs take (mode count, sub-steps, RK4 or
    ROS2) and each group is advanced in batches of at most `chunk`.

    Parameters
    ----------
    controller : str
        A name of `CONTROLLERS` (state feedback).
    plants : sequence of TLFM
        One per member.
    arm : TLFM or sequence of TLFM, optional
        The design model, default the rig with 2 modes per link; one per member allowed
        (one mode count).
    gains : Gains or sequence of Gains, optional
        Default the digital design on `arm` (one arm only) for `sample_time`; one per
        member allowed.
    theta0 : array_like, (2,) or (B, 2), optional
    chunk : int
        Largest batch advanced at once (memory: about 8 bytes x (30 outputs + 2 n_dof
        states) x the recorded points per member: 200 MB for 64 members of 10 s).
    keep_states : bool
        Give each response the plant's states too (False: outputs only, less memory).
    remodel : bool
        Run digital gains on design models other than their own on purpose (a Monte
        Carlo whose controller knows each plant, with the nominal gains); without it
        that is a ValueError (`tlfmctl.registry.Gains.check_model`).

    Returns
    -------
    list of control.TimeResponseData or SimulationDiverged
        In the members' order; a member that diverged is its `SimulationDiverged`.

    Examples
    --------
    >>> from tlfmctl import TLFM, TLFMParams
    >>> runs = sampled_runs("rigid_only", [TLFM(), TLFM(TLFMParams(payload_mass=0.4))],
    ...                     T=0.2)
    >>> [r.outputs.shape for r in runs]
    [(28, 201), (28, 201)]
    """
    designs = (arms_of_one_count("arm", arm) if isinstance(arm, (list, tuple))
               else (design_arm(arm, None),))
    if plants is None:
        plants = designs
    plants = tuple(plants) if isinstance(plants, (list, tuple)) else (plants,)
    for i, p in enumerate(plants):
        check_instance(f"plants[{i}]", p, TLFM)
    b = len(plants)
    if len(designs) not in (1, b):
        raise ValueError(f"arm must be one TLFM or one per plant ({b}), got {len(designs)}")
    designs = designs * b if len(designs) == 1 else designs
    if isinstance(chunk, bool) or not isinstance(chunk, (int, np.integer)) or chunk < 1:
        raise ValueError(f"chunk must be a positive integer, got {chunk!r}")
    spec = controller_spec(controller)
    ts = check_positive("sample_time", sample_time, "s")
    per_output, _, _ = sample_grid(*run_times(T, output_dt), ts)
    if gains is None:
        if len(set(map(id, designs))) > 1:
            raise ValueError("gains must be given when each plant has its own design model")
        gains = design_gains(designs[0], spec.name, sample_time=ts)
    gains = tuple(gains) if isinstance(gains, (list, tuple)) else (gains,) * b
    if len(gains) != b:
        raise ValueError(f"gains must be one Gains or one per plant ({b}), got {len(gains)}")
    theta0 = _member_angles(theta0, b)
    groups = {}
    for i, p in enumerate(plants):
        sub, stiff = substep_plan(p, ts, per_output)
        groups.setdefault((p.n_modes, designs[i].n_modes, sub, stiff), []).append(i)
    results = [None] * b
    for (_, _, sub, _), members in groups.items():
        for start in range(0, len(members), chunk):
            part = members[start:start + chunk]
            law = DigitalLawBatch([designs[i] for i in part], [gains[i] for i in part],
                                  spec.name, ts, phi=phi, delay=delay, remodel=remodel)
            batch = sampled_batch_response(
                law, ArmBatch([plants[i] for i in part]), T=T, output_dt=output_dt,
                theta0=theta0[part], trajectory=trajectory, disturbance=disturbance,
                saturate=saturate, sensor_points=sensor_points, substeps=sub,
                keep_states=keep_states, name=spec.name)
            for j, i in enumerate(part):
                try:
                    response = batch.response(j)
                except SimulationDiverged as error:
                    results[i] = error
                    continue
                response.n_modes = plants[i].n_modes
                response.design_modes = designs[i].n_modes
                response.design_model = designs[i].fingerprint
                results[i] = response
    return results
