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

import hashlib
import json
import os
import time

import numpy as np

from . import __version__
from .closedloop import design_gains, linearize_loop, simulate
from .model import TLFM
from .params import TLFMParams, check_bool
from .perturbation import epsilon, fast_matrices
from .plots import FIGURES
from .registry import (CONTROLLERS, FAST_DAMPING, FAST_DECAY, PAPER_ALPHA, PAPER_RHO,
                       fast_design_grid)
from .studies import (METRIC_FIELDS, PAPER_TIP_CLAIMS, fast_design_tradeoff,
                      initial_fast_state, run_metrics)

__all__ = ["PAPER_CLAIMS", "PAPER_K", "MANIFEST", "INTEGRATION_CHECK", "reproduce",
           "report_markdown"]

MANIFEST = ".tlfmctl-reproduce.json"
"""File in the output folder listing what `reproduce` wrote there, with SHA-256 hashes."""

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

    def __init__(self, out, markdown, force):
        self.out = os.path.abspath(out)
        if os.path.exists(self.out) and not os.path.isdir(self.out):
            raise NotADirectoryError(f"out={out!r} exists and is not a folder")
        os.makedirs(self.out, exist_ok=True)
        if not os.access(self.out, os.W_OK):
            raise PermissionError(f"out={out!r} is not writable")
        self.manifest_path = os.path.join(self.out, MANIFEST)
        self.written = {}
        try:
            with open(self.manifest_path) as fh:
                self.known = json.load(fh).get("files", {})
        except (OSError, ValueError, AttributeError):
            self.known = {}
        targets = (["metrics.json", "report.md"] + [f"{stem}.png" for stem in FIGURES]
                   + [f"{TRADEOFF_FIGURE}.png"])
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
                    f"reproduce would overwrite {', '.join(foreign)}, which it did not "
                    "write (or which changed since): choose another folder, or pass "
                    "force=True (tlfmctl reproduce --force)")

    def _key(self, path):
        return os.path.relpath(path, self.out)

    def path(self, name):
        return os.path.join(self.out, name)

    def wrote(self, path):
        self.written[self._key(os.path.abspath(path))] = _sha256(path)

    def close(self):
        files = dict(self.known)
        files.update(self.written)
        with open(self.manifest_path, "w") as fh:
            json.dump({"tlfmctl_version": __version__, "files": files}, fh, indent=1)


TRADEOFF_FIGURE = "fig9_fast_design_tradeoff"
"""Stem of the trade-off figure (`tlfmctl.studies.tradeoff_plot`)."""


def reproduce(out, params=None, controllers=tuple(CONTROLLERS), markdown=None,
              progress=print, force=False, tradeoff=True):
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
        Called with a line of text after each step.
    force : bool
        Overwrite files in `out` (and `markdown`) that `reproduce` did not write.
    tradeoff : bool
        Also map tip vibration against peak torque over the fast designs of
        `tlfmctl.studies.fast_design_family` (about 30 s): a report section, a table and
        ``fig9_fast_design_tradeoff.png``.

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
    >>> metrics = reproduce(out, controllers=("composite",), progress=None, tradeoff=False)
    >>> sorted(f for f in os.listdir(out) if not f.endswith(".png"))
    ['.tlfmctl-reproduce.json', 'metrics.json', 'report.md']
    >>> _ = reproduce(out, controllers=("composite",), progress=None,
    ...               tradeoff=False)  # its own files: fine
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
    tradeoff = check_bool("tradeoff", tradeoff)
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
        trade = fast_design_tradeoff(arm)
        metrics["fast_design_tradeoff"] = {
            "claims_m": trade.claims.tolist(), "torque_limits_Nm": trade.limits.tolist(),
            "after_s": trade.after, "best": None if trade.best is None
            else trade.names[trade.best], "designs": trade.rows(),
            "initial_fast_state": initial_fast_state(arm).tolist()}
        say(f"mapped {len(trade.names)} fast designs in {time.perf_counter() - start:5.1f} s")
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
        cplt = trade.plot()
        path = outputs.path(f"{TRADEOFF_FIGURE}.png")
        cplt.figure.savefig(path, dpi=110, bbox_inches="tight")
        outputs.wrote(path)
        plt.close(cplt.figure)
    say(f"wrote {len(FIGURES) + (trade is not None)} figures to {out}")
    path = outputs.path("report.md")
    with open(path, "w") as fh:
        fh.write(report_markdown(metrics, image_prefix=""))
    outputs.wrote(path)
    if markdown is not None:
        prefix = os.path.relpath(outputs.out, os.path.dirname(os.path.abspath(markdown)))
        with open(markdown, "w") as fh:
            fh.write(report_markdown(metrics, image_prefix=prefix.rstrip("/") + "/"))
        outputs.wrote(markdown)
    outputs.close()
    say(f"wrote {path}")
    return metrics


def _time_within(response, bounds):
    """For each link, the time after which |tip_i| stays within bounds[i] (s)."""
    out = []
    for i, bound in enumerate(bounds):
        tip = np.abs(np.asarray(response.outputs[f"tip[{i}]"]))
        outside = np.nonzero(tip > bound)[0]
        out.append(float(response.time[outside[-1]]) if outside.size else 0.0)
    return out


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
