"""The report's sections on the digital loop and on the rig's sensors (`digital_section`,
`rig_sensors_section`), and the sensor study's figures (`sensor_figures`)."""

from __future__ import annotations

import math

from ..delays import MAX_DELAY_SAMPLES
from ..plots import estimate_plot, sensor_plot
from ..rig import ANCHOR_STEP, ANCHOR_STEP_MEASURED
from ..studies import STEADY_WINDOW
from .outputs import DELAY_SAMPLES, DIGITAL_FIGURES
from .text import cell_text, delay_text, pair_text


def digital_section(dg, image_prefix):
    """The report's section on the controllers at the rig's 500 Hz."""
    ts = dg["sample_time_s"]
    rows = {r["label"]: r for r in dg["runs"]}
    lines = [
        f"## Digital control at {1 / ts:g} Hz",
        "",
        f"Each controller run digitally at T = {1e3 * ts:g} ms in the paper's scenario "
        "(`simulate(sample_time=T, saturate=True)`: the controller at t = k T from the "
        "plant's signals, its torque held, the torques clipped at the rig's limits), with "
        "its digital design (`design_gains(sample_time=T)`: Gao's discrete reaching law on "
        "filtered joint rates, fast gains on the zero-order-hold fast subsystem), and the "
        "paper's continuous design sampled as it is. The digital composite's fast gain is "
        "the LMI-SFC's refined on the whole sampled loop (`closedloop.sampled_fast_gain`); "
        "the row \"LMI gain\" is the same design without that step. Largest abs(z): of the "
        "sampled loop linearised at the final configuration; disk margin: balanced disk "
        "margin of that loop broken at each joint's torque, the other closed "
        "(`analysis.loop_margins(closedloop.sampled_loop_at_plant_input(...))`, 0 when "
        "unstable); delay margin: the smallest input delay, the same on both torques, "
        "that destabilises that loop, a part of a sample included (its held torque "
        "delayed exactly between samples: `studies.digital_delay_margin`, up to "
        f"{DELAY_SAMPLES} samples), with in brackets the whole samples it tolerates; "
        "largest stable T: `studies.max_stable_sample_time` of that design.",
        "",
        "| design | largest abs(z) | disk margin | delay margin (ms) | largest stable T "
        "(ms) | q (1/s) | fast gain norm | error after 2 s (rad) | tip RMS (mm) | tip after "
        "2 s (mm) |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for label, r in rows.items():
        m = r["metrics"]
        stable = r["max_stable_sample_time_s"]
        stable = (f"none (unstable at {_duration(r['shortest_sample_time_s'])})"
                  if stable is None else f"{1e3 * stable:.3g}")
        rate = "-" if r["reaching"] is None else f"{r['reaching'][0]:.3g}"
        delay = delay_text(r.get("delay_margin_s"), r.get("delay_margin_samples"), ts,
                           DELAY_SAMPLES)
        lines.append(
            f"| {label} | {r['spectral_radius']:.4g} | {pair_text(r['disk_margin'])} | "
            f"{delay} | "
            f"{stable} | {rate} | "
            f"{r['fast_gain_norm']:.3g} | {cell_text(m, 'max_abs_error_after_2s_rad')} | "
            f"{cell_text(m, 'rms_tip_deflection_m', 1e3)} | "
            f"{cell_text(m, 'max_abs_tip_deflection_after_2s_m', 1e3)} |")
    lines += [""] + [f"![{stem}]({image_prefix}{stem}.png)" for stem in DIGITAL_FIGURES]
    lines += ["", f"![sampled poles]({image_prefix}fig16_sampled_poles.png)", ""]
    paper = rows.get("paper's design, sampled")
    comp, rigid = rows.get("digital composite"), rows.get("digital rigid_only")
    paper_fastest = dg["continuous_fastest_pole"]
    inertia = dg["instantaneous_joint_inertia_kgm2"][1]
    if paper:
        stable = paper["max_stable_sample_time_s"]
        lines.append(
            f"- **The paper's design cannot be sampled at {1 / ts:g} Hz:** its sampled loop's "
            f"largest abs(z) is {paper['spectral_radius']:.3g}; it is stable only up to "
            + (f"T = {1e6 * stable:.3g} us ({1e-3 / stable:.3g} kHz)" if stable else "no T tried")
            + f". The elbow drive's torque acts on an instantaneous inertia of {inertia:.2g} "
            "kg m^2 (its reaction goes into link 1's tip rotation), so eq. (34)'s rho / phi = "
            f"10 N m s/rad on the joint rates puts a pole of order {10 / inertia:.2g} 1/s on "
            "that joint (the continuous loop's fastest is at "
            f"{paper_fastest:.2g} 1/s; docs/model.md, "
            "\"Digital control\").")
    lmi = rows.get("digital composite, LMI gain")
    if comp and rigid and comp["metrics"] and rigid["metrics"]:
        err = max(comp["metrics"]["max_abs_error_after_2s_rad"])
        below = [c < r for c, r in zip(comp["metrics"]["rms_tip_deflection_m"],
                                       rigid["metrics"]["rms_tip_deflection_m"])]
        lines.append(
            f"- **The digital composite** tracks within {err:.2g} rad after 2 s "
            f"({'within' if err < 0.01 else 'not within'} the 0.01 rad asked). Its tip RMS, "
            f"{pair_text(comp['metrics']['rms_tip_deflection_m'], 1e3)} mm, is "
            + ("below digital rigid-only's on both links"
               if all(below) else "not below digital rigid-only's on "
               + " and ".join(f"link {i + 1}" for i, b in enumerate(below) if not b))
            + f" ({pair_text(rigid['metrics']['rms_tip_deflection_m'], 1e3)} mm), with the same "
            "slow law.")
        if lmi and lmi["metrics"]:
            lines.append(
                "- **Why the sampled-loop step:** the LMI gain alone, designed on the sampled "
                "fast subsystem (15), leaves "
                f"{pair_text(lmi['metrics']['rms_tip_deflection_m'], 1e3)} mm: it does not see "
                "the rate filter, the hold or the slow law's coupling through the elbow. The "
                "refinement buys its tip RMS with margin: disk margins "
                f"{pair_text(comp['disk_margin'])} against {pair_text(lmi['disk_margin'])} for the LMI "
                f"gain and {pair_text(rigid['disk_margin'])} for rigid-only"
                + (", and it is tuned to its T: its sampled loop is unstable at "
                   f"{_duration(comp['shortest_sample_time_s'])} (the LMI gain alone is "
                   "stable up to "
                   + (f"{1e3 * lmi['max_stable_sample_time_s']:.3g} ms)"
                      if lmi["max_stable_sample_time_s"] else "no T tried)")
                   if comp["max_stable_sample_time_s"] is None else "") + ".")
    diverged = [label for label, r in rows.items() if r["error"]]
    lines.append("- **Diverged:** " + (", ".join(diverged) if diverged else "none") + ".")
    lines.append("")
    return lines


SENSOR_FIGURES = {
    "fig17_rig_sensors_square_waves": ("square_waves", ("Quanser's LQR",
                                                        "composite, output feedback")),
    "fig18_rig_sensors_paper": ("paper", ("Quanser's LQR", "composite, output feedback")),
    "fig19_estimates": ("square_waves", ("composite, output feedback",))}
"""The section "With the rig's sensors": (scenario, runs) per figure stem; Figure 19 is
the composite's estimates against the truth."""


def sensor_figures(study):
    figures = {}
    for stem, (scenario, labels) in SENSOR_FIGURES.items():
        runs = {label: study.responses[(scenario, label)] for label in labels
                if (scenario, label) in study.responses}
        if not runs:
            continue
        if stem == "fig19_estimates":
            figures[stem] = estimate_plot(next(iter(runs.values())))
        else:
            figures[stem] = sensor_plot(runs)
        figures[stem].figure.suptitle(f"{scenario.replace('_', ' ')}: identified arm, "
                                      "rig's sensors, current limits")
        figures[stem].figure.tight_layout(rect=(0, 0, 1, 0.97))
    return figures


def _mm(pair):
    return "-" if pair is None else f"{1e3 * pair[0]:.3g} / {1e3 * pair[1]:.3g}"


def _rig_sensors_verdicts(by, within):
    """The bullets of "With the rig's sensors" on the square waves: the composite on
    estimates against Quanser's LQR, and what limits it."""
    lines = []
    comp = by.get(("square_waves", "composite, output feedback"))
    quan = by.get(("square_waves", "Quanser's LQR"))
    if comp and quan and not comp["error"] and not quan["error"]:
        tracks = max(comp["max_settling_s"]) <= within
        below = [c < q for c, q in zip(comp["tip_rms_m"], quan["tip_rms_m"])]
        lines += [
            f"- **Square waves, the composite on estimates**: longest settling "
            f"{comp['max_settling_s'][0]:.3g} / {comp['max_settling_s'][1]:.3g} s "
            + (f"(within {within:g} s: met)" if tracks else f"(target {within:g} s: missed)")
            + f"; tip RMS {_mm(comp['tip_rms_m'])} mm against Quanser's LQR "
            f"{_mm(quan['tip_rms_m'])} mm: "
            + ("below it on both links (met)." if all(below) else
               "not below it on " + " and ".join(f"link {i + 1}" for i, b in enumerate(below)
                                                  if not b) + " (missed)."),
            f"- **Where the tips' RMS comes from**: while a reference moves (and 0.5 s "
            f"after) the composite's tips are at {_mm(comp['tip_rms_moving_m'])} mm RMS "
            f"against Quanser's {_mm(quan['tip_rms_moving_m'])}, at rest "
            f"{_mm(comp['tip_rms_still_m'])} against {_mm(quan['tip_rms_still_m'])}. The "
            f"composite follows the rate-limited reference (largest joint error after 2 s "
            f"{comp['error_after_2s_rad'][0]:.3g} / {comp['error_after_2s_rad'][1]:.3g} rad), "
            f"Quanser's LQR lags it ({quan['error_after_2s_rad'][0]:.3g} / "
            f"{quan['error_after_2s_rad'][1]:.3g} rad) and so accelerates the links less: a "
            "link tracked closely through the reference's acceleration steps deflects with "
            "them.",
            f"- **At rest the composite's joint 2 chatters**: its rate RMS away from the "
            f"moves is {comp['rate_rms_still_rad_s'][1]:.2g} rad/s against Quanser's "
            f"{quan['rate_rms_still_rad_s'][1]:.2g} (a stick-slip cycle inside the 0.5 deg "
            "band, where the filter's disturbance estimate cancels a torque that meets the "
            "joint's Coulomb friction; docs/model.md, \"Output feedback\")"
            + _rest_rates(by) + ".",
            f"- **Quanser's LQR** settles joint 1 / 2 within {quan['max_settling_s'][0]:.3g} / "
            f"{quan['max_settling_s'][1]:.3g} s (an interval's whole length when a joint "
            "never settles: its Coulomb friction holds joint 2 off by more than the band, as "
            "on the real rig)."]
        plain = by.get(("square_waves", "composite, output feedback, no disturbance estimate"))
        full = by.get(("square_waves", "composite, full state"))
        exact = by.get(("square_waves", "composite, exact sensors"))
        smooth = by.get(("square_waves", "composite, plant without Coulomb friction"))
        qsmooth = by.get(("square_waves", "Quanser's LQR, plant without Coulomb friction"))
        three = by.get(("square_waves", "composite, 3-mode plant"))
        parts = []
        for label, r in (("without the filter's disturbance estimate", plain),
                         ("with full state (no estimator, so no disturbance estimate)", full),
                         ("with exact sensors", exact),
                         ("on the plant without Coulomb friction", smooth),
                         ("Quanser's LQR on that plant", qsmooth),
                         ("on a 3-mode plant", three)):
            if r is None:
                continue
            if r["error"]:
                parts.append(f"{label}: stopped ({r['error']})")
            else:
                parts.append(f"{label} tip RMS {_mm(r['tip_rms_m'])} mm, settling "
                             f"{r['max_settling_s'][0]:.3g} / {r['max_settling_s'][1]:.3g} s")
        if parts:
            lines.append("- **What limits it** (the composite's square-wave runs): "
                         + "; ".join(parts) + ".")
    return lines


def rig_sensors_section(rs, image_prefix):
    setup, rows = rs["setup"], rs["rows"]
    by = {(r["scenario"], r["label"]): r for r in rows}
    noise = setup["sensors"]["gauge_noise"]
    bias = setup["sensors"]["gauge_bias"]
    band, within = math.degrees(setup["settle_band_rad"]), setup["settle_within_s"]
    lines = [
        "## With the rig's sensors",
        "",
        "The laws at the rig's 500 Hz on what the rig measures: quantised encoders "
        f"(1.534e-5 and 3.068e-5 rad per count), gauges with white noise of "
        f"{noise[0]:.3g} / {noise[1]:.3g} rad RMS (measured in the shipped run's quiet "
        f"stretches, `rig.gauge_noise_rms`) and a bias of {bias[0]:.3g} / {bias[1]:.3g} rad, "
        "the drives' current limits on. The plant is the identified arm (with its Coulomb "
        "friction); the laws are designed on it without Coulomb friction "
        "(`rig.design_params`) and read the sensors through a Kalman filter designed on "
        "that model (`closedloop.digital_controller(feedback=\"output\")`, "
        "`estimation.design_estimator`); Quanser's LQR (`rig.quanser_lqr`) reads the same "
        "sensors. Square waves: the shipped run's logged references, "
        f"{setup['square_wave_duration_s']:g} s from rest; paper: its scenario, 10 s. "
        f"Settling: after every step of either reference, each joint within {band:g} deg "
        f"of its final reference (target: within {within:g} s). "
        f"`tlfmctl.rig.sensor_study()` reproduces it.",
        "",
        "| scenario | run | longest settling (s), joint 1 / 2 | tip RMS (mm), link 1 / 2 | "
        "max joint error after 2 s (rad) | samples at the current limit | "
        "tip estimate error RMS (mm) |",
        "|---|---|---|---|---|---|---|"]
    for r in rows:
        if r["error"]:
            lines.append(f"| {r['scenario']} | {r['label']} | stopped: {r['error']} | | | | |")
            continue
        settle = r.get("max_settling_s")
        lim = r.get("current_at_limit")
        err = r["error_after_2s_rad"]
        lines.append(
            f"| {r['scenario']} | {r['label']} | "
            + ("-" if settle is None else f"{settle[0]:.3g} / {settle[1]:.3g}")
            + f" | {_mm(r['tip_rms_m'])} | {err[0]:.3g} / {err[1]:.3g} | "
            + ("-" if lim is None else f"{100 * lim[0]:.2g} % / {100 * lim[1]:.2g} %")
            + f" | {_mm(r.get('tip_estimate_error_rms_m'))} |")
    lines += ["", "Square waves, where the tip vibration is and where the joints stop:", "",
              "| run | tip RMS while a reference moves and 0.5 s after (mm) | tip RMS the "
              "rest of the time (mm) | joint rate RMS the rest of the time (rad/s) | "
              "largest offset just before the next step (deg), joint 1 / 2 |",
              "|---|---|---|---|---|"]
    for r in rows:
        if r["scenario"] != "square_waves" or r["error"]:
            continue
        off = r["offset_before_next_step_rad"]
        rate = r["rate_rms_still_rad_s"]
        lines.append(f"| {r['label']} | {_mm(r['tip_rms_moving_m'])} | "
                     f"{_mm(r['tip_rms_still_m'])} | {rate[0]:.2g} / {rate[1]:.2g} | "
                     f"{math.degrees(off[0]):.3g} / {math.degrees(off[1]):.3g} |")
    lines.append("")
    lines += _rig_sensors_verdicts(by, within)
    paper = by.get(("paper", "composite, output feedback"))
    if paper and not paper["error"]:
        err = paper["error_after_2s_rad"]
        lines.append(
            f"- **Paper's scenario, the composite on estimates**: stable; joints within "
            f"{err[0]:.3g} / {err[1]:.3g} rad after 2 s ("
            + ("within 0.01 rad: met" if max(err) <= 0.01 else "target 0.01 rad: missed")
            + ").")
    lines += _delay_margin_lines(setup)
    lines += _anchor_step_lines(rows)
    lines += ["", f"![fig17_rig_sensors_square_waves]({image_prefix}"
              "fig17_rig_sensors_square_waves.png)", "",
              f"![fig18_rig_sensors_paper]({image_prefix}fig18_rig_sensors_paper.png)", "",
              f"![fig19_estimates]({image_prefix}fig19_estimates.png)", ""]
    return lines


def tracking_front_section(tf, image_prefix):
    """The report's section on the designs at equal tracking (`tlfmctl.rig.
    tracking_front`): its table, what each family's front gives at the other's
    tracking, and its figure."""
    from ..rig import TrackingFront

    front = TrackingFront(tf["rows"], tf["setup"])
    lines = [
        "## At equal tracking: the fronts",
        "",
        "The set-up of the section above (identified arm with its Coulomb friction, the "
        "rig's sensors, the drives' current limits, 500 Hz; the composite on its Kalman "
        "filter, Quanser's LQR on the same readings) on the shipped run's square waves, the "
        "reference shaped by a critically damped second-order prefilter of falling "
        "bandwidth (`rig.ShapedReference`; as logged first): each family trades tracking "
        "for vibration along its own front (`rig.tracking_front()` reproduces it). "
        "Tracking error and settling are against the square waves as logged.",
        "",
        "| family | prefilter (Hz) | tip RMS (mm), link 1 / 2 | tracking-error RMS (mrad), "
        "joint 1 / 2 | longest settling (s), joint 1 / 2 |",
        "|---|---|---|---|---|"]
    for r in front.rows:
        shaped = "as logged" if r["bandwidth_hz"] is None else f"{r['bandwidth_hz']:g}"
        if r["error"]:
            lines.append(f"| {r['family']} | {shaped} | stopped: {r['error']} | | |")
            continue
        err, settle = r["error_rms_rad"], r["max_settling_s"]
        lines.append(f"| {r['family']} | {shaped} | {_mm(r['tip_rms_m'])} | "
                     f"{1e3 * err[0]:.3g} / {1e3 * err[1]:.3g} | "
                     f"{settle[0]:.3g} / {settle[1]:.3g} |")
    lines.append("")
    families = list(dict.fromkeys(r["family"] for r in front.rows))
    quanser = "Quanser's LQR"
    for other in (f for f in families if f != quanser):
        own = [r for r in front.family(quanser) if r["bandwidth_hz"] is None and not r["error"]]
        if not own:
            continue
        parts = []
        for i in range(2):
            e, tip = own[0]["error_rms_rad"][i], own[0]["tip_rms_m"][i]
            at = front.tip_at_error(other, i, e)
            parts.append(
                f"link {i + 1} " + ("nothing: that tracking is out of its front"
                                    if at is None else
                                    f"{1e3 * at:.3g} mm against Quanser's {1e3 * tip:.3g} "
                                    f"({'less' if at < tip else 'more'})"))
        lines.append(
            f"- **At Quanser's tracking** (its reference as logged), the {other}'s front "
            "leaves: " + "; ".join(parts) + ".")
        mine = [r for r in front.family(other) if r["bandwidth_hz"] is None and not r["error"]]
        if mine:
            reach = [front.tip_at_error(quanser, i, mine[0]["error_rms_rad"][i])
                     for i in range(2)]
            lines.append(
                f"- **At the {other}'s tracking** (as logged: "
                f"{1e3 * mine[0]['error_rms_rad'][0]:.3g} / "
                f"{1e3 * mine[0]['error_rms_rad'][1]:.3g} mrad), Quanser's front "
                + ("does not reach: no prefilter makes it track that closely"
                   if None in reach else
                   f"leaves {_mm(reach)} mm against {_mm(mine[0]['tip_rms_m'])}") + ".")
    lines += ["", f"![fig20_tracking_front]({image_prefix}fig20_tracking_front.png)", ""]
    return lines


def _delay_margin_lines(setup):
    """The sensor section's line on each design's delay margin (none for a study made
    without them)."""
    margins = setup.get("delay_margin")
    if not margins:
        return []
    ts = setup["sample_time_s"]
    parts = [f"{label} {delay_text(m['seconds'], m['samples'], ts, MAX_DELAY_SAMPLES)}"
             for label, m in margins.items()]
    return [
        "- **Delay margins** (ms, whole samples in brackets; the smallest input delay on "
        "both torques that destabilises the loop linearised at rest at (pi/4, pi/6), a "
        "part of a sample included, by one function: `rig.quanser_delay_margin`, "
        "`studies.digital_delay_margin`): " + "; ".join(parts) + "."]


def _anchor_step_lines(rows):
    """The anchor step's table: the runs of the sensor study beside the responses
    measured on a real rig (`rig.ANCHOR_STEP_MEASURED`)."""
    runs = [r for r in rows if r["scenario"] == "anchor_step"]
    if not runs:
        return []
    step = ANCHOR_STEP
    lines = ["", f"The measured anchors' step (`rig.ANCHOR_STEP`): joint 1's reference "
             f"+{step['step_deg']:g} deg from rest, its drive limited to "
             f"{step['current_limit_A']:g} A, {step['after_s']:g} s after the step; rise "
             "10 to 90 % and overshoot by `control.step_info`, the largest tip deflection "
             "as the angle at the hub (what the gauges read), the steady error the mean "
             f"over the last {STEADY_WINDOW:g} s (`studies.step_metrics`). The measured rows "
             "are two controllers of the anchors' own project on a real rig, not the laws "
             "here: they give the size of what a rig does under this step, they are not a "
             "replay.", "",
             "| run | rise (s) | overshoot (%) | largest tip deflection (deg), link 1 / 2 | "
             "steady error (deg) |", "|---|---|---|---|---|"]
    for name, m in ANCHOR_STEP_MEASURED.items():
        lines.append(f"| measured on a real rig: {name} | {m['rise_time_s']:g} | "
                     f"{m['overshoot_pct']:g} | {m['max_tip_deflection_deg']:g} / - | "
                     f"{m['steady_error_deg']:g} |")
    for r in runs:
        if r["error"]:
            lines.append(f"| model: {r['label']} | stopped: {r['error']} | | | |")
            continue
        m = r["step"]
        tip = m["max_tip_deflection_deg"]
        lines.append(f"| model: {r['label']} | {m['rise_time_s']:.3g} | "
                     f"{m['overshoot_pct']:.3g} | {tip[0]:.3g} / {tip[1]:.3g} | "
                     f"{m['steady_error_deg']:.2g} |")
    return lines


def _duration(seconds):
    """A short time in us or ms, for the report."""
    return f"{1e6 * seconds:.2g} us" if seconds < 1e-4 else f"{1e3 * seconds:.3g} ms"


def _rest_rates(by):
    """What joint 2's rate RMS at rest is in the square-wave runs that change one thing:
    exact sensors, no disturbance estimate, no Coulomb friction in the plant."""
    parts = []
    for label, key in (("with exact sensors", "composite, exact sensors"),
                       ("without the disturbance estimate",
                        "composite, output feedback, no disturbance estimate"),
                       ("on a plant without Coulomb friction",
                        "composite, plant without Coulomb friction")):
        row = by.get(("square_waves", key))
        if row and not row.get("error") and row.get("rate_rms_still_rad_s"):
            parts.append(f"{row['rate_rms_still_rad_s'][1]:.2g} {label}")
    return ": " + ", ".join(parts) if parts else ""
