"""The rig: the shipped run, Quanser's loop rebuilt from its own logs, replay on the model
and identification."""

import math

import numpy as np
import pytest

from tlfmctl.params import GAUGE_NOISE_RMS, IDENTIFIED_PARAMS, TLFMParams
from tlfmctl.rig import (COLUMNS, DEFAULT_FIT, FIT_COLUMNS, FIT_PARAMETERS, QUANSER_GAUGE_FILTER,
                         LoggedReference, RigRun,
                         apply_parameters, design_params, fit, gauge_noise_rms,
                         identified_params, load_run, quanser_lqr, raw_gauge, replay,
                         sensor_study)
from tlfmctl.sensors import encoder_resolution

RUN = load_run("quanser_2dsfl_fsf")
READINGS = FIT_COLUMNS[:4]   # the joints and the gauges, not the commanded currents


def test_the_shipped_run_loads_with_its_columns_and_notice():
    assert list(RUN.data) == list(COLUMNS) and len(RUN.t) == 9719
    assert RUN.sample_time == 0.002 and RUN.t[-1] == pytest.approx(19.436)
    assert RUN["theta1_ref_deg"].max() == 25.0 and RUN["theta2_ref_deg"].max() == 10.0
    from pathlib import Path
    import tlfmctl
    notice = (Path(tlfmctl.__file__).parent / "data" / "NOTICE.md").read_text()
    assert "MIT License" in notice and "48ab0ce6a1b3038e971dec828005c72e90a12e5a" in notice
    # the encoders are whole counts: the log is the rig's, not a smoothed copy
    for i, res in zip((1, 2), encoder_resolution()):
        counts = np.radians(RUN[f"theta{i}_deg"]) / res
        assert np.abs(counts - np.round(counts)).max() < 1e-4


def _inverse_gauge_filter(y, ts):
    """The input of the forward-Euler low-pass of QUANSER_GAUGE_FILTER that produced y
    (the logged deflection), from y alone: yd(k) = (y(k+1) - y(k)) / T and
    u(k) = y(k) + ((yd(k+1) - yd(k)) / T + 2 z w yd(k)) / w^2, for k <= N - 3."""
    w, z = 2 * math.pi * QUANSER_GAUGE_FILTER[0], QUANSER_GAUGE_FILTER[1]
    yd = np.diff(y) / ts
    return y[:-2] + ((yd[1:] - yd[:-1]) / ts + 2 * z * w * yd[:-1]) / w**2


def test_quanser_lqr_rebuilds_the_logged_current_commands():
    """The controller, stepped on the run's logged encoder angles (snapped to whole counts:
    the CSV keeps 10 significant digits) and on the gauge signal that the logged
    deflection implies, gives the logged commands. Tolerance 2e-8 A: the CSV's rounding of
    the reference (5e-9 deg x 15.8 A/rad) and of the deflection (through the filters'
    differences) is about 6e-9 A; a gain off in its sixth digit is 5e-5 A."""
    ts = RUN.sample_time
    lqr = quanser_lqr()
    res = encoder_resolution()
    theta = np.stack([res[i] * np.round(np.radians(RUN[f"theta{i + 1}_deg"]) / res[i])
                      for i in range(2)])
    gauge = np.stack([_inverse_gauge_filter(np.radians(RUN[f"defl{i}_deg"]), ts)
                      for i in (1, 2)])
    refs = np.radians(np.stack([RUN["theta1_ref_deg"], RUN["theta2_ref_deg"]]))
    x = np.zeros(lqr.nstates)
    got = []
    for k in range(gauge.shape[1]):
        u = np.concatenate([theta[:, k], gauge[:, k], refs[:, k]])
        got.append(lqr.output(k * ts, x, u)[:2])
        x = lqr.dynamics(k * ts, x, u)
    got = np.array(got).T
    logged = np.stack([RUN["current1_cmd_A"], RUN["current2_cmd_A"]])[:, :got.shape[1]]
    assert np.abs(got - logged).max() < 2e-8
    assert np.abs(logged).max() > 0.5   # the run drives the joints
    # and the deflection the controller fed back is the logged one
    assert np.abs(np.degrees(x[4:6]) - [RUN["defl1_deg"][got.shape[1]],
                                        RUN["defl2_deg"][got.shape[1]]]).max() < 1e-7


def test_partial_feedback_masks_the_deflection_states():
    full, partial = quanser_lqr(), quanser_lqr(feedback="partial")
    x = np.zeros(full.nstates)
    x[4:8] = [0.01, -0.02, 0.1, 0.2]      # deflections and their rates
    u = np.zeros(6)
    assert np.all(partial.output(0.0, x, u)[:2] == 0)
    assert np.all(full.output(0.0, x, u)[:2] != 0)
    with pytest.raises(ValueError, match="feedback must be 'full' or 'partial'"):
        quanser_lqr(feedback="half")


def test_replay_returns_the_run_s_columns_and_converges_in_its_step():
    short = RUN.window(0.0, 3.0)
    params = identified_params()
    sim = replay(short, params)
    assert list(sim.data) == list(COLUMNS) and np.array_equal(sim.t, short.t)
    assert np.array_equal(sim["theta1_ref_deg"], short["theta1_ref_deg"])
    res = np.degrees(encoder_resolution(params))
    assert np.abs(sim["theta1_deg"] / res[0] - np.round(sim["theta1_deg"] / res[0])).max() < 1e-6
    assert np.all(np.abs(sim["current2_cmd_A"]) <= params.current_limit[1])
    # the joint follows its reference (3 s: the first 25 deg move, to -25 deg)
    assert short["theta1_ref_deg"][-1] == -25.0
    assert abs(sim["theta1_deg"][-1] - short["theta1_ref_deg"][-1]) < 1.0



def test_a_replay_with_sticking_joints_converges_and_is_continuous_in_the_parameters(
        monkeypatch):
    """Joint 2 sticks and slips under stage 1's reaction (0 to 3 s). Its ROS2 steps
    converge: 0.25 ms steps within 0.01 deg and 0.01 A of 0.025 ms ones (measured 0.002
    deg, 0.003 A). And a 1e-6 change of a parameter moves the replay by little: with
    the sample's first matrix for all its steps (before 2026-12-21) it moved joint 2's
    current command by 1.4 of its spread and link 1's deflection by 0.96."""
    import tlfmctl.stepping as stepping
    from tlfmctl.stepping import ROSENBROCK_STEP

    short = RUN.window(0.0, 3.0)
    arm = identified_params()
    sim = replay(short, arm)
    nudged = replay(short, arm.replace(drive_efficiency=(arm.drive_efficiency[0],
                                                         arm.drive_efficiency[1] * (1 + 1e-6))))
    moved = {c: np.abs(nudged[c] - sim[c]).max() / np.std(sim[c])
             for c in ("theta2_deg", "defl1_deg", "current2_cmd_A")}
    assert max(moved.values()) < 0.05, moved       # measured 0.011 (an encoder count)
    monkeypatch.setattr(stepping, "ROSENBROCK_STEP", ROSENBROCK_STEP / 10)
    fine = replay(short, arm)
    assert np.abs(fine["theta2_deg"] - sim["theta2_deg"]).max() < 0.01
    assert np.abs(fine["current2_cmd_A"] - sim["current2_cmd_A"]).max() < 0.01

def test_the_datasheet_arm_is_unstable_under_quanser_s_loop_and_the_identified_one_is_not():
    """The rig-data README's finding, reproduced: without joint friction the fast
    joint-velocity loops are undamped and the currents go into a limit cycle."""
    short = RUN.window(0.0, 6.0)
    sheet = replay(short, TLFMParams()).nrmse(short)
    fitted = replay(short, identified_params()).nrmse(short)
    assert sheet["current1_cmd_A"] < 0 and sheet["current2_cmd_A"] < 0
    assert fitted["current1_cmd_A"] > 50 and fitted["theta1_deg"] > 95


def test_quanser_s_delay_margin_is_under_a_sample_as_its_runs_say():
    """Quanser's LQR through the delay-margin function every design goes through: on the
    datasheet arm unstable undelayed (as its replay, above), on the identified arm stable
    with less than one sample to spare (1.73 ms). The nonlinear loop agrees: run on the
    identified arm without its Coulomb friction from a 0.02 rad offset, joint 2's
    oscillation dies on time and becomes a sustained cycle (its current at the limit)
    with the command one sample late."""
    import control as ct

    from tlfmctl import TLFM
    from tlfmctl.closedloop import simulate
    from tlfmctl.controllers import ConstantReference
    from tlfmctl.rig import quanser_delay_margin

    assert quanser_delay_margin(TLFMParams()).samples == -1
    res = quanser_delay_margin()
    law = quanser_lqr(identified_params())
    assert res.samples == 0 and 0 < res.seconds < law.dt == res.dt

    def update(t, x, u, p):
        return np.concatenate([law.updfcn(t, x[:-2], u, None),
                               law.outfcn(t, x[:-2], u, None)[:2]])

    def output(t, x, u, p):
        y = np.array(law.outfcn(t, x[:-2], u, None), dtype=float)
        y[:2] = x[-2:]                            # the command of the sample before
        return y

    late = ct.nlsys(update, output, dt=law.dt, inputs=law.input_labels,
                    outputs=law.output_labels, states=law.nstates + 2, name="late")
    smooth, theta = TLFM(identified_params()).without_coulomb(), (math.pi / 4, math.pi / 6)
    spread = {}
    for name, controller in (("on time", law), ("late", late)):
        run = simulate(controller, arm=smooth, plant=smooth, T=4.0, disturbance=False,
                       trajectory=ConstantReference(theta),
                       theta0=(theta[0] + 0.02, theta[1] + 0.02))
        t, rate = run.time, np.asarray(run.outputs["dtheta[1]"])
        spread[name] = [np.std(rate[(t > 2) & (t < 3)]), np.std(rate[t > 3])]
    assert spread["on time"][1] < 0.1 * spread["on time"][0] < 1e-4    # dying out
    assert min(spread["late"]) > 1.0                                     # a cycle, rad/s


@pytest.mark.slow
def test_the_identified_arm_meets_the_floors_on_the_shipped_run():
    fits = replay(RUN, identified_params()).nrmse(RUN)
    floors = {"theta1_deg": 95, "theta2_deg": 95, "defl1_deg": 70, "defl2_deg": 60,
              "current1_cmd_A": 70, "current2_cmd_A": 70}
    assert {c: fits[c] >= f for c, f in floors.items()} == {c: True for c in floors}, fits


STAGE_1 = ("theta1_deg", "defl1_deg", "current1_cmd_A")


@pytest.mark.slow
def test_fit_recovers_parameters_of_a_synthetic_run():
    """A run replayed on a known arm, fitted from a start 30 % off: the fit finds link 1's
    stiffness and drive 1's torque scale (an independent check of the whole chain) from
    stage 1's columns, with joint 2 sticking and slipping under stage 1's reaction (until
    the stepper's fix of 2026-12-21 that left the torque scale 9 % off, `FIT_STEP`)."""
    short = RUN.window(0.0, 2.0)
    base = identified_params()
    truth = {"rigidity_scale_1": 0.6, "torque_scale_1": 0.8}
    synthetic = replay(short, apply_parameters(base, truth))
    res = fit(synthetic, base, parameters=list(truth), columns=STAGE_1,
              start={"rigidity_scale_1": 0.8, "torque_scale_1": 1.05}, max_nfev=8)
    for name, value in truth.items():   # measured: within 0.1 % after 8 evaluations
        assert res.values[name] == pytest.approx(value, rel=0.01), res.values
    assert res.fit_after[0]["theta1_deg"] > 99 and res.fit_after[0]["defl1_deg"] > 95
    assert res.fit_before[0]["defl1_deg"] < 50


@pytest.mark.slow
def test_runs_of_both_of_quansers_loops_are_fitted_at_once():
    """Issue 23: a run under full-state and one under partial-state feedback, replayed on
    a known arm, fitted together with each run's own loop: the fit finds the arm and fits
    both runs. At the true arm the cost is zero with each run's own loop and not with
    full-state feedback for both: the loops are used per run, not one for all."""
    from tlfmctl.rig import run_feedbacks

    short = RUN.window(0.0, 2.0)
    base = identified_params()
    truth = {"rigidity_scale_1": 0.6, "torque_scale_1": 0.8}
    arm = apply_parameters(base, truth)
    runs = [replay(short, arm, feedback="full"), replay(short, arm, feedback="partial")]
    assert np.abs(runs[0]["defl1_deg"] - runs[1]["defl1_deg"]).max() > 0.05   # they differ
    start = {"rigidity_scale_1": 0.8, "torque_scale_1": 1.05}
    both = fit(runs, base, parameters=list(truth), columns=STAGE_1, start=start, max_nfev=8,
               feedback=("full", "partial"))
    for name, value in truth.items():
        assert both.values[name] == pytest.approx(value, rel=0.01), both.values
    assert min(f["defl1_deg"] for f in both.fit_after) > 95
    at_truth = {loops: fit(runs, base, parameters=list(truth), columns=STAGE_1, start=truth,
                           max_nfev=1, feedback=loops).cost
                for loops in (("full", "partial"), "full")}
    assert at_truth[("full", "partial")] < 1e-12 < 1e-3 < at_truth["full"], at_truth
    with pytest.raises(ValueError, match=r"one of them per run \(2 runs\)"):
        run_feedbacks(runs, ("full",))
    with pytest.raises(ValueError, match="'full' or 'partial'"):
        run_feedbacks(runs, ("full", "fsf"))


@pytest.mark.slow
def test_multistart_fits_find_the_synthetic_truth_and_say_how_far_apart_they_end():
    """Issue 23: two starts (the default and a seeded draw within a factor of two)
    on the synthetic run above; each ends at the truth, so the spread of the optima near
    the best is small; the draws follow the seed; a typo in a start is refused."""
    from tlfmctl.rig import fit_multistart

    short = RUN.window(0.0, 2.0)
    base = identified_params()
    truth = {"rigidity_scale_1": 0.6, "torque_scale_1": 0.8}
    synthetic = replay(short, apply_parameters(base, truth))
    found = fit_multistart(synthetic, base, starts=2, seed=4, parameters=list(truth),
                           columns=STAGE_1, max_nfev=8)
    assert len(found.fits) == 2 and found.fits[0].start == {"rigidity_scale_1": 0.5,
                                                            "torque_scale_1": 0.46}
    assert found.fits[1].start != found.fits[0].start
    for name, value in truth.items():
        assert found.best.values[name] == pytest.approx(value, rel=0.01)
        low, high, spread = found.spread(within=10.0)[name]
        assert low <= value * 1.01 and high >= value * 0.99 and spread < 0.05, (name, spread)
    assert [row[0] for row in found.rows()] == [0, 1]
    again = fit_multistart(synthetic, base, starts=2, seed=4, parameters=list(truth),
                           columns=STAGE_1, max_nfev=1)
    assert again.fits[1].start == found.fits[1].start
    with pytest.raises(ValueError, match=r"start names \['rigidity_scale1'\]"):
        fit(synthetic, base, parameters=list(truth), start={"rigidity_scale1": 0.7})
    with pytest.raises(ValueError, match="diff_step must be"):
        fit(synthetic, base, parameters=list(truth), diff_step=float("nan"))
    with pytest.raises(ValueError, match="starts must be a positive whole number"):
        fit_multistart(synthetic, base, starts=0)


def test_cross_validation_scores_what_the_fit_did_not_see():
    """Forward validation on one run: fitted on its first half, scored on the second
    half of the whole replay from rest; on a synthetic run of a known arm the fitted
    arm predicts the unseen half as well as the truth does. Two runs: each held out in
    turn."""
    from tlfmctl.rig import cross_validation

    short = RUN.window(0.0, 3.0)
    base = identified_params()
    truth = {"rigidity_scale_1": 0.6, "torque_scale_1": 0.8}
    arm = apply_parameters(base, truth)
    synthetic = replay(short, arm)
    cv = cross_validation(synthetic, base, reference=arm, parameters=list(truth),
                          columns=STAGE_1, start={"rigidity_scale_1": 0.8,
                                                  "torque_scale_1": 1.05}, max_nfev=8)
    (fold,) = cv.folds
    assert fold["trained_on"].endswith("t < 1.5 s") and fold["scored_on"].endswith(
        "t >= 1.5 s")
    for column in STAGE_1:
        assert fold["reference_held_out"][column] == pytest.approx(100.0)
        assert fold["held_out"][column] > 95, fold["held_out"]
    assert len(cv.rows()) == len(STAGE_1)
    two = cross_validation([synthetic.window(0.0, 1.0), synthetic], base, reference=arm,
                           parameters=["torque_scale_1"], columns=STAGE_1, max_nfev=2)
    assert [f["scored_on"] for f in two.folds] == [synthetic.name] * 2
    with pytest.raises(ValueError, match=r"split must be in \(0, 1\)"):
        cross_validation(synthetic, split=1.0)


def test_apply_parameters_names_what_it_does_not_know():
    with pytest.raises(ValueError, match="unknown parameter 'stiffness'"):
        apply_parameters(TLFMParams(), {"stiffness": 1.0})
    with pytest.raises(ValueError, match="unknown parameter 'mass'"):
        fit(RUN, parameters=["mass"])


def _write(tmp_path, name, header, rows):
    path = tmp_path / name
    path.write_text(",".join(header) + "\n" + "\n".join(",".join(map(str, r)) for r in rows)
                    + "\n")
    return path


def _rows(n=50):
    t = 0.002 * np.arange(n)
    ref = np.minimum(25.0, 500 * t)
    return [[ti, r, r, 0.5 * np.sin(ti * 20), 0.4 * r, 0.4 * r, 0.3, 0.1, 0.1, 0.05, 0.05]
            for ti, r in zip(t, ref)]


def test_load_run_checks_what_a_hand_made_file_gets_wrong(tmp_path):
    good = _write(tmp_path, "good.csv", COLUMNS, _rows())
    assert len(load_run(good).t) == 50
    header = list(COLUMNS)
    header[3] = "deflection1_deg"
    with pytest.raises(ValueError, match=r"missing column\(s\) \['defl1_deg'\]; found "
                                         r"unknown column\(s\) \['deflection1_deg'\]"):
        load_run(_write(tmp_path, "misnamed.csv", header, _rows()))
    rows = _rows()
    rows[7][0] = 0.0141
    with pytest.raises(ValueError, match="'t_s' is not uniformly spaced"):
        load_run(_write(tmp_path, "time.csv", COLUMNS, rows))
    rows = _rows()
    rows[9][8] = "nan"
    with pytest.raises(ValueError, match="column 'current1_A' has 1 NaN .* data row 10"):
        load_run(_write(tmp_path, "nan.csv", COLUMNS, rows))
    rows = _rows()
    for r in rows:
        r[2] = math.radians(r[2])
    with pytest.raises(ValueError, match="column 'theta1_deg' peaks at 0.4363 while its "
                                         "reference"):
        load_run(_write(tmp_path, "rad.csv", COLUMNS, rows))
    rows = _rows()
    for r in rows:
        r[3] = math.radians(r[3])
    with pytest.warns(UserWarning, match="column 'defl1_deg' peaks at .* looks like radians"):
        load_run(_write(tmp_path, "rad_defl.csv", COLUMNS, rows))
    with pytest.raises(ValueError, match="path must be a CSV or .mat file or one of"):
        load_run(tmp_path / "nothing.csv")
    for wrong in (None, 3, [good, None]):    # named, not os.fspath's TypeError
        with pytest.raises(ValueError, match=r"path must be .* got (None|3) \((NoneType|int)\)"):
            load_run(wrong)


def test_a_users_csv_comes_in_through_a_column_map_and_units(tmp_path):
    """Other names, radians, milliseconds and milliamps: mapped back to the run."""
    part = RUN.window(0.0, 0.4)
    theirs = {c: "log." + c.replace("_", ".") for c in COLUMNS}
    scale = {"t_s": 1e3, "current1_A": 1e3}
    scale.update({c: math.pi / 180 for c in COLUMNS if c.endswith("_deg")})
    rows = np.column_stack([part[c] * scale.get(c, 1.0) for c in COLUMNS])
    path = _write(tmp_path, "mine.csv", [theirs[c] for c in COLUMNS],
                  [[repr(float(v)) for v in row] for row in rows])
    units = {"t_s": "ms", "current1_A": "mA", **{c: "rad" for c in COLUMNS
                                                 if c.endswith("_deg")}}
    run = load_run(path, columns=theirs, units=units, name="mine")
    assert run.name == "mine" and run.sample_time == RUN.sample_time
    for c in COLUMNS:
        np.testing.assert_allclose(run[c], part[c], rtol=1e-12, atol=1e-12)
    with pytest.raises(ValueError, match=r"missing column\(s\) \['t_s'\]"):
        load_run(path, columns={**theirs, "t_s": "time"})
    with pytest.raises(ValueError, match=r"units\['t_s'\] = 'min' is not a unit"):
        load_run(path, columns=theirs, units={"t_s": "min"})
    with pytest.raises(ValueError, match=r"columns names \['theta3_deg'\]"):
        load_run(path, columns={"theta3_deg": "x"})
    latin = tmp_path / "latin.csv"
    latin.write_bytes("t_s,\xb0\n".encode("latin-1"))
    with pytest.raises(ValueError, match="not UTF-8 text"):
        load_run(latin)


def _quarc_logs(folder, sim):
    """A run as QUARC logs under other names: two To File matrices (time first, radians)
    in angles.mat, a To Workspace structure with time (mA) in drives.mat; the files, the
    column map and the units that read them back."""
    from scipy.io import savemat

    t = sim.t
    rad = math.radians(1.0)
    joints = np.vstack([t] + [sim[c] * rad for c in ("theta1_ref_deg", "theta1_deg",
                                                     "theta2_ref_deg", "theta2_deg")])
    gauges = np.vstack([t, sim["defl1_deg"] * rad, sim["defl2_deg"] * rad])
    currents = np.column_stack([sim[c] * 1e3 for c in ("current1_cmd_A", "current1_A",
                                                      "current2_cmd_A", "current2_A")])
    savemat(folder / "angles.mat", {"joints": joints, "gauges": gauges})
    savemat(folder / "drives.mat", {"amps": {"time": t[:, None],
                                             "signals": {"values": currents}}})
    columns = {"theta1_ref_deg": "joints[0]", "theta1_deg": "joints[1]",
               "theta2_ref_deg": "joints[2]", "theta2_deg": "joints[3]",
               "defl1_deg": "gauges[0]", "defl2_deg": "gauges[1]",
               "current1_cmd_A": "amps[0]", "current1_A": "amps[1]",
               "current2_cmd_A": "amps[2]", "current2_A": "amps[3]"}
    units = {c: "rad" if c.endswith("_deg") else "mA" for c in columns}
    return [folder / "angles.mat", folder / "drives.mat"], columns, units, joints, gauges


def test_quarc_mat_logs_of_a_model_run_under_other_names_come_back(tmp_path):
    """The model's own replay written as QUARC logs: two To File matrices (time first,
    radians) in one file, a To Workspace structure with time (mA) in another."""
    from scipy.io import savemat

    sim = replay(RUN.window(0.0, 0.6), identified_params())
    files, columns, units, joints, gauges = _quarc_logs(tmp_path, sim)
    run = load_run(files, columns=columns, units=units)
    for c in COLUMNS:
        np.testing.assert_allclose(run[c], sim[c], rtol=1e-12, atol=1e-12)
    assert run.checksum != RUN.checksum
    with pytest.raises(ValueError, match="no variable 'joint'; the logs hold"):
        load_run(tmp_path / "angles.mat", columns={**columns, "theta1_deg": "joint[1]"})
    with pytest.raises(ValueError, match=r"'joints' .* holds 4 signals \(0 to 3\)"):
        load_run(tmp_path / "angles.mat", columns={**columns, "theta1_deg": "joints[4]"})
    with pytest.raises(ValueError, match="holds 4 signals; say which"):
        load_run(tmp_path / "angles.mat", columns={**columns, "theta1_deg": "joints"})
    savemat(tmp_path / "short.mat", {"joints": joints[:, :-1], "gauges": gauges})
    with pytest.raises(ValueError, match="not logged at the same times"):
        load_run([tmp_path / "short.mat", tmp_path / "drives.mat"], columns=columns,
                 units=units)


@pytest.mark.slow
def test_a_model_run_in_quarc_logs_fits_back_saves_designs_and_exports_c(tmp_path):
    """Issue 23's path for a user's own rig, on a run the model wrote itself: 3.5 s of
    the shipped run's references (stage 1's first move, stage 2's from 2.5 s) on the
    identified arm (Coulomb friction on both joints, joint 2 sticking under stage 1's
    moves), logged as QUARC files under other names. It loads through a column map;
    `fit`, from its default start (the hand calibration, the gauges at 1: up to 30 % off
    the truth), finds each of the eleven parameters within 2 % (measured within 0.3 % on
    three BLAS kernels, SkylakeX, Haswell, Sandybridge); the fitted arm saves and reloads
    exactly; the digital composite designed on it, exported as C and compiled, steps as
    the Python controller to 1e-9.

    The fit compares the readings (joints and gauges), not the commanded currents: on a
    run without noise those are Quanser's law of the readings and nothing more, and its
    rate filters turn each encoder count that flips between two nearby arms into a
    current spike. Measured on this run: a step of 1e-4 of the way from the truth to the
    fit's end costs 5e-5 in the current of joint 1 and 3e-8 in all readings together, so
    the default columns end on that floor (cost 1.3e-4) wherever round-off leaves them:
    joint_damping_2 3.8 % (SkylakeX), 4.9 % (Haswell) and 2.1 % (Sandybridge) off."""
    from test_export import CC, _compile, _recorded_inputs, _step_both

    from tlfmctl import TLFM
    from tlfmctl.closedloop import design_gains, digital_controller
    from tlfmctl.rig import fit_provenance

    truth = identified_params()
    files, columns, units, _, _ = _quarc_logs(tmp_path, replay(RUN.window(0.0, 3.5), truth))
    run = load_run(files, columns=columns, units=units)
    base = TLFMParams()
    found = fit(run, base, columns=READINGS)
    exact = {n: _fit_value(truth, base, n) for n in DEFAULT_FIT}
    for name, value in exact.items():
        assert found.values[name] == pytest.approx(value, rel=0.02), (name, found.values)
    assert max(abs(found.start[n] / exact[n] - 1) for n in exact) > 0.2   # a start well off
    path = found.params.to_file(tmp_path / "arm.json",
                                provenance=fit_provenance(found, [run], "the test"))
    again = TLFMParams.from_file(path)
    assert again == found.params
    if CC is None:
        pytest.skip("no C compiler on this machine (the fit, save and reload passed)")
    arm = TLFM(design_params(again))
    gains = design_gains(arm, "composite", sample_time=0.002)
    times, readings, refs = _recorded_inputs(arm, "composite", gains, False, T=2.0)
    ctrl = digital_controller(arm, "composite", 0.002, gains)
    worst, scale = _step_both(ctrl, *_compile(tmp_path, arm, "composite", gains), times,
                              readings, refs)
    assert scale > 0.1 and worst <= 1e-9 * scale, (worst, scale)


def _fit_value(params, base, name):
    """Parameter `name` of `FIT_PARAMETERS` as `fit` reports it for the arm `params`: the
    field itself, or a scale of `base` 's."""
    field, index, kind, _ = FIT_PARAMETERS[name]
    value, start = getattr(params, field), getattr(base, field)
    if index is not None:
        value, start = value[index], start[index]
    return float(value / start if kind == "scale" else value)


def test_to_csv_round_trips_and_never_overwrites_unasked(tmp_path):
    path = RUN.window(0.0, 0.1).to_csv(tmp_path / "copy.csv")
    again = load_run(path)
    assert np.allclose(again["defl1_deg"], RUN.window(0.0, 0.1)["defl1_deg"], rtol=1e-9)
    with pytest.raises(FileExistsError, match="pass overwrite=True"):
        RUN.to_csv(path)


def test_a_file_written_is_whole_or_the_old_one(tmp_path, monkeypatch):
    """Issue 20: an error part-way (here a rename that fails, as on a full disk or a
    kill before it) leaves the file that was there, byte for byte, and no scrap of the
    new one beside it; before, to_csv left a partial file."""
    import os

    path = RUN.window(0.0, 0.1).to_csv(tmp_path / "copy.csv")
    before = path.read_bytes()

    def refuse(src, dst):
        raise OSError("no space left on device")

    monkeypatch.setattr(os, "replace", refuse)
    with pytest.raises(OSError, match="no space"):
        RUN.window(0.0, 0.2).to_csv(path, overwrite=True)
    with pytest.raises(OSError, match="no space"):
        identified_params().to_file(tmp_path / "arm.json")
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["copy.csv"]


def test_the_rig_command_refuses_to_overwrite_a_user_s_file(tmp_path, capsys):
    from tlfmctl.cli import main
    (tmp_path / "rig_report.md").write_text("my notes")
    with pytest.raises(SystemExit) as stop:
        main(["rig", "--out", str(tmp_path)])
    assert stop.value.code == 2
    assert "rig would overwrite" in capsys.readouterr().err
    assert (tmp_path / "rig_report.md").read_text() == "my notes"
    with pytest.raises(SystemExit):
        main(["rig", "--out", str(tmp_path), "--jobs", "0"])



@pytest.mark.slow
def test_the_rig_command_reads_a_run_of_ones_own_and_the_loop_that_made_it(tmp_path):
    """``tlfmctl rig --run FILE --columns ... --feedback partial``: a run made by the
    identified arm under Quanser's partial-state loop, written under other column names,
    comes back in; replayed under that loop the identified arm fits it to round-off of
    the file (10 digits), while the full-state loop, predicted, moves its deflections
    (the masked states); the report and the arm file say which run and loop they stand
    on, and the shipped run's floors are not asked of it."""
    import json

    from tlfmctl.cli import main

    made = replay(RUN.window(0.0, 3.0), identified_params(), feedback="partial")
    path = made.to_csv(tmp_path / "mine.csv")
    lines = path.read_text().splitlines()
    lines[0] = lines[0].replace("theta1_deg", "encoder_1").replace("defl2_deg", "gauge_2")
    path.write_text("\n".join(lines) + "\n")
    out = tmp_path / "out"
    assert main(["rig", "--run", str(path), "--columns",
                 "theta1_deg=encoder_1, defl2_deg=gauge_2", "--feedback", "partial",
                 "--no-designs", "--jobs", "1", "--cross-validate", "--out", str(out)]
                ) in (0, None)
    result = json.loads((out / "rig.json").read_text())
    assert result["run"] == "mine" and result["feedback"] == "partial"
    assert result["shipped"] is False and result["floors"] is None
    assert result["consequences"] is None
    assert min(result["fits"]["identified"].values()) > 99.0
    assert min(result["fits"]["datasheet"].values()) < 90.0
    for c in ("defl1_deg", "defl2_deg"):   # the full-state loop damps the deflections
        rms = result["partial"][c]
        assert rms["rms_full"] < rms["rms_partial"]
    report = (out / "rig_report.md").read_text()
    assert "from the run `mine`" in report and "partial-state LQR" in report
    # fitted on the first half, scored on the second; the arm that made the run: ~100 %
    (cv,) = result["cross_validation"]
    assert cv["trained_on"] == "mine t < 1.5 s" and cv["scored_on"] == "mine t >= 1.5 s"
    assert min(cv["reference_held_out"].values()) > 99.0
    assert all(np.isfinite(v) for v in cv["held_out"].values())
    assert "## Cross-validation (NRMSE, %)" in report
    assert f"| {cv['held_out']['theta1_deg']:.1f} |" in report
    assert "are not asked of a run of one's own" in report
    arm = json.loads((out / "identified_params.json").read_text())
    assert arm["provenance"]["runs"][0]["sha256"] == load_run(path, {
        "theta1_deg": "encoder_1", "defl2_deg": "gauge_2"}).checksum


@pytest.mark.slow
def test_the_rig_command_replays_several_runs_each_under_its_own_loop(tmp_path):
    """``tlfmctl rig --run a.csv --run b.csv --feedback full --feedback partial``: two runs
    made by the identified arm, one under each of Quanser's loops, come in as two runs;
    each is replayed under its own loop (the identified arm fits both to round-off of the
    file, which one loop for both would not: the partial-state run's deflections are the
    undamped ones), the report has a table and a figure for the second, and the arm file
    names both runs. (The leave-one-run-out cross-validation it asks with
    --cross-validate is `rig.cross_validation`'s, tested above; its table below.)"""
    import json

    from tlfmctl.cli import main

    paths = []
    for name, loop, (t0, t1) in (("a", "full", (0.0, 1.5)), ("b", "partial", (2.0, 3.5))):
        window = RUN.window(t0, t1)
        paths.append(replay(window, identified_params(), feedback=loop).to_csv(
            tmp_path / f"{name}.csv"))
    out = tmp_path / "out"
    assert main(["rig", "--run", str(paths[0]), "--run", str(paths[1]), "--feedback",
                 "full", "--feedback", "partial", "--no-designs", "--jobs", "1",
                 "--out", str(out)]) in (0, None)
    result = json.loads((out / "rig.json").read_text())
    assert [(r["name"], r["feedback"]) for r in result["runs"]] == [("a", "full"),
                                                                     ("b", "partial")]
    for entry in result["runs"]:
        assert min(entry["fits"]["identified"].values()) > 99.0, entry
    assert result["fits"] == result["runs"][0]["fits"]
    swapped = replay(load_run(paths[1]), identified_params(), feedback="full")
    assert swapped.nrmse(load_run(paths[1]))["defl1_deg"] < 99.0   # the loop matters
    assert (out / "fig_rig_run2.png").stat().st_size > 0
    report = (out / "rig_report.md").read_text()
    assert "and 1 more (below)" in report and "**Run 2, `b`**" in report
    assert "fig_rig_run2.png" in report and "The run (the first) is full-state" in report
    arm = json.loads((out / "identified_params.json").read_text())
    assert [r["sha256"] for r in arm["provenance"]["runs"]] == [
        load_run(p).checksum for p in paths]


def test_the_rig_report_gives_a_row_per_held_out_run():
    """With several runs the report's cross-validation is leave one run out: for each
    fold, the fit on the others (its mean fit there), the held-out run, the identified
    arm on it; with one run, the first half against the second."""
    from tlfmctl.reproduction.rig_validation import _cross_validation_lines

    score = {c: 90.0 for c in FIT_COLUMNS}
    folds = [{"trained_on": "b", "scored_on": "a", "train": score,
              "held_out": {**score, "theta1_deg": 81.25}, "reference_held_out": score},
             {"trained_on": "a", "scored_on": "b", "train": score,
              "held_out": {**score, "theta1_deg": 77.5}, "reference_held_out": score}]
    text = "\n".join(_cross_validation_lines({"cross_validation": folds}))
    assert "leave one run out: each of the 2 runs" in text
    assert "| fitted on b | a (unseen) | 81.2 |" in text
    assert "| fitted on a | b (unseen) | 77.5 |" in text and "| identified | b | 90.0 |" in text
    one = "\n".join(_cross_validation_lines({"cross_validation": [
        {**folds[0], "trained_on": "r t < 1 s", "scored_on": "r t >= 1 s"}]}))
    assert "| fitted on the first half | second half (unseen) | 81.2 |" in one
    assert _cross_validation_lines({}) == []


def test_the_rig_command_takes_one_loop_for_all_runs_or_one_per_run(tmp_path, capsys):
    from tlfmctl.cli import main

    path = str(RUN.window(0.0, 0.1).to_csv(tmp_path / "mine.csv"))
    for argv, words in (
            (["--run", path, "--run", path, "--feedback", "full", "--feedback", "partial",
              "--feedback", "full"], "--feedback given 3 times for 2 run(s)"),
            (["--feedback", "full", "--feedback", "partial"],
             "--feedback given 2 times for 1 run(s)"),
            (["--run", path, "--run", str(tmp_path / "gone.csv")], "--run (run 2 of 2)")):
        with pytest.raises(SystemExit) as stop:
            main(["rig", *argv, "--out", str(tmp_path / "out")])
        assert stop.value.code == 2
        assert words in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_the_rig_command_names_what_it_cannot_read(tmp_path, capsys):
    from tlfmctl.cli import main

    path = RUN.window(0.0, 0.1).to_csv(tmp_path / "mine.csv")
    for argv, words in (
            (["--run", str(path), "--columns", "theta1_deg"], "is not COLUMN=VALUE"),
            (["--run", str(path), "--columns", "theta1_deg=nowhere"], "nowhere"),
            (["--run", str(tmp_path / "missing.csv")], "missing.csv"),
            (["--columns", "theta1_deg=a"], "describe the file of --run")):
        with pytest.raises(SystemExit) as stop:
            main(["rig", *argv, "--out", str(tmp_path / "out")])
        assert stop.value.code == 2
        assert words in capsys.readouterr().err
    assert not (tmp_path / "out").exists()

# -- the gauges' noise, the logged references, the sensor study ---------------------------

def _filtered(raw, ts=0.002):
    """Quanser's forward-Euler 2 Hz gauge filter, as quanser_lqr runs it."""
    w, z = 2 * math.pi * QUANSER_GAUGE_FILTER[0], QUANSER_GAUGE_FILTER[1]
    out, f, df = np.empty_like(raw), 0.0, 0.0
    for k, u in enumerate(raw):
        out[k] = f
        f, df = f + ts * df, df + ts * (w**2 * (u - f) - 2 * z * w * df)
    return out


def test_raw_gauge_inverts_quansers_filter_exactly():
    """Filtering the rebuilt raw gauge angle again gives the logged deflection back (to
    the CSV's ten digits, amplified by the inversion's second difference)."""
    raw = raw_gauge(RUN)
    for i in range(2):
        logged = np.radians(RUN[f"defl{i + 1}_deg"])[:raw.shape[1]]
        assert np.abs(_filtered(raw[i]) - logged).max() < 1e-12


def test_the_noise_estimate_finds_white_noise_under_ringing():
    """A synthetic run: the run's own references, each gauge a 2 and 5.6 Hz ringing of
    3e-3 rad (the size of the real one) plus white noise of known RMS, logged through
    Quanser's filter. gauge_noise_rms recovers the RMS within 5 % (eight stretches of
    about 500 samples each: a few per cent of sampling error)."""
    rng = np.random.default_rng(8)
    data = {c: v.copy() for c, v in RUN.data.items()}
    rms = (1.3e-4, 2.0e-4)
    t = RUN.t
    for i, f in enumerate((1.92, 5.6)):
        raw = 3e-3 * np.sin(2 * math.pi * f * t) + rms[i] * rng.standard_normal(len(t))
        data[f"defl{i + 1}_deg"] = np.degrees(_filtered(raw))
    found, stretches = gauge_noise_rms(RigRun(data, "synthetic"))
    assert len(stretches) == 8
    assert found == pytest.approx(rms, rel=0.05)


def test_the_shipped_noise_level_is_the_one_measured_in_the_run():
    found, stretches = gauge_noise_rms(RUN)
    assert tuple(np.round(found, 6)) == GAUGE_NOISE_RMS
    for start, stop, _ in stretches:   # quiet: no reference moves inside
        inside = (RUN.t >= start) & (RUN.t < stop)
        assert np.ptp(RUN["theta1_ref_deg"][inside]) < 1e-9
        assert np.ptp(RUN["theta2_ref_deg"][inside]) < 1e-9


def test_logged_reference_rates_integrate_to_the_logged_angles():
    """The trajectory's rate, integrated by the trapezoid rule over the run, gives the
    logged reference back (to the rate limiters' second-order error), and it holds
    after the run's end."""
    ref = LoggedReference(RUN)
    t = RUN.t
    rates = np.array([ref(tk)[1] for tk in t])
    theta = np.radians(np.stack([RUN["theta1_ref_deg"], RUN["theta2_ref_deg"]]))
    integral = np.concatenate([np.zeros((1, 2)), np.cumsum(
        (rates[1:] + rates[:-1]) / 2 * np.diff(t)[:, None], axis=0)])
    assert np.abs(integral.T - theta).max() < 1e-3 * np.abs(theta).max()
    end = ref(t[-1] + 1.0)
    assert np.allclose(end[0], theta[:, -1]) and not np.any(end[1]) and not np.any(end[2])


def test_design_params_leave_out_coulomb_and_take_the_drives_limits():
    p = design_params()
    assert p.joint_coulomb == (0.0, 0.0)
    ident = identified_params()
    for i in range(2):
        assert p.torque_limit[i] == pytest.approx(ident.torque_per_amp[i]
                                                  * ident.current_limit[i])
    assert p.replace(joint_coulomb=ident.joint_coulomb,
                     torque_limit=ident.torque_limit) == ident


@pytest.mark.slow
def test_sensor_study_compares_the_laws_with_quansers_on_the_same_sensors():
    """The study on the run's first 5 s (two steps), composite only: each row carries
    its metrics; Quanser's LQR and the composite read the same sensors (the same
    readings: the same seed, the same plant at t = 0); the report's section states
    each number of the table."""
    from tlfmctl.reproduction.rig_sections import rig_sensors_section

    study = sensor_study(run=RUN.window(0.0, 5.0), controllers=("composite",),
                         scenarios=("square_waves",), attribution=False)
    labels = [r["label"] for r in study.rows]
    assert labels == ["Quanser's LQR", "composite, output feedback"]
    for row in study.rows:
        assert row["error"] is None
        assert len(row["settling"]) == 2 and len(row["tip_rms_m"]) == 2
        assert 0 <= min(row["current_at_limit"]) <= max(row["current_at_limit"]) <= 1
    q = study.responses[("square_waves", "Quanser's LQR")]
    c = study.responses[("square_waves", "composite, output feedback")]
    assert np.array_equal(np.asarray(q.outputs["defl_m[0]"])[0],
                          np.asarray(c.outputs["defl_m[0]"])[0])
    text = "\n".join(rig_sensors_section({"setup": study.setup, "rows": study.rows}, ""))
    comp = study.row("square_waves", "composite, output feedback")
    assert f"{1e3 * comp['tip_rms_m'][0]:.3g} / {1e3 * comp['tip_rms_m'][1]:.3g}" in text
    assert "## With the rig's sensors" in text
    # the delay margins, one function for every design: Quanser's, the law on the
    # filter and LQG beside it; the section states them
    from tlfmctl.rig import quanser_delay_margin
    margins = study.setup["delay_margin"]
    assert list(margins) == ["Quanser's LQR", "composite, output feedback",
                             "LQG (lqr, output feedback)"]
    assert margins["Quanser's LQR"]["seconds"] == quanser_delay_margin().seconds
    for m in margins.values():
        assert 0 < m["seconds"] < np.inf and m["samples"] >= 0
        assert f"{1e3 * m['seconds']:.3g} ({m['samples']})" in text


@pytest.mark.slow
def test_the_anchor_step_runs_at_the_anchors_current_limit_beside_the_measured_numbers():
    """The anchors' step (joint 1 +20 deg, its drive at 0.9 A): joint 1's current stays
    within 0.9 A and reaches it (the step saturates the drive), joint 2's within its own
    limit; the row's step metrics are those of its response; the report's table puts the
    measured rows and the model's side by side."""
    from tlfmctl.reproduction.rig_sections import rig_sensors_section
    from tlfmctl.rig import ANCHOR_STEP, ANCHOR_STEP_MEASURED
    from tlfmctl.studies import step_metrics

    study = sensor_study(controllers=("rigid_only",), scenarios=("anchor_step",),
                         attribution=False)
    assert [r["label"] for r in study.rows] == ["Quanser's LQR", "rigid_only, output feedback"]
    limits = (ANCHOR_STEP["current_limit_A"], IDENTIFIED_PARAMS.current_limit[1])
    for row in study.rows:
        assert row["error"] is None
        response = study.responses[("anchor_step", row["label"])]
        current = np.abs(np.asarray(response.outputs["current[0]"]))
        assert current.max() <= limits[0] * (1 + 1e-12)
        assert current.max() >= 0.999 * limits[0]
        assert np.abs(np.asarray(response.outputs["current[1]"])).max() <= limits[1] * (1 + 1e-12)
        theta = np.asarray(response.outputs["theta_d[0]"])
        assert theta[-1] == pytest.approx(math.radians(ANCHOR_STEP["step_deg"]))
        assert row["step"] == step_metrics(response, IDENTIFIED_PARAMS, at=ANCHOR_STEP["at_s"])
        assert 0 < row["step"]["rise_time_s"] < ANCHOR_STEP["after_s"]
    text = "\n".join(rig_sensors_section({"setup": study.setup, "rows": study.rows}, ""))
    for name, m in ANCHOR_STEP_MEASURED.items():
        assert f"| measured on a real rig: {name} | {m['rise_time_s']:g} |" in text
    lqr = study.row("anchor_step", "Quanser's LQR")["step"]
    assert f"| model: Quanser's LQR | {lqr['rise_time_s']:.3g} |" in text


def test_the_rig_report_gives_every_start_s_optimum_and_what_the_near_ones_leave_open():
    """The refit section of the rig report from several starts: each start's cost and
    values; the spread sentence only when another start ends near the best."""
    from tlfmctl.reproduction.rig_validation import _refit_lines

    starts = [{"cost": 0.114, "nfev": 18, "values": {"a": 0.45, "b": 1.5}},
              {"cost": 0.449, "nfev": 18, "values": {"a": 0.74, "b": 1.47}}]
    lines = "\n".join(_refit_lines({"refit": {"starts": starts, "spread": {}}}))
    assert "| cost | 0.114 | 0.449 |" in lines and "| a | 0.45 | 0.74 |" in lines
    assert "No other start ended within 5 % of the best cost (0.114)" in lines
    starts[1]["cost"] = 0.116
    spread = {"a": [0.45, 0.74, 0.64], "b": [1.47, 1.5, 0.02]}
    lines = "\n".join(_refit_lines({"refit": {"starts": starts, "spread": spread}}))
    assert "Starts 0, 1 ended within 5 %" in lines and "spread most in a (0.45 to 0.74" in lines
    assert _refit_lines({"refit": {"starts": starts[:1], "spread": {}}}) == []


@pytest.mark.slow
def test_a_shaped_reference_trades_tracking_for_vibration_along_each_front():
    """The reference shaped to 2 Hz (the run's first 5 s, two steps): for Quanser's LQR
    and the composite alike, less tip vibration on both links and a larger tracking
    error on both joints than the reference as logged, the error measured against the
    logged square waves; a family's front read at its own points gives its rows back;
    the shaped reference itself settles on the logged one's values between steps."""
    from tlfmctl.rig import LoggedReference, ShapedReference, tracking_front

    short = RUN.window(0.0, 5.0)
    shaped = ShapedReference(LoggedReference(short), 2.0, 4.998)
    raw = LoggedReference(short)
    assert np.allclose(shaped(4.9)[0], raw(4.9)[0], atol=1e-4)   # 3 s after the step
    assert abs(shaped(1.0)[0][0]) < abs(raw(1.0)[0][0])            # behind it on the way
    front = tracking_front(run=short, bandwidths=(None, 2.0))
    for family in ("Quanser's LQR", "composite"):
        logged, slow = front.family(family)
        assert logged["error"] is None and slow["error"] is None
        assert logged["bandwidth_hz"] is None and slow["bandwidth_hz"] == 2.0
        for i in range(2):
            assert slow["tip_rms_m"][i] < logged["tip_rms_m"][i]
            assert slow["error_rms_rad"][i] > logged["error_rms_rad"][i]
            assert front.tip_at_error(family, i, slow["error_rms_rad"][i]) == \
                pytest.approx(slow["tip_rms_m"][i])
    # the report's section states every row and reads each front at the other's tracking
    from tlfmctl.reproduction.rig_sections import tracking_front_section
    text = "\n".join(tracking_front_section({"rows": front.rows, "setup": front.setup}, ""))
    for r in front.rows:
        err = r["error_rms_rad"]
        assert f"{1e3 * err[0]:.3g} / {1e3 * err[1]:.3g}" in text
    quanser = front.family("Quanser's LQR")[0]
    at = front.tip_at_error("composite", 0, quanser["error_rms_rad"][0])
    assert ("out of its front" if at is None else f"{1e3 * at:.3g} mm against") in text
    assert "## At equal tracking: the fronts" in text and "fig20_tracking_front.png" in text
    with pytest.raises(KeyError, match="no family"):
        front.family("lqg")
    with pytest.raises(ValueError, match=r"bandwidths\[1\]"):
        tracking_front(run=short, bandwidths=(None, -1.0))


def test_quansers_loop_on_the_draws_of_an_output_feedback_monte_carlo():
    """`rig.quanser_monte_carlo`: Quanser's LQR on the draws of
    ``monte_carlo(..., feedback="output", saturate="current")`` around the identified
    arm, batched: each draw exactly its single ``simulate(quanser_lqr(params), ...)`` on
    the draw's plant and readings, and its max_real that of `quanser_delay_margin`'s
    loop on the draw's plant (largest abs(z) of the undelayed scan); the two studies'
    numbers side by side, draw by draw. A state-feedback result has no readings for it."""
    from tlfmctl import TLFM, simulate
    from tlfmctl.closedloop import design_gains
    from tlfmctl.rig import quanser_delay_margin, quanser_lqr, quanser_monte_carlo
    from tlfmctl.studies import monte_carlo, run_metrics

    params = identified_params()
    gains = design_gains(TLFM(params), "rigid_only", sample_time=0.002)
    options = dict(T=2.1, seed=1, params=params, controller="rigid_only", gains=gains,
                   sample_time=0.002, ranges={"modes_1": (2, 2), "modes_2": (2, 2)})
    mc = monte_carlo(3, feedback="output", saturate="current", **options)
    quanser = quanser_monte_carlo(mc)
    assert quanser.controller == "quanser_lqr" and quanser.draws == mc.draws
    for i in (0, 2):
        single = simulate(quanser_lqr(params), T=2.1, arm=TLFM(params), plant=mc.plant(i),
                          sample_time=0.002, saturate="current", sensors=mc.draw_sensors(i))
        np.testing.assert_equal(run_metrics(single, mc.plant(i).params), quanser.metrics[i])
    for i in range(3):      # two modes per link: the public function's arm is the plant
        own = quanser_delay_margin(mc.plant(i).params, max_delay=0.002)
        assert quanser.max_real[i] == np.log(own.radius[0]) / 0.002
    assert len(set(quanser.max_real)) == 3 and np.all(quanser.max_real < 0)
    assert quanser.stable_fraction == 1.0
    assert len(quanser.summary()) == len(mc.summary())
    with pytest.raises(ValueError, match="reads the rig's sensors"):
        quanser_monte_carlo(monte_carlo(2, T=0.1, **{k: v for k, v in options.items()
                                                      if k != "T"}))


def test_the_sensor_study_and_the_fronts_give_the_same_numbers_on_a_process_pool():
    """`sensor_study` and `tracking_front` with an executor (reproduce's): every case a
    job on two worker processes, the rows (and the responses) those of the serial study,
    exactly, in its order."""
    from tlfmctl.rig import tracking_front
    from tlfmctl.workers import process_pool

    short = RUN.window(0.0, 3.0)
    options = dict(run=short, controllers=("rigid_only",), scenarios=("square_waves",),
                   attribution=False, delay_margins=False)
    front_options = dict(run=short, controllers=("rigid_only",), bandwidths=(None, 2.0))
    serial, front = sensor_study(**options), tracking_front(**front_options)

    class Counted:   # the pool, counting the jobs it is given
        def __init__(self, pool):
            self.pool, self.jobs = pool, 0

        def submit(self, *args, **kwargs):
            self.jobs += 1
            return self.pool.submit(*args, **kwargs)

    with process_pool(2) as pool:
        counted = Counted(pool)
        pooled = sensor_study(**options, executor=counted)
        pooled_front = tracking_front(**front_options, executor=counted)
    assert counted.jobs == 2 + 4   # every run a job

    def strip(rows):   # the wall times differ
        return [{k: v for k, v in r.items() if k != "seconds"} for r in rows]

    assert strip(pooled.rows) == strip(serial.rows) and len(serial.rows) == 2
    assert pooled.responses.keys() == serial.responses.keys()
    for key, response in serial.responses.items():
        assert np.array_equal(pooled.responses[key].outputs, response.outputs)
    assert strip(pooled_front.rows) == strip(front.rows) and len(front.rows) == 4
    assert all(r.get("error") is None for r in front.rows)
    with pytest.raises(ValueError, match="executor must be None"):
        tracking_front(executor="two")


def test_the_studies_on_the_rig_s_terms_refuse_a_short_run_and_a_bad_progress_first(
        monkeypatch):
    """A run of 2 s or less cannot give the square waves' metrics (the joints after 2 s:
    a numpy zero-size error before), and a progress that is not one is named: both before
    any design (a design here would raise)."""
    from tlfmctl.rig import fronts, sensing, tracking_front

    short = RUN.window(0.0, 1.5)

    def no_design(*args, **kwargs):
        raise AssertionError("designed before checking its inputs")

    with monkeypatch.context() as patch:
        patch.setattr(sensing, "design_gains", no_design)
        patch.setattr(fronts, "design_gains", no_design)
        with pytest.raises(ValueError, match=r"run must be longer than 2 s .* of 1.498 s"):
            sensor_study(run=short, controllers=("rigid_only",))
        with pytest.raises(ValueError, match="run must be longer than 2 s"):
            tracking_front(run=short, controllers=("rigid_only",))
        with pytest.raises(ValueError, match="progress must be None, True, False or a "):
            sensor_study(progress="bars")
        with pytest.raises(ValueError, match="progress must be None, True, False or a "):
            tracking_front(progress=1)
    # the square waves are the short run's only use: the paper's scenario still runs
    paper = sensor_study(run=short, controllers=("rigid_only",), scenarios=("paper",),
                         attribution=False, delay_margins=False)
    assert [r["scenario"] for r in paper.rows] == ["paper", "paper"]
