"""A designed digital controller out of Python: self-contained C99 for a lab's real-time
target (a Simulink S-function or MATLAB Function block under QUARC, a microcontroller).

`controller_c_code` writes the digital state-feedback law of a controller of
`CONTROLLERS` (its slow law, its fast gain, the rate filter, the computation delay, with
every model term it computes: M_s, h_s and delta-bar at the measured elbow angle) as a
header and a source: fixed-size arrays, no allocation, no library but ``math.h``, and
three functions, ``<name>_init``, ``<name>_reset`` and
``<name>_step(state, readings, reference, command)``. The numbers are those of
`tlfmctl.engine.DigitalLawBatch` (a batch of one), printed to 17 significant digits, so
the C law is the Python law to round-off (tests/test_export.py compiles it with the
system's C compiler and steps it against `digital_controller` on a 10 s run).

`quanser_c_code` writes Quanser's lab loop (`tlfmctl.rig.quanser_lqr`: the rate and
gauge filters, the bias removal, the saturated LQR currents) the same way, so a design
compared against it on the model can be compared on the rig with the same code path.

Not yet: output feedback (the Kalman filter on the rig's sensors).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .closedloop import design_gains
from .controllers import signal_labels
from .engine import DigitalLawBatch
from .model import TLFM
from .params import check_positive
from .registry import controller_spec
from .rig import (QUANSER_BIAS_WINDOW, QUANSER_GAINS, QUANSER_GAUGE_FILTER,
                  QUANSER_RATE_FILTER, QUANSER_SAMPLE_TIME)

__all__ = ["controller_c_code", "write_controller_c", "quanser_c_code", "write_quanser_c"]


def _array(name, values):
    """A C array definition of `values` (flattened, row-major), exact to the last bit."""
    flat = np.asarray(values, dtype=float).ravel()
    if not np.all(np.isfinite(flat)):
        raise ValueError(f"the controller's {name} is not finite ({flat}): nothing to export")
    dims = "".join(f"[{d}]" for d in np.shape(values))
    body = ", ".join(repr(float(v)) for v in flat)
    return f"static const double {name}{dims} = {{{body}}};"


def _rows(name, values):
    """A 2-D C array with one row per line."""
    values = np.asarray(values, dtype=float)
    if not np.all(np.isfinite(values)):
        raise ValueError(f"the controller's {name} is not finite: nothing to export")
    rows = ",\n    ".join("{" + ", ".join(repr(float(v)) for v in row) + "}" for row in values)
    return f"static const double {name}[{values.shape[0]}][{values.shape[1]}] = {{\n    {rows}}};"


def controller_c_code(arm, controller="composite", sample_time=0.002, gains=None, *,
                      delay=False, rate_filter=None, phi=1.0, name=None):
    """The digital state-feedback controller as C99 source: (header, source).

    Parameters
    ----------
    arm : TLFM
        The controller's design model.
    controller : str
        A name of `CONTROLLERS`.
    sample_time : float
        T (s): the C step is one sample.
    gains : Gains, optional
        Default the digital design, `tlfmctl.closedloop.design_gains(arm, controller,
        sample_time=T)`.
    delay, rate_filter, phi
        As in `tlfmctl.closedloop.digital_controller`.
    name : str, optional
        The C prefix, an identifier; default ``tlfm_<controller>``.

    Returns
    -------
    (str, str)
        The header (``<name>.h``) and the source (``<name>.c``). The step reads
        ``readings`` = theta[2], dtheta[2], eta[m], deta[m] (rad, rad/s, the modal
        coordinates in the design model's modes) and ``reference`` = theta_d[2],
        dtheta_d[2], ddtheta_d[2], and writes ``command`` = tau[2], tau_s[2], tau_f[2],
        s[2] (the outputs of `digital_controller`, in its order).

    Examples
    --------
    >>> from tlfmctl import TLFM
    >>> arm = TLFM()
    >>> header, source = controller_c_code(arm, "rigid_only", gains=design_gains(
    ...     arm, "rigid_only", sample_time=0.002))
    >>> "void tlfm_rigid_only_step(" in header, "#include <math.h>" in source
    (True, True)
    """
    spec = controller_spec(controller)
    if not isinstance(arm, TLFM):
        raise ValueError(f"arm must be a TLFM, got {type(arm).__name__}")
    ts = check_positive("sample_time", sample_time, "s")
    name = f"tlfm_{spec.name}" if name is None else name
    if not isinstance(name, str) or not name.isidentifier() or not name.isascii():
        raise ValueError(f"name must be a C identifier, got {name!r}")
    if gains is None:
        gains = design_gains(arm, spec.name, sample_time=ts)
    law = DigitalLawBatch(arm, gains, spec.name, ts, phi=phi, delay=delay,
                          rate_filter=rate_filter)
    n, m = law.n_dof, law.n_flex
    nx = law.n_states
    upper = name.upper()
    readings = (signal_labels("theta", 2) + signal_labels("dtheta", 2)
                + signal_labels("eta", m) + signal_labels("deta", m))
    header = f"""/* {name}.h: the digital {spec.name!r} controller of tlfmctl, sample time {ts!r} s.
 * Generated by tlfmctl.export.controller_c_code; C99, no allocation, no globals written.
 *
 * readings[{len(readings)}]: {", ".join(readings)}
 * reference[6]: theta_d[0..1] (rad), dtheta_d[0..1] (rad/s), ddtheta_d[0..1] (rad/s^2)
 * command[8]: tau[0..1] (N m, to the joints), tau_s[0..1], tau_f[0..1], s[0..1]
 * Call {name}_step once per sample, {name}_init (or _reset) before the first.
 */
#ifndef {upper}_H
#define {upper}_H

#define {upper}_SAMPLE_TIME {ts!r}
#define {upper}_N_READINGS {len(readings)}
#define {upper}_N_STATES {nx}

typedef struct {{
    double x[{max(nx, 1)}];  /* {"filtered joint rates" if law.filtered else ""}{
        ", " if law.filtered and law.delay else ""}{"last sample's command" if law.delay
                                                  else ""}{"unused" if not nx else ""} */
}} {name}_state;

void {name}_init({name}_state *state);
void {name}_reset({name}_state *state);
void {name}_step({name}_state *state, const double readings[{len(readings)}],
                 const double reference[6], double command[8]);

#endif
"""
    a = law._a
    consts = [
        _rows("N0", law._n0[0]), _rows("P", law._p[0]), _rows("TB", law._t[0]),
        _rows("LAM", law._lam[0]), _rows("G1", law._g1[0]), _rows("G2", law._g2[0]),
        _rows("K1", law._k1[0]), _rows("KM", law._kmeas[0]),
        _array("D1", law._d1[0]), _array("KS", law._ks[0]), _array("RHO", law._rho[0]),
        f"static const double RATE = {float(law._rate[0, 0])!r}, EPS = "
        f"{float(law._eps[0, 0])!r}, BOUNDARY = {float(law._boundary[0, 0])!r}, "
        f"PHI = {float(law._phi)!r}, A = {float(a)!r};"]
    fast = f"""    for (i = 0; i < 2; ++i) {{   /* tau_f = k1 delta-bar - k x_f measured */
        double kd = 0.0, kx = 0.0;
        for (j = 0; j < {m}; ++j) kd += K1[i][j] * dbar[j];
        for (j = 0; j < {2 * m}; ++j) kx += KM[i][j] * xfast[j];
        tau_f[i] = kd - kx;
    }}"""
    filtered = ("r[i] = A * state->x[i] + (1.0 - A) * readings[2 + i];" if law.filtered
                else "r[i] = readings[2 + i];")
    save = ["    /* the next sample's states */"]
    if law.filtered:
        save.append("    for (i = 0; i < 2; ++i) state->x[i] = r[i];")
    if law.delay:
        off = 2 if law.filtered else 0
        save.append(f"    for (i = 0; i < 8; ++i) {{ command[i] = state->x[{off} + i]; "
                    f"state->x[{off} + i] = out[i]; }}")
    else:
        save.append("    for (i = 0; i < 8; ++i) command[i] = out[i];")
    source = f"""/* {name}.c: generated by tlfmctl.export.controller_c_code (see {name}.h). */
#include <math.h>
#include "{name}.h"

{chr(10).join(consts)}

void {name}_reset({name}_state *state)
{{
    int i;
    for (i = 0; i < {max(nx, 1)}; ++i) state->x[i] = 0.0;
}}

void {name}_init({name}_state *state) {{ {name}_reset(state); }}

static double clip1(double v) {{ return v > 1.0 ? 1.0 : (v < -1.0 ? -1.0 : v); }}

void {name}_step({name}_state *state, const double readings[{len(readings)}],
                 const double reference[6], double command[8])
{{
    double r[2], e[2], de[2], s[2], cols[{n}][2], v[4], h[{n}], wanted[2], tau_s[2];
    double inner[2], rhs[2], det, dbar[{m}], tau_f[2], out[8], xfast[{2 * m}], c, sn;
    int i, j;
    for (i = 0; i < 2; ++i) {{
        {filtered}
        e[i] = readings[i] - reference[i];
        de[i] = r[i] - reference[2 + i];
    }}
    for (i = 0; i < 2; ++i) s[i] = de[i] + (LAM[i][0] * e[0] + LAM[i][1] * e[1]);
    c = cos(readings[1]);
    sn = sin(readings[1]);
    for (i = 0; i < {n}; ++i) for (j = 0; j < 2; ++j) cols[i][j] = N0[i][j] + c * P[i][j];
    v[0] = r[0] * r[0]; v[1] = r[0] * r[1]; v[2] = r[0] * r[1]; v[3] = r[1] * r[1];
    for (i = 0; i < {n}; ++i)
        h[i] = sn * (TB[i][0] * v[0] + TB[i][1] * v[1] + TB[i][2] * v[2] + TB[i][3] * v[3]);
    for (i = 0; i < 2; ++i) {{
        wanted[i] = reference[4 + i] - (G1[i][0] * de[0] + G1[i][1] * de[1])
                    - (G2[i][0] * e[0] + G2[i][1] * e[1]);
        wanted[i] = wanted[i] - (RATE * s[i] + EPS * clip1(s[i] / BOUNDARY));
    }}
    for (i = 0; i < 2; ++i) {{
        tau_s[i] = (cols[i][0] * wanted[0] + cols[i][1] * wanted[1]) + h[i] + D1[i] * r[i];
        tau_s[i] = tau_s[i] - RHO[i] * tanh(s[i] / PHI);
        rhs[i] = D1[i] * r[i] + h[i] - tau_s[i];
    }}
    det = cols[0][0] * cols[1][1] - cols[0][1] * cols[1][0];
    inner[0] = (cols[1][1] * rhs[0] - cols[0][1] * rhs[1]) / det;
    inner[1] = (cols[0][0] * rhs[1] - cols[1][0] * rhs[0]) / det;
    for (j = 0; j < {m}; ++j)
        dbar[j] = ((cols[2 + j][0] * inner[0] + cols[2 + j][1] * inner[1]) - h[2 + j]) / KS[j];
    for (j = 0; j < {2 * m}; ++j) xfast[j] = readings[4 + j];
{fast}
    for (i = 0; i < 2; ++i) {{
        out[i] = tau_s[i] + tau_f[i];
        out[2 + i] = tau_s[i];
        out[4 + i] = tau_f[i];
        out[6 + i] = s[i];
    }}
{chr(10).join(save)}
}}
"""
    return header, source


def quanser_c_code(params=None, *, sample_time=QUANSER_SAMPLE_TIME, feedback="full",
                   gains=QUANSER_GAINS, name="quanser_lqr"):
    """Quanser's lab loop (`tlfmctl.rig.quanser_lqr`, whose parameters these are) as C99
    source: (header, source), as `controller_c_code` writes a design.

    The step reads ``readings`` = theta[2] (encoder angles, rad), defl[2] (gauge angles,
    rad) and ``reference`` = theta_ref[2] (rad), and writes ``command`` =
    current_cmd[2] (A, within the current limits), dtheta_f[2], defl_f[2], ddefl_f[2]
    (what it feeds back), the outputs of `quanser_lqr` in its order; the state holds the
    filters, the bias sums and the sample count (the bias window counts samples from the
    first step after `_init` or `_reset`).

    Examples
    --------
    >>> header, source = quanser_c_code(feedback="partial")
    >>> "void quanser_lqr_step(" in header, "const double readings[4]" in header
    (True, True)
    """
    from .params import TLFMParams
    from .rig.quanser import check_feedback

    p = TLFMParams() if params is None else params
    if not isinstance(p, TLFMParams):
        raise ValueError(f"params must be a TLFMParams, got {type(params).__name__}")
    ts = check_positive("sample_time", sample_time, "s")
    feedback = check_feedback(feedback)
    if not isinstance(name, str) or not name.isidentifier() or not name.isascii():
        raise ValueError(f"name must be a C identifier, got {name!r}")
    k = np.asarray(gains, dtype=float)
    if k.shape != (2, 4):
        raise ValueError(f"gains must have shape (2, 4), got shape {k.shape}")
    if feedback == "partial":            # as quanser_lqr: the deflection states masked
        k = k * np.array([1.0, 0.0, 1.0, 0.0])
    wr, zr = 2 * np.pi * QUANSER_RATE_FILTER[0], QUANSER_RATE_FILTER[1]
    wg, zg = 2 * np.pi * QUANSER_GAUGE_FILTER[0], QUANSER_GAUGE_FILTER[1]
    counts = np.round(np.asarray(QUANSER_BIAS_WINDOW, dtype=float) / ts)
    upper = name.upper()
    header = f"""/* {name}.h: Quanser's 2DSFL lab loop ({feedback}-state LQR) as tlfmctl models
 * it, sample time {ts!r} s. Generated by tlfmctl.export.quanser_c_code; C99, no
 * allocation, no globals written.
 *
 * readings[4]: theta[0..1] (encoder angles, rad), defl[0..1] (gauge angles, rad)
 * reference[2]: theta_ref[0..1] (rad)
 * command[8]: current_cmd[0..1] (A), dtheta_f[0..1], defl_f[0..1], ddefl_f[0..1]
 * Call {name}_step once per sample, {name}_init (or _reset) before the first.
 */
#ifndef {upper}_H
#define {upper}_H

#define {upper}_SAMPLE_TIME {ts!r}

typedef struct {{
    double x[10];   /* theta_f[2], dtheta_f[2], defl_f[2], ddefl_f[2], bias_sum[2] */
    long k;         /* samples since reset (the bias window) */
}} {name}_state;

void {name}_init({name}_state *state);
void {name}_reset({name}_state *state);
void {name}_step({name}_state *state, const double readings[4],
                 const double reference[2], double command[8]);

#endif
"""
    consts = [_rows("K", k), _array("LIMIT", p.current_limit), _array("COUNT", counts),
              f"static const double TS = {ts!r}, WR2 = {float(wr**2)!r}, "
              f"CR = {float(2 * zr * wr)!r}, WG2 = {float(wg**2)!r}, "
              f"CG = {float(2 * zg * wg)!r};"]
    source = f"""/* {name}.c: generated by tlfmctl.export.quanser_c_code (see {name}.h). */
#include "{name}.h"

{chr(10).join(consts)}

void {name}_reset({name}_state *state)
{{
    int i;
    for (i = 0; i < 10; ++i) state->x[i] = 0.0;
    state->k = 0;
}}

void {name}_init({name}_state *state) {{ {name}_reset(state); }}

void {name}_step({name}_state *state, const double readings[4],
                 const double reference[2], double command[8])
{{
    double *x = state->x, next[10], err[4], current, removed;
    int i, j, inside;
    for (i = 0; i < 2; ++i) {{   /* I_i = sat(K_i (x_ref - x_i)), from the states */
        err[0] = reference[i] - readings[i];
        err[1] = -x[4 + i];
        err[2] = -x[2 + i];
        err[3] = -x[6 + i];
        current = 0.0;
        for (j = 0; j < 4; ++j) current += K[i][j] * err[j];
        command[i] = current > LIMIT[i] ? LIMIT[i] : (current < -LIMIT[i] ? -LIMIT[i]
                                                                          : current);
        command[2 + i] = x[2 + i];
        command[4 + i] = x[4 + i];
        command[6 + i] = x[6 + i];
    }}
    for (i = 0; i < 2; ++i) {{   /* the filters, forward Euler; the bias window */
        inside = state->k < (long)COUNT[i];
        removed = inside ? 0.0 : readings[2 + i] - x[8 + i] / COUNT[i];
        next[i] = x[i] + TS * x[2 + i];
        next[2 + i] = x[2 + i] + TS * (WR2 * (readings[i] - x[i]) - CR * x[2 + i]);
        next[4 + i] = x[4 + i] + TS * x[6 + i];
        next[6 + i] = x[6 + i] + TS * (WG2 * (removed - x[4 + i]) - CG * x[6 + i]);
        next[8 + i] = inside ? x[8 + i] + readings[2 + i] : x[8 + i];
    }}
    for (i = 0; i < 10; ++i) x[i] = next[i];
    state->k += 1;
}}
"""
    return header, source


def _write_pair(directory, name, texts, overwrite):
    folder = Path(directory)
    paths = folder / f"{name}.h", folder / f"{name}.c"
    for path in paths:
        if path.exists() and not overwrite:
            raise FileExistsError(f"{str(path)!r} exists: pass overwrite=True to replace it")
    folder.mkdir(parents=True, exist_ok=True)
    for path, text in zip(paths, texts):
        path.write_text(text, encoding="ascii")
    return paths


def write_quanser_c(directory, params=None, *, overwrite=False, **options):
    """Write `quanser_c_code`'s header and source into `directory` (created):
    ``<name>.h`` and ``<name>.c`` (default ``quanser_lqr``). An existing file is replaced
    only with `overwrite`.

    Returns
    -------
    (pathlib.Path, pathlib.Path)
        The header and the source.
    """
    texts = quanser_c_code(params, **options)
    return _write_pair(directory, options.get("name") or "quanser_lqr", texts, overwrite)


def write_controller_c(directory, arm, controller="composite", sample_time=0.002,
                       gains=None, *, overwrite=False, **options):
    """Write `controller_c_code`'s header and source into `directory` (created):
    ``<name>.h`` and ``<name>.c``. An existing file is replaced only with `overwrite`.

    Returns
    -------
    (pathlib.Path, pathlib.Path)
        The header and the source.
    """
    texts = controller_c_code(arm, controller, sample_time, gains, **options)
    name = options.get("name") or f"tlfm_{controller_spec(controller).name}"
    return _write_pair(directory, name, texts, overwrite)
