"""The report's sections, from the metrics a reproduction wrote (`report_markdown`)."""

from __future__ import annotations

import numpy as np

from ..plots import FIGURES
from ..studies import PAPER_TIP_CLAIMS
from .outputs import MISMATCH_FIGURE, MONTE_CARLO_FIGURE, PAPER_CLAIMS, SPILLOVER_FIGURE
from .rig_sections import digital_section, rig_sensors_section, tracking_front_section
from .text import cell_text, pair_text


def time_within(response, bounds):
    """For each link, the time after which abs(tip_i) stays within bounds[i] (s)."""
    out = []
    for i, bound in enumerate(bounds):
        tip = np.abs(np.asarray(response.outputs[f"tip[{i}]"]))
        outside = np.nonzero(tip > bound)[0]
        out.append(float(response.time[outside[-1]]) if outside.size else 0.0)
    return out


def _baselines_paragraph(metrics):
    """What the baseline runs show, stated from their numbers."""
    runs = metrics["runs"]
    lam = np.array(metrics["lambda"])[0, 0]
    rigid = runs.get("rigid_only")
    words = [
        "- **Baselines.** Fast gains designed on the fast subsystem alone do not all carry "
        f"over to the full arm: with epsilon = {metrics['epsilon']:.4f} the time scales are "
        f"only sqrt(epsilon) = {np.sqrt(metrics['epsilon']):.3f} apart (the slow loop's rate "
        f"lambda = {lam:.1f} rad/s against a first free mode of "
        f"{2 * np.pi * metrics['natural_frequencies_Hz']['free'][0]:.1f} rad/s)."]
    if rigid is not None:
        base = rigid["max_abs_tip_deflection_after_2s_m"]
        for name in ("pole_placement", "lqr"):
            if name not in runs:
                continue
            r = runs[name]
            tip = r["max_abs_tip_deflection_after_2s_m"]
            verdict = ("leaves more vibration after 2 s than no fast loop at all"
                       if max(t / b for t, b in zip(tip, base)) > 1 else
                       "reduces the vibration after 2 s less than the LMI design"
                       if max(tip) > max(runs["composite"]["max_abs_tip_deflection_after_2s_m"])
                       else "reduces the vibration after 2 s more than the LMI design")
            words.append(f"{name} (||k|| = {r['fast_gain_norm']:.3g}) {verdict} "
                         f"({pair_text(tip, 1e3)} mm; peak torque "
                         f"{max(abs(v) for v in r['torque_min_Nm'] + r['torque_max_Nm']):.3g}"
                         " N m).")
    if "computed_torque" in runs:
        ct = runs["computed_torque"]
        words.append(
            "computed_torque runs without a fast loop because the computed-torque slow law "
            "with the LMI fast gain is unstable on this arm (a test pins this down); it has "
            "no switching term, so the disturbance leaves a tracking error of "
            f"{pair_text(ct['max_abs_error_after_2s_rad'])} rad after 2 s (the SMC: "
            f"{pair_text(runs['composite']['max_abs_error_after_2s_rad'])} rad).")
    return " ".join(words)


def _fast_gain_paragraph(fd, pk):
    """The bullet on the composite's fast gain: the LMI's, its refinement on the whole
    loop, and what each does to the fast subsystem (15) alone."""
    cost = fd.get("loop_cost")
    text = ("- **The fast gain.** The paper's (38) is a feasibility problem and its printed "
            "k is wherever its solver stopped. Ours starts from the least gain bound the "
            "LMI certifies, proven by one Lyapunov matrix to give decay "
            f"{fd['decay_fast_time_scale']} on the fast subsystem at {_grid_words(fd)} "
            "(designed with the modal damping kept in (15): without it the third flexible "
            "mode, which the joint torques barely reach, forces a large gain)")
    if cost is None:
        text += f", ||k|| = {fd['gain_norm']:.3g}."
    else:
        real = fd["fast_subsystem_max_real"]
        text += (
            f", ||k|| = {fd['lmi_gain_norm']:.3g}. That bound is an infimum the LMI does not "
            "attain, so that gain is wherever the solver's path ends (docs/model.md, issue "
            "19). The gain run here is that one refined on the whole continuous loop "
            "linearised at rest over the same grid and its mirror "
            f"(`closedloop.continuous_fast_gain`): ||k|| = {fd['gain_norm']:.3g}, the same "
            "on every machine; its quadratic cost (tips, joint errors, torque) is "
            f"{cost['refined']:.4g} against {cost['lmi']:.4g} with the LMI gain and "
            f"{cost['rigid_only']:.4g} with no fast loop. On the fast subsystem (15) alone "
            f"the refined gain is {'stable' if real['refined'] < 0 else 'unstable'} "
            f"(largest real part over the grid {real['refined']:.3g} on the fast time "
            f"scale, the LMI gain's {real['lmi']:.3g}"
            + ("" if "open_loop" not in real else
               f", the fast subsystem's own {real['open_loop']:.3g} through its modal "
               "damping: " + ("the LMI gain is what moves it past the decay asked"
                              if -real["open_loop"] < fd["decay_fast_time_scale"] else
                              "it meets the decay asked by itself, so the minimum-gain "
                              "LMI has little to do"))
            + "): the whole loop, not the boundary-layer model, is what it is judged on, as "
            "for the digital design.")
    return (text + " The paper's printed k applied to our fast subsystem is "
            f"{'stable' if pk['stable'] else 'unstable'} (largest real part "
            f"{pk['max_real_pole']:.3g}); its state ordering and scaling are not stated.")


def _grid_words(fast_design):
    """'theta2 = 0, 10, ..., 90 deg (which covers +-90 deg, ...)' from the design's grid."""
    grid = fast_design.get("theta2_grid_deg")
    if not grid:
        return "the design grid"
    steps = f"{grid[0]:g}, {grid[1]:g}, ..., {grid[-1]:g}" if len(grid) > 2 else \
        ", ".join(f"{g:g}" for g in grid)
    return (f"theta2 = {steps} deg (which covers +-{grid[-1]:g} deg, since A_f depends on "
            "cos theta2)")


def _integration_paragraph(metrics):
    """How the run was integrated and how accurate it is, from the metrics."""
    fastest = metrics.get("composite_loop_fastest_pole_real_time")
    check = metrics.get("integration_check")
    words = ["- **Integration.** The paper's \"ode45 with fixed step 0.001\" cannot be "
             "reproduced as stated (ode45 is variable-step, and an explicit method at 1 ms "
             "is unstable on this stiff loop"]
    if fastest is not None:
        words.append(f", whose linearisation at the final configuration has its fastest "
                     f"pole at {fastest:.3g} 1/s")
    words.append("). We use Radau with rtol 2e-4 and the fused Jacobian")
    if check is not None:
        words.append(f"; against a reference run at rtol {check['reference_rtol']:g}, atol "
                     f"{check['reference_atol']:g} the joints differ by at most "
                     f"{check['max_abs_joint_difference_rad']:.2g} rad and the tips by "
                     f"{check['max_abs_tip_difference_m']:.2g} m")
    return "".join(words) + "."


def _tradeoff_section(trade, epsilon_value, image_prefix):
    """The report's section on the fast designs' trade-off, from its metrics entry."""
    rows = trade["designs"]
    claims, limits = np.array(trade["claims_m"]), np.array(trade["torque_limits_Nm"])
    lines = [
        "## Can the paper's claims be met? Tip vibration against torque",
        "",
        "The composite law's SMC kept, its fast gain replaced by each design of "
        "`studies.fast_design_family` (minimum-gain designs at several decay rates, "
        "input-bounded designs whose invariant ellipsoid keeps tau_f within the rig's "
        "limits from the start-up fast state +-x_f(0), H-infinity designs from torque "
        "disturbances to the tip deflections, and no fast loop), each run on the full arm "
        f"in the paper's scenario. Peak torque: the largest |tau_i| after the first output "
        f"sample. Paper: tips within {pair_text(claims, 1e3)} mm after {trade['after_s']:g} s; "
        f"rig: {pair_text(limits)} N m.",
        "",
        "| design | gain norm | tip after 2 s (mm) | peak torque (N m) | claims met | within "
        "limits |",
        "|---|---|---|---|---|---|",
    ]
    for row in rows:
        if row["error"]:
            lines.append(f"| {row['name']} | - | - | - | - | {row['error'][:90]} |")
            continue
        lines.append(f"| {row['name']} | {row['gain_norm']:.3g} | "
                     f"{pair_text(row['tip_after_m'], 1e3)} | {pair_text(row['peak_torque_Nm'])} | "
                     f"{'yes' if row['meets_claims'] else 'no'} | "
                     f"{'yes' if row['within_limits'] else 'no'} |")
    ran = [row for row in rows if not row["error"]]
    both = [row["name"] for row in ran if row["meets_claims"] and row["within_limits"]]
    closest = min(ran, key=lambda row: max(np.array(row["tip_after_m"]) / claims))
    best = next((row for row in ran if row["name"] == trade["best"]), None)
    lines += ["", f"![fast design trade-off]({image_prefix}fig9_fast_design_tradeoff.png)", ""]
    if both:
        verdict = (f"- **{', '.join(both)} meet{'s' if len(both) == 1 else ''} both claims "
                   "within the rig's limits.**")
    else:
        verdict = ("- **No design meets the paper's claims, within the rig's limits or not.** "
                   f"The smallest tip vibration after 2 s is {closest['name']}'s, "
                   f"{pair_text(closest['tip_after_m'], 1e3)} mm "
                   f"({pair_text(np.array(closest['tip_after_m']) / claims, 1, '{:.3g}')} times "
                   f"the claims), with a peak torque of {pair_text(closest['peak_torque_Nm'])} N m.")
    lines.append(verdict)
    if best is not None:
        lines.append(
            f"- **Best within the limits:** {best['name']} (||k|| = {best['gain_norm']:.3g}): "
            f"tips {pair_text(best['tip_after_m'], 1e3)} mm after 2 s, peak torque "
            f"{pair_text(best['peak_torque_Nm'])} N m.")
    else:
        lines.append("- **No design stays within the rig's torque limits.**")
    x0 = np.array(trade["initial_fast_state"])
    within = {i: all(row["peak_torque_Nm"][i] <= limits[i] for row in ran) for i in (0, 1)}
    nearest = [min(row["tip_after_m"][i] / claims[i] for row in ran) for i in (0, 1)]
    over = [row for row in ran if not row["within_limits"]]
    min_gain = [row for row in ran if row["name"].startswith("min-gain")]
    hinf = [row for row in ran if row["name"].startswith("H-infinity")]
    words = [
        "- **What stands in the way.** The vibration left at 2 s is the tail of the "
        "start-up transient, and a gain that damps it faster answers the start-up fast "
        f"state x_f(0) = -delta-bar(0) (largest entry {np.abs(x0).max():.3g}) with a "
        "torque of the same gain."]
    if over:
        words.append(f" Over a limit: {', '.join(row['name'] for row in over)}"
                     + (", among them the design that leaves least vibration."
                        if closest in over else "."))
    for i in (0, 1):
        if within[i]:
            words.append(f" Joint {i + 1} stays within its limit in every run.")
    words.append(f" The nearest any design comes to the claims is {nearest[0]:.3g} and "
                 f"{nearest[1]:.3g} times them (link 1, link 2).")
    if min_gain:
        j = min(range(len(min_gain)), key=lambda i: max(min_gain[i]["tip_after_m"]))
        words.append(f" Among the minimum-gain designs the least vibration is "
                     f"{min_gain[j]['name']}'s")
        if j + 1 < len(min_gain) and all(max(row["tip_after_m"]) > max(
                min_gain[j]["tip_after_m"]) for row in min_gain[j + 1:]):
            words.append(
                "; larger decay rates leave more, not less: the decay bounds the slowest "
                "pole of the fast subsystem alone, and on the full arm the larger gains "
                f"reach the slow loop (time scales sqrt(epsilon) = "
                f"{np.sqrt(epsilon_value):.2f} apart)")
        words.append(".")
    if hinf:
        words.append(
            " The H-infinity designs reach low torques with ||k|| of "
            + ", ".join(f"{row['gain_norm']:.2g}" for row in hinf)
            + ", large on the modes the torques barely reach: a sampled controller with real "
            "sensors would not support such gains.")
    lines.append("".join(words))
    lines.append("")
    return lines


def _mismatch_section(mm, image_prefix):
    """The report's section on controllers that do not know the plant."""
    runs = {(r["controller"], r["case"]): r for r in mm["runs"]}
    cases = list(mm["cases"])
    controllers = list(dict.fromkeys(r["controller"] for r in mm["runs"]))
    lines = [
        "## Model mismatch: the controller does not know the plant",
        "",
        "Each controller designed on its model and run on a plant, in the paper's scenario "
        "(`studies.model_mismatch`). *nominal*: the plant is the design model. *payload "
        "0.5 kg, unknown*: the plant carries 0.5 kg (the rig's is 0.157 kg); the "
        "controller's gains and model terms (M_s, h_s of eq. 34, delta-bar of eq. 12) are "
        "the nominal arm's. *known*: the controller is designed on the heavy arm. *3 "
        "modes per link*: the plant has a third mode on each link (146 and 154 Hz "
        "clamped), which the controller, designed on two, does not model; it is fed the "
        "plant's deflections projected on its own modes (`closedloop.closed_loop`).",
        "",
        "| controller | plant | tip after 2 s (mm) | error after 2 s (rad) | max torque after "
        "20 ms (N m) | fast gain norm |",
        "|---|---|---|---|---|---|",
    ]
    for c in controllers:
        for k in cases:
            r = runs[(c, k)]
            m = r["metrics"]
            lines.append(f"| {c} | {k} | {cell_text(m, 'max_abs_tip_deflection_after_2s_m', 1e3)} "
                         f"| {cell_text(m, 'max_abs_error_after_2s_rad')} | "
                         f"{cell_text(m, 'max_abs_torque_after_20ms_Nm')} | "
                         f"{r['fast_gain_norm']:.3g} |")
    lines += ["", f"![model mismatch]({image_prefix}{MISMATCH_FIGURE}.png)", ""]

    def worse(c, k, name="max_abs_tip_deflection_after_2s_m"):
        m = runs[(c, k)]["metrics"]
        return max(m[name]) if m else float("nan")

    words = []
    heavy, known, three = ("payload 0.5 kg, unknown", "payload 0.5 kg, known",
                           "3 modes per link")
    if "composite" in controllers and {"nominal", heavy, known, three} <= set(cases):
        nom, unk, kno = (worse("composite", k) for k in ("nominal", heavy, known))
        words.append(
            f"- **An unknown heavy payload** multiplies the composite run's worse tip "
            f"deflection after 2 s by {unk / nom:.3g} ({1e3 * nom:.3g} to {1e3 * unk:.3g} mm) "
            f"and its tracking error by "
            f"{worse('composite', heavy, 'max_abs_error_after_2s_rad') / worse('composite', 'nominal', 'max_abs_error_after_2s_rad'):.3g}.")
        k_nom = runs[("composite", "nominal")]["fast_gain_norm"]
        k_kno = runs[("composite", known)]["fast_gain_norm"]
        words.append(
            f"- **Knowing it does not help the composite design:** redesigned on the heavy "
            f"arm it leaves {1e3 * kno:.3g} mm ({'more' if kno > unk else 'less'} than the "
            f"{1e3 * unk:.3g} mm of the nominal design), with ||k|| = {k_kno:.3g} against "
            f"{k_nom:.3g}: the minimum-gain LMI of (38) buys the same decay rate on the "
            "heavier arm with a larger gain, and larger fast gains leave more vibration at "
            "2 s on the full arm, as the trade-off of the fast designs shows on the nominal "
            "arm.")
        d3 = worse("composite", three) / nom - 1
        words.append(
            f"- **A third mode per link** the controller does not model changes the "
            f"composite run's worse tip after 2 s by {100 * d3:+.2g} %: with the whole "
            "deflection field sensed the third modes are invisible to the fast law "
            "(orthogonal to its modes) and the torques barely reach them (`tlfmctl.lmi` "
            "reach ~1e-4 of the first modes'). Sensed at points, they are not invisible: see "
            "the spillover section.")
    ranking = sorted((c for c in controllers if runs[(c, heavy)]["metrics"]),
                     key=lambda c: worse(c, heavy)) if heavy in cases else []
    if ranking:
        words.append(f"- **On the heavy plant it does not know**, the least tip vibration "
                     f"after 2 s is {ranking[0]}'s ({1e3 * worse(ranking[0], heavy):.3g} mm), "
                     f"the most {ranking[-1]}'s ({1e3 * worse(ranking[-1], heavy):.3g} mm).")
    diverged = [f"{c} on {k}" for (c, k), r in runs.items() if r["error"]]
    words.append("- **Diverged:** " + (", ".join(diverged) if diverged else "none") + ".")
    return lines + words + [""]


def _spillover_section(sp, image_prefix):
    """The report's section on spillover into modes the design does not model."""
    cases = sp["cases"]
    designs = list(dict.fromkeys(c["design"] for c in cases))
    sensing = list(dict.fromkeys(c["sensing"] for c in cases))
    modes = sorted({c["plant_modes"] for c in cases})
    at = {(c["design"], c["sensing"], c["plant_modes"]): c for c in cases}

    def case_text(c):
        if c["max_real"] >= 0:
            return f"**unstable at rest** (max Re {c['max_real']:.3g} 1/s)"
        if c["error"]:
            t = c["error"].split(" at t = ")[-1].split(" s")[0] if " at t = " in c["error"] else "?"
            return f"**diverges** at t = {t} s (max Re at rest {c['max_real']:.3g})"
        return f"{pair_text(c['tip_after_2s_m'], 1e3)} mm"

    lines = [
        "## Spillover: designed on two modes per link, run on plants with more",
        "",
        "Fast gains designed on two modes per link (the SMC of the default design kept), "
        "on plants with the same parameters and 2, 3 or 4 modes per link "
        "(`studies.spillover_study`). The fast law is fed the deflections sensed three ways: "
        "the whole field projected on its modes (higher modes invisible: no observation "
        "spillover), or at two points per link, from which its two modal coordinates are "
        "solved (the higher modes leak in). Each case: the whole loop linearised at rest at "
        f"theta2 = {', '.join(f'{v:.0f}' for v in sp['theta2_deg'])} deg, and the paper's "
        "scenario simulated. A cell gives the tip deflections after 2 s, or what went wrong.",
        "",
        "| design | sensing | " + " | ".join(f"{m} modes per link" for m in modes) + " |",
        "|---|---|" + "---|" * len(modes),
    ]
    for d in designs:
        for s_ in sensing:
            lines.append(f"| {d} | {s_} | "
                         + " | ".join(case_text(at[(d, s_, m)]) for m in modes) + " |")
    maps = sp["modal_maps_3_modes"]
    leak = {label: np.array(t) for label, t in maps.items()}
    lines += ["", f"![spillover]({image_prefix}{SPILLOVER_FIGURE}.png)", ""]
    words = []
    for label, t in leak.items():
        # the column of link 1's third mode (plant coordinates: 3 per link)
        words.append(f"{label}: ({t[0, 2]:.3g}, {t[1, 2]:.3g})")
    lines.append("- **The leak.** How much of link 1's third mode the fast law reads as "
                 "its first and second modal coordinates (entries of "
                 "`controllers.modal_map` on a 3-mode plant): " + "; ".join(words) + ".")
    default = designs[0]
    bad = [(s_, m) for s_ in sensing for m in modes if not at[(default, s_, m)]["stable"]]
    if bad:
        worst = at[(default, bad[0][0], bad[0][1])]
        where = (f"are sensed at {', '.join(sorted({s_ for s_, _ in bad}))} on plants with "
                 f"{', '.join(str(m) for m in sorted({m for _, m in bad}))} modes per link")
        if worst["max_real"] >= 0:
            lines.append(
                f"- **{default} is destabilised by spillover** when the "
                f"deflections {where}: its loop linearised at rest is already unstable "
                f"(max Re {worst['max_real']:.3g} 1/s): the leaked higher modes close a "
                "loop from the joint torques back to tau_f that the design never saw.")
        else:
            lines.append(
                f"- **{default} is destabilised by spillover** when the "
                f"deflections {where}: linearised at rest the loop is stable (max Re "
                f"{worst['max_real']:.3g} 1/s), but its run diverges. At the scenario's "
                "first instant (theta1 = 0.05 rad, the reference moving) the loop's "
                f"Jacobian has a real eigenvalue at {worst['start_max_real']:.3g} 1/s. That "
                "loop differs from the one at rest in the SMC's operating point (s != 0, "
                "where the slope of rho tanh(s / phi), which dominates the fast real pole "
                "at rest, is smaller); the leaked third-mode rate closes a fast loop from "
                "the joint torques back to tau_f that it no longer dominates.")
        fixes = [s_ for s_ in sensing if all(at[(default, s_, m)]["stable"] for m in modes)]
        if fixes:
            lines.append(f"- **What fixes it: sensing.** With the deflections sensed "
                         f"{' or '.join(fixes)}, {default} is stable on every "
                         "plant and its tip vibration is that of the nominal run: the "
                         "third mode's leak is small there.")
        rolled = [d for d in designs if "roll-off" in d]
        for d in rolled:
            ok = [m for m in modes if all(at[(d, s_, m)]["stable"] for s_ in sensing)]
            cured = ", ".join(str(m) for m in ok if m > 2)
            left = ", ".join(str(m) for m in modes if m not in ok)
            verdict = (f"cures the spilled plants with {cured} modes per link"
                       + (f" but not {left}" if left else "") if cured else
                       f"cures none of the spilled plants ({left} modes per link)")
            lines.append(
                f"- **Rolling the fast loop off** ({d}) {verdict}. A first-order "
                "roll-off attenuates the leaked modes (146-420 Hz) by only about f / f_c, "
                "and a lower corner adds phase lag at them (docs/model.md, \"Spillover\").")
    else:
        lines.append(f"- **{default} is not destabilised** by spillover in any "
                     "case above.")
    aggressive = [d for d in designs[1:] if "roll-off" not in d and any(
        not at[(d, s_, m)]["stable"] for s_ in sensing for m in modes)]
    if aggressive:
        lines.append(
            f"- **Higher-gain designs are destabilised at rest:** {', '.join(aggressive)}, "
            "where the leak is largest, the classic spillover instability: the unmodelled "
            "mode's closed-loop pole crosses into the right half-plane (its frequency and "
            "damping are in metrics.json, `spillover.cases[].higher_modes`).")
    lines.append("")
    return lines


def _monte_carlo_section(mc, image_prefix):
    """The report's section on the nominal controller over random plants."""
    ranges = mc["ranges"]
    names = {"max_abs_tip_deflection_after_2s_m": ("tip after 2 s", 1e3, "mm"),
             "max_abs_error_after_2s_rad": ("joint error after 2 s", 1.0, "rad"),
             "settling_time_s": ("settling time", 1.0, "s"),
             "max_abs_torque_after_20ms_Nm": ("max torque after 20 ms", 1.0, "N m"),
             "rms_tip_deflection_m": ("tip RMS", 1e3, "mm")}
    lines = [
        "## Monte Carlo: the nominal controller on plants it does not know",
        "",
        f"`studies.monte_carlo({mc['draws']}, seed={mc['seed']})`: the composite "
        "controller designed once on the nominal arm (gains and model terms), run in the "
        "paper's scenario on random plants, each parameter uniform and independent: "
        + ", ".join(f"{k} {lo:g}-{hi:g}" for k, (lo, hi) in ranges.items())
        + f". Stable (run not diverged and the loop linearised at rest at the final "
        f"configuration stable): **{100 * mc['stable_fraction']:.0f} %** of "
        f"{mc['draws']} draws. {mc['wall_time_s']:.0f} s on {mc['workers']} worker(s), "
        f"{mc['wall_time_s'] * mc['workers'] / max(mc['draws'], 1):.2f} s of work per draw.",
        "",
        "| metric (stable draws) | joint/link | median | 5 % | 95 % | max |",
        "|---|---|---|---|---|---|",
    ]
    for name, i, med, p5, p95, top in mc["summary"]:
        if name not in names:
            continue
        label, scale, unit = names[name]
        lines.append(f"| {label} ({unit}) | {i + 1} | {med * scale:.3g} | {p5 * scale:.3g} | "
                     f"{p95 * scale:.3g} | {top * scale:.3g} |")
    w = mc["worst"]
    draw = ", ".join(f"{k} = {v:.3g}" if isinstance(v, float) else f"{k} = {v}"
                     for k, v in w["draw"].items())
    lines += ["", f"![Monte Carlo]({image_prefix}{MONTE_CARLO_FIGURE}.png)", "",
              f"- **Worst draw** (#{w['index']}): {draw}; "
              + (f"diverged: {w['diverged']}" if w["diverged"] else
                 f"tips after 2 s {pair_text(w['metrics']['max_abs_tip_deflection_after_2s_m'], 1e3)}"
                 f" mm, max Re at rest {w['max_real']:.3g} 1/s") + "."]
    claims = np.array(PAPER_TIP_CLAIMS)
    tips = [row for row in mc["summary"] if row[0] == "max_abs_tip_deflection_after_2s_m"]
    if tips:
        lines.append(
            "- **Against the paper's claims** (" + pair_text(claims, 1e3) + " mm): the median "
            "draw leaves " + pair_text([row[2] for row in tips], 1e3) + " mm.")
    corr = {k: v for k, v in mc["tip_rank_correlation"].items() if np.isfinite(v)}
    if corr:
        order = sorted(corr, key=lambda k: -abs(corr[k]))
        lines.append(
            "- **What the tip vibration follows** (Spearman rank correlation of the worse "
            "tip after 2 s with each drawn parameter, stable draws): "
            + ", ".join(f"{k} {corr[k]:+.2f}" for k in order) + ".")
    if mc["unstable"]:
        lines.append(f"- **Unstable draws:** {len(mc['unstable'])}; see metrics.json, "
                     "`monte_carlo.unstable`.")
    lines.append("")
    return lines


def _claims_lines(metrics):
    """The report's head: the paper's claims beside ours, and the baselines' table."""
    runs = metrics["runs"]
    comp = runs["composite"]
    claims = PAPER_CLAIMS
    lam = np.array(metrics["lambda"])
    lines = [
        "# Reproduction of the paper's simulation",
        "",
        f"Generated by `tlfmctl reproduce` (tlfmctl {metrics['tlfmctl_version']}). Default "
        "Quanser 2DSFL arm, two clamped-mass modes per link, theta1(0) = 0.05 rad, the "
        "reference of eqs. (42)-(43), the torque disturbance "
        "d_i = 0.1 sin(pi theta_i) sin(pi theta_i'), 10 s at 1 kHz output. All numbers below "
        "are read from `metrics.json` of the same run.",
        "",
        "## The paper's claims beside ours (composite LMI-SMC + LMI-SFC)",
        "",
        "| claim | paper | ours |",
        "|---|---|---|",
        f"| sliding-surface gain lambda (eq. 27) | {claims['lambda']} I | "
        f"{lam[0, 0]:.4f} I (LMI, objective min_trace) |",
        f"| joints tracked within | 2 s | settling (last abs(e) >= 0.01 rad): "
        f"{pair_text(comp['settling_time_s'])} s |",
        f"| max tracking error after 2 s | - | {pair_text(comp['max_abs_error_after_2s_rad'])} rad |",
        f"| tip deflection after 2 s, link 1 | within 0.05 mm | "
        f"{comp['max_abs_tip_deflection_after_2s_m'][0] * 1e3:.3g} mm |",
        f"| tip deflection after 2 s, link 2 | within 0.005 mm | "
        f"{comp['max_abs_tip_deflection_after_2s_m'][1] * 1e3:.3g} mm |",
        f"| torque range, link 1 | [-35, 10] N m | [{comp['torque_min_Nm'][0]:.3g}, "
        f"{comp['torque_max_Nm'][0]:.3g}] N m |",
        f"| torque range, link 2 | [-15, 1] N m | [{comp['torque_min_Nm'][1]:.3g}, "
        f"{comp['torque_max_Nm'][1]:.3g}] N m |",
        f"| largest torque after the first 20 ms | - | "
        f"{pair_text(comp['max_abs_torque_after_20ms_Nm'])} N m (rig: "
        f"{pair_text(comp['torque_limit_Nm'])} N m) |",
        "",
        "## The composite controller against the baselines",
        "",
        "Same arm, scenario and disturbance. rigid_only is the SMC alone (tau_f = 0); "
        "computed_torque is the computed-torque PD slow law (kp = lambda^2, kd = 2 lambda) "
        "alone; pole_placement and lqr keep the SMC and replace the LMI fast gain.",
        "",
        "| controller | settling (s) | tip after 2 s (mm) | tip RMS (mm) | torque range (N m) "
        "| RMS torque (N m) | max torque after 20 ms (N m) | time over rig limit (s) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, r in runs.items():
        ranges = "; ".join(f"[{lo:.3g}, {hi:.3g}]" for lo, hi in
                           zip(r["torque_min_Nm"], r["torque_max_Nm"]))
        lines.append(
            f"| {name} | {pair_text(r['settling_time_s'])} | "
            f"{pair_text(r['max_abs_tip_deflection_after_2s_m'], 1e3)} | "
            f"{pair_text(r['rms_tip_deflection_m'], 1e3)} | {ranges} | "
            f"{pair_text(r['rms_torque_Nm'])} | {pair_text(r['max_abs_torque_after_20ms_Nm'])} | "
            f"{pair_text(r['time_over_torque_limit_s'])} |")
    return lines


def _differences_lines(metrics):
    """The report's "Where and why we differ"."""
    runs = metrics["runs"]
    comp = runs["composite"]
    claims = PAPER_CLAIMS
    lines = []
    fd = metrics["fast_design"]
    pk = metrics["paper_k_on_our_fast_subsystem"]
    ratio = [c / r for c, r in zip(comp["max_abs_tip_deflection_after_2s_m"],
                                   runs.get("rigid_only", comp)
                                   ["max_abs_tip_deflection_after_2s_m"])]
    lines += [
        "",
        "Pairs are (joint or link 1, joint or link 2).",
        "",
        "## Where and why we differ",
        "",
        "- **Tracking** " + ("matches" if max(comp["settling_time_s"]) <= claims[
            "settling_time_s"] else "misses") + " the paper's claim of 2 s: the joints "
        f"settle within 0.01 rad in {pair_text(comp['settling_time_s'])} s.",
        f"- **Tip deflection** after 2 s is {pair_text(comp['max_abs_tip_deflection_after_2s_m'], 1e3)}"
        f" mm, {pair_text(ratio, 100, '{:.0f}')} % of the rigid-only run's: the fast law does "
        "suppress the vibration, but at 2 s it has not reached the paper's 0.05 and "
        "0.005 mm; the composite run stays within those bounds from "
        f"{pair_text(metrics['composite_within_paper_tip_claims_after_s'])} s on. Without the "
        "disturbance the largest deflection after 2 s is "
        + pair_text(metrics["composite_without_disturbance"]
                ["max_abs_tip_deflection_after_2s_m"], 1e3) +
        " mm: what is left at 2 s is the tail of the start-up transient, not the "
        "disturbance's doing. The fast design asks for a decay rate of "
        f"{fd['decay_fast_time_scale']} on the fast time scale "
        f"({fd['decay_fast_time_scale'] / np.sqrt(metrics['epsilon']):.2f} 1/s in real "
        "time); a larger one costs gain and a larger initial spike. The paper's model "
        "numbers are not all given (its Table 1 lists no "
        "flexural rigidity and mislabels inertias); ours come from Quanser's rig data, so "
        "its arm and ours need not ring alike.",
        "- **Torques.** The composite torque starts with a spike (the range above) that lasts "
        "a few milliseconds: at t = 0 the links are straight while the quasi-steady "
        "deflection of eq. (12) is not, so x_f = delta - delta-bar jumps and tau_f = -k x_f "
        "with it. After 20 ms the torques stay within "
        f"{pair_text(comp['max_abs_torque_after_20ms_Nm'])} N m. The paper's ranges "
        "[-35, 10] and [-15, 1] N m are of the size of our spike, which suggests that they "
        "include one too. Spikes of either size exceed what the rig's drives give "
        f"({pair_text(comp['torque_limit_Nm'])} N m); `simulate(saturate=True)` clips at those "
        "limits.",
        _fast_gain_paragraph(fd, pk),
        _baselines_paragraph(metrics),
        f"- **epsilon** = {metrics['epsilon']:.4g} assumes modes normalised to the link mass "
        "(1/epsilon is the smallest modal stiffness, w^2 m); the paper does not say.",
        _integration_paragraph(metrics),
        "",
    ]
    return lines


def report_markdown(metrics, image_prefix=""):
    """The reproduction report as Markdown, from the metrics of `reproduce`.

    Examples
    --------
    >>> import json, os
    >>> from tlfmctl.studies import run_metrics
    >>> from tlfmctl.closedloop import simulate
    >>> r = simulate(T=2.5)
    >>> metrics = {"tlfmctl_version": "0", "epsilon": 0.0163, "lambda": [[11.8, 0], [0, 11.8]],
    ...     "fast_design": {"decay_fast_time_scale": 0.2, "gain_norm": 6.1},
    ...     "paper_k_on_our_fast_subsystem": {"stable": False, "max_real_pole": 1.0},
    ...     "natural_frequencies_Hz": {"free": [5.54]},
    ...     "composite_without_disturbance": run_metrics(r),
    ...     "composite_within_paper_tip_claims_after_s": [2.2, 3.8],
    ...     "runs": {"composite": run_metrics(r)}}
    >>> print(report_markdown(metrics).splitlines()[0])
    # Reproduction of the paper's simulation
    """
    lines = _claims_lines(metrics) + _differences_lines(metrics)
    if "fast_design_tradeoff" in metrics:
        lines += _tradeoff_section(metrics["fast_design_tradeoff"], metrics["epsilon"],
                                   image_prefix)
    for key, section in (("model_mismatch", _mismatch_section),
                         ("spillover", _spillover_section),
                         ("monte_carlo", _monte_carlo_section), ("digital", digital_section),
                         ("rig_sensors", rig_sensors_section),
                         ("tracking_front", tracking_front_section)):
        if key in metrics:          # the sections a run of reproduce made, in this order
            lines += section(metrics[key], image_prefix)
    lines += [
        "## Figures",
        "",
        "Composite controller solid, rigid_only dashed.",
        "",
    ]
    for stem in FIGURES:
        lines.append(f"![{stem}]({image_prefix}{stem}.png)")
        lines.append("")
    return "\n".join(lines)
