"""The rig's sensors and the controllers' model of the rig (gauge noise, the logged
references, `design_params`), and output feedback on them against Quanser's LQR
(`sensor_study`)."""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np

from ..closedloop import (SimulationDiverged, central_jacobian, design_gains, digital_controller,
                          law_state_space, rest_plant, simulate)
from ..controllers import StepReference, paper_reference
from ..delays import sampled_delay_margin
from ..engine import law_runs
from ..estimation import design_estimator
from ..model import TLFM
from ..params import IDENTIFIED_PARAMS, TLFMParams, check_array, check_instance, check_real
from ..sensors import Sensors, gauge_matrix
from ..workers import check_progress
from ..studies.jobs import check_executor, run_jobs
from ..studies import (MonteCarloResult, digital_delay_margin, reference_moves, run_metrics,
                       step_metrics, step_settling)
from .quanser import (QUANSER_BIAS_WINDOW, QUANSER_GAUGE_FILTER, QUANSER_SAMPLE_TIME,
                      QuanserBatch, quanser_lqr)
from .runs import RigRun, load_run


def raw_gauge(run):
    """The gauge angles before Quanser's filter (rad), shape (2, samples - 2): its
    forward-Euler low-pass (`QUANSER_GAUGE_FILTER`) inverted exactly from the logged,
    filtered deflections (the logged deflection is the filter's output; its rate the
    first difference; the input then follows from the filter's second equation).
    The last two samples have no successor and are dropped.

    Examples
    --------
    >>> raw = raw_gauge(load_run("quanser_2dsfl_fsf"))
    >>> raw.shape
    (2, 9717)
    """
    ts = run.sample_time
    w, z = 2 * math.pi * QUANSER_GAUGE_FILTER[0], QUANSER_GAUGE_FILTER[1]
    out = []
    for column in ("defl1_deg", "defl2_deg"):
        y = np.radians(run[column])
        rate = np.diff(y) / ts
        out.append((np.diff(rate) / ts + 2 * z * w * rate[:-1]) / w**2 + y[:-2])
    return np.array(out)


QUIET_AFTER = 1.0
"""A quiet stretch of a run (s): both references constant for at least this long since
either last moved, until either moves again (and at least 0.4 s of it)."""


def _quiet_stretches(run, settle=QUIET_AFTER, least=0.4):
    t = run.t
    moves = t[reference_moves([run["theta1_ref_deg"], run["theta2_ref_deg"]], 1e-9)]
    bounds = np.concatenate([[t[0] - settle], moves, [t[-1] + t[1] - t[0]]])
    out = []
    for a, b in zip(bounds[:-1], bounds[1:]):
        if b - (a + settle) >= least:
            out.append((a + settle, b))
    return out


def gauge_noise_rms(run):
    """RMS of the white noise on each gauge angle (rad), measured in a run's quiet
    stretches (`QUIET_AFTER`): on the raw gauge angle (`raw_gauge`), the second-difference
    estimate std(diff(x, 2)) / sqrt(6), exact for white noise, which passes the arm's
    slow ringing (2-6 Hz) at (2 pi f T)^2 < 0.5 %; the median over the stretches.

    Returns
    -------
    rms : ndarray, shape (2,)
    stretches : list of (start, stop, rms pair)
        Each stretch's estimate.

    Examples
    --------
    >>> rms, stretches = gauge_noise_rms(load_run("quanser_2dsfl_fsf"))
    >>> [f"{v:.3g}" for v in rms], len(stretches)
    (['0.000131', '0.00015'], 8)
    """
    if not isinstance(run, RigRun):
        raise ValueError(f"run must be a RigRun, got {type(run).__name__}")
    raw = raw_gauge(run)
    t = run.t[:raw.shape[1]]
    stretches = []
    for a, b in _quiet_stretches(run):
        keep = (t >= a) & (t < b)
        if keep.sum() < 10:
            continue
        rms = np.diff(raw[:, keep], 2).std(axis=1) / math.sqrt(6)
        stretches.append((float(a), float(b), rms))
    if not stretches:
        raise ValueError(f"run {run.name!r} has no quiet stretch ({QUIET_AFTER} s with both "
                         "references constant)")
    return np.median([s[2] for s in stretches], axis=0), stretches


class TabulatedReference:
    """A trajectory of `tlfmctl.closedloop.simulate` from a table: ``reference(t) ->
    (theta_d, dtheta_d, ddtheta_d)`` interpolated linearly between the table's points
    ``t`` (``_ts`` apart), the angle held and the rates zero after ``duration``. The
    ground of `LoggedReference` and `tlfmctl.rig.ShapedReference`, which fill
    ``t``, ``_ts``, ``duration`` and ``_table`` (shape (3, 2, len(t)))."""

    def __call__(self, t):
        t = check_real("t", t)
        k = min(max(t / self._ts, 0.0), len(self.t) - 1.0)
        i = min(int(k), len(self.t) - 2)
        w = k - i
        value = (1 - w) * self._table[:, :, i] + w * self._table[:, :, i + 1]
        if t > self.duration:
            value[1:] = 0.0
        return value[0], value[1], value[2]


class LoggedReference(TabulatedReference):
    """A run's logged references as a trajectory of `tlfmctl.closedloop.simulate`:
    ``reference(t) -> (theta_d, dtheta_d, ddtheta_d)`` (rad, rad/s, rad/s^2), the
    angles interpolated linearly between samples, the rates and accelerations central
    differences of the samples (the rig's rate and acceleration limiters make them
    piecewise smooth), held at the last sample after the run.

    Examples
    --------
    >>> ref = LoggedReference(load_run("quanser_2dsfl_fsf"))
    >>> [round(float(v), 3) for v in ref(0.3)[1]], ref.duration
    ([-1.335, 0.0], 19.436)
    """

    def __init__(self, run):
        if not isinstance(run, RigRun):
            raise ValueError(f"run must be a RigRun, got {type(run).__name__}")
        self.t = run.t - run.t[0]
        self.duration = float(self.t[-1])
        ts = run.sample_time
        theta = np.radians(np.stack([run["theta1_ref_deg"], run["theta2_ref_deg"]]))
        rate = np.gradient(theta, ts, axis=1)
        self._table = np.stack([theta, rate, np.gradient(rate, ts, axis=1)])
        self._ts = ts



def design_params(params=None):
    """The controllers' model of a rig arm: its Coulomb friction left out (its rest
    linearisation, slope F / v_s, locks the joints: docs/rig.md) and its torque limits
    what its drives give at their current limits (torque_per_amp x current_limit).

    Examples
    --------
    >>> p = design_params()
    >>> p.joint_coulomb, [round(v, 3) for v in p.torque_limit]
    ((0.0, 0.0), [4.409, 1.039])
    """
    params = IDENTIFIED_PARAMS if params is None else params
    check_instance("params", params, TLFMParams)
    limit = tuple(float(k * i) for k, i in zip(params.torque_per_amp, params.current_limit))
    return params.replace(joint_coulomb=(0.0, 0.0), torque_limit=limit)


SENSOR_SCENARIOS = ("square_waves", "paper", "anchor_step")
"""The scenarios of `sensor_study`: the shipped run's logged 0.1 Hz square waves (25 and
10 deg through the rig's rate limiters, 19.4 s, from rest, no disturbance), the
paper's (10 s, eqs. (42)-(43), theta1(0) = 0.05 rad, its disturbance) and the measured
anchors' step (`ANCHOR_STEP`)."""


ANCHOR_STEP = {"step_deg": 20.0, "at_s": 0.5, "after_s": 5.0, "current_limit_A": 0.9}
"""The step of the measured anchors (`ANCHOR_STEP_MEASURED`): joint 1's reference +20 deg
at 0.5 s from rest (joint 2 held at 0), 5 s after it, joint 1's drive limited to 0.9 A;
no disturbance."""


ANCHOR_STEP_MEASURED = {
    "LQG": {"rise_time_s": 0.76, "overshoot_pct": 3.5, "max_tip_deflection_deg": 1.64,
            "steady_error_deg": 0.04},
    "mixed-sensitivity H-infinity": {"rise_time_s": 0.93, "overshoot_pct": 16.8,
                                     "max_tip_deflection_deg": 1.91,
                                     "steady_error_deg": 0.52}}
"""Step responses measured on a real Quanser 2DSFL (github.com/basta/quanser-2-dof-serial-
flexible-link, stage 1: `ANCHOR_STEP`), two designs of that project's own (an LQG and a
mixed-sensitivity H-infinity controller) that this toolbox does not have: anchors for the
size of what a real rig does under such a step, not a replay of those controllers."""


SETTLE_BAND = math.radians(0.5)
"""Issue 12's tracking band on the square waves (rad)."""


SETTLE_WITHIN = 1.5
"""... reached within this long after each step (s)."""


@dataclasses.dataclass
class SensorStudy:
    """What `sensor_study` found: one row per run (dicts: ``scenario``, ``label``,
    ``controller``, ``error`` (None, or why it stopped), ``settling`` (square waves:
    `tlfmctl.studies.step_settling`), ``max_settling_s``, ``tip_rms_m``,
    ``error_after_2s_rad``, ``current_at_limit``, ``tip_estimate_error_rms_m`` (output
    feedback), ``seconds``; on the anchor step ``step``: `tlfmctl.studies.step_metrics`),
    the responses by (scenario, label), and the set-up."""

    rows: list
    responses: dict
    setup: dict

    def row(self, scenario, label):
        for r in self.rows:
            if r["scenario"] == scenario and r["label"] == label:
                return r
        raise KeyError(f"no run {label!r} on {scenario!r}")


def sensor_run_metrics(response, plant, square=True):
    """What the sensor study (and ``tlfmctl design``) reports of a run on the rig's
    references: tip RMS, the largest joint error after 2 s, the share of samples at the
    current limit (when the run has currents), the modal estimate's tip error (output
    feedback, 2 modes); on square waves (`square`) each step's settling to `SETTLE_BAND`
    and its longest, the tip RMS while a reference moves and at rest, the joints' rate
    RMS at rest (chatter) and the offset before each next step.

    Parameters
    ----------
    response : control.TimeResponseData
        A run of `tlfmctl.closedloop.simulate` (``theta``, ``theta_d``, ``tip``,
        ``dtheta`` outputs).
    plant : TLFM
        The plant it ran on (its current limits and modes).
    square : bool

    Returns
    -------
    dict
    """
    labels = list(response.output_labels)

    def sig(name):
        return np.asarray(response.outputs[labels.index(name)])

    t = response.time
    late = t >= 2.0
    out = {"tip_rms_m": [float(np.sqrt(np.mean(sig(f"tip[{i}]")**2))) for i in range(2)],
           "error_after_2s_rad": [float(np.abs(sig(f"theta[{i}]") - sig(f"theta_d[{i}]"))
                                        [late].max()) for i in range(2)]}
    if "current[0]" in labels:
        out["current_at_limit"] = [float(np.mean(np.abs(sig(f"current[{i}]"))
                                                 >= 0.999 * plant.params.current_limit[i]))
                                   for i in range(2)]
    if "eta_hat[0]" in labels and plant.n_modes == (2, 2):
        start, errors = 0, []
        for i, modes in enumerate(plant.modes):
            hat = sum(v * sig(f"eta_hat[{j}]")
                      for v, j in zip(modes.tip_value, range(start, start + modes.n_modes)))
            errors.append(float(np.sqrt(np.mean((hat - sig(f"tip[{i}]"))**2))))
            start += modes.n_modes
        out["tip_estimate_error_rms_m"] = errors
    if square:
        settling = step_settling(response, SETTLE_BAND)
        out["settling"] = settling
        out["max_settling_s"] = [max(s[1][i] for s in settling) for i in range(2)]
        # where the tips' RMS comes from: while a reference moves (and 0.5 s after),
        # and at rest; and how far a joint is off just before the next step
        ref = np.array([sig(f"theta_d[{i}]") for i in range(2)])
        recent = np.zeros(len(t), dtype=bool)
        for k in np.nonzero(reference_moves(ref))[0]:
            recent[k:np.searchsorted(t, t[k] + 0.5)] = True
        for key, part in (("tip_rms_moving_m", recent), ("tip_rms_still_m", ~recent)):
            out[key] = [float(np.sqrt(np.mean(sig(f"tip[{i}]")[part]**2))) for i in range(2)]
        # a joint that chatters at rest (stick-slip against its Coulomb friction)
        out["rate_rms_still_rad_s"] = [float(np.sqrt(np.mean(sig(f"dtheta[{i}]")[~recent]**2)))
                                       for i in range(2)]
        starts = [np.searchsorted(t, s[0]) for s in settling] + [len(t)]
        out["offset_before_next_step_rad"] = [
            max(float(abs(sig(f"theta[{i}]")[b - 1] - ref[i, b - 1])) for b in starts[1:])
            for i in range(2)]
    return out


def _scene(scenario, reference, duration):
    """`simulate`'s scenario options of a `SENSOR_SCENARIOS` scenario."""
    if scenario == "square_waves":
        return dict(T=duration, trajectory=reference, disturbance=False, theta0=(0.0, 0.0))
    if scenario == "anchor_step":
        step = StepReference([math.radians(ANCHOR_STEP["step_deg"]), 0.0],
                             at=ANCHOR_STEP["at_s"])
        return dict(T=ANCHOR_STEP["at_s"] + ANCHOR_STEP["after_s"], trajectory=step,
                    disturbance=False, theta0=(0.0, 0.0))
    return dict(T=10.0, trajectory=paper_reference)


def rig_inputs(params, run, sensors, progress=None, square_waves=True):
    """The arm, the run and the sensors of a study on the rig's terms (`sensor_study`,
    `tlfmctl.rig.tracking_front`), checked (and its `progress`), before any design:
    default the identified arm, the shipped run and `Sensors()`. With `square_waves` the
    run's references are run, and the run must be longer than 2 s: the metrics read the
    joints after 2 s."""
    check_progress(progress)
    params = IDENTIFIED_PARAMS if params is None else params
    check_instance("params", params, TLFMParams)
    run = load_run("quanser_2dsfl_fsf") if run is None else run
    if not isinstance(run, RigRun):
        raise ValueError(f"run must be a RigRun, got {type(run).__name__}")
    length = float(run.t[-1] - run.t[0])
    if square_waves and length <= 2.0:
        raise ValueError(f"run must be longer than 2 s (the square waves' metrics read the "
                         f"joints after 2 s), got the run {run.name!r} of {length:g} s")
    sensors = Sensors() if sensors is None else sensors
    if not isinstance(sensors, Sensors):
        raise ValueError(f"sensors must be a Sensors, got {type(sensors).__name__}")
    return params, run, sensors


def _delay_margins(params, design, gains, ts, sensors):
    """`sensor_study`'s delay margins (s, and whole samples) at `DELAY_MARGIN_AT`:
    Quanser's LQR (`quanser_delay_margin`), each law in output feedback on the filter the
    runs use, and LQG (the digital LQR on that filter), by the same function."""
    out = {"Quanser's LQR": quanser_delay_margin(params, DELAY_MARGIN_AT)}
    estimator = design_estimator(design, ts, sensors=sensors)
    laws = dict(gains)
    laws.setdefault("lqr", design_gains(design, "lqr", sample_time=ts))
    for c, g in laws.items():
        label = "LQG (lqr, output feedback)" if c == "lqr" else f"{c}, output feedback"
        out[label] = digital_delay_margin(design, g, DELAY_MARGIN_AT, controller=c,
                                          sample_time=ts, feedback="output",
                                          estimator=estimator)
    return {label: {"seconds": r.seconds, "samples": r.samples} for label, r in out.items()}


DELAY_MARGIN_AT = (math.pi / 4, math.pi / 6)
"""Where `sensor_study` linearises the loops for its delay margins (the paper's final
configuration, as the reproduction's digital table)."""


def sensor_study(params=None, *, run=None, sensors=None, controllers=("composite", "rigid_only"),
                 scenarios=SENSOR_SCENARIOS, attribution=True, delay_margins=True,
                 progress=None, executor=None):
    """Quanser's LQR and the output-feedback laws on the identified arm, with the rig's
    sensors and drives, side by side (issue 12).

    The plant is the arm of `params` (default the identified arm) with its Coulomb
    friction and two modes per link; the laws are designed on `design_params(params)`
    (no Coulomb friction, torque limits from the drives) at the rig's 500 Hz and run in
    their output-feedback form (`tlfmctl.closedloop.digital_controller(feedback=
    "output")`: a Kalman filter designed on that model) on quantised encoders and gauges
    with noise and bias (`sensors`, default `Sensors()`); Quanser's `quanser_lqr` reads
    the same sensors; every torque goes through the drives' current limits
    (``saturate="current"``). With `attribution`, the composite is also run without its
    filter's disturbance estimate, with full state, with exact sensors, on the plant
    without Coulomb friction (and Quanser's there too) and on a 3-mode plant, to say what
    limits it. On the anchor step (`ANCHOR_STEP`) joint 1's drive is limited to the
    anchors' current (the laws keep the designs made for the drives' own limits), and each
    row carries the step's rise, overshoot, largest tip deflection and steady error, to
    stand beside `ANCHOR_STEP_MEASURED`. With `delay_margins`, ``setup["delay_margin"]``
    holds each design's delay margin by one function (`_delay_margins`): Quanser's LQR,
    the laws in output feedback, and LQG (the digital LQR on the same filter).

    Parameters
    ----------
    params : TLFMParams, optional
    run : RigRun, optional
        Whose logged references are the square waves; default the shipped run.
    sensors : Sensors, optional
    controllers : sequence of str
        Laws of `tlfmctl.closedloop.CONTROLLERS` in output feedback.
    scenarios : sequence of str
        Of `SENSOR_SCENARIOS`.
    attribution : bool
    delay_margins : bool
    progress : callable, bool or None, optional
        A callable is called with the runs' progress as they end
        (`tlfmctl.workers.Progress`) and a line for each run once all are done; None: a
        progress bar for a study that takes more than a few seconds; True: one from the
        start; False: nothing.
    executor : concurrent.futures.Executor, optional
        Runs the cases (the same numbers whichever runs them); default this process.

    Returns
    -------
    SensorStudy
    """
    unknown = [s for s in scenarios if s not in SENSOR_SCENARIOS]
    if unknown:
        raise ValueError(f"scenarios must be of {SENSOR_SCENARIOS}, got {unknown}")
    params, run, sensors = rig_inputs(params, run, sensors, progress,
                                      square_waves="square_waves" in scenarios)
    check_executor(executor)
    say = progress if callable(progress) else (lambda text: None)
    design = TLFM(design_params(params))
    plant = TLFM(params)
    ts = QUANSER_SAMPLE_TIME
    gains = {c: design_gains(design, c, sample_time=ts) for c in controllers}
    say(f"designed {', '.join(controllers)} at {1 / ts:.0f} Hz on the identified arm "
        "without Coulomb friction")
    reference = LoggedReference(run)
    duration = round(reference.duration / ts) * ts
    smooth = TLFM(params.replace(joint_coulomb=(0.0, 0.0)))
    setup = {"sample_time_s": ts, "sensors": dataclasses.asdict(sensors),
             "square_wave_duration_s": duration, "paper_duration_s": 10.0,
             "settle_band_rad": SETTLE_BAND, "settle_within_s": SETTLE_WITHIN,
             "fast_gain_norm": {c: 0.0 if g.k is None else float(np.linalg.norm(g.k, 2))
                                for c, g in gains.items()}}
    if delay_margins:
        setup["delay_margin"] = _delay_margins(params, design, gains, ts, sensors)
        say("computed the delay margins")
    attributed = attribution and "composite" in controllers
    cases = []
    for scenario in scenarios:
        square = scenario == "square_waves"
        scene = _scene(scenario, reference, duration)
        runs_on = plant if scenario != "anchor_step" else TLFM(params.replace(
            current_limit=(ANCHOR_STEP["current_limit_A"], params.current_limit[1])))
        cases.append((scenario, "Quanser's LQR", "quanser_lqr", runs_on, sensors, scene))
        for c in controllers:
            cases.append((scenario, f"{c}, output feedback", c, runs_on, sensors, scene))
        if attributed:
            cases.append((scenario, "composite, output feedback, no disturbance estimate",
                          _PLAIN, runs_on, sensors, scene))
            cases.append((scenario, "composite, full state", "composite", runs_on, None,
                          scene))
            if square:
                cases += [
                    (scenario, "composite, exact sensors", "composite", plant,
                     Sensors.exact(), scene),
                    (scenario, "composite, plant without Coulomb friction", "composite",
                     smooth, sensors, scene),
                    (scenario, "Quanser's LQR, plant without Coulomb friction",
                     "quanser_lqr", smooth, sensors, scene),
                    (scenario, "composite, 3-mode plant", "composite",
                     TLFM(params, n_modes=3), sensors, scene)]
    done = run_jobs(_sensor_case, [(params, design, gains, ts) + case for case in cases],
                    executor, progress=progress, desc="sensor_study")
    rows, responses = [], {}
    for (scenario, label, *_), (row, response) in zip(cases, done):
        if response is not None:
            responses[(scenario, label)] = response
        rows.append(row)
        say(f"ran {label} on {scenario} in {row['seconds']:.1f} s")
    return SensorStudy(rows, responses, setup)


_PLAIN = "composite without the disturbance estimate"
"""`_sensor_case`'s name for the composite on a Kalman filter without disturbance states
(`design_estimator(..., disturbance=False)`), built where the case runs: a
python-control system does not pickle, for an executor to take it."""


def _sensor_case(params, design, gains, ts, scenario, label, controller, arm, reads, scene):
    """One run of `sensor_study`: (its row, its response or None where it diverged)."""
    start = time.perf_counter()
    if controller == _PLAIN:
        controller = digital_controller(design, "composite", ts, gains["composite"],
                                        feedback="output", estimator=design_estimator(
                                            design, ts, sensors=reads, disturbance=False))
    row = {"scenario": scenario, "label": label, "error": None,
           "controller": controller if isinstance(controller, str) else controller.name}
    response = None
    try:
        if controller == "quanser_lqr" or not isinstance(controller, str):
            own = quanser_lqr(params) if controller == "quanser_lqr" else controller
            response = simulate(own, arm=design, plant=arm, saturate="current",
                                sensors=reads, **scene)
        else:
            response = simulate(controller, arm=design, plant=arm, gains=gains[controller],
                                sample_time=ts, saturate="current", sensors=reads, **scene)
        row.update(sensor_run_metrics(response, arm, scenario == "square_waves"))
        if scenario == "anchor_step":
            row["step"] = step_metrics(response, arm.params, at=ANCHOR_STEP["at_s"])
    except SimulationDiverged as error:
        row["error"] = str(error)
    row["seconds"] = time.perf_counter() - start
    return row, response


def quanser_delay_margin(params=None, theta=(math.pi / 4, math.pi / 6), *, feedback="full",
                         max_delay=None, resolution=0.05):
    """The input delay Quanser's lab LQR (`quanser_lqr`) tolerates on an arm, by the
    function every design's delay margin goes through (`tlfmctl.analysis.
    sampled_delay_margin`; `tlfmctl.studies.digital_delay_margin` for the laws of
    `CONTROLLERS`): the arm of `params` (default the identified one, two modes per link,
    its Coulomb friction left out: `TLFM.without_coulomb`) linearised at rest at theta,
    its drives' torque per ampere on the commanded currents, under Quanser's law
    linearised there after its bias window (the bias sums are then constants, not
    states), the encoders and gauges read exactly, no current at its limit.

    Parameters
    ----------
    params : TLFMParams, optional
    theta : array_like, shape (2,)
    feedback : {"full", "partial"}
        Quanser's switch (`quanser_lqr`).
    max_delay, resolution
        Of `tlfmctl.analysis.sampled_delay_margin`.

    Returns
    -------
    tlfmctl.analysis.SampledDelayMargin

    Examples
    --------
    On the identified arm it tolerates less than one sample (ms):

    >>> res = quanser_delay_margin()
    >>> res.samples, round(1e3 * res.seconds, 2)
    (0, 1.73)

    On the datasheet arm its loop is unstable undelayed (`replay` diverges there):

    >>> quanser_delay_margin(TLFMParams()).samples
    -1
    """
    params = IDENTIFIED_PARAMS if params is None else params
    check_instance("params", params, TLFMParams)
    theta = np.asarray(check_array("theta", theta, (2,)), dtype=float)
    return sampled_delay_margin(*_quanser_loop(TLFM(params), theta, feedback),
                                max_delay=max_delay, resolution=resolution)


def _quanser_loop(arm, theta, feedback):
    """(plant, law) of `quanser_delay_margin`: the arm without its Coulomb friction at
    rest at theta (`rest_plant`) and Quanser's law linearised there after its bias
    window, its currents as the arm's joint torques."""
    arm = arm.without_coulomb()
    params = arm.params
    law = quanser_lqr(params, feedback=feedback)
    n, ts = arm.n_dof, law.dt
    gauge, per_amp = gauge_matrix(arm), np.asarray(params.torque_per_amp, dtype=float)
    after = 10.0 * max(QUANSER_BIAS_WINDOW)        # past the bias window: sums held
    xc0 = np.zeros(law.nstates)
    xc0[:2] = theta                                 # the rate filter at rest on theta
    dynamic = law.nstates - 2                       # the filters' states; then the 2 sums

    def step(z):
        x, xc = z[:2 * n], np.concatenate([z[2 * n:], xc0[dynamic:]])
        u = np.concatenate([x[:2], gauge @ x[:n], theta])
        current = law.outfcn(after, xc, u, None)[:2]
        return np.concatenate([per_amp * current, law.updfcn(after, xc, u, None)[:dynamic]])

    z0 = np.concatenate([np.zeros(2 * n), xc0[:dynamic]])
    z0[:2] = theta
    jac = central_jacobian(step, z0, [1e-7] * z0.size)
    return rest_plant(arm, theta), law_state_space(jac, 2 * n, ts)


def quanser_monte_carlo(result, *, feedback="full", chunk=256):
    """Quanser's lab LQR (`quanser_lqr`, with the current limits of the result's nominal
    arm) on the draws of an output-feedback Monte Carlo study (`tlfmctl.studies.
    monte_carlo` (..., feedback="output")): the same plants (`result.plant(i)`), the
    same readings (`result.draw_sensors(i)`), the same run length and drives
    (``result.T``, ``result.saturate``), batched (`QuanserBatch` through
    `tlfmctl.engine.law_runs`): draw i is exactly ``simulate(quanser_lqr(result.params),
    arm=..., plant=result.plant(i), sample_time=QUANSER_SAMPLE_TIME,
    sensors=result.draw_sensors(i), saturate=result.saturate)``. ``max_real`` is
    log(max abs(z)) / T of its loop linearised at rest at (pi/4, pi/6) on each plant
    (`quanser_delay_margin`'s loop, undelayed). The composite's numbers and Quanser's
    then stand side by side draw by draw (``summary()``, ``column()``).

    Parameters
    ----------
    result : MonteCarloResult
        Of ``feedback="output"`` at Quanser's sample time.
    feedback : {"full", "partial"}
        Quanser's switch.
    chunk : int
        Draws per batch.

    Returns
    -------
    MonteCarloResult
        ``controller`` "quanser_lqr", ``gains`` None.
    """
    check_instance("result", result, MonteCarloResult)
    if result.sensors is None:
        raise ValueError("Quanser's loop reads the rig's sensors: give the result of "
                         "monte_carlo(..., feedback='output')")
    if result.sample_time is None or abs(result.sample_time - QUANSER_SAMPLE_TIME) > 1e-12:
        raise ValueError(f"Quanser's loop runs at {QUANSER_SAMPLE_TIME:g} s; the result's "
                         f"sample time is {result.sample_time!r}")
    if result.T is None:
        raise ValueError("the result does not say its runs' length (T): make it again "
                         "with this version's monte_carlo")
    ts, n = QUANSER_SAMPLE_TIME, len(result.draws)
    plants = [result.plant(i) for i in range(n)]
    runs = law_runs(lambda members: QuanserBatch(result.params, len(members),
                                                 feedback=feedback),
                    plants, sample_time=ts, sensors=[result.draw_sensors(i) for i in range(n)],
                    chunk=chunk, T=result.T, saturate=result.saturate, keep_states=False,
                    name="quanser_lqr")
    metrics, diverged, max_real = [], [], []
    for run, plant in zip(runs, plants):
        failed = isinstance(run, SimulationDiverged)
        metrics.append({} if failed else run_metrics(run, plant.params))
        diverged.append(str(run) if failed else None)
        radius = sampled_delay_margin(*_quanser_loop(plant, (math.pi / 4, math.pi / 6),
                                                     feedback), max_delay=ts).radius[0]
        max_real.append(float(np.log(radius) / ts))
    return MonteCarloResult(draws=result.draws, metrics=metrics, diverged=diverged,
                            controller="quanser_lqr", seed=result.seed,
                            max_real=np.array(max_real), params=result.params,
                            n_modes=result.n_modes, gains=None, sample_time=ts,
                            sensors=result.sensors, T=result.T, saturate=result.saturate)

