"""A design for one's own arm (`tlfmctl design`): `design_report` and its page."""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np

from .. import __version__
from ..analysis import loop_margins
from ..closedloop import (SimulationDiverged, design_gains, linearize_sampled_loop,
                          sampled_loop_at_plant_input)
from ..closedloop.refinement import disk_multipliers
from ..export import controller_c_code
from ..laws import check_output_delay
from ..lmi import LMISolverError
from ..model import TLFM
from ..params import TLFMParams, check_bool, check_instance, check_positive, check_real
from ..registry import controller_spec
from ..studies import digital_delay_margin
from .outputs import DIGITAL_SAMPLE_TIME, Outputs
from .text import delay_text, pair_text


DESIGN_CONTROLLERS = ("composite", "rigid_only", "pole_placement", "lqr")
"""What `design_report` designs by default: the digital composite and its baselines."""


DESIGN_FIGURE = "fig_design_square_waves"
"""`design_report`'s figure: each design's predicted response to the rig's square waves."""


DESIGN_AT = (math.pi / 4, math.pi / 6)
"""Where `design_report` linearises the sampled loops (the paper's final configuration)."""


DESIGN_DELAY_SAMPLES = 25
"""The longest input delay (samples) `design_report`'s delay margins try (50 ms at 2 ms:
the LQG of the measured anchors, `rig.ANCHOR_STEP_MEASURED`, lost stability on the real
rig at about 50 ms of input delay; issue 22)."""


def _checked_design_options(sample_time, feedback, delay, controllers, integral=False,
                            disk_margin=None):
    """`design_report`'s options checked by name: (T, delay, controllers, integral,
    disk_margin)."""
    ts = check_positive("sample_time", sample_time, "s")
    integral = check_bool("integral", integral)
    if disk_margin is not None:
        disk_multipliers(disk_margin)            # its range checked before any design
        disk_margin = float(disk_margin)
    if feedback not in ("state", "output"):
        raise ValueError(f"feedback must be 'state' or 'output', got {feedback!r}")
    delay = check_bool("delay", delay)
    if feedback == "output":
        check_output_delay(delay)
    controllers = tuple(controllers)
    if not controllers:
        raise ValueError("controllers must name at least one controller")
    for c in controllers:
        controller_spec(c)
    return ts, delay, controllers, integral, disk_margin


def _design_options(controller, delay, integral, disk_margin):
    """`design_gains`' options for one controller of the report: integral action where
    it has the digital reaching law, the disk margin where its fast gain is refined on
    the sampled loop (the composite)."""
    spec = controller_spec(controller)
    options = {"delay": delay}
    if integral and spec.reaching_law:
        options["integral"] = True
    if disk_margin is not None and spec.sampled_design:
        options["disk_margin"] = disk_margin
    return options


def _write_prediction_figure(outputs, runs, ts, feedback, delay):
    """`DESIGN_FIGURE` of `runs` into `outputs` (Agg, closed after)."""
    import matplotlib

    matplotlib.use("Agg")
    outputs.write_figure(DESIGN_FIGURE, _prediction_figure(runs, ts, feedback, delay),
                         dpi=90)


def _run_quanser_lqr(params, ts, scene, runs, result, say):
    """Quanser's lab LQR on the rig's sensors in `scene`, into `runs` (or its divergence
    into ``result["runs"]``)."""
    from ..closedloop import simulate
    from ..rig import quanser_lqr
    from ..sensors import Sensors

    start = time.perf_counter()
    label = "Quanser's LQR (rig's sensors)"
    try:
        runs[label] = simulate(quanser_lqr(params, sample_time=ts), sensors=Sensors(),
                               **scene)
    except SimulationDiverged as error:
        result["runs"][label] = {"error": str(error)}
    say(f"ran {label} in {time.perf_counter() - start:5.1f} s")


def design_report(out, params=None, *, sample_time=DIGITAL_SAMPLE_TIME, feedback="state",
                  delay=False, controllers=DESIGN_CONTROLLERS, window=None, markdown=None,
                  force=False, progress=print, integral=False, disk_margin=None):
    """Digital designs for an arm of one's own, their gains as a file, their margins and
    their predicted response to the rig's square waves, with a report page
    (``tlfmctl design``).

    Each controller is designed on the arm's controller model (`tlfmctl.rig.
    design_params`: its Coulomb friction left out, its torque limits its drives'), at
    `sample_time`, and run on the arm itself (friction included) on the shipped run's
    logged square-wave references from rest, the drives' currents saturated; Quanser's
    lab LQR (`tlfmctl.rig.quanser_lqr`, on the rig's sensors) is run beside them on the
    same references. The margins are the sampled loop's broken at each joint's torque
    (`analysis.loop_margins`), linearised at `DESIGN_AT`.

    Parameters
    ----------
    out : str
        Output folder (created): ``gains.json`` (`tlfmctl.registry.Gains.to_dict` per
        controller), ``design.json``, ``design_report.md``, `DESIGN_FIGURE` ``.png``
        and each design as C99, ``tlfm_<controller>.h`` and ``.c``
        (`tlfmctl.export.controller_c_code`, with its Kalman filter under output
        feedback).
    params : TLFMParams, optional
        The arm (``--params FILE``); default the datasheet's.
    sample_time : float
        T (s).
    feedback : {"state", "output"}
        What the controllers read: the arm's state, or its encoders and gauges (through
        a Kalman filter, `tlfmctl.estimation`).
    delay : bool
        Design for one sample of computation delay (``design_gains(delay=True)``) and
        run with it (state feedback).
    controllers : sequence of str
    integral : bool
        Integral action in the digital reaching law of every controller that has one
        (``design_gains(integral=True)``: Coulomb friction no longer holds a joint off
        its reference with full state).
    disk_margin : float, optional
        The composite's fast gain refined for this balanced disk margin at each joint's
        torque (``design_gains(disk_margin=...)``; 0.6 gives at least 0.5 where measured,
        docs/model.md); a design then takes 30-90 s.
    window : float, optional
        Seconds of the square waves to run (default the whole logged run, 19.4 s).
    markdown : str, optional
        Also write the report here, image links relative to it.
    force : bool
        Overwrite files in `out` it did not write.
    progress : callable or None

    Returns
    -------
    dict
        What ``design.json`` holds.
    """
    from ..closedloop import simulate
    from ..rig import LoggedReference, design_params, load_run, sensor_run_metrics
    from ..sensors import Sensors

    say = progress or (lambda text: None)
    params = TLFMParams() if params is None else params
    check_instance("params", params, TLFMParams)
    ts, delay, controllers, integral, disk_margin = _checked_design_options(
        sample_time, feedback, delay, controllers, integral, disk_margin)
    run = load_run("quanser_2dsfl_fsf")
    length = LoggedReference(run).duration
    window = length if window is None else check_real("window", window)
    if not 0 < window <= length:
        raise ValueError(f"window must be in (0, {length:g}] s, the logged run's length, "
                         f"got {window!r}")
    sources = {c: [f"tlfm_{controller_spec(c).name}{ext}" for ext in (".h", ".c")]
               for c in controllers}
    outputs = Outputs(out, markdown, force, names=["design.json", "gains.json",
                                                    "design_report.md",
                                                    f"{DESIGN_FIGURE}.png"]
                      + [name for pair in sources.values() for name in pair],
                      command="tlfmctl design")
    T = math.floor(window / ts + 1e-9) * ts
    design, plant = TLFM(design_params(params)), TLFM(params)
    output = feedback == "output"
    scene = dict(arm=design, plant=plant, T=T, output_dt=ts,
                 trajectory=LoggedReference(run), disturbance=False, theta0=(0.0, 0.0),
                 saturate="current")
    result = {"sample_time_s": ts, "feedback": feedback, "designed_for_delay": delay,
              "integral": integral, "disk_margin": disk_margin, "window_s": T,
              "linearised_at_rad": list(DESIGN_AT),
              "arm": {f: getattr(params, f) for f in (
                  "payload_mass", "flexural_rigidity", "modal_damping", "joint_damping",
                  "joint_coulomb", "torque_limit")},
              "designs": {}, "runs": {}}
    gains_file, runs = {}, {}
    for c in controllers:
        start = time.perf_counter()
        try:
            g = design_gains(design, c, sample_time=ts,
                             **_design_options(c, delay, integral, disk_margin))
        except LMISolverError as error:
            result["designs"][c] = {"error": str(error)}
            say(f"{c}: no design at T = {ts:g} s: {error}")
            continue
        gains_file[c] = g.to_dict()
        result["designs"][c] = _design_row(design, g, c, ts, feedback, start)
        for name, text in zip(sources[c], controller_c_code(
                design, c, ts, g, delay=delay, feedback=feedback)):
            outputs.write_text(name, text)
        result["designs"][c]["c_code"] = sources[c]
        try:
            runs[c] = simulate(c, gains=g, sample_time=ts, delay=delay,
                               sensors=Sensors() if output else None, **scene)
        except SimulationDiverged as error:
            result["runs"][c] = {"error": str(error)}
        say(f"designed and ran {c} in {time.perf_counter() - start:5.1f} s")
    _run_quanser_lqr(params, ts, scene, runs, result, say)
    for name, r in runs.items():      # the sensor study's metrics of a square-wave run
        result["runs"][name] = sensor_run_metrics(r, plant, square=True)
    outputs.write_json("gains.json", {
        "tlfmctl_version": __version__, "sample_time_s": ts, "feedback": feedback,
        "designed_for_delay": delay, "integral": integral, "disk_margin": disk_margin,
        "design_model": "rig.design_params(params): Coulomb friction left out",
        "params": dataclasses.asdict(params), "gains": gains_file})
    _write_prediction_figure(outputs, runs, ts, feedback, delay)
    outputs.write_json("design.json", result)
    path = outputs.write_report("design_report.md", lambda prefix: design_markdown(
        result, image_prefix=prefix), markdown)
    outputs.close()
    say(f"wrote {path}")
    return result


def _design_row(design, g, controller, ts, feedback, start):
    """design.json's row of one design: its gains' sizes, the sampled loop's spectral
    radius (and one sample late, for state feedback) and its margins at the torques."""
    loop = dict(controller=controller, sample_time=ts, feedback=feedback)
    margins = loop_margins(sampled_loop_at_plant_input(design, g, DESIGN_AT, **loop))
    row = {"design_seconds": time.perf_counter() - start,
           "fast_gain_norm": 0.0 if g.k is None else float(np.linalg.norm(g.k, 2)),
           "reaching": None if g.reaching is None else list(g.reaching),
           "spectral_radius": float(np.abs(linearize_sampled_loop(
               design, g, DESIGN_AT, **loop).poles()).max()),
           "disk_margin": margins.disk_margin.tolist(),
           "gain_margin": margins.gain_margin.tolist(),
           "phase_margin_deg": margins.phase_margin.tolist()}
    if feedback != "output":
        row["spectral_radius_one_sample_late"] = float(np.abs(linearize_sampled_loop(
            design, g, DESIGN_AT, delay=True, **loop).poles()).max())
    late = digital_delay_margin(design, g, DESIGN_AT, max_delay=DESIGN_DELAY_SAMPLES * ts,
                                **loop)
    row["delay_margin_s"], row["delay_margin_samples"] = late.seconds, late.samples
    return row


def _prediction_figure(runs, ts, feedback, delay):
    """The predicted square-wave runs: joints against the reference, and the tips."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(11, 6), sharex=True)
    for name, r in runs.items():
        t = np.asarray(r.time)
        for i in range(2):
            axes[0, i].plot(t, np.degrees(np.asarray(r.outputs[f"theta[{i}]"])), lw=1,
                            label=name)
            axes[1, i].plot(t, 1e3 * np.asarray(r.outputs[f"tip[{i}]"]), lw=0.8, label=name)
    if runs:
        r = next(iter(runs.values()))
        for i in range(2):
            axes[0, i].plot(np.asarray(r.time),
                            np.degrees(np.asarray(r.outputs[f"theta_d[{i}]"])), "k--",
                            lw=0.8, label="reference")
    for i in range(2):
        axes[0, i].set_title(f"joint {i + 1} (deg)")
        axes[1, i].set_title(f"tip deflection, link {i + 1} (mm)")
        axes[1, i].set_xlabel("time (s)")
        for ax in axes[:, i]:
            ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=7)
    fig.suptitle(f"predicted on the arm, T = {1e3 * ts:g} ms, {feedback} feedback"
                 + (", one sample late" if delay else ""), fontsize=10)
    fig.tight_layout()
    return fig


def design_markdown(result, image_prefix=""):
    """The report page of `design_report`'s result."""
    ts = result["sample_time_s"]
    lines = [f"# Digital designs at T = {1e3 * ts:g} ms ({result['feedback']} feedback"
             + (", designed for one sample of delay" if result["designed_for_delay"]
                else "")
             + (", with integral action" if result.get("integral") else "")
             + (f", the composite designed for a disk margin of {result['disk_margin']:g}"
                if result.get("disk_margin") is not None else "") + ")", "",
             "Each controller designed on the arm's controller model (Coulomb friction left "
             "out: `rig.design_params`) and run on the arm itself, friction included, on "
             f"the first {result['window_s']:.3g} s of the shipped run's square waves, from "
             "rest, the drives' currents saturated. Gains: `gains.json` "
             "(`Gains.from_dict`). Margins: the sampled loop linearised at theta = "
             f"({result['linearised_at_rad'][0]:.3g}, {result['linearised_at_rad'][1]:.3g})"
             " rad, broken at each joint's torque, the other closed "
             "(`analysis.loop_margins`); disk: balanced disk margin, 0 when unstable; "
             "delay: the smallest input delay on both torques that destabilises it, a part "
             "of a sample included (`studies.digital_delay_margin`; whole samples in "
             "brackets). "
             "Each design as C99 for the rig's real-time target: `tlfm_<design>.h` and "
             "`.c` (`export.controller_c_code`; docs/rig.md says how to call it).", "",
             "| design | largest abs(z) | one sample late | delay margin (ms) | disk margin | "
             "gain margin | phase margin (deg) | q (1/s) | fast gain norm |",
             "|---|---|---|---|---|---|---|---|---|"]
    for name, d in result["designs"].items():
        if "error" in d:
            lines.append(f"| {name} | no design: {d['error']} | | | | | | | |")
            continue
        late = d.get("spectral_radius_one_sample_late")
        delay = delay_text(d.get("delay_margin_s"), d.get("delay_margin_samples"), ts,
                           DESIGN_DELAY_SAMPLES)
        q = "-" if d["reaching"] is None else f"{d['reaching'][0]:.3g}"
        lines.append(
            f"| {name} | {d['spectral_radius']:.4g} | "
            f"{'-' if late is None else f'{late:.4g}'} | {delay} | "
            f"{pair_text(d['disk_margin'])} | "
            f"{pair_text(d['gain_margin'])} | {pair_text(d['phase_margin_deg'], fmt='{:.1f}')} | "
            f"{q} | {d['fast_gain_norm']:.3g} |")
    lines += ["", "## Predicted on the square waves", "",
              "(`rig.sensor_run_metrics`, as in the reproduction's sensor study.)", "",
              "| run | longest settling, 0.5 deg (s) | tip RMS (mm) | largest error after "
              "2 s (rad) | at the current limit | joint rate RMS at rest (rad/s) |",
              "|---|---|---|---|---|---|"]
    for name, r in result["runs"].items():
        if "error" in r:
            lines.append(f"| {name} | diverged: {r['error']} | | | | |")
            continue
        limit = r.get("current_at_limit")
        lines.append(f"| {name} | {pair_text(r['max_settling_s'])} | "
                     f"{pair_text(r['tip_rms_m'], 1e3)} | {pair_text(r['error_after_2s_rad'])} | "
                     + ("-" if limit is None else
                        " / ".join(f"{100 * v:.2g} %" for v in limit))
                     + f" | {pair_text(r['rate_rms_still_rad_s'])} |")
    lines += ["", f"![square waves]({image_prefix}{DESIGN_FIGURE}.png)", ""]
    return "\n".join(lines)
