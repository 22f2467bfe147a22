"""The model against the real rig (`tlfmctl rig`): `rig_report` and its page."""

from __future__ import annotations

import time

import numpy as np

from ..closedloop import SimulationDiverged, design_gains, simulate
from ..lmi import LMISolverError
from ..model import TLFM
from ..params import TLFMParams, check_bool, check_count
from ..studies import run_metrics
from .outputs import DIGITAL_SAMPLE_TIME, Outputs, PARAMS_FILE
from .text import cell_text, pair_text


RIG_FIGURES = ("fig_rig_identified", "fig_rig_datasheet", "fig_rig_partial")
"""Stems of `rig_report`'s figures: the shipped run against the identified and the
hand-calibrated arms; against the datasheet arm; full- and partial-state feedback on the
identified arm."""


RIG_FLOORS = {"theta1_deg": 95.0, "theta2_deg": 95.0, "defl1_deg": 70.0, "defl2_deg": 60.0,
              "current1_cmd_A": 70.0, "current2_cmd_A": 70.0}
"""The NRMSE fits (%) the identified arm is asked to reach on the shipped run (issue 11)."""


def _checked_rig_options(refit, cross_validate, starts, designs, params):
    """`rig_report`'s switches checked by name: (refit, cross_validate, starts, designs)."""
    refit = check_bool("refit", refit)
    cross_validate = check_bool("cross_validate", cross_validate)
    starts = check_count("starts", starts)
    if starts > 1 and not refit:
        raise ValueError(f"starts={starts} is for a refit (refit=True, --fit)")
    designs = check_bool("designs", designs)
    if params is not None and not isinstance(params, TLFMParams):
        raise ValueError(f"params must be a TLFMParams, got {type(params).__name__}")
    return refit, cross_validate, starts, designs


def rig_report(out, *, markdown=None, force=False, refit=False, jobs=1, progress=print,
               params=None, run=None, feedback="full", designs=True, starts=1,
               cross_validate=False):
    """The model against a measured rig run (default the shipped one): fit tables,
    overlays, the sensitivity of the fit, and what the identified arm changes for the
    paper's and the digital designs.

    Parameters
    ----------
    out : str
        Output folder (created): ``rig.json``, ``rig_report.md`` and `RIG_FIGURES`.
    markdown : str, optional
        Also write the report here (docs/rig_report.md), image links relative to it.
    force : bool
        Overwrite files it did not write.
    refit : bool
        Run `tlfmctl.rig.fit` on the run first (about 9 min on 2 cores) and report it
        beside the stored `tlfmctl.rig.identified_params`.
    jobs : int
        Processes for the sensitivity's (and the fit's) Jacobian columns.
    progress : callable or None
    params : TLFMParams, optional
        An arm of one's own (``--params FILE``), replayed beside the others.
    run : RigRun or sequence of RigRun, optional
        Runs of one's own rig (`tlfmctl.rig.load_run`, ``--run FILE``, the option once
        per run) instead of the shipped `quanser_2dsfl_fsf`; their sample time must be
        the loop's, 2 ms. The fit floors (`RIG_FLOORS`) are asked of the shipped run
        only. With several runs the refit, the sensitivity and the cross-validation use
        them all (the cross-validation leaves one run out at a time), every arm is
        replayed on each (rig.json's "runs"), and the figures and the prediction of the
        other loop stand on the first.
    feedback : {"full", "partial"} or sequence of them
        The loop that produced the run, Quanser's full- or partial-state feedback
        (``--feedback``), one for all runs or one per run: the replays, the sensitivity
        and the fit use it, and the report predicts the other one on the first run.
    designs : bool
        Also run the paper's scenario with designs made on the identified arm (section
        "What the identified arm changes for the designs": seven designs and runs, three
        of them digital composite designs); ``--no-designs`` leaves it out.
    starts : int
        With `refit`, fit from this many starts (`tlfmctl.rig.fit_multistart`, seed 0):
        the best is the refit, and the report gives every start's cost and the spread of
        the optima near the best (``--starts``).
    cross_validate : bool
        Fit on the run's first half and score the fit on its second half, replayed from
        rest (`tlfmctl.rig.cross_validation`; ``--cross-validate``, about a minute).

    The arm the report stands on (the stored identified one, or the refit) is written to
    `PARAMS_FILE` in `out`, with the runs' checksums, the command and (refit) the fit's
    table (`tlfmctl.rig.fit_provenance`).

    Returns
    -------
    dict
        What ``rig.json`` holds.
    """
    import matplotlib

    matplotlib.use("Agg")

    from ..params import IDENTIFIED_PARAMS_COMMAND
    from ..rig import (FIT_COLUMNS, HAND_CALIBRATION, apply_parameters, identified_params,
                       replay, run_feedbacks)

    say = progress or (lambda text: None)
    refit, cross_validate, starts, designs = _checked_rig_options(
        refit, cross_validate, starts, designs, params)
    shipped = run is None
    runs = _report_runs(run)
    feedbacks = run_feedbacks(runs, feedback)
    run, feedback = runs[0], feedbacks[0]
    outputs = Outputs(out, markdown, force,
                       names=["rig.json", "rig_report.md", PARAMS_FILE]
                       + [f"{s}.png" for s in _figure_stems(runs)], command="tlfmctl rig")
    sheet, ident = TLFMParams(), identified_params()
    arms = {"datasheet": sheet, "hand calibration": apply_parameters(sheet, HAND_CALIBRATION),
            "identified": ident}
    other = "partial" if feedback == "full" else "full"
    result = {"run": run.name, "shipped": shipped, "feedback": feedback,
              "samples": int(len(run.t)), "floors": RIG_FLOORS if shipped else None,
              "identified_command": IDENTIFIED_PARAMS_COMMAND}
    if params is not None:
        arms["yours (--params)"] = params
    provenance = {"command": IDENTIFIED_PARAMS_COMMAND,
                  "runs": [{"name": r.name, "source": r.source, "samples": int(len(r.t)),
                            "sha256": r.checksum} for r in runs]}
    if refit:
        arms["refit"], result["refit"], provenance = _refit_section(
            runs, feedbacks, jobs, starts, shipped, say)
    if cross_validate:
        result["cross_validation"] = _cross_validation_section(runs, ident, feedbacks,
                                                               jobs, say)
    replays = [_replays(r, arms, f, say) for r, f in zip(runs, feedbacks)]
    sims, fits, times = replays[0]
    predicted = replay(run, ident, feedback=other)
    by_feedback = {feedback: sims["identified"], other: predicted}
    result["fits"] = fits
    result["replay_seconds"] = times
    result["runs"] = [{"name": r.name, "feedback": f, "samples": int(len(r.t)),
                       "fits": fitted} for r, f, (_, fitted, _) in zip(runs, feedbacks,
                                                                     replays)]
    result["partial"] = {c: {f"rms_{f}": float(np.sqrt(np.mean(by_feedback[f][c]**2)))
                             for f in ("full", "partial")} for c in FIT_COLUMNS}
    result["sensitivity"] = _sensitivity_section(runs, ident, feedbacks, jobs, say)
    result["identified"] = {f: getattr(ident, f) for f in (
        "flexural_rigidity", "modal_damping", "joint_damping", "joint_coulomb",
        "drive_efficiency", "gauge_gain")}
    result["consequences"] = _rig_consequences(sheet, ident, say) if designs else None
    _write_figures(outputs, runs, [own for own, _, _ in replays], by_feedback)
    outputs.write_json("rig.json", result)
    path = outputs.path(PARAMS_FILE)     # the arm the report stands on, as a file
    used = "refit" if refit else "identified"  # a fit of NaN (a still column) as None
    arms[used].to_file(path, provenance={**provenance, "fits": {
        c: v if np.isfinite(v) else None for c, v in fits[used].items()}}, overwrite=True)
    outputs.wrote(path)
    path = outputs.write_report("rig_report.md", lambda prefix: rig_markdown(
        result, image_prefix=prefix), markdown)
    outputs.close()
    say(f"wrote {path}")
    return result


def _figure_stems(runs):
    """`RIG_FIGURES`, then ``fig_rig_run2`` ... for the runs after the first."""
    return list(RIG_FIGURES) + [f"fig_rig_run{i + 1}" for i in range(1, len(runs))]


def _write_figures(outputs, runs, sims, by_feedback):
    """`RIG_FIGURES` on the first run (its replays on the identified and hand-calibrated
    arms, on the datasheet arm, and the identified arm under both loops), then one
    figure per further run (the identified arm, and the refit when there is one)."""
    from ..plots import rig_plot

    first = sims[0]
    plots = [rig_plot(runs[0], {"identified": first["identified"],
                                "hand calibration": first["hand calibration"]}),
             rig_plot(runs[0], {"datasheet": first["datasheet"]}),
             rig_plot(runs[0], {f"identified, {f} state": by_feedback[f]
                                for f in ("full", "partial")})]
    plots += [rig_plot(run, {label: own[label] for label in ("identified", "refit")
                             if label in own}) for run, own in zip(runs[1:], sims[1:])]
    for stem, cplt in zip(_figure_stems(runs), plots):
        outputs.write_figure(stem, cplt.figure, dpi=90)


def _report_runs(run):
    """`rig_report`'s runs as a list: the shipped one without `run`, else each checked."""
    from ..rig import load_run
    from ..rig.quanser import check_run

    if run is None:
        return [load_run("quanser_2dsfl_fsf")]
    runs = [run] if not isinstance(run, (list, tuple)) else list(run)
    if not runs:
        raise ValueError("run must be a RigRun or a non-empty list of them, got []")
    return [check_run(r) for r in runs]


def _refit_section(runs, feedbacks, jobs, starts, shipped, say):
    """`rig_report`'s refit on `runs` from `starts` starts: (the best arm, rig.json's
    "refit", the provenance of its file)."""
    from ..rig import DEFAULT_FIT, fit_multistart, fit_provenance

    start = time.perf_counter()
    found = fit_multistart(runs, starts=starts, seed=0, feedback=feedbacks, jobs=jobs)
    res = found.best
    command = (f"tlfmctl rig --fit --starts {starts} --jobs {jobs}"
               + ("" if shipped else "".join(f" --run ... --feedback {f}"
                                             for f in feedbacks)))
    section = {"values": res.values, "std": res.std, "nfev": res.nfev,
               "seconds": res.seconds, "message": res.message,
               "inseparable": res.inseparable,
               "starts": [{"start": f.start, "cost": f.cost, "nfev": f.nfev,
                           "values": f.values} for f in found.fits],
               "spread": {n: list(v) for n, v in found.spread().items()}}
    say(f"fitted {len(DEFAULT_FIT)} parameters on {len(runs)} run(s) from {starts} starts "
        f"in {time.perf_counter() - start:.0f} s")
    return res.params, section, fit_provenance(res, runs, command)


def _cross_validation_section(runs, ident, feedbacks, jobs, say):
    """rig.json's "cross_validation", a list of folds: with one run, the fit on its
    first half scored on its second half; with several, each run held out in turn and
    the fit made on the others; beside the identified arm (fitted on the whole shipped
    run) on the same held-out data."""
    from ..rig import cross_validation

    start = time.perf_counter()
    found = cross_validation(runs, reference=ident, feedback=feedbacks, jobs=jobs)
    say(f"cross-validated {len(found.folds)} fold(s) in {time.perf_counter() - start:.0f} s")
    return [{"trained_on": fold["trained_on"], "scored_on": fold["scored_on"],
             "train": fold["train"], "held_out": fold["held_out"],
             "reference_held_out": fold["reference_held_out"],
             "values": fold["fit"].values, "cost": fold["fit"].cost}
            for fold in found.folds]


def _replays(run, arms, feedback, say):
    """Each arm's replay of the run under `feedback`: (runs, fits, seconds) by label."""
    from ..rig import replay

    sims, fits, times = {}, {}, {}
    for label, params in arms.items():
        start = time.perf_counter()
        sims[label] = replay(run, params, feedback=feedback)
        times[label] = time.perf_counter() - start
        fits[label] = sims[label].nrmse(run)
        say(f"replayed the run on the {label} arm in {times[label]:.1f} s")
    return sims, fits, times


def _sensitivity_section(runs, ident, feedbacks, jobs, say):
    """`tlfmctl.rig.sensitivity` on `runs` at the identified arm, as rig.json holds it."""
    from ..rig import sensitivity

    start = time.perf_counter()
    sens = sensitivity(runs, ident, feedback=feedbacks, jobs=jobs)
    names = sens["names"]
    section = {"std": sens["std"], "inseparable": sens["inseparable"],
               "correlation": np.round(sens["correlation"], 4).tolist(),
               "names": names, "seconds": time.perf_counter() - start,
               "torque_vs_hub_inertia": [
                   float(sens["correlation"][names.index(f"torque_scale_{i}"),
                                             names.index(f"hub_inertia_scale_{i}")])
                   for i in (1, 2)]}
    say(f"computed the fit's sensitivity in {section['seconds']:.0f} s")
    return section


def _rig_consequences(sheet, ident, say):
    """The paper's scenario, continuous and at 500 Hz (saturated), on the identified arm:
    designs made on it, and the datasheet designs run on it."""
    rows = []
    ts = DIGITAL_SAMPLE_TIME
    plant = TLFM(ident)
    smooth = ident.replace(joint_coulomb=(0.0, 0.0))
    for label, design, controller, digital in (
            ("paper's composite, designed on the identified arm", ident, "composite", False),
            ("rigid_only, designed on the identified arm", ident, "rigid_only", False),
            ("digital composite, designed on the identified arm without Coulomb friction",
             smooth, "composite", True),
            ("digital rigid_only, designed on the identified arm without Coulomb friction",
             smooth, "rigid_only", True),
            ("digital composite, designed on the identified arm with its Coulomb friction",
             ident, "composite", True),
            ("digital composite, designed on the datasheet arm", sheet, "composite", True),
            ("digital rigid_only, designed on the datasheet arm", sheet, "rigid_only", True)):
        arm = TLFM(design)
        start = time.perf_counter()
        row = {"label": label, "controller": controller, "digital": digital}
        try:
            gains = design_gains(arm, controller, sample_time=ts if digital else None)
            row["fast_gain_norm"] = 0.0 if gains.k is None else float(
                np.linalg.norm(gains.k, 2))
            options = dict(sample_time=ts, saturate=True) if digital else {}
            response = simulate(controller, arm=arm, gains=gains, plant=plant, **options)
            row["metrics"], row["error"] = run_metrics(response, ident), None
        except (SimulationDiverged, LMISolverError) as error:
            row["metrics"], row["error"] = {}, str(error)
        row["seconds"] = time.perf_counter() - start
        rows.append(row)
        say(f"ran {label} in {row['seconds']:.1f} s")
    return rows


def rig_markdown(result, image_prefix=""):
    """The rig report (docs/rig_report.md) from `rig_report`'s result."""
    from ..rig import FIT_COLUMNS

    fits = result["fits"]
    feedback = result.get("feedback", "full")
    other = "partial" if feedback == "full" else "full"
    cv = " --cross-validate" if result.get("cross_validation") else ""
    source = ("Generated by `tlfmctl rig --out docs/rig --markdown docs/rig_report.md "
              f"--force{cv}` from the shipped run `quanser_2dsfl_fsf`"
              if result.get("shipped", True) else
              f"Generated by `tlfmctl rig --run ...{cv}` from the run `{result['run']}`"
              + (f" and {len(result['runs']) - 1} more (below)"
                 if len(result.get("runs", [])) > 1 else ""))
    lines = ["# The model against the real rig", "",
             f"{source} ({result['samples']} samples at 500 Hz, Quanser's {feedback}-state "
             "LQR; docs/rig.md explains the loop, the model terms and the fit).", "",
             "## Fit to the measured run (NRMSE, %)", "",
             "`replay(run, params)`: Quanser's loop on the model against the run's "
             "references, every column compared with the measurement (100 % a perfect "
             "fit, 0 % no better than the mean).", "",
             "| arm | " + " | ".join(FIT_COLUMNS) + " | replay (s) |",
             "|---|" + "---|" * (len(FIT_COLUMNS) + 1)]
    for label, row in fits.items():
        lines.append(f"| {label} | " + " | ".join(f"{row[c]:.1f}" for c in FIT_COLUMNS)
                     + f" | {result['replay_seconds'][label]:.1f} |")
    floors = result["floors"]
    if floors:
        lines.append("| floor asked | " + " | ".join(f"{floors[c]:g}" for c in FIT_COLUMNS)
                     + " | |")
        missed = [c for c in FIT_COLUMNS if fits["identified"][c] < floors[c]]
        lines += ["", ("The identified arm meets every floor." if not missed else
                       "The identified arm misses the floor on " + ", ".join(missed)
                       + " (docs/rig.md, \"What is still off\").")]
    else:
        lines += ["", "The floors the identified arm meets on the shipped run are not asked "
                  "of a run of one's own: the table says how far each arm carries over."]
    lines += ["", f"![identified]({image_prefix}fig_rig_identified.png)", "",
              f"![datasheet]({image_prefix}fig_rig_datasheet.png)"]
    lines += _other_runs_lines(result, image_prefix)
    lines += ["",
              "## The identified parameters", "",
              f"`tlfmctl.rig.identified_params()`, from `{result['identified_command']}`:", "",
              "| field | value |", "|---|---|"]
    for field, value in result["identified"].items():
        value = ", ".join(f"{v:.4g}" for v in value) if isinstance(value, (list, tuple)) \
            else f"{value:.4g}"
        lines.append(f"| {field} | {value} |")
    lines += _refit_lines(result) + _cross_validation_lines(result)
    sens = result["sensitivity"]
    lines += ["", "Sensitivity at the identified arm (`tlfmctl.rig.sensitivity`, every "
              "parameter of `FIT_PARAMETERS`, the hub inertias included): one-sigma "
              "spreads from the residual Jacobian (optimistic: the residuals are "
              "correlated in time), in the parameter's unit (a scale: relative).", "",
              "| parameter | one-sigma spread |", "|---|---|"]
    lines += [f"| {n} | {sens['std'][n]:.3g} |" for n in sens["names"]]
    pairs = sens["inseparable"]
    hub = sens["torque_vs_hub_inertia"]
    lines += ["", "**Cannot be separated by this run** (correlation beyond 0.95): "
              + ("; ".join(f"{a} and {b} ({c:+.3f})" for a, b, c in pairs) if pairs
                 else "none") + f". Torque scale against hub inertia: {hub[0]:+.3f} "
              f"(drive 1), {hub[1]:+.3f} (drive 2): with the links' and the elbow's masses "
              "known, a weaker drive and a heavier hub do not move this arm alike.", "",
              "## Full- and partial-state feedback", "",
              "Quanser's lab switch masks the deflection states (`feedback=\"partial\"`). "
              f"The {'shipped run' if result.get('shipped', True) else 'run'}"
              f"{' (the first)' if len(result.get('runs', [])) > 1 else ''} is "
              f"{feedback}-state only, so the identified arm predicts the "
              f"{other}-state behaviour without refitting, on the same references:", "",
              "| column | RMS, full state | RMS, partial state |", "|---|---|---|"]
    for c, v in result["partial"].items():
        lines.append(f"| {c} | {v['rms_full']:.4g} | {v['rms_partial']:.4g} |")
    lines += ["", f"![partial]({image_prefix}fig_rig_partial.png)", ""]
    if result["consequences"] is None:
        lines += ["The designs on the identified arm were left out (`--no-designs`).", ""]
        return "\n".join(lines)
    lines += _consequences_lines(result["consequences"], result["identified"]["modal_damping"])
    return "\n".join(lines)


def _consequences_lines(consequences, damping):
    """The report's section on what the identified arm changes for the designs (`damping`:
    that arm's modal damping)."""
    lines = []
    lines += ["## What the identified arm changes for the designs", "",
              "The paper's scenario on the identified arm as the plant (the controller "
              "does not model Coulomb friction), continuous and at 500 Hz with torques "
              "saturated (`simulate(sample_time=0.002, saturate=True)`):", "",
              "| design | fast gain norm | error after 2 s (rad) | tip RMS (mm) | tip after "
              "2 s (mm) | diverged |", "|---|---|---|---|---|---|"]
    for row in consequences:
        m = row["metrics"]
        norm = row.get("fast_gain_norm")
        lines.append(f"| {row['label']} | {'-' if norm is None else f'{norm:.3g}'} | "
                     f"{cell_text(m, 'max_abs_error_after_2s_rad')} | "
                     f"{cell_text(m, 'rms_tip_deflection_m', 1e3)} | "
                     f"{cell_text(m, 'max_abs_tip_deflection_after_2s_m', 1e3)} | "
                     f"{'yes: ' + row['error'][:80] if row['error'] else 'no'} |")
    rows = {r["label"]: r for r in consequences}
    paper = rows.get("paper's composite, designed on the identified arm")
    coulomb = rows.get("digital composite, designed on the identified arm with its Coulomb "
                       "friction")
    lines.append("")
    if paper and paper.get("fast_gain_norm") is not None and paper["fast_gain_norm"] < 1e-6:
        lines.append(
            "- **The paper's fast law does nothing on the identified arm:** its minimum-gain "
            f"LMI returns ||k|| = {paper['fast_gain_norm']:.1g}: the identified arm's fast "
            f"subsystem (modal damping {damping:.2g}, softer links) already meets the LMI's "
            "decay, so "
            "the composite is rigid-only there. A design that only works on the datasheet "
            "arm's light damping.")
    if coulomb and coulomb["error"]:
        lines.append(
            "- **Designed on the identified arm with its Coulomb friction, the digital "
            f"composite diverges:** {coulomb['error']}")
    smooth = rows.get("digital composite, designed on the identified arm without Coulomb "
                      "friction")
    if coulomb and not coulomb["error"] and smooth and not smooth["error"]:
        rough, fine = coulomb["metrics"], smooth["metrics"]
        same = rough == fine and coulomb.get("fast_gain_norm") == smooth.get("fast_gain_norm")
        lines.append(
            "- **Coulomb friction stays out of the design model:** at rest the smoothed "
            "friction linearises to F / v_s (hundreds of N m s/rad), which locks the "
            "joints, so `design_gains` leaves it out of every rest linearisation "
            "(`TLFM.without_coulomb`). Designed on the identified arm with its Coulomb "
            "friction, the digital composite leaves "
            f"{pair_text(rough['rms_tip_deflection_m'], 1e3)} mm tip RMS and "
            f"{pair_text(rough['max_abs_error_after_2s_rad'])} rad joint errors after 2 s, "
            + ("the same run as designed without it: the same gains." if same else
               f"against {pair_text(fine['rms_tip_deflection_m'], 1e3)} mm and "
               f"{pair_text(fine['max_abs_error_after_2s_rad'])} rad designed without it."))
    lines.append("")
    return lines


def _refit_lines(result):
    """The report's lines on a refit from several starts (none without one): every
    start's optimum, and the spread of those within `NEAR_BEST` of the best cost."""
    refit = result.get("refit")
    if not refit or len(refit.get("starts", [])) < 2:
        return []
    from ..rig import NEAR_BEST

    starts = refit["starts"]
    best = min(r["cost"] for r in starts)
    near = [i for i, r in enumerate(starts) if r["cost"] <= (1 + NEAR_BEST) * best]
    percent = f"{100 * NEAR_BEST:g} %"
    lines = ["", f"**The refit from {len(starts)} starts** (`rig.fit_multistart`, seed 0: "
             "start 0 the default, the others drawn within a factor of 2 of it): each "
             "start's optimum.", "",
             "| | " + " | ".join(f"start {i}" for i in range(len(starts))) + " |",
             "|---|" + "---|" * len(starts),
             "| cost | " + " | ".join(f"{r['cost']:.4g}" for r in starts) + " |",
             "| evaluations | " + " | ".join(str(r["nfev"]) for r in starts) + " |"]
    lines += [f"| {n} | " + " | ".join(f"{r['values'][n]:.4g}" for r in starts) + " |"
              for n in starts[0]["values"]]
    if len(near) < 2:
        lines += ["", f"No other start ended within {percent} of the best cost ({best:.4g}): "
                  "the others are local minima of the rough cost, and the spread of the "
                  "optima near the best is not measured by these starts."]
    else:
        widest = max(refit["spread"].items(), key=lambda item: item[1][2])
        lines += ["", f"Starts {', '.join(map(str, near))} ended within {percent} of the "
                  f"best cost; their optima spread most in {widest[0]} ({widest[1][0]:.4g} to "
                  f"{widest[1][1]:.4g}, {100 * widest[1][2]:.2g} % of the best's value)."]
    return lines


def _other_runs_lines(result, image_prefix):
    """The report's fit tables of the runs after the first (none with one run)."""
    from ..rig import FIT_COLUMNS

    lines = []
    for n, entry in enumerate(result.get("runs", [])[1:], start=2):
        lines += ["", f"**Run {n}, `{entry['name']}`** ({entry['samples']} samples, "
                  f"Quanser's {entry['feedback']}-state LQR), replayed on each arm:", "",
                  "| arm | " + " | ".join(FIT_COLUMNS) + " |",
                  "|---|" + "---|" * len(FIT_COLUMNS)]
        lines += [f"| {label} | " + " | ".join(f"{row[c]:.1f}" for c in FIT_COLUMNS) + " |"
                  for label, row in entry["fits"].items()]
        lines += ["", f"![run {n}]({image_prefix}fig_rig_run{n}.png)"]
    return lines


def _cross_validation_lines(result):
    """The report's cross-validation table (none without one): one fold for one run
    (its first half fitted, its second scored), one per run held out for several."""
    from ..rig import FIT_COLUMNS

    folds = result.get("cross_validation")
    if not folds:
        return []
    head = ["| arm | data | " + " | ".join(FIT_COLUMNS) + " |",
            "|---|---|" + "---|" * len(FIT_COLUMNS)]
    if len(folds) == 1:
        cv = folds[0]
        return ["", "## Cross-validation (NRMSE, %)", "",
                f"`rig.cross_validation`: the default fit made on {cv['trained_on']} only, "
                f"then the whole run replayed from rest and scored on {cv['scored_on']}, "
                "which the fit did not see. The identified arm was fitted on the whole "
                "shipped run: on the second half its score is in-sample, the ceiling.", "",
                *head,
                "| fitted on the first half | first half (fitted) | "
                + " | ".join(f"{cv['train'][c]:.1f}" for c in FIT_COLUMNS) + " |",
                "| fitted on the first half | second half (unseen) | "
                + " | ".join(f"{cv['held_out'][c]:.1f}" for c in FIT_COLUMNS) + " |",
                "| identified (whole run) | second half | "
                + " | ".join(f"{cv['reference_held_out'][c]:.1f}" for c in FIT_COLUMNS)
                + " |"]
    lines = ["", "## Cross-validation (NRMSE, %)", "",
             f"`rig.cross_validation`, leave one run out: each of the {len(folds)} runs "
             "held out in turn, the default fit made on the others, and the held-out run "
             "replayed and scored (the fit did not see it). The identified arm is scored "
             "on the same run beside it.", "", *head]
    for cv in folds:
        lines += [f"| fitted on {cv['trained_on']} | {cv['trained_on']} (fitted, mean) | "
                  + " | ".join(f"{cv['train'][c]:.1f}" for c in FIT_COLUMNS) + " |",
                  f"| fitted on {cv['trained_on']} | {cv['scored_on']} (unseen) | "
                  + " | ".join(f"{cv['held_out'][c]:.1f}" for c in FIT_COLUMNS) + " |",
                  f"| identified | {cv['scored_on']} | "
                  + " | ".join(f"{cv['reference_held_out'][c]:.1f}" for c in FIT_COLUMNS)
                  + " |"]
    return lines
