"""The batched continuous engine: B continuous closed loops integrated together.

A continuous study (the Monte Carlo of 0.1, the spillover study) runs one loop on many
plants. `simulate` integrates each with scipy's Radau through
`control.input_output_response`, whose cost is Python's per step more than the arm's (a
10 s paper run: 1,147 steps and 9,051 right-hand sides at 21 us, yet about 1 s). Here B
members advance together, each with its own step:

- every right-hand side is one call for all members: the plants' q'' in the compiled
  kernel (`tlfmctl.stepping.ArmBatch`), the laws in their array kernel
  (`tlfmctl.laws.DigitalLawBatch` without a rate filter: the continuous blocks to
  round-off, as `FusedClosedLoop.signals_at` uses it), and the modal sensor, roll-off,
  saturation and disturbance of `FusedClosedLoop`'s blocks on arrays;
- every member's Jacobian is one call too: the plant's rows from the compiled kernel
  (`tlfmctl._kernels.qdd_jacobian`) and the torques' by forward differences;
- each member takes steps of RODAS4 (Hairer and Wanner, Solving Ordinary Differential
  Equations II, 2nd ed. 1996, sec. IV.7: a Rosenbrock method of order 4 with an
  embedded order 3, L-stable and stiffly accurate, for the loop's stiff pole far out on
  the negative real axis), its step size from its own error alone (`BATCH_RTOL`, `atol` as
  `simulate`'s), and its output grid from a cubic Hermite on (x, x') across each step.

Each member's step sequence is its own, so its result is the same bit for bit in any
batch (and a batch of one is its single run of this engine); it is not Radau's bit for
bit: both are the loop's solution within the same tolerances (tests/test_batch.py holds
the two to a tightly converged Radau run: the engine's error is Radau's or smaller). A
member that leaves its range (`DIVERGENCE_LIMITS`) or stops being finite is stopped and
reported, the others go on; members that end are dropped from the calls, so a batch costs
what its running members cost.
"""

from __future__ import annotations

import control as ct
import numpy as np

from .. import _kernels
from ..controllers import paper_reference
from ..laws import DigitalLawBatch, has_kernel
from ..model import SMALL_DEFLECTION_RANGE
from ..params import check_bool, check_count, check_positive
from ..registry import Gains, controller_spec
from ..stepping import ArmBatch, arms_of_one_count, run_times
from .divergence import DIVERGENCE_LIMITS, SimulationDiverged
from .response import LoopResponse
from .wiring import SENSOR_BLOCK, FusedClosedLoop, closed_loop, member_angles

__all__ = ["BATCH_MIN", "BATCH_RTOL", "continuous_batch_response"]

# RODAS4 in the form
#   (I / (h gamma) - J) k_i = f(t + alpha_i h, x + sum_j a_ij k_j) + sum_j c_ij k_j / h
#                             + h gamma_i df/dt,      x_new = x + sum_i m_i k_i,
# its error estimate k_6 (the coefficients of Hairer and Wanner's RODAS, gamma = 1/4).
_ALPHA = (0.0, 0.386, 0.210, 0.630, 1.0, 1.0)
_GAMMA = (0.25, -0.1043, 0.1035, -0.0362, 0.0, 0.0)
_M = (1.221224509226641, 6.019134481288629, 12.53708332932087, -0.6878860361058950, 1.0,
      1.0)
_A = ((), (1.544,), (0.9466785280815826, 0.2557011698983284),
      (3.314825187068521, 2.896124015972201, 0.9986419139977817), _M[:4], _M[:4] + (1.0,))
_C = ((), (-5.6688,), (-2.430093356833875, -0.2063599157091915),
      (-0.1073529058151375, -9.594562251023355, -20.47028614809616),
      (7.496443313967647, -10.24680431464352, -33.99990352819905, 11.70890893206160),
      (8.083246795921522, -7.981132988064893, -31.52159432874371, 16.31930543123136,
       -6.058818238834054))

BATCH_RTOL = 5e-5
"""The engine's default relative tolerance: at it, its runs are as far from a converged
one as Radau's at `simulate`'s 2e-4 (measured on the paper's run and on a 3-mode plant
with point sensing, roll-off and saturation: largest error of the joints, tips and
torques 0.8 and 2.0 times Radau's; at 2e-4 they were 3.9 and 7.4 times). RODAS4's error
estimate is of a lower order than Radau's, and the torques' high gains on the states
show it in the first 0.1 s."""

BATCH_MIN = 4
"""The fewest members a study gives this engine (`tlfmctl.closedloop.continuous_runs`);
fewer run one at a time through Radau. Per member, 64 Monte-Carlo plants of 2 modes a
link take 0.15-0.20 s here against Radau's 1.4-2.1 s, 16 take 0.38 s, 8 take 0.6-0.8 s,
one 1.1-1.4 s; alone on a plant of 3 modes a link it is 2.3 times slower than Radau
(2,650 steps to Radau's 1,556 over the paper's 10 s: RODAS4's order is 4, Radau's 5)."""

_FIRST_STEP = 1e-4
"""Each member's first step (s); the error control takes it from there."""

_SIGNALS = ["theta[0]", "theta[1]", "dtheta[0]", "dtheta[1]", "tip[0]", "tip[1]"]


class _BatchLoop:
    """The right-hand side of the running members of B continuous loops: the plants' q''
    (compiled), the laws' torques (array kernel), the modal sensor, roll-off, saturation
    and disturbance of `FusedClosedLoop`'s blocks. `select` sets which members run; a
    call evaluates states (R, M, N) of those R members, M each."""

    def __init__(self, designs, plants, gains, controller, disturbance, saturate, trajectory,
                 phi, sensor_points, roll_off):
        self._arms = ArmBatch(plants)
        self.size = len(plants)
        self.n = n = self._arms.n_dof
        self.fused = [FusedClosedLoop(d, g, controller=controller, disturbance=disturbance,
                                      saturate=saturate, trajectory=trajectory, phi=phi,
                                      plant=p, sensor_points=s, roll_off=roll_off)
                      for d, g, p, s in zip(designs, gains, plants, sensor_points)]
        blocks = self.fused[0].blocks
        self._reference = blocks["reference"].outfcn
        self._trajectory = trajectory
        self._disturbance = blocks["disturbance"].outfcn if "disturbance" in blocks else None
        self.roll_off = None if roll_off is None else 2 * np.pi * float(roll_off)
        self.width = 2 * n + (0 if roll_off is None else 2)
        mp = 2 * (n - 2)
        # the modal sensor is linear: its matrix from the plant's unit deflections
        self._all_maps = np.stack([
            np.eye(mp) if SENSOR_BLOCK not in f.blocks else
            f.blocks[SENSOR_BLOCK].outfcn(0.0, np.zeros(0), np.eye(mp), None)
            for f in self.fused])
        self._mapped = any(SENSOR_BLOCK in f.blocks for f in self.fused)
        self._all_limits = (np.array([p.params.torque_limit for p in plants], dtype=float)
                            if saturate else None)
        self._all_law = DigitalLawBatch(designs, gains, controller, 1.0, phi=phi,
                                        rate_filter=False)
        self._empty = np.zeros(0)
        self._members = None

    def select(self, members):
        """Run `members` (indices) from now on."""
        if self._members is not None and np.array_equal(members, self._members):
            return
        self._members = members
        m = self.width + 2
        self._laws = {1: self._all_law.take(members),
                      m: self._all_law.take(np.repeat(members, m))}
        self._arm = self._arms.take(members)
        self._maps = self._all_maps[members]
        self._limits = None if self._all_limits is None else self._all_limits[members]

    def references(self, times):
        """(theta_d, theta_d', theta_d'') at each of `times` (R,), each (R, 2)."""
        if self._trajectory is paper_reference:
            return tuple(v.T for v in paper_reference(times))
        r = np.array([self._reference(t, self._empty, self._empty, None) for t in times])
        return r[:, 0:2], r[:, 2:4], r[:, 4:6]

    def __call__(self, x, ref):
        """x' of (R, M, N) states of the selected members; ref three (R M, 2)."""
        n = self.n
        tau, tau_f = self.torques(x, ref)
        parts = [x[..., n:2 * n], self._arm.accelerations(x[..., :n], x[..., n:2 * n], tau)]
        if self.roll_off is not None:
            parts.append(self.roll_off * (tau_f - x[..., 2 * n:]))
        return np.concatenate(parts, axis=-1)

    def torques(self, x, ref):
        """(the joint torques, the fast law's command), each (R, M, 2), at (R, M, N)
        states of the selected members: the law's torque (the roll-off's state for its
        fast part, where there is one), saturated, plus the disturbance."""
        b, m, _ = x.shape
        n = self.n
        q, qd = x[..., :n], x[..., n:2 * n]
        modal = np.concatenate([q[..., 2:], qd[..., 2:]], axis=-1)
        if self._mapped:
            modal = np.einsum("bij,bmj->bmi", self._maps, modal)
        rows = b * m
        # every input in C order: numpy's matmul takes another path (another rounding)
        # for a strided array, and a batch of one would then not be the member in a batch
        theta = np.ascontiguousarray(q[..., :2].reshape(rows, 2))
        dtheta = np.ascontiguousarray(qd[..., :2].reshape(rows, 2))
        _, out = self._laws[m].law(None, theta, dtheta,
                                   np.ascontiguousarray(modal.reshape(rows, -1)),
                                   tuple(np.ascontiguousarray(r) for r in ref))
        out = out.reshape(b, m, -1)
        tau_f = out[..., 4:6]
        tau = out[..., :2] if self.roll_off is None else out[..., 2:4] + x[..., 2 * n:]
        if self._limits is not None:
            lim = self._limits[:, None, :]
            tau = np.clip(tau, -lim, lim)
        if self._disturbance is not None:
            joint = np.concatenate([theta, dtheta], axis=1).T
            tau = tau + self._disturbance(0.0, self._empty, joint, None).T.reshape(b, m, 2)
        return tau, tau_f

    def jacobian(self, x, t):
        """(J, df/dt) of each selected member at its state x (R, N) and time t (R,): the
        plant's q'' rows from the compiled kernel (`tlfmctl._kernels.qdd_jacobian`:
        dq''/dx at a held torque, and dq''/dtau) and the torques' by forward differences
        (every member's columns in one call): dq''/dx + dq''/dtau dtau/dx, the roll-off's
        rows w (dtau_f/dx - [0 I])."""
        r, width = x.shape
        n = self.n
        delta = 1.5e-8 * np.maximum(np.abs(x), 1e-3)
        dt = 1e-7 * np.maximum(1.0, t)
        points = np.concatenate([x[:, None, :] + delta[:, :, None] * np.eye(width)[None],
                                 x[:, None, :], x[:, None, :]], axis=1)   # (R, N+2, N)
        times = np.concatenate([np.repeat(t[:, None], width, axis=1), (t + dt)[:, None],
                                t[:, None]], axis=1).ravel()
        tau, tau_f = self.torques(points, self.references(times))        # (R, N+2, 2)
        dtau = (tau[:, :width] - tau[:, -1:]) / delta[:, :, None]         # (R, N, 2)
        dqdd, inv = _kernels.qdd_jacobian(*self._arm._tables,
                                          np.ascontiguousarray(x[:, :2 * n]),
                                          np.ascontiguousarray(tau[:, -1]))
        jac = np.zeros((r, width, width))
        jac[:, :n, n:2 * n] = np.eye(n)
        jac[:, n:2 * n, :2 * n] = dqdd
        jac[:, n:2 * n] += np.einsum("rij,rkj->rik", inv, dtau)
        dfdt = np.zeros((r, width))
        dfdt[:, n:2 * n] = np.einsum("rij,rj->ri", inv, (tau[:, width] - tau[:, -1])
                                     / dt[:, None])
        if self.roll_off is not None:
            w = self.roll_off
            jac[:, 2 * n:] = w * ((tau_f[:, :width] - tau_f[:, -1:]) / delta[:, :, None]
                                  ).transpose(0, 2, 1)
            jac[:, 2 * n:, 2 * n:] -= w * np.eye(2)
            dfdt[:, 2 * n:] = w * (tau_f[:, width] - tau_f[:, -1]) / dt[:, None]
        return jac, dfdt


def _members(name, value, b):
    """`value` as one per member: a list or tuple of b, or one repeated."""
    if isinstance(value, (list, tuple)):
        if len(value) != b:
            raise ValueError(f"{name} must be one for all or one per plant ({b}), got "
                             f"{len(value)}")
        return list(value)
    return [value] * b


def _sensings(sensor_points, b):
    """`sensor_points` as one per member: a list of sensings (each None or points) is one
    per plant; None or points are one for all."""
    if isinstance(sensor_points, list) and any(p is None or np.ndim(p) == 1
                                               for p in sensor_points):
        return _members("sensor_points", sensor_points, b)
    return [sensor_points] * b


def continuous_batch_response(design, plants, gains, controller="composite", *, T=10.0,
                              output_dt=1e-3, theta0=None, disturbance=True, saturate=False,
                              trajectory=paper_reference, phi=1.0, sensor_points=None,
                              roll_off=None, rtol=BATCH_RTOL, atol=None,
                              max_steps=1_000_000):
    """Continuous runs of one loop on B plants, integrated together (the module's
    docstring says how).

    Member i is the continuous run ``simulate(controller, T=T, arm=design_i,
    gains=gains_i, plant=plants[i], theta0=theta0_i, sensor_points=sensor_points_i,
    ...)`` integrated by this engine instead of Radau: the same loop, solved within the
    same tolerances, the same bit for bit in any batch.

    Parameters
    ----------
    design : TLFM or sequence of TLFM
        The controller's design model, one for all or one per plant (one mode count).
    plants : sequence of TLFM
        The plants, one mode count, at least the design model's modes.
    gains : Gains or sequence of Gains
        Continuous designs (``sample_time=None``) on `design`, one for all or one per
        plant.
    controller : str
        A law of `CONTROLLERS` with an array kernel (`tlfmctl.laws.has_kernel`).
    T, output_dt, disturbance, saturate, trajectory, phi
        As in `simulate` (`disturbance` True or False).
    theta0 : array_like, optional
        theta(0), one pair for all or one per plant (B, 2); default the paper's.
    sensor_points : None, sequence of float, or a list of those, optional
        As in `simulate`, one for all; or a list with one per plant (each None or
        points).
    roll_off : float, optional
        The fast torque's low-pass corner (Hz), one for all, as in `simulate`.
    rtol, atol : float
        Each member's error tolerances: rtol default `BATCH_RTOL`, atol `simulate`'s
        (1e-7 on the joints, 1e-9 on the deflections, 1e-6 on the roll-off's torques).
    max_steps : int
        Steps a member may take; a member that needs more is stopped and reported.

    Returns
    -------
    list
        Per plant a `LoopResponse` with `simulate`'s signals, or the
        `SimulationDiverged` that says when and why that member stopped.

    Examples
    --------
    >>> from tlfmctl import TLFM, TLFMParams, design_gains
    >>> arm = TLFM()
    >>> plants = [arm, TLFM(TLFMParams(payload_mass=0.3))]
    >>> runs = continuous_batch_response(arm, plants, design_gains(arm), T=0.5)
    >>> [r.outputs.shape for r in runs]
    [(26, 501), (26, 501)]
    """
    spec = controller_spec(controller)
    if not has_kernel(spec):
        raise ValueError(f"controller {controller!r} has no array kernel; run it with "
                         "simulate, one plant at a time")
    if disturbance is not True and disturbance is not False:
        raise ValueError(f"disturbance must be True or False here (a block of one's own "
                         f"runs with simulate), got {disturbance!r}")
    saturate = check_bool("saturate", saturate)   # the drives' currents are digital's
    plants = arms_of_one_count("plants", plants)
    b = len(plants)
    designs = _members("design", design, b)
    arms_of_one_count("design", designs)
    gains = _members("gains", gains, b)
    for i, g in enumerate(gains):
        if not isinstance(g, Gains):
            raise ValueError(f"gains[{i}] must be a Gains (from design_gains), got "
                             f"{type(g).__name__}")
        if g.sample_time is not None:
            raise ValueError(f"gains[{i}] is a digital design (sample_time = "
                             f"{g.sample_time:g} s); this engine runs continuous designs")
    for i, (d, p) in enumerate(zip(designs, plants)):
        if any(pm < dm for pm, dm in zip(p.n_modes, d.n_modes)):
            raise ValueError(f"plants[{i}] has n_modes={p.n_modes}, fewer than its design "
                             f"model's {d.n_modes}")
    points = _sensings(sensor_points, b)
    T, output_dt = run_times(T, output_dt)
    rtol = check_positive("rtol", rtol)
    max_steps = check_count("max_steps", max_steps)
    angles = member_angles(theta0, b)
    loop = _BatchLoop(designs, plants, gains, controller, disturbance, saturate,
                      trajectory, phi, points, roll_off)
    n, width = loop.n, loop.width
    if atol is None:
        atol = np.concatenate([np.full(2 * n, 1e-9), np.full(width - 2 * n, 1e-6)])
        atol[[0, 1, n, n + 1]] = 1e-7
    atol = np.asarray(atol, dtype=float)
    if atol.shape not in ((), (width,)) or not np.all(atol > 0):
        raise ValueError(f"atol must be positive, a number or {width} of them, got {atol!r}")
    steps = int(round(T / output_dt))
    times = np.linspace(0.0, steps * output_dt, steps + 1)
    states, diverged = _integrate(loop, angles, times, rtol, atol, max_steps, controller)
    reference = np.concatenate(loop.references(times), axis=1).T
    # the signals' names are the loop's (one structure for the batch)
    names = closed_loop(designs[0], gains[0], controller=controller, disturbance=disturbance,
                        saturate=saturate, trajectory=trajectory, phi=phi,
                        plant=plants[0], sensor_points=points[0], roll_off=roll_off)
    empty = np.zeros((0, times.size))
    responses = []
    for i in range(b):
        if diverged[i] is not None:
            responses.append(diverged[i])
            continue
        run = ct.TimeResponseData(
            times, loop.fused[i].signals_at(times, states[i], reference), states[i], empty,
            issiso=False, output_labels=names.output_labels, state_labels=names.state_labels,
            sysname=names.name)
        responses.append(LoopResponse.of(run, n_modes=plants[i].n_modes,
                                         design_modes=designs[i].n_modes,
                                         design_model=designs[i].fingerprint))
    return responses


def _integrate(loop, angles, times, rtol, atol, max_steps, controller):
    """Every member of `loop` from theta(0) = `angles` over `times`, each with its own
    RODAS4 steps: (states (B, N, len(times)), per member None or its
    SimulationDiverged)."""
    b, n, width = loop.size, loop.n, loop.width
    x = np.zeros((b, width))
    x[:, :2] = angles
    states = np.full((b, width, times.size), np.nan)
    states[:, :, 0] = x
    plants = loop._arms.arms
    limits = np.concatenate([np.full((b, 2), DIVERGENCE_LIMITS["theta"]),
                             np.full((b, 2), DIVERGENCE_LIMITS["dtheta"]),
                             SMALL_DEFLECTION_RANGE
                             * np.array([p.params.link_length for p in plants])], 1)
    tips = np.stack([p.tip_matrix for p in plants])
    running = np.ones(b, dtype=bool)
    diverged = [None] * b
    eye = np.eye(width)

    def f(t, x):
        return loop(x[:, None, :], loop.references(t))[:, 0]

    def stop(i, at, why, signal):
        diverged[i] = SimulationDiverged(
            f"simulation of {controller!r} diverged at t = {at:.4f} s: {why}",
            float(at), signal)
        running[i] = False

    def screen(members, at, xs):
        values = np.concatenate([xs[:, :2], xs[:, n:n + 2],
                                 np.einsum("bij,bj->bi", tips[members], xs[:, :n])], axis=1)
        ratio = np.abs(values) / limits[members]
        ratio = np.where(np.isfinite(ratio), ratio, np.inf)
        for j in np.nonzero(ratio.max(axis=1) >= 1.0)[0]:
            signal = _SIGNALS[int(ratio[j].argmax())]
            stop(members[j], at[j], f"{signal} left its range (|theta| < 2 pi rad, |dtheta| "
                 f"< 100 rad/s, |tip| < {SMALL_DEFLECTION_RANGE:g} l)", signal)

    t_end = times[-1]
    t = np.zeros(b)
    h = np.full(b, min(_FIRST_STEP, t_end))
    k_out = np.ones(b, dtype=np.int64)        # each member's next output column
    taken = np.zeros(b, dtype=np.int64)
    gam = _GAMMA[0]
    loop.select(np.arange(b))
    f0 = f(t, x)
    with np.errstate(all="ignore"):
        active = running & (t < t_end)
        while active.any():
            idx = np.nonzero(active)[0]
            loop.select(idx)
            xi, ti, fi = x[idx], t[idx], f0[idx]
            hi = np.minimum(h[idx], t_end - ti)
            jac, dfdt = loop.jacobian(xi, ti)
            hc = hi[:, None]
            w_inv = np.linalg.inv(eye / (hc * gam)[:, :, None] - jac)
            ks = []
            for i in range(6):
                rhs = fi if i == 0 else f(ti + _ALPHA[i] * hi,
                                          xi + sum(_A[i][j] * ks[j] for j in range(i)))
                for j in range(i):
                    rhs = rhs + (_C[i][j] / hc) * ks[j]
                if _GAMMA[i]:
                    rhs = rhs + (hc * _GAMMA[i]) * dfdt
                ks.append(np.einsum("bij,bj->bi", w_inv, rhs))
            xn = xi + sum(m * k for m, k in zip(_M, ks))
            scale = atol + rtol * np.maximum(np.abs(xi), np.abs(xn))
            norms = np.sqrt(np.mean((ks[5] / scale) ** 2, axis=1))
            norms = np.where(np.isfinite(norms), norms, np.inf)
            accept = norms <= 1.0
            t_new = np.where(accept, np.where(hi >= t_end - ti, t_end, ti + hi), ti)
            x_new = np.where(accept[:, None], xn, xi)
            f_new = f(t_new, x_new)
            # the output times within each accepted step: cubic Hermite on (x, x')
            upto = np.searchsorted(times, t_new * (1 + 1e-12) + 1e-15, side="right")
            counts = np.where(accept, upto - k_out[idx], 0)
            if counts.any():
                mm = np.repeat(np.arange(idx.size), counts)
                k = (np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts)
                     + k_out[idx][mm])
                s = ((times[k] - ti[mm]) / hi[mm])[:, None]
                h00, h10 = (1 + 2 * s) * (1 - s) ** 2, s * (1 - s) ** 2
                h01, h11 = s * s * (3 - 2 * s), s * s * (s - 1)
                states[idx[mm], :, k] = (h00 * xi[mm] + h01 * xn[mm]
                                         + hi[mm, None] * (h10 * fi[mm] + h11 * f_new[mm]))
                k_out[idx] += counts
            x[idx], t[idx] = x_new, t_new
            f0[idx] = np.where(accept[:, None], f_new, fi)
            taken[idx] += 1
            screen(idx[accept], t[idx[accept]], x[idx[accept]])
            grow = np.minimum(5.0, np.maximum(0.2, 0.9 * np.maximum(norms, 1e-10) ** -0.25))
            h[idx] = hi * np.where(np.isfinite(norms), grow, 0.2)
            for i in idx[h[idx] < 1e-14 * np.maximum(1.0, t[idx])]:
                stop(i, t[i], "the integrator's step fell below round-off", "integrator")
            for i in idx[taken[idx] >= max_steps]:
                if running[i] and t[i] < t_end:
                    stop(i, t[i], f"the integrator took {max_steps} steps", "integrator")
            active = running & (t < t_end)
    return states, diverged
