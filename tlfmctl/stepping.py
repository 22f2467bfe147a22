"""How the sampled-data drivers integrate the arm between samples and lay out a run's
time grid: the sub-step rule (every pole of the plant as integrated, damping and friction
included), RK4 under a held torque, or ROS2 where the joints' friction is stiff, and the
checks that T, the output step and the sample time fit together. `tlfmctl.closedloop`,
`tlfmctl.engine` and `tlfmctl.rig` all step through here."""

import math

import numpy as np

from . import _kernels
from ._linalg import lu_factor, lu_solve
from .estimation import rest_linearisation
from .model import COULOMB_SMOOTHING, TLFM  # noqa: F401 (TLFM: the doctests)
from .params import check_instance, check_positive, check_real

__all__ = ["SUBSTEP_PHASE", "ROSENBROCK_STEP", "ROSENBROCK_GAMMA", "run_times", "sample_grid",
           "fastest_pole", "sample_substeps", "substep_plan", "is_stiff", "friction_rate",
           "rk4_hold", "held_stepper", "ArmBatch", "held_batch_stepper", "arms_of_one_count"]


SUBSTEP_PHASE = 0.5
"""Between samples the arm, under its held torque, is integrated by the classical
fourth-order Runge-Kutta method with steps h such that omega_max h <= SUBSTEP_PHASE,
omega_max the plant's highest natural frequency (free or clamped joints, theta2 = 0):
RK4's amplitude error on that mode is then about (omega_max h)^6 / 144 = 1e-4 per step."""


ROSENBROCK_STEP = 2.5e-4
"""Largest ROS2 step (s) on an arm with stiff (Coulomb) joint friction: a joint sticks and
slips within v_s = `model.COULOMB_SMOOTHING`. Each step's matrix carries the friction's
stiffness at its own state (`ROSENBROCK_GAMMA`), and a step that does not resolve the
joint rates to v_s is taken again in finer steps (`_kernels.ROS2_RATE_TOLERANCE`).
Replaying the shipped rig run (docs/rig.md) on the identified and the hand-calibrated arm,
0.25 ms steps leave joint 2 within 0.004 deg of 0.025 ms steps (1 ms: 0.004); the digital
composite on the rig's sensors on that run's references, within 0.024 deg (1 ms: 0.08).
Until 2026-12-21 the sample's first matrix served all its steps and no step was taken
again: where a joint began to stick within the sample the steps were nearly explicit on
a 3e6 1/s mode. The replay was then a chaotic map of the parameters (a 1e-6 change of one
moved joint 2's current command by 1.4 of its spread; now 0.011, an encoder count), which
`fit` took for friction's roughness, and the composite's sensor run sat 1.2 deg off the
converged one, moving by 2.8 of its torque's spread for a 1e-10 change of its gain (now
0.066), which the reports took for round-off (1 to 40 % moves)."""


ROSENBROCK_GAMMA = _kernels.ROS2_GAMMA
"""gamma of the two-stage Rosenbrock method ROS2 (Verwer, Spee, Blom and Hundsdorfer
1999, SIAM J. Sci. Comput. 20(4)), 1 + 1 / sqrt(2): L-stable, and second order for any
Jacobian approximation, so the sample's first Jacobian serves its steps for their order.
Not for their stability: a joint that starts to stick within the sample is stiff there
and not in that Jacobian, so each step moves the Jacobian's friction columns (M^-1 times
the friction's slope, `_kernels.ros2_matrix`) to its own state."""


def run_times(T, output_dt):
    """(T, output_dt) of a run checked: T positive, output_dt in (0, T]."""
    T = check_positive("T", T)
    output_dt = check_real("output_dt", output_dt)
    if output_dt <= 0 or output_dt > T:
        raise ValueError(f"output_dt must be positive and at most T = {T:g}, got {output_dt!r}")
    return T, output_dt


def sample_grid(T, output_dt, ts):
    """(recorded points per sample, samples per recorded point, samples) of a sampled
    run, or a ValueError when T, `output_dt` and the sample time do not fit together."""
    ratio = output_dt / ts
    if ratio < 1:
        per_output, every = int(round(1 / ratio)), 1
        if abs(per_output * output_dt - ts) > 1e-9 * ts:
            raise ValueError(f"output_dt = {output_dt:g} s must divide sample_time = {ts:g} s "
                             "or be a multiple of it")
    else:
        per_output, every = 1, int(round(ratio))
        if abs(every * ts - output_dt) > 1e-9 * ts:
            raise ValueError(f"output_dt = {output_dt:g} s must be a multiple of "
                             f"sample_time = {ts:g} s or divide it")
    samples = int(round(T / ts))
    if abs(samples * ts - T) > 1e-9 * T:
        raise ValueError(f"T = {T:g} s must be a whole number of samples of {ts:g} s")
    return per_output, every, samples


def fastest_pole(plant):
    """The modulus (1/s) of the fastest pole of the free arm linearised at rest
    (theta2 = 0), damping in: with heavy modal damping an overdamped mode's fast pole
    outruns every natural frequency (modal_damping 0.3, the top of `rig.fit`'s bounds: -5,745 1/s against
    874 rad/s, and RK4 at the frequencies' step diverged within 20 ms)."""
    a, _ = rest_linearisation(plant, 0.0)
    return float(np.abs(np.linalg.eigvals(a)).max())


def sample_substeps(plant, sample_time, per_output=1):
    """Integration steps per sample of the sampled-data drivers: omega_max h <=
    `SUBSTEP_PHASE`, omega_max the plant's highest natural frequency (free or clamped
    joints, theta2 = 0) or the modulus of its fastest damped pole at rest if larger,
    and h <= `ROSENBROCK_STEP` when the joints' friction makes the
    held arm stiff (`held_stepper` then takes ROS2 steps); a multiple of `per_output`.

    Examples
    --------
    >>> sample_substeps(TLFM(), 0.002)
    4
    """
    return substep_plan(plant, sample_time, per_output)[0]


def substep_plan(plant, sample_time, per_output=1):
    """(`sample_substeps`, whether `held_stepper` takes ROS2 steps at them): the two
    decisions from one look at the plant's friction."""
    w = max(plant.natural_frequencies(0.0, "free").max(),
            plant.natural_frequencies(0.0, "clamped").max())
    n = max(1, math.ceil(sample_time * w / SUBSTEP_PHASE))
    rate = friction_rate(plant)
    ros2 = max(n, math.ceil(sample_time / ROSENBROCK_STEP - 1e-9))
    if is_stiff(rate, sample_time / n) and is_stiff(rate, sample_time / ros2):
        n = ros2      # `held_stepper` takes L-stable ROS2 steps: no limit from the poles
    else:             # RK4 steps: every pole within its reach, damped ones too
        n = max(n, math.ceil(sample_time * fastest_pole(plant) / SUBSTEP_PHASE))
    n = per_output * math.ceil(n / per_output)
    return n, is_stiff(rate, sample_time / n)


def is_stiff(rate, h):
    """Whether friction of `rate` (1/s, `friction_rate`) is stiff for RK4 steps of h:
    rate x h beyond 2 (RK4 is stable on the negative real axis to 2.79)."""
    return rate * h > 2.0


def friction_rate(plant):
    """The largest rate (1/s) the joints' friction puts on the held arm: (b_i + F_i / v_s)
    over joint i's instantaneous inertia 1 / (N^-1)_ii at rest."""
    p = plant.params
    slope = np.asarray(p.joint_damping) + np.asarray(p.joint_coulomb) / COULOMB_SMOOTHING
    inverse = np.diag(np.linalg.inv(plant.mass_matrix(np.zeros(plant.n_dof))))[:2]
    return float(np.max(slope * inverse))


def rk4_hold(h, rhs):
    """``hold(t, x, tau) -> step(tj, x, count=1)``: `count` classical RK4 steps of h
    from tj under a held torque, for one state or a batch (whatever shape ``rhs``
    takes)."""
    def hold(t, x, tau):
        def step(tj, x, count=1):
            for j in range(count):
                s = tj + j * h
                k1 = rhs(s, x, tau)
                k2 = rhs(s + h / 2, x + h / 2 * k1, tau)
                k3 = rhs(s + h / 2, x + h / 2 * k2, tau)
                k4 = rhs(s + h, x + h * k3, tau)
                x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            return x
        return step
    return hold


def held_stepper(plant, h, rhs):
    """How the sampled-data drivers step the arm under a held torque with a disturbance
    block of the caller's (``rhs(t, x, tau)``, in numpy): ``hold(t, x, tau)`` returns
    ``step(t, x, count=1) -> x(t + count h)`` for that sample. The paper's disturbance
    or none take the compiled `held_batch_stepper`, with the same rules.

    Classical RK4 unless the joints' friction is stiff at h (`friction_rate` x h > 2,
    beyond RK4's stability on the negative real axis, 2.79); then ROS2
    (`ROSENBROCK_GAMMA`) with the Jacobian of the arm's own dynamics under the held
    torque (central differences at the sample's first state, all in one batched call of
    `TLFM.accelerations`; a disturbance in ``rhs`` is left out of it, which costs ROS2 no
    order), its friction columns moved to each step's own state and factorised there; a
    step whose joint rates miss its embedded first-order solution's by more than
    `_kernels.ROS2_RATE_TOLERANCE` is taken again in finer steps.
    """
    if not is_stiff(friction_rate(plant), h):
        return rk4_hold(h, rhs)

    n = plant.n_dof
    eye = np.eye(2 * n)
    coulomb = np.asarray(plant.params.joint_coulomb, dtype=float)
    tolerance = _kernels.ROS2_RATE_TOLERANCE

    def slopes(x):
        return coulomb * (1 - np.tanh(x[n:n + 2] / COULOMB_SMOOTHING) ** 2) / COULOMB_SMOOTHING

    def hold(t, x, tau):
        jac = np.zeros((2 * n, 2 * n))
        jac[:n, n:] = np.eye(n)
        e = 1e-7 * np.maximum(1.0, np.abs(x))
        points = np.concatenate([x + np.diag(e), x - np.diag(e)])
        qdd = plant.accelerations(points[:, :n], points[:, n:],
                                  np.broadcast_to(tau, (2 * x.size, 2)).copy(), check=False)
        jac[n:] = ((qdd[:x.size] - qdd[x.size:]) / (2 * e[:, None])).T
        pushes = np.concatenate([tau + np.eye(2), tau - np.eye(2)])
        qdd = plant.accelerations(np.tile(x[:n], (4, 1)), np.tile(x[n:], (4, 1)), pushes,
                                  check=False)
        inv = ((qdd[:2] - qdd[2:]) / 2).T            # M^-1's joint columns: dq''/dtau
        slope = slopes(x)

        def ros2(s, x, hh):
            """One ROS2 step of hh, W's friction columns at x (ROSENBROCK_GAMMA); the
            step's joint-rate difference from its embedded first-order solution."""
            here = jac.copy()
            here[n:, n:n + 2] -= inv * (slopes(x) - slope)
            lu = lu_factor(eye - ROSENBROCK_GAMMA * hh * here)
            k1 = lu_solve(lu, rhs(s, x, tau))
            k2 = lu_solve(lu, rhs(s + hh, x + hh * k1, tau) - 2 * k1)
            return x + hh * (1.5 * k1 + 0.5 * k2), hh / 2 * np.abs(k1 + k2)[n:n + 2].max()

        def step(tj, x, count=1):
            for j in range(count):
                s = tj + j * h
                after, miss = ros2(s, x, h)
                if miss > tolerance:       # again in m finer steps (`_kernels._held_steps`)
                    m = min(_kernels.ROS2_MOST_SPLITS, math.ceil(math.sqrt(miss / tolerance)))
                    for i in range(m):
                        x = ros2(s + i * h / m, x, h / m)[0]
                else:
                    x = after
            return x
        return step
    return hold


def arms_of_one_count(name, arms):
    """`arms` as a tuple of TLFM of one mode count, or a ValueError naming `name`."""
    arms = tuple(arms) if isinstance(arms, (list, tuple)) else (arms,)
    if not arms:
        raise ValueError(f"{name} must hold at least one TLFM")
    for i, arm in enumerate(arms):
        check_instance(f"{name}[{i}]", arm, TLFM)
    modes = arms[0].n_modes
    for i, arm in enumerate(arms):
        if arm.n_modes != modes:
            raise ValueError(f"{name}[{i}] has n_modes={arm.n_modes}, {name}[0] {modes}: "
                             "a batch holds arms of one mode count (group them, as "
                             "sampled_runs does)")
    return arms


class ArmBatch:
    """B arms of one mode count, their model tables stacked on a leading member axis.

    `accelerations` is `TLFM.accelerations` for every member at once: member b's state
    goes through member b's parameters (mass, stiffness, damping, friction), with the
    same tables, in the compiled kernel (`tlfmctl._kernels`: numpy's result to
    round-off, 1e-12 relative in the tests, and the same bit for bit in any batch).

    Parameters
    ----------
    arms : sequence of TLFM
        The same ``n_modes`` for all.

    Examples
    --------
    >>> from tlfmctl import TLFM, TLFMParams
    >>> arms = [TLFM(), TLFM(TLFMParams(payload_mass=0.5))]
    >>> batch = ArmBatch(arms)
    >>> q = np.zeros((2, 6)); q[:, 1] = 0.3
    >>> qdd = batch.accelerations(q, np.zeros((2, 6)), np.ones((2, 2)))
    >>> bool(np.allclose(qdd[1], arms[1].accelerations(q[1], np.zeros(6), [1.0, 1.0])))
    True
    """

    def __init__(self, arms):
        self.arms = arms_of_one_count("arms", arms)
        first = self.arms[0]
        self.size = len(self.arms)
        self.n_dof = first.n_dof
        self.n_modes = first.n_modes
        self._tables = _kernels.tables(self.arms)

    def take(self, members):
        """The arms `members` (indices, repeats allowed) of this batch, their tables
        indexed, not built again."""
        members = np.asarray(members, dtype=np.intp).reshape(-1)
        new = ArmBatch.__new__(ArmBatch)
        new.arms = tuple(self.arms[i] for i in members)
        new.size, new.n_dof, new.n_modes = members.size, self.n_dof, self.n_modes
        new._tables = tuple(np.ascontiguousarray(t[members]) for t in self._tables)
        return new

    def accelerations(self, q, qd, tau):
        """q'' of every member: q, qd of shape (B, n_dof) or (B, M, n_dof) (M states per
        member), tau (B, 2) or (B, M, 2), through the compiled kernel
        (`tlfmctl._kernels`). Unchecked: the engine's inner loop passes float arrays of
        the right shapes."""
        one = q.ndim == 2
        if one:
            q, qd, tau = q[:, None], qd[:, None], tau[:, None]
        out = _kernels.accelerations(*self._tables, np.ascontiguousarray(q, dtype=float),
                                     np.ascontiguousarray(qd, dtype=float),
                                     np.ascontiguousarray(tau, dtype=float))
        return out[:, 0] if one else out


def held_batch_stepper(plants, h, disturbance=0.0):
    """`tlfmctl.stepping.held_stepper` over the members of an `ArmBatch`, compiled
    (`tlfmctl._kernels`): ``hold(t, x, tau)`` (x of shape (B, 2 n_dof), tau (B, 2))
    returns ``step(t, x, count=1, skip=None) -> x(t + count h)``, the members in `skip`
    (a boolean mask) left where they are. RK4, or ROS2 when the joints' friction is
    stiff at h (one rule for the whole batch: group members by it, as `sampled_runs` and
    `tlfmctl.rig.replay_batch` do), with one Jacobian per member and sample whose friction
    columns each step moves to its own state, as the single stepper. `disturbance` is
    the amplitude of the paper's disturbance (`tlfmctl.controllers.disturbance_system`)
    added to the held torque, 0 for none."""
    tables = plants._tables
    amp = float(disturbance)
    none = np.zeros(plants.size, dtype=bool)

    def mask(skip):
        return none if skip is None else np.ascontiguousarray(skip, dtype=bool)

    if not is_stiff(max(friction_rate(p) for p in plants.arms), h):
        def hold(t, x, tau):
            tau = np.ascontiguousarray(tau, dtype=float)

            def step(tj, x, count=1, skip=None):
                x = np.array(x, dtype=float)
                _kernels.rk4_steps(*tables, x, tau, h, amp, count, mask(skip))
                return x
            return step
        return hold

    def hold(t, x, tau):
        tau = np.ascontiguousarray(tau, dtype=float)
        parts = _kernels.ros2_matrix(*tables, np.ascontiguousarray(x, dtype=float), tau, h)

        def step(tj, x, count=1, skip=None):
            x = np.array(x, dtype=float)
            _kernels.ros2_steps(*tables, *parts, x, tau, h, amp, count, mask(skip))
            return x
        return step
    return hold
