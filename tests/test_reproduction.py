"""The reproduction: metrics from known signals, and the files `tlfmctl reproduce` writes."""

import json
import os

import control as ct
import numpy as np
import pytest

from tlfmctl.studies import METRIC_FIELDS, run_metrics
from tlfmctl.cli import main
from tlfmctl.reproduction import reproduce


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


@pytest.mark.slow
def test_reproduce_writes_metrics_figures_and_report(tmp_path):
    out = tmp_path / "rep"
    md = tmp_path / "copy.md"
    metrics = reproduce(str(out), controllers=("composite", "rigid_only"), markdown=str(md),
                        progress=None)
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
    assert len(figures) == 8 and figures[0].startswith("fig2")
    assert figures[-1] == "fig9_fast_design_tradeoff.png"
    report = (out / "report.md").read_text()
    # the trade-off: every design of the family in the table, its verdict from the numbers
    trade = on_disk["fast_design_tradeoff"]
    assert "## Can the paper's claims be met?" in report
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
    # the report's numbers are the metrics' (0.1 hard-coded "-1e5 1/s" and "1e-8")
    assert f"{on_disk['composite_loop_fastest_pole_real_time']:.3g} 1/s" in report
    check = on_disk["integration_check"]
    assert f"{check['max_abs_joint_difference_rad']:.2g} rad" in report
    assert 0 < check["max_abs_joint_difference_rad"] < 1e-6   # simulate's stated accuracy
    assert "-1e5" not in report
    # a second run into the same folder replaces only its own files
    reproduce(str(out), controllers=("composite",), progress=None, tradeoff=False)
    assert set(json.loads((out / "metrics.json").read_text())["runs"]) == {"composite"}


def test_reproduce_never_overwrites_a_users_file(tmp_path):
    """0.1 silently replaced a user's report.md, metrics.json and fig*.png in DIR. Now it
    refuses before any simulation, and --force says yes."""
    import time

    (tmp_path / "report.md").write_text("my own notes")
    start = time.perf_counter()
    with pytest.raises(FileExistsError, match="report.md, which it did not write"):
        reproduce(str(tmp_path), controllers=("composite",), progress=None, tradeoff=False)
    assert time.perf_counter() - start < 5.0   # checked first, not after the runs (~20 s)
    assert (tmp_path / "report.md").read_text() == "my own notes"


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
