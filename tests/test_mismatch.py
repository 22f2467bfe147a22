"""The controller's model apart from the plant: which arm is integrated, what the
controller is fed, spillover, and the studies that vary only the plant."""

import dataclasses

import numpy as np
import pytest
from scipy.integrate import quad

from tlfmctl import TLFM, TLFMParams
from tlfmctl.closedloop import (BATCH_MIN, SENSOR_BLOCK, FusedClosedLoop, closed_loop,
                                design_gains, linearize_loop, loop_at_plant_input, simulate)
from tlfmctl.controllers import modal_map, paper_reference, smc_system
from tlfmctl.modes import arm_modes, mode_projection
from tlfmctl.studies import (closed_loop_sweep, model_mismatch, monte_carlo,
                             monte_carlo_plant, run_metrics, spillover_study)

ARM = TLFM()
HEAVY = TLFMParams(payload_mass=0.45, flexural_rigidity=(2.3, 0.52), modal_damping=0.01)


@pytest.fixture(scope="module")
def gains():
    return design_gains(ARM)


@pytest.fixture(scope="module")
def lmi_gains(gains):
    """The default design with its LMI fast gain (before the refinement on the whole loop:
    ||k|| about 6, against the refined 3)."""
    return dataclasses.replace(gains, k=gains.results["k"].gain)


@pytest.fixture(scope="module")
def heavy_run(gains):
    """The nominal composite controller on a heavier, stiffer-link-2 plant with three
    modes per link, recorded every 0.1 ms at tight tolerances (rtol 1e-7: the residual
    of the equations below is 1.35e-3 at rtol 1e-7, 1e-8 and 1e-9 alike, the central
    differences' error, measured 2026-12-21; 1e-9 took three times as long)."""
    plant = TLFM(HEAVY, 3)
    return plant, simulate(T=0.4, gains=gains, plant=plant, output_dt=1e-4, rtol=1e-7,
                           atol=1e-11)


def test_default_plant_is_the_design_model_bit_for_bit(gains):
    a = simulate(T=0.3, gains=gains)
    b = simulate(T=0.3, gains=gains, plant=TLFM())
    np.testing.assert_array_equal(a.outputs, b.outputs)
    assert SENSOR_BLOCK not in closed_loop(ARM, gains, plant=TLFM()).syslist_index


def test_the_recorded_trajectory_obeys_the_plants_equations(heavy_run):
    """(a) Accelerations from the recorded rates (central differences) against
    plant.accelerations on the recorded torques: the plant's equations hold; the design
    model's (same state layout on a two-mode heavy plant, below) do not."""
    plant, r = heavy_run
    n = plant.n_dof
    assert r.states.shape[0] == 2 * n and r.n_modes == (3, 3) and r.design_modes == (2, 2)
    assert [f"eta[{j}]" for j in range(6)] == [s for s in r.output_labels if s.startswith("eta")]
    dt = r.time[1] - r.time[0]
    q, qd = r.states[:n].T, r.states[n:].T
    tau = np.stack([r.outputs[f"tau[{i}]"] + r.outputs[f"d[{i}]"] for i in range(2)], axis=1)
    keep = slice(200, -1)          # past the first 20 ms (the start-up spike)
    measured = (qd[2:] - qd[:-2]) / (2 * dt)
    model = plant.accelerations(q[1:-1], qd[1:-1], tau[1:-1])
    scale = np.abs(measured[keep]).max(axis=0)
    residual = np.abs(measured[keep] - model[keep]).max(axis=0) / scale
    assert residual.max() < 5e-3, residual


@pytest.mark.slow
def test_a_plant_the_controller_does_not_know_is_integrated_not_the_model(gains):
    plant = TLFM(HEAVY)
    r = simulate(T=0.4, gains=gains, plant=plant, output_dt=1e-4, rtol=1e-7, atol=1e-11)
    n = plant.n_dof
    q, qd = r.states[:n].T, r.states[n:].T
    tau = np.stack([r.outputs[f"tau[{i}]"] + r.outputs[f"d[{i}]"] for i in range(2)], axis=1)
    measured = (qd[2:] - qd[:-2]) / (2 * (r.time[1] - r.time[0]))
    keep = slice(200, -1)

    def residual(arm):
        model = arm.accelerations(q[1:-1], qd[1:-1], tau[1:-1])
        return (np.abs(measured[keep] - model[keep]).max(axis=0)
                / np.abs(measured[keep]).max(axis=0)).max()

    assert residual(plant) < 5e-3
    assert residual(ARM) > 100 * residual(plant)


def test_the_slow_torque_is_the_design_models_smc_on_the_recorded_signals(heavy_run, gains):
    """(b) tau_s recorded = smc_system(<design arm>) on the recorded joint signals and the
    reference: the SMC computes with the nominal arm's M_s, h_s, not the plant's."""
    plant, r = heavy_run
    smc = smc_system(ARM, gains.lam, gains.rho)
    wrong = smc_system(TLFM(HEAVY), gains.lam, gains.rho)
    ours, theirs = [], []
    for k in range(0, r.time.size, 97):
        t = r.time[k]
        _, _, ddref = paper_reference(t)
        u = np.concatenate([[r.outputs[f"{s}[{i}]"][k] for i in range(2)]
                            for s in ("theta", "dtheta", "theta_d")]
                           + [paper_reference(t)[1], ddref])
        recorded = np.array([r.outputs[f"tau_s[{i}]"][k] for i in range(2)])
        ours.append(np.abs(smc.output(t, [], u)[:2] - recorded).max())
        theirs.append(np.abs(wrong.output(t, [], u)[:2] - recorded).max())
    assert max(ours) < 1e-12
    assert max(theirs) > 1e-3


@pytest.mark.slow
def test_a_monte_carlo_draw_is_the_direct_run_exactly():
    """(c) Draw i of monte_carlo equals simulate(plant=result.plant(i),
    method=result.methods[i]) bit for bit: Radau for a mode count drawn fewer than
    BATCH_MIN times, else the batched continuous engine ("RODAS4"), which is Radau's run
    to its tolerance (the tip after 2 s within 1e-4 relative; measured: 1e-5)."""
    mc = monte_carlo(2, T=2.1, seed=5)
    assert mc.methods == ["Radau", "Radau"]   # two mode counts, one draw each
    for i in range(2):
        plant = mc.plant(i)
        assert plant.n_modes == (mc.draws[i]["modes_1"], mc.draws[i]["modes_2"])
        r = simulate("composite", T=2.1, arm=TLFM(mc.params, mc.n_modes), gains=mc.gains,
                     plant=plant)
        assert run_metrics(r, plant.params) == mc.metrics[i]
    ranges = {"modes_1": (2, 2), "modes_2": (2, 2)}
    batched = monte_carlo(BATCH_MIN, T=2.1, seed=5, ranges=ranges)
    assert batched.methods == ["RODAS4"] * BATCH_MIN
    # in batches of one (chunk=1) the same numbers: the method is the mode count's
    assert monte_carlo(BATCH_MIN, T=2.1, seed=5, ranges=ranges, chunk=1).metrics == \
        batched.metrics
    key, last = "max_abs_tip_deflection_after_2s_m", BATCH_MIN - 1
    run = dict(T=2.1, arm=TLFM(mc.params, mc.n_modes), gains=mc.gains,
               plant=batched.plant(last))
    r = simulate("composite", method="RODAS4", **run)
    assert run_metrics(r, batched.plant(last).params) == batched.metrics[last]
    radau = run_metrics(simulate("composite", **run), batched.plant(last).params)[key]
    np.testing.assert_allclose(batched.metrics[last][key], radau, rtol=1e-4)
    assert mc.stable_fraction == 1.0
    assert mc.plot().axes.shape == (3, 4)
    told = monte_carlo(1, T=2.1, seed=5, controller_model="plant")
    assert told.draws[0] == mc.draws[0] and told.metrics[0] != mc.metrics[0]


def test_a_digital_monte_carlo_whose_controller_knows_the_plant_runs_each_draw():
    """controller_model="plant" with sample_time: the nominal digital gains on each
    plant's own model (the controller's model changed on purpose, not a run refused as
    gains made for another arm); each draw is its direct run with remodel=True, and its
    sampled loop's linearisation is computed (not left NaN)."""
    ts = 0.002
    gains = design_gains(ARM, "rigid_only", sample_time=ts)
    ranges = {"modes_1": (2, 2), "modes_2": (2, 2)}
    mc = monte_carlo(2, T=0.3, seed=4, ranges=ranges, gains=gains, sample_time=ts,
                     controller="rigid_only", controller_model="plant")
    assert not any(mc.diverged) and np.all(np.isfinite(mc.max_real))
    for i in range(2):
        plant = mc.plant(i)
        r = simulate("rigid_only", T=0.3, arm=TLFM(plant.params), gains=gains, plant=plant,
                     sample_time=ts, remodel=True)
        for key, value in run_metrics(r, plant.params).items():
            np.testing.assert_allclose(mc.metrics[i][key], value, rtol=1e-9, atol=1e-15)
    with pytest.raises(ValueError, match="designed on another arm"):
        simulate("rigid_only", T=0.3, arm=TLFM(mc.plant(0).params), gains=gains,
                 sample_time=ts)


def test_monte_carlo_plant_changes_what_the_draw_says():
    draw = {"payload_mass": 0.3, "payload_inertia": 5e-5, "rigidity_scale_1": 0.9,
            "rigidity_scale_2": 1.1, "elbow_mass_scale": 1.05, "modal_damping": 0.04,
            "modes_1": 4, "modes_2": 3}
    p = TLFMParams()
    arm = monte_carlo_plant(p, draw)
    assert arm.n_modes == (4, 3)
    assert arm.params.flexural_rigidity == pytest.approx(
        (0.9 * p.flexural_rigidity[0], 1.1 * p.flexural_rigidity[1]))
    assert arm.params.elbow_mass == pytest.approx(1.05 * p.elbow_mass)
    assert (arm.params.payload_mass, arm.params.payload_inertia,
            arm.params.modal_damping) == (0.3, 5e-5, 0.04)


def test_projection_is_the_least_squares_fit_in_the_design_models_inner_product():
    """Independent check by adaptive quadrature: the residual of the fitted deflection is
    orthogonal to every design mode in <f, g> = int rho f g + M f(l) g(l) + J f' g'."""
    design = arm_modes(TLFMParams(), 2)[1]
    plant = arm_modes(HEAVY, 3)[1]
    t = mode_projection(design, plant)
    eta = np.array([1.0, -0.4, 0.2])          # any plant deflection
    coords = t @ eta
    lp, lc = plant.length, design.length

    def residual(x, derivative=0):
        w = plant.shape(x * lp / lc, derivative) @ eta * (lp / lc) ** derivative
        return w - design.shape(x, derivative) @ coords

    for j in range(2):
        inner = quad(lambda x: design.density * residual(x) * design.shape(x)[j], 0, lc,
                     epsabs=1e-14)[0]
        inner += design.tip_mass * residual(lc) * design.tip_value[j]
        inner += design.tip_inertia * residual(lc, 1) * design.tip_slope[j]
        assert abs(inner) < 1e-10
    # same link, more modes: the first ones passed on, the higher ones invisible
    same = mode_projection(design, arm_modes(TLFMParams(), 4)[1])
    np.testing.assert_allclose(same, np.eye(2, 4), atol=1e-11)
    np.testing.assert_array_equal(modal_map(ARM, TLFM(n_modes=4))[:, [2, 3, 6, 7]], 0.0)


def test_point_sensing_passes_through_the_measurements():
    plant = TLFM(n_modes=4)
    points = np.array([0.3, 0.8])
    t = modal_map(ARM, plant, points)
    eta = np.random.default_rng(3).normal(size=8)
    coords = t @ eta
    for link, (c, p) in enumerate(zip(ARM.modes, plant.modes)):
        cs = slice(2 * link, 2 * link + 2)
        ps = slice(4 * link, 4 * link + 4)
        np.testing.assert_allclose(c.shape(points * c.length).T @ coords[cs],
                                   p.shape(points * p.length).T @ eta[ps], rtol=1e-10)
    assert np.abs(t[:, [2, 3, 6, 7]]).max() > 1.0    # the higher modes leak in


def test_fused_loop_equals_the_interconnection_with_plant_sensor_and_roll_off(gains):
    plant = TLFM(HEAVY, 3)
    options = dict(plant=plant, sensor_points=(0.25, 0.5), roll_off=150.0)
    plain = closed_loop(ARM, gains, ordered=False, **options)
    ordered = closed_loop(ARM, gains, **options)
    fused = FusedClosedLoop(ARM, gains, **options)
    assert plain.nstates == 2 * plant.n_dof + 2
    x = 1e-3 * np.random.default_rng(2).normal(size=plain.nstates)
    x[:2] = (0.3, -0.4)
    np.testing.assert_allclose(ordered._rhs(0.4, x, []), plain._rhs(0.4, x, []), rtol=1e-12)
    np.testing.assert_allclose(fused(0.4, x), plain._rhs(0.4, x, []), rtol=1e-12)
    np.testing.assert_allclose(fused.signals(0.4, x), plain._out(0.4, x, []), rtol=1e-12)


def test_roll_off_converges_to_the_unfiltered_loop(gains):
    """As the corner frequency grows the rolled-off run tends to the plain one."""
    plain = simulate(T=0.5, gains=gains)
    gaps = []
    for corner in (500.0, 2000.0, 8000.0):
        r = simulate(T=0.5, gains=gains, roll_off=corner)
        gaps.append(max(np.abs(r.outputs[f"tip[{i}]"] - plain.outputs[f"tip[{i}]"]).max()
                        for i in range(2)))
    assert gaps[0] > gaps[1] > gaps[2]
    assert gaps[2] < 0.05 * max(np.abs(plain.outputs["tip[0]"]).max(), 1e-9)


def test_a_low_roll_off_destabilises_through_its_phase_lag(gains, lmi_gains):
    """Point sensing at quarter- and mid-span on a three-mode plant, the LMI gain: stable at
    rest without a roll-off, unstable with a 100 Hz one (lag at the leaked 146-154 Hz
    modes). The default's refined gain holds with both."""
    plant = TLFM(n_modes=3)
    opts = dict(plant=plant, sensor_points=(0.25, 0.5))
    assert linearize_loop(ARM, lmi_gains, **opts).poles().real.max() < 0
    assert linearize_loop(ARM, lmi_gains, roll_off=100.0, **opts).poles().real.max() > 0
    for roll_off in (None, 100.0):
        assert linearize_loop(ARM, gains, roll_off=roll_off, **opts).poles().real.max() < 0


def test_spillover_through_point_sensing_and_none_through_the_whole_field(gains, lmi_gains):
    """On three-mode plants: the whole field projected on the design's modes leaves the run
    as on the design model; sensing at quarter- and mid-span destabilises the LMI gain at
    the run's start (stable at rest), not the default's refined one."""
    res = spillover_study(designs={"LMI gain": lmi_gains.k, "default": gains.k},
                          plant_modes=(3,), sensor_points=(None, (0.25, 0.5)),
                          theta2=[0.0, 1.0], T=2.1)
    rows = {(r["design"], str(r["sensing"])): r for r in res.rows()}
    assert len(rows) == 4
    for design, g in (("LMI gain", lmi_gains), ("default", gains)):
        whole = next(r for (d, _), r in rows.items() if d == design and "whole" in _)
        assert whole["stable"] and whole["max_real"] < 0
        nominal = run_metrics(simulate(T=2.1, gains=g))["max_abs_tip_deflection_after_2s_m"]
        np.testing.assert_allclose(whole["tip_after_2s_m"], nominal, rtol=1e-3)
        # the third modes' closed-loop poles: one per link, near their clamped frequencies
        hz = {(row[0], row[1]): row[4] for row in whole["higher_modes"]}
        assert set(hz) == {(1, 3), (2, 3)}
        for link, mode in hz:
            clamped = TLFM(n_modes=3).modes[link - 1].omega[2] / (2 * np.pi)
            assert hz[(link, mode)] == pytest.approx(clamped, rel=0.02)
    points = {d: r for (d, sensing), r in rows.items() if "whole" not in sensing}
    # stable at rest, yet the LMI gain's run diverges: the instability is away from rest
    assert points["LMI gain"]["max_real"] < 0 and not points["LMI gain"]["stable"]
    assert "diverged" in points["LMI gain"]["error"]
    assert points["LMI gain"]["start_max_real"] > 1e3
    assert points["default"]["stable"] and points["default"]["error"] is None
    assert res.plot().axes.shape == (1, 2)


def test_sweeps_keep_the_nominal_controller_unless_told(gains):
    grid = [0.0, 0.8]
    nominal = closed_loop_sweep(ARM, gains, grid, payload_mass=[0.157, 0.5])
    told = closed_loop_sweep(ARM, gains, grid, payload_mass=[0.157, 0.5],
                             controller_model="plant")
    np.testing.assert_allclose(nominal.max_real[0], told.max_real[0], rtol=1e-9)
    assert not np.allclose(nominal.max_real[1], told.max_real[1], rtol=1e-3)
    # the nominal row equals a direct linearisation on that plant
    direct = linearize_loop(ARM, gains, (np.pi / 4, 0.8),
                            plant=TLFM(TLFMParams(payload_mass=0.5))).poles().real.max()
    assert nominal.max_real[1, 1] == pytest.approx(direct, rel=1e-9)


def test_loop_at_plant_input_of_another_plant_closes_to_its_linearised_loop(gains):
    import control as ct

    plant = TLFM(HEAVY, 3)
    loop = loop_at_plant_input(ARM, gains, plant=plant)
    closed = ct.feedback(loop, np.eye(2)).poles()
    direct = linearize_loop(ARM, gains, plant=plant).poles()
    closed, direct = (p[np.argsort(np.abs(p))] for p in (closed, direct))
    np.testing.assert_allclose(closed[:-1], direct[:-1], rtol=1e-4)


def test_model_mismatch_runs_each_controller_on_each_case():
    res = model_mismatch(controllers=["composite"], cases={
        "heavy": {"plant": {"payload_mass": 0.5}}, "heavy known": {
            "plant": {"payload_mass": 0.5}, "design": {"payload_mass": 0.5}}}, T=2.1)
    assert res.errors == {("composite", "heavy"): None, ("composite", "heavy known"): None}
    direct = simulate(T=2.1, plant=TLFM(TLFMParams(payload_mass=0.5)))
    assert res.metrics[("composite", "heavy")] == run_metrics(direct, TLFMParams(payload_mass=0.5))
    assert res.gain_norm[("composite", "heavy known")] != res.gain_norm[("composite", "heavy")]
    assert res.plot().axes.shape == (1, 2)


@pytest.mark.parametrize("call, words", [
    (lambda g: simulate(T=0.1, gains=g, plant=TLFMParams()), "plant must be a TLFM"),
    (lambda g: simulate(T=0.1, gains=g, plant=TLFM(n_modes=(2, 1))),
     r"plant has n_modes=\(2, 1\), fewer than the design model's \(2, 2\)"),
    (lambda g: closed_loop(ARM, g, plant="arm"), "plant must be a TLFM"),
    (lambda g: linearize_loop(ARM, g, plant=TLFM(n_modes=1)), "plant has n_modes"),
    (lambda g: simulate(T=0.1, gains=g, plant=TLFM(n_modes=3), sensor_points=(0.5,)),
     "one position per design mode"),
    (lambda g: simulate(T=0.1, gains=g, sensor_points=(0.5, 1.5)), "fractions of the link"),
    (lambda g: simulate(T=0.1, gains=g, roll_off=-5.0), "corner must be a positive"),
    (lambda g: simulate(T=0.1, arm=TLFM(n_modes=3), plant=TLFM()),
     r"plant has n_modes=\(2, 2\), fewer than the design model's"),
    (lambda g: simulate(T=0.1, arm=TLFM(n_modes=3), gains=g, plant=TLFM(n_modes=3)),
     r"gains have a fast gain of shape \(2, 8\)"),
    (lambda g: monte_carlo(1, T=0.1, ranges={"modes_1": (1, 3)}), "fewer modes than the design"),
    (lambda g: monte_carlo(1, T=0.1, ranges={"modes_2": (2.5, 3)}), "whole mode counts"),
    (lambda g: monte_carlo(1, T=0.1, controller_model="truth"), "controller_model must be"),
    (lambda g: closed_loop_sweep(ARM, g, [0.0], controller_model=None),
     "controller_model must be"),
    (lambda g: spillover_study(plant_modes=(1,)), "plant_modes must hold"),
    (lambda g: model_mismatch(cases={"x": {"payload": 1}}), "cases\\['x'\\] must be"),
])
def test_bad_input_names_the_argument(call, words, gains):
    with pytest.raises(ValueError, match=words):
        call(gains)
