"""The batched sampled-data engine: each member is its single run, a diverged member is
stopped while the others go on, and the model's batch is the model."""

import dataclasses

import numpy as np
import pytest

from tlfmctl import TLFM, TLFMParams, rig, simulate
from tlfmctl.closedloop import SimulationDiverged, design_gains, sample_substeps
from tlfmctl.engine import ArmBatch, DigitalLawBatch, sampled_batch_response, sampled_runs
from tlfmctl.registry import CONTROLLERS, ControllerSpec, controller_spec, register_controller
from tlfmctl.studies import monte_carlo, run_metrics

TS = 0.002


def _relative(batch, single):
    """Largest difference of any output, relative to that output's largest value."""
    scale = np.abs(single.outputs).max(axis=1, keepdims=True)
    return float((np.abs(batch.outputs - single.outputs) / np.where(scale > 0, scale, 1)).max())


def _members_are_their_single_runs(controller, plants, arm, gains, *, T, sensors=None,
                                   **options):
    """`sampled_runs` of `plants`, each member held to its single run (`simulate` with
    the member's sensors): its labels, and its outputs to 1e-9 relative. The runs."""
    runs = sampled_runs(controller, plants, arm=arm, gains=gains, T=T, sensors=sensors,
                        **options)
    for i, (plant, run) in enumerate(zip(plants, runs)):
        single = simulate(controller, T=T, arm=arm, gains=gains, plant=plant,
                          sample_time=TS, sensors=None if sensors is None else sensors[i],
                          **options)
        assert list(run.output_labels) == list(single.output_labels)
        assert _relative(run, single) <= 1e-9
    return runs


@pytest.fixture(scope="module")
def arm():
    return TLFM()


@pytest.fixture(scope="module")
def digital(arm):
    """The digital designs at TS on the default arm, each made once for the module."""
    designs = {}

    def gains(controller):
        if controller not in designs:
            designs[controller] = design_gains(arm, controller, sample_time=TS)
        return designs[controller]
    return gains


@pytest.fixture(scope="module")
def plants():
    """Plants the controller does not know, one mode count and one sub-step count."""
    return [TLFM(), TLFM(TLFMParams(payload_mass=0.3)),
            TLFM(TLFMParams(flexural_rigidity=(0.9 * 1.2, 1.1 * 0.6), modal_damping=0.04))]


def test_arm_batch_is_each_members_model():
    arms = [TLFM(), TLFM(TLFMParams(payload_mass=0.4, joint_coulomb=(0.3, 0.1))),
            TLFM(TLFMParams(flexural_rigidity=(0.5, 0.3)))]
    rng = np.random.default_rng(0)
    q, qd = 0.05 * rng.standard_normal((3, 5, 6)), rng.standard_normal((3, 5, 6))
    q[..., 2:] *= 1e-2
    tau = rng.standard_normal((3, 5, 2))
    batch = ArmBatch(arms)
    many = batch.accelerations(q, qd, tau)
    one = batch.accelerations(q[:, 0], qd[:, 0], tau[:, 0])
    for b, a in enumerate(arms):
        np.testing.assert_allclose(many[b], a.accelerations(q[b], qd[b], tau[b]),
                                   rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(one[b], many[b, 0], rtol=1e-12, atol=1e-12)
    with pytest.raises(ValueError, match=r"arms\[1\] has n_modes=\(3, 2\)"):
        ArmBatch([TLFM(), TLFM(n_modes=(3, 2))])


@pytest.mark.parametrize("controller, options", [
    ("composite", {}), ("rigid_only", {"saturate": "current"}), ("lqr", {"saturate": True}),
    ("computed_torque", {"disturbance": False}), ("composite", {"output_dt": 0.004})])
def test_each_member_is_its_single_run(arm, digital, plants, controller, options):
    gains = digital(controller)
    assert len({sample_substeps(p, TS, 2) for p in plants}) == 1   # one batch
    runs = sampled_runs(controller, plants, arm=arm, gains=gains, T=1.0, **options)
    for plant, run in zip(plants, runs):
        try:
            single = simulate(controller, T=1.0, arm=arm, gains=gains, plant=plant,
                              sample_time=TS, **options)
        except SimulationDiverged as error:   # the digital LQR on a heavy payload
            assert isinstance(run, SimulationDiverged)
            assert (run.time, run.signal) == (error.time, error.signal)
            continue
        assert run.output_labels == single.output_labels
        assert np.array_equal(run.time, single.time)
        assert np.array_equal(run.sample_times, single.sample_times)
        # measured: 0 (RK4 members are their single runs bit for bit on this machine)
        assert _relative(run, single) <= 1e-9
        np.testing.assert_allclose(run.states, single.states, rtol=0, atol=1e-9 * np.abs(
            single.states).max())


def test_continuous_gains_and_per_member_gains(arm, digital, plants):
    """Continuous gains sampled as they are (no rate filter), and a different gain per
    member: each still its single run."""
    base = digital("rigid_only")
    slower = dataclasses.replace(base, reaching=(0.5 * base.reaching[0],) + base.reaching[1:])
    gains = [base, slower, base]
    runs = sampled_runs("rigid_only", plants, arm=arm, gains=gains, T=0.5)
    for plant, g, run in zip(plants, gains, runs):
        single = simulate("rigid_only", T=0.5, arm=arm, gains=g, plant=plant, sample_time=TS)
        assert _relative(run, single) <= 1e-9
    assert not np.allclose(runs[0].outputs, runs[1].outputs)   # the gains did differ
    # eq. (34)'s fast reaching needs a fast sampler (at 2 ms it diverges in one sample)
    continuous = design_gains(arm, "rigid_only")
    fast = dict(T=0.01, sample_time=5e-6)
    run = sampled_runs("rigid_only", [arm], arm=arm, gains=continuous, **fast)[0]
    single = simulate("rigid_only", arm=arm, gains=continuous, **fast)
    assert _relative(run, single) <= 1e-9


def test_members_with_integral_action_are_their_single_runs(arm, digital, plants):
    """The law's integral states (`Gains.integral`) in a batch: with a computation delay
    behind them (digital rigid-only designed for it), and on the rig's sensors through
    the Kalman filter (its states before the law's), each member is its single run
    (measured bit for bit; asserted to 1e-9), on the identified arm with Coulomb
    friction as well."""
    from tlfmctl.sensors import Sensors

    # designed for the delay with the integral in (a hand-set one rings one sample late)
    gains = design_gains(arm, "rigid_only", sample_time=TS, integral=True, delay=True)
    _members_are_their_single_runs("rigid_only", plants, arm, gains, T=0.6, delay=True)
    base = digital("composite")                # the integral gain set by hand
    gains = dataclasses.replace(base, integral=base.lam @ base.lam / 4)
    _members_are_their_single_runs("composite", [TLFM(rig.identified_params()), plants[1]],
                                   arm, gains, T=0.6, saturate=True,
                                   sensors=[Sensors(seed=1), Sensors(seed=2)])


def test_stiff_friction_members_take_ros2_steps_like_their_single_runs():
    design = TLFM(rig.design_params())
    gains = design_gains(design, "rigid_only", sample_time=TS)
    plants = [TLFM(rig.identified_params()),
              TLFM(rig.identified_params().replace(payload_mass=0.2))]
    runs = sampled_runs("rigid_only", plants, arm=design, gains=gains, T=0.5)
    for plant, run in zip(plants, runs):
        single = simulate("rigid_only", T=0.5, arm=design, gains=gains, plant=plant,
                          sample_time=TS)
        assert run.substeps == single.substeps == 8
        # measured 7e-11: one inverse per member where the single run takes an LU
        assert _relative(run, single) <= 1e-9


def test_a_diverged_member_is_stopped_and_the_others_go_on(arm, digital):
    """Gao's reaching law needs q T < 1: member 0 asks q T = 10 and diverges, member 1
    (the design, q T = 0.1) runs on in the same batch, each as its single run does."""
    base = digital("rigid_only")
    wild = dataclasses.replace(base, reaching=(10 / TS,) + base.reaching[1:])
    law = DigitalLawBatch(arm, [wild, base], "rigid_only", TS, delay=True)
    batch = sampled_batch_response(law, ArmBatch([arm, arm]), T=1.0)
    with pytest.raises(SimulationDiverged) as single:
        simulate("rigid_only", T=1.0, arm=arm, gains=wild, sample_time=TS, delay=True)
    stopped = batch.diverged[0]
    assert isinstance(stopped, SimulationDiverged) and batch.diverged[1] is None
    assert stopped.time == single.value.time and stopped.signal == single.value.signal
    after = batch.time > stopped.time
    assert after.any() and np.all(np.isnan(batch.outputs[0][:, after]))
    alone = simulate("rigid_only", T=1.0, arm=arm, gains=base, sample_time=TS, delay=True)
    assert _relative(batch.response(1), alone) <= 1e-9
    with pytest.raises(SimulationDiverged, match="member 0"):
        batch.response(0)


def test_bad_batches_say_what_is_wrong(arm, digital):
    gains = digital("rigid_only")
    with pytest.raises(ValueError, match=r"plants\[1\] must be a TLFM"):
        sampled_runs("rigid_only", [arm, "arm"], arm=arm, gains=gains, T=0.1)
    with pytest.raises(ValueError, match="chunk must be a positive whole number"):
        sampled_runs("rigid_only", [arm], arm=arm, gains=gains, T=0.1, chunk=0)
    with pytest.raises(ValueError, match=r"gains must be one Gains or one per plant \(2\)"):
        sampled_runs("rigid_only", [arm, arm], arm=arm, gains=[gains] * 3, T=0.1)
    with pytest.raises(ValueError, match=r"theta0 must be one pair .* \(2, 2\)"):
        sampled_runs("rigid_only", [arm, arm], arm=arm, gains=gains, T=0.1,
                     theta0=[0.1, 0.2, 0.3])
    with pytest.raises(ValueError, match="mix digital and continuous"):
        DigitalLawBatch(arm, [gains, design_gains(arm, "rigid_only")], "rigid_only", TS)
    own = controller_spec("rigid_only")
    register_controller(ControllerSpec("own_law", "a law of one's own", own.design,
                                       lambda *a: own.slow_block(*a), None), replace=True)
    try:
        with pytest.raises(ValueError, match="no kernel for"):
            DigitalLawBatch(arm, gains, "own_law", TS)
    finally:
        del CONTROLLERS["own_law"]


@pytest.mark.slow
def test_digital_monte_carlo_draws_are_their_single_runs_whatever_the_chunks(arm, digital):
    gains = digital("composite")
    ranges = {"modes_1": (2, 3), "modes_2": (2, 2)}
    mc = monte_carlo(4, T=2.1, seed=2, ranges=ranges, gains=gains, sample_time=TS, chunk=3)
    again = monte_carlo(4, T=2.1, seed=2, ranges=ranges, gains=gains, sample_time=TS, chunk=1)
    assert mc.sample_time == TS
    np.testing.assert_equal(mc.metrics, again.metrics)
    np.testing.assert_array_equal(mc.max_real, again.max_real)
    assert mc.stable_fraction == 1.0 and np.all(mc.max_real < 0)
    for i in (0, 3):
        single = simulate("composite", T=2.1, arm=arm, gains=gains, plant=mc.plant(i),
                          sample_time=TS)
        metrics = run_metrics(single, mc.plant(i).params)
        for key, value in metrics.items():
            np.testing.assert_allclose(mc.metrics[i][key], value, rtol=1e-9, atol=1e-15)
    with pytest.raises(ValueError, match="delay=True needs sample_time="):
        monte_carlo(2, T=1.0, delay=True)


def test_output_feedback_members_are_their_single_runs_on_the_rigs_sensors(arm, digital):
    """The composite on its Kalman filter's estimates, each member reading its plant
    through its own seeded sensors (quantised encoders, noisy biased gauges): every
    member's outputs (readings and estimates included) are its single run's,
    ``simulate(..., sensors=)``, bit for bit (measured; asserted to 1e-9), on a plant it
    does not know and on the identified arm with Coulomb friction (the ROS2 stepper),
    while the members' noise differs."""
    from tlfmctl.sensors import Sensors

    gains = digital("composite")
    plants = [TLFM(TLFMParams(payload_mass=0.3)), TLFM(rig.identified_params())]
    runs = _members_are_their_single_runs("composite", plants, arm, gains, T=1.2,
                                          saturate=True,
                                          sensors=[Sensors(seed=4), Sensors(seed=5)])
    for run in runs:
        assert "theta_hat[0]" in run.output_labels and "defl_m[1]" in run.output_labels
    noise = [r.outputs[r.output_labels.index("defl_m[0]")] - r.outputs[
        r.output_labels.index("defl[0]")] for r in runs]
    assert not np.allclose(noise[0], noise[1])       # each member its own seed
    with pytest.raises(ValueError, match="sensors= goes with a law on the sensors' readings"):
        sampled_batch_response(DigitalLawBatch(arm, gains, "composite", TS),
                               ArmBatch([arm]), T=0.1, sensors=Sensors())
    with pytest.raises(ValueError, match="delay=True is for state feedback"):
        sampled_runs("composite", [arm], arm=arm, gains=gains, T=0.1, delay=True,
                     sensors=Sensors())
    with pytest.raises(ValueError, match="delay=True is for state feedback"):
        simulate("composite", T=0.1, gains=gains, sample_time=TS, delay=True,
                 sensors=Sensors())   # was run without the delay, silently


def test_output_feedback_monte_carlo_draws_are_their_single_runs(arm, digital):
    """`monte_carlo(..., feedback="output", saturate="current")`: draw i is
    ``simulate(..., sensors=result.draw_sensors(i), saturate="current")`` exactly (its
    chaotic metrics equal), whatever the chunks; its max_real is the observer-based
    sampled loop's, which differs from the state feedback's on the same draws."""
    gains = digital("composite")
    options = dict(T=2.1, seed=2, gains=gains, sample_time=TS, feedback="output",
                   saturate="current")
    mc = monte_carlo(3, chunk=2, **options)
    again = monte_carlo(3, chunk=1, **options)
    np.testing.assert_equal(mc.metrics, again.metrics)
    np.testing.assert_array_equal(mc.max_real, again.max_real)
    assert mc.draw_sensors(2).seed == mc.sensors.seed + 2
    for i in range(3):
        single = simulate("composite", T=2.1, arm=arm, gains=gains, plant=mc.plant(i),
                          sample_time=TS, sensors=mc.draw_sensors(i), saturate="current")
        assert "current[0]" in single.output_labels
        np.testing.assert_equal(run_metrics(single, mc.plant(i).params), mc.metrics[i])
    state = monte_carlo(3, T=0.2, seed=2, gains=gains, sample_time=TS)
    assert not np.array_equal(state.max_real, mc.max_real)
    assert state.draw_sensors(0) is None
    with pytest.raises(ValueError, match="feedback='output' needs sample_time="):
        monte_carlo(2, T=1.0, feedback="output")
    with pytest.raises(ValueError, match="give feedback='output' too"):
        from tlfmctl.sensors import Sensors
        monte_carlo(2, T=1.0, sample_time=TS, sensors=Sensors())
    with pytest.raises(ValueError, match="feedback must be 'state' or 'output'"):
        monte_carlo(2, T=1.0, sample_time=TS, feedback="outputs")
    with pytest.raises(ValueError, match="saturate='current' runs the drives of a digital"):
        monte_carlo(2, T=1.0, saturate="current")


def test_quansers_loop_batched_is_its_single_runs_on_the_rigs_sensors():
    """`rig.QuanserBatch` through `engine.law_runs`: Quanser's lab loop (currents clipped
    at the drives) on a plant it does not know and on the identified arm with its
    Coulomb friction, each member through its own seeded sensors, is
    ``simulate(quanser_lqr(params), sample_time=, sensors=, saturate="current")`` bit for
    bit (measured; asserted to 1e-9)."""
    from tlfmctl.engine import law_runs
    from tlfmctl.rig import QuanserBatch, identified_params, quanser_lqr
    from tlfmctl.sensors import Sensors

    params = identified_params()
    plants = [TLFM(dataclasses.replace(params, payload_mass=0.3)), TLFM(params)]
    sensors = [Sensors(seed=1), Sensors(seed=2)]
    runs = law_runs(lambda members: QuanserBatch(params, len(members)), plants,
                    sample_time=TS, sensors=sensors, T=1.5, saturate="current")
    for run, plant, s in zip(runs, plants, sensors):
        single = simulate(quanser_lqr(params), T=1.5, arm=TLFM(params), plant=plant,
                          sample_time=TS, saturate="current", sensors=s)
        assert list(run.output_labels) == list(single.output_labels)
        assert _relative(run, single) <= 1e-9
        assert np.abs(run.outputs[run.output_labels.index("current[0]")]).max() <= 0.94
    with pytest.raises(ValueError, match="size must be a positive integer"):
        QuanserBatch(size=0)
