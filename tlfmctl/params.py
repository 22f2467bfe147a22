"""Numbers and units of the two-link flexible arm, with their sources.

This module is the only place in the package where a physical constant is written down.
It holds `TLFMParams`, a frozen dataclass whose defaults are the Quanser 2-DOF Serial
Flexible Link rig of the paper's Table 1, completed from Quanser's own configuration file
(``config_2dslf.m``) and reference manual where the paper is silent, and its validation.
Beam math, dynamics and control live in the modules below it (`tlfmctl.modes` first).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from ._files import write_text

__all__ = ["TLFMParams", "DE_LUCA_SICILIANO_EXAMPLE", "STEEL_YOUNGS_MODULUS", "check_real",
           "check_bool", "check_array", "hub_inertia", "GAUGE_NOISE_RMS", "GAUGE_BIAS",
           "PARAMS_FILE_FORMAT", "read_params_file"]

INCH = 0.0254
"""One inch in metres (exact)."""

STEEL_YOUNGS_MODULUS = 2.068427e11
"""Young's modulus of the links' spring steel (Pa), Quanser ``config_2dslf.m``."""

_STRIP_WIDTH = (3.0 * INCH, 1.5 * INCH)
"""Width of the steel strips (m), Quanser 2DSFL reference manual."""

_STRIP_THICKNESS = (0.050 * INCH, 0.035 * INCH)
"""Thickness of the steel strips (m), Quanser 2DSFL reference manual."""

_MOTOR_ROTOR_INERTIA = (6.28e-6, 1.03e-6)
"""Rotor inertia of each drive motor (kg m^2), Quanser ``config_2dslf.m``."""

_FIXTURE_INERTIA = (7.36e-4, 4.45e-4)
"""Inertia of the clamp fixture that holds each link on its gearhead (kg m^2), Quanser."""

TABLE1_EQUIVALENT_INERTIA = (0.17043, 0.0064387)
"""Table 1 "link moment of inertia" (kg m^2): Quanser's J12 / J22, the equivalent inertia of
each link with what it carries about its joint. Not a flexural rigidity; a plausibility check
only."""

TABLE1_LINK_INERTIA = (0.00249, 0.0008416)
"""Table 1 "inertia of link w.r.t. joints" (kg m^2): the bare beam about its joint,
rho_i l_i^3 / 3 to 2-3 %. A check, not an input."""


def _flexural_rigidity(width, thickness):
    """EI = E w t^3 / 12 of a rectangular steel strip (N m^2)."""
    return tuple(STEEL_YOUNGS_MODULUS * w * t**3 / 12.0 for w, t in zip(width, thickness))


def hub_inertia(gear_ratio, rotor=_MOTOR_ROTOR_INERTIA, fixture=_FIXTURE_INERTIA):
    """Reflected rotor plus fixture inertia of each drive, Kg^2 Jm + Jfix (kg m^2).

    Parameters
    ----------
    gear_ratio : tuple of float
        Kg of each drive.
    rotor, fixture : tuple of float
        Motor rotor inertia Jm and clamp fixture inertia Jfix (kg m^2); default Quanser's.

    Examples
    --------
    >>> [round(j, 5) for j in hub_inertia((100.0, 50.0))]
    [0.06354, 0.00302]
    """
    return tuple(g**2 * jm + jf for g, jm, jf in zip(gear_ratio, rotor, fixture))

# Which fields must be strictly positive; the others must be non-negative.
_POSITIVE = {"link_length", "link_density", "flexural_rigidity", "gear_ratio",
             "torque_constant", "joint_limit", "torque_limit", "drive_efficiency",
             "current_limit", "encoder_counts", "gauge_gain"}
_PAIRS = {"link_length", "link_density", "flexural_rigidity", "hub_inertia", "joint_damping",
          "gear_ratio", "torque_constant", "joint_limit", "torque_limit", "joint_coulomb",
          "drive_efficiency", "current_limit", "encoder_counts", "gauge_gain"}


@dataclass(frozen=True)
class TLFMParams:
    """Physical parameters of a planar two-link flexible arm.

    Link-wise fields are 2-tuples ``(link 1, link 2)``. Defaults are the Quanser 2-DOF
    Serial Flexible Link rig (the paper's Table 1, completed from Quanser's configuration
    file; see ``docs/model.md``).

    Parameters
    ----------
    link_length : tuple of float
        l_i, length of each flexible link (m). Table 1: 0.201, 0.2.
    link_density : tuple of float
        rho_i, mass per unit length of each link (kg/m). Table 1: 0.9059, 0.3072.
    flexural_rigidity : tuple of float
        EI_i (N m^2). Steel strips 3.0 in x 0.050 in and 1.5 in x 0.035 in with
        E = 2.068427e11 Pa: 2.690, 0.4614.
    hub_inertia : tuple of float, optional
        J_h1 turns with theta1; J_h2 (the second drive, mounted at the tip of link 1) turns
        with the base tangent of link 2 (kg m^2). Default None: Kg^2 Jm + Jfix from this
        instance's `gear_ratio` and Quanser's rotor and fixture inertias (`hub_inertia`),
        0.0635 and 0.00302 at the rig's gear ratios.
    elbow_mass : float
        m_h2, point mass of the second drive stage at the tip of link 1 (kg). Quanser M12:
        1.578.
    payload_mass : float
        M_p, point mass at the tip of link 2 (kg). Quanser M22 end-effector: 0.157.
    payload_inertia : float
        J_p, rotary inertia of the payload, turning with the tip tangent of link 2 (kg m^2).
        Quanser: 3.25e-5.
    modal_damping : float
        Damping ratio zeta of every flexible mode (dimensionless). Not given by the paper or
        Quanser; 0.02 sits in the 0.01-0.07 range typical of steel strips.
    joint_damping : tuple of float
        Viscous joint friction b_i, the paper's D_1 (N m s/rad). Not given anywhere; zero by
        default (`tlfmctl.rig.identified_params` has the rig's).
    joint_coulomb : tuple of float
        Coulomb joint friction F_i (N m): a torque -F_i tanh(theta_i' / v_s) with
        v_s = `tlfmctl.model.COULOMB_SMOOTHING` (docs/rig.md). Zero by default.
    gear_ratio : tuple of float
        Gearhead ratio of each drive. Table 1: 100, 50.
    torque_constant : tuple of float
        Motor torque constant (N m/A). Table 1: 0.119, 0.0234 (Quanser's files for the
        rig's loop: 0.0232).
    drive_efficiency : tuple of float
        Gearbox efficiency of each drive: joint torque per amp of motor current
        ``torque_per_amp`` = drive_efficiency x torque_constant x gear_ratio. Quanser: 0.75.
    current_limit : tuple of float
        The amplifiers' current limits (A), Quanser: 0.94 and 1.2.
    encoder_counts : tuple of float
        Encoder counts per revolution of each motor shaft (before the gearhead), Quanser:
        4096; at the joint one count is 2 pi / (counts x gear_ratio) rad.
    gauge_gain : tuple of float
        Calibration factor of each strain gauge: it reads gauge_gain x (L/3) u''(0)
        (`tlfmctl.sensors.gauge_matrix`). 1 is Quanser's calibration.
    joint_limit : tuple of float
        Joint range, symmetric about zero (rad). Table 1: +-90 deg.
    torque_limit : tuple of float
        Torque each drive can give at its joint (N m): the amplifiers' current limits
        (0.94 and 1.2 A) x the joint torque per amp, 0.75 Kt Kg = 8.925 and 0.870 N m/A
        (drive efficiency 0.75): 8.39 and 1.04 (Quanser's files, design notes section 6;
        0.1 had 0.82 for joint 2, stage 1's current limit applied to stage 2).

    Raises
    ------
    ValueError
        If a field has the wrong length, is NaN or infinite, is non-positive where it must
        be positive, or negative where it must be non-negative. The message names the field
        and the value.

    Examples
    --------
    >>> p = TLFMParams()
    >>> p.link_length
    (0.201, 0.2)
    >>> heavy = p.replace(payload_mass=0.3)
    >>> heavy.payload_mass
    0.3
    >>> TLFMParams(link_length=(0.2, -1.0))
    Traceback (most recent call last):
    ...
    ValueError: link_length must be positive, got (0.2, -1.0)
    """

    link_length: tuple = (0.201, 0.2)
    link_density: tuple = (0.9059, 0.3072)
    flexural_rigidity: tuple = _flexural_rigidity(_STRIP_WIDTH, _STRIP_THICKNESS)
    hub_inertia: tuple | None = None
    elbow_mass: float = 1.578
    payload_mass: float = 0.157
    payload_inertia: float = 3.25e-5
    modal_damping: float = 0.02
    joint_damping: tuple = (0.0, 0.0)
    gear_ratio: tuple = (100.0, 50.0)
    torque_constant: tuple = (0.119, 0.0234)
    joint_limit: tuple = (math.pi / 2, math.pi / 2)
    torque_limit: tuple = (8.39, 1.04)
    joint_coulomb: tuple = (0.0, 0.0)
    drive_efficiency: tuple = (0.75, 0.75)
    current_limit: tuple = (0.94, 1.2)
    encoder_counts: tuple = (4096.0, 4096.0)
    gauge_gain: tuple = (1.0, 1.0)

    def __post_init__(self):
        if self.hub_inertia is None:
            object.__setattr__(self, "hub_inertia",
                               hub_inertia(_as_pair("gear_ratio", self.gear_ratio)))
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if f.name in _PAIRS:
                value = _as_pair(f.name, value)
                object.__setattr__(self, f.name, value)
                numbers = value
            else:
                value = check_real(f.name, value)
                object.__setattr__(self, f.name, value)
                numbers = (value,)
            if f.name in _POSITIVE and not all(v > 0 for v in numbers):
                raise ValueError(f"{f.name} must be positive, got {value!r}")
            if not all(v >= 0 for v in numbers):
                raise ValueError(f"{f.name} must be non-negative, got {value!r}")

    def replace(self, **changes):
        """Return a copy with some fields changed (validated like the constructor).

        A hub inertia that was derived from the gear ratio (the default) is derived again
        when only `gear_ratio` changes; one that was set explicitly is kept.

        Examples
        --------
        >>> TLFMParams().replace(modal_damping=0.05).modal_damping
        0.05
        >>> [round(j, 5) for j in TLFMParams().replace(gear_ratio=(50, 50)).hub_inertia]
        [0.01644, 0.00302]
        """
        if ("gear_ratio" in changes and "hub_inertia" not in changes
                and self.hub_inertia == hub_inertia(self.gear_ratio)):
            changes["hub_inertia"] = None
        return dataclasses.replace(self, **changes)

    @property
    def torque_per_amp(self):
        """Joint torque per amp of motor current, drive_efficiency x Kt x Kg (N m/A).

        Examples
        --------
        >>> [round(k, 4) for k in TLFMParams().torque_per_amp]
        [8.925, 0.8775]
        """
        return tuple(e * kt * kg for e, kt, kg in zip(self.drive_efficiency,
                                                       self.torque_constant, self.gear_ratio))

    @property
    def link_mass(self):
        """m_i = rho_i l_i, mass of each bare link (kg)."""
        return tuple(r * l for r, l in zip(self.link_density, self.link_length))

    def to_file(self, path, *, provenance=None, overwrite=False):
        """Write the parameters to a JSON file (`PARAMS_FILE_FORMAT`) that `from_file`
        reads back exactly (every float to its last bit).

        Parameters
        ----------
        path : str or os.PathLike
        provenance : dict, optional
            Where the values came from, kept beside them as given (JSON types only): the
            runs' checksums, the command that made them, the fit's table and spreads
            (`tlfmctl.rig.fit_provenance` builds one from a fit).
        overwrite : bool
            Replace an existing file; without it an existing file is a FileExistsError.

        Returns
        -------
        pathlib.Path

        Examples
        --------
        >>> import tempfile, os
        >>> path = os.path.join(tempfile.mkdtemp(), "arm.json")
        >>> p = TLFMParams(payload_mass=0.3)
        >>> TLFMParams.from_file(p.to_file(path, provenance={"by": "hand"})) == p
        True
        """
        import json
        from pathlib import Path

        path = Path(path)
        if path.exists() and not overwrite:
            raise FileExistsError(f"{str(path)!r} exists: pass overwrite=True to replace it")
        units = {name: unit for name, _, unit in self.table()}
        document = {"format": PARAMS_FILE_FORMAT,
                    "params": {f.name: (list(getattr(self, f.name)) if f.name in _PAIRS
                                        else getattr(self, f.name))
                               for f in dataclasses.fields(self)},
                    "units": units, "provenance": {} if provenance is None else provenance}
        try:
            text = json.dumps(document, indent=2, allow_nan=False)
        except (TypeError, ValueError) as error:
            raise ValueError(f"provenance must hold JSON values only (str, numbers, lists, "
                             f"dicts; finite): {error}") from None
        return write_text(path, text + "\n")

    @classmethod
    def from_file(cls, path):
        """The parameters of a file written by `to_file` (`read_params_file` gives its
        provenance too).

        Parameters
        ----------
        path : str or os.PathLike

        Returns
        -------
        TLFMParams
        """
        return read_params_file(path)[0]

    def table(self):
        """Rows ``(field, value, unit)`` of every parameter, for printing.

        Examples
        --------
        >>> TLFMParams().table()[0]
        ('link_length', (0.201, 0.2), 'm')
        """
        units = {"link_length": "m", "link_density": "kg/m", "flexural_rigidity": "N m^2",
                 "hub_inertia": "kg m^2", "elbow_mass": "kg", "payload_mass": "kg",
                 "payload_inertia": "kg m^2", "modal_damping": "-",
                 "joint_damping": "N m s/rad", "gear_ratio": "-",
                 "torque_constant": "N m/A", "joint_limit": "rad", "torque_limit": "N m",
                 "joint_coulomb": "N m", "drive_efficiency": "-", "current_limit": "A",
                 "encoder_counts": "1/rev", "gauge_gain": "-"}
        return [(f.name, getattr(self, f.name), units[f.name])
                for f in dataclasses.fields(self)]


PARAMS_FILE_FORMAT = "tlfmctl.TLFMParams/1"
"""The ``format`` entry of a parameters file: a JSON object with ``format``, ``params``
(every field of `TLFMParams`, pairs as two-element lists, SI units), ``units`` (for the
reader; not read back) and ``provenance`` (free JSON)."""


def read_params_file(path):
    """(TLFMParams, provenance dict) of a parameters file (`TLFMParams.to_file`).

    Every field must be there, and nothing else: a missing or unknown name is a
    ValueError naming it and the file, as is a value out of range.

    Examples
    --------
    >>> import tempfile, os
    >>> path = os.path.join(tempfile.mkdtemp(), "arm.json")
    >>> _ = TLFMParams().to_file(path, provenance={"command": "by hand"})
    >>> read_params_file(path)[1]
    {'command': 'by hand'}
    """
    import json
    from pathlib import Path

    if not isinstance(path, (str, bytes)) and not hasattr(path, "__fspath__"):
        raise ValueError(f"path must be a file name, got {path!r}")
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no parameters file {str(path)!r}")
    try:
        document = json.loads(path.read_text(encoding="utf-8"))
    except UnicodeDecodeError as error:
        raise ValueError(f"{str(path)!r} is not UTF-8 text: {error}") from None
    except json.JSONDecodeError as error:
        raise ValueError(f"{str(path)!r} is not JSON: {error}") from None
    if not isinstance(document, dict) or document.get("format") != PARAMS_FILE_FORMAT:
        found = document.get("format") if isinstance(document, dict) else type(document).__name__
        raise ValueError(f"{str(path)!r} is not a tlfmctl parameters file (format "
                         f"{PARAMS_FILE_FORMAT!r} expected, found {found!r})")
    values = document.get("params")
    if not isinstance(values, dict):
        raise ValueError(f"{str(path)!r} has no 'params' object")
    names = [f.name for f in dataclasses.fields(TLFMParams)]
    missing = [n for n in names if n not in values]
    unknown = sorted(set(values) - set(names))
    if missing or unknown:
        raise ValueError(f"{str(path)!r}: params " + "; ".join(
            part for part in (f"misses {missing}" if missing else "",
                              f"has unknown names {unknown}" if unknown else "") if part))
    try:
        params = TLFMParams(**{n: tuple(values[n]) if isinstance(values[n], list)
                               else values[n] for n in names})
    except ValueError as error:
        raise ValueError(f"{str(path)!r}: {error}") from None
    provenance = document.get("provenance", {})
    return params, provenance if isinstance(provenance, dict) else {"provenance": provenance}


def check_real(name, value):
    """`value` as a finite float, or a ValueError naming `name` and the value.

    Numbers and numeric strings are accepted; booleans are not (``True`` is a flag, not
    the number 1).

    Examples
    --------
    >>> check_real("theta2", "0.5")
    0.5
    >>> check_real("theta2", float("nan"))
    Traceback (most recent call last):
    ...
    ValueError: theta2 must be finite, got nan
    >>> check_real("T", True)
    Traceback (most recent call last):
    ...
    ValueError: T must be a real number, got True
    """
    if isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{name} must be a real number, got {value!r}")
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a real number, got {value!r}") from None
    if not math.isfinite(number):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return number


def check_positive(name, value, unit=None):
    """`value` as a positive finite float (`check_real`), or a ValueError naming `name`,
    its `unit` and the value.

    Examples
    --------
    >>> check_positive("sample_time", 0.002, "s")
    0.002
    >>> check_positive("sample_time", -1, "s")
    Traceback (most recent call last):
    ...
    ValueError: sample_time must be positive (s), got -1
    """
    number = check_real(name, value)
    if not number > 0:
        raise ValueError(f"{name} must be positive{f' ({unit})' if unit else ''}, got "
                         f"{value!r}")
    return number


def check_count(name, value):
    """`value` as a positive whole number (a bool is not one), or a ValueError naming
    `name` and the value.

    Examples
    --------
    >>> check_count("starts", 4)
    4
    >>> check_count("starts", 0)
    Traceback (most recent call last):
    ...
    ValueError: starts must be a positive whole number, got 0
    """
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ValueError(f"{name} must be a positive whole number, got {value!r}")
    return int(value)


def check_instance(name, value, kind):
    """`value` when it is a `kind`, or a ValueError naming `name` and what it got.

    Examples
    --------
    >>> check_instance("params", None, TLFMParams)
    Traceback (most recent call last):
    ...
    ValueError: params must be a TLFMParams, got NoneType
    """
    if not isinstance(value, kind):
        raise ValueError(f"{name} must be a {kind.__name__}, got {type(value).__name__}")
    return value


def check_bool(name, value):
    """`value` if it is a boolean, or a ValueError naming `name` and the value.

    Strings such as ``"no"`` are truthy in Python; a flag that silently turns a feature
    on is worse than an error.

    Examples
    --------
    >>> check_bool("saturate", False)
    False
    >>> check_bool("saturate", "no")
    Traceback (most recent call last):
    ...
    ValueError: saturate must be True or False, got 'no'
    """
    if not isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{name} must be True or False, got {value!r}")
    return bool(value)


def check_array(name, value, shape=None, *, allow_batch=False):
    """`value` as a finite float array of the given shape, or a ValueError naming `name`.

    Parameters
    ----------
    name : str
    value : array_like
    shape : tuple of int, optional
        Required shape; with `allow_batch`, ``(m,) + shape`` is accepted too.
    allow_batch : bool

    Examples
    --------
    >>> check_array("theta0", [0.1, 0.0], (2,))
    array([0.1, 0. ])
    >>> check_array("theta0", [0, 0, 0], (2,))
    Traceback (most recent call last):
    ...
    ValueError: theta0 must have shape (2,), got shape (3,)
    >>> check_array("q", "abc", (6,))
    Traceback (most recent call last):
    ...
    ValueError: q must be an array of real numbers, got 'abc'
    """
    if isinstance(value, (bool, np.bool_, str, bytes)):
        raise ValueError(f"{name} must be an array of real numbers, got {value!r}")
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be an array of real numbers, got {value!r}") from None
    if shape is not None:
        shape = tuple(shape)
        ok = array.shape == shape or (allow_batch and array.ndim == len(shape) + 1
                                      and array.shape[1:] == shape)
        if not ok:
            want = f"{shape} or (m,) + {shape}" if allow_batch else f"{shape}"
            raise ValueError(f"{name} must have shape {want}, got shape {array.shape}")
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return array


def _as_pair(name, value):
    if isinstance(value, (str, bytes)):
        raise ValueError(f"{name} must be a 2-tuple (link 1, link 2), got {value!r}")
    try:
        items = tuple(value)
    except TypeError:
        raise ValueError(f"{name} must be a 2-tuple (link 1, link 2), got {value!r}") from None
    if len(items) != 2:
        raise ValueError(f"{name} must be a 2-tuple (link 1, link 2), got {value!r}")
    if any(isinstance(v, (bool, np.bool_)) for v in items):
        raise ValueError(f"{name} must hold real numbers, got {value!r}")
    try:
        pair = tuple(float(v) for v in items)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must hold real numbers, got {value!r}") from None
    if not all(math.isfinite(v) for v in pair):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return pair


DE_LUCA_SICILIANO_EXAMPLE = TLFMParams(
    link_length=(0.5, 0.5), link_density=(0.2, 0.2), flexural_rigidity=(1.0, 1.0),
    hub_inertia=(0.1, 0.1), elbow_mass=1.0, payload_mass=0.1, payload_inertia=0.0005)
"""The published two-link example used to check the mode computation (De Luca &
Siciliano 1991; its table of modes is in docs/model.md, "Mode shapes"): rho = 0.2 kg/m, l = 0.5 m, EI = 1 N m^2,
m_h2 = 1 kg, M_p = 0.1 kg, J_h = 0.1 kg m^2, J_p = 0.0005 kg m^2."""


IDENTIFIED_PARAMS = TLFMParams().replace(
    flexural_rigidity=(1.1731006243409843, 0.28432849159889606),
    modal_damping=0.02043937591230589,
    joint_damping=(1.098228566941813, 0.18791413270172053),
    joint_coulomb=(0.39153652073419604, 0.35941177438831434),
    drive_efficiency=(0.39419357600617677, 0.7402413882902423),
    gauge_gain=(0.7711120192647444, 1.2372075723370357))
"""The Quanser 2DSFL as identified on its shipped run (`tlfmctl.rig.identified_params`,
docs/rig.md): the datasheet arm with the links at 0.436 and 0.616 of beam-theory EI, modal
damping 0.020, joint friction (viscous 1.10 and 0.19 N m s/rad, Coulomb 0.39 and
0.36 N m), the drives at 0.526 and 0.987 of the datasheet's 0.75 Kt Kg, and the gauges
reading 0.771 and 1.237 times Quanser's calibration (joint 2's damping, friction and
drive trade off along a valley of the cost: docs/rig.md). Refitted on 2026-12-21 after the stiff
stepper's fix (`tlfmctl.stepping.ROSENBROCK_STEP`); the arm fitted before it, through a
replay that was a chaotic map of the parameters, had EI 0.449 / 0.651, damping 0.044,
viscous 0.81 / 0.21, Coulomb 0.36 / 0.23, drives 0.435 / 0.751, gauges 0.782 / 1.292.
Provenance: `IDENTIFIED_PARAMS_COMMAND`."""

IDENTIFIED_PARAMS_COMMAND = ("tlfmctl.rig.fit(tlfmctl.rig.load_run('quanser_2dsfl_fsf'), jobs=2) "
                             "(what `tlfmctl rig --fit` runs): 24 evaluations from "
                             "rig.HAND_CALIBRATION, 278 s on 2 cores, "
                             "'`xtol` termination condition is satisfied.'")
"""How `IDENTIFIED_PARAMS` was made; the values are that fit's, to full precision."""


GAUGE_NOISE_RMS = (1.31e-4, 1.50e-4)
"""RMS of the white noise on each gauge's deflection angle (rad), as measured in the
shipped run's quiet stretches (`tlfmctl.rig.gauge_noise_rms`, which tests/test_rig.py
holds these to): the raw gauge angle rebuilt by inverting Quanser's 2 Hz filter, then
the second-difference estimate std(diff(x, 2)) / sqrt(6), median over the stretches. Its
spectrum is a floor plus a 120 Hz line (mains, second harmonic): docs/rig.md."""

GAUGE_BIAS = (5e-3, -5e-3)
"""An offset on each gauge's deflection angle (rad) for the sensor scenarios: not a
measurement (Quanser removes the gauges' bias before it logs them), a test of the
estimators' bias handling about the size of the run's largest deflections (0.3 deg)."""
