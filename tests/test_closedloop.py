"""The closed loop: wiring, agreement of the two evaluation paths, runs, accuracy, energy."""

import dataclasses

import control as ct
import numpy as np
import pytest
from scipy.integrate import simpson

from tlfmctl import TLFM, TLFMParams
from tlfmctl.closedloop import (CONTROLLERS, FusedClosedLoop, Gains, SimulationDiverged,
                                closed_loop, design_gains, linearize_loop, simulate)

ARM = TLFM()


@pytest.fixture(scope="module")
def gains():
    return {c: design_gains(ARM, c) for c in CONTROLLERS}


@pytest.fixture(scope="module")
def paper_runs(gains):
    """The paper's scenario, 10 s at 1 kHz, for the composite law and rigid-only."""
    return {c: simulate(c, gains=gains[c]) for c in ("composite", "rigid_only")}


def _signal(response, name):
    return response.outputs[name]


@pytest.mark.parametrize("controller", CONTROLLERS)
def test_ordered_and_plain_interconnections_and_fused_rhs_agree(controller, gains):
    plain = closed_loop(ARM, gains[controller], controller=controller, ordered=False)
    ordered = closed_loop(ARM, gains[controller], controller=controller)
    fused = FusedClosedLoop(ARM, gains[controller], controller=controller)
    rng = np.random.default_rng(1)
    for _ in range(4):
        t = rng.uniform(0, 3)
        x = np.concatenate([rng.normal(size=2), 1e-3 * rng.normal(size=4),
                            rng.normal(size=2), 1e-2 * rng.normal(size=4)])
        np.testing.assert_allclose(ordered._rhs(t, x, []), plain._rhs(t, x, []), rtol=1e-13)
        np.testing.assert_allclose(ordered._out(t, x, []), plain._out(t, x, []), rtol=1e-13)
        # the fused plant's dynamics are compiled: the same sums in another order, so an
        # entry small beside the others (a cancellation) is held to the vector's scale
        expected = plain._rhs(t, x, [])
        np.testing.assert_allclose(fused(t, x), expected, rtol=1e-13,
                                   atol=1e-12 * np.abs(expected).max())


@pytest.mark.parametrize("controller", CONTROLLERS)
def test_each_controller_runs_end_to_end(controller, gains):
    r = simulate(controller, T=0.3, gains=gains[controller])
    for name in ("theta[0]", "dtheta[1]", "theta_d[0]", "eta[3]", "tip[1]", "s[0]",
                 "tau_s[1]", "tau_f[0]", "tau[1]", "d[0]"):
        assert name in r.output_labels
    assert r.outputs.shape == (len(r.output_labels), 301)
    np.testing.assert_allclose(_signal(r, "tau[0]"), _signal(r, "tau_s[0]")
                               + _signal(r, "tau_f[0]"), atol=1e-12)
    if controller in ("rigid_only", "computed_torque"):
        assert np.all(_signal(r, "tau_f[0]") == 0)


def test_tracking_converges_on_the_full_model(paper_runs):
    r = paper_runs["composite"]
    t = r.time
    for i in range(2):
        e = _signal(r, f"theta[{i}]") - _signal(r, f"theta_d[{i}]")
        assert np.abs(e[t >= 2.0]).max() < 0.01        # the paper: tracked within 2 s
        assert np.abs(e[t >= 8.0]).max() < 1e-4


def test_composite_suppresses_tip_vibration_against_rigid_only(paper_runs):
    """After 2 s the composite leaves under a quarter of rigid-only's tip vibration (RMS;
    0.21 / 0.19 with the refined default gain, 0.15 / 0.13 with the LMI gain) and under a
    third of its largest deflection (0.27 / 0.27; 0.15 / 0.14)."""
    after = paper_runs["composite"].time >= 2.0
    for i in range(2):
        comp = _signal(paper_runs["composite"], f"tip[{i}]")[after]
        rigid = _signal(paper_runs["rigid_only"], f"tip[{i}]")[after]
        assert np.sqrt(np.mean(comp**2)) < 0.25 * np.sqrt(np.mean(rigid**2)), i
        assert np.abs(comp).max() < np.abs(rigid).max() / 3, i


@pytest.mark.slow
def test_default_run_matches_a_tight_reference(paper_runs, gains):
    """The default integrator settings against Radau at rtol 1e-8, atol 1e-11 (which agrees
    with rtol 1e-9 to 1e-12 rad): within 1e-6 rad and 1e-7 m at every output point."""
    ref = simulate(gains=gains["composite"], rtol=1e-8, atol=1e-11)
    run = paper_runs["composite"]
    for i in range(2):
        assert np.abs(_signal(run, f"theta[{i}]") - _signal(ref, f"theta[{i}]")).max() < 1e-6
        assert np.abs(_signal(run, f"tip[{i}]") - _signal(ref, f"tip[{i}]")).max() < 1e-7


def test_energy_bookkeeping_on_a_closed_loop_run():
    """Work of the joint torques (control + disturbance) minus the dissipated energy equals
    the arm's energy change, integrated from the run's own signals (Simpson, 5 kHz).

    The window starts at 50 ms: the first milliseconds hold the closed loop's ~5 us stiff
    transient and the fast law's initial torque spike, which no sampled quadrature
    resolves; afterwards the balance closes to round-off of the integrator."""
    params = TLFMParams(joint_damping=(0.01, 0.004))
    arm = TLFM(params)
    r = simulate(T=1.0, output_dt=2e-4, arm=params, gains=design_gains(arm))
    n = arm.n_dof
    q, qd = r.states[:n].T, r.states[n:].T
    energy = arm.energy(q, qd)
    torque = np.stack([_signal(r, "tau[0]") + _signal(r, "d[0]"),
                       _signal(r, "tau[1]") + _signal(r, "d[1]")], axis=1)
    power = np.sum(qd[:, :2] * torque, axis=1) - np.einsum("ti,ij,tj->t", qd,
                                                            arm.damping_matrix, qd)
    window = r.time >= 0.05
    work = simpson(power[window], x=r.time[window])
    change = energy[window][-1] - energy[window][0]
    assert abs(work) > 5e-3  # the run does real work (about 15 mJ)
    assert change == pytest.approx(work, rel=1e-6)


def test_divergence_stops_with_time_and_signal(gains):
    bad = Gains(lam=gains["composite"].lam, rho=10.0, k=-50 * gains["composite"].k)
    with pytest.raises(SimulationDiverged, match=r"diverged at t = \d+\.\d+ s: \w+\[\d\]") as info:
        simulate(T=5.0, gains=bad)
    assert info.value.time < 5.0
    assert info.value.signal in ("theta[0]", "theta[1]", "dtheta[0]", "dtheta[1]",
                                 "tip[0]", "tip[1]")


def test_saturated_torques_stay_within_the_rig_limits(gains):
    r = simulate(T=0.5, gains=gains["composite"], saturate=True)
    limits = TLFMParams().torque_limit
    for i in range(2):
        assert np.abs(_signal(r, f"tau[{i}]")).max() <= limits[i] + 1e-12


def test_linearised_composite_loop_is_stable_and_computed_torque_with_sfc_is_not(gains):
    final = (np.pi / 4, np.pi / 6)
    lin = linearize_loop(ARM, gains["composite"], final)
    assert np.all(lin.poles().real < 0)
    # the measured fact behind the computed_torque baseline having no fast loop: the
    # computed-torque slow law with the LMI-SFC gain is unstable on this arm
    mixed = Gains(lam=gains["computed_torque"].lam, rho=10.0, k=gains["composite"].k,
                  kp=gains["computed_torque"].kp, kd=gains["computed_torque"].kd)
    fused = FusedClosedLoop(ARM, mixed, controller="computed_torque")
    fused.blocks["fast_law"] = closed_loop(ARM, gains["composite"]).syslist[3]  # the LMI-SFC
    x = np.zeros(12)
    x[:2] = final
    assert np.linalg.eigvals(fused.jacobian(20.0, x)).real.max() > 1.0


@pytest.mark.parametrize("kwargs, words", [
    (dict(controller="pid"), "controller must be one of"),
    (dict(T=-1.0), "T must be positive"),
    (dict(T=1.0, output_dt=2.0), "output_dt must be positive and at most T"),
    # regressions of the 0.1 API probe (issue 8): each of these hung, ran with a feature
    # switched on, or failed deep inside numpy/scipy
    (dict(T=0.1, rtol=0), "rtol must be in"),
    (dict(T="0.2"), None),
    (dict(T="abc"), "T must be a real number, got 'abc'"),
    (dict(T=True), "T must be a real number, got True"),
    (dict(T=0.1, theta0=[0, 0, 0]), r"theta0 must have shape \(2,\)"),
    (dict(T=0.1, saturate="no"), "saturate must be True or False, got 'no'"),
    (dict(T=0.1, disturbance="no"), "disturbance must be True, False or a NonlinearIOSystem"),
    (dict(T=0.1, ordered="yes"), "ordered must be True or False"),
    (dict(T=0.1, method="Euler"), "method must be one of"),
    (dict(T=0.1, atol=-1.0), "atol must be positive"),
    (dict(T=0.1, arm="rig"), "arm must be a TLFM, a TLFMParams or None"),
    (dict(T=0.1, arm=TLFM(n_modes=1), n_modes=2), "n_modes=2 contradicts the arm given"),
])
def test_bad_arguments(kwargs, words):
    if words is None:  # a numeric string is a number, as everywhere in the package
        assert simulate(**kwargs).time[-1] == pytest.approx(0.2)
        return
    with pytest.raises(ValueError, match=words):
        simulate(**kwargs)


def test_simulate_integrates_the_fused_loop_as_the_interconnection_would(gains):
    """simulate runs the loop fused into one pass (FusedClosedLoop.system, the plant's
    dynamics compiled) under input_output_response: its run is the same call's on the
    OrderedInterconnect of closed_loop, with the same signal names, within round-off
    carried by the adaptive steps (6e-9 rad and 4e-9 m measured; simulate's accuracy
    against a tight reference is 1.1e-8 rad, 7.4e-9 m)."""
    from threadpoolctl import threadpool_limits

    for options in (dict(), dict(saturate=True, plant=TLFM(n_modes=3))):
        ours = simulate(T=1.0, gains=gains["composite"], **options)
        loop = closed_loop(ARM, gains["composite"], name="composite", **options)
        fused = FusedClosedLoop(ARM, gains["composite"], **options)
        n = loop.nstates
        m = (options.get("plant") or ARM).n_dof
        atol = np.full(n, 1e-9)
        atol[[0, 1, m, m + 1]] = 1e-7
        x0 = np.zeros(n)
        x0[0] = 0.05
        with threadpool_limits(limits=1, user_api="blas"):
            theirs = ct.input_output_response(
                loop, [0.0, 1.0], 0, x0, evaluation_times=ours.time,
                solve_ivp_kwargs=dict(method="Radau", rtol=2e-4, atol=atol,
                                      jac=fused.jacobian))
        assert ours.output_labels == theirs.output_labels
        assert ours.state_labels == theirs.state_labels
        for signal, bound in (("theta", 1e-7), ("tip", 1e-7)):
            for i in range(2):
                name = f"{signal}[{i}]"
                assert np.abs(ours.outputs[name] - theirs.outputs[name]).max() < bound, name


def test_a_runs_signals_are_its_states_passed_through_the_loop_point_by_point(gains):
    """simulate computes a run's signals for all its times at once (the laws' batched
    kernel, FusedClosedLoop.signals_at): each is the loop's pass at that (t, x), the
    signals the integrator's right-hand side saw, to round-off, whatever the law, the
    plant, the sensing, the saturation and the roll-off."""
    cases = [("composite", dict(saturate=True, plant=TLFM(n_modes=3))),
             ("rigid_only", dict(roll_off=40.0)),
             ("computed_torque", dict(sensor_points=(0.5, 1.0), disturbance=False)),
             ("lqr", dict())]
    for controller, options in cases:
        run = simulate(controller, T=0.4, gains=gains[controller], **options)
        fused = FusedClosedLoop(ARM, gains[controller], controller=controller, **options)
        by_point = np.stack([fused.signals(t, run.states[:, i])
                             for i, t in enumerate(run.time)], axis=1)
        assert by_point.shape == run.outputs.shape
        scale = np.maximum(np.abs(by_point).max(axis=1, keepdims=True), 1e-300)
        assert (np.abs(run.outputs - by_point) <= 1e-12 * scale).all(), controller
    # a law of one's own has no kernel: its run's signals are the blocks' own, point by
    # point, and the same as the law it copies
    from tlfmctl.registry import CONTROLLERS, ControllerSpec, controller_spec, register_controller
    own = controller_spec("rigid_only")
    register_controller(ControllerSpec("own_law", "a law of one's own", own.design,
                                       lambda *a: own.slow_block(*a), None), replace=True)
    try:
        mine = simulate("own_law", T=0.4, gains=gains["rigid_only"])
        assert FusedClosedLoop(ARM, gains["rigid_only"], controller="own_law")._law is None
    finally:
        del CONTROLLERS["own_law"]
    theirs = simulate("rigid_only", T=0.4, gains=gains["rigid_only"])
    np.testing.assert_allclose(mine.outputs, theirs.outputs, rtol=1e-12, atol=1e-15)


def test_a_nan_from_a_block_mid_run_names_the_block_and_the_time():
    """0.1 reported 'algebraic loop detected' for a disturbance that turned NaN."""
    def out(t, x, u, params):
        return np.full(2, np.nan) if t > 0.05 else np.zeros(2)

    labels = ["theta[0]", "theta[1]", "dtheta[0]", "dtheta[1]"]
    dist = ct.nlsys(None, out, inputs=labels, outputs=["d[0]", "d[1]"], name="mine")
    with pytest.raises(SimulationDiverged, match="block 'disturbance' produced a non-finite"
                                                  " d\\[0\\]") as caught:
        simulate(T=0.2, disturbance=dist)
    assert caught.value.signal == "disturbance"
    assert 0.05 < caught.value.time < 0.06


def test_old_keyword_names_warn_and_give_the_same_run(gains):
    new = simulate("rigid_only", T=0.1, arm=TLFMParams(), output_dt=1e-2,
                   gains=gains["rigid_only"])
    with pytest.warns(DeprecationWarning, match="params=.*deprecated: use arm="):
        old = simulate("rigid_only", T=0.1, params=TLFMParams(), gains=gains["rigid_only"],
                       output_dt=1e-2)
    with pytest.warns(DeprecationWarning, match="dt=.*deprecated: use output_dt="):
        old_dt = simulate("rigid_only", T=0.1, dt=1e-2, gains=gains["rigid_only"])
    np.testing.assert_array_equal(new.outputs, old.outputs)
    np.testing.assert_array_equal(new.outputs, old_dt.outputs)
    assert new.sysname == "rigid_only" and new.n_modes == (2, 2)
    with pytest.warns(DeprecationWarning, match="use linearize_loop"):
        from tlfmctl.closedloop import linearize
        linearize(ARM, gains["rigid_only"], controller="rigid_only")


def test_fused_signals_equal_the_interconnection_outputs(gains):
    for disturbance in (True, False):
        system = closed_loop(ARM, gains["composite"], disturbance=disturbance)
        fused = FusedClosedLoop(ARM, gains["composite"], disturbance=disturbance)
        x = np.concatenate([[0.3, -0.2], 1e-3 * np.ones(4), [0.5, 0.1], 1e-2 * np.ones(4)])
        np.testing.assert_allclose(fused.signals(0.7, x), system._out(0.7, x, []), rtol=1e-13)


@pytest.mark.parametrize("controller", ["composite", "lqr"])
def test_loop_broken_at_plant_input_closes_to_the_linearised_loop(controller, gains):
    from tlfmctl.analysis import loop_margins
    from tlfmctl.closedloop import loop_at_plant_input

    final = (np.pi / 4, np.pi / 6)
    loop = loop_at_plant_input(ARM, gains[controller], final, controller=controller)
    closed = ct.feedback(loop, np.eye(2)).poles()
    direct = linearize_loop(ARM, gains[controller], final, controller=controller).poles()
    closed, direct = (p[np.argsort(np.abs(p))] for p in (closed, direct))
    # all but the stiff ~-2e5 pole, whose finite-difference linearisation is coarse
    np.testing.assert_allclose(closed[:-1], direct[:-1], rtol=1e-4)
    margins = loop_margins(loop)
    assert margins.closed_loop_stable
    assert np.all(margins.disk_margin > 0)


def test_design_gains_remembers_a_design_and_hands_out_copies(monkeypatch):
    from tlfmctl import closedloop
    from tlfmctl.closedloop import tuning
    from tlfmctl.registry import controller_spec, register_controller

    calls = []
    real = tuning._design_gains

    def counted(*args, **kwargs):
        calls.append(args[1:])
        return real(*args, **kwargs)

    monkeypatch.setattr(tuning, "_design_gains", counted)
    closedloop.design_gains.cache_clear()
    arm = TLFM(TLFMParams(payload_mass=0.123))
    first = closedloop.design_gains(arm, "pole_placement")
    first.k[:] = 0.0                     # the caller's copy
    again = closedloop.design_gains(TLFM(TLFMParams(payload_mass=0.123)), "pole_placement")
    assert len(calls) == 1 and np.linalg.norm(again.k) > 0
    np.testing.assert_array_equal(again.k, closedloop.design_gains(arm, "pole_placement").k)
    closedloop.design_gains(arm, "pole_placement", alpha=0.05)   # other options: designed
    closedloop.design_gains(TLFM(TLFMParams(payload_mass=0.124)), "pole_placement")
    assert len(calls) == 3
    spec = controller_spec("pole_placement")
    again_spec = dataclasses.replace(spec, design=lambda a, g, solver: spec.design(a, g, solver))
    register_controller(again_spec, replace=True)
    try:                                 # registered again with another design: designed
        closedloop.design_gains(arm, "pole_placement")
        assert len(calls) == 4
    finally:
        register_controller(spec, replace=True)
    closedloop.design_gains.cache_clear()


def test_divergence_errors_cross_process_boundaries():
    """A diverged member of a batch run in a worker comes back as its error: both error
    types rebuild with their fields through pickle (they did not: __init__ takes three
    arguments, and an exception pickles its args, the message alone)."""
    import pickle

    from tlfmctl.closedloop import SimulationDiverged
    from tlfmctl.interconnect import NonFiniteSignal

    error = SimulationDiverged("left its range", 0.25, "theta[1]")
    diverged = pickle.loads(pickle.dumps(error))
    assert (str(diverged), diverged.time, diverged.signal) == ("left its range", 0.25,
                                                               "theta[1]")
    signal = pickle.loads(pickle.dumps(NonFiniteSignal("NaN", "slow_law", 0.5)))
    assert (str(signal), signal.block, signal.time) == ("NaN", "slow_law", 0.5)


def test_every_run_is_one_documented_response_class():
    """Continuous, sampled and batched runs return a LoopResponse (a TimeResponseData)
    whose design model, plant modes and sample times are its fields, and that pickles
    (a study's workers send runs back)."""
    import pickle

    from tlfmctl.closedloop import LoopResponse
    from tlfmctl.engine import sampled_runs

    design, plant = TLFM(), TLFM(TLFMParams(payload_mass=0.3), n_modes=3)
    continuous = simulate("rigid_only", T=0.02, plant=plant)
    sampled = simulate("rigid_only", T=0.02, plant=plant, sample_time=0.002)
    batched = sampled_runs("rigid_only", [plant], arm=design, T=0.02, sample_time=0.002)[0]
    for r in (continuous, sampled, batched):
        assert isinstance(r, LoopResponse) and isinstance(r, ct.TimeResponseData)
        assert r.n_modes == (3, 3) and r.design_modes == (2, 2)
        assert r.design_model == design.fingerprint
        back = pickle.loads(pickle.dumps(r))
        assert type(back) is LoopResponse and back.design_model == r.design_model
        assert np.array_equal(back.outputs, r.outputs)
    assert continuous.sample_time is None and continuous.substeps is None
    for r in (sampled, batched):
        assert r.sample_time == 0.002 and len(r.sample_times) == 10
        assert np.array_equal(r.sample_times, sampled.sample_times)
    assert np.array_equal(sampled.outputs, batched.outputs)
