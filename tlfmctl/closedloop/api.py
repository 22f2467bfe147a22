"""The front door: `simulate` (checks, defaults, and dispatch to the continuous run or the
sampled-data engine), and the views that design their gains when none are given
(`digital_controller`, `linearize_sampled_loop`, `sampled_loop_at_plant_input`)."""

from __future__ import annotations

import warnings

import control as ct
import numpy as np

from ..controllers import paper_reference
from ..params import check_bool, check_positive, check_real
from ..registry import controller_spec
from ..sensors import Sensors
from ..stepping import arms_of_one_count, run_times, sample_grid
from .batch import (BATCH_MIN, BATCH_RTOL, _members, _sensings,
                    continuous_batch_response)
from .continuous import METHODS, continuous_response
from .divergence import SimulationDiverged
from .digital import check_digital_options, create_digital_controller
from .linear import sampled_closed_loop, sampled_open_loop
from .sampled import sampled_response
from .tuning import design_gains
from .wiring import design_arm, initial_angles, plant_arm


def _deprecated_keyword(old, new, value):
    warnings.warn(f"simulate({old}=...) is deprecated: use {new}= (python-control uses "
                  f"'{old}' for {'update-function parameters' if old == 'params' else 'the timebase'})",
                  DeprecationWarning, stacklevel=3)
    return value


def _controller_and_sample_time(controller, sample_time, delay):
    """`simulate`'s controller checked: (its `ControllerSpec`, or None for a controller
    system of one's own, and the sample time, a system's own ``dt`` by default)."""
    if not isinstance(controller, ct.InputOutputSystem):
        return controller_spec(controller), sample_time
    if not ct.isdtime(controller, strict=True):
        raise ValueError(f"controller {controller.name!r} must be discrete-time (a dt), "
                         f"got dt = {controller.dt!r}")
    if sample_time is None:
        sample_time = controller.dt
    elif abs(check_real("sample_time", sample_time) - controller.dt) > 1e-12:
        raise ValueError(f"sample_time = {sample_time!r} is not the controller's "
                         f"dt = {controller.dt!r}")
    if delay:
        raise ValueError("delay=True is for controllers of CONTROLLERS")
    return None, sample_time


def _sampled_controller(controller, design, ts, gains, phi, delay, sensors, remodel):
    """The discrete controller a sampled run steps: a system of one's own as given, or
    the `digital_controller` of a name (on the sensors' readings with `sensors`)."""
    if isinstance(controller, ct.InputOutputSystem):
        if gains is not None:
            raise ValueError("gains= designs a controller of CONTROLLERS; a controller "
                             "system brings its own")
        return controller
    if sensors is not None:
        noisy = min(sensors.gauge_noise) > 0
        return digital_controller(design, controller, ts, gains, phi=phi, feedback="output",
                                  sensors=sensors if noisy else None, remodel=remodel,
                                  delay=delay)   # delay=True: the ValueError saying why
    return digital_controller(design, controller, ts, gains, phi=phi, delay=delay,
                              remodel=remodel)


def simulate(controller="composite", T=10.0, arm=None, *, n_modes=None, output_dt=1e-3,
             gains=None, theta0=None, disturbance=True, saturate=False,
             trajectory=paper_reference, phi=1.0, method="Radau", rtol=None, atol=None,
             ordered=True, plant=None, sensor_points=None, roll_off=None, sample_time=None,
             delay=False, sensors=None, remodel=False, params=None, dt=None):
    """Simulate a closed loop on the full nonlinear arm with `control.input_output_response`.

    The default is the paper's scenario: the composite LMI-SMC + LMI-SFC controller on the
    default arm, theta1(0) = 0.05 rad and everything else zero, the reference of eqs.
    (42)-(43), the disturbance of docs/model.md ("Controllers and the closed loop"), 10 s
    with outputs every 1 ms.

    The controller knows `arm` (with `n_modes`): its gains are designed on it and its
    model terms computed from it. The plant it runs on is `plant`, by default the same
    arm; a different one (another payload, stiffness, damping, more modes) is a model the
    controller does not know, and the controller is fed the plant's joint states and the
    plant's deflections in the design model's modes (see `closed_loop`).

    Parameters
    ----------
    controller : str or control.NonlinearIOSystem
        A name of `CONTROLLERS`, or (with `sample_time`) a discrete-time controller of
        one's own (say `tlfmctl.rig.quanser_lqr`), fed by its input names (``theta[i]``,
        ``dtheta[i]``, ``eta[j]``, ``deta[j]``, ``defl[i]``, ``theta_d[i]`` or
        ``theta_ref[i]``, ``dtheta_d[i]``, ``ddtheta_d[i]``) and read by ``tau[i]`` or,
        through the drives, ``current_cmd[i]``.
    T : float
        Duration (s).
    arm : TLFM, TLFMParams or None
        The controller's design model (a `TLFMParams` is built with `n_modes`); default
        the rig.
    n_modes : int or tuple, optional
        Modes per link of the design model when `arm` is not a `TLFM` (default 2).
    output_dt : float
        Interval of the returned time points (s); the integrator picks its own steps.
    gains : Gains, optional
        Default `design_gains(arm, controller)`.
    theta0 : array_like, shape (2,), optional
        Initial joint angles (rad); default (0.05, 0).
    disturbance, trajectory, phi
        See `closed_loop`.
    saturate : bool or "current"
        Clip the torques to the plant's `torque_limit` (True), or (with `sample_time`)
        run them through its drives ("current"): the controller's torque becomes the
        current of its model's drives, clipped to the plant's current limits, then the
        plant's torque (`TLFMParams.torque_per_amp`).
    method : str
        solve_ivp method through `control.input_output_response`; an implicit one
        ("Radau", "BDF") for this stiff loop. Or "RODAS4": the run of the batched
        continuous engine (`continuous_batch_response` of this plant alone), what a
        continuous `tlfmctl.studies.monte_carlo` draw is, bit for bit (the same loop,
        Radau's run to the tolerances; a controller with an array kernel, the disturbance
        True or False).
    rtol : float, optional
        Relative tolerance, in [1e-10, 0.1): default 2e-4, or `BATCH_RTOL` with "RODAS4".
    atol : float or array, optional
        Default: 1e-7 on the joint angles (rad) and rates (rad/s), 1e-9 on the modal
        coordinates (m) and rates (m/s). With rtol = 2e-4 the default run stays within
        1.1e-8 rad and 7.4e-9 m of Radau at rtol = 1e-9, atol = 1e-12 (measured; the
        tests hold it to 1e-6 rad and 1e-7 m against rtol = 1e-8, atol = 1e-11).
    ordered : bool
        Integrate the loop's blocks called once each in signal-flow order, fused into one
        right-hand side with the plant's dynamics compiled (`FusedClosedLoop.system`: a
        run agrees with one of `closed_loop`'s `tlfmctl.interconnect.OrderedInterconnect`
        to round-off, 6e-9 rad on the paper's scenario); False integrates python-control's
        own interconnection (slower; for comparison).
    plant : TLFM, optional
        The arm integrated, with its own parameters and mode count (at least the design
        model's per link); default the design model.
    sensor_points, roll_off : optional
        See `closed_loop`.
    sample_time : float, optional
        Run the controller digitally at this sample time T (s): `digital_controller`
        evaluated at t = k T from the plant's signals (and the reference) at that
        instant, its torque held until the next sample (zero-order hold), the plant
        integrated in between (RK4, `SUBSTEP_PHASE`; `method`, `rtol`, `atol` and
        `ordered` do not apply). Default gains: the digital design for T
        (`design_gains(sample_time=T)`); pass the continuous design's to sample it as
        it is. T and `output_dt` must be whole multiples of one another,
        T a whole number of samples.
    delay : bool
        With `sample_time`: apply each sample's torque one sample late.
    remodel : bool
        With `sample_time`: run digital gains designed on another arm than `arm` on
        purpose (the controller's model changed, its gains kept); without it that is a
        ValueError (`tlfmctl.registry.Gains.check_model`). A plant the controller does
        not know is `plant`, not this.
    sensors : tlfmctl.sensors.Sensors, optional
        With `sample_time`: the controller sees only what the rig measures, the encoder
        and gauge angles as these sensors read the plant (quantised, noisy, biased,
        seeded); a controller of `CONTROLLERS` becomes its output-feedback form on a
        Kalman filter designed on `arm` for these sensors' noise (for the rig's measured
        level when they have none: a filter designed for exact gauges would trust them
        exactly) (``digital_controller(feedback="output")``). The response adds the true gauge
        angles ``defl[i]`` (always, with `sample_time`), the readings ``theta_m[i]``,
        ``defl_m[i]`` and the controller's estimates.
    params, dt
        Deprecated names of `arm` and `output_dt` (0.1; removed in 0.3).

    Returns
    -------
    LoopResponse
        A `control.TimeResponseData`: outputs ``theta[i], dtheta[i], theta_d[i], eta[j],
        deta[j], tip[i], s[i], tau_s[i], tau_f[i], tau[i]`` (and ``d[i]``), states the
        plant's q, q' (``eta``, ``deta``, ``tip`` are the plant's, all its modes);
        ``sysname`` is the controller's name; its fields ``n_modes`` (the plant's modes
        per link), ``design_modes`` and ``design_model`` (the design model's modes and
        fingerprint) and, with `sample_time`, ``sample_time``, ``sample_times`` and
        ``substeps``.

    Raises
    ------
    SimulationDiverged
        When a signal leaves its plausible range, a block produces NaN or infinity, or
        the integrator fails, with the time and the signal (with `sample_time`, checked
        at every sample).
    ValueError
        For a bad argument, naming it and the value.

    Examples
    --------
    >>> r = simulate(T=0.05)
    >>> r.outputs.shape[1], r.output_labels[:2], r.sysname
    (51, ['theta[0]', 'theta[1]'], 'composite')
    """
    if params is not None:
        if arm is not None:
            raise ValueError("pass arm= only (params= is its deprecated name)")
        arm = _deprecated_keyword("params", "arm", params)
    if dt is not None:
        output_dt = _deprecated_keyword("dt", "output_dt", dt)
    spec, sample_time = _controller_and_sample_time(controller, sample_time, delay)
    T, output_dt = run_times(T, output_dt)
    rtol = check_real("rtol", (BATCH_RTOL if method == "RODAS4" else 2e-4) if rtol is None
                      else rtol)
    if not 1e-10 <= rtol < 0.1:
        raise ValueError(f"rtol must be in [1e-10, 0.1), got {rtol!r} (a smaller one "
                         "makes the implicit solver crawl)")
    if method not in METHODS:
        raise ValueError(f"method must be one of {list(METHODS)}, got {method!r}")
    design = design_arm(arm, n_modes)
    plant = plant_arm(design, plant)
    if sensors is not None and not isinstance(sensors, Sensors):
        raise ValueError(f"sensors must be a tlfmctl.sensors.Sensors, got {sensors!r}")
    if sample_time is not None:
        if roll_off is not None:
            raise ValueError("roll_off= filters the continuous fast law; with sample_time= "
                             "design the roll-off into the digital law instead")
        if saturate != "current":
            saturate = check_bool("saturate", saturate)
        ts = check_positive("sample_time", sample_time, "s")
        sample_grid(T, output_dt, ts)   # before a design that may take seconds
        ctrl = _sampled_controller(controller if spec is None else spec.name, design, ts,
                                   gains, phi, delay, sensors, remodel)
        x0 = np.zeros(2 * plant.n_dof)
        x0[:2] = initial_angles(theta0)
        return sampled_response(ctrl, design, plant, T=T, output_dt=output_dt, x0=x0,
                                trajectory=trajectory, disturbance=disturbance,
                                saturate=saturate, sensor_points=sensor_points,
                                name=ctrl.name if spec is None else spec.name,
                                sensors=sensors)
    if check_bool("delay", delay):
        raise ValueError("delay=True needs sample_time=: a continuous loop has no samples")
    if sensors is not None:
        raise ValueError("sensors= needs sample_time=: the rig's sensors are read at samples")
    if gains is None:
        gains = design_gains(design, spec.name)
    else:
        gains.check_sample_time(None)
    if method == "RODAS4":
        (run,) = continuous_batch_response(
            design, [plant], gains, spec.name, T=T, output_dt=output_dt, theta0=theta0,
            disturbance=disturbance, saturate=saturate, trajectory=trajectory, phi=phi,
            sensor_points=sensor_points, roll_off=roll_off, rtol=rtol, atol=atol)
        if isinstance(run, SimulationDiverged):
            raise run
        return run
    return continuous_response(design, plant, gains, spec.name, T=T, output_dt=output_dt,
                               theta0=theta0, disturbance=disturbance, saturate=saturate,
                               trajectory=trajectory, phi=phi, method=method, rtol=rtol,
                               atol=atol, ordered=ordered, sensor_points=sensor_points,
                               roll_off=roll_off)



def continuous_runs(design, plants, gains, controller="composite", *, T=10.0,
                    disturbance=True, saturate=False, sensor_points=None, roll_off=None,
                    method=None):
    """A study's continuous runs of one loop on B plants of one mode count: one batch of
    `continuous_batch_response` (`method` "RODAS4", by default when there are
    `BATCH_MIN` or more), or each `simulate`'s run through Radau ("Radau"); the
    arguments as `continuous_batch_response`'s, the paper's scenario. Returns (the runs,
    each a `LoopResponse` or the `SimulationDiverged` of its member, and the method), so
    that run i is ``simulate(..., method=method)`` bit for bit."""
    plants = arms_of_one_count("plants", plants)
    b = len(plants)
    if method is None:
        method = "RODAS4" if b >= BATCH_MIN else "Radau"
    if method not in ("RODAS4", "Radau"):
        raise ValueError(f"method must be 'RODAS4', 'Radau' or None, got {method!r}")
    if method == "RODAS4":
        return continuous_batch_response(design, plants, gains, controller, T=T,
                                         disturbance=disturbance, saturate=saturate,
                                         sensor_points=sensor_points, roll_off=roll_off), \
            "RODAS4"
    runs = []
    for d, g, p, s in zip(_members("design", design, b), _members("gains", gains, b),
                          plants, _sensings(sensor_points, b)):
        try:
            runs.append(simulate(controller, T=T, arm=d, gains=g, plant=p,
                                 disturbance=disturbance, saturate=saturate,
                                 sensor_points=s, roll_off=roll_off))
        except SimulationDiverged as error:
            runs.append(error)
    return runs, "Radau"


def _designed_view(view, arm, gains, theta, options):
    """`view` (a linearisation of `tlfmctl.closedloop.linear` that takes designed gains)
    of the sampled loop, with the digital design for the sample time when `gains` is
    None."""
    if gains is None:
        gains = design_gains(arm, options["controller"], sample_time=options["sample_time"])
    return view(arm, gains, theta, **options)


def linearize_sampled_loop(arm, gains=None, theta=(np.pi / 4, np.pi / 6), *,
                           controller="composite", sample_time=0.002, delay=False,
                           rate_filter=None, plant=None, sensor_points=None, phi=1.0,
                           feedback="state", estimator=None, resample=False,
                           remodel=False):
    """The sampled loop linearised at rest at a configuration: the plant's linearisation
    discretised with a zero-order hold (`control.sample_system`), closed by the digital
    controller's linearisation (`digital_controller`, central differences of its output
    and update at the rest point, the reference held there).

    With ``feedback="output"`` the controller reads the plant's encoder and gauge angles
    (exactly: the linearisation has no quantisation, noise or bias) through its Kalman
    filter (`estimator`, default designed on `arm`), whose states, at rest with the arm,
    are the controller's. When the filter's model is the plant's ZOH linearisation (the
    plant is `arm`, at a theta2 of the filter's schedule) the poles are those of the
    state-feedback loop and the filter's error poles (separation; tests/test_estimation.py).

    Parameters
    ----------
    feedback : {"state", "output"}
    estimator : tlfmctl.estimation.Estimator, optional
        With ``feedback="output"``.

    Other parameters are those of `simulate` and `digital_controller`.

    Returns
    -------
    control.StateSpace
        Discrete time, ``dt = sample_time``; states the plant's q, q' then the
        controller's; no inputs; outputs the states.

    Examples
    --------
    >>> from tlfmctl import TLFM
    >>> loop = linearize_sampled_loop(TLFM(), controller="rigid_only", sample_time=0.002)
    >>> loop.dt, loop.nstates
    (0.002, 14)
    """
    return _designed_view(sampled_closed_loop, arm, gains, theta, dict(
        controller=controller, sample_time=sample_time, delay=delay, rate_filter=rate_filter,
        plant=plant, sensor_points=sensor_points, phi=phi, feedback=feedback,
        estimator=estimator, resample=resample, remodel=remodel))


def sampled_loop_at_plant_input(arm, gains=None, theta=(np.pi / 4, np.pi / 6), *,
                                controller="composite", sample_time=0.002, delay=False,
                                rate_filter=None, plant=None, sensor_points=None, phi=1.0,
                                feedback="state", estimator=None, resample=False,
                                remodel=False):
    """The sampled loop broken at the plant input and linearised at rest at theta:
    L(z) from a held torque ``tau_in[i]`` through the zero-order-hold plant and the
    digital controller to the torque it commands, in the negative-feedback convention of
    `tlfmctl.analysis.loop_margins` (which gives its margins; its frequency grid ends at
    the Nyquist frequency pi / T). Closing L with unit negative feedback gives
    `linearize_sampled_loop`; ``feedback="output"`` (and `estimator`) breaks the
    observer-based loop there, as `linearize_sampled_loop` closes it.

    Returns
    -------
    control.StateSpace
        Discrete time, ``dt = sample_time``; inputs ``tau_in[i]``, outputs ``tau_c[i]``.

    Examples
    --------
    >>> from tlfmctl import TLFM
    >>> L = sampled_loop_at_plant_input(TLFM(), controller="rigid_only", sample_time=0.002)
    >>> L.dt, L.input_labels, L.nstates
    (0.002, ['tau_in[0]', 'tau_in[1]'], 14)
    """
    return _designed_view(sampled_open_loop, arm, gains, theta, dict(
        controller=controller, sample_time=sample_time, delay=delay, rate_filter=rate_filter,
        plant=plant, sensor_points=sensor_points, phi=phi, feedback=feedback,
        estimator=estimator, resample=resample, remodel=remodel))


def digital_controller(arm, controller="composite", sample_time=0.002, gains=None, *,
                       phi=1.0, delay=False, rate_filter=None, feedback="state",
                       estimator=None, sensors=None, name=None, resample=False,
                       remodel=False):
    """A controller of `CONTROLLERS` as a discrete-time `control.NonlinearIOSystem`:
    `create_digital_controller` (whose parameters and returns these are), with the
    controller's digital design for the sample time when no `gains` are given
    (`design_gains(arm, controller, sample_time=T)`: Gao's discrete reaching law for the
    sliding-mode law, fast gains designed on the zero-order-hold fast subsystem, joint
    rates through a `RATE_FILTER` low-pass). With the continuous design's gains
    (``design_gains(arm, controller)``) it is that design evaluated at the samples, eq.
    (34) and all, unfiltered.

    Examples
    --------
    >>> from tlfmctl import TLFM
    >>> ctrl = digital_controller(TLFM(), "rigid_only")
    >>> ctrl.dt, ctrl.ninputs, ctrl.output_labels[:2], ctrl.state_labels
    (0.002, 18, ['tau[0]', 'tau[1]'], ['dtheta_f[0]', 'dtheta_f[1]'])
    """
    if gains is None:   # checked before the design, which may take seconds
        ts, _ = check_digital_options(arm, sample_time, delay, feedback)
        gains = design_gains(arm, controller_spec(controller).name, sample_time=ts)
    return create_digital_controller(arm, gains, controller, sample_time, phi=phi,
                                     delay=delay, rate_filter=rate_filter,
                                     feedback=feedback, estimator=estimator,
                                     sensors=sensors, name=name, resample=resample,
                                     remodel=remodel)
