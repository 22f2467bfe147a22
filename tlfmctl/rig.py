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

from .closedloop import SimulationDiverged, design_gains, digital_controller, simulate
from .controllers import paper_reference
from .engine import ArmBatch, held_batch_stepper
from .estimation import design_estimator
from .model import SMALL_DEFLECTION_RANGE, TLFM
from .params import IDENTIFIED_PARAMS, TLFMParams, check_bool, check_real
from .sensors import Sensors, encoder_resolution, gauge_matrix, quantise
from .stepping import substep_plan
from .studies import reference_moves, step_settling

__all__ = ["COLUMNS", "UNITS", "SHIPPED_RUNS", "RigRun", "load_run", "QUANSER_GAINS",
           "QUANSER_RATE_FILTER", "QUANSER_GAUGE_FILTER", "QUANSER_BIAS_WINDOW",
           "QUANSER_SAMPLE_TIME", "quanser_lqr", "replay", "replay_batch", "FIT_PARAMETERS", "FIT_COLUMNS",
           "FitResult", "fit", "fit_provenance", "apply_parameters", "identified_params",
           "DEFAULT_FIT",
           "HAND_CALIBRATION", "SEPARABLE", "sensitivity", "FIT_STEP", "raw_gauge",
           "gauge_noise_rms", "QUIET_AFTER", "LoggedReference", "design_params",
           "SENSOR_SCENARIOS", "SensorStudy", "sensor_study", "sensor_run_metrics",
           "SETTLE_BAND", "SETTLE_WITHIN"]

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
    def checksum(self):
        """SHA-256 of the run's numbers (every column of `COLUMNS` in order, as float64),
        hex: the same run gives the same checksum whatever file it was read from.

        Examples
        --------
        >>> len(load_run("quanser_2dsfl_fsf").checksum)
        64
        """
        import hashlib

        digest = hashlib.sha256()
        for column in COLUMNS:
            digest.update(column.encode())
            digest.update(np.ascontiguousarray(self.data[column], dtype="<f8").tobytes())
        return digest.hexdigest()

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


UNITS = {"t_s": {"s": 1.0, "ms": 1e-3},
         "angle": {"deg": 1.0, "rad": 180.0 / math.pi},
         "current": {"A": 1.0, "mA": 1e-3}}
"""The units `load_run` converts from: time (to s), the angles (to deg), the currents
(to A)."""


def _unit_kind(column):
    return "t_s" if column == "t_s" else "current" if column.endswith("_A") else "angle"


def load_run(path, columns=None, units=None, *, name=None):
    """Read a rig run: a CSV file, QUARC ``.mat`` logs, or a shipped run by name.

    A user's own logs come in through `columns` (where each of `COLUMNS` is in the file)
    and `units` (what unit it is written in); docs/rig.md ("Your own logs") describes
    both formats.

    - **CSV**: a header row, then one row per sample. ``columns`` maps a column of
      `COLUMNS` to the file's header name for it (default: the same name).
    - **QUARC .mat** (one file or several): each Simulink "To File" block saves one
      matrix, time in its first row and its signals in the others, as Quanser's own
      Results folder holds them; or a "To Workspace" structure with time
      (``.time``, ``.signals.values``). ``columns`` maps a column to ``"variable[i]"``,
      signal i (from 0) of that variable (``"variable"`` alone for its only signal).
      Time is the variables' own (all must share it); ``t_s`` need not be mapped.
      MATLAB files of version 7.3 (HDF5) are not read: save with ``-v7``.

    Parameters
    ----------
    path : str, path-like, or sequence of them
        A CSV file, one or several .mat files, or a name of `SHIPPED_RUNS`.
    columns : dict, optional
        Column of `COLUMNS` -> where it is in the file.
    units : dict, optional
        Column -> its unit in the file, one of `UNITS` (default s, deg and A).
    name : str, optional
        The run's name (default the file's stem).

    Returns
    -------
    RigRun

    Raises
    ------
    ValueError
        A column it cannot place (named, with what the file holds), a unit it does not
        know, a non-numeric or NaN entry (column and row), time not uniformly spaced
        (where), an angle column in radians (which, and why it looks so). A deflection
        column that looks like radians warns instead (a run that barely moves is
        possible).

    Examples
    --------
    >>> run = load_run("quanser_2dsfl_fsf")
    >>> len(run.t), run.name
    (9719, 'quanser_2dsfl_fsf')
    """
    columns = {} if columns is None else columns
    units = {} if units is None else units
    for label, given in (("columns", columns), ("units", units)):
        if not isinstance(given, dict):
            raise ValueError(f"{label} must be a dict keyed by the columns of COLUMNS, got "
                             f"{given!r}")
        unknown = sorted(set(given) - set(COLUMNS))
        if unknown:
            raise ValueError(f"{label} names {unknown}, which are not run columns; the "
                             f"columns are {list(COLUMNS)}")
    for column, unit in units.items():
        known = UNITS[_unit_kind(column)]
        if unit not in known:
            raise ValueError(f"units[{column!r}] = {unit!r} is not a unit load_run knows "
                             f"for that column; use one of {list(known)}")
    if isinstance(path, str) and path in SHIPPED_RUNS:
        stem, files = path, [_DATA / SHIPPED_RUNS[path]]
    else:
        many = isinstance(path, (list, tuple))
        files = [Path(p) for p in (path if many else [path])]
        if not files:
            raise ValueError("path must name at least one file")
        for file in files:
            if not file.is_file():
                raise ValueError(f"path must be a CSV or .mat file or one of "
                                 f"{list(SHIPPED_RUNS)}, got {str(file)!r} (no such file)")
        stem = files[0].stem
    mat = [f.suffix.lower() == ".mat" for f in files]
    if any(mat) and not all(mat) or (len(files) > 1 and not all(mat)):
        raise ValueError(f"path: several files must all be .mat logs, got "
                         f"{[str(f) for f in files]}")
    where = ", ".join(str(f) for f in files)
    data = _read_mat(files, columns) if all(mat) else _read_csv(files[0], columns)
    for column, unit in units.items():
        data[column] = data[column] * UNITS[_unit_kind(column)][unit]
    _check_time(where, data["t_s"])
    _check_units(where, data)
    return RigRun(data, stem if name is None else str(name), where)


def _read_csv(file, columns):
    """The run's columns (in the file's units) from a CSV file with a header."""
    try:
        with open(file, newline="", encoding="utf-8") as f:
            rows = list(csv.reader(f))
    except UnicodeDecodeError as error:
        raise ValueError(f"{file}: not UTF-8 text (a CSV file of numbers is): {error}") from None
    if not rows:
        raise ValueError(f"{file}: empty file")
    header = [h.strip() for h in rows[0]]
    wanted = {c: columns.get(c, c) for c in COLUMNS}
    missing = [c for c, h in wanted.items() if h not in header]
    if missing:
        mapped = {c: wanted[c] for c in missing if c in columns}
        extra = [h for h in header if h not in wanted.values()]
        raise ValueError(f"{file}: missing column(s) {missing}"
                         + (f" (mapped to {mapped}, not in the header)" if mapped else "")
                         + (f"; found unknown column(s) {extra}" if extra else "")
                         + f"; expected {list(COLUMNS)}, or map them with columns=")
    data = {}
    for c in COLUMNS:
        at = header.index(wanted[c])
        values = np.empty(len(rows) - 1)
        for r, row in enumerate(rows[1:]):
            try:
                values[r] = float(row[at])
            except (ValueError, IndexError):
                raise ValueError(f"{file}: column {wanted[c]!r}, data row {r + 1}: not a "
                                 f"number ({row[at] if at < len(row) else 'missing'!r})"
                                 ) from None
        _check_finite(file, wanted[c], values)
        data[c] = values
    return data


def _check_finite(file, column, values):
    bad = np.flatnonzero(~np.isfinite(values))
    if bad.size:
        raise ValueError(f"{file}: column {column!r} has {bad.size} NaN or infinite "
                         f"value(s), first at data row {bad[0] + 1}")


def _mat_variables(files):
    """name -> (time, signals (n_signals, samples), file) of every matrix or structure
    with time in the .mat files."""
    from scipy.io import loadmat

    found = {}
    for file in files:
        try:
            contents = loadmat(file, squeeze_me=False, struct_as_record=False)
        except NotImplementedError:
            raise ValueError(f"{file}: a MATLAB 7.3 (HDF5) file, which scipy.io.loadmat "
                             "cannot read: save it with save(..., '-v7')") from None
        except (ValueError, TypeError, OSError) as error:
            raise ValueError(f"{file}: not a MATLAB .mat file ({error})") from None
        for key, value in contents.items():
            if key.startswith("__"):
                continue
            if isinstance(value, np.ndarray) and value.dtype.kind in "fiu" and value.ndim == 2:
                if value.shape[0] >= 2 and value.shape[1] >= 2:   # time-first matrix
                    found[key] = (value[0].astype(float), value[1:].astype(float), file)
            elif isinstance(value, np.ndarray) and value.dtype == object and value.size == 1:
                record = value.flat[0]
                t = getattr(record, "time", None)
                signals = getattr(record, "signals", None)
                if t is None or signals is None:
                    continue
                signals = np.asarray(signals).flat[0]
                values = np.asarray(getattr(signals, "values", None), dtype=float)
                t = np.asarray(t, dtype=float).ravel()
                values = values.reshape(t.size, -1) if values.size else values
                found[key] = (t, values.T, file)
    return found


def _read_mat(files, columns):
    """The run's columns (in the log's units) from QUARC .mat logs."""
    variables = _mat_variables(files)
    where = ", ".join(str(f) for f in files)
    if not variables:
        raise ValueError(f"{where}: no time-first matrix or structure with time in the file(s)")
    data, time_of = {}, None
    for c in COLUMNS:
        if c == "t_s" and c not in columns:
            continue
        spec = str(columns.get(c, c))
        base, _, rest = spec.partition("[")
        if base not in variables:
            raise ValueError(f"{where}: column {c!r} is mapped to {spec!r}, but there is no "
                             f"variable {base!r}; the logs hold {sorted(variables)} (map "
                             f"columns with columns={{{c!r}: 'variable[i]'}})")
        t, signals, file = variables[base]
        if rest:
            if not rest.endswith("]") or not rest[:-1].strip().isdigit():
                raise ValueError(f"columns[{c!r}] = {spec!r}: write 'variable[i]', i a "
                                 "signal index from 0")
            index = int(rest[:-1])
        elif signals.shape[0] == 1:
            index = 0
        else:
            raise ValueError(f"columns[{c!r}] = {spec!r}: {base!r} holds {signals.shape[0]} "
                             f"signals; say which with '{base}[i]'")
        if index >= signals.shape[0]:
            raise ValueError(f"columns[{c!r}] = {spec!r}: {base!r} ({file}) holds "
                             f"{signals.shape[0]} signals (0 to {signals.shape[0] - 1})")
        if time_of is None:
            time_of = (base, t)
        elif t.shape != time_of[1].shape or not np.allclose(t, time_of[1], rtol=0,
                                                               atol=1e-9):
            raise ValueError(f"{where}: {base!r} and {time_of[0]!r} are not logged at the "
                             "same times (each To File block must share the model's step)")
        _check_finite(file, spec, signals[index])
        data[c] = signals[index].copy()
    if "t_s" not in data:
        data["t_s"] = time_of[1].copy()
    return {c: data[c] for c in COLUMNS}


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


def _quanser_law(k, limit, ts):
    """(output, update) of Quanser's loop as array kernels: x (10,) or (10, B), u (6,)
    or (6, B), `limit` (2,) or (2, B); `quanser_lqr` is a batch of one, `replay_batch`
    a batch of B. States: rate filter (position, rate) x 2, gauge filter (output, rate)
    x 2, bias sums x 2."""
    wr, zr = 2 * math.pi * QUANSER_RATE_FILTER[0], QUANSER_RATE_FILTER[1]
    wg, zg = 2 * math.pi * QUANSER_GAUGE_FILTER[0], QUANSER_GAUGE_FILTER[1]
    counts = np.round(np.asarray(QUANSER_BIAS_WINDOW, dtype=float) / ts)

    def output(t, x, u):
        theta, ref = u[0:2], u[4:6]
        rate, defl, ddefl = x[2:4], x[4:6], x[6:8]
        err = np.stack([ref - theta, -defl, -rate, -ddefl])
        current = np.clip(np.einsum("ij,ji...->i...", k, err), -limit, limit)
        return np.concatenate([current, rate, defl, ddefl])

    def update(t, x, u):
        theta, gauge = u[0:2], u[2:4]
        pos, rate, defl, ddefl, total = x[0:2], x[2:4], x[4:6], x[6:8], x[8:10]
        window = counts.reshape((2,) + (1,) * (u.ndim - 1))
        inside = np.round(t / ts) < window
        removed = np.where(inside, 0.0, gauge - total / window)
        return np.concatenate([
            pos + ts * rate, rate + ts * (wr**2 * (theta - pos) - 2 * zr * wr * rate),
            defl + ts * ddefl, ddefl + ts * (wg**2 * (removed - defl) - 2 * zg * wg * ddefl),
            np.where(inside, total + gauge, total)])

    return output, update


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
    output, update = _quanser_law(k, np.asarray(p.current_limit, dtype=float), ts)

    def labels(base):
        return [f"{base}[{i}]" for i in range(2)]

    return ct.nlsys(lambda t, x, u, params_: update(t, x, u),
                    lambda t, x, u, params_: output(t, x, u), dt=ts, name=name,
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
    >>> short = load_run("quanser_2dsfl_fsf").window(0.0, 0.2)
    >>> sims = replay_batch(short, [identified_params(), TLFMParams()])
    >>> [len(s.t) for s in sims]
    [100, 100]
    """
    if not isinstance(run, RigRun):
        raise ValueError(f"run must be a RigRun, got {type(run).__name__}")
    params = list(params) if isinstance(params, (list, tuple)) else None
    if not params:
        raise ValueError("params must be a non-empty list of TLFMParams")
    for i, p in enumerate(params):
        if not isinstance(p, TLFMParams):
            raise ValueError(f"params[{i}] must be a TLFMParams, got {type(p).__name__}")
    feedback = _check_feedback(feedback)
    ts = run.sample_time
    if abs(ts - QUANSER_SAMPLE_TIME) > 1e-9:
        raise ValueError(f"run's sample time is {ts:g} s; the rig's loop runs at "
                         f"{QUANSER_SAMPLE_TIME:g} s")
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
    gains = np.asarray(QUANSER_GAINS, dtype=float)
    if feedback == "partial":
        gains = gains * np.array([1.0, 0.0, 1.0, 0.0])
    output, update = _quanser_law(gains, np.array([p.current_limit for p in params]).T, ts)
    resolution = np.array([encoder_resolution(p) for p in params])
    gauge = np.stack([gauge_matrix(a) for a in arms])
    gain = np.array([p.torque_per_amp for p in params])
    amps = np.array([p.current_limit for p in params])
    limit_tip = SMALL_DEFLECTION_RANGE * np.array([p.link_length for p in params])
    tip = np.stack([arm.tip_matrix for arm in arms])
    refs = np.radians(np.stack([run["theta1_ref_deg"], run["theta2_ref_deg"]]))
    h = ts / sub

    def rhs(t, x, tau):
        return np.concatenate([x[:, n:], batch.accelerations(x[:, :n], x[:, n:], tau)], 1)

    hold = held_batch_stepper(batch, h, rhs)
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
            step = hold(t, x, gain * np.clip(current.T, -amps, amps))
            for j in range(sub):
                x = step(t + j * h, x)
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
    return _batch_residuals(runs, base, names, [v], n_modes, feedback, columns)[0]


def _batch_residuals(runs, base, names, vs, n_modes, feedback, columns=FIT_COLUMNS):
    """The fit's residual vector at each parameter vector of `vs` (None where a replay
    diverges), every run replayed for all of them in one batch (`replay_batch`)."""
    params = [apply_parameters(base, dict(zip(names, v))) for v in vs]
    out = [[] for _ in vs]
    for run in runs:
        spreads = [np.std(run[c]) or 1.0 for c in columns]
        for i, sim in enumerate(replay_batch(run, params, n_modes=n_modes,
                                             feedback=feedback)):
            if out[i] is None:
                continue
            if isinstance(sim, SimulationDiverged):
                out[i] = None
                continue
            out[i] += [(sim[c] - run[c]) / (s * math.sqrt(len(run.t)))
                       for c, s in zip(columns, spreads)]
    return [None if r is None else np.concatenate(r) for r in out]


def _columns(args):
    """The residuals of a chunk of the Jacobian's columns, one batch."""
    runs, base, names, v, js, steps, n_modes, feedback, columns = args
    vs = []
    for j, step in zip(js, steps):
        w = np.array(v, dtype=float)
        w[j] += step
        vs.append(w)
    return _batch_residuals(runs, base, names, vs, n_modes, feedback, columns)


def _diverged(runs):
    """The residual given to every sample of a diverging replay: 10 spreads, a fit far
    worse than any converging one."""
    return 10.0 / math.sqrt(len(runs[0].t))


def _difference_jacobian(mapper, runs, base, names, v, f0, steps, n_modes, feedback,
                         columns, chunks=1):
    """Forward differences of `_residuals` at v with `steps`, a column per parameter:
    the columns in `chunks` batches (`replay_batch`), run by ``mapper`` (`map`, or an
    executor's, one chunk per worker)."""
    order = np.array_split(np.arange(len(v)), max(1, min(int(chunks), len(v))))
    tasks = [(runs, base, names, v, list(js), [steps[j] for j in js], n_modes, feedback,
              columns) for js in order if len(js)]
    cols = [c for part in mapper(_columns, tasks) for c in part]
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
    rough at small steps: `FIT_STEP`), its columns replayed as one batch
    (`replay_batch`), or as `jobs` batches on as many processes.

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
        key = np.asarray(v, dtype=float).tobytes()
        if state.get("key") == key:       # least_squares asks f(v), then J(v): once
            return state["value"]
        r = _residuals(runs, base, names, v, n_modes, feedback, columns)
        if r is None:  # a diverging replay: a fit far worse than any converging one
            r = np.full(state.get("size", sum(len(x.t) for x in runs) * len(columns)),
                        _diverged(runs))
        state.update(size=r.size, key=key, value=r)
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
                                    v, f0, steps, n_modes, feedback, columns,
                                    chunks=int(jobs))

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
            jac = _difference_jacobian(pool.map, *options, chunks=int(jobs))
    else:
        jac = _difference_jacobian(map, *options)
    sd, corr, pairs = _spread(jac, f0, names)
    return {"names": names, "std": sd, "correlation": corr, "inseparable": pairs}


def _current(base, name):
    field, index, kind, _ = FIT_PARAMETERS[name]
    value = getattr(base, field)
    return float(value if index is None else value[index])


def fit_provenance(result, runs, command):
    """The provenance of a fitted arm, for `TLFMParams.to_file`: the runs it was fitted
    on (name, source, samples, `RigRun.checksum`), the command, and the fit's table
    (values, one-sigma spreads, start, NRMSE fits before and after per run, cost,
    evaluations, the optimiser's message, inseparable pairs).

    Parameters
    ----------
    result : FitResult
    runs : RigRun or sequence of RigRun
    command : str
        What made it, as a user would type it again.

    Returns
    -------
    dict
    """
    if not isinstance(result, FitResult):
        raise ValueError(f"result must be a FitResult, got {type(result).__name__}")
    runs = [runs] if isinstance(runs, RigRun) else list(runs)
    for i, run in enumerate(runs):
        if not isinstance(run, RigRun):
            raise ValueError(f"runs[{i}] must be a RigRun, got {type(run).__name__}")
    return {"command": str(command),
            "runs": [{"name": r.name, "source": r.source, "samples": int(len(r.t)),
                      "sha256": r.checksum} for r in runs],
            "fit": {"values": {k: float(v) for k, v in result.values.items()},
                    "std": {k: float(v) for k, v in result.std.items()},
                    "start": {k: float(v) for k, v in result.start.items()},
                    "fit_before": result.fit_before, "fit_after": result.fit_after,
                    "cost": float(result.cost), "nfev": int(result.nfev),
                    "seconds": float(result.seconds), "message": str(result.message),
                    "inseparable": [[a, b, float(c)] for a, b, c in result.inseparable]}}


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
            row.update(sensor_run_metrics(response, arm, scenario == "square_waves"))
            responses[(scenario, label)] = response
        except SimulationDiverged as error:
            row["error"] = str(error)
        row["seconds"] = time.perf_counter() - start
        rows.append(row)
        say(f"ran {label} on {scenario} in {row['seconds']:.1f} s")
    return SensorStudy(rows, responses, setup)
