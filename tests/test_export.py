"""The exported C controller, compiled with the system's C compiler, steps as the Python
controller does on a recorded 10 s run."""

import ctypes
import shutil
import subprocess

import numpy as np
import pytest

from tlfmctl import TLFM, simulate
from tlfmctl.closedloop import design_gains, digital_controller
from tlfmctl.controllers import paper_reference
from tlfmctl.export import controller_c_code, write_controller_c

TS = 0.002
CC = shutil.which("cc") or shutil.which("gcc")
needs_cc = pytest.mark.skipif(CC is None, reason="no C compiler on this machine")


def _library(source):
    """The source compiled strictly (C99, every warning an error) and loaded."""
    library = source.with_suffix(".so")
    subprocess.run([CC, "-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-pedantic",
                    "-shared", "-fPIC", "-o", str(library), str(source), "-lm"], check=True,
                   capture_output=True, text=True)
    return ctypes.CDLL(str(library))


def _compile(tmp_path, arm, controller, gains, **options):
    header, source = write_controller_c(tmp_path, arm, controller, TS, gains, **options)
    lib = _library(source)
    prefix = source.stem
    nx = int(header.read_text().split(f"{prefix.upper()}_N_STATES ")[1].split()[0])
    state = (ctypes.c_double * max(nx, 1))()
    getattr(lib, f"{prefix}_init")(ctypes.byref(state))
    step = getattr(lib, f"{prefix}_step")
    return state, step


def _recorded_inputs(arm, controller, gains, delay, T=10.0):
    """The controller's inputs at every sample of a T s (10 s) digital run of the
    paper's scenario (the plant's states at the samples, the reference)."""
    run = simulate(controller, T=T, arm=arm, gains=gains, sample_time=TS, output_dt=TS,
                   delay=delay)
    n = arm.n_dof
    x = run.states
    ref = [np.concatenate([np.ravel(v) for v in paper_reference(t)]) for t in run.time]
    readings = np.vstack([x[:2], x[n:n + 2], x[2:n], x[n + 2:]]).T
    return run.time, readings, np.array(ref)


@needs_cc
@pytest.mark.parametrize("controller, delay", [("composite", False), ("rigid_only", True),
                                               ("computed_torque", False)])
def test_the_c_controller_steps_as_the_python_one(tmp_path, controller, delay):
    arm = TLFM()
    gains = design_gains(arm, controller, sample_time=TS)
    if controller == "rigid_only":    # a delay the design holds (the composite's does not)
        assert simulate(controller, T=0.5, arm=arm, gains=gains, sample_time=TS, delay=True)
    times, readings, refs = _recorded_inputs(arm, controller, gains, delay)
    ctrl = digital_controller(arm, controller, TS, gains, delay=delay)
    worst, scale = _step_both(ctrl, *_compile(tmp_path, arm, controller, gains, delay=delay),
                              times, readings, refs)
    assert scale > 0.1                    # a run that moves the joints
    assert worst <= 1e-9 * scale, (worst, scale)   # measured: about 1e-15 of the scale


def _step_both(ctrl, state, step, times, readings, refs):
    """The Python controller and the compiled one stepped on the same inputs: (largest
    difference of their commands, largest command)."""
    xc = np.zeros(ctrl.nstates)
    command = (ctypes.c_double * 8)()
    worst, scale = 0.0, 0.0
    for t, r, ref in zip(times, readings, refs):
        u = np.concatenate([r, ref])
        out = np.asarray(ctrl.output(t, xc, u))
        xc = ctrl.dynamics(t, xc, u) if ctrl.nstates else xc
        step(ctypes.byref(state), (ctypes.c_double * len(r))(*r),
             (ctypes.c_double * 6)(*ref), command)
        worst = max(worst, float(np.max(np.abs(np.array(command[:]) - out))))
        scale = max(scale, float(np.abs(out).max()))
    return worst, scale


@needs_cc
@pytest.mark.parametrize("controller, delay", [("composite", False), ("rigid_only", True)])
def test_the_c_controller_with_integral_action_steps_as_the_python_one(tmp_path, controller,
                                                                       delay):
    """The law with integral action (`Gains.integral`; its two states after the rate
    filter's, before the delay's) written as C: the commands to 1e-9 of their scale on
    a 10 s run of an arm with Coulomb friction (the joints held off, so the integral
    grows). The integral gain is set by hand here: the C law is the Python law for any
    gains, whatever the design."""
    import dataclasses

    from tlfmctl import TLFMParams

    arm = TLFM(TLFMParams(joint_coulomb=(0.3, 0.3)))
    gains = design_gains(arm, controller, sample_time=TS)
    gains = dataclasses.replace(gains, integral=gains.lam @ gains.lam / 4)
    times, readings, refs = _recorded_inputs(arm, controller, gains, delay)
    ctrl = digital_controller(arm, controller, TS, gains, delay=delay)
    assert ctrl.nstates == 4 + (8 if delay else 0)
    state, step = _compile(tmp_path, arm, controller, gains, delay=delay)
    worst, scale = _step_both(ctrl, state, step, times, readings, refs)
    assert scale > 0.1
    assert worst <= 1e-9 * scale, (worst, scale)
    assert abs(state[2]) > 1e-6           # the C law's integral state moved


@needs_cc
@pytest.mark.slow
@pytest.mark.parametrize("integral", [False, True])
def test_the_c_controller_on_the_rigs_sensors_steps_as_the_python_one(
        tmp_path, digital_composite_gains, integral):
    """Output feedback exported whole (the theta2-scheduled Kalman filter, the law on its
    estimates, the disturbance cancelled, the torque saturated), compiled and stepped on
    the encoder and gauge readings of a recorded 10 s run on the rig's sensors (noise,
    quantisation, a gauge bias) against ``digital_controller(feedback="output")``: the
    commands and the filter's estimates to 1e-9 of their scale; with integral action
    (set by hand) too, its states among the law's."""
    import dataclasses

    from tlfmctl.estimation import design_estimator
    from tlfmctl.sensors import Sensors

    arm, controller, gains = TLFM(), "composite", digital_composite_gains
    if integral:
        gains = dataclasses.replace(gains, integral=gains.lam @ gains.lam / 4)
    run = simulate(controller, T=10.0, arm=arm, gains=gains, sample_time=TS, output_dt=TS,
                   saturate=True, sensors=Sensors(seed=3))
    labels = [f"theta_m[{i}]" for i in range(2)] + [f"defl_m[{i}]" for i in range(2)]
    readings = np.array([run.outputs[run.output_labels.index(k)] for k in labels]).T
    refs = [np.concatenate([np.ravel(v) for v in paper_reference(t)]) for t in run.time]
    estimator = design_estimator(arm, TS)
    ctrl = digital_controller(arm, controller, TS, gains, feedback="output",
                              estimator=estimator)
    header, source = write_controller_c(tmp_path, arm, controller, TS, gains,
                                        feedback="output", estimator=estimator)
    text = source.read_text()
    assert "malloc" not in text and text.count("#include") == 2
    lib = _library(source)
    nx = estimator.nstates
    law_states = ctrl.nstates - nx
    assert f"#define {source.stem.upper()}_N_ESTIMATES {nx}" in header.read_text()

    class State(ctypes.Structure):
        _fields_ = [("law", ctypes.c_double * max(law_states, 1)),
                    ("x", ctypes.c_double * nx), ("started", ctypes.c_int)]

    state = State()
    getattr(lib, f"{source.stem}_init")(ctypes.byref(state))
    step = getattr(lib, f"{source.stem}_step")
    xc = np.concatenate([estimator.initial_state(readings[0]), np.zeros(law_states)])
    command, estimate = (ctypes.c_double * 8)(), (ctypes.c_double * nx)()
    python, c = [], []
    for t, r, ref in zip(run.time, readings, refs):
        u = np.concatenate([r, ref])
        python.append(np.asarray(ctrl.output(t, xc, u)))
        xc = ctrl.dynamics(t, xc, u)
        step(ctypes.byref(state), (ctypes.c_double * 4)(*r), (ctypes.c_double * 6)(*ref),
             command, estimate)
        c.append(np.concatenate([command[:], estimate[:]]))
    python, c = np.array(python), np.array(c)
    assert python.shape == c.shape and np.abs(python[:, :2]).max() > 0.1
    scale = np.maximum(np.abs(python).max(axis=0), 1e-12)
    worst = (np.abs(c - python).max(axis=0) / scale).max()
    assert worst <= 1e-9, worst       # measured: 4e-11 (sums in other orders)
    assert np.abs(python[:, :2]).max() <= max(arm.params.torque_limit) + 1e-12


def test_the_exported_source_is_self_contained_and_names_are_checked(tmp_path):
    arm = TLFM()
    gains = design_gains(arm, "rigid_only", sample_time=TS)
    header, source = controller_c_code(arm, "rigid_only", TS, gains, name="lab_arm")
    assert "malloc" not in source and source.count("#include") == 2
    assert "void lab_arm_step(lab_arm_state *state, const double readings[12]" in header
    with pytest.raises(ValueError, match="name must be a C identifier"):
        controller_c_code(arm, "rigid_only", TS, gains, name="2fast")
    write_controller_c(tmp_path, arm, "rigid_only", TS, gains)
    with pytest.raises(FileExistsError, match="overwrite=True"):
        write_controller_c(tmp_path, arm, "rigid_only", TS, gains)


@needs_cc
@pytest.mark.parametrize("feedback", ["full", "partial"])
def test_quansers_loop_in_c_steps_as_the_python_one_on_the_rigs_own_readings(tmp_path,
                                                                             feedback):
    """Quanser's lab loop exported as C, compiled, stepped on the shipped run's first
    10 s as the rig read it (its encoder angles, and its gauge angles before the filter,
    `rig.raw_gauge`), against `quanser_lqr` on the same readings: the same currents,
    filters and bias removal to 1e-9 of their scale; full-state, it also rebuilds the
    currents the rig itself logged."""
    from tlfmctl.export import write_quanser_c
    from tlfmctl.rig import load_run, quanser_lqr, raw_gauge

    run = load_run("quanser_2dsfl_fsf").window(0.0, 10.0)
    gauge = raw_gauge(run)
    n = gauge.shape[1]
    readings = np.vstack([np.radians(run["theta1_deg"][:n]), np.radians(run["theta2_deg"][:n]),
                          gauge]).T
    refs = np.radians(np.vstack([run["theta1_ref_deg"][:n], run["theta2_ref_deg"][:n]])).T
    header, source = write_quanser_c(tmp_path, feedback=feedback)
    library = tmp_path / "quanser_lqr.so"
    subprocess.run([CC, "-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-pedantic",
                    "-shared", "-fPIC", "-o", str(library), str(source)], check=True,
                   capture_output=True, text=True)
    lib = ctypes.CDLL(str(library))

    class State(ctypes.Structure):
        _fields_ = [("x", ctypes.c_double * 10), ("k", ctypes.c_long)]

    state = State()
    lib.quanser_lqr_init(ctypes.byref(state))
    ctrl = quanser_lqr(feedback=feedback)
    xc = np.zeros(ctrl.nstates)
    command = (ctypes.c_double * 8)()
    python, c = [], []
    for k, (r, ref) in enumerate(zip(readings, refs)):
        u = np.concatenate([r, ref])
        t = k * ctrl.dt
        python.append(np.asarray(ctrl.output(t, xc, u)))
        xc = ctrl.dynamics(t, xc, u)
        lib.quanser_lqr_step(ctypes.byref(state), (ctypes.c_double * 4)(*r),
                             (ctypes.c_double * 2)(*ref), command)
        c.append(np.array(command[:]))
    python, c = np.array(python), np.array(c)
    assert state.k == n and np.abs(python[:, :2]).max() > 0.5     # currents that move
    scale = np.abs(python).max(axis=0)
    assert np.all(np.abs(c - python).max(axis=0) <= 1e-9 * scale)
    if feedback == "full":      # the rig's own log, rebuilt to 6e-9 A in Python
        logged = np.vstack([run["current1_cmd_A"][:n], run["current2_cmd_A"][:n]]).T
        assert np.abs(c[:, :2] - logged).max() < 1e-6
