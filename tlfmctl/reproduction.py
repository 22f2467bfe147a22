"""The paper's scenario reproduced: runs, metrics, Figures 2-8 and a report.

`reproduce(out)` designs the gains, simulates the composite controller and the baselines
on the full arm, and writes ``metrics.json``, the figures and ``report.md`` (the paper's
claims beside ours, and where and why they differ). It composes `closedloop`,
`studies` and `plots`; it computes nothing they do not.

A user's files are never overwritten unasked: `reproduce` keeps a manifest
(``.tlfmctl-reproduce.json``) of what it wrote, with each file's SHA-256, and refuses to
replace a file that it did not write or that has changed since, unless ``force=True``. It
checks this, and that it can write there, before any simulation.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
import time

import numpy as np

from . import __version__
from .analysis import loop_margins
from .closedloop import (SimulationDiverged, design_gains, linearize_loop,
                         linearize_sampled_loop, sampled_loop_at_plant_input, simulate)
from .model import TLFM
from .params import TLFMParams, check_bool, check_real
from .perturbation import epsilon, fast_matrices
from .plots import FIGURES, estimate_plot, sampled_pole_plot, sensor_plot
from .registry import (CONTROLLERS, FAST_DAMPING, FAST_DECAY, PAPER_ALPHA, PAPER_RHO,
                       controller_spec, fast_design_grid)
from .controllers import modal_map
from .lmi import LMISolverError
from .rig import sensor_study
from .studies import (METRIC_FIELDS, MISMATCH_CASES, MONTE_CARLO_RANGES, PAPER_TIP_CLAIMS,
                      SPILLOVER_ROLL_OFF, SPILLOVER_SENSING, fast_design_tradeoff,
                      initial_fast_state, max_stable_sample_time, model_mismatch,
                      monte_carlo, run_metrics, spillover_study)

__all__ = ["PAPER_CLAIMS", "PAPER_K", "MANIFEST", "INTEGRATION_CHECK", "reproduce",
           "report_markdown", "RIG_FIGURES", "RIG_FLOORS", "rig_report", "rig_markdown",
           "SENSOR_FIGURES", "PARAMS_FILE", "DESIGN_CONTROLLERS", "DESIGN_FIGURE",
           "DESIGN_AT", "design_report", "design_markdown"]

MANIFEST = ".tlfmctl-reproduce.json"
"""File in the output folder listing what `reproduce` wrote there, with SHA-256 hashes."""

PARAMS_FILE = "identified_params.json"
"""The arm `rig_report` stands on (the stored identified arm, or with ``refit`` the new
fit), written as a `TLFMParams.to_file` file with its provenance: ``tlfmctl ... --params
out/identified_params.json`` uses it."""

INTEGRATION_CHECK = {"rtol": 1e-7, "atol": 1e-11}
"""Tolerances of the reference run the default composite run is checked against."""

PAPER_CLAIMS = {
    "settling_time_s": 2.0,
    "max_abs_tip_deflection_after_2s_m": PAPER_TIP_CLAIMS,
    "torque_range_Nm": ((-35.0, 10.0), (-15.0, 1.0)),
    "lambda": 11.8095,
}
"""What the paper's Section 5 claims for the composite controller."""

PAPER_K = np.array([
    [-0.164, 14.081, 30.513, 49.255, 3.045, -0.405, 0.222, -4.960],
    [0.166, -2.133, -4.816, -10.295, -0.505, -0.565, -0.277, 0.713]])
"""The paper's printed fast gain k (Section 5). Its state ordering and scaling are not
stated; the report only checks what it does on our fast subsystem."""


def _sha256(path):
    with open(path, "rb") as fh:
        return hashlib.sha256(fh.read()).hexdigest()


class _Outputs:
    """The files `reproduce` may write, checked before any work and recorded after."""

    def __init__(self, out, markdown, force, names=None, command="tlfmctl reproduce"):
        self.out = os.path.abspath(out)
        if os.path.exists(self.out) and not os.path.isdir(self.out):
            raise NotADirectoryError(f"out={out!r} exists and is not a folder")
        os.makedirs(self.out, exist_ok=True)
        if not os.access(self.out, os.W_OK):
            raise PermissionError(f"out={out!r} is not writable")
        self.manifest_path = os.path.join(self.out, MANIFEST)
        self.written = {}
        self.known = {}
        if os.path.exists(self.manifest_path):
            try:
                with open(self.manifest_path, encoding="utf-8") as fh:
                    manifest = json.load(fh)
                ours = (isinstance(manifest, dict) and "tlfmctl_version" in manifest
                        and isinstance(manifest.get("files"), dict))
            except (OSError, ValueError):
                ours = False
            if ours:
                self.known = manifest["files"]
            elif not force:
                # a file of the user's that happens to carry the manifest's name
                raise FileExistsError(
                    f"{command.split()[-1]} would overwrite {self.manifest_path}, which is "
                    "not a manifest it wrote: choose another folder, or pass force=True "
                    f"({command} --force)")
        targets = (["metrics.json", "report.md"] + [f"{stem}.png" for stem in FIGURES]
                   + [f"{stem}.png" for stem in (TRADEOFF_FIGURE, MISMATCH_FIGURE,
                                                 SPILLOVER_FIGURE, MONTE_CARLO_FIGURE)]
                   + [f"{stem}.png" for stem in DIGITAL_FIGURES]
                   + ["fig16_sampled_poles.png"]) if names is None else list(names)
        self.targets = [os.path.join(self.out, name) for name in targets]
        if markdown is not None:
            folder = os.path.dirname(os.path.abspath(markdown))
            if not os.path.isdir(folder):
                raise FileNotFoundError(f"markdown={markdown!r}: folder {folder!r} does "
                                        "not exist")
            self.targets.append(os.path.abspath(markdown))
        if not force:
            foreign = [path for path in self.targets if os.path.exists(path)
                       and self.known.get(self._key(path)) != _sha256(path)]
            if foreign:
                raise FileExistsError(
                    f"{command.split()[-1]} would overwrite {', '.join(foreign)}, which it "
                    "did not write (or which changed since): choose another folder, or "
                    f"pass force=True ({command} --force)")

    def _key(self, path):
        return os.path.relpath(path, self.out)

    def path(self, name):
        return os.path.join(self.out, name)

    def wrote(self, path):
        self.written[self._key(os.path.abspath(path))] = _sha256(path)

    def write_json(self, name, data):
        """Write `data` as JSON to `name` in the folder (numpy scalars as floats) and
        record it; return its path."""
        path = self.path(name)
        with open(path, "w") as fh:
            json.dump(data, fh, indent=1, default=float)
        self.wrote(path)
        return path

    def write_report(self, name, render, markdown):
        """Write ``render(image_prefix)`` to `name` in the folder and, if given, to
        `markdown` with image links relative to it; return the folder's copy."""
        path = self.path(name)
        with open(path, "w") as fh:
            fh.write(render(""))
        self.wrote(path)
        if markdown is not None:
            prefix = os.path.relpath(self.out, os.path.dirname(os.path.abspath(markdown)))
            with open(markdown, "w") as fh:
                fh.write(render(prefix.rstrip("/") + "/"))
            self.wrote(markdown)
        return path

    def close(self):
        files = dict(self.known)
        files.update(self.written)
        with open(self.manifest_path, "w") as fh:
            json.dump({"tlfmctl_version": __version__, "files": files}, fh, indent=1)


TRADEOFF_FIGURE = "fig9_fast_design_tradeoff"
"""Stem of the trade-off figure (`tlfmctl.studies.tradeoff_plot`)."""

MISMATCH_FIGURE = "fig10_model_mismatch"
"""Stem of the model-mismatch figure (`tlfmctl.studies.mismatch_plot`)."""

SPILLOVER_FIGURE = "fig11_spillover"
"""Stem of the spillover figure (`tlfmctl.studies.spillover_plot`)."""

MONTE_CARLO_FIGURE = "fig12_monte_carlo"
"""Stem of the Monte-Carlo figure (`tlfmctl.studies.monte_carlo_plot`)."""

MONTE_CARLO_SEED = 0
"""Seed of the report's Monte-Carlo draws."""

DIGITAL_SAMPLE_TIME = 0.002
"""The rig's sample time (s): 500 Hz, zero-order hold (../shared/rig-data README)."""

DIGITAL_FIGURES = {"fig13_digital_joint_tracking": FIGURES["fig2_joint_tracking"],
                   "fig14_digital_tip_deflection": FIGURES["fig4_tip_deflection"],
                   "fig15_digital_torque": FIGURES["fig8_composite_torque"]}
"""Stems of the digital section's run figures (digital composite against digital
rigid-only); ``fig16_sampled_poles`` is the pole map."""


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
    mismatch : bool
        Also run `controllers` on plants they do not know (`tlfmctl.studies.model_mismatch`:
        a 0.5 kg payload, unknown and known, and three modes per link): a section, a table
        and ``fig10_model_mismatch.png``.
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
    >>> import os, tempfile
    >>> out = tempfile.mkdtemp()
    >>> quick = dict(tradeoff=False, mismatch=False, spillover=False, monte_carlo_draws=0,
    ...              digital=False, rig_sensors=False)
    >>> metrics = reproduce(out, controllers=("composite",), progress=None, **quick)
    >>> sorted(f for f in os.listdir(out) if not f.endswith(".png"))
    ['.tlfmctl-reproduce.json', 'metrics.json', 'report.md']
    >>> with open(os.path.join(out, "report.md"), "a") as fh:
    ...     _ = fh.write("my notes")
    >>> reproduce(out, controllers=("composite",), progress=None)
    Traceback (most recent call last):
    ...
    FileExistsError: reproduce would overwrite ...report.md, which it did not write (or which changed since): choose another folder, or pass force=True (tlfmctl reproduce --force)
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    say = progress or (lambda text: None)
    bars = None if progress else False        # the long studies' own progress bars
    if not isinstance(tradeoff, dict):
        tradeoff = check_bool("tradeoff", tradeoff)
    mismatch = check_bool("mismatch", mismatch)
    spillover = check_bool("spillover", spillover)
    digital = check_bool("digital", digital)
    rig_sensors = check_bool("rig_sensors", rig_sensors)
    if (isinstance(monte_carlo_draws, bool) or not isinstance(monte_carlo_draws, (int, np.integer))
            or monte_carlo_draws < 0):
        raise ValueError(f"monte_carlo_draws must be a non-negative integer, got "
                         f"{monte_carlo_draws!r}")
    params = TLFMParams() if params is None else params
    arm = TLFM(params)
    controllers = ["composite"] + [c for c in controllers if c != "composite"]
    unknown = [c for c in controllers if c not in CONTROLLERS]
    if unknown:
        raise ValueError(f"controllers must be names of {list(CONTROLLERS)}, got {unknown}")
    outputs = _Outputs(out, markdown, force)
    runs, metrics_runs, gains_by = {}, {}, {}
    for name in controllers:
        start = time.perf_counter()
        gains_by[name] = design_gains(arm, name)
        runs[name] = simulate(name, arm=arm, gains=gains_by[name])
        metrics_runs[name] = run_metrics(runs[name], params)
        k = gains_by[name].k
        metrics_runs[name]["fast_gain_norm"] = 0.0 if k is None else float(
            np.linalg.norm(k, 2))
        metrics_runs[name]["wall_time_s"] = time.perf_counter() - start
        say(f"simulated {name:<16} in {metrics_runs[name]['wall_time_s']:5.1f} s")

    quiet = simulate("composite", arm=arm, gains=gains_by["composite"], disturbance=False)
    say("simulated composite without the disturbance")
    gains = gains_by["composite"]
    reference = simulate("composite", arm=arm, gains=gains, **INTEGRATION_CHECK)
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
    a_u, b_u = fast_matrices(arm, 0.0)
    paper_k_poles = np.linalg.eigvals(a_u - b_u @ PAPER_K)
    eps = epsilon(arm)
    metrics = {
        "tlfmctl_version": __version__,
        "epsilon": eps,
        "lambda": gains.lam.tolist(),
        "k": gains.k.tolist(),
        "fast_closed_loop_poles": [[float(p.real), float(p.imag)] for p in poles],
        "fast_closed_loop_poles_real_time": [[float(p.real / np.sqrt(eps)),
                                              float(p.imag / np.sqrt(eps))] for p in poles],
        "fast_design": {
            "lmi": "robust_state_feedback over theta2 grid, decay, objective min_gain",
            "theta2_grid_deg": np.degrees(fast_design_grid(arm)).round(6).tolist(),
            "decay_fast_time_scale": FAST_DECAY, "modal_damping_kept": FAST_DAMPING,
            "status": gains.results["k"].status,
            "lmi_margin": gains.results["k"].margin,
            "gain_norm": float(np.linalg.norm(gains.k, 2)),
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
        "composite_within_paper_tip_claims_after_s": _time_within(
            runs["composite"], PAPER_CLAIMS["max_abs_tip_deflection_after_2s_m"]),
        "runs": metrics_runs,
        "metric_fields": METRIC_FIELDS,
    }
    trade = None
    if tradeoff:
        start = time.perf_counter()
        trade = fast_design_tradeoff(arm, None if tradeoff is True else tradeoff,
                                     executor=executor, progress=bars)
        metrics["fast_design_tradeoff"] = {
            "claims_m": trade.claims.tolist(), "torque_limits_Nm": trade.limits.tolist(),
            "after_s": trade.after, "best": None if trade.best is None
            else trade.names[trade.best], "designs": trade.rows(),
            "initial_fast_state": initial_fast_state(arm).tolist()}
        say(f"mapped {len(trade.names)} fast designs in {time.perf_counter() - start:5.1f} s")
    studies = {}
    if mismatch:
        start = time.perf_counter()
        studies[MISMATCH_FIGURE] = mm = model_mismatch(params, controllers, executor=executor,
                                                       progress=bars)
        metrics["model_mismatch"] = {"cases": MISMATCH_CASES, "runs": mm.rows()}
        say(f"ran {len(mm.rows())} model-mismatch runs in {time.perf_counter() - start:5.1f} s")
    if spillover:
        start = time.perf_counter()
        studies[SPILLOVER_FIGURE] = sp = spillover_study(arm, executor=executor, progress=bars)
        plant3 = TLFM(params, 3)
        metrics["spillover"] = {
            "theta2_deg": np.degrees(sp.theta2).tolist(), "roll_off_Hz": SPILLOVER_ROLL_OFF,
            "cases": sp.rows(),
            "modal_maps_3_modes": {
                label: modal_map(arm, plant3, points).tolist()
                for label, points in zip(sp.sensing, SPILLOVER_SENSING)}}
        say(f"ran {sp.max_real.size} spillover cases in {time.perf_counter() - start:5.1f} s")
    if monte_carlo_draws:
        start = time.perf_counter()
        studies[MONTE_CARLO_FIGURE] = mc = monte_carlo(
            int(monte_carlo_draws), seed=MONTE_CARLO_SEED, params=params, executor=executor,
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
    digital_runs = {}
    if digital:
        start = time.perf_counter()
        metrics["digital"], digital_runs, poles = _digital_study(arm, params, controllers)
        studies["fig16_sampled_poles"] = poles
        say(f"ran {len(digital_runs)} digital runs at {1 / DIGITAL_SAMPLE_TIME:g} Hz in "
            f"{time.perf_counter() - start:5.1f} s")
    sensor_runs = None
    if rig_sensors:
        start = time.perf_counter()
        sensor_runs = sensor_study(progress=say)
        metrics["rig_sensors"] = {"setup": sensor_runs.setup, "rows": sensor_runs.rows,
                                  "wall_time_s": time.perf_counter() - start}
        say(f"ran {len(sensor_runs.rows)} runs with the rig's sensors in "
            f"{time.perf_counter() - start:5.1f} s")
    path = outputs.path("metrics.json")
    with open(path, "w") as fh:
        json.dump(metrics, fh, indent=2)
    outputs.wrote(path)
    say(f"wrote {path}")

    comparison = ("rigid_only", runs["rigid_only"]) if "rigid_only" in runs else None
    for stem, draw in FIGURES.items():
        cplt = draw(runs["composite"], comparison)
        path = outputs.path(f"{stem}.png")
        cplt.figure.savefig(path, dpi=110)
        outputs.wrote(path)
        plt.close(cplt.figure)
    if trade is not None:
        studies[TRADEOFF_FIGURE] = trade
    if "digital composite" in digital_runs:
        other = digital_runs.get("digital rigid_only")
        for stem, draw in DIGITAL_FIGURES.items():
            cplt = draw(digital_runs["digital composite"],
                        None if other is None else ("digital rigid_only", other),
                        label="digital composite")
            path = outputs.path(f"{stem}.png")
            cplt.figure.savefig(path, dpi=110)
            outputs.wrote(path)
            plt.close(cplt.figure)
    sensor_figures = {} if sensor_runs is None else _sensor_figures(sensor_runs)
    if sensor_figures:
        for stem, cplt in sensor_figures.items():
            path = outputs.path(f"{stem}.png")
            cplt.figure.savefig(path, dpi=100)
            outputs.wrote(path)
            plt.close(cplt.figure)
    for stem, result in studies.items():
        cplt = result.plot() if hasattr(result, "plot") else result
        path = outputs.path(f"{stem}.png")
        cplt.figure.savefig(path, dpi=110 if stem != MONTE_CARLO_FIGURE else 90,
                            bbox_inches="tight")
        outputs.wrote(path)
        plt.close(cplt.figure)
    written = (len(FIGURES) + len(studies) + (len(DIGITAL_FIGURES) if digital_runs else 0)
               + len(sensor_figures))
    say(f"wrote {written} figures to {out}")
    path = outputs.write_report("report.md", lambda prefix: report_markdown(
        metrics, image_prefix=prefix), markdown)
    outputs.close()
    say(f"wrote {path}")
    return metrics


def _digital_study(arm, params, controllers):
    """The digital section's numbers: each controller's digital design at
    `DIGITAL_SAMPLE_TIME` run saturated, the paper's design sampled as it is, and the
    largest stable sample times; the runs; the pole map of the sampled loops."""
    ts = DIGITAL_SAMPLE_TIME
    paper = design_gains(arm)
    rows, runs = [], {}
    cases = [("paper's design, sampled", "composite", paper)] + [
        (f"digital {c}", c, design_gains(arm, c, sample_time=ts)) for c in controllers]
    for label, _, gains in list(cases):
        if "k_sampled" in gains.results:  # the same design before its sampled-loop step
            cases.append((f"{label}, LMI gain", gains.controller,
                          dataclasses.replace(gains, k=gains.results["k"].gain)))
    loops = {}
    for label, controller, gains in cases:
        loop = linearize_sampled_loop(arm, gains, controller=controller, sample_time=ts)
        radius = float(np.abs(loop.poles()).max())
        margins = loop_margins(sampled_loop_at_plant_input(
            arm, gains, controller=controller, sample_time=ts))
        if label in ("paper's design, sampled", "digital composite"):
            loops[label] = loop
        row = {"label": label, "controller": controller, "spectral_radius": radius,
               "disk_margin": margins.disk_margin.tolist(),
               "reaching": None if gains.reaching is None else list(gains.reaching),
               "fast_gain_norm": 0.0 if gains.k is None else float(np.linalg.norm(gains.k, 2)),
               "max_stable_sample_time_s": None, "shortest_sample_time_s": None}
        res = max_stable_sample_time(arm, gains, controller=controller)
        row["max_stable_sample_time_s"] = res.sample_time
        row["shortest_sample_time_s"] = res.scan[0][0]
        try:
            runs[label] = simulate(controller, arm=arm, gains=gains, sample_time=ts,
                                   saturate=True)
            row["metrics"], row["error"] = run_metrics(runs[label], params), None
        except SimulationDiverged as error:
            row["metrics"], row["error"] = {}, str(error)
        rows.append(row)
    poles = sampled_pole_plot(loops)
    inverse = np.linalg.inv(arm.mass_matrix(np.zeros(arm.n_dof)))
    return {"sample_time_s": ts, "saturated": True, "runs": rows,
            "instantaneous_joint_inertia_kgm2": (1 / np.diag(inverse)[:2]).tolist(),
            "continuous_fastest_pole": float(linearize_loop(arm, paper).poles().real.min())
            }, runs, poles


def _digital_section(dg, image_prefix):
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
        "unstable); largest stable T: `studies.max_stable_sample_time` of that design.",
        "",
        "| design | largest abs(z) | disk margin | largest stable T (ms) | q (1/s) | fast "
        "gain norm | error after 2 s (rad) | tip RMS (mm) | tip after 2 s (mm) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for label, r in rows.items():
        m = r["metrics"]
        stable = r["max_stable_sample_time_s"]
        stable = (f"none (unstable at {_duration(r['shortest_sample_time_s'])})"
                  if stable is None else f"{1e3 * stable:.3g}")
        rate = "-" if r["reaching"] is None else f"{r['reaching'][0]:.3g}"
        lines.append(
            f"| {label} | {r['spectral_radius']:.4g} | {_pair(r['disk_margin'])} | "
            f"{stable} | {rate} | "
            f"{r['fast_gain_norm']:.3g} | {_cell(m, 'max_abs_error_after_2s_rad')} | "
            f"{_cell(m, 'rms_tip_deflection_m', 1e3)} | "
            f"{_cell(m, 'max_abs_tip_deflection_after_2s_m', 1e3)} |")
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
            f"{_pair(comp['metrics']['rms_tip_deflection_m'], 1e3)} mm, is "
            + ("below digital rigid-only's on both links"
               if all(below) else "not below digital rigid-only's on "
               + " and ".join(f"link {i + 1}" for i, b in enumerate(below) if not b))
            + f" ({_pair(rigid['metrics']['rms_tip_deflection_m'], 1e3)} mm), with the same "
            "slow law.")
        if lmi and lmi["metrics"]:
            lines.append(
                "- **Why the sampled-loop step:** the LMI gain alone, designed on the sampled "
                "fast subsystem (15), leaves "
                f"{_pair(lmi['metrics']['rms_tip_deflection_m'], 1e3)} mm: it does not see "
                "the rate filter, the hold or the slow law's coupling through the elbow. The "
                "refinement buys its tip RMS with margin: disk margins "
                f"{_pair(comp['disk_margin'])} against {_pair(lmi['disk_margin'])} for the LMI "
                f"gain and {_pair(rigid['disk_margin'])} for rigid-only"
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


def _sensor_figures(study):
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


def _rig_sensors_section(rs, image_prefix):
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
            "band): the sensors' noise through the filter's "
            "disturbance estimate, whose cancelling torque meets the joint's Coulomb "
            "friction (docs/model.md, \"Output feedback\").",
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
    paper = by.get(("paper", "composite, output feedback"))
    if paper and not paper["error"]:
        err = paper["error_after_2s_rad"]
        lines.append(
            f"- **Paper's scenario, the composite on estimates**: stable; joints within "
            f"{err[0]:.3g} / {err[1]:.3g} rad after 2 s ("
            + ("within 0.01 rad: met" if max(err) <= 0.01 else "target 0.01 rad: missed")
            + ").")
    lines += ["", f"![fig17_rig_sensors_square_waves]({image_prefix}"
              "fig17_rig_sensors_square_waves.png)", "",
              f"![fig18_rig_sensors_paper]({image_prefix}fig18_rig_sensors_paper.png)", "",
              f"![fig19_estimates]({image_prefix}fig19_estimates.png)", ""]
    return lines


def _time_within(response, bounds):
    """For each link, the time after which |tip_i| stays within bounds[i] (s)."""
    out = []
    for i, bound in enumerate(bounds):
        tip = np.abs(np.asarray(response.outputs[f"tip[{i}]"]))
        outside = np.nonzero(tip > bound)[0]
        out.append(float(response.time[outside[-1]]) if outside.size else 0.0)
    return out


def _duration(seconds):
    """A short time in us or ms, for the report."""
    return f"{1e6 * seconds:.2g} us" if seconds < 1e-4 else f"{1e3 * seconds:.3g} ms"


def _pair(values, scale=1.0, fmt="{:.3g}"):
    return ", ".join(fmt.format(v * scale) for v in values)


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
                         f"({_pair(tip, 1e3)} mm; peak torque "
                         f"{max(abs(v) for v in r['torque_min_Nm'] + r['torque_max_Nm']):.3g}"
                         " N m).")
    if "computed_torque" in runs:
        ct = runs["computed_torque"]
        words.append(
            "computed_torque runs without a fast loop because the computed-torque slow law "
            "with the LMI fast gain is unstable on this arm (a test pins this down); it has "
            "no switching term, so the disturbance leaves a tracking error of "
            f"{_pair(ct['max_abs_error_after_2s_rad'])} rad after 2 s (the SMC: "
            f"{_pair(runs['composite']['max_abs_error_after_2s_rad'])} rad).")
    return " ".join(words)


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
        f"sample. Paper: tips within {_pair(claims, 1e3)} mm after {trade['after_s']:g} s; "
        f"rig: {_pair(limits)} N m.",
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
                     f"{_pair(row['tip_after_m'], 1e3)} | {_pair(row['peak_torque_Nm'])} | "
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
                   f"{_pair(closest['tip_after_m'], 1e3)} mm "
                   f"({_pair(np.array(closest['tip_after_m']) / claims, 1, '{:.3g}')} times "
                   f"the claims), with a peak torque of {_pair(closest['peak_torque_Nm'])} N m.")
    lines.append(verdict)
    if best is not None:
        lines.append(
            f"- **Best within the limits:** {best['name']} (||k|| = {best['gain_norm']:.3g}): "
            f"tips {_pair(best['tip_after_m'], 1e3)} mm after 2 s, peak torque "
            f"{_pair(best['peak_torque_Nm'])} N m.")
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


def _cell(metrics, name, scale=1.0):
    """A run's pair of one metric for a table cell, or "diverged"."""
    return _pair(metrics[name], scale) if metrics else "diverged"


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
            lines.append(f"| {c} | {k} | {_cell(m, 'max_abs_tip_deflection_after_2s_m', 1e3)} "
                         f"| {_cell(m, 'max_abs_error_after_2s_rad')} | "
                         f"{_cell(m, 'max_abs_torque_after_20ms_Nm')} | "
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

    def cell(c):
        if c["max_real"] >= 0:
            return f"**unstable at rest** (max Re {c['max_real']:.3g} 1/s)"
        if c["error"]:
            t = c["error"].split(" at t = ")[-1].split(" s")[0] if " at t = " in c["error"] else "?"
            return f"**diverges** at t = {t} s (max Re at rest {c['max_real']:.3g})"
        return f"{_pair(c['tip_after_2s_m'], 1e3)} mm"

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
                         + " | ".join(cell(at[(d, s_, m)]) for m in modes) + " |")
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
                f"- **The default design is destabilised by spillover** when the "
                f"deflections {where}: its loop linearised at rest is already unstable "
                f"(max Re {worst['max_real']:.3g} 1/s): the leaked higher modes close a "
                "loop from the joint torques back to tau_f that the design never saw.")
        else:
            lines.append(
                f"- **The default design is destabilised by spillover** when the "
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
                         f"{' or '.join(fixes)}, the default design is stable on every "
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
        lines.append("- **The default design is not destabilised** by spillover in any "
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
                 f"tips after 2 s {_pair(w['metrics']['max_abs_tip_deflection_after_2s_m'], 1e3)}"
                 f" mm, max Re at rest {w['max_real']:.3g} 1/s") + "."]
    claims = np.array(PAPER_TIP_CLAIMS)
    tips = [row for row in mc["summary"] if row[0] == "max_abs_tip_deflection_after_2s_m"]
    if tips:
        lines.append(
            "- **Against the paper's claims** (" + _pair(claims, 1e3) + " mm): the median "
            "draw leaves " + _pair([row[2] for row in tips], 1e3) + " mm.")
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
        f"{_pair(comp['settling_time_s'])} s |",
        f"| max tracking error after 2 s | - | {_pair(comp['max_abs_error_after_2s_rad'])} rad |",
        f"| tip deflection after 2 s, link 1 | within 0.05 mm | "
        f"{comp['max_abs_tip_deflection_after_2s_m'][0] * 1e3:.3g} mm |",
        f"| tip deflection after 2 s, link 2 | within 0.005 mm | "
        f"{comp['max_abs_tip_deflection_after_2s_m'][1] * 1e3:.3g} mm |",
        f"| torque range, link 1 | [-35, 10] N m | [{comp['torque_min_Nm'][0]:.3g}, "
        f"{comp['torque_max_Nm'][0]:.3g}] N m |",
        f"| torque range, link 2 | [-15, 1] N m | [{comp['torque_min_Nm'][1]:.3g}, "
        f"{comp['torque_max_Nm'][1]:.3g}] N m |",
        f"| largest torque after the first 20 ms | - | "
        f"{_pair(comp['max_abs_torque_after_20ms_Nm'])} N m (rig: "
        f"{_pair(comp['torque_limit_Nm'])} N m) |",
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
            f"| {name} | {_pair(r['settling_time_s'])} | "
            f"{_pair(r['max_abs_tip_deflection_after_2s_m'], 1e3)} | "
            f"{_pair(r['rms_tip_deflection_m'], 1e3)} | {ranges} | "
            f"{_pair(r['rms_torque_Nm'])} | {_pair(r['max_abs_torque_after_20ms_Nm'])} | "
            f"{_pair(r['time_over_torque_limit_s'])} |")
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
        f"settle within 0.01 rad in {_pair(comp['settling_time_s'])} s.",
        f"- **Tip deflection** after 2 s is {_pair(comp['max_abs_tip_deflection_after_2s_m'], 1e3)}"
        f" mm, {_pair(ratio, 100, '{:.0f}')} % of the rigid-only run's: the fast law does "
        "suppress the vibration, but at 2 s it has not reached the paper's 0.05 and "
        "0.005 mm; the composite run stays within those bounds from "
        f"{_pair(metrics['composite_within_paper_tip_claims_after_s'])} s on. Without the "
        "disturbance the largest deflection after 2 s is "
        + _pair(metrics["composite_without_disturbance"]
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
        f"{_pair(comp['max_abs_torque_after_20ms_Nm'])} N m. The paper's ranges "
        "[-35, 10] and [-15, 1] N m are of the size of our spike, which suggests that they "
        "include one too. Spikes of either size exceed what the rig's drives give "
        f"({_pair(comp['torque_limit_Nm'])} N m); `simulate(saturate=True)` clips at those "
        "limits.",
        f"- **The fast gain.** The paper's (38) is a feasibility problem and its printed k "
        f"is wherever its solver stopped. Ours has the least gain bound the LMI certifies "
        f"(||k|| = {fd['gain_norm']:.3g}; not the least gain with that decay, see the "
        "trade-off below) and is proven by one Lyapunov matrix to give decay "
        f"{fd['decay_fast_time_scale']} on the fast subsystem at {_grid_words(fd)}, designed "
        "with the modal "
        "damping kept in (15): without it the third flexible mode, which the joint torques "
        "barely reach, forces a large gain. The paper's printed k applied to our fast "
        f"subsystem is {'stable' if pk['stable'] else 'unstable'} (largest real part "
        f"{pk['max_real_pole']:.3g}); its state ordering and scaling are not stated.",
        _baselines_paragraph(metrics),
        f"- **epsilon** = {metrics['epsilon']:.4g} assumes modes normalised to the link mass "
        "(1/epsilon is the smallest modal stiffness, w^2 m); the paper does not say.",
        _integration_paragraph(metrics),
        "",
    ]
    if "fast_design_tradeoff" in metrics:
        lines += _tradeoff_section(metrics["fast_design_tradeoff"], metrics["epsilon"],
                                   image_prefix)
    if "model_mismatch" in metrics:
        lines += _mismatch_section(metrics["model_mismatch"], image_prefix)
    if "spillover" in metrics:
        lines += _spillover_section(metrics["spillover"], image_prefix)
    if "monte_carlo" in metrics:
        lines += _monte_carlo_section(metrics["monte_carlo"], image_prefix)
    if "digital" in metrics:
        lines += _digital_section(metrics["digital"], image_prefix)
    if "rig_sensors" in metrics:
        lines += _rig_sensors_section(metrics["rig_sensors"], image_prefix)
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


# -- the model against the real rig (tlfmctl rig) -------------------------------------------

RIG_FIGURES = ("fig_rig_identified", "fig_rig_datasheet", "fig_rig_partial")
"""Stems of `rig_report`'s figures: the shipped run against the identified and the
hand-calibrated arms; against the datasheet arm; full- and partial-state feedback on the
identified arm."""

RIG_FLOORS = {"theta1_deg": 95.0, "theta2_deg": 95.0, "defl1_deg": 70.0, "defl2_deg": 60.0,
              "current1_cmd_A": 70.0, "current2_cmd_A": 70.0}
"""The NRMSE fits (%) the identified arm is asked to reach on the shipped run (issue 11)."""


def rig_report(out, *, markdown=None, force=False, refit=False, jobs=1, progress=print,
               params=None):
    """The model against the shipped rig run: fit tables, overlays, the sensitivity of
    the fit, and what the identified arm changes for the paper's and the digital designs.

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

    The arm the report stands on (the stored identified one, or the refit) is written to
    `PARAMS_FILE` in `out`, with the run's checksum, the command and (refit) the fit's
    table (`tlfmctl.rig.fit_provenance`).

    Returns
    -------
    dict
        What ``rig.json`` holds.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .plots import rig_plot
    from .rig import (DEFAULT_FIT, FIT_COLUMNS, HAND_CALIBRATION, apply_parameters, fit,
                      fit_provenance, identified_params, load_run, replay, sensitivity)
    from .params import IDENTIFIED_PARAMS_COMMAND

    say = progress or (lambda text: None)
    refit = check_bool("refit", refit)
    if params is not None and not isinstance(params, TLFMParams):
        raise ValueError(f"params must be a TLFMParams, got {type(params).__name__}")
    outputs = _Outputs(out, markdown, force,
                       names=["rig.json", "rig_report.md", PARAMS_FILE]
                       + [f"{s}.png" for s in RIG_FIGURES], command="tlfmctl rig")
    run = load_run("quanser_2dsfl_fsf")
    sheet, ident = TLFMParams(), identified_params()
    arms = {"datasheet": sheet, "hand calibration": apply_parameters(sheet, HAND_CALIBRATION),
            "identified": ident}
    result = {"run": run.name, "samples": int(len(run.t)), "floors": RIG_FLOORS,
              "identified_command": IDENTIFIED_PARAMS_COMMAND}
    if params is not None:
        arms["yours (--params)"] = params
    provenance = {"command": IDENTIFIED_PARAMS_COMMAND,
                  "runs": [{"name": run.name, "source": run.source, "samples": int(len(run.t)),
                            "sha256": run.checksum}]}
    if refit:
        start = time.perf_counter()
        res = fit(run, jobs=jobs)
        provenance = fit_provenance(res, run, f"tlfmctl rig --fit --jobs {jobs}")
        arms["refit"] = res.params
        result["refit"] = {"values": res.values, "std": res.std, "nfev": res.nfev,
                           "seconds": res.seconds, "message": res.message,
                           "inseparable": res.inseparable}
        say(f"fitted {len(DEFAULT_FIT)} parameters in {time.perf_counter() - start:.0f} s")
    sims, fits, times = {}, {}, {}
    for label, params in arms.items():
        start = time.perf_counter()
        sims[label] = replay(run, params)
        times[label] = time.perf_counter() - start
        fits[label] = sims[label].nrmse(run)
        say(f"replayed the run on the {label} arm in {times[label]:.1f} s")
    partial = replay(run, ident, feedback="partial")
    result["fits"] = fits
    result["replay_seconds"] = times
    result["partial"] = {c: {"rms_full": float(np.sqrt(np.mean(sims["identified"][c]**2))),
                             "rms_partial": float(np.sqrt(np.mean(partial[c]**2)))}
                         for c in FIT_COLUMNS}
    start = time.perf_counter()
    sens = sensitivity(run, ident, jobs=jobs)
    result["sensitivity"] = {"std": sens["std"], "inseparable": sens["inseparable"],
                             "correlation": np.round(sens["correlation"], 4).tolist(),
                             "names": sens["names"], "seconds": time.perf_counter() - start}
    say(f"computed the fit's sensitivity in {result['sensitivity']['seconds']:.0f} s")
    result["identified"] = {f: getattr(ident, f) for f in (
        "flexural_rigidity", "modal_damping", "joint_damping", "joint_coulomb",
        "drive_efficiency", "gauge_gain")}
    names = sens["names"]
    result["sensitivity"]["torque_vs_hub_inertia"] = [
        float(sens["correlation"][names.index(f"torque_scale_{i}"),
                                  names.index(f"hub_inertia_scale_{i}")]) for i in (1, 2)]
    result["consequences"] = _rig_consequences(sheet, ident, say)
    for stem, cplt in zip(RIG_FIGURES, (
            rig_plot(run, {"identified": sims["identified"],
                           "hand calibration": sims["hand calibration"]}),
            rig_plot(run, {"datasheet": sims["datasheet"]}),
            rig_plot(run, {"identified, full state": sims["identified"],
                           "identified, partial state": partial}))):
        path = outputs.path(f"{stem}.png")
        cplt.figure.savefig(path, dpi=90)
        outputs.wrote(path)
        plt.close(cplt.figure)
    outputs.write_json("rig.json", result)
    path = outputs.path(PARAMS_FILE)     # the arm the report stands on, as a file
    fitted = arms["refit"] if refit else ident
    fitted.to_file(path, provenance={**provenance, "fits": fits["refit" if refit
                                                              else "identified"]},
                   overwrite=True)
    outputs.wrote(path)
    path = outputs.write_report("rig_report.md", lambda prefix: rig_markdown(
        result, image_prefix=prefix), markdown)
    outputs.close()
    say(f"wrote {path}")
    return result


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
    from .rig import FIT_COLUMNS

    fits = result["fits"]
    lines = ["# The model against the real rig", "",
             "Generated by `tlfmctl rig --out docs/rig --markdown docs/rig_report.md "
             "--force` from the shipped run `quanser_2dsfl_fsf` "
             f"({result['samples']} samples at 500 Hz, Quanser's full-state LQR; "
             "docs/rig.md explains the loop, the model terms and the fit).", "",
             "## Fit to the measured run (NRMSE, %)", "",
             "`replay(run, params)`: Quanser's loop on the model against the run's "
             "references, every column compared with the measurement (100 % a perfect "
             "fit, 0 % no better than the mean).", "",
             "| arm | " + " | ".join(FIT_COLUMNS) + " | replay (s) |",
             "|---|" + "---|" * (len(FIT_COLUMNS) + 1)]
    for label, row in fits.items():
        lines.append(f"| {label} | " + " | ".join(f"{row[c]:.1f}" for c in FIT_COLUMNS)
                     + f" | {result['replay_seconds'][label]:.1f} |")
    lines.append("| floor asked | " + " | ".join(f"{result['floors'][c]:g}"
                                                  for c in FIT_COLUMNS) + " | |")
    missed = [c for c in FIT_COLUMNS if fits["identified"][c] < result["floors"][c]]
    lines += ["", ("The identified arm meets every floor." if not missed else
                   "The identified arm misses the floor on " + ", ".join(missed)
                   + " (docs/rig.md, \"What is still off\")."), "",
              f"![identified]({image_prefix}fig_rig_identified.png)", "",
              f"![datasheet]({image_prefix}fig_rig_datasheet.png)", "",
              "## The identified parameters", "",
              f"`tlfmctl.rig.identified_params()`, from `{result['identified_command']}`:", "",
              "| field | value |", "|---|---|"]
    for field, value in result["identified"].items():
        value = ", ".join(f"{v:.4g}" for v in value) if isinstance(value, (list, tuple)) \
            else f"{value:.4g}"
        lines.append(f"| {field} | {value} |")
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
              "The shipped run is full-state only, so the identified arm predicts the "
              "partial-state behaviour without refitting, on the same references:", "",
              "| column | RMS, full state | RMS, partial state |", "|---|---|---|"]
    for c, v in result["partial"].items():
        lines.append(f"| {c} | {v['rms_full']:.4g} | {v['rms_partial']:.4g} |")
    lines += ["", f"![partial]({image_prefix}fig_rig_partial.png)", "",
              "## What the identified arm changes for the designs", "",
              "The paper's scenario on the identified arm as the plant (the controller "
              "does not model Coulomb friction), continuous and at 500 Hz with torques "
              "saturated (`simulate(sample_time=0.002, saturate=True)`):", "",
              "| design | fast gain norm | error after 2 s (rad) | tip RMS (mm) | tip after "
              "2 s (mm) | diverged |", "|---|---|---|---|---|---|"]
    for row in result["consequences"]:
        m = row["metrics"]
        norm = row.get("fast_gain_norm")
        lines.append(f"| {row['label']} | {'-' if norm is None else f'{norm:.3g}'} | "
                     f"{_cell(m, 'max_abs_error_after_2s_rad')} | "
                     f"{_cell(m, 'rms_tip_deflection_m', 1e3)} | "
                     f"{_cell(m, 'max_abs_tip_deflection_after_2s_m', 1e3)} | "
                     f"{'yes: ' + row['error'][:80] if row['error'] else 'no'} |")
    rows = {r["label"]: r for r in result["consequences"]}
    paper = rows.get("paper's composite, designed on the identified arm")
    coulomb = rows.get("digital composite, designed on the identified arm with its Coulomb "
                       "friction")
    lines.append("")
    if paper and paper.get("fast_gain_norm") is not None and paper["fast_gain_norm"] < 1e-6:
        lines.append(
            "- **The paper's fast law does nothing on the identified arm:** its minimum-gain "
            f"LMI returns ||k|| = {paper['fast_gain_norm']:.1g}: the identified arm's fast "
            "subsystem (modal damping 0.044, softer links) already meets the LMI's decay, so "
            "the composite is rigid-only there. A design that only works on the datasheet "
            "arm's light damping.")
    if coulomb and coulomb["error"]:
        lines.append(
            "- **Coulomb friction does not belong in the design model:** designed on the "
            "identified arm with its Coulomb friction, the digital composite diverges. At "
            "rest the smoothed friction linearises to F / v_s (hundreds of N m s/rad), so "
            "every design made on the rest linearisation treats the joints as locked. "
            "Designed without it (the friction left to the plant) the digital laws hold.")
    smooth = rows.get("digital composite, designed on the identified arm without Coulomb "
                      "friction")
    if coulomb and not coulomb["error"] and smooth and not smooth["error"]:
        worse, fine = coulomb["metrics"], smooth["metrics"]
        lines.append(
            "- **Coulomb friction does not belong in the design model:** designed on the "
            "identified arm with its Coulomb friction, the digital composite leaves "
            f"{_pair(worse['rms_tip_deflection_m'], 1e3)} mm tip RMS and "
            f"{_pair(worse['max_abs_error_after_2s_rad'])} rad joint errors after 2 s, "
            f"against {_pair(fine['rms_tip_deflection_m'], 1e3)} mm and "
            f"{_pair(fine['max_abs_error_after_2s_rad'])} rad designed without it. At rest "
            "the smoothed friction linearises to F / v_s (hundreds of N m s/rad), so every "
            "design made on the rest linearisation treats the joints as locked.")
    lines.append("")
    return "\n".join(lines)


# -- a design for one's own arm ------------------------------------------------------------

DESIGN_CONTROLLERS = ("composite", "rigid_only", "pole_placement", "lqr")
"""What `design_report` designs by default: the digital composite and its baselines."""

DESIGN_FIGURE = "fig_design_square_waves"
"""`design_report`'s figure: each design's predicted response to the rig's square waves."""

DESIGN_AT = (math.pi / 4, math.pi / 6)
"""Where `design_report` linearises the sampled loops (the paper's final configuration)."""


def design_report(out, params=None, *, sample_time=DIGITAL_SAMPLE_TIME, feedback="state",
                  delay=False, controllers=DESIGN_CONTROLLERS, window=None, markdown=None,
                  force=False, progress=print):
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
        controller), ``design.json``, ``design_report.md`` and `DESIGN_FIGURE` ``.png``.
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
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .closedloop import simulate
    from .rig import LoggedReference, design_params, load_run, quanser_lqr, sensor_run_metrics
    from .sensors import Sensors

    say = progress or (lambda text: None)
    params = TLFMParams() if params is None else params
    if not isinstance(params, TLFMParams):
        raise ValueError(f"params must be a TLFMParams, got {type(params).__name__}")
    ts = float(check_real("sample_time", sample_time))
    if not ts > 0:
        raise ValueError(f"sample_time must be positive, got {sample_time!r}")
    if feedback not in ("state", "output"):
        raise ValueError(f"feedback must be 'state' or 'output', got {feedback!r}")
    delay = check_bool("delay", delay)
    if delay and feedback == "output":
        raise ValueError("delay=True is for state feedback: the output-feedback "
                         "controller's estimator would need the delayed torque too")
    controllers = tuple(controllers)
    if not controllers:
        raise ValueError("controllers must name at least one controller")
    for c in controllers:
        controller_spec(c)
    run = load_run("quanser_2dsfl_fsf")
    length = LoggedReference(run).duration
    window = length if window is None else check_real("window", window)
    if not 0 < window <= length:
        raise ValueError(f"window must be in (0, {length:g}] s, the logged run's length, "
                         f"got {window!r}")
    outputs = _Outputs(out, markdown, force, names=["design.json", "gains.json",
                                                    "design_report.md",
                                                    f"{DESIGN_FIGURE}.png"],
                       command="tlfmctl design")
    T = math.floor(window / ts + 1e-9) * ts
    design, plant = TLFM(design_params(params)), TLFM(params)
    output = feedback == "output"
    scene = dict(arm=design, plant=plant, T=T, output_dt=ts,
                 trajectory=LoggedReference(run), disturbance=False, theta0=(0.0, 0.0),
                 saturate="current")
    result = {"sample_time_s": ts, "feedback": feedback, "designed_for_delay": delay,
              "window_s": T, "linearised_at_rad": list(DESIGN_AT),
              "arm": {f: getattr(params, f) for f in (
                  "payload_mass", "flexural_rigidity", "modal_damping", "joint_damping",
                  "joint_coulomb", "torque_limit")},
              "designs": {}, "runs": {}}
    gains_file, runs = {}, {}
    for c in controllers:
        start = time.perf_counter()
        try:
            g = design_gains(design, c, sample_time=ts, delay=delay)
        except LMISolverError as error:
            result["designs"][c] = {"error": str(error)}
            say(f"{c}: no design at T = {ts:g} s: {error}")
            continue
        gains_file[c] = g.to_dict()
        loop = dict(controller=c, sample_time=ts, feedback=feedback)
        margins = loop_margins(sampled_loop_at_plant_input(design, g, DESIGN_AT, **loop))
        row = {"design_seconds": time.perf_counter() - start,
               "fast_gain_norm": 0.0 if g.k is None else float(np.linalg.norm(g.k, 2)),
               "reaching": None if g.reaching is None else list(g.reaching),
               "spectral_radius": float(np.abs(linearize_sampled_loop(
                   design, g, DESIGN_AT, **loop).poles()).max()),
               "disk_margin": margins.disk_margin.tolist(),
               "gain_margin": margins.gain_margin.tolist(),
               "phase_margin_deg": margins.phase_margin.tolist()}
        if not output:
            row["spectral_radius_one_sample_late"] = float(np.abs(linearize_sampled_loop(
                design, g, DESIGN_AT, delay=True, **loop).poles()).max())
        result["designs"][c] = row
        try:
            runs[c] = simulate(c, gains=g, sample_time=ts, delay=delay,
                               sensors=Sensors() if output else None, **scene)
        except SimulationDiverged as error:
            result["runs"][c] = {"error": str(error)}
        say(f"designed and ran {c} in {time.perf_counter() - start:5.1f} s")
    start = time.perf_counter()
    label = "Quanser's LQR (rig's sensors)"
    try:
        runs[label] = simulate(quanser_lqr(params, sample_time=ts), sensors=Sensors(),
                               **scene)
    except SimulationDiverged as error:
        result["runs"][label] = {"error": str(error)}
    say(f"ran {label} in {time.perf_counter() - start:5.1f} s")
    for name, r in runs.items():      # the sensor study's metrics of a square-wave run
        result["runs"][name] = sensor_run_metrics(r, plant, square=True)
    outputs.write_json("gains.json", {
        "tlfmctl_version": __version__, "sample_time_s": ts, "feedback": feedback,
        "designed_for_delay": delay,
        "design_model": "rig.design_params(params): Coulomb friction left out",
        "params": dataclasses.asdict(params), "gains": gains_file})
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
    path = outputs.path(f"{DESIGN_FIGURE}.png")
    fig.savefig(path, dpi=90)
    plt.close(fig)
    outputs.wrote(path)
    outputs.write_json("design.json", result)
    path = outputs.write_report("design_report.md", lambda prefix: design_markdown(
        result, image_prefix=prefix), markdown)
    outputs.close()
    say(f"wrote {path}")
    return result


def design_markdown(result, image_prefix=""):
    """The report page of `design_report`'s result."""
    ts = result["sample_time_s"]
    lines = [f"# Digital designs at T = {1e3 * ts:g} ms ({result['feedback']} feedback"
             + (", designed for one sample of delay" if result["designed_for_delay"]
                else "") + ")", "",
             "Each controller designed on the arm's controller model (Coulomb friction left "
             "out: `rig.design_params`) and run on the arm itself, friction included, on "
             f"the first {result['window_s']:.3g} s of the shipped run's square waves, from "
             "rest, the drives' currents saturated. Gains: `gains.json` "
             "(`Gains.from_dict`). Margins: the sampled loop linearised at theta = "
             f"({result['linearised_at_rad'][0]:.3g}, {result['linearised_at_rad'][1]:.3g})"
             " rad, broken at each joint's torque, the other closed "
             "(`analysis.loop_margins`); disk: balanced disk margin, 0 when unstable.", "",
             "| design | largest abs(z) | one sample late | disk margin | gain margin | "
             "phase margin (deg) | q (1/s) | fast gain norm |", "|---|---|---|---|---|---|---|---|"]
    for name, d in result["designs"].items():
        if "error" in d:
            lines.append(f"| {name} | no design: {d['error']} | | | | | | |")
            continue
        late = d.get("spectral_radius_one_sample_late")
        q = "-" if d["reaching"] is None else f"{d['reaching'][0]:.3g}"
        lines.append(
            f"| {name} | {d['spectral_radius']:.4g} | "
            f"{'-' if late is None else f'{late:.4g}'} | {_pair(d['disk_margin'])} | "
            f"{_pair(d['gain_margin'])} | {_pair(d['phase_margin_deg'], fmt='{:.1f}')} | "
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
        lines.append(f"| {name} | {_pair(r['max_settling_s'])} | "
                     f"{_pair(r['tip_rms_m'], 1e3)} | {_pair(r['error_after_2s_rad'])} | "
                     + ("-" if limit is None else
                        " / ".join(f"{100 * v:.2g} %" for v in limit))
                     + f" | {_pair(r['rate_rms_still_rad_s'])} |")
    lines += ["", f"![square waves]({image_prefix}{DESIGN_FIGURE}.png)", ""]
    return "\n".join(lines)
