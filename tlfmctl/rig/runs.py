"""Measured runs of the rig: `RigRun`, `load_run` (the shipped Quanser run, a user's CSV with
a column map, QUARC `.mat` logs), their units and checks."""

from __future__ import annotations

import csv
import dataclasses
import io
import math
import os
import warnings
from pathlib import Path

import numpy as np

from .._files import write_text
from ..params import check_bool


COLUMNS = ("t_s", "theta1_ref_deg", "theta1_deg", "defl1_deg", "theta2_ref_deg", "theta2_deg",
           "defl2_deg", "current1_cmd_A", "current1_A", "current2_cmd_A", "current2_A")
"""The columns of a rig run: time (s), per stage the joint reference and encoder angle, the
deflection angle as the controller saw it (deg), the current command and the measured
current (A)."""


SHIPPED_RUNS = {"quanser_2dsfl_fsf": "quanser_2dsfl_fsf.csv"}
"""Runs shipped as package data (``tlfmctl/data``), by name: a real 2DSFL under Quanser's
full-state-feedback LQR (attribution in ``tlfmctl/data/NOTICE.md``)."""


_DATA = Path(__file__).parent.parent / "data"


FIT_COLUMNS = ("theta1_deg", "theta2_deg", "defl1_deg", "defl2_deg", "current1_cmd_A",
               "current2_cmd_A")
"""The columns a fit compares (and `RigRun.nrmse` reports by default)."""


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
        text = io.StringIO()
        writer = csv.writer(text)
        writer.writerow(COLUMNS)
        for row in zip(*(self.data[c] for c in COLUMNS)):
            writer.writerow([f"{v:.10g}" for v in row])
        return write_text(path, text.getvalue())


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
        given = list(path) if isinstance(path, (list, tuple)) else [path]
        for p in given:
            if not isinstance(p, (str, os.PathLike)):
                raise ValueError(f"path must be a CSV or .mat file (str or path-like), "
                                 f"several .mat files, or one of {list(SHIPPED_RUNS)}; got "
                                 f"{p!r} ({type(p).__name__})")
        files = [Path(p) for p in given]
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
