"""The real rig: measured runs, Quanser's own loop, replay on the model, identification.

A `RigRun` is a measured (or replayed) run in the CSV format of the Quanser 2DSFL logs
(`COLUMNS`: degrees, amps, seconds). `load_run` reads one, checking what a hand-made file
gets wrong; the run shipped with the package (`SHIPPED_RUNS`, with its attribution notice in
``tlfmctl/data/NOTICE.md``) is found by name. `quanser_lqr` is Quanser's lab controller as a
discrete-time python-control system, exactly as it ran (docs/rig.md); `replay` runs it on
the arm model against a run's references with the rig's sensors and drives
(`tlfmctl.sensors`) and returns the simulated run in the same columns; `fit` identifies the
parameters the data determine by simulation-error least squares, and `identified_params`
is the set fitted to the shipped run. This module reads only its own package data.
"""

from __future__ import annotations

import csv
import dataclasses
import math
import time
import warnings
from pathlib import Path

import control as ct
import numpy as np

from .closedloop import (SimulationDiverged, design_gains, digital_controller, held_stepper,
                         sample_substeps, simulate)
from .controllers import paper_reference
from .estimation import design_estimator
from .model import SMALL_DEFLECTION_RANGE, TLFM
from .params import IDENTIFIED_PARAMS, TLFMParams, check_bool, check_real
from .sensors import Sensors, drive_system, encoder_resolution, gauge_matrix, quantise
from .studies import reference_moves, step_settling

__all__ = ["COLUMNS", "SHIPPED_RUNS", "RigRun", "load_run", "QUANSER_GAINS",
           "QUANSER_RATE_FILTER", "QUANSER_GAUGE_FILTER", "QUANSER_BIAS_WINDOW",
           "QUANSER_SAMPLE_TIME", "quanser_lqr", "replay", "FIT_PARAMETERS", "FIT_COLUMNS",
           "FitResult", "fit", "apply_parameters", "identified_params", "DEFAULT_FIT",
           "HAND_CALIBRATION", "SEPARABLE", "sensitivity", "FIT_STEP", "raw_gauge",
           "gauge_noise_rms", "QUIET_AFTER", "LoggedReference", "design_params",
           "SENSOR_SCENARIOS", "SensorStudy", "sensor_study", "SETTLE_BAND", "SETTLE_WITHIN"]

COLUMNS = ("t_s", "theta1_ref_deg", "theta1_deg", "defl1_deg", "theta2_ref_deg", "theta2_deg",
           "defl2_deg", "current1_cmd_A", "current1_A", "current2_cmd_A", "current2_A")
"""The columns of a rig run: time (s), per stage the joint reference and encoder angle, the
deflection angle as the controller saw it (deg), the current command and the measured
current (A)."""

SHIPPED_RUNS = {"quanser_2dsfl_fsf": "quanser_2dsfl_fsf.csv"}
"""Runs shipped as package data (``tlfmctl/data``), by name: a real 2DSFL under Quanser's
full-state-feedback LQR (attribution in ``tlfmctl/data/NOTICE.md``)."""

_DATA = Path(__file__).parent / "data"


@dataclasses.dataclass
class RigRun:
    """A run of the rig, measured or replayed.

    Attributes
    ----------
    data : dict of str to ndarray
        Every column of `COLUMNS`, in its unit.
    name : str
    source : str
        Where it came from (a file, or "replay of ...").

    Examples
    --------
    >>> run = load_run("quanser_2dsfl_fsf")
    >>> run.sample_time, run["theta1_ref_deg"].max()
    (0.002, np.float64(25.0))
    """

    data: dict
    name: str = ""
    source: str = ""

    def __getitem__(self, column):
        if column not in self.data:
            raise KeyError(f"no column {column!r}; columns: {list(self.data)}")
        return self.data[column]

    @property
    def t(self):
        """Time (s)."""
        return self.data["t_s"]

    @property
    def sample_time(self):
        """The time step (s), rounded to 1e-9 s."""
        return round(float(np.median(np.diff(self.t))), 9)

    def window(self, start=0.0, stop=None):
        """The samples with start <= t < stop, as a run (the same columns, t as logged)."""
        stop = math.inf if stop is None else stop
        keep = (self.t >= start - 1e-9) & (self.t < stop - 1e-9)
        return RigRun({c: v[keep] for c, v in self.data.items()}, self.name, self.source)

    def nrmse(self, reference, columns=None):
        """NRMSE fit (%) of this run to a reference run, per column:
        100 (1 - norm(y - y_ref) / norm(y_ref - mean(y_ref))), as MATLAB's `compare`
        (100 is a perfect fit; 0 no better than the reference's mean).

        Examples
        --------
        >>> run = load_run("quanser_2dsfl_fsf")
        >>> run.nrmse(run)["theta1_deg"]
        100.0
        """
        columns = FIT_COLUMNS if columns is None else columns
        if len(reference.t) != len(self.t):
            raise ValueError(f"the runs have {len(self.t)} and {len(reference.t)} samples")
        out = {}
        for c in columns:
            y, ref = self[c], reference[c]
            spread = np.linalg.norm(ref - ref.mean())
            out[c] = float(100 * (1 - np.linalg.norm(y - ref) / spread)) if spread else math.nan
        return out

    def to_csv(self, path, *, overwrite=False):
        """Write the run in the format `load_run` reads; refuses to replace a file unless
        `overwrite`."""
        path = Path(path)
        if path.exists() and not check_bool("overwrite", overwrite):
            raise FileExistsError(f"{path} exists; pass overwrite=True to replace it")
        with open(path, "w", newline="") as f:
            writer = csv.writer(f)
            writer.writerow(COLUMNS)
            for row in zip(*(self.data[c] for c in COLUMNS)):
                writer.writerow([f"{v:.10g}" for v in row])
        return path


_JOINT_TOLERANCE = 20.0
"""A joint column whose largest value is this many times smaller than its reference's,
or larger, when the reference moves by more than `_JOINT_MOVE`, is in the wrong unit
(180 / pi = 57 for radians in a degree column; a joint that lags its reference is within
a factor of a few)."""

_JOINT_MOVE = 5.0
"""Reference peak (deg) above which `load_run` compares a joint with its reference."""

_DEFLECTION_FLOOR = 0.02
"""Largest deflection angle (deg) below which a deflection column of a run that moves a
joint by more than 1 deg is taken as written in radians: the shipped run's deflections
reach 1.3 and 2.0 deg for 25 and 10 deg moves; 1 deg of motion in 0.02 rad is 1.15 deg."""


def load_run(path):
    """Read a rig run from a CSV file with the columns of `COLUMNS`, or a shipped run
    by name (`SHIPPED_RUNS`).

    Parameters
    ----------
    path : str or path-like
        A file, or a name of `SHIPPED_RUNS`.

    Returns
    -------
    RigRun

    Raises
    ------
    ValueError
        A missing or misnamed column (named, with the columns found), a non-numeric or
        NaN entry (column and row), time not uniformly spaced (where), an angle column in
        radians (which, and why it looks so). A deflection column that looks like radians
        warns instead (a run that barely moves is possible).

    Examples
    --------
    >>> run = load_run("quanser_2dsfl_fsf")
    >>> len(run.t), run.name
    (9719, 'quanser_2dsfl_fsf')
    """
    if isinstance(path, str) and path in SHIPPED_RUNS:
        name, file = path, _DATA / SHIPPED_RUNS[path]
    else:
        file = Path(path)
        name = file.stem
        if not file.is_file():
            raise ValueError(f"path must be a CSV file or one of {list(SHIPPED_RUNS)}, got "
                             f"{str(path)!r} (no such file)")
    with open(file, newline="") as f:
        rows = list(csv.reader(f))
    if not rows:
        raise ValueError(f"{file}: empty file")
    header = [h.strip() for h in rows[0]]
    missing = [c for c in COLUMNS if c not in header]
    extra = [c for c in header if c not in COLUMNS]
    if missing:
        raise ValueError(f"{file}: missing column(s) {missing}"
                         + (f"; found unknown column(s) {extra}" if extra else "")
                         + f"; expected {list(COLUMNS)}")
    index = {c: header.index(c) for c in COLUMNS}
    data = {}
    for c in COLUMNS:
        values = np.empty(len(rows) - 1)
        for r, row in enumerate(rows[1:]):
            try:
                values[r] = float(row[index[c]])
            except (ValueError, IndexError):
                raise ValueError(f"{file}: column {c!r}, data row {r + 1}: not a number "
                                 f"({row[index[c]] if index[c] < len(row) else 'missing'!r})"
                                 ) from None
        bad = np.flatnonzero(~np.isfinite(values))
        if bad.size:
            raise ValueError(f"{file}: column {c!r} has {bad.size} NaN or infinite "
                             f"value(s), first at data row {bad[0] + 1}")
        data[c] = values
    _check_time(file, data["t_s"])
    _check_units(file, data)
    return RigRun(data, name, str(file))


def _check_time(file, t):
    if t.size < 3:
        raise ValueError(f"{file}: column 't_s' has {t.size} samples; a run needs at least 3")
    step = np.diff(t)
    dt = float(np.median(step))
    off = np.flatnonzero(np.abs(step - dt) > 1e-6 * max(dt, 1e-12) + 1e-9)
    if dt <= 0 or off.size:
        at = off[0] if off.size else 0
        raise ValueError(f"{file}: column 't_s' is not uniformly spaced: step {step[at]:.6g} s "
                         f"at t = {t[at]:.6g} s against the median {dt:.6g} s")


def _check_units(file, data):
    for i in (1, 2):
        joint, ref = (np.abs(data[f"theta{i}_deg"]).max(),
                      np.abs(data[f"theta{i}_ref_deg"]).max())
        if ref > _JOINT_MOVE and not (ref / _JOINT_TOLERANCE <= joint
                                      <= ref * _JOINT_TOLERANCE):
            raise ValueError(
                f"{file}: column 'theta{i}_deg' peaks at {joint:.4g} while its reference "
                f"'theta{i}_ref_deg' peaks at {ref:.4g}: one of them is not in degrees "
                f"(ratio {ref / max(joint, 1e-300):.3g}; 180 / pi = 57.3)")
        defl = np.abs(data[f"defl{i}_deg"]).max()
        if np.ptp(data[f"theta{i}_deg"]) > 1.0 and 0 < defl < _DEFLECTION_FLOOR:
            warnings.warn(f"{file}: column 'defl{i}_deg' peaks at {defl:.3g} while joint {i} "
                          f"moves {np.ptp(data[f'theta{i}_deg']):.3g} deg: it looks like "
                          "radians (x 180 / pi = 57.3 to degrees)", stacklevel=3)


# -- Quanser's lab controller --------------------------------------------------------------

QUANSER_SAMPLE_TIME = 0.002
"""The rig's controller step (s): fixed-step ode1, 500 Hz (``q_2dsfl_pos_cntrl.mdl``)."""

QUANSER_GAINS = ((math.sqrt(250.0), -42.931266036, 2.182528322, -0.706541350),
                 (math.sqrt(250.0), -40.334902216, 0.423884660, -0.710902600))
"""K_i of I_i = sat(K_i (x_ref - x_i)), x_i = [joint, deflection, joint rate, deflection
rate] (A/rad, A s/rad): Quanser's ``ct.lqr`` on its lumped stage models, Q1 = diag(2500,
1, 1, 100), Q2 = diag(2500, 1, 1, 50), R = 10 (``setup_2dsfl.m``), so K_i1 = sqrt(2500 / 10).
The digits beyond the five of Quanser's listing are the least-squares fit of the shipped
run's logged commands to its logged signals (encoders snapped to whole counts), which
rebuilds them to 6e-9 A (docs/rig.md)."""

QUANSER_RATE_FILTER = (40.0, 0.9)
"""(Hz, damping) of the joint-rate filter s w^2 / (s^2 + 2 z w s + w^2) on each encoder."""

QUANSER_GAUGE_FILTER = (2.0, 0.9)
"""(Hz, damping) of the low-pass w^2 / (s^2 + 2 z w s + w^2) on each gauge; its state's
derivative is the deflection rate fed back."""

QUANSER_BIAS_WINDOW = (1.0, 0.2)
"""Bias removal on each gauge (s): output zero until then, afterwards the input less its
mean over that window."""


def _check_feedback(feedback):
    if feedback not in ("full", "partial"):
        raise ValueError(f"feedback must be 'full' or 'partial', got {feedback!r}")
    return feedback


def quanser_lqr(params=None, *, sample_time=QUANSER_SAMPLE_TIME, feedback="full",
                gains=QUANSER_GAINS, name="quanser_lqr"):
    """Quanser's lab controller for the 2DSFL as a discrete-time python-control system.

    Per stage i, at each sample: the joint rate from the encoder angle by the filter of
    `QUANSER_RATE_FILTER`; the gauge angle through the bias removal of
    `QUANSER_BIAS_WINDOW` and the low-pass of `QUANSER_GAUGE_FILTER`, whose output and
    derivative are the deflection and its rate; I_i = sat(K_i (x_ref - x_i)) with
    x_ref = [theta_ref, 0, 0, 0] and the current limits of `params`. The continuous
    filters are forward Euler at the sample time (Simulink's ode1), their outputs at a
    sample from the inputs up to the one before; the bias window counts from t = 0, the
    first sample. ``feedback="partial"`` is Quanser's
    partial-state switch: the deflection and its rate are masked (zero in x_i).

    Parameters
    ----------
    params : TLFMParams, optional
        For the current limits (default the rig's, 0.94 and 1.2 A).
    sample_time : float
    feedback : {"full", "partial"}
    gains : pair of 4-sequences
        Default `QUANSER_GAINS`.
    name : str

    Returns
    -------
    control.NonlinearIOSystem
        ``dt = sample_time``; inputs ``theta[i]`` (encoder angle, rad), ``defl[i]`` (gauge
        angle, rad), ``theta_ref[i]`` (rad); outputs ``current_cmd[i]`` (A),
        ``dtheta_f[i]``, ``defl_f[i]``, ``ddefl_f[i]`` (the rates and deflections it
        feeds back); states the filters' and the bias sums.

    Examples
    --------
    >>> lqr = quanser_lqr()
    >>> lqr.dt, lqr.input_labels[:2], lqr.output_labels[:2]
    (0.002, ['theta[0]', 'theta[1]'], ['current_cmd[0]', 'current_cmd[1]'])
    >>> float(lqr.output(0.0, np.zeros(lqr.nstates), [0, 0, 0, 0, 0.01, 0])[0].round(5))
    0.15811
    """
    p = params if isinstance(params, TLFMParams) else TLFMParams() if params is None else None
    if p is None:
        raise ValueError(f"params must be a TLFMParams, got {type(params).__name__}")
    ts = check_real("sample_time", sample_time)
    if ts <= 0:
        raise ValueError(f"sample_time must be positive (s), got {sample_time!r}")
    feedback = _check_feedback(feedback)
    k = np.asarray(gains, dtype=float)
    if k.shape != (2, 4):
        raise ValueError(f"gains must have shape (2, 4), got shape {k.shape}")
    if feedback == "partial":
        k = k * np.array([1.0, 0.0, 1.0, 0.0])
    limit = np.asarray(p.current_limit, dtype=float)
    wr, zr = 2 * math.pi * QUANSER_RATE_FILTER[0], QUANSER_RATE_FILTER[1]
    wg, zg = 2 * math.pi * QUANSER_GAUGE_FILTER[0], QUANSER_GAUGE_FILTER[1]
    window = np.asarray(QUANSER_BIAS_WINDOW, dtype=float)
    counts = np.round(window / ts)
    # states: rate filter (position, rate) x 2, gauge filter (output, rate) x 2, bias sums x 2

    def output(t, x, u, params_):
        theta, ref = u[0:2], u[4:6]
        rate, defl, ddefl = x[2:4], x[4:6], x[6:8]
        err = np.stack([ref - theta, -defl, -rate, -ddefl])
        current = np.clip(np.einsum("ij,ji->i", k, err), -limit, limit)
        return np.concatenate([current, rate, defl, ddefl])

    def update(t, x, u, params_):
        theta, gauge = u[0:2], u[2:4]
        pos, rate, defl, ddefl, total = x[0:2], x[2:4], x[4:6], x[6:8], x[8:10]
        sample = np.round(t / ts)
        inside = sample < counts
        removed = np.where(inside, 0.0, gauge - total / counts)
        return np.concatenate([
            pos + ts * rate, rate + ts * (wr**2 * (theta - pos) - 2 * zr * wr * rate),
            defl + ts * ddefl, ddefl + ts * (wg**2 * (removed - defl) - 2 * zg * wg * ddefl),
            np.where(inside, total + gauge, total)])

    def labels(base):
        return [f"{base}[{i}]" for i in range(2)]

    return ct.nlsys(update, output, dt=ts, name=name,
                    inputs=labels("theta") + labels("defl") + labels("theta_ref"),
                    outputs=labels("current_cmd") + labels("dtheta_f") + labels("defl_f")
                    + labels("ddefl_f"),
                    states=labels("theta_f") + labels("dtheta_f") + labels("defl_f")
                    + labels("ddefl_f") + labels("bias_sum"))


# -- replay ------------------------------------------------------------------------------

def replay(run, params=None, *, n_modes=2, feedback="full"):
    """Quanser's loop (`quanser_lqr`) on the arm model against a run's references.

    At each sample of the run the controller reads the model's encoder angles
    (`tlfmctl.sensors.quantise`) and gauge angles (`tlfmctl.sensors.gauge_matrix`) and
    the run's logged references; its current command, held, drives the arm through the
    drives (`tlfmctl.sensors.drive_system`: torque per amp, current limits); the arm,
    from rest, is integrated between samples (`tlfmctl.closedloop.held_stepper`).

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
    >>> short = load_run("quanser_2dsfl_fsf").window(0.0, 0.2)
    >>> sim = replay(short, identified_params())
    >>> list(sim.data) == list(COLUMNS), len(sim.t)
    (True, 100)
    """
    if not isinstance(run, RigRun):
        raise ValueError(f"run must be a RigRun, got {type(run).__name__}")
    params = TLFMParams() if params is None else params
    if not isinstance(params, TLFMParams):
        raise ValueError(f"params must be a TLFMParams, got {type(params).__name__}")
    feedback = _check_feedback(feedback)
    ts = run.sample_time
    if abs(ts - QUANSER_SAMPLE_TIME) > 1e-9:
        raise ValueError(f"run's sample time is {ts:g} s; the rig's loop runs at "
                         f"{QUANSER_SAMPLE_TIME:g} s")
    arm = TLFM(params, n_modes)
    ctrl = quanser_lqr(params, sample_time=ts, feedback=feedback)
    n = arm.n_dof
    resolution = encoder_resolution(params)
    gauge = gauge_matrix(arm)
    drive = drive_system(params).outfcn
    refs = np.radians(np.stack([run["theta1_ref_deg"], run["theta2_ref_deg"]]))
    sub = sample_substeps(arm, ts)
    h = ts / sub
    accelerations = arm.accelerations
    limit_tip = SMALL_DEFLECTION_RANGE * np.asarray(params.link_length)

    def rhs(t, x, tau):
        return np.concatenate([x[n:], accelerations(x[:n], x[n:], tau, check=False)])

    hold = held_stepper(arm, h, rhs)
    x = np.zeros(2 * n)
    xc = np.zeros(ctrl.nstates)
    samples = len(run.t)
    out = np.empty((samples, 6))
    with np.errstate(all="ignore"):
        for k in range(samples):
            t = k * ts
            if not (np.all(np.isfinite(x)) and np.all(np.abs(x[:2]) < 2 * np.pi)
                    and np.all(np.abs(arm.tip_deflections(x[:n])) < limit_tip)):
                raise SimulationDiverged(
                    f"replay of {run.name!r} on the model diverged at t = {t:.4f} s "
                    "(joint angle beyond 2 pi rad or tip beyond 0.2 l)", t, "state")
            enc = quantise(x[:2], resolution)
            u = np.concatenate([enc, gauge @ x[:n], refs[:, k]])
            y = ctrl.outfcn(t, xc, u, None)
            xc = ctrl.updfcn(t, xc, u, None)
            current = y[:2]
            out[k] = np.concatenate([enc, y[4:6], current])
            step = hold(t, x, drive(t, None, current, None))
            for j in range(sub):
                x = step(t + j * h, x)
    limits = np.asarray(params.current_limit)
    deg = np.degrees
    data = {"t_s": run.t.copy(), "theta1_ref_deg": run["theta1_ref_deg"].copy(),
            "theta1_deg": deg(out[:, 0]), "defl1_deg": deg(out[:, 2]),
            "theta2_ref_deg": run["theta2_ref_deg"].copy(), "theta2_deg": deg(out[:, 1]),
            "defl2_deg": deg(out[:, 3]), "current1_cmd_A": out[:, 4],
            "current1_A": np.clip(out[:, 4], -limits[0], limits[0]),
            "current2_cmd_A": out[:, 5],
            "current2_A": np.clip(out[:, 5], -limits[1], limits[1])}
    return RigRun(data, f"replay of {run.name}", f"replay ({feedback} feedback)")


# -- identification ----------------------------------------------------------------------

FIT_COLUMNS = ("theta1_deg", "theta2_deg", "defl1_deg", "defl2_deg", "current1_cmd_A",
               "current2_cmd_A")
"""The columns a fit compares (and `RigRun.nrmse` reports by default)."""

FIT_PARAMETERS = {
    "rigidity_scale_1": ("flexural_rigidity", 0, "scale", (0.2, 1.5)),
    "rigidity_scale_2": ("flexural_rigidity", 1, "scale", (0.2, 1.5)),
    "modal_damping": ("modal_damping", None, "value", (0.002, 0.3)),
    "joint_damping_1": ("joint_damping", 0, "value", (0.0, 5.0)),
    "joint_damping_2": ("joint_damping", 1, "value", (0.0, 2.0)),
    "joint_coulomb_1": ("joint_coulomb", 0, "value", (0.0, 2.0)),
    "joint_coulomb_2": ("joint_coulomb", 1, "value", (0.0, 1.0)),
    "torque_scale_1": ("drive_efficiency", 0, "scale", (0.1, 1.5)),
    "torque_scale_2": ("drive_efficiency", 1, "scale", (0.1, 1.5)),
    "hub_inertia_scale_1": ("hub_inertia", 0, "scale", (0.3, 5.0)),
    "hub_inertia_scale_2": ("hub_inertia", 1, "scale", (0.3, 5.0)),
    "gauge_gain_1": ("gauge_gain", 0, "value", (0.3, 3.0)),
    "gauge_gain_2": ("gauge_gain", 1, "value", (0.3, 3.0)),
}
"""What `fit` can estimate: name -> (TLFMParams field, link index or None, "scale" (a
factor on the base's value) or "value" (the field itself), bounds). The hub inertias are
the alternative to the torque scales (one run cannot tell a weaker drive from a heavier
one), so `DEFAULT_FIT` leaves them out."""

DEFAULT_FIT = tuple(n for n in FIT_PARAMETERS if not n.startswith("hub_inertia"))
"""What `fit` estimates by default: stiffnesses, modal damping, joint friction, torque
scales and gauge gains."""

FIT_STEP = 0.05
"""Relative step of `fit` 's forward differences. Joint 2 sticks and slips under the
reaction of stage 1's moves, and where it sticks changes discontinuously with the
parameters: on the shipped run a 1 % change of one parameter moves joint 2's and its
current's misfits by up to 50 %, so a 1 % difference quotient measures that noise, not the
slope. 5 % steps average over it."""

HAND_CALIBRATION = {"rigidity_scale_1": 0.5, "rigidity_scale_2": 0.8, "modal_damping": 0.05,
                    "joint_damping_1": 0.85, "joint_damping_2": 0.18,
                    "joint_coulomb_1": 0.43, "joint_coulomb_2": 0.18,
                    "torque_scale_1": 0.46, "torque_scale_2": 0.71}
"""The hand calibration of the shipped run (rig-data README), `fit`'s default start (the
gauges start at Quanser's calibration, gain 1)."""


def apply_parameters(base, values):
    """`base` (TLFMParams) with the parameters of `FIT_PARAMETERS` set to `values`: a
    "scale" multiplies `base` 's own value (so scales are relative to the base, the
    datasheet arm in `fit` by default), a "value" replaces it.

    Examples
    --------
    >>> p = apply_parameters(TLFMParams(), {"rigidity_scale_2": 0.5, "joint_coulomb_1": 0.4})
    >>> round(p.flexural_rigidity[1] / TLFMParams().flexural_rigidity[1], 3), p.joint_coulomb
    (0.5, (0.4, 0.0))
    """
    if not isinstance(base, TLFMParams):
        raise ValueError(f"base must be a TLFMParams, got {type(base).__name__}")
    changes = {}
    for name, value in dict(values).items():
        if name not in FIT_PARAMETERS:
            raise ValueError(f"unknown parameter {name!r}; known: {list(FIT_PARAMETERS)}")
        field, index, kind, _ = FIT_PARAMETERS[name]
        value = check_real(name, value)
        current = changes.get(field, getattr(base, field))
        start = getattr(base, field)
        if index is None:
            changes[field] = value * start if kind == "scale" else value
        else:
            pair = list(current)
            pair[index] = value * start[index] if kind == "scale" else value
            changes[field] = tuple(pair)
    return base.replace(**changes)


@dataclasses.dataclass
class FitResult:
    """What `fit` found.

    Attributes
    ----------
    values : dict
        The estimated parameters (`FIT_PARAMETERS` names).
    params : TLFMParams
        The base parameters with them applied.
    start : dict
    fit_before, fit_after : list of dict
        Per run, NRMSE fit (%) per column of `FIT_COLUMNS` at the start and at the end.
    std : dict
        One-sigma uncertainty of each parameter from the Jacobian at the optimum,
        s^2 (J^T J)^-1 with s^2 the residual variance: a sensitivity, optimistic because
        the residuals are correlated in time.
    correlation : ndarray
        The parameters' correlation matrix (same order as `values`).
    inseparable : list of (str, str, float)
        Pairs whose estimates correlate beyond 0.95 in magnitude: the data cannot tell
        them apart.
    cost : float
        Half the sum of squared residuals, each column normalised by its spread.
    nfev : int
    seconds : float
    message : str
    """

    values: dict
    params: TLFMParams
    start: dict
    fit_before: list
    fit_after: list
    std: dict
    correlation: np.ndarray
    inseparable: list
    cost: float
    nfev: int
    seconds: float
    message: str

    def table(self):
        """Rows (column, before, after) of the first run's fit, for printing."""
        return [(c, self.fit_before[0][c], self.fit_after[0][c]) for c in FIT_COLUMNS]


def _residuals(runs, base, names, v, n_modes, feedback, columns=FIT_COLUMNS):
    params = apply_parameters(base, dict(zip(names, v)))
    out = []
    for run in runs:
        try:
            sim = replay(run, params, n_modes=n_modes, feedback=feedback)
        except SimulationDiverged:
            return None
        for c in columns:
            spread = np.std(run[c]) or 1.0
            out.append((sim[c] - run[c]) / (spread * math.sqrt(len(run.t))))
    return np.concatenate(out)


def _column(args):
    runs, base, names, v, j, step, n_modes, feedback, columns = args
    w = np.array(v, dtype=float)
    w[j] += step
    return _residuals(runs, base, names, w, n_modes, feedback, columns)


def _diverged(runs):
    """The residual given to every sample of a diverging replay: 10 spreads, a fit far
    worse than any converging one."""
    return 10.0 / math.sqrt(len(runs[0].t))


def _difference_jacobian(mapper, runs, base, names, v, f0, steps, n_modes, feedback,
                         columns):
    """Forward differences of `_residuals` at v with `steps`, a column per parameter,
    the replays run by ``mapper`` (`map`, or an executor's)."""
    tasks = [(runs, base, names, v, j, steps[j], n_modes, feedback, columns)
             for j in range(len(v))]
    cols = list(mapper(_column, tasks))
    return np.stack([(np.full_like(f0, _diverged(runs)) if c is None else c) - f0
                     for c in cols], axis=1) / steps


def fit(runs, params=None, *, parameters=DEFAULT_FIT, start=None, n_modes=2,
        feedback="full", columns=FIT_COLUMNS, max_nfev=40, jobs=1, diff_step=FIT_STEP):
    """Identify arm parameters from measured runs by simulation-error least squares.

    Each evaluation replays every run (`replay`: Quanser's loop on the model with the
    run's references) and compares `FIT_COLUMNS`, each normalised by its spread (so the
    cost is the NRMSE's square, summed); `scipy.optimize.least_squares` (trust-region
    reflective, within the bounds of `FIT_PARAMETERS`) moves the parameters, with a
    forward-difference Jacobian of relative step `diff_step` (friction makes the cost
    rough at small steps: `FIT_STEP`), its columns on `jobs` processes.

    Parameters
    ----------
    runs : RigRun or list of RigRun
    params : TLFMParams, optional
        The base the parameters apply to (default the datasheet arm).
    parameters : sequence of str
        Names of `FIT_PARAMETERS`.
    start : dict, optional
        Starting values; default `HAND_CALIBRATION` where it has them, else the base's
        (1 for a scale).
    n_modes : int
    feedback : {"full", "partial"}
    columns : sequence of str
        The columns compared (default `FIT_COLUMNS`).
    max_nfev : int
        Most least-squares iterations' function evaluations (each replays every run).
    jobs : int
        Processes for the Jacobian's columns.
    diff_step : float

    Returns
    -------
    FitResult
    """
    from scipy.optimize import least_squares

    runs = [runs] if isinstance(runs, RigRun) else list(runs)
    if not runs or not all(isinstance(r, RigRun) for r in runs):
        raise ValueError("runs must be a RigRun or a non-empty list of them")
    base = TLFMParams() if params is None else params
    if not isinstance(base, TLFMParams):
        raise ValueError(f"params must be a TLFMParams, got {type(base).__name__}")
    names = list(parameters)
    for name in names:
        if name not in FIT_PARAMETERS:
            raise ValueError(f"unknown parameter {name!r}; known: {list(FIT_PARAMETERS)}")
    feedback = _check_feedback(feedback)
    columns = list(columns)
    unknown = [c for c in columns if c not in COLUMNS or c == "t_s"]
    if unknown or not columns:
        raise ValueError(f"columns must be names of {list(COLUMNS[1:])}, got {columns!r}")
    defaults = {n: HAND_CALIBRATION.get(n, 1.0 if FIT_PARAMETERS[n][2] == "scale" else
                                        _current(base, n)) for n in names}
    begin = {**defaults, **({} if start is None else dict(start))}
    lower = np.array([FIT_PARAMETERS[n][3][0] for n in names])
    upper = np.array([FIT_PARAMETERS[n][3][1] for n in names])
    x0 = np.clip([begin[n] for n in names], lower, upper)
    clock = time.perf_counter()
    state = {}

    def residuals(v):
        r = _residuals(runs, base, names, v, n_modes, feedback, columns)
        if r is None:  # a diverging replay: a fit far worse than any converging one
            r = np.full(state.get("size", sum(len(x.t) for x in runs) * len(columns)),
                        _diverged(runs))
        state["size"] = r.size
        return r

    executor = None
    if jobs > 1:
        from .workers import process_pool
        executor = process_pool(int(jobs))

    def jacobian(v):
        f0 = residuals(v)
        steps = diff_step * np.maximum(np.abs(v), 1e-2)
        steps = np.where(v + steps > upper, -steps, steps)
        return _difference_jacobian(executor.map if executor else map, runs, base, names,
                                    v, f0, steps, n_modes, feedback, columns)

    try:
        res = least_squares(residuals, x0, jac=jacobian, bounds=(lower, upper),
                            x_scale="jac", max_nfev=int(max_nfev), method="trf")
    finally:
        if executor:
            executor.shutdown()
    values = dict(zip(names, (float(v) for v in res.x)))
    fitted = apply_parameters(base, values)
    before = [replay(r, apply_parameters(base, dict(zip(names, x0))), n_modes=n_modes,
                     feedback=feedback).nrmse(r) for r in runs]
    after = [replay(r, fitted, n_modes=n_modes, feedback=feedback).nrmse(r) for r in runs]
    # (a diverging replay at the start or the end raises here, naming when)
    sd, corr, pairs = _spread(res.jac, res.fun, names)
    return FitResult(values=values, params=fitted, start=dict(zip(names, map(float, x0))),
                     fit_before=before, fit_after=after, std=sd, correlation=corr,
                     inseparable=pairs, cost=float(res.cost), nfev=int(res.nfev),
                     seconds=time.perf_counter() - clock, message=str(res.message))


SEPARABLE = 0.95
"""Largest magnitude of a correlation between two estimates that still lets the data tell
the parameters apart (`FitResult.inseparable`)."""


def _spread(jac, fun, names):
    """One-sigma spreads s^2 (J^T J)^-1, the correlation matrix and the pairs beyond
    `SEPARABLE`, from a residual Jacobian."""
    dof = max(fun.size - len(names), 1)
    s2 = float(fun @ fun) / dof
    with np.errstate(all="ignore"):
        cov = s2 * np.linalg.pinv(jac.T @ jac)
        sd = np.sqrt(np.abs(np.diag(cov)))
        corr = cov / np.outer(sd, sd)
    pairs = [(names[i], names[j], float(corr[i, j])) for i in range(len(names))
             for j in range(i + 1, len(names)) if abs(corr[i, j]) > SEPARABLE]
    return dict(zip(names, map(float, sd))), corr, pairs


def sensitivity(runs, params=None, *, parameters=tuple(FIT_PARAMETERS), n_modes=2,
                feedback="full", jobs=1, diff_step=FIT_STEP):
    """The fit's local picture at `params` without fitting: the residual Jacobian of
    `fit` (forward differences, relative step `diff_step`, on `jobs` processes) for
    `parameters` taken as values of `params` (a scale is 1 there), and from it each
    parameter's one-sigma spread, their correlations and the pairs the data cannot
    separate. Default every parameter of `FIT_PARAMETERS`, the hub inertias included.

    Returns
    -------
    dict
        ``names``, ``std`` (dict), ``correlation`` (ndarray), ``inseparable`` (list of
        (name, name, correlation)).
    """
    runs = [runs] if isinstance(runs, RigRun) else list(runs)
    base = TLFMParams() if params is None else params
    names = list(parameters)
    v = np.array([1.0 if FIT_PARAMETERS[n][2] == "scale" else _current(base, n)
                  for n in names])
    f0 = _residuals(runs, base, names, v, n_modes, _check_feedback(feedback))
    if f0 is None:
        raise SimulationDiverged("the replay diverges at the parameters given", 0.0, "state")
    steps = diff_step * np.maximum(np.abs(v), 1e-2)
    options = (runs, base, names, v, f0, steps, n_modes, feedback, FIT_COLUMNS)
    if jobs > 1:
        from .workers import process_pool
        with process_pool(int(jobs)) as pool:
            jac = _difference_jacobian(pool.map, *options)
    else:
        jac = _difference_jacobian(map, *options)
    sd, corr, pairs = _spread(jac, f0, names)
    return {"names": names, "std": sd, "correlation": corr, "inseparable": pairs}


def _current(base, name):
    field, index, kind, _ = FIT_PARAMETERS[name]
    value = getattr(base, field)
    return float(value if index is None else value[index])


def identified_params():
    """The arm identified on the shipped run (`tlfmctl.params.IDENTIFIED_PARAMS`, with the
    command that reproduces it): the datasheet arm with the fitted stiffnesses, modal
    damping, joint friction and torque scales.

    Examples
    --------
    >>> p = identified_params()
    >>> p.joint_coulomb[0] > 0, p.flexural_rigidity[0] < TLFMParams().flexural_rigidity[0]
    (True, True)
    """
    return IDENTIFIED_PARAMS


# -- the gauges' noise, the logged references, the controllers' model of the rig ----------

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


class LoggedReference:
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

    def __call__(self, t):
        t = check_real("t", t)
        k = min(max(t / self._ts, 0.0), len(self.t) - 1.0)
        i = min(int(k), len(self.t) - 2)
        w = k - i
        value = (1 - w) * self._table[:, :, i] + w * self._table[:, :, i + 1]
        if t > self.duration:
            value[1:] = 0.0
        return value[0], value[1], value[2]


def design_params(params=None):
    """The controllers' model of a rig arm: its Coulomb friction left out (its rest
    linearisation, slope F / v_s, locks the joints: docs/rig.md) and its torque limits
    what its drives give at their current limits (torque_per_amp x current_limit).

    Examples
    --------
    >>> p = design_params()
    >>> p.joint_coulomb, [round(v, 3) for v in p.torque_limit]
    ((0.0, 0.0), [3.65, 0.791])
    """
    params = IDENTIFIED_PARAMS if params is None else params
    if not isinstance(params, TLFMParams):
        raise ValueError(f"params must be a TLFMParams, got {type(params).__name__}")
    limit = tuple(float(k * i) for k, i in zip(params.torque_per_amp, params.current_limit))
    return params.replace(joint_coulomb=(0.0, 0.0), torque_limit=limit)


# -- output feedback on the rig's sensors, against Quanser's LQR ---------------------------

SENSOR_SCENARIOS = ("square_waves", "paper")
"""The scenarios of `sensor_study`: the shipped run's logged 0.1 Hz square waves (25 and
10 deg through the rig's rate limiters, 19.4 s, from rest, no disturbance) and the
paper's (10 s, eqs. (42)-(43), theta1(0) = 0.05 rad, its disturbance)."""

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
    feedback), ``seconds``), the responses by (scenario, label), and the set-up."""

    rows: list
    responses: dict
    setup: dict

    def row(self, scenario, label):
        for r in self.rows:
            if r["scenario"] == scenario and r["label"] == label:
                return r
        raise KeyError(f"no run {label!r} on {scenario!r}")


def _sensor_metrics(response, plant, square):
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


def sensor_study(params=None, *, run=None, sensors=None, controllers=("composite", "rigid_only"),
                 scenarios=SENSOR_SCENARIOS, attribution=True, progress=None):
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
    limits it.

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
    progress : callable, optional
        Called with a line of text after each run.

    Returns
    -------
    SensorStudy
    """
    params = IDENTIFIED_PARAMS if params is None else params
    run = load_run("quanser_2dsfl_fsf") if run is None else run
    sensors = Sensors() if sensors is None else sensors
    unknown = [s for s in scenarios if s not in SENSOR_SCENARIOS]
    if unknown:
        raise ValueError(f"scenarios must be of {SENSOR_SCENARIOS}, got {unknown}")
    say = progress or (lambda text: None)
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
    plain = None
    if attribution and "composite" in controllers:
        plain = digital_controller(design, "composite", ts, gains["composite"],
                                   feedback="output", estimator=design_estimator(
                                       design, ts, sensors=sensors, disturbance=False))
    cases = []
    for scenario in scenarios:
        square = scenario == "square_waves"
        scene = (dict(T=duration, trajectory=reference, disturbance=False, theta0=(0.0, 0.0))
                 if square else dict(T=10.0, trajectory=paper_reference))
        cases.append((scenario, "Quanser's LQR", "quanser_lqr", plant, sensors, scene))
        for c in controllers:
            cases.append((scenario, f"{c}, output feedback", c, plant, sensors, scene))
        if attribution and "composite" in controllers:
            cases.append((scenario, "composite, output feedback, no disturbance estimate",
                          plain, plant, sensors, scene))
            cases.append((scenario, "composite, full state", "composite", plant, None, scene))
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
    rows, responses = [], {}
    for scenario, label, controller, arm, reads, scene in cases:
        start = time.perf_counter()
        row = {"scenario": scenario, "label": label, "error": None,
               "controller": controller if isinstance(controller, str) else controller.name}
        try:
            if controller == "quanser_lqr" or not isinstance(controller, str):
                own = quanser_lqr(params) if controller == "quanser_lqr" else controller
                response = simulate(own, arm=design, plant=arm, saturate="current",
                                    sensors=reads, **scene)
            else:
                response = simulate(controller, arm=design, plant=arm,
                                    gains=gains[controller], sample_time=ts,
                                    saturate="current", sensors=reads, **scene)
            row.update(_sensor_metrics(response, arm, scenario == "square_waves"))
            responses[(scenario, label)] = response
        except SimulationDiverged as error:
            row["error"] = str(error)
        row["seconds"] = time.perf_counter() - start
        rows.append(row)
        say(f"ran {label} on {scenario} in {row['seconds']:.1f} s")
    return SensorStudy(rows, responses, setup)
