"""The sampled-data engine of one run: the controller at its samples, the arm integrated
between them under the held torque (`tlfmctl.stepping`), sensors, delay and saturation."""

from __future__ import annotations

import numpy as np

from ..controllers import DISTURBANCE_AMPLITUDE, modal_map, signal_labels
from ..sensors import gauge_matrix
from ..stepping import ArmBatch, held_batch_stepper, held_stepper, sample_grid, sample_substeps
from .digital import DigitalController
from .divergence import DivergenceWatch, SimulationDiverged, out_of_range
from .response import LoopResponse, sampled_run_labels
from .wiring import disturbance_block, same_model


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


def _held(plant, h, disturbance, rhs):
    """The run's stepper: the compiled one (`held_batch_stepper`, a batch of one) for the
    paper's disturbance or none, `held_stepper` on ``rhs`` for a block of the caller's."""
    if disturbance is not True and disturbance is not False:
        return held_stepper(plant, h, rhs)
    batch = held_batch_stepper(ArmBatch([plant]), h,
                               DISTURBANCE_AMPLITUDE if disturbance else 0.0)

    def hold(t, x, tau):
        step = batch(t, x[None], np.asarray(tau, dtype=float)[None])
        return lambda tj, x, count=1: step(tj, x[None], count)[0]
    return hold


def _controller_start(ctrl, u0):
    """The digital controller's state at t = 0: zero, with the estimator of a
    `DigitalController` (if it has one) started from the first reading `u0`; a
    controller system of one's own starts at zero."""
    estimator = ctrl.estimator if isinstance(ctrl, DigitalController) else None
    xc = np.zeros(ctrl.nstates)
    if estimator is not None:
        xc[:estimator.nstates] = estimator.initial_state(u0[:4])
    return xc


def sampled_response(ctrl, design, plant, *, T, output_dt, x0, trajectory, disturbance,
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
    block = disturbance_block(disturbance)
    dist = None if block is None else block.outfcn
    empty = np.zeros(0)
    watch = DivergenceWatch(plant)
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

    hold = _held(plant, h, disturbance, rhs)
    tip = plant.tip_matrix
    extra = [i for i, label in enumerate(ctrl.output_labels) if not label.startswith("tau[")]
    order = {"s": 0, "tau_s": 1, "tau_f": 2}
    extra.sort(key=lambda i: order.get(ctrl.output_labels[i].partition("[")[0], 3))
    measured = sensors is not None
    x = np.array(x0, dtype=float)
    times, rows, states, sample_times = [], [], [], ts * np.arange(samples)
    first = signals(x, reference(0.0))
    u0 = np.concatenate([first[g] for g, _ in reads])
    xc = _controller_start(ctrl, u0)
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
                raise out_of_range(f"sampled simulation of {name!r}", t,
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
            if k % every:
                x = step(t, x, sub)
                continue
            for j in range(0, sub, record):
                tj = t + j * h
                keep(tj, x, out, tau, current, values, ref if j == 0 else reference(tj))
                x = step(tj, x, record)
    labels = sampled_run_labels(m_p, [ctrl.output_labels[i] for i in extra],
                                measured=measured, current=current is not None,
                                disturbance=dist is not None)
    outputs = np.array(rows).T
    if dist is None:                 # the rows carry a zero disturbance: left out
        outputs = outputs[:-2]
    return LoopResponse(np.array(times), outputs, np.array(states).T, output_labels=labels,
                        state_labels=list(plant.state_names) + signal_labels("dtheta", 2)
                        + signal_labels("deta", m_p), sysname=name, issiso=False,
                        n_modes=plant.n_modes, design_modes=design.n_modes,
                        design_model=design.fingerprint, sample_time=ts,
                        sample_times=sample_times, substeps=sub)
