"""Sweeps and Monte-Carlo studies give the same numbers serially, on a process pool and on
a dask.distributed cluster."""

import math
from concurrent.futures import ProcessPoolExecutor

import matplotlib
import numpy as np
import pytest

from tlfmctl import TLFM, TLFMParams
from tlfmctl.analysis import controllability, state_feedback_margins
from tlfmctl.closedloop import design_gains
from tlfmctl.lmi import lqr_gain, robust_state_feedback, state_feedback
from tlfmctl.perturbation import fast_matrices, fast_subsystem
from tlfmctl.studies import (MONTE_CARLO_RANGES, closed_loop_sweep, monte_carlo,
                             workspace_sweep)

matplotlib.use("Agg")
ARM = TLFM()


def _same(a, b):
    assert a.draws == b.draws
    assert a.diverged == b.diverged
    for ma, mb in zip(a.metrics, b.metrics):
        assert ma.keys() == mb.keys()
        for key in ma:
            np.testing.assert_array_equal(np.array(ma[key]), np.array(mb[key]))


@pytest.fixture(scope="module")
def serial():
    return monte_carlo(4, T=2.5, seed=7)


def test_draws_stay_in_their_ranges_and_depend_on_the_seed(serial):
    for draw in serial.draws:
        for key, (low, high) in MONTE_CARLO_RANGES.items():
            assert low <= draw[key] <= high
    assert monte_carlo(1, T=0.1, seed=8).draws[0] != serial.draws[0]
    assert all(m for m in serial.metrics)  # no run diverged
    assert serial.plot().axes.shape == (3, 4)


@pytest.mark.slow
def test_monte_carlo_same_on_a_process_pool(serial):
    with ProcessPoolExecutor(max_workers=2) as pool:
        _same(serial, monte_carlo(4, T=2.5, seed=7, executor=pool))


@pytest.mark.slow
def test_monte_carlo_and_sweep_same_on_a_dask_cluster(serial):
    distributed = pytest.importorskip("dask.distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        executor = client.get_executor()
        _same(serial, monte_carlo(4, T=2.5, seed=7, executor=executor))
        arm = TLFM()
        gain = design_gains(arm).k
        grid = np.radians([-60.0, 0.0, 30.0, 90.0])
        local = workspace_sweep(arm, gain, grid, payload_mass=[0.1, 0.3])
        remote = workspace_sweep(arm, gain, grid, payload_mass=[0.1, 0.3], executor=executor)
        for field in ("rank", "weakest_pbh", "poles", "gain_margin", "disk_margin"):
            np.testing.assert_array_equal(getattr(local, field), getattr(remote, field))


@pytest.mark.parametrize("kwargs, words", [
    (dict(n_draws=0), "n_draws must be a positive whole number"),
    (dict(ranges={"mass": (0, 1)}), "ranges has unknown key 'mass'"),
    (dict(ranges={"payload_mass": (1.0, 0.5)}), "must have low <= high"),
])
def test_bad_arguments(kwargs, words):
    with pytest.raises(ValueError, match=words):
        monte_carlo(**kwargs)


def test_threads_sharing_one_arm_get_the_same_numbers():
    """Blocks and slow terms remember their last evaluation; threads that share them
    must still get each state's own answer."""
    from concurrent.futures import ThreadPoolExecutor

    from tlfmctl.closedloop import FusedClosedLoop

    arm = TLFM()
    fused = FusedClosedLoop(arm, design_gains(arm))
    rng = np.random.default_rng(0)
    states = [np.concatenate([rng.normal(size=2), 1e-3 * rng.normal(size=4),
                              rng.normal(size=6)]) for _ in range(200)]
    serial = [fused(0.1 * i, x) for i, x in enumerate(states)]
    with ThreadPoolExecutor(max_workers=4) as pool:
        threaded = list(pool.map(lambda ix: fused(0.1 * ix[0], ix[1]), enumerate(states)))
    for a, b in zip(serial, threaded):
        np.testing.assert_array_equal(a, b)


def test_workspace_sweep_of_robust_gain_is_stable_everywhere():
    grid = np.radians(np.linspace(-90, 90, 7))
    design = robust_state_feedback([fast_matrices(ARM, t) for t in grid], decay=0.05)
    fine = np.radians(np.linspace(-90, 90, 37))
    sweep = workspace_sweep(ARM, design, fine, payload_mass=[0.157, 0.3], damping=False,
                            margins=False)
    assert sweep.max_real.shape == (2, 37)
    assert np.all(sweep.max_real[0] < 0)
    # the fast subsystem depends on theta2 through cos(theta2) only: symmetric sweep
    np.testing.assert_allclose(sweep.max_real[:, :18], sweep.max_real[:, :-19:-1], rtol=1e-6)


def test_sweep_with_redesign_and_plots():
    sweep = workspace_sweep(ARM, lambda a, b: state_feedback(a, b, decay=0.05),
                            np.radians([-45, 0, 45]))
    assert np.all(sweep.max_real < -0.05)
    assert len(sweep.table()) == 3
    assert sweep.plot().axes.shape == (2, 2)
    res = state_feedback_margins(fast_subsystem(ARM, 0.0), lqr_gain(*fast_matrices(ARM, 0.0)))
    cplt = res.plot()
    assert cplt.axes.shape == (2, 2)
    assert cplt.axes[0, 0].get_title().startswith("loop at tau_f[0]")
    cplt = controllability(*fast_matrices(ARM, 0.0)).plot()
    assert cplt.axes[0, 0].get_ylabel().startswith("PBH")


def test_whole_loop_sweep_is_stable_and_symmetric():
    gains = design_gains(ARM)
    grid = np.radians([-90.0, -30.0, 0.0, 30.0, 90.0])
    sweep = closed_loop_sweep(ARM, gains, grid, payload_mass=[0.157, 0.5])
    assert sweep.stable_everywhere
    assert np.all(sweep.disk_margin > 0)
    # symmetric in theta2 up to python-control's forward-difference linearisation (~1e-5)
    np.testing.assert_allclose(sweep.max_real, sweep.max_real[:, ::-1], rtol=1e-4)
    # the heavier payload decays more slowly
    assert sweep.max_real[1].max() > sweep.max_real[0].max()


# -- regressions of the 0.1 API probe (issue 8) -------------------------------------------

@pytest.mark.parametrize("call, words", [
    (lambda: workspace_sweep(ARM, np.zeros((2, 8)), theta2=[]), "theta2 must be a non-empty"),
    (lambda: workspace_sweep(ARM, np.zeros((2, 8)), [np.nan]), "theta2 must be a non-empty"),
    (lambda: workspace_sweep("arm", np.zeros((2, 8))), "arm must be a TLFM"),
    (lambda: workspace_sweep(ARM, np.zeros((2, 8)), payload_mass=[-1]), "payload_mass must"),
    (lambda: workspace_sweep(ARM, np.zeros((2, 8)), [0.0], executor="pool"),
     "executor must be None or a concurrent.futures.Executor"),
    (lambda: workspace_sweep(ARM, np.zeros((2, 8)), [0.0], damping="no"),
     "damping must be True or False"),
    (lambda: closed_loop_sweep(ARM, design_gains(ARM), theta2=[]), "theta2 must be"),
    (lambda: monte_carlo(1, T=0.1, executor="pool"), "executor must be None"),
])
def test_bad_study_arguments(call, words):
    with pytest.raises(ValueError, match=words):
        call()


def test_default_sweep_judges_the_design_on_the_plant_it_was_designed_on():
    """The README's example printed stable_everywhere=False: the design keeps the modal
    damping, the sweep dropped it. The fast subsystem is the plant the LMI gain was
    designed on (the default's refined gain is judged on the whole loop)."""
    gains = design_gains(ARM).results["k"]
    sweep = workspace_sweep(ARM, gains.gain, margins=False)
    assert sweep.stable_everywhere
    assert np.degrees(sweep.theta2[[0, -1]]).tolist() == [-90.0, 90.0]
    short = TLFM(ARM.params.replace(joint_limit=(np.pi / 2, np.pi / 4)))
    assert np.degrees(workspace_sweep(short, gains.gain, margins=False).theta2[-1]) == \
        pytest.approx(45.0)


class _FlakyExecutor(ProcessPoolExecutor):
    """Fails the second job it is given, as a lost worker would."""

    def __init__(self):
        super().__init__(max_workers=1)
        self.count = 0

    def submit(self, fn, *args, **kwargs):
        self.count += 1
        if self.count == 2:
            from concurrent.futures import Future

            future = Future()
            future.set_exception(OSError("worker lost"))
            return future
        return super().submit(fn, *args, **kwargs)


def test_one_failed_draw_keeps_the_others():
    with _FlakyExecutor() as pool:
        mc = monte_carlo(3, T=0.1, seed=2, executor=pool)
    assert mc.metrics[0] and mc.metrics[2] and not mc.metrics[1]
    assert mc.diverged[1] == "the draw failed: OSError: worker lost"
    assert mc.diverged[0] is None and mc.diverged[2] is None


def test_an_error_every_draw_shares_is_raised_not_recorded(monkeypatch):
    """Issue 20: a ValueError inside a draw (an option wrong for every draw, or a bug)
    was turned into a NaN max_real, or recorded once per draw as "the draw failed"; now
    it is raised, in the continuous and the digital Monte Carlo alike. A lost worker is
    still recorded in its place (above)."""
    from tlfmctl.studies import robustness

    def broken(*args, **kwargs):
        raise ValueError("gains were designed on another model")

    monkeypatch.setattr(robustness, "linearize_loop", broken)
    monkeypatch.setattr(robustness, "linearize_sampled_loop", broken)
    with pytest.raises(ValueError, match="designed on another model"):
        monte_carlo(2, T=0.1, seed=2)
    with pytest.raises(ValueError, match="designed on another model"):
        monte_carlo(2, T=0.1, seed=2, sample_time=0.002,
                    gains=design_gains(ARM, "rigid_only", sample_time=0.002),
                    controller="rigid_only")


@pytest.mark.parametrize("kwargs, words", [
    (dict(band=-1.0), "band must be positive"), (dict(band=np.nan), "band must be finite"),
    (dict(after=-1.0), "after must be non-negative"), (dict(band=True), "real number"),
])
def test_run_metrics_validates_band_and_window(kwargs, words):
    from tlfmctl import simulate
    from tlfmctl.studies import run_metrics

    with pytest.raises(ValueError, match=words):
        run_metrics(simulate(T=0.05), **kwargs)


def test_run_metrics_names_its_window():
    """run_metrics(after=3.0) named its keys '..._after_2s_...' in 0.1."""
    from tlfmctl import simulate
    from tlfmctl.studies import run_metrics

    response = simulate("rigid_only", T=3.5)
    late = run_metrics(response, after=3.0)
    assert "max_abs_error_after_3s_rad" in late and "max_abs_error_after_2s_rad" not in late
    t = response.time >= 3.0
    e = np.abs(response.outputs["theta[1]"] - response.outputs["theta_d[1]"])[t].max()
    assert late["max_abs_error_after_3s_rad"][1] == e


# -- the fast design's trade-off ----------------------------------------------------------

def test_tradeoff_rows_are_the_runs_they_name():
    """The k = 0 row is the SMC alone (rigid_only) and the default row the composite run:
    two independent simulations must give the same numbers."""
    import tlfmctl
    from tlfmctl.studies import fast_design_tradeoff, run_metrics

    arm = TLFM()
    k = design_gains(arm).k
    res = fast_design_tradeoff(arm, {"none": np.zeros((2, 8)), "default": k}, T=2.5)
    for row, controller in ((0, "rigid_only"), (1, "composite")):
        run = tlfmctl.simulate(controller, T=2.5, arm=arm)
        tip = run_metrics(run)["max_abs_tip_deflection_after_2s_m"]
        np.testing.assert_allclose(res.tip_after[row], tip, rtol=1e-9)
        peak = [np.abs(run.outputs[f"tau[{i}]"][1:]).max() for i in range(2)]
        np.testing.assert_allclose(res.peak_torque[row], peak, rtol=1e-9)
    np.testing.assert_allclose(res.gain_norm, [0.0, np.linalg.norm(k, 2)])
    assert res.errors == [None, None]


def test_initial_fast_state_is_what_the_fast_law_sees_at_t0():
    import tlfmctl
    from tlfmctl.studies import initial_fast_state

    arm = TLFM()
    gains = design_gains(arm)
    x0 = initial_fast_state(arm)
    run = tlfmctl.simulate("composite", T=0.01, arm=arm, gains=gains)
    first = [run.outputs[f"tau_f[{i}]"][0] for i in range(2)]
    np.testing.assert_allclose(-gains.k @ x0, first, rtol=1e-9)


def test_input_bounded_designs_bound_the_start_up_torque():
    from tlfmctl.studies import fast_design_family, initial_fast_state

    arm = TLFM()
    family = fast_design_family(arm, decays=(), bounded_decays=(0.2,), hinf_weights=())
    k = family["input-bounded decay 0.2"]
    limits = np.array(arm.params.torque_limit)
    assert np.all(np.abs(k @ initial_fast_state(arm)) <= limits)


def test_tradeoff_verdicts_follow_the_numbers():
    from tlfmctl.studies import TradeoffResult

    res = TradeoffResult(
        names=["a", "b", "c", "failed"], gain_norm=np.array([1.0, 2.0, 3.0, np.nan]),
        tip_after=np.array([[1e-5, 1e-6], [1e-4, 1e-4], [4e-5, 4e-6], [np.nan, np.nan]]),
        peak_torque=np.array([[9.0, 0.5], [1.0, 0.5], [8.0, 1.0], [np.nan, np.nan]]),
        errors=[None, None, None, "the design failed"], claims=np.array([5e-5, 5e-6]),
        limits=np.array([8.39, 1.04]))
    assert res.meets_claims.tolist() == [True, False, True, False]
    assert res.within_limits.tolist() == [False, True, True, False]
    assert res.best == 2                       # a is better but over the limit
    res.peak_torque[2, 0] = 9.0
    assert res.best == 1                       # the only one left within the limits
    res.peak_torque[1, 0] = 9.0
    assert res.best is None
    assert [r["name"] for r in res.rows()] == res.names


@pytest.mark.parametrize("kwargs, words", [
    ({"T": 1.0}, r"after must be in \(0, T\)"),
    ({"after": -1.0}, r"after must be in \(0, T\)"),
    ({"designs": {}}, "designs must be a non-empty dict"),
    ({"designs": {"x": np.zeros((2, 3))}}, r"designs\['x'\] must be a finite gain"),
    ({"claims": (1e-5, -1.0)}, "claims must be two positive"),
])
def test_tradeoff_arguments_are_checked(kwargs, words):
    from tlfmctl.studies import fast_design_tradeoff

    with pytest.raises(ValueError, match=words):
        fast_design_tradeoff(TLFM(), **{"designs": {"x": np.zeros((2, 8))}, **kwargs})


def _step_response(t, theta, ref, tips=(0.0, 0.0)):
    import control as ct
    zero = np.zeros_like(t)
    return ct.TimeResponseData(
        t, np.array([theta, zero, ref, zero, zero + tips[0], zero + tips[1]]),
        output_labels=["theta[0]", "theta[1]", "theta_d[0]", "theta_d[1]", "tip[0]", "tip[1]"],
        issiso=False)


def test_step_metrics_of_a_second_order_step_are_its_textbook_values():
    """A step of 0.3 rad at 0.5 s answered as a damped second-order system (zeta 0.5,
    omega 8 rad/s) with a constant offset of 1e-3 rad: overshoot exp(-pi zeta /
    sqrt(1 - zeta^2)) = 16.3 %, the rise time of the closed form (10 to 90 %, found
    here by root-finding), the steady error the offset, the tips' angles u / l."""
    from scipy.optimize import brentq

    from tlfmctl.studies import step_metrics

    zeta, wn, size, at, offset = 0.5, 8.0, 0.3, 0.5, 1e-3
    wd = wn * math.sqrt(1 - zeta**2)

    def unit(s):
        return 1 - np.exp(-zeta * wn * s) * (np.cos(wd * s)
                                             + zeta / math.sqrt(1 - zeta**2) * np.sin(wd * s))

    t = np.arange(0.0, 6.0, 1e-4)
    after = t >= at
    theta = np.where(after, size * unit(np.maximum(t - at, 0.0)) + offset * after, 0.0)
    ref = np.where(after, size, 0.0)
    p = TLFMParams()
    m = step_metrics(_step_response(t, theta, ref, (0.004, -0.002)), p, at=at)
    rise = brentq(lambda s: unit(s) - 0.9, 0.0, 0.4) - brentq(lambda s: unit(s) - 0.1, 0.0, 0.2)
    overshoot = 100 * (math.exp(-math.pi * zeta / math.sqrt(1 - zeta**2)) + offset / size)
    assert m["rise_time_s"] == pytest.approx(rise, abs=2e-4)
    assert m["overshoot_pct"] == pytest.approx(overshoot, rel=1e-3)
    assert m["steady_error_deg"] == pytest.approx(math.degrees(offset), rel=1e-6)
    assert m["max_tip_deflection_deg"] == pytest.approx(
        [math.degrees(0.004 / p.link_length[0]), math.degrees(0.002 / p.link_length[1])])


@pytest.mark.parametrize("at, ref_step, words", [
    (0.0, 0.3, "at must lie in the run"), (5.8, 0.3, "at must lie in the run"),
    (0.5, 0.0, "does not step at 0.5 s")])
def test_step_metrics_says_what_is_wrong_with_the_step(at, ref_step, words):
    from tlfmctl.studies import step_metrics

    t = np.arange(0.0, 6.0, 0.01)
    ref = np.where(t >= 0.5, ref_step, 0.0)
    with pytest.raises(ValueError, match=words):
        step_metrics(_step_response(t, ref, ref), TLFMParams(), at=at)
