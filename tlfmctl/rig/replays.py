"""A measured run replayed on the model: the logged reference and Quanser's loop on the arm
(`replay`, `replay_batch`, through the batched engine)."""

from __future__ import annotations

import numpy as np

from ..closedloop import SimulationDiverged
from ..engine import ArmBatch, held_batch_stepper
from ..model import SMALL_DEFLECTION_RANGE, TLFM
from ..params import TLFMParams, check_instance
from ..sensors import encoder_resolution, gauge_matrix, quantise
from ..stepping import substep_plan
from .quanser import QUANSER_GAINS, check_feedback, check_run, quanser_gains, quanser_law
from .runs import RigRun


def replay(run, params=None, *, n_modes=2, feedback="full"):
    """Quanser's loop (`quanser_lqr`) on the arm model against a run's references.

    At each sample of the run the controller reads the model's encoder angles
    (`tlfmctl.sensors.quantise`) and gauge angles (`tlfmctl.sensors.gauge_matrix`) and
    the run's logged references; its current command, held, drives the arm through the
    drives (as `tlfmctl.sensors.drive_system`: torque per amp, current limits); the arm,
    from rest, is integrated between samples (`tlfmctl.engine.held_batch_stepper`, the
    rules of `tlfmctl.closedloop.held_stepper`). It is `replay_batch` with one member.

    Parameters
    ----------
    run : RigRun
        Its ``t_s`` and reference columns are used (its sample time must be the
        controller's, `QUANSER_SAMPLE_TIME`).
    params : TLFMParams, optional
        The arm; default the datasheet arm, `TLFMParams()` (see `identified_params`).
    n_modes : int or pair of int
    feedback : {"full", "partial"}
        Quanser's full- or partial-state feedback.

    Returns
    -------
    RigRun
        The columns of `COLUMNS`: references as logged, encoder angles, the deflection
        the controller saw (its filtered gauge angle), the current command and, as the
        measured current, the command within the current limits (an ideal amplifier).

    Raises
    ------
    tlfmctl.closedloop.SimulationDiverged
        When the arm leaves its range (abs(theta) > 2 pi, tip beyond 0.2 l): the time
        and the signal.

    Examples
    --------
    >>> from tlfmctl.rig import COLUMNS, identified_params, load_run
    >>> short = load_run("quanser_2dsfl_fsf").window(0.0, 0.2)
    >>> sim = replay(short, identified_params())
    >>> list(sim.data) == list(COLUMNS), len(sim.t)
    (True, 100)
    """
    params = TLFMParams() if params is None else params
    result = replay_batch(run, [params], n_modes=n_modes, feedback=feedback)[0]
    if isinstance(result, SimulationDiverged):
        raise result
    return result


def replay_batch(run, params, *, n_modes=2, feedback="full"):
    """`replay` of one run on many arms at once, through the batched engine
    (`tlfmctl.engine.ArmBatch`, `tlfmctl.engine.held_batch_stepper`, Quanser's loop as
    one array kernel): member i is ``replay(run, params[i])`` (bit for bit on RK4 and
    on ROS2 steps; the tests hold it to 1e-12). Members are grouped by the sub-steps
    their single replays take.

    Parameters
    ----------
    run : RigRun
    params : sequence of TLFMParams
    n_modes, feedback
        As in `replay`, the same for every member.

    Returns
    -------
    list of RigRun or SimulationDiverged
        In the members' order; a member whose arm left its range is its
        `SimulationDiverged` (the others run on).

    Examples
    --------
    >>> from tlfmctl.rig import COLUMNS, identified_params, load_run
    >>> short = load_run("quanser_2dsfl_fsf").window(0.0, 0.2)
    >>> sims = replay_batch(short, [identified_params(), TLFMParams()])
    >>> [len(s.t) for s in sims]
    [100, 100]
    """
    check_run(run)
    params = list(params) if isinstance(params, (list, tuple)) else None
    if not params:
        raise ValueError("params must be a non-empty list of TLFMParams")
    for i, p in enumerate(params):
        check_instance(f"params[{i}]", p, TLFMParams)
    feedback = check_feedback(feedback)
    ts = run.sample_time
    arms = [TLFM(p, n_modes) for p in params]
    groups = {}
    for i, arm in enumerate(arms):
        groups.setdefault(substep_plan(arm, ts), []).append(i)
    results = [None] * len(params)
    for (sub, _), members in groups.items():
        for i, r in zip(members, _replay_group(run, [params[i] for i in members],
                                               [arms[i] for i in members], sub, feedback)):
            results[i] = r
    return results


def _replay_group(run, params, arms, sub, feedback):
    """`replay_batch` for members that take the same sub-steps."""
    ts = run.sample_time
    b = len(arms)
    batch = ArmBatch(arms)
    n = batch.n_dof
    gains = quanser_gains(QUANSER_GAINS, feedback)
    output, update = quanser_law(gains, np.array([p.current_limit for p in params]).T, ts)
    resolution = np.array([encoder_resolution(p) for p in params])
    gauge = np.stack([gauge_matrix(a) for a in arms])
    gain = np.array([p.torque_per_amp for p in params])
    amps = np.array([p.current_limit for p in params])
    limit_tip = SMALL_DEFLECTION_RANGE * np.array([p.link_length for p in params])
    tip = np.stack([arm.tip_matrix for arm in arms])
    refs = np.radians(np.stack([run["theta1_ref_deg"], run["theta2_ref_deg"]]))
    h = ts / sub

    hold = held_batch_stepper(batch, h)
    x = np.zeros((b, 2 * n))
    xc = np.zeros((10, b))
    samples = len(run.t)
    out = np.full((samples, 6, b), np.nan)
    failed = [None] * b
    stopped = np.zeros(b, dtype=bool)
    with np.errstate(all="ignore"):
        for k in range(samples):
            t = k * ts
            q = x[:, :n]
            bad = ~(np.all(np.isfinite(x), axis=1) & np.all(np.abs(x[:, :2]) < 2 * np.pi, 1)
                    & np.all(np.abs((tip @ q[..., None])[..., 0]) < limit_tip, 1)) & ~stopped
            for i in np.nonzero(bad)[0]:
                failed[i] = SimulationDiverged(
                    f"replay of {run.name!r} on the model diverged at t = {t:.4f} s "
                    "(joint angle beyond 2 pi rad or tip beyond 0.2 l)", t, "state")
            if bad.any():
                stopped |= bad
                x[stopped] = 0.0
                xc[:, stopped] = 0.0
            enc = quantise(x[:, :2], resolution)
            u = np.concatenate([enc.T, (gauge @ q[..., None])[..., 0].T,
                                np.broadcast_to(refs[:, k:k + 1], (2, b))])
            y = output(t, xc, u)
            xc = update(t, xc, u)
            current = y[:2]
            out[k] = np.concatenate([enc.T, y[4:6], current])
            x = hold(t, x, gain * np.clip(current.T, -amps, amps))(t, x, sub, stopped)
    deg = np.degrees
    results = []
    for i, p in enumerate(params):
        if failed[i] is not None:
            results.append(failed[i])
            continue
        o, limits = out[:, :, i], amps[i]
        data = {"t_s": run.t.copy(), "theta1_ref_deg": run["theta1_ref_deg"].copy(),
                "theta1_deg": deg(o[:, 0]), "defl1_deg": deg(o[:, 2]),
                "theta2_ref_deg": run["theta2_ref_deg"].copy(), "theta2_deg": deg(o[:, 1]),
                "defl2_deg": deg(o[:, 3]), "current1_cmd_A": o[:, 4],
                "current1_A": np.clip(o[:, 4], -limits[0], limits[0]),
                "current2_cmd_A": o[:, 5],
                "current2_A": np.clip(o[:, 5], -limits[1], limits[1])}
        results.append(RigRun(data, f"replay of {run.name}", f"replay ({feedback} feedback)"))
    return results
