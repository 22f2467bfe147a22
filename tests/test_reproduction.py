"""The reproduction: metrics from known signals, and the files `tlfmctl reproduce` writes."""

import json
import os
from pathlib import Path

import control as ct
import numpy as np
import pytest

from tlfmctl import TLFM, simulate
from tlfmctl.closedloop import design_gains
from tlfmctl.studies import (METRIC_FIELDS, MISMATCH_CASES, fast_design_family, run_metrics,
                             spillover_study)
from tlfmctl.cli import main
from tlfmctl.reproduction import reproduce
from tlfmctl.reproduction.report import _spillover_section

QUICK = dict(tradeoff=False, mismatch=False, spillover=False, monte_carlo_draws=0,
             digital=False, rig_sensors=False)


def _fake_response():
    t = np.linspace(0.0, 4.0, 4001)
    e = 0.1 * np.exp(-t)                        # |e| >= 0.01 until t = ln 10
    theta_d = np.stack([np.ones_like(t), np.zeros_like(t)])
    theta = theta_d + np.stack([e, -e])
    tau = np.stack([np.where(t < 0.01, -50.0, np.sin(t)), 0.5 * np.ones_like(t)])
    tip = np.stack([1e-3 * np.exp(-t), -2e-3 * np.exp(-2 * t)])
    outputs = np.concatenate([theta, theta_d, tau, tip])
    labels = ["theta[0]", "theta[1]", "theta_d[0]", "theta_d[1]", "tau[0]", "tau[1]",
              "tip[0]", "tip[1]"]
    return ct.TimeResponseData(t, outputs, output_labels=labels, issiso=False)


def test_run_metrics_on_known_signals():
    m = run_metrics(_fake_response())
    assert set(m) == set(METRIC_FIELDS)
    assert m["settling_time_s"] == pytest.approx([np.log(10)] * 2, abs=1e-3)
    assert m["max_abs_error_after_2s_rad"] == pytest.approx([0.1 * np.exp(-2)] * 2, rel=1e-3)
    assert m["torque_min_Nm"][0] == -50.0 and m["torque_max_Nm"][1] == 0.5
    assert m["max_abs_torque_after_20ms_Nm"][0] == pytest.approx(np.sin(np.pi / 2), abs=1e-6)
    assert m["time_over_torque_limit_s"][0] == pytest.approx(0.01, abs=2e-3)
    assert m["time_over_torque_limit_s"][1] == 0.0          # 0.5 < 1.04
    assert m["max_abs_tip_deflection_after_2s_m"] == pytest.approx(
        [1e-3 * np.exp(-2), 2e-3 * np.exp(-4)], rel=1e-3)


COMMITTED = Path(__file__).parent.parent / "docs" / "reproduction" / "metrics.json"

HEADLINE_TOLERANCES = {
    # rigid-only has no fast gain: what moves between machines is Radau's path (rtol
    # 2e-4) under another BLAS, far below these
    "rigid_only": {"settling_time_s": 0.005, "max_abs_error_after_2s_rad": 0.01,
                   "max_abs_tip_deflection_after_2s_m": 0.01, "rms_tip_deflection_m": 0.01,
                   "rms_torque_Nm": 0.01},
    # the composite's fast gain is the LMI-SFC refined on the whole loop, unique to 1e-7
    # (issue 19; the LMI gain alone moved by up to 23 % between machines, and these were
    # 0.02 s, 25, 10, 5, 5 and 30 % for it): its norm to the 1e-4, the runs
    # within twice rigid-only's room for Radau's path
    "composite": {"settling_time_s": 0.01, "max_abs_error_after_2s_rad": 0.02,
                  "max_abs_tip_deflection_after_2s_m": 0.02, "rms_tip_deflection_m": 0.02,
                  "rms_torque_Nm": 0.02, "fast_gain_norm": 1e-4},
}
"""Relative tolerances of a fresh run's headline metrics against the committed
docs/reproduction/metrics.json (settling time: absolute, in s)."""


def _agrees_with_the_committed_headline(fresh):
    """The paper runs of a fresh `reproduce` against the committed metrics.json."""
    committed = json.loads(COMMITTED.read_text())
    wrong = []
    for controller, fields in HEADLINE_TOLERANCES.items():
        for field, tol in fields.items():
            new = np.atleast_1d(fresh["runs"][controller][field])
            old = np.atleast_1d(committed["runs"][controller][field])
            if field == "settling_time_s":
                ok = np.all(np.abs(new - old) <= tol)
            else:
                ok = np.all(np.abs(new - old) <= tol * np.abs(old))
            if not ok:
                wrong.append(f"{controller} {field}: fresh {new.tolist()}, committed "
                             f"{old.tolist()} (tolerance {tol:g})")
    assert not wrong, "\n".join(wrong)


def test_the_headline_check_passes_the_committed_numbers_and_fails_a_moved_one():
    committed = json.loads(COMMITTED.read_text())
    _agrees_with_the_committed_headline(committed)
    for controller, fields in HEADLINE_TOLERANCES.items():
        for field, tol in fields.items():
            moved = json.loads(COMMITTED.read_text())
            value = np.array(moved["runs"][controller][field], dtype=float)
            moved["runs"][controller][field] = (value + 2 * tol if field == "settling_time_s"
                                                else value * (1 + 2 * tol)).tolist()
            with pytest.raises(AssertionError, match=f"{controller} {field}"):
                _agrees_with_the_committed_headline(moved)


@pytest.mark.slow
def test_reproduce_writes_metrics_figures_and_report(tmp_path):
    out = tmp_path / "rep"
    md = tmp_path / "copy.md"
    # the trade-off over two designs (its physics: tests/test_studies.py; the full
    # family of 13 is what `tlfmctl reproduce` maps)
    family = {**fast_design_family(TLFM(), decays=(0.2,), bounded_decays=(), hinf_weights=()),
              "none": np.zeros((2, 8))}
    # model mismatch on two of its cases (each controller on each: tests/test_mismatch.py)
    cases = {k: MISMATCH_CASES[k] for k in ("nominal", "payload 0.5 kg, unknown")}
    metrics = reproduce(str(out), controllers=("composite", "rigid_only"), markdown=str(md),
                        progress=None, spillover=False, monte_carlo_draws=2,
                        rig_sensors=False, tradeoff=family, mismatch=cases)   # sensors: below
    on_disk = json.loads((out / "metrics.json").read_text())
    for key in ("epsilon", "lambda", "k", "fast_closed_loop_poles", "runs"):
        assert key in on_disk
    assert np.array(on_disk["lambda"]).shape == (2, 2)
    assert np.array(on_disk["k"]).shape == (2, 8)
    assert np.array(on_disk["fast_closed_loop_poles"]).shape == (8, 2)
    assert set(on_disk["runs"]) == {"composite", "rigid_only"}
    for field in METRIC_FIELDS:
        assert len(on_disk["runs"]["composite"][field]) == 2
    figures = sorted(f for f in os.listdir(out) if f.endswith(".png"))
    assert len(figures) == 14 and figures[0].startswith("fig10")
    assert "fig9_fast_design_tradeoff.png" in figures
    assert {"fig10_model_mismatch.png", "fig12_monte_carlo.png"} <= set(figures)
    report = (out / "report.md").read_text()
    # the trade-off: every design of the family in the table, its verdict from the numbers
    trade = on_disk["fast_design_tradeoff"]
    assert "## Can the paper's claims be met?" in report
    assert [row["name"] for row in trade["designs"]] == list(family)
    for row in trade["designs"]:
        assert f"| {row['name']} |" in report
        if not row["error"]:
            assert row["meets_claims"] == all(
                t <= c for t, c in zip(row["tip_after_m"], trade["claims_m"]))
    best = trade["best"]
    assert (f"**Best within the limits:** {best}" if best else
            "No design stays within the rig's torque limits") in report
    assert "| tip deflection after 2 s, link 2 | within 0.005 mm |" in report
    assert "(rep/fig4_tip_deflection.png)" in md.read_text()
    assert metrics["runs"]["composite"] == on_disk["runs"]["composite"]
    _agrees_with_the_committed_headline(on_disk)
    # the report's numbers are the metrics' (0.1 hard-coded "-1e5 1/s" and "1e-8")
    assert f"{on_disk['composite_loop_fastest_pole_real_time']:.3g} 1/s" in report
    check = on_disk["integration_check"]
    assert f"{check['max_abs_joint_difference_rad']:.2g} rad" in report
    assert 0 < check["max_abs_joint_difference_rad"] < 1e-6   # simulate's stated accuracy
    assert "-1e5" not in report
    # model mismatch: each controller on each case, the table's rows from the metrics
    mm = on_disk["model_mismatch"]
    assert "## Model mismatch" in report
    assert list(mm["cases"]) == list(cases) and len(mm["runs"]) == 2 * len(cases)
    for row in mm["runs"]:
        tip = row["metrics"]["max_abs_tip_deflection_after_2s_m"]
        assert (f"| {row['controller']} | {row['case']} | {1e3 * tip[0]:.3g}, "
                f"{1e3 * tip[1]:.3g} |") in report
    heavy = {r["controller"]: r for r in mm["runs"] if r["case"] == "payload 0.5 kg, unknown"}
    nominal = on_disk["runs"]["composite"]["max_abs_tip_deflection_after_2s_m"]
    assert max(heavy["composite"]["metrics"]["max_abs_tip_deflection_after_2s_m"]) > max(nominal)
    # Monte Carlo: the stable fraction and the worst draw, as computed
    mc = on_disk["monte_carlo"]
    assert mc["draws"] == 2 and f"**{100 * mc['stable_fraction']:.0f} %** of 2 draws" in report
    assert f"- **Worst draw** (#{mc['worst']['index']})" in report
    # digital: the paper's design unstable sampled at 2 ms, the digital composite stable,
    # each row's numbers in the table
    dg = {r["label"]: r for r in on_disk["digital"]["runs"]}
    assert dg["paper's design, sampled"]["spectral_radius"] > 1
    assert dg["digital composite"]["spectral_radius"] < 1
    assert dg["paper's design, sampled"]["max_stable_sample_time_s"] < 1e-4
    assert "## Digital control at 500 Hz" in report
    for label, r in dg.items():
        assert f"| {label} | {r['spectral_radius']:.4g} |" in report
    assert {"fig13_digital_joint_tracking.png", "fig16_sampled_poles.png"} <= set(figures)
    # a second run into the same folder may replace every file it wrote (its manifest
    # holds their checksums: the check a second reproduce makes before any work), and
    # not one the user changed since
    from tlfmctl.reproduction.outputs import Outputs

    Outputs(str(out), str(md), force=False)
    (out / "report.md").write_text(report + "my own notes")
    with pytest.raises(FileExistsError, match="report.md, which it did not write"):
        Outputs(str(out), str(md), force=False)


def test_reproduce_never_overwrites_a_users_file(tmp_path):
    """0.1 silently replaced a user's report.md, metrics.json and fig*.png in DIR. Now it
    refuses before any simulation, and --force says yes."""
    import time

    (tmp_path / "report.md").write_text("my own notes")
    start = time.perf_counter()
    with pytest.raises(FileExistsError, match="report.md, which it did not write"):
        reproduce(str(tmp_path), controllers=("composite",), progress=None, **QUICK)
    assert time.perf_counter() - start < 5.0   # checked first, not after the runs (~20 s)
    assert (tmp_path / "report.md").read_text() == "my own notes"


@pytest.mark.parametrize("content", ["my own notes", '{"files": {}}', "[1, 2]"])
def test_reproduce_never_replaces_a_users_file_named_like_its_manifest(tmp_path, content):
    # issue 20 (BAD): a file of the user's named .tlfmctl-reproduce.json was replaced
    # without --force (anything but a manifest of ours read as "no manifest")
    from tlfmctl.reproduction import MANIFEST

    (tmp_path / MANIFEST).write_text(content)
    with pytest.raises(FileExistsError, match="not a manifest it wrote"):
        reproduce(str(tmp_path), controllers=("composite",), progress=None, **QUICK)
    assert (tmp_path / MANIFEST).read_text() == content


def test_cli_reports_file_errors_as_messages_not_tracebacks(tmp_path, capsys):
    (tmp_path / "metrics.json").write_text("{}")
    with pytest.raises(SystemExit) as caught:
        main(["reproduce", "--out", str(tmp_path)])
    assert caught.value.code == 2
    err = capsys.readouterr().err
    assert err.startswith("tlfmctl reproduce: error: reproduce would overwrite")
    assert "--force" in err and "Traceback" not in err
    not_a_folder = tmp_path / "metrics.json"
    with pytest.raises(SystemExit):
        main(["reproduce", "--out", str(not_a_folder)])
    assert "is not a folder" in capsys.readouterr().err


def test_cli_info_prints_frequencies(capsys):
    assert main(["info"]) == 0
    text = capsys.readouterr().out
    assert "joints clamped" in text and "2.671" in text


@pytest.mark.slow
def test_spillover_section_says_what_the_study_found():
    """The report's spillover words follow the numbers: a design destabilised only in
    its run is called so, with the sensing that fixes it."""
    from tlfmctl import TLFM
    from tlfmctl.closedloop import design_gains
    from tlfmctl.controllers import modal_map

    arm = TLFM()
    sensing = (None, (0.25, 0.5))
    lmi_gain = design_gains(arm).results["k"].gain     # the refined default holds here
    res = spillover_study(arm, {"min-gain decay 0.2": lmi_gain}, plant_modes=(2, 3),
                          sensor_points=sensing, theta2=[0.0], T=2.1)
    entry = {"theta2_deg": [0.0], "cases": res.rows(), "modal_maps_3_modes": {
        label: modal_map(arm, TLFM(n_modes=3), p).tolist()
        for label, p in zip(res.sensing, sensing)}}
    text = "\n".join(_spillover_section(entry, ""))
    assert "**min-gain decay 0.2 is destabilised by spillover** when the deflections are " \
           "sensed at points 0.25, 0.5 on plants with 3 modes per link: linearised at " \
           "rest the loop is stable" in text
    assert "**What fixes it: sensing.** With the deflections sensed whole field" in text
    assert "| min-gain decay 0.2 | points 0.25, 0.5 | " in text and "**diverges** at t = " in text
    # a loop unstable at rest is not called stable at rest: the section said
    # "linearised at rest the loop is stable (max Re 1.25 1/s)" of such a case (met
    # with a fast gain of norm 16.6 through points 0.25, 0.5 on the 3-mode plant)
    cases = [dict(c) for c in entry["cases"]]
    for c in cases:
        if not c["stable"]:
            c["max_real"] = 1.25
    text = "\n".join(_spillover_section({**entry, "cases": cases}, ""))
    assert "its loop linearised at rest is already unstable (max Re 1.25 1/s)" in text
    assert "linearised at rest the loop is stable" not in text


def test_design_command_writes_gains_margins_and_predicted_runs(tmp_path, capsys):
    """``tlfmctl design`` for an arm from a file (issue 23): the gains in gains.json are
    the design's (the sampled loop rebuilt from the file has the radius the report
    states, and a run with them the report's numbers), the report's rows are
    design.json's, its files are its own, and bad options say which."""
    from tlfmctl.closedloop import linearize_sampled_loop
    from tlfmctl.registry import Gains
    from tlfmctl.reproduction import DESIGN_AT
    from tlfmctl.rig import LoggedReference, design_params, identified_params, load_run

    arm_file = identified_params().to_file(tmp_path / "arm.json")
    out = tmp_path / "design"
    argv = ["design", "--params", str(arm_file), "--out", str(out), "--controllers",
            "rigid_only", "--integral", "--sample-time", "0.004", "--window", "2"]
    assert main(argv) == 0
    result = json.loads((out / "design.json").read_text())
    saved = json.loads((out / "gains.json").read_text())
    gains = Gains.from_dict(saved["gains"]["rigid_only"])
    assert gains.sample_time == 0.004 and saved["params"]["joint_coulomb"] == list(
        identified_params().joint_coulomb)
    # with --integral, integral action: lambda_I = lambda^2 / 4, a state of the law
    np.testing.assert_allclose(gains.integral, gains.lam @ gains.lam / 4, rtol=1e-12)
    assert result["integral"] and saved["integral"] and result["disk_margin"] is None
    design = TLFM(design_params(identified_params()))
    radius = np.abs(linearize_sampled_loop(design, gains, DESIGN_AT, controller="rigid_only",
                                           sample_time=0.004).poles()).max()
    row = result["designs"]["rigid_only"]
    assert radius == pytest.approx(row["spectral_radius"], rel=1e-12) and radius < 1
    # its delay margin: whole samples as analysis.delay_margin counts them on the loop
    # broken at the torques, and the part of a sample beyond them
    from tlfmctl.analysis import delay_margin
    from tlfmctl.closedloop import sampled_loop_at_plant_input
    whole = delay_margin(sampled_loop_at_plant_input(
        design, gains, DESIGN_AT, controller="rigid_only", sample_time=0.004)).samples
    assert row["delay_margin_samples"] == whole >= 0
    assert whole * 0.004 < row["delay_margin_s"] <= (whole + 1) * 0.004
    again = simulate("rigid_only", arm=design, plant=TLFM(identified_params()), gains=gains,
                     sample_time=0.004, T=2.0, output_dt=0.004,
                     trajectory=LoggedReference(load_run("quanser_2dsfl_fsf")),
                     disturbance=False, theta0=(0.0, 0.0), saturate="current")
    tip = np.sqrt(np.mean(np.asarray(again.outputs["tip[0]"])**2))
    run = result["runs"]["rigid_only"]
    assert tip == pytest.approx(run["tip_rms_m"][0], rel=1e-9)
    assert set(result["runs"]) == {"rigid_only", "Quanser's LQR (rig's sensors)"}
    report = (out / "design_report.md").read_text()
    assert f"| rigid_only | {row['spectral_radius']:.4g} |" in report
    assert f"| {1e3 * row['delay_margin_s']:.3g} ({whole}) |" in report
    assert "fig_design_square_waves.png" in report and (out / "fig_design_square_waves.png"
                                                        ).exists()
    # the design as C, the same text the file's gains give
    from tlfmctl.export import controller_c_code
    assert row["c_code"] == ["tlfm_rigid_only.h", "tlfm_rigid_only.c"]
    assert [(out / name).read_text() for name in row["c_code"]] == list(
        controller_c_code(design, "rigid_only", 0.004, gains))
    # its own files again: fine; a file of the user's: refused, exit 2, untouched
    assert main(argv) == 0
    (out / "design_report.md").write_text("my notes")
    with pytest.raises(SystemExit) as stop:
        main(argv)
    assert stop.value.code == 2 and (out / "design_report.md").read_text() == "my notes"
    assert "which it did not write" in capsys.readouterr().err
    for bad, words in ((["--feedback", "output", "--delay"], "delay=True is for state"),
                       (["--window", "30"], "window must be in (0, 19.436] s"),
                       (["--disk-margin", "3"], "disk_margin must be in")):
        with pytest.raises(SystemExit):
            main(argv[:-2] + bad + ["--force"])
        assert words in capsys.readouterr().err
