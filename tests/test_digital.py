"""Digital control: the controller as a discrete-time python-control system, the
sampled-data driver, and the sampled loop's linear analysis."""

import control as ct
import numpy as np
import pytest

from tlfmctl import TLFM, TLFMParams
from tlfmctl.analysis import delay_margin, loop_margins
from tlfmctl.closedloop import (CONTROLLERS, RATE_FILTER, SimulationDiverged,
                                create_digital_controller, design_gains, digital_controller,
                                linearize_loop, linearize_sampled_loop,
                                sampled_fast_gain, sampled_loop_at_plant_input, simulate)
from tlfmctl.controllers import paper_reference
from tlfmctl.laws import DigitalLawBatch
from tlfmctl.lmi import LMISolverError
from tlfmctl.studies import max_stable_sample_time, run_metrics

ARM = TLFM()
TS = 0.002


@pytest.fixture(scope="module")
def digital_gains(digital_composite_gains):
    return {c: digital_composite_gains if c == "composite"
            else design_gains(ARM, c, sample_time=TS) for c in CONTROLLERS
            if c != "computed_torque"}


@pytest.mark.parametrize("controller", list(CONTROLLERS))
def test_every_controller_is_a_discrete_time_system_with_the_named_signals(controller,
                                                                          digital_gains):
    gains = None if controller != "computed_torque" else design_gains(ARM, controller)
    if controller == "composite":
        gains = digital_gains["composite"]
    ctrl = digital_controller(ARM, controller, TS, gains)
    assert isinstance(ctrl, ct.NonlinearIOSystem) and ctrl.isdtime(strict=True)
    assert ctrl.dt == TS
    m = ARM.n_dof - 2
    assert ctrl.input_labels == (
        [f"theta[{i}]" for i in range(2)] + [f"dtheta[{i}]" for i in range(2)]
        + [f"eta[{j}]" for j in range(m)] + [f"deta[{j}]" for j in range(m)]
        + [f"theta_d[{i}]" for i in range(2)] + [f"dtheta_d[{i}]" for i in range(2)]
        + [f"ddtheta_d[{i}]" for i in range(2)])
    assert ctrl.output_labels == ["tau[0]", "tau[1]", "tau_s[0]", "tau_s[1]", "tau_f[0]",
                                  "tau_f[1]", "s[0]", "s[1]"]


@pytest.mark.parametrize("controller, digital", [
    ("composite", False), ("composite", True), ("rigid_only", False), ("rigid_only", True),
    ("computed_torque", False)])
def test_the_digital_law_is_the_continuous_blocks_at_a_sample(controller, digital,
                                                               digital_composite_gains):
    """The digital controller's law is the engine's kernel (`laws.DigitalLawBatch`); at a
    sample it is the continuous loop's IO blocks (slow law, then the fast law on its
    torque) evaluated on the rates it sees, to round-off: the two are written apart."""
    from tlfmctl.controllers import (computed_torque_system, fast_controller_system,
                                     reaching_law_system, smc_system)

    if digital:
        gains = (digital_composite_gains if controller == "composite" else
                 design_gains(ARM, controller, sample_time=TS))
    else:
        gains = design_gains(ARM, controller)
    ctrl = create_digital_controller(ARM, gains, controller, TS)
    if controller == "computed_torque":
        slow = computed_torque_system(ARM, gains.kp, gains.kd, lam=gains.lam)
    elif gains.reaching is not None:
        slow = reaching_law_system(ARM, gains.lam, *gains.reaching)
    else:
        slow = smc_system(ARM, gains.lam, gains.rho)
    m = ARM.n_dof - 2
    rng = np.random.default_rng(11)
    for _ in range(20):
        u = rng.normal(size=ctrl.ninputs) * 0.3
        x = 0.3 * rng.normal(size=ctrl.nstates)
        seen = u.copy()
        if ctrl.nstates:   # the rate filter's corner, as documented
            a = np.exp(-2 * np.pi * RATE_FILTER * TS)
            seen[2:4] = a * x[:2] + (1 - a) * u[2:4]
        out = slow.output(0.0, [], np.r_[seen[0:4], seen[4 + 2 * m:]])
        tau_f = (np.zeros(2) if gains.k is None or controller == "rigid_only" else
                 fast_controller_system(ARM, gains.k).output(
                     0.0, [], np.r_[seen[:4 + 2 * m], out[:2]]))
        want = np.concatenate([out[:2] + tau_f, out[:2], tau_f, out[2:]])
        np.testing.assert_allclose(ctrl.output(0.0, x, u), want, rtol=1e-11,
                                   atol=1e-12 * np.abs(want).max())


def test_the_controller_stepped_by_hand_equals_the_sampled_run(digital_gains):
    """Step the discrete system with its public methods on the run's own samples: the
    torques are the run's, to round-off, with and without a computation delay (0.2 s
    of it: the composite is designed without a delay, and with one its loop diverges at
    0.26 s, docs/model.md)."""
    for delay in (False, True):
        r = simulate(T=0.2 if delay else 0.3, sample_time=TS, output_dt=TS,
                     gains=digital_gains["composite"], delay=delay)
        ctrl = digital_controller(ARM, "composite", TS, digital_gains["composite"],
                                  delay=delay)
        n = ARM.n_dof
        xc = np.zeros(ctrl.nstates)
        for k, t in enumerate(r.time):
            x = r.states[:, k]
            u = np.concatenate([x[:2], x[n:n + 2], x[2:n], x[n + 2:]]
                               + [np.ravel(v) for v in paper_reference(t)])
            out = ctrl.output(t, xc, u)
            xc = ctrl.dynamics(t, xc, u)
            np.testing.assert_allclose(out[:2], [r.outputs["tau[0]"][k],
                                                 r.outputs["tau[1]"][k]],
                                       rtol=1e-12, atol=1e-12)
        assert np.array_equal(r.sample_times, TS * np.arange(100 if delay else 150))
    # the delay holds the first sample's torque at zero
    assert r.outputs["tau[0]"][0] == 0.0


def test_sampled_run_converges_to_the_continuous_one():
    """Computed torque (its continuous gains, no filter) sampled at T: the joint and tip
    errors against the continuous run shrink about in proportion to T."""
    gains = design_gains(ARM, "computed_torque")
    cont = simulate("computed_torque", T=0.4, gains=gains, output_dt=4e-4, rtol=1e-7,
                    atol=1e-11)
    errors = []
    for ts in (4e-4, 2e-4, 1e-4):
        r = simulate("computed_torque", T=0.4, gains=gains, sample_time=ts, output_dt=4e-4)
        errors.append(max(np.abs(r.outputs[f"{s}[{i}]"] - cont.outputs[f"{s}[{i}]"]).max()
                          / np.abs(cont.outputs[f"{s}[{i}]"]).max()
                          for s in ("theta", "tip") for i in range(2)))
    assert errors[0] > errors[1] > errors[2]
    assert 1.5 < errors[0] / errors[1] < 3.0 and 1.5 < errors[1] / errors[2] < 3.0
    assert errors[2] < 0.05


def test_sampled_loop_poles_tend_to_the_continuous_loops():
    """At a short T, log(z) / T of the sampled loop's slow poles are the continuous loop's
    poles (computed torque, continuous gains)."""
    gains = design_gains(ARM, "computed_torque")
    ts = 1e-5
    z = linearize_sampled_loop(ARM, gains, controller="computed_torque",
                               sample_time=ts).poles()
    s = np.log(z.astype(complex)) / ts
    cont = linearize_loop(ARM, gains, controller="computed_torque").poles()
    for p in cont[np.abs(cont) < 300]:
        assert np.min(np.abs(s - p)) < 1e-2 * abs(p) + 1e-3


def test_the_papers_continuous_design_is_unstable_at_2_ms():
    paper = design_gains(ARM)
    radius = np.abs(linearize_sampled_loop(ARM, paper, sample_time=TS).poles()).max()
    assert radius > 10
    with pytest.raises(SimulationDiverged, match="diverged at t = "):
        simulate(T=3.0, sample_time=TS, gains=paper)
    res = max_stable_sample_time(ARM, paper, theta2=[0.0, 1.0], points=13, rtol=0.05)
    assert res.bounded and 1e-6 < res.sample_time < 5e-5
    # the bracket's ends: stable just below, unstable just above
    assert max(r for t, r in res.scan if t <= res.sample_time) < 1
    assert min(r for t, r in res.scan if t > res.sample_time) >= 1


def test_the_digital_design_is_stable_at_2_ms_and_tracks(digital_gains):
    g = digital_gains["composite"]
    q, eps, boundary = g.reaching
    assert q * TS < 1 and boundary == pytest.approx(eps / q)   # Gao's condition
    grid = np.radians([-90.0, -45.0, 0.0, 45.0, 90.0])
    for t in grid:
        # q / 2: the reaching law outside its boundary layer (slope q, not 2 q); 2 q: the
        # 6 dB margin the design rule asks for (closedloop.SAMPLED_DESIGN_RATES)
        for rate in (q / 2, q, 2 * q):
            trial = type(g)(**{**g.__dict__, "reaching": (rate, eps, eps / rate)})
            assert np.abs(linearize_sampled_loop(ARM, trial, (np.pi / 4, t),
                                                 sample_time=TS).poles()).max() < 1
    r = simulate(T=10.0, sample_time=TS, gains=g, saturate=True)
    m = run_metrics(r)
    assert np.all(np.abs(r.outputs["tau[0]"]) <= ARM.params.torque_limit[0])
    # the target: less tip-deflection RMS than digital rigid-only on both links
    rigid = run_metrics(simulate("rigid_only", T=10.0, sample_time=TS, saturate=True,
                                 gains=digital_gains["rigid_only"]))
    assert np.all(np.array(m["rms_tip_deflection_m"])
                  < np.array(rigid["rms_tip_deflection_m"]))
    # joint 1 within 0.01 rad after 2 s; joint 2 (0.0051 rad here, docs/model.md; its
    # slow law converges at the q the sampled slow law allows) no worse than digital
    # rigid-only's (0.016): the fast law costs it no tracking
    assert m["max_abs_error_after_2s_rad"][0] < 0.01
    assert m["max_abs_error_after_2s_rad"][1] <= rigid["max_abs_error_after_2s_rad"][1]


def test_the_sampled_loop_refinement_lowers_its_cost_and_keeps_the_loop_stable(
        digital_gains):
    g = digital_gains["composite"]
    d = g.results["k_sampled"]
    assert d.start == "lmi" and d.cost < d.start_cost and d.cost < d.slow_cost
    assert d.radius < 1 and np.array_equal(g.k, d.gain)
    assert not np.array_equal(d.gain, g.results["k"].gain)
    # the design keeps the slow law of digital rigid-only: the comparison is the fast law
    assert g.reaching == digital_gains["rigid_only"].reaching
    # more modes than the design's: the extra modes' columns stay zero
    arm3 = TLFM(n_modes=3)
    g3 = design_gains(arm3, sample_time=TS)
    assert g3.design_modes == (2, 2) and g3.results["k_sampled"].radius < 1
    assert np.all(g3.k[:, [2, 5, 8, 11]] == 0) and np.any(g3.k != 0)
    with pytest.raises(ValueError, match="scales has unknown entry 'tips'"):
        sampled_fast_gain(ARM, g, scales={"tips": 1.0})
    with pytest.raises(ValueError, match="must be a digital design"):
        sampled_fast_gain(ARM, design_gains(ARM))


@pytest.mark.slow
def test_the_digital_design_is_the_same_whatever_the_last_bit(digital_gains):
    """Issue 19: the 2 ms composite designed with the payload mass changed by one part in
    1e12 has the same refined fast gain to 1e-6 relative (measured: 3e-10, the two made
    on OpenBLAS's Haswell and Sandybridge kernels; before the tie-break and the Newton
    steps the gains were 37 % apart). Its LMI start still moves (the min-gain bound is an infimum,
    docs/model.md): the refinement ends at the same point from either."""
    import dataclasses

    g = digital_gains["composite"]
    mass = ARM.params.payload_mass * (1 + 1e-12)
    other = design_gains(TLFM(dataclasses.replace(ARM.params, payload_mass=mass)),
                         sample_time=TS)
    assert np.linalg.norm(other.k - g.k) <= 1e-6 * np.linalg.norm(g.k)
    for d in (g.results["k_sampled"], other.results["k_sampled"]):
        assert d.newton_steps >= 1 and d.radius < 1


def test_the_loop_broken_at_the_plant_input_closes_to_the_sampled_loop(digital_gains):
    g = digital_gains["composite"]
    at = (np.pi / 4, -0.7)
    loop = sampled_loop_at_plant_input(ARM, g, at, sample_time=TS)
    assert loop.dt == TS and loop.input_labels == ["tau_in[0]", "tau_in[1]"]
    closed = ct.feedback(loop, np.eye(2))
    expected = linearize_sampled_loop(ARM, g, at, sample_time=TS).poles()
    got = closed.poles()
    assert np.allclose(np.sort_complex(got), np.sort_complex(expected), atol=1e-9)
    assert loop_margins(loop).closed_loop_stable
    # the paper's design, sampled: the same loop is unstable, its disk margin 0
    paper = loop_margins(sampled_loop_at_plant_input(ARM, design_gains(ARM), at,
                                                     sample_time=TS))
    assert not paper.closed_loop_stable and np.all(paper.disk_margin == 0)


@pytest.mark.parametrize("ts", [1e-3, 1e-2])
def test_discrete_margins_lose_the_hold_s_half_sample_of_phase(ts):
    """A zero-order hold is, to first order, a delay of T / 2: the sampled loop's phase
    margin is the continuous one less omega_c T / 2 at the gain crossover."""
    loop = ct.ss(ct.tf([20.0], [1.0, 3.0, 2.0]))
    cont = loop_margins(loop)
    disc = loop_margins(ct.sample_system(loop, ts, "zoh"))
    loss = np.degrees(cont.gain_crossover[0] * ts / 2)
    assert disc.closed_loop_stable
    assert cont.phase_margin[0] - disc.phase_margin[0] == pytest.approx(loss, rel=0.05)
    assert disc.gain_crossover[0] == pytest.approx(cont.gain_crossover[0], rel=0.02)


@pytest.mark.parametrize("kwargs, words", [
    (dict(sample_time=0.0), "sample_time must be positive"),
    (dict(sample_time=0.002, output_dt=0.0015), "output_dt = 0.0015 s must"),
    (dict(sample_time=0.003, T=0.01), "whole number of samples"),
    (dict(delay=True), "delay=True needs sample_time="),
    (dict(sample_time=0.002, roll_off=100.0), "roll_off= filters the continuous"),
])
def test_bad_arguments(kwargs, words):
    kwargs = {"T": 0.02, **kwargs}
    with pytest.raises(ValueError, match=words):
        simulate(**kwargs)


def test_bad_controller_arguments():
    with pytest.raises(ValueError, match="rate_filter must be a positive"):
        digital_controller(ARM, "rigid_only", TS, design_gains(ARM, "rigid_only"),
                           rate_filter=-1.0)
    with pytest.raises(ValueError, match="low and high must satisfy"):
        max_stable_sample_time(ARM, low=0.1, high=0.01)


def test_heavily_damped_arm_gets_the_substeps_its_fast_pole_needs():
    # issue 20 (BAD): with modal_damping = 0.3 (the top of rig.fit's bounds) an
    # overdamped mode's pole at -5,745 1/s outran the natural frequencies the RK4
    # sub-steps were chosen by (874 rad/s): the sampled run diverged at 20 ms
    from tlfmctl import TLFMParams
    from tlfmctl.stepping import fastest_pole, sample_substeps

    damped = TLFM(TLFMParams(modal_damping=0.3))
    n = sample_substeps(damped, TS)
    assert fastest_pole(damped) * TS / n <= 0.5 and n > sample_substeps(ARM, TS)
    # the free arm's fastest pole, independently: the state matrix at rest
    assert fastest_pole(damped) == pytest.approx(5745.4, rel=1e-3)
    g = design_gains(ARM, "rigid_only", sample_time=TS)
    res = simulate("rigid_only", arm=ARM, plant=damped, gains=g, sample_time=TS, T=0.5)
    assert np.all(np.isfinite(res.outputs)) and res.time[-1] == pytest.approx(0.5)
    # the replay of the rig's run on it (it diverged at 76 ms) takes the same rule
    from tlfmctl import rig

    run = rig.load_run(list(rig.SHIPPED_RUNS)[0]).window(0.0, 0.5)
    replayed = rig.replay(run, damped.params)
    assert all(np.all(np.isfinite(v)) for v in replayed.data.values())
    assert replayed.data["t_s"][-1] == pytest.approx(run.data["t_s"][-1])
    # an arm whose friction makes the held arm stiff keeps its ROS2 steps (L-stable):
    # the damped pole adds none there
    stiff = TLFM(rig.identified_params().replace(modal_damping=0.3))
    assert sample_substeps(stiff, TS) == sample_substeps(TLFM(rig.identified_params()), TS)


@pytest.mark.slow
def test_a_design_for_one_sample_of_delay_holds_with_and_without_it(
        digital_composite_gains):
    """design_gains(delay=True): the sampled loop linearised at rest, checked here
    independently of the design at the design grid's angles and their mirrors and at an
    angle between them, is stable with and without one sample of delay; the default
    design's delayed loop is not, and in a run its tips ring on (mm after 2 s)."""
    late = design_gains(ARM, sample_time=TS, delay=True)
    plain = digital_composite_gains
    assert late.results["delay"] and "delay" not in plain.results
    grid = np.radians([-90.0, -45.0, -20.0, 0.0, 20.0, 45.0, 90.0])

    def radius(g, theta2, delay):
        return float(np.abs(linearize_sampled_loop(ARM, g, (np.pi / 4, theta2),
                                                   sample_time=TS, delay=delay)
                            .poles()).max())

    assert max(radius(late, t, d) for t in grid for d in (False, True)) < 1
    assert max(radius(plain, t, True) for t in grid) > 1
    # analysis.delay_margin on the loop broken at the plant input says the same: the
    # default design tolerates no whole sample of input delay, the delay design one
    margins = {name: delay_margin(sampled_loop_at_plant_input(ARM, g, sample_time=TS))
               for name, g in (("late", late), ("plain", plain))}
    assert margins["plain"].samples == 0 and margins["late"].samples >= 1
    # the price: a slower reaching law than the undelayed design's
    assert late.reaching[0] < plain.reaching[0]
    runs = {name: run_metrics(simulate(T=6.0, sample_time=TS, gains=g, saturate=True,
                                       delay=True))
            for name, g in (("late", late), ("plain", plain))}
    tips = {n: np.array(m["max_abs_tip_deflection_after_2s_m"]) for n, m in runs.items()}
    assert np.all(tips["late"] < 5e-4) and np.all(tips["plain"] > 1e-3)
    assert np.all(np.array(runs["late"]["max_abs_error_after_2s_rad"]) < 0.02)
    with pytest.raises(ValueError, match="delay=True designs for one sample"):
        design_gains(ARM, delay=True)


@pytest.mark.slow
def test_a_disk_margin_design_holds_the_perturbed_loops_and_widens_the_margins():
    """design_gains(disk_margin=0.5) on a one-mode arm (a small design; the datasheet
    arm's numbers are in design_gains' docstring): the loop broken at the plant input
    and closed again through each joint's torque multiplied as a disk margin of 0.5
    stands for (gain 0.6 and 1.67, phase 28 deg) is stable, checked here from the loop
    (`sampled_loop_at_plant_input`, not the design's own model) at the design angle and
    at two angles between the design's; the default design loses at least one of those
    loops, and its balanced disk margins (`loop_margins`) are narrower at each joint."""
    from tlfmctl.closedloop.refinement import disk_multipliers

    arm = TLFM(n_modes=1)
    plain = design_gains(arm, sample_time=TS)
    robust = design_gains(arm, sample_time=TS, disk_margin=0.5)
    assert robust.results["disk_margin"] == 0.5 and "disk_margin" not in plain.results
    at = (np.pi / 4, np.pi / 6)

    def radius(g, theta, f):
        loop = sampled_loop_at_plant_input(arm, g, theta, sample_time=TS)
        m = np.linalg.inv(np.eye(2) + f @ loop.D)
        return float(np.abs(np.linalg.eigvals(loop.A - loop.B @ m @ f @ loop.C)).max())

    angles = [at, (np.pi / 4, np.radians(-45.0)), (np.pi / 4, np.radians(75.0))]
    assert max(radius(robust, th, f) for th in angles for f in disk_multipliers(0.5)) < 1
    assert max(radius(plain, th, f) for th in angles for f in disk_multipliers(0.5)) > 1
    assert radius(robust, at, np.eye(2)) < 1
    margins = {n: loop_margins(sampled_loop_at_plant_input(arm, g, at, sample_time=TS))
               .disk_margin for n, g in (("plain", plain), ("robust", robust))}
    assert np.all(margins["robust"] > margins["plain"] + 0.1), margins
    # more than the default slow law holds: the fast-gain refinement says so, with the
    # slow law's radius; design_gains slows the slow law until a start holds
    with pytest.raises(LMISolverError, match="no start for the fast gain"):
        sampled_fast_gain(arm, plain, disk_margin=1.2)
    for options, words in (({"disk_margin": 0.5}, "needs sample_time"),
                           ({"disk_margin": 2.0, "sample_time": TS}, r"in \(0, 2\)"),
                           ({"disk_margin": float("nan"), "sample_time": TS}, "disk_margin")):
        with pytest.raises(ValueError, match=words):
            design_gains(arm, **options)
    with pytest.raises(ValueError, match="'rigid_only' does not have"):
        design_gains(arm, "rigid_only", sample_time=TS, disk_margin=0.5)


def test_gains_run_at_the_sample_time_they_were_designed_for():
    """A digital design is tuned to its T (issue 20: a run refuses gains made for another):
    at another sample time, or in a continuous run, it is refused by name, unless the
    caller asks to resample it, as the sample-time scan does; continuous gains run at any
    sample time."""
    from tlfmctl.engine import DigitalLawBatch

    gains = design_gains(ARM, "rigid_only", sample_time=TS)
    for call in (lambda: simulate("rigid_only", T=0.02, gains=gains, sample_time=0.004),
                 lambda: digital_controller(ARM, "rigid_only", 0.001, gains),
                 lambda: DigitalLawBatch(ARM, gains, "rigid_only", 0.004)):
        with pytest.raises(ValueError,
                           match=r"designed for sample_time = 0.002 s, not 0.00[14] s"):
            call()
    with pytest.raises(ValueError, match=r"0.002 s \(a digital design\): run them with "
                                         r"sample_time=0.002"):
        simulate("rigid_only", T=0.02, gains=gains)
    # on purpose: the 2 ms law run at 4 ms (what the sample-time scan measures)
    slow = linearize_sampled_loop(ARM, gains, controller="rigid_only", sample_time=0.004,
                                  resample=True)
    assert slow.dt == 0.004
    paper = design_gains(ARM, "rigid_only")
    assert digital_controller(ARM, "rigid_only", 0.004, paper).dt == 0.004


def test_gains_run_on_the_design_model_they_were_designed_on():
    """A digital design carries its design model's fingerprint (issue 20): a controller
    built on another arm refuses it by name, unless the caller changes the model on
    purpose; a plant it does not know goes in as plant= and runs; continuous gains and
    gains built by hand run on any arm, and the model survives a round trip through a
    file."""
    from tlfmctl.engine import DigitalLawBatch
    from tlfmctl.registry import Gains

    gains = design_gains(ARM, "rigid_only", sample_time=TS)
    assert gains.design_model == ARM.fingerprint
    heavy = TLFM(TLFMParams(payload_mass=0.5))
    for call in (lambda: digital_controller(heavy, "rigid_only", TS, gains),
                 lambda: simulate("rigid_only", arm=heavy, T=0.02, gains=gains,
                                  sample_time=TS),
                 lambda: DigitalLawBatch(heavy, gains, "rigid_only", TS)):
        with pytest.raises(ValueError, match="gains were designed on another arm"):
            call()
    assert digital_controller(heavy, "rigid_only", TS, gains, remodel=True).dt == TS
    DigitalLawBatch(heavy, gains, "rigid_only", TS, remodel=True)
    run = simulate("rigid_only", arm=ARM, plant=heavy, T=0.02, gains=gains, sample_time=TS)
    assert np.all(np.isfinite(run.outputs))
    back = Gains.from_dict(gains.to_dict())
    assert back.design_model == gains.design_model
    with pytest.raises(ValueError, match="another arm"):
        back.check_model(TLFM(n_modes=3))
    paper = design_gains(ARM, "rigid_only")
    assert digital_controller(heavy, "rigid_only", TS, paper).dt == TS
    assert design_gains(heavy, "rigid_only").design_model == heavy.fingerprint


def test_coulomb_friction_stays_out_of_every_rest_linearisation():
    """The smoothed friction F tanh(theta' / v_s) linearises at rest to a viscous
    F / v_s that locks the joints (a pole near -F / (v_s J), millions of 1/s); every
    rest linearisation leaves it out (issue 22): the arm with it and its twin without
    it have the same sampled plant and the same loop, and gains designed on one run on
    the other."""
    from tlfmctl.closedloop.linear import sampled_plant
    from tlfmctl.controllers import plant_system

    rough = TLFM(TLFMParams(joint_coulomb=(0.4, 0.3)))
    twin = rough.without_coulomb()
    assert twin.params.joint_coulomb == (0.0, 0.0) and twin.n_modes == rough.n_modes
    assert twin.params.replace(joint_coulomb=(0.4, 0.3)) == rough.params
    x0 = np.zeros(2 * rough.n_dof)
    locked = np.abs(np.linalg.eigvals(plant_system(rough).linearize(x0, np.zeros(4)).A))
    free = np.abs(np.linalg.eigvals(plant_system(twin).linearize(x0, np.zeros(4)).A))
    assert locked.max() > 1e5 > 1e3 > free.max()       # what the design must not see
    assert np.array_equal(sampled_plant(rough, (0.3, 0.5), TS).A,
                          sampled_plant(twin, (0.3, 0.5), TS).A)
    gains = design_gains(rough, "rigid_only", sample_time=TS)
    assert gains.design_model == twin.fingerprint
    for arm in (rough, twin):
        loop = linearize_sampled_loop(arm, gains, controller="rigid_only", sample_time=TS)
        assert np.array_equal(loop.A, linearize_sampled_loop(
            twin, gains, controller="rigid_only", sample_time=TS).A)
    continuous = design_gains(rough, "rigid_only")
    assert np.array_equal(linearize_loop(rough, continuous, controller="rigid_only").A,
                          linearize_loop(twin, continuous, controller="rigid_only").A)


@pytest.mark.slow
def test_a_design_on_the_identified_arm_as_it_is_does_what_the_design_without_friction_does():
    """Issue 22's first thing a user tries: the digital composite designed directly on
    TLFM(identified_params()), Coulomb friction in, run on that arm with the rig's
    sensors and drives (output feedback, the paper's scenario): within 10 % of the
    design made without the friction (`rig.design_params`, the sensor study's) in tip
    RMS, and both joints within 0.01 rad after 2 s. Designed through the friction's
    rest linearisation (before), it left 1.58 / 1.26 mm against 0.97 / 0.79 and joint 2
    0.036 rad off."""
    from tlfmctl.rig import design_params, identified_params
    from tlfmctl.sensors import Sensors
    from tlfmctl.studies import run_metrics

    ident = identified_params()
    plant = TLFM(ident)
    tips = {}
    for name, arm in (("as it is", plant), ("without friction", TLFM(design_params(ident)))):
        gains = design_gains(arm, "composite", sample_time=TS)
        run = simulate("composite", arm=arm, plant=plant, gains=gains, sample_time=TS,
                       saturate="current", sensors=Sensors())
        m = run_metrics(run, ident)
        assert max(m["max_abs_error_after_2s_rad"]) < 0.01, name
        tips[name] = np.array(m["rms_tip_deflection_m"])
    assert np.all(np.abs(tips["as it is"] / tips["without friction"] - 1) < 0.1), tips


@pytest.mark.slow
def test_integral_action_drives_the_joints_through_coulomb_friction_to_the_reference():
    """Issue 22's friction offset: on the identified arm (Coulomb friction 0.39 / 0.36 N m)
    with full state, the digital composite leaves joint 2 off the paper's reference
    after it has stopped (the reaching law's torque at the offset is what the friction
    holds: measured 0.125 rad at 6 s); with ``integral=True`` the sliding variable
    carries lambda_I times the summed error, which grows until the joint moves, and the
    joints end on the reference (measured 6e-5 / 6e-4 rad). The law's integral states
    are the sum of T e over the samples, and the sampled loop stays stable at every
    design angle (the design chose its reaching rate and fast gain with them in)."""
    from tlfmctl.rig import identified_params

    arm = TLFM(identified_params())
    plain = design_gains(arm, "composite", sample_time=TS)
    gains = design_gains(arm, "composite", sample_time=TS, integral=True)
    assert plain.integral is None
    np.testing.assert_allclose(gains.integral, gains.lam @ gains.lam / 4)
    end = {}
    for name, g in (("plain", plain), ("integral", gains)):
        run = simulate("composite", T=6.0, arm=arm, gains=g, sample_time=TS, output_dt=TS,
                       saturate=True)
        theta = run.outputs[[run.output_labels.index(f"theta[{i}]") for i in range(2)]]
        wanted = run.outputs[[run.output_labels.index(f"theta_d[{i}]") for i in range(2)]]
        end[name] = np.abs(theta - wanted)[:, -1]
    assert end["plain"][1] > 0.05, end
    assert np.all(end["integral"] < 2e-3), end
    ctrl = digital_controller(arm, "composite", TS, gains)
    assert ctrl.state_labels == ["dtheta_f[0]", "dtheta_f[1]", "e_int[0]", "e_int[1]"]
    # the integral state is T times the sum of the errors the law saw before each sample
    # (the controller's state is not recorded: step the controller on the run's samples)
    x, total = np.zeros(ctrl.nstates), np.zeros(2)
    n = arm.n_dof
    for k, t in enumerate(run.time[:200]):
        states = run.states[:, k]
        ref = np.concatenate([np.ravel(v) for v in paper_reference(t)])
        u = np.concatenate([states[:2], states[n:n + 2], states[2:n], states[n + 2:], ref])
        np.testing.assert_allclose(x[2:], TS * total, rtol=1e-12, atol=1e-15)
        total += states[:2] - ref[:2]
        x = ctrl.dynamics(t, x, u)
    for theta2 in (np.pi / 6, 0.0, -np.pi / 2):
        loop = linearize_sampled_loop(arm, gains, (np.pi / 4, theta2),
                                      controller="composite", sample_time=TS)
        assert np.abs(loop.poles()).max() < 1, theta2
    with pytest.raises(ValueError, match="integral=True adds integral action .* needs "
                                         "sample_time="):
        design_gains(arm, integral=True)
    with pytest.raises(ValueError, match="'computed_torque' does not have"):
        design_gains(arm, "computed_torque", sample_time=TS, integral=True)
    with pytest.raises(ValueError, match="integral must be"):
        design_gains(arm, sample_time=TS, integral="yes")
    with pytest.raises(ValueError, match="gains mix designs with and without integral"):
        DigitalLawBatch(arm, [plain, gains], "composite", TS)


def test_the_sampled_loop_refinement_runs_on_one_blas_thread(digital_composite_gains,
                                                             monkeypatch):
    """sampled_fast_gain, called on its own (not through design_gains), holds BLAS to one
    thread like the design that calls it (`workers.one_blas_thread`): its round-off
    then does not depend on the core count."""
    from threadpoolctl import threadpool_info, threadpool_limits

    from tlfmctl.closedloop import refinement, sampled_fast_gain

    seen = []

    def probe(*args):
        seen.append({p["num_threads"] for p in threadpool_info() if p["user_api"] == "blas"})
        raise RuntimeError("probed")

    monkeypatch.setattr(refinement, "_design_loops", probe)
    with threadpool_limits(limits=2, user_api="blas"), pytest.raises(RuntimeError,
                                                                     match="probed"):
        sampled_fast_gain(ARM, digital_composite_gains)
    assert seen and seen[0] <= {1}
