"""Benchmarks of tlfmctl's hot paths: run with ``python benchmarks/run.py``
(``--quick`` makes the Monte-Carlo study 4 serial draws instead of 16, serially and on
two workers; ``--dask`` adds 4,000 digital draws on a Dask LocalCluster against a process
pool, about 12 minutes more). The full run includes the rig's-terms output-feedback Monte
Carlo of 1,000 draws and Quanser's LQR on them (`bench_output_feedback_monte_carlo`,
about 11 minutes on two cores).

Shared, noisy machines: each figure is a median over repeats, and every speed target is a
ratio against a reference measured side by side in the same run.
"""

from __future__ import annotations

import statistics
import sys
import time

import numpy as np


def median_time(func, number, repeat=15):
    """Median over `repeat` runs of the mean time of one call (s)."""
    samples = []
    for _ in range(repeat):
        start = time.perf_counter()
        for _ in range(number):
            func()
        samples.append((time.perf_counter() - start) / number)
    return statistics.median(samples)


def interleaved(funcs, number, repeat=15):
    """Median times of several functions, sampled alternately so load hits them alike."""
    samples = {name: [] for name in funcs}
    for _ in range(repeat):
        for name, func in funcs.items():
            start = time.perf_counter()
            for _ in range(number):
                func()
            samples[name].append((time.perf_counter() - start) / number)
    return {name: statistics.median(v) for name, v in samples.items()}


def bench_model():
    from tlfmctl import TLFM

    arm = TLFM()
    rng = np.random.default_rng(0)
    q = np.concatenate([[0.3, -0.5], 1e-3 * rng.normal(size=4)])
    qd = np.concatenate([[2.0, -1.0], 0.1 * rng.normal(size=4)])
    tau = np.array([1.0, 0.2])
    m = arm.mass_matrix(q)
    b = rng.normal(size=6)
    times = interleaved({"accelerations": lambda: arm.accelerations(q, qd, tau),
                         "solve": lambda: np.linalg.solve(m, b)}, number=2000)
    ratio = times["accelerations"] / times["solve"]
    print("model (default arm, 2 modes per link)")
    print(f"  accelerations, one call      {times['accelerations'] * 1e6:8.1f} us")
    print(f"  numpy.linalg.solve 6x6       {times['solve'] * 1e6:8.1f} us")
    print(f"  ratio                        {ratio:8.2f}   (target <= 8)")
    qs = np.tile(q, (1000, 1)) + 1e-3 * rng.normal(size=(1000, 6))
    qds = np.tile(qd, (1000, 1))
    taus = np.tile(tau, (1000, 1))
    batch = median_time(lambda: arm.accelerations(qs, qds, taus), number=20, repeat=9)
    print(f"  1000 states, one batched call {batch * 1e3:7.2f} ms "
          f"({batch * 1e6 / 1000:.2f} us per state)")
    return ratio


def bench_lmi():
    from tlfmctl import TLFM
    from tlfmctl.studies import workspace_sweep
    from tlfmctl.lmi import robust_state_feedback, state_feedback
    from tlfmctl.perturbation import fast_matrices

    arm = TLFM()
    a, b = fast_matrices(arm, 0.0)
    design = dict(decay=0.1, gain_bound=100.0)
    times = interleaved({
        "clarabel": lambda: state_feedback(a, b, solver="clarabel", **design),
        "cvxopt": lambda: state_feedback(a, b, solver="cvxopt", **design)},
        number=3, repeat=9)
    inner = state_feedback(a, b, **design).solve_time
    print("LMI-SFC (8 states, 2 inputs, decay 0.1 + gain bound 100), posed in PICOS")
    print(f"  through the Clarabel bridge   {times['clarabel'] * 1e3:8.1f} ms "
          f"(Clarabel itself {inner * 1e3:.1f} ms)   (target < 50 ms)")
    print(f"  through PICOS + CVXOPT        {times['cvxopt'] * 1e3:8.1f} ms")
    print(f"  ratio cvxopt / clarabel       {times['cvxopt'] / times['clarabel']:8.2f}")
    grid = np.radians(np.linspace(-90, 90, 19))
    robust = robust_state_feedback([fast_matrices(arm, t) for t in grid], decay=0.05)
    sweep_time = median_time(lambda: workspace_sweep(arm, robust, damping=False), number=1,
                             repeat=3)
    print(f"  91-point theta2 sweep (poles, PBH, margins) {sweep_time:6.2f} s (target < 10 s)")


def bench_lmi_designs():
    import control as ct

    from tlfmctl import TLFM, TLFMParams
    from tlfmctl.lmi import LMIError, hinf_state_feedback, state_feedback
    from tlfmctl.perturbation import fast_matrices, fast_subsystem

    times = []
    start_all = time.perf_counter()
    for payload in (0.05, 0.157, 0.5):
        arm = TLFM(TLFMParams(payload_mass=payload))
        for theta in np.radians(np.arange(-90, 91, 15)):
            for damping in (True, False):
                a, b = fast_matrices(arm, theta, damping=damping)
                for decay in (0.05, 0.1, 0.2, 0.3, 0.5):
                    for objective in (None, "min_gain"):
                        start = time.perf_counter()
                        state_feedback(a, b, decay=decay, objective=objective)
                        times.append(time.perf_counter() - start)
    total = time.perf_counter() - start_all
    arm = TLFM()
    a, b = fast_matrices(arm, 0.0, damping=True)
    a3, b3 = fast_matrices(TLFM(n_modes=3), 0.0, damping=True)
    sampled = ct.sample_system(fast_subsystem(arm, 0.0, damping=True), 0.01)
    x0 = np.zeros((4, 8))
    x0[0, 0], x0[1, 0], x0[2, 1], x0[3, 1] = 0.01, -0.01, 0.01, -0.01
    cz = np.vstack([np.eye(8), np.zeros((2, 8))])
    dzu = np.vstack([np.zeros((8, 2)), np.eye(2)])
    designs = {
        "min_gain": lambda: state_feedback(a, b, decay=0.2, objective="min_gain"),
        "discrete": lambda: state_feedback(sampled.A, sampled.B, dt=0.01, decay=0.5),
        "input_bound": lambda: state_feedback(a, b, decay=0.1, input_bound=[8.39, 1.04],
                                              initial_states=x0),
        "hinf": lambda: hinf_state_feedback(a, b, b, cz, dzu),
        "three_modes": lambda: state_feedback(a3, b3, decay=0.2, objective="min_gain")}
    failed = {}
    for name, design in list(designs.items()):
        try:  # a design that fails on this machine is reported, not timed
            design()
        except LMIError as error:
            failed[name] = str(error)
            del designs[name]
    new = interleaved(designs, number=1, repeat=5)
    new.update({name: float("nan") for name in failed})
    print("LMI designs (issue grid: 780 designs, 8 states, 2 inputs)")
    print(f"  grid: median {np.median(times) * 1e3:6.1f} ms, max {max(times) * 1e3:6.1f} ms, "
          f"all {total:5.1f} s")
    print(f"  8-state min-gain, decay 0.2   {new['min_gain'] * 1e3:8.1f} ms   (target < 50 ms)")
    print(f"  8-state discrete, dt 0.01     {new['discrete'] * 1e3:8.1f} ms")
    print(f"  8-state input bound, 4 states {new['input_bound'] * 1e3:8.1f} ms")
    print(f"  8-state H-infinity            {new['hinf'] * 1e3:8.1f} ms")
    print(f"  12-state (3 modes) min-gain   {new['three_modes'] * 1e3:8.1f} ms")
    for name, message in failed.items():
        print(f"  {name} FAILED on this machine: {message}")


def bench_simulation():
    from scipy.integrate import solve_ivp
    from threadpoolctl import threadpool_limits

    from tlfmctl import TLFM
    from tlfmctl.closedloop import (FusedClosedLoop, design_gains, digital_controller,
                                    simulate)

    arm = TLFM()
    gains = design_gains(arm)
    fused = FusedClosedLoop(arm, gains)
    probe = simulate(T=0.01, gains=gains)  # settings as simulate uses them
    x0 = probe.states[:, 0]
    atol = np.full(12, 1e-9)
    atol[[0, 1, 6, 7]] = 1e-7
    timepts = np.linspace(0.0, 10.0, 10001)
    state = {}

    def io_path():
        state["io"] = simulate(gains=gains)

    import control as ct

    from tlfmctl.closedloop import closed_loop
    ordered_loop = closed_loop(arm, gains, name="composite")

    def ordered_path():  # the OrderedInterconnect itself, as simulate ran it to 2026-12-20
        with threadpool_limits(limits=1, user_api="blas"):
            state["ordered"] = ct.input_output_response(
                ordered_loop, [0.0, 10.0], 0, x0, evaluation_times=timepts,
                solve_ivp_kwargs=dict(method="Radau", rtol=2e-4, atol=atol,
                                      jac=fused.jacobian))

    def fused_path():  # with one BLAS thread, as simulate() runs
        with threadpool_limits(limits=1, user_api="blas"):
            state["fused"] = solve_ivp(fused, (0.0, 10.0), x0, method="Radau", rtol=2e-4,
                                       atol=atol, jac=fused.jacobian, t_eval=timepts)

    def fused_with_outputs():   # the signals of every time at once, as simulate has them
        with threadpool_limits(limits=1, user_api="blas"):
            sol = solve_ivp(fused, (0.0, 10.0), x0, method="Radau", rtol=2e-4, atol=atol,
                            jac=fused.jacobian, t_eval=timepts)
            state["signals"] = fused.signals_at(sol.t, sol.y)

    def fused_with_pointwise_outputs():   # one pass a time, as simulate had them to 0.2
        with threadpool_limits(limits=1, user_api="blas"):
            sol = solve_ivp(fused, (0.0, 10.0), x0, method="Radau", rtol=2e-4, atol=atol,
                            jac=fused.jacobian, t_eval=timepts)
            state["pointwise"] = np.array([fused.signals(t, x)
                                           for t, x in zip(sol.t, sol.y.T)]).T

    plant3 = TLFM(n_modes=3)
    digital_gains = design_gains(arm, sample_time=0.002)

    def digital():  # the digital composite at 500 Hz, torques held, RK4 between samples
        state["digital"] = simulate(gains=digital_gains, sample_time=0.002, saturate=True)

    def unknown_plant():  # the nominal controller on a 3-mode plant: modal sensor in the loop
        state["plant3"] = simulate(gains=gains, plant=plant3)

    from tlfmctl.estimation import design_estimator
    from tlfmctl.sensors import Sensors
    estimator = design_estimator(arm, 0.002)
    output_ctrl = digital_controller(arm, gains=digital_gains, feedback="output",
                                     estimator=estimator)

    def output_feedback():  # the same law on a Kalman filter's estimates, the rig's sensors
        state["output"] = simulate(output_ctrl, sample_time=0.002, saturate=True,
                                   sensors=Sensors())

    times = interleaved({"io": io_path, "ordered": ordered_path, "fused": fused_path,
                         "fused+outputs": fused_with_outputs,
                         "fused+pointwise": fused_with_pointwise_outputs,
                         "plant3": unknown_plant, "digital": digital,
                         "output": output_feedback}, number=1, repeat=5)
    plain = median_time(lambda: simulate(gains=gains, ordered=False), number=1, repeat=3)
    agree_states = np.abs(state["io"].states - state["fused"].y).max()
    joints = np.abs(state["io"].outputs[:2] - state["ordered"].outputs[:2]).max()
    agree_outputs = np.abs(state["io"].outputs - state["signals"]).max()
    agree_pointwise = np.abs(state["signals"] - state["pointwise"]).max()
    print("paper scenario, composite, 10 s at 1 kHz output (Radau, rtol 2e-4, fused Jacobian)")
    print(f"  simulate: input_output_response on the fused loop {times['io']:6.2f} s   "
          f"(target < 2 s)")
    print(f"  input_output_response (OrderedInterconnect) {times['ordered']:6.2f} s   (ratio "
          f"simulate / this {times['io'] / times['ordered']:.2f})")
    print(f"  input_output_response (python-control's own interconnect) {plain:6.2f} s")
    print(f"  solve_ivp on the fused right-hand side      {times['fused']:6.2f} s")
    print(f"  ... plus the same output signals at 10,001 points, all at once "
          f"{times['fused+outputs']:6.2f} s")
    print(f"  ... or one point a time (FusedClosedLoop.signals) "
          f"{times['fused+pointwise']:6.2f} s")
    print(f"  ratio io / fused integration                {times['io'] / times['fused']:6.2f}")
    print(f"  ratio io / fused with outputs               "
          f"{times['io'] / times['fused+outputs']:6.2f}   (target <= 1.5)")
    print(f"  agreement: states {agree_states:.1e}, outputs {agree_outputs:.1e} (all at "
          f"once and point by point {agree_pointwise:.1e}); simulate and the "
          f"OrderedInterconnect's joints {joints:.1e} rad")
    print(f"  the same controller on a 3-mode plant       {times['plant3']:6.2f} s   "
          f"(ratio to the default run {times['plant3'] / times['io']:.2f})")
    print(f"  the digital composite at 500 Hz (5,000 samples, {state['digital'].substeps} RK4 "
          f"steps each) {times['digital']:6.2f} s   (ratio to the continuous run "
          f"{times['digital'] / times['io']:.2f}, target <= 1.5)")
    print(f"  ... on the rig's sensors through its Kalman filter (output feedback) "
          f"{times['output']:6.2f} s   (ratio to the full-state digital run "
          f"{times['output'] / times['digital']:.2f})")


def bench_rig(fit_time=True):
    from tlfmctl.rig import fit, identified_params, load_run, replay

    run = load_run("quanser_2dsfl_fsf")
    params = identified_params()
    state = {}

    def full():
        state["full"] = replay(run, params)

    times = interleaved({"full": full,
                         "partial": lambda: replay(run, params, feedback="partial")},
                        number=1, repeat=3)
    print(f"rig: replay of the shipped {run.t[-1]:.1f} s run ({len(run.t)} samples, Quanser's "
          "LQR on the identified arm, ROS2 between samples)")
    print(f"  full-state feedback       {times['full']:6.2f} s   (target < 10 s)")
    print(f"  partial-state feedback    {times['partial']:6.2f} s")
    if fit_time:
        short = run.window(0.0, 2.0)
        start = time.perf_counter()
        res = fit(short, params, parameters=["rigidity_scale_1", "joint_damping_1"],
                  max_nfev=10)
        took = time.perf_counter() - start
        print(f"  fit of 2 parameters on 2 s of it: {took:6.2f} s, {res.nfev} evaluations "
              f"({took / max(res.nfev, 1):.2f} s each with its Jacobian columns; the full "
              "11-parameter fit: `tlfmctl rig --fit`, docs/rig.md)")


def bench_engine(batch=256, serial=3):
    """The batched sampled-data engine against the serial runs it replaces, per member,
    and against the bare batched model evaluations it makes."""
    import numpy as np

    from tlfmctl import TLFM, simulate
    from tlfmctl.closedloop import SimulationDiverged, design_gains, sample_substeps
    from tlfmctl.engine import ArmBatch, DigitalLawBatch, sampled_batch_response
    from tlfmctl.studies import monte_carlo_plant

    arm = TLFM()
    ts, T = 0.002, 10.0
    gains = design_gains(arm, "composite", sample_time=ts)
    rng = np.random.default_rng(0)
    plants = [monte_carlo_plant(arm.params, {"payload_mass": rng.uniform(0.05, 0.2),
                                             "modal_damping": rng.uniform(0.005, 0.05)})
              for _ in range(batch)]
    sub = max(sample_substeps(p, ts, 2) for p in plants)
    law = DigitalLawBatch(arm, gains, "composite", ts, size=batch)
    start = time.perf_counter()
    runs = sampled_batch_response(law, ArmBatch(plants), T=T, substeps=sub)
    batched = time.perf_counter() - start
    start = time.perf_counter()
    for p in plants[:serial]:
        try:
            simulate("composite", T=T, arm=arm, gains=gains, plant=p, sample_time=ts)
        except SimulationDiverged:   # a plant the design does not hold: stopped early
            pass
    single = (time.perf_counter() - start) / serial
    model = ArmBatch(plants)
    n = model.n_dof
    q, qd, tau = np.zeros((batch, n)), np.zeros((batch, n)), np.zeros((batch, 2))
    q[:, 1] = 0.5
    calls = round(T / ts) * sub * 4
    start = time.perf_counter()
    for _ in range(calls // 10):
        model.accelerations(q, qd, tau)
    bare = (time.perf_counter() - start) * 10
    print(f"Batched sampled-data engine: {batch} plants (2 modes per link, payload and "
          f"damping drawn), the {T:g} s digital composite at 500 Hz, {sub} RK4 steps a sample")
    print(f"  batch of {batch}                  {batched:8.2f} s   "
          f"({1e3 * batched / batch:.1f} ms per member; {sum(d is not None for d in runs.diverged)}"
          f" diverged)")
    print(f"  serial simulate(), {serial} members    {single:8.2f} s per member   "
          f"(batched {single * batch / batched:.1f} x faster per member)")
    print(f"  bare batched model, {calls} calls {bare:8.2f} s   "
          f"(engine / model evaluations {batched / bare:.2f})")


def bench_continuous_engine(batch=64, serial=3):
    """The batched continuous engine against the serial Radau runs it replaces (what
    simulate() does), per member, on Monte-Carlo plants of one mode count."""
    from tlfmctl import TLFM, simulate
    from tlfmctl.closedloop import SimulationDiverged, continuous_batch_response, design_gains
    from tlfmctl.studies.robustness import (_monte_carlo_bounds, _monte_carlo_draws,
                                            monte_carlo_plant)

    arm = TLFM()
    gains = design_gains(arm)
    for modes in (2, 4):
        draws = _monte_carlo_draws(batch, 0, _monte_carlo_bounds(
            {"modes_1": (modes, modes), "modes_2": (modes, modes)}))
        plants = [monte_carlo_plant(arm.params, d) for d in draws]
        start = time.perf_counter()
        runs = continuous_batch_response(arm, plants, gains, T=10.0)
        batched = time.perf_counter() - start
        start = time.perf_counter()
        for p in plants[:serial]:
            try:
                simulate("composite", T=10.0, arm=arm, gains=gains, plant=p)
            except SimulationDiverged:
                pass
        single = (time.perf_counter() - start) / serial
        start = time.perf_counter()
        for p in plants[:serial]:
            try:
                simulate("composite", T=10.0, arm=arm, gains=gains, plant=p, method="RODAS4")
            except SimulationDiverged:
                pass
        alone = (time.perf_counter() - start) / serial
        print(f"Batched continuous engine: {batch} Monte-Carlo plants with {modes} modes per "
              f"link, the 10 s paper run ({sum(isinstance(r, Exception) for r in runs)} "
              f"diverged)")
        print(f"  batch of {batch}                   {batched:8.2f} s   "
              f"({batched / batch:.3f} s per member)")
        print(f"  serial simulate() (Radau), {serial}   {single:8.2f} s per member   "
              f"(batched {single * batch / batched:.1f} x faster per member)")
        print(f"  method='RODAS4', a batch of one {alone:8.2f} s per member   "
              f"(Radau / RODAS4 alone {single / alone:.2f})")


def bench_digital_monte_carlo(draws=1000, workers=2):
    """The rig's robustness question: the digital composite at 500 Hz on `draws` plants
    with 2 modes per link, through the batched engine on `workers` processes."""
    from tlfmctl import TLFM
    from tlfmctl.closedloop import design_gains
    from tlfmctl.studies import monte_carlo
    from tlfmctl.workers import process_pool

    gains = design_gains(TLFM(), "composite", sample_time=0.002)
    ranges = {"modes_1": (2, 2), "modes_2": (2, 2)}
    start = time.perf_counter()
    with process_pool(workers) as pool:
        mc = monte_carlo(draws, seed=0, ranges=ranges, gains=gains, sample_time=0.002,
                         executor=pool, chunk=-(-draws // (2 * workers)))
    took = time.perf_counter() - start
    print(f"Digital Monte Carlo: {draws} draws of the 10 s digital composite at 500 Hz, 2 "
          f"modes per link, {workers} workers")
    print(f"  batched engine                {took:8.1f} s   ({took / draws:.3f} s per draw; "
          f"stable {mc.stable_fraction:.3f})")


def bench_output_feedback_monte_carlo(draws=1000, workers=2, serial=4):
    """The rig's robustness question on the rig's terms: the digital composite designed
    on the identified arm, on `draws` plants drawn around it (2 modes per link, Coulomb
    friction kept), each read through the rig's sensors with its own seed, its Kalman
    filter's estimates fed back, current limits, 500 Hz; the batched engine on
    `workers` processes against `serial` of the same draws run one at a time; and
    Quanser's LQR on the same plants, sensors and drives (`rig.quanser_monte_carlo`,
    batched on one process), their tip RMS side by side."""
    import numpy as np

    from tlfmctl import TLFM, simulate
    from tlfmctl.closedloop import design_gains
    from tlfmctl.rig import identified_params, quanser_monte_carlo
    from tlfmctl.studies import monte_carlo
    from tlfmctl.workers import process_pool

    params = identified_params()
    design = TLFM(params)
    gains = design_gains(design, "composite", sample_time=0.002)
    options = dict(seed=0, params=params, gains=gains, sample_time=0.002, feedback="output",
                   saturate="current", ranges={"modes_1": (2, 2), "modes_2": (2, 2)})
    start = time.perf_counter()
    with process_pool(workers) as pool:
        mc = monte_carlo(draws, executor=pool, chunk=-(-draws // (2 * workers)), **options)
    took = time.perf_counter() - start
    start = time.perf_counter()
    for i in range(serial):
        simulate("composite", T=10.0, arm=design, gains=gains, plant=mc.plant(i),
                 sample_time=0.002, saturate="current", sensors=mc.draw_sensors(i))
    single = (time.perf_counter() - start) / serial
    start = time.perf_counter()
    quanser = quanser_monte_carlo(mc)
    quanser_took = time.perf_counter() - start

    def p95(result):
        tips = [result.column("rms_tip_deflection_m", j) for j in (0, 1)]
        return [round(1e3 * float(np.nanpercentile(t, 95)), 3) for t in tips]

    print(f"Output-feedback Monte Carlo on the rig's terms: {draws} draws around the "
          f"identified arm (2 modes per link, Coulomb friction), rig sensors, current limits, "
          f"500 Hz, {workers} workers")
    print(f"  batched engine                {took:8.1f} s   ({took / draws:.3f} s per draw; "
          f"{single:.2f} s per draw serially: {single * draws / took:.1f} x)")
    print(f"  composite: stable {mc.stable_fraction:.3f} (linearised at rest), diverged "
          f"{sum(d is not None for d in mc.diverged)}; tip RMS 95th percentile "
          f"{p95(mc)} mm")
    print(f"  Quanser's LQR, same draws, batched on one process {quanser_took:6.1f} s: "
          f"stable {quanser.stable_fraction:.3f}, diverged "
          f"{sum(d is not None for d in quanser.diverged)}; tip RMS 95th percentile "
          f"{p95(quanser)} mm")


def bench_dask_monte_carlo(draws=4000, workers=2):
    """Issue 21's Dask figure: the digital Monte Carlo of `bench_digital_monte_carlo` on a
    Dask LocalCluster in chunks, against the same draws on a process pool (which the
    tests hold to the serial numbers: tests/test_studies.py): the same numbers exactly,
    and the time of each."""
    import numpy as np
    from dask.distributed import Client, LocalCluster

    from tlfmctl import TLFM
    from tlfmctl.closedloop import design_gains
    from tlfmctl.studies import monte_carlo
    from tlfmctl.workers import process_pool

    gains = design_gains(TLFM(), "composite", sample_time=0.002)
    options = dict(seed=0, ranges={"modes_1": (2, 2), "modes_2": (2, 2)}, gains=gains,
                   sample_time=0.002, chunk=-(-draws // (8 * workers)), progress=False)
    start = time.perf_counter()
    with process_pool(workers) as pool:
        pooled = monte_carlo(draws, executor=pool, **options)
    pool_time = time.perf_counter() - start
    with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                      dashboard_address=None) as cluster, Client(cluster) as client:
        start = time.perf_counter()
        remote = monte_carlo(draws, executor=client.get_executor(), **options)
        dask_time = time.perf_counter() - start
    same = (remote.draws == pooled.draws
            and all(str(a) == str(b) for a, b in zip(remote.metrics, pooled.metrics))
            and np.array_equal(remote.max_real, pooled.max_real, equal_nan=True))
    print(f"Digital Monte Carlo on Dask: {draws} draws of the 10 s digital composite at 500 Hz "
          f"in chunks of {options['chunk']}, {workers} workers")
    print(f"  process pool                  {pool_time:8.1f} s   (stable "
          f"{pooled.stable_fraction:.4f})")
    print(f"  Dask LocalCluster             {dask_time:8.1f} s   (same numbers: {same})")


def bench_monte_carlo(draws=16, pool=True):
    from concurrent.futures import ProcessPoolExecutor

    from tlfmctl.studies import monte_carlo

    start = time.perf_counter()
    serial = monte_carlo(draws, seed=0)
    serial_time = time.perf_counter() - start
    modes = [d["modes_1"] + d["modes_2"] for d in serial.draws]
    print(f"Monte Carlo, {draws} draws of the paper scenario (10 s each, composite; the nominal "
          f"controller on drawn plants, {min(modes)}-{max(modes)} modes in all)")
    print(f"  serial                        {serial_time:8.1f} s   "
          f"({serial_time / draws:.2f} s per draw; a mode count's draws batched when 4 or more)")
    if not pool:
        return
    with ProcessPoolExecutor(max_workers=2) as executor:
        start = time.perf_counter()
        parallel = monte_carlo(draws, seed=0, executor=executor)
        pool_time = time.perf_counter() - start
    same = all(str(a) == str(b) for a, b in zip(serial.metrics, parallel.metrics))
    print(f"  ProcessPoolExecutor(2)        {pool_time:8.1f} s   "
          f"({pool_time / draws:.2f} s per draw)")
    print(f"  speed-up                      {serial_time / pool_time:8.2f}   "
          f"(same numbers: {same})")


def main():
    print(f"python {sys.version.split()[0]}, numpy {np.__version__}")
    bench_model()
    bench_lmi()
    bench_lmi_designs()
    bench_simulation()
    bench_rig(fit_time="--quick" not in sys.argv)
    bench_engine(64 if "--quick" in sys.argv else 256)
    bench_continuous_engine(16 if "--quick" in sys.argv else 64)
    if "--quick" in sys.argv:
        bench_monte_carlo(4, pool=False)
    else:
        bench_monte_carlo()
        bench_digital_monte_carlo()
        bench_output_feedback_monte_carlo()
    if "--dask" in sys.argv:   # 4,000 draws twice: about 12 minutes on 2 cores
        bench_dask_monte_carlo()
    return 0


if __name__ == "__main__":
    sys.exit(main())
