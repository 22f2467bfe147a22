"""The batched sampled-data engine: B digital closed loops advanced together.

A rig-world question (is this design stable on 1,000 plants it does not know? where is
the trade-off front?) needs many runs of one loop. Here the loop advances B members at
once:

- `ArmBatch` (from `tlfmctl.stepping`) stacks the model tables of B arms of one mode
  count (each with its own parameters); between samples `held_batch_stepper` advances
  them all by a chunk of RK4 or ROS2 sub-steps in one call of the compiled kernels
  (`tlfmctl._kernels`), which a single run (`simulate(sample_time=...)`) and
  `tlfmctl.rig.replay` take too, as a batch of one;
- `tlfmctl.laws.DigitalLawBatch` is the digital state-feedback law of a controller of
  `CONTROLLERS` (its sliding-mode or computed-torque slow law, its fast gain, the rate
  filter, the computation delay) as one array kernel over the members, each with its own
  design model and gains;
- `sampled_batch_response` runs them: the same zero-order hold, saturation (torque or
  current), disturbance, sub-steps (`tlfmctl.stepping`'s rules) and divergence watch as
  `tlfmctl.closedloop.simulate`. A member that diverges is stopped and reported, the
  others go on. Each member's plant is stepped as in its single run, and its law is the
  single controller's (`create_digital_controller` steps `DigitalLawBatch.law_one`, the
  same operations on one member), so a member's result is its single run's: bit for bit
  on the machines measured (the tests hold it to 1e-9 relative, and the chaotic metrics
  of a Monte Carlo draw exactly).

With ``sensors=`` the members run on the rig's readings: `tlfmctl.laws.OutputFeedbackBatch`
is the law on a Kalman filter's estimates (``digital_controller(feedback="output")``), each
member reading its plant through its own seeded `Sensors` (quantised encoders, noisy and
biased gauges), bit for bit the single run's where measured.

Quanser's lab loop is a law on the readings too (`tlfmctl.rig.QuanserBatch`, its current
commands through each plant's drives), run by `law_runs` as `sampled_runs` runs a
controller of `CONTROLLERS`. What it does not do yet: a controller system of one's own,
and a slow or fast law registered by a user; those run through `simulate` one at a time.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from .closedloop import (DIVERGENCE_LIMITS, LoopResponse, SimulationDiverged, design_arm,
                         design_gains, same_model, sampled_run_labels)
from .closedloop.wiring import member_angles
from .controllers import (DISTURBANCE_AMPLITUDE, disturbance_system, modal_map,
                          paper_reference, signal_labels)
from .estimation import design_estimator
from .model import SMALL_DEFLECTION_RANGE, TLFM
from .laws import DigitalLawBatch, OutputFeedbackBatch, check_output_delay, member_matvec
from .params import check_bool, check_count, check_instance, check_positive
from .registry import controller_spec
from .sensors import Sensors, encoder_resolution, gauge_matrix, quantise
from .stepping import (ArmBatch, arms_of_one_count, held_batch_stepper, run_times,
                       sample_grid, sample_substeps, substep_plan)

__all__ = ["ArmBatch", "DigitalLawBatch", "OutputFeedbackBatch", "BatchResponse",
           "held_batch_stepper", "law_runs", "member_estimators", "sampled_batch_response",
           "sampled_runs"]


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


def _check_members(law, plants):
    """A ValueError unless `law` and `plants` are batches of one size whose plants hold
    at least their design models' modes."""
    if not isinstance(law, DigitalLawBatch) and not getattr(law, "reads_sensors", False):
        raise ValueError(f"law must be a DigitalLawBatch, or a law on the sensors' readings "
                         f"(an OutputFeedbackBatch, `tlfmctl.rig.QuanserBatch`), got "
                         f"{type(law).__name__}")
    if not isinstance(plants, ArmBatch):
        raise ValueError(f"plants must be an ArmBatch, got {type(plants).__name__}")
    if plants.size != law.size:
        raise ValueError(f"plants hold {plants.size} members, law {law.size}")
    for i, (d, p) in enumerate(zip(law.designs or (), plants.arms)):
        if any(cp < cd for cp, cd in zip(p.n_modes, d.n_modes)):
            raise ValueError(f"plants[{i}] has n_modes={p.n_modes}, fewer than its design "
                             f"model's {d.n_modes}")


def _batch_substeps(plants, ts, per_output, substeps):
    """Integration steps per sample: `substeps` checked, or the members' largest
    `sample_substeps`."""
    if substeps is None:
        return max(sample_substeps(p, ts, per_output) for p in plants.arms)
    sub = int(substeps)
    if sub < 1 or sub != substeps or sub % per_output:
        raise ValueError(f"substeps must be a positive multiple of {per_output}, got "
                         f"{substeps!r}")
    return sub


def _batch_command(law, plants, saturate):
    """``command(out) -> (tau, current or None)``: the laws' torques (B, 2) clipped to
    each plant's torque limits (`saturate` True), or through its drives ("current": the
    design model's torque constant to current, clipped to the plant's current limits,
    the plant's torque constant back), or as they are."""
    torque_limit = np.array([p.params.torque_limit for p in plants.arms], dtype=float)
    amps = np.array([p.params.current_limit for p in plants.arms], dtype=float)
    gain = np.array([p.params.torque_per_amp for p in plants.arms], dtype=float)
    if getattr(law, "commands", "torque") == "current":   # its outputs start with currents
        def currents(out):
            amp = np.clip(out[:, :2], -amps, amps) if saturate else out[:, :2]
            return gain * amp, amp
        return currents
    design_gain = np.array([d.params.torque_per_amp for d in law.designs], dtype=float)

    def command(out):
        u = out[:, :2]
        if saturate == "current":
            amp = np.clip(u / design_gain, -amps, amps)
            return gain * amp, amp
        return (np.clip(u, -torque_limit, torque_limit) if saturate else u), None
    return command


class _BatchRecord:
    """What `sampled_batch_response` records of B members: their output rows, states
    and times, and which members stopped and why (a stopped member's rows are NaN)."""

    _SIGNALS = ["theta[0]", "theta[1]", "dtheta[0]", "dtheta[1]", "tip[0]", "tip[1]"]

    def __init__(self, plants, gauge, tip, dist, n_labels, n_rec, keep_states, what,
                 columns=(6, 7, 2, 3, 4, 5)):
        self.columns = list(columns)   # the law's outputs recorded, in the run's order
        b, n = plants.size, plants.n_dof
        self.b, self.n, self.gauge, self.tip, self.dist, self.what = b, n, gauge, tip, dist, what
        self.limits = np.concatenate([
            np.full((b, 2), DIVERGENCE_LIMITS["theta"]),
            np.full((b, 2), DIVERGENCE_LIMITS["dtheta"]),
            SMALL_DEFLECTION_RANGE * np.array([p.params.link_length for p in plants.arms])],
            1)
        self.outputs = np.full((b, n_labels, n_rec), np.nan)
        self.states = np.full((b, 2 * n, n_rec), np.nan) if keep_states else None
        self.times = np.empty(n_rec)
        self.stopped = np.zeros(b, dtype=bool)
        self.diverged = [None] * b
        self._column = 0
        self._empty = np.zeros(0)

    def screen(self, t, x):
        """Stop the running members whose state at `t` left its range or is not finite."""
        n = self.n
        q, qd = x[:, :n], x[:, n:]
        ratio = np.abs(np.concatenate([q[:, :2], qd[:, :2], member_matvec(self.tip, q)], 1)
                       ) / self.limits
        ratio = np.where(np.isfinite(ratio), ratio, np.inf)
        bad = (ratio.max(axis=1) >= 1.0) | ~np.all(np.isfinite(x), axis=1)
        for i in np.nonzero(bad & ~self.stopped)[0]:
            signal = self._SIGNALS[int(ratio[i].argmax())]
            self.diverged[i] = SimulationDiverged(
                f"{self.what} diverged at t = {t:.4f} s: member {i}: {signal} left its range "
                f"(|theta| < 2 pi rad, |dtheta| < 100 rad/s, |tip| < "
                f"{SMALL_DEFLECTION_RANGE:g} l)", t, signal)
            self.stopped[i] = True

    def screen_law(self, t, out):
        """Stop the running members whose law's output at `t` is not finite (zeroed)."""
        bad = ~np.all(np.isfinite(out), axis=1) & ~self.stopped
        for i in np.nonzero(bad)[0]:
            self.diverged[i] = SimulationDiverged(
                f"the digital controller of member {i} produced a non-finite output "
                f"at t = {t:.4f} s", t, "controller")
        self.stopped[bad] = True
        out[bad] = 0.0

    def keep(self, t, x, out, tau, current, ref, readings=None):
        """One recorded point: the members' signals at `t` (NaN for the stopped): the
        law's outputs of `columns`, and with a law on the sensors the sample's
        `readings` (B, 4) too."""
        n, b = self.n, self.b
        q, qd = x[:, :n], x[:, n:]
        parts = [q[:, :2], qd[:, :2], np.broadcast_to(ref[0], (b, 2)), q[:, 2:], qd[:, 2:],
                 member_matvec(self.tip, q), member_matvec(self.gauge, q),
                 out[:, self.columns], tau]
        if readings is not None:
            parts.append(readings)
        if current is not None:
            parts.append(current)
        if self.dist is not None:
            parts.append(self.dist(0.0, self._empty, np.concatenate(
                [q[:, :2], qd[:, :2]], axis=1).T, None).T)
        row = np.concatenate(parts, axis=1)
        row[self.stopped] = np.nan
        i = self._column
        self.outputs[:, :, i] = row
        if self.states is not None:
            self.states[:, :, i] = np.where(self.stopped[:, None], np.nan, x)
        self.times[i] = t
        self._column += 1


def _member_sensors(sensors, b):
    """`sensors` as one `Sensors` per member (one for all repeated), each checked."""
    sensors = tuple(sensors) if isinstance(sensors, (list, tuple)) else (sensors,) * b
    if len(sensors) != b:
        raise ValueError(f"sensors must be one Sensors or one per member ({b}), got "
                         f"{len(sensors)}")
    for i, s in enumerate(sensors):
        check_instance(f"sensors[{i}]", s, Sensors)
    return sensors


def _batch_reader(sensors, plants, samples):
    """``read(k, q) -> y`` (B, 4): the members' encoder and gauge readings at sample k,
    as `Sensors.reader` reads each plant (its own seeded noise, drawn for the whole run
    at once: the same numbers as one draw per sample)."""
    sensors = _member_sensors(sensors, plants.size)
    quantised = np.array([s.quantised for s in sensors])
    resolution = np.array([encoder_resolution(p) for p in plants.arms], dtype=float)
    gauge = np.stack([gauge_matrix(p) for p in plants.arms])
    bias = np.array([s.gauge_bias for s in sensors], dtype=float)
    rms = np.array([s.gauge_noise for s in sensors], dtype=float)
    noise = np.stack([np.random.default_rng(s.seed).standard_normal((samples + 1, 2))
                      for s in sensors], axis=1)

    def read(k, q):
        theta = q[:, :2]
        if quantised.any():
            theta = np.where(quantised[:, None], quantise(theta, resolution), theta)
        return np.concatenate([theta, member_matvec(gauge, q) + bias + rms * noise[k]], 1)
    return read


def sampled_batch_response(law, plants, *, T=10.0, output_dt=1e-3, theta0=None,
                           trajectory=paper_reference, disturbance=True, saturate=False,
                           sensor_points=None, substeps=None, keep_states=False,
                           name=None, sensors=None):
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
    sensors : Sensors or sequence of Sensors, optional
        With an `tlfmctl.laws.OutputFeedbackBatch` law (and only then): what each member
        reads (one for all or one per member, each its own seed), as
        ``simulate(..., sensors=)`` reads its plant; the run then records the readings
        (``theta_m[i]``, ``defl_m[i]``) and the filter's estimates.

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
    _check_members(law, plants)
    output = getattr(law, "reads_sensors", False)
    if output != (sensors is not None):
        raise ValueError("sensors= goes with a law on the sensors' readings (an "
                         "OutputFeedbackBatch, a QuanserBatch), and such a law needs "
                         f"sensors=; got {type(law).__name__} with sensors={sensors!r}")
    T, output_dt = run_times(T, output_dt)
    if saturate != "current":
        saturate = check_bool("saturate", saturate)
    disturbance = check_bool("disturbance", disturbance)
    ts = law.sample_time
    per_output, every, samples = sample_grid(T, output_dt, ts)
    b, n = plants.size, plants.n_dof
    m_p = n - 2
    sub = _batch_substeps(plants, ts, per_output, substeps)
    h = ts / sub
    record = sub // per_output
    theta0 = member_angles(theta0, b)
    tmap = None if output else np.stack([
        modal_map(d, p, sensor_points) if sensor_points is not None or not same_model(d, p)
        else np.eye(law.n_flex) for d, p in zip(law.designs, plants.arms)])
    gauge = np.stack([gauge_matrix(p) for p in plants.arms])
    tip = np.stack([p.tip_matrix for p in plants.arms])
    dist = disturbance_system().outfcn if disturbance else None
    command = _batch_command(law, plants, saturate)
    hold = held_batch_stepper(plants, h, DISTURBANCE_AMPLITUDE if disturbance else 0.0)
    x0 = np.zeros((b, 2 * n))
    x0[:, :2] = theta0
    x = x0.copy()
    read = _batch_reader(sensors, plants, samples) if output else None
    y = read(0, x[:, :n]) if output else None     # one reading per sample
    xc = law.initial_state(y) if output else law.initial_state()
    n_rec = sum(per_output for k in range(samples) if k % every == 0) + (samples % every == 0)
    columns, law_labels = getattr(law, "record", ((6, 7, 2, 3, 4, 5), signal_labels(
        "s", 2) + signal_labels("tau_s", 2) + signal_labels("tau_f", 2)))
    labels = sampled_run_labels(m_p, law_labels, measured=output,
                                current=(saturate == "current"
                                         or getattr(law, "commands", "torque") == "current"),
                                disturbance=dist is not None)
    rec = _BatchRecord(plants, gauge, tip, dist, len(labels), n_rec, keep_states,
                       f"sampled simulation of {name or 'batch'!r}", columns)
    stopped = rec.stopped

    def reference(t):
        return [np.asarray(v, dtype=float).ravel() for v in trajectory(t)]

    with np.errstate(all="ignore"):
        for k in range(samples + 1):
            t = k * ts
            ref = reference(t)
            rec.screen(t, x)
            if stopped.any():          # a stopped member holds a harmless state
                x[stopped] = x0[stopped]
                xc[stopped] = 0.0
            q, qd = x[:, :n], x[:, n:]
            if output:
                if k:
                    y = read(k, q)
                out, xc = law.step(xc, y, ref, t)
            else:
                x_fast = np.concatenate([member_matvec(tmap, q[:, 2:]),
                                         member_matvec(tmap, qd[:, 2:])], axis=1)
                out, xc = law.step(xc, q[:, :2], qd[:, :2], x_fast, ref)
            rec.screen_law(t, out)
            tau, current = command(out)
            if k == samples:
                if k % every == 0:
                    rec.keep(t, x, out, tau, current, ref, y)
                break
            step = hold(t, x, tau)
            if k % every:
                x = step(t, x, sub, stopped)
                continue
            for j in range(0, sub, record):
                tj = t + j * h
                rec.keep(tj, x, out, tau, current, ref if j == 0 else reference(tj), y)
                x = step(tj, x, record, stopped)
    state_labels = (list(plants.arms[0].state_names) + signal_labels("dtheta", 2)
                    + signal_labels("deta", m_p))
    return BatchResponse(rec.times, rec.outputs, rec.states, labels, state_labels,
                         rec.diverged, name or "batch", ts, sub, samples)


def member_estimators(designs, sensors, ts):
    """Each member's Kalman filter, as `simulate(sensors=)` designs it: on its design
    model for its sensors' gauge noise (the rig's where they have none), each distinct
    one designed once."""
    made, out = {}, []
    for design, s in zip(designs, sensors):
        noisy = min(s.gauge_noise) > 0
        key = (id(design), tuple(s.gauge_noise) if noisy else None)
        if key not in made:
            made[key] = design_estimator(design, ts, sensors=s if noisy else None)
        out.append(made[key])
    return out


def sampled_runs(controller="composite", plants=None, *, arm=None, gains=None,
                 sample_time=0.002, T=10.0, output_dt=1e-3, theta0=None,
                 trajectory=paper_reference, disturbance=True, saturate=False, delay=False,
                 phi=1.0, sensor_points=None, chunk=64, keep_states=True, remodel=False,
                 sensors=None):
    """Many digital runs of one controller, batched: member i is
    ``simulate(controller, T=T, arm=arm, gains=gains, plant=plants[i],
    sample_time=sample_time, ...)`` to round-off (with `sensors`, ``sensors=sensors[i]``:
    the controller on the rig's readings through its Kalman filter).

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
    sensors : Sensors or sequence of Sensors, optional
        Output feedback: each member reads its plant through these (one for all, or one
        per member with its own seed), and its controller is
        ``digital_controller(arm, controller, sample_time, gains, feedback="output")``
        with the Kalman filter `simulate` designs for them
        (`tlfmctl.estimation.design_estimator`, for their gauge noise, or the rig's
        where they have none). Not with `delay`.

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
    check_count("chunk", chunk)
    spec = controller_spec(controller)
    ts = check_positive("sample_time", sample_time, "s")
    sample_grid(*run_times(T, output_dt), ts)     # before a design that may take seconds
    if gains is None:
        if len(set(map(id, designs))) > 1:
            raise ValueError("gains must be given when each plant has its own design model")
        gains = design_gains(designs[0], spec.name, sample_time=ts)
    gains = tuple(gains) if isinstance(gains, (list, tuple)) else (gains,) * b
    if len(gains) != b:
        raise ValueError(f"gains must be one Gains or one per plant ({b}), got {len(gains)}")
    if sensors is not None:
        sensors = _member_sensors(sensors, b)
        check_output_delay(delay)
        estimators = member_estimators(designs, sensors, ts)

    def make_law(part):
        law = DigitalLawBatch([designs[i] for i in part], [gains[i] for i in part],
                              spec.name, ts, phi=phi, delay=delay, remodel=remodel)
        if sensors is not None:
            law = OutputFeedbackBatch(law, [estimators[i] for i in part])
        return law

    results = law_runs(make_law, plants, sample_time=ts, sensors=sensors, chunk=chunk,
                       group=lambda i: designs[i].n_modes, T=T, output_dt=output_dt,
                       theta0=theta0, trajectory=trajectory, disturbance=disturbance,
                       saturate=saturate, sensor_points=sensor_points,
                       keep_states=keep_states, name=spec.name)
    for i, response in enumerate(results):
        if not isinstance(response, SimulationDiverged):
            response.n_modes = plants[i].n_modes
            response.design_modes = designs[i].n_modes
            response.design_model = designs[i].fingerprint
    return results


def law_runs(make_law, plants, *, sample_time, sensors=None, chunk=64, group=None,
             T=10.0, output_dt=1e-3, theta0=None, **options):
    """Many digital runs batched, the law of each batch made by ``make_law(members)`` (a
    `DigitalLawBatch`, or a law on the sensors' readings with `sensors`, one per plant):
    the members grouped by what their single runs take (mode count, sub-steps, RK4 or
    ROS2, and ``group(i)`` if given) and each group run in batches of at most `chunk`
    (`sampled_batch_response`, its `options`). `sampled_runs` is this for a controller
    of `CONTROLLERS`; Quanser's loop is ``make_law = lambda members:
    rig.QuanserBatch(params, len(members))``.

    Returns
    -------
    list of LoopResponse or SimulationDiverged
        In the plants' order.

    Examples
    --------
    >>> from tlfmctl import TLFM
    >>> from tlfmctl.rig import QuanserBatch
    >>> from tlfmctl.sensors import Sensors
    >>> runs = law_runs(lambda m: QuanserBatch(size=len(m)), [TLFM(), TLFM()],
    ...                 sample_time=0.002, sensors=[Sensors(seed=0), Sensors(seed=1)],
    ...                 T=0.1, saturate="current")
    >>> [c for c in runs[0].output_labels if c.startswith("current")], runs[0].outputs.shape
    (['current_cmd[0]', 'current_cmd[1]', 'current[0]', 'current[1]'], (36, 101))
    """
    plants = tuple(plants) if isinstance(plants, (list, tuple)) else (plants,)
    for i, p in enumerate(plants):
        check_instance(f"plants[{i}]", p, TLFM)
    b = len(plants)
    check_count("chunk", chunk)
    ts = check_positive("sample_time", sample_time, "s")
    per_output, _, _ = sample_grid(*run_times(T, output_dt), ts)
    theta0 = member_angles(theta0, b)
    if sensors is not None:
        sensors = _member_sensors(sensors, b)
    groups = {}
    for i, p in enumerate(plants):
        sub, stiff = substep_plan(p, ts, per_output)
        key = (p.n_modes, None if group is None else group(i), sub, stiff)
        groups.setdefault(key, []).append(i)
    results = [None] * b
    for (_, _, sub, _), members in groups.items():
        for start in range(0, len(members), chunk):
            part = members[start:start + chunk]
            batch = sampled_batch_response(
                make_law(part), ArmBatch([plants[i] for i in part]), T=T,
                output_dt=output_dt, theta0=theta0[part], substeps=sub,
                sensors=None if sensors is None else [sensors[i] for i in part], **options)
            for j, i in enumerate(part):
                try:
                    results[i] = batch.response(j)
                except SimulationDiverged as error:
                    results[i] = error
    return results
