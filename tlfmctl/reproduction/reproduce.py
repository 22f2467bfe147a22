"""The driver: `reproduce`, the paper's figures and claims and the studies beside them."""

from __future__ import annotations

import dataclasses
import time

import control as ct
import numpy as np

from .. import __version__
from ..analysis import loop_margins
from ..closedloop import (SimulationDiverged, design_gains, linearize_loop,
                         linearize_sampled_loop, sampled_loop_at_plant_input, simulate)
from ..controllers import modal_map
from ..model import TLFM
from ..params import TLFMParams, check_bool
from ..perturbation import epsilon, fast_matrices
from ..plots import FIGURES, sampled_pole_plot
from ..registry import (CONTROLLERS, FAST_DAMPING, FAST_DECAY, PAPER_ALPHA, PAPER_RHO,
                        fast_design_grid)
from ..rig import sensor_study, tracking_front
from ..studies.jobs import run_jobs
from ..studies import (METRIC_FIELDS, MISMATCH_CASES, MONTE_CARLO_RANGES, SPILLOVER_ROLL_OFF,
                       SPILLOVER_SENSING, digital_delay_margin, fast_design_tradeoff,
                       initial_fast_state, max_stable_sample_time, model_mismatch, monte_carlo,
                       run_metrics, spillover_study)
from .outputs import (DELAY_SAMPLES, DIGITAL_FIGURES, DIGITAL_SAMPLE_TIME, FRONT_FIGURE,
                      INTEGRATION_CHECK, MISMATCH_FIGURE, MONTE_CARLO_FIGURE, MONTE_CARLO_SEED,
                      Outputs,
                      PAPER_CLAIMS, PAPER_K, SPILLOVER_FIGURE, TRADEOFF_FIGURE)
from .report import report_markdown, time_within
from .rig_sections import sensor_figures


def _checked_sections(tradeoff, mismatch, spillover, digital, rig_sensors,
                      monte_carlo_draws, controllers):
    """`reproduce`'s section switches checked by name: (tradeoff, mismatch cases,
    spillover, digital, rig_sensors, controllers with "composite" first)."""
    if not isinstance(tradeoff, dict):
        tradeoff = check_bool("tradeoff", tradeoff)
    if not isinstance(mismatch, dict):
        mismatch = MISMATCH_CASES if check_bool("mismatch", mismatch) else {}
    spillover, digital, rig_sensors = (check_bool(name, value) for name, value in (
        ("spillover", spillover), ("digital", digital), ("rig_sensors", rig_sensors)))
    if (isinstance(monte_carlo_draws, bool)
            or not isinstance(monte_carlo_draws, (int, np.integer)) or monte_carlo_draws < 0):
        raise ValueError(f"monte_carlo_draws must be a non-negative integer, got "
                         f"{monte_carlo_draws!r}")
    controllers = ["composite"] + [c for c in controllers if c != "composite"]
    unknown = [c for c in controllers if c not in CONTROLLERS]
    if unknown:
        raise ValueError(f"controllers must be names of {list(CONTROLLERS)}, got {unknown}")
    return tradeoff, mismatch, spillover, digital, rig_sensors, controllers


def reproduce(out, params=None, controllers=tuple(CONTROLLERS), markdown=None,
              progress=print, force=False, tradeoff=True, mismatch=True, spillover=True,
              monte_carlo_draws=64, digital=True, rig_sensors=True, executor=None):
    """Run the paper's scenario and write metrics.json, Figures 2-8 and report.md.

    Parameters
    ----------
    out : str
        Output folder (created).
    params : TLFMParams, optional
    controllers : sequence of str
        Runs to make; "composite" is always included.
    markdown : str, optional
        Also write the report here, with image links relative to that file (used for
        docs/reproduction.md).
    progress : callable or None
        Called with a line of text after each step; the long studies then show their
        own progress too (`tlfmctl.workers.Progress`). None: silent.
    force : bool
        Overwrite files in `out` (and `markdown`) that `reproduce` did not write.
    tradeoff : bool or dict
        Also map tip vibration against peak torque over the fast designs of
        `tlfmctl.studies.fast_design_family` (13 designs, each a 10 s run: about 4 min
        serially, half that on two workers): a report section, a table and
        ``fig9_fast_design_tradeoff.png``; a dict (name to fast gain) maps those designs
        instead.
    mismatch : bool or dict
        Also run `controllers` on plants they do not know (`tlfmctl.studies.model_mismatch`:
        a 0.5 kg payload, unknown and known, and three modes per link): a section, a table
        and ``fig10_model_mismatch.png``; a dict (name to case, as
        `tlfmctl.studies.MISMATCH_CASES`) runs those cases instead.
    spillover : bool
        Also run `tlfmctl.studies.spillover_study` (45 cases, about 2 min serially): a
        section and ``fig11_spillover.png``.
    monte_carlo_draws : int
        Draws of `tlfmctl.studies.monte_carlo` (0: none; about 2.5 s each serially): a
        section and ``fig12_monte_carlo.png``.
    digital : bool
        Also run `controllers` digitally at the rig's 500 Hz (`DIGITAL_SAMPLE_TIME`,
        torques saturated at the rig's limits), with the paper's design sampled as it is
        and its largest stable sample time: a section and Figures 13-16.
    rig_sensors : bool
        Also run the output-feedback laws and Quanser's LQR on the identified arm with
        the rig's sensors and drives (`tlfmctl.rig.sensor_study`, about 3 min; the
        identified arm whatever `params`): a section "With the rig's sensors" and
        Figures 17-19.
    executor : concurrent.futures.Executor, optional
        Runs the studies' cases (`tlfmctl reproduce --jobs`); serial when None.

    Returns
    -------
    dict
        The metrics written to metrics.json.

    Raises
    ------
    FileExistsError
        Before any work, if a file would be overwritten that `reproduce` did not write.

    Examples
    --------
    The paper's run alone, without the studies (its check against a tight-tolerance
    reference and Figures 2-8 included), is
    ``reproduce(out, controllers=("composite",), tradeoff=False, mismatch=False,
    spillover=False, monte_carlo_draws=0, digital=False, rig_sensors=False)``; what a run
    writes is tested in tests/test_reproduction.py. A folder holding a file of one's own
    under one of its names is refused before any work:

    >>> import os, tempfile
    >>> out = tempfile.mkdtemp()
    >>> with open(os.path.join(out, "report.md"), "w") as fh:
    ...     _ = fh.write("my notes")
    >>> reproduce(out, controllers=("composite",), progress=None)
    Traceback (most recent call last):
    ...
    FileExistsError: reproduce would overwrite ...report.md, which it did not write (or which changed since): choose another folder, or pass force=True (tlfmctl reproduce --force)
    >>> open(os.path.join(out, "report.md")).read()
    'my notes'
    """
    import matplotlib

    matplotlib.use("Agg")                     # the studies draw figures too (Figure 16)
    say = progress or (lambda text: None)
    bars = None if progress else False        # the long studies' own progress bars
    tradeoff, mismatch, spillover, digital, rig_sensors, controllers = _checked_sections(
        tradeoff, mismatch, spillover, digital, rig_sensors, monte_carlo_draws, controllers)
    params = TLFMParams() if params is None else params
    arm = TLFM(params)
    outputs = Outputs(out, markdown, force)
    runs, metrics_runs, gains_by, checks = _paper_runs(arm, params, controllers, executor, say)
    metrics = _headline_metrics(arm, params, runs, gains_by["composite"], checks, say)
    metrics["runs"] = metrics_runs
    metrics["metric_fields"] = METRIC_FIELDS
    studies, trade, digital_runs, sensor_runs = {}, None, {}, None
    if tradeoff:
        trade = _tradeoff_section(metrics, arm, tradeoff, executor, bars, say)
    if mismatch:
        studies[MISMATCH_FIGURE] = _mismatch_section(metrics, params, controllers, mismatch,
                                                     executor, bars, say)
    if spillover:
        studies[SPILLOVER_FIGURE] = _spillover_section(metrics, arm, params, executor, bars,
                                                       say)
    if monte_carlo_draws:
        studies[MONTE_CARLO_FIGURE] = _monte_carlo_section(
            metrics, params, int(monte_carlo_draws), executor, bars, say)
    if digital:
        start = time.perf_counter()
        metrics["digital"], digital_runs, studies["fig16_sampled_poles"] = _digital_study(
            arm, params, controllers, gains_by["composite"], executor)
        say(f"ran {len(digital_runs)} digital runs at {1 / DIGITAL_SAMPLE_TIME:g} Hz in "
            f"{time.perf_counter() - start:5.1f} s")
    if rig_sensors:
        sensor_runs = _rig_sensors_section(metrics, executor, say)
        studies[FRONT_FIGURE] = _front_section(metrics, executor, bars, say)
    if trade is not None:
        studies[TRADEOFF_FIGURE] = trade
    _write_outputs(outputs, metrics, (runs, studies, digital_runs, sensor_runs), out,
                   markdown, say)
    return metrics


def _write_outputs(outputs, metrics, figures, out, markdown, say):
    """metrics.json, the figures of `figures` (`_write_figures`' arguments) and
    report.md into `outputs` (folder `out`), closed after."""
    path = outputs.write_json("metrics.json", metrics, indent=2)
    say(f"wrote {path}")
    written = _write_figures(outputs, *figures)
    say(f"wrote {written} figures to {out}")
    path = outputs.write_report("report.md", lambda prefix: report_markdown(
        metrics, image_prefix=prefix), markdown)
    outputs.close()
    say(f"wrote {path}")


def _paper_runs(arm, params, controllers, executor, say):
    """Each controller's design and its run of the paper's scenario, with its metrics, and
    the composite's checks beside them: its run without the disturbance ("quiet") and
    at a tight tolerance ("reference", `_headline_metrics`). The designs are made here,
    the runs are jobs (on `executor` if given, the longest first; the numbers are the
    same whichever runs them)."""
    gains_by, took = {}, {}
    for name in controllers:
        start = time.perf_counter()
        gains_by[name] = design_gains(arm, name)
        took[name] = time.perf_counter() - start
    jobs = {"reference": ("composite", INTEGRATION_CHECK),
            **{name: (name, {}) for name in controllers},
            "quiet": ("composite", {"disturbance": False})}
    done = dict(zip(jobs, run_jobs(_paper_run, [(arm, name, gains_by[name], options)
                                                for name, options in jobs.values()],
                                   executor, progress=False)))
    runs, metrics_runs = {}, {}
    for name in controllers:
        runs[name], seconds = done[name]
        metrics_runs[name] = run_metrics(runs[name], params)
        k = gains_by[name].k
        metrics_runs[name]["fast_gain_norm"] = 0.0 if k is None else float(
            np.linalg.norm(k, 2))
        metrics_runs[name]["wall_time_s"] = took[name] + seconds
        say(f"simulated {name:<16} in {metrics_runs[name]['wall_time_s']:5.1f} s")
    return runs, metrics_runs, gains_by, {key: done[key][0] for key in ("quiet", "reference")}


def _paper_run(arm, name, gains, options):
    """One run of the paper's scenario and its wall time (s): a job of `_paper_runs`."""
    start = time.perf_counter()
    return simulate(name, arm=arm, gains=gains, **options), time.perf_counter() - start


def _headline_metrics(arm, params, runs, gains, checks, say):
    """metrics.json's head: the composite's design, its poles, the run without the
    disturbance and the check against a tight-tolerance reference (`checks`: those runs,
    "quiet" and "reference", from `_paper_runs`)."""
    quiet, reference = checks["quiet"], checks["reference"]
    say("simulated composite without the disturbance")
    integration = {
        "reference_rtol": INTEGRATION_CHECK["rtol"],
        "reference_atol": INTEGRATION_CHECK["atol"],
        "max_abs_joint_difference_rad": max(
            float(np.abs(runs["composite"].outputs[f"theta[{i}]"]
                         - reference.outputs[f"theta[{i}]"]).max()) for i in range(2)),
        "max_abs_tip_difference_m": max(
            float(np.abs(runs["composite"].outputs[f"tip[{i}]"]
                         - reference.outputs[f"tip[{i}]"]).max()) for i in range(2))}
    say("checked the composite run against a tight-tolerance reference")
    final = (np.pi / 4, np.pi / 6)
    loop_poles = linearize_loop(arm, gains, final).poles()
    a_f, b_f = fast_matrices(arm, 0.0, damping=FAST_DAMPING)
    poles = np.linalg.eigvals(a_f - b_f @ gains.k)
    poles = poles[np.argsort(np.abs(poles))]
    refined, lmi_k = gains.results["k_loop"], gains.results["k"].gain
    fast_real = {name: max(float(np.linalg.eigvals(a - b @ k).real.max()) for a, b in (
        fast_matrices(arm, t, damping=FAST_DAMPING) for t in fast_design_grid(arm)))
        for name, k in (("lmi", lmi_k), ("refined", gains.k))}
    fast_real["open_loop"] = -gains.results["k"].variables["open_loop_decay"]
    a_u, b_u = fast_matrices(arm, 0.0)
    paper_k_poles = np.linalg.eigvals(a_u - b_u @ PAPER_K)
    eps = epsilon(arm)
    return {
        "tlfmctl_version": __version__,
        "epsilon": eps,
        "lambda": gains.lam.tolist(),
        "k": gains.k.tolist(),
        "fast_closed_loop_poles": [[float(p.real), float(p.imag)] for p in poles],
        "fast_closed_loop_poles_real_time": [[float(p.real / np.sqrt(eps)),
                                              float(p.imag / np.sqrt(eps))] for p in poles],
        "fast_design": {
            "lmi": "robust_state_feedback over theta2 grid, decay, objective min_gain",
            "refinement": "closedloop.continuous_fast_gain from the LMI gain",
            "theta2_grid_deg": np.degrees(fast_design_grid(arm)).round(6).tolist(),
            "decay_fast_time_scale": FAST_DECAY, "modal_damping_kept": FAST_DAMPING,
            "status": gains.results["k"].status,
            "lmi_margin": gains.results["k"].margin,
            "gain_norm": float(np.linalg.norm(gains.k, 2)),
            "lmi_gain_norm": float(np.linalg.norm(lmi_k, 2)),
            "loop_cost": {"lmi": refined.start_cost, "refined": refined.cost,
                          "rigid_only": refined.slow_cost},
            "fast_subsystem_max_real": fast_real,
        },
        "sliding_surface": {"alpha": PAPER_ALPHA, "objective": "min_trace",
                            "status": gains.results["lambda"].status},
        "rho_Nm": PAPER_RHO,
        "paper_k_on_our_fast_subsystem": {
            "max_real_pole": float(paper_k_poles.real.max()),
            "stable": bool(paper_k_poles.real.max() < 0)},
        "natural_frequencies_Hz": {
            "clamped": (arm.natural_frequencies(0.0, "clamped") / (2 * np.pi)).tolist(),
            "free": (arm.natural_frequencies(0.0, "free") / (2 * np.pi)).tolist()},
        "composite_without_disturbance": run_metrics(quiet, params),
        "composite_loop_fastest_pole_real_time": float(loop_poles.real.min()),
        "composite_loop_slowest_pole_real_time": float(loop_poles.real.max()),
        "integration_check": integration,
        "composite_within_paper_tip_claims_after_s": time_within(
            runs["composite"], PAPER_CLAIMS["max_abs_tip_deflection_after_2s_m"]),
    }


def _tradeoff_section(metrics, arm, tradeoff, executor, bars, say):
    """The fast designs' trade-off into `metrics`; returns the study."""
    start = time.perf_counter()
    trade = fast_design_tradeoff(arm, None if tradeoff is True else tradeoff,
                                 executor=executor, progress=bars)
    metrics["fast_design_tradeoff"] = {
        "claims_m": trade.claims.tolist(), "torque_limits_Nm": trade.limits.tolist(),
        "after_s": trade.after, "best": None if trade.best is None
        else trade.names[trade.best], "designs": trade.rows(),
        "initial_fast_state": initial_fast_state(arm).tolist()}
    say(f"mapped {len(trade.names)} fast designs in {time.perf_counter() - start:5.1f} s")
    return trade


def _mismatch_section(metrics, params, controllers, cases, executor, bars, say):
    """The model-mismatch runs of `cases` into `metrics`; returns the study."""
    start = time.perf_counter()
    mm = model_mismatch(params, controllers, cases=cases, executor=executor, progress=bars)
    metrics["model_mismatch"] = {"cases": cases, "runs": mm.rows()}
    say(f"ran {len(mm.rows())} model-mismatch runs in {time.perf_counter() - start:5.1f} s")
    return mm


def _spillover_section(metrics, arm, params, executor, bars, say):
    """The spillover cases into `metrics`; returns the study."""
    start = time.perf_counter()
    sp = spillover_study(arm, executor=executor, progress=bars)
    plant3 = TLFM(params, 3)
    metrics["spillover"] = {
        "theta2_deg": np.degrees(sp.theta2).tolist(), "roll_off_Hz": SPILLOVER_ROLL_OFF,
        "cases": sp.rows(),
        "modal_maps_3_modes": {
            label: modal_map(arm, plant3, points).tolist()
            for label, points in zip(sp.sensing, SPILLOVER_SENSING)}}
    say(f"ran {sp.max_real.size} spillover cases in {time.perf_counter() - start:5.1f} s")
    return sp


def _monte_carlo_section(metrics, params, draws, executor, bars, say):
    """The Monte Carlo into `metrics`; returns the study."""
    start = time.perf_counter()
    mc = monte_carlo(draws, seed=MONTE_CARLO_SEED, params=params, executor=executor,
                     progress=bars)
    wall = time.perf_counter() - start
    w = mc.worst()
    metrics["monte_carlo"] = {
        "draws": len(mc.draws), "seed": mc.seed, "ranges": MONTE_CARLO_RANGES,
        "controller_model": mc.controller_model,
        "stable_fraction": mc.stable_fraction, "summary": mc.summary(),
        "tip_rank_correlation": mc.correlations(),
        "worst": {"index": w, "draw": mc.draws[w], "metrics": mc.metrics[w],
                  "diverged": mc.diverged[w], "max_real": float(mc.max_real[w])},
        "unstable": [{"draw": d, "diverged": e, "max_real": float(r)}
                     for d, e, r, ok in zip(mc.draws, mc.diverged, mc.max_real,
                                            mc.stable) if not ok],
        "wall_time_s": wall,
        "workers": getattr(executor, "workers", None) if executor else 1}
    say(f"ran {len(mc.draws)} Monte-Carlo draws in {wall:5.1f} s")
    return mc


def _rig_sensors_section(metrics, executor, say):
    """The runs on the rig's sensors into `metrics`; returns the study."""
    start = time.perf_counter()
    sensor_runs = sensor_study(progress=say, executor=executor)
    metrics["rig_sensors"] = {"setup": sensor_runs.setup, "rows": sensor_runs.rows,
                              "wall_time_s": time.perf_counter() - start}
    say(f"ran {len(sensor_runs.rows)} runs with the rig's sensors in "
        f"{time.perf_counter() - start:5.1f} s")
    return sensor_runs


def _front_section(metrics, executor, bars, say):
    """The tracking fronts (`tlfmctl.rig.tracking_front`) into `metrics`; returns them."""
    start = time.perf_counter()
    front = tracking_front(executor=executor, progress=bars)
    metrics["tracking_front"] = {"setup": front.setup, "rows": front.rows,
                                 "wall_time_s": time.perf_counter() - start}
    say(f"ran {len(front.rows)} runs of the tracking fronts in "
        f"{time.perf_counter() - start:5.1f} s")
    return front


def _write_figures(outputs, runs, studies, digital_runs, sensor_runs):
    """Figures 2-20 of what ran into the output folder; returns how many."""
    def save(stem, cplt, **options):
        outputs.write_figure(stem, cplt.figure, **options)

    comparison = ("rigid_only", runs["rigid_only"]) if "rigid_only" in runs else None
    for stem, draw in FIGURES.items():
        save(stem, draw(runs["composite"], comparison), dpi=110)
    if "digital composite" in digital_runs:
        other = digital_runs.get("digital rigid_only")
        for stem, draw in DIGITAL_FIGURES.items():
            save(stem, draw(digital_runs["digital composite"],
                            None if other is None else ("digital rigid_only", other),
                            label="digital composite"), dpi=110)
    sensor_plots = {} if sensor_runs is None else sensor_figures(sensor_runs)
    for stem, cplt in sensor_plots.items():
        save(stem, cplt, dpi=100)
    for stem, result in studies.items():
        save(stem, result.plot() if hasattr(result, "plot") else result,
             dpi=110 if stem != MONTE_CARLO_FIGURE else 90, bbox_inches="tight")
    return (len(FIGURES) + len(studies) + (len(DIGITAL_FIGURES) if digital_runs else 0)
            + len(sensor_plots))


def _digital_study(arm, params, controllers, paper, executor=None):
    """The digital section's numbers: each controller's digital design at
    `DIGITAL_SAMPLE_TIME` run saturated, the paper's design (`paper`) sampled as it is,
    and the largest stable sample times; the runs; the pole map of the sampled loops. The
    designs and each case's analysis and run are jobs (on `executor` if given)."""
    ts = DIGITAL_SAMPLE_TIME
    designs = run_jobs(_digital_design, [(arm, c) for c in controllers], executor,
                       progress=False)
    cases = [("paper's design, sampled", "composite", paper)] + [
        (f"digital {c}", c, gains) for c, gains in zip(controllers, designs)]
    for label, _, gains in list(cases):
        if "k_sampled" in gains.results:  # the same design before its sampled-loop step
            cases.append((f"{label}, LMI gain", gains.controller,
                          dataclasses.replace(gains, k=gains.results["k"].gain)))
    done = run_jobs(_digital_case, [(arm, params, *case) for case in cases], executor,
                    progress=False)
    rows = [row for row, _, _ in done]
    runs = {label: run for (label, _, _), (_, run, _) in zip(cases, done) if run is not None}
    loops = {label: ct.ss(*loop) for (label, _, _), (_, _, loop) in zip(cases, done)
             if label in ("paper's design, sampled", "digital composite")}
    poles = sampled_pole_plot(loops)
    inverse = np.linalg.inv(arm.mass_matrix(np.zeros(arm.n_dof)))
    return {"sample_time_s": ts, "saturated": True, "runs": rows,
            "instantaneous_joint_inertia_kgm2": (1 / np.diag(inverse)[:2]).tolist(),
            "continuous_fastest_pole": float(linearize_loop(arm, paper).poles().real.min())
            }, runs, poles


def _digital_design(arm, controller):
    """`controller`'s digital design at `DIGITAL_SAMPLE_TIME`: a job of `_digital_study`."""
    return design_gains(arm, controller, sample_time=DIGITAL_SAMPLE_TIME)


def _digital_case(arm, params, label, controller, gains):
    """One case of `_digital_study`: (its row, its saturated run or None where it
    diverged, its sampled loop linearised as (A, B, C, D, dt): a python-control system
    does not pickle, for an executor to return it)."""
    ts = DIGITAL_SAMPLE_TIME
    loop = linearize_sampled_loop(arm, gains, controller=controller, sample_time=ts)
    radius = float(np.abs(loop.poles()).max())
    broken = sampled_loop_at_plant_input(arm, gains, controller=controller, sample_time=ts)
    margins = loop_margins(broken)
    late = digital_delay_margin(arm, gains, controller=controller, sample_time=ts,
                                max_delay=DELAY_SAMPLES * ts)
    row = {"label": label, "controller": controller, "spectral_radius": radius,
           "disk_margin": margins.disk_margin.tolist(),
           "delay_margin_samples": late.samples, "delay_margin_s": late.seconds,
           "reaching": None if gains.reaching is None else list(gains.reaching),
           "fast_gain_norm": 0.0 if gains.k is None else float(np.linalg.norm(gains.k, 2)),
           "max_stable_sample_time_s": None, "shortest_sample_time_s": None}
    res = max_stable_sample_time(arm, gains, controller=controller)
    row["max_stable_sample_time_s"] = res.sample_time
    row["shortest_sample_time_s"] = res.scan[0][0]
    run = None
    try:
        run = simulate(controller, arm=arm, gains=gains, sample_time=ts, saturate=True)
        row["metrics"], row["error"] = run_metrics(run, params), None
    except SimulationDiverged as error:
        row["metrics"], row["error"] = {}, str(error)
    return row, run, (loop.A, loop.B, loop.C, loop.D, loop.dt)
