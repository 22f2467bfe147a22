"""A controller of `CONTROLLERS` at a sample time, from designed gains: the discrete-time
IO system of state or output feedback (`create_digital_controller`)."""

from __future__ import annotations

import math

import control as ct
import numpy as np

from ..controllers import paper_reference, signal_labels
from ..estimation import Estimator, design_estimator
from ..laws import RATE_FILTER, DigitalLawBatch, check_output_delay, has_kernel
from ..model import TLFM
from ..params import check_bool, check_instance, check_positive, check_real
from ..registry import Gains, controller_spec
from .wiring import FAST_BLOCK, SLOW_BLOCK, loop_blocks


def _digital_inputs(m):
    return (signal_labels("theta", 2) + signal_labels("dtheta", 2) + signal_labels("eta", m)
            + signal_labels("deta", m) + signal_labels("theta_d", 2)
            + signal_labels("dtheta_d", 2) + signal_labels("ddtheta_d", 2))


def _digital_outputs():
    return (signal_labels("tau", 2) + signal_labels("tau_s", 2) + signal_labels("tau_f", 2)
            + signal_labels("s", 2))


def check_digital_options(arm, sample_time, delay, feedback):
    """(sample time, delay) of a digital controller checked with its arm and feedback,
    before any design (which may take seconds)."""
    check_instance("arm", arm, TLFM)
    ts = check_positive("sample_time", sample_time, "s")
    delay = check_bool("delay", delay)
    if feedback not in ("state", "output"):
        raise ValueError(f"feedback must be 'state' or 'output', got {feedback!r}")
    return ts, delay


class DigitalController(ct.NonlinearIOSystem):
    """A digital controller of `CONTROLLERS` (`create_digital_controller`): a
    discrete-time `control.NonlinearIOSystem` that says what it runs on.

    Attributes
    ----------
    estimator : tlfmctl.estimation.Estimator or None
        The Kalman filter of an output-feedback controller (its states come first;
        start them at ``estimator.initial_state(y0)``); None for state feedback.

    Examples
    --------
    >>> import control as ct
    >>> from tlfmctl import TLFM, design_gains
    >>> from tlfmctl.closedloop import create_digital_controller
    >>> arm = TLFM()
    >>> ctrl = create_digital_controller(arm, design_gains(arm, "rigid_only",
    ...                                                    sample_time=0.002), "rigid_only")
    >>> isinstance(ctrl, ct.NonlinearIOSystem), ctrl.estimator
    (True, None)
    """

    def __init__(self, updfcn, outfcn, *, estimator=None, **kwargs):
        super().__init__(updfcn, outfcn, **kwargs)
        self.estimator = estimator


def _check_design_gains(arm, gains, spec, ts, resample, remodel):
    """A ValueError unless `gains` is a `Gains` for this controller at `ts` on `arm`
    (or `resample` / `remodel` say that it is run elsewhere on purpose)."""
    if not isinstance(gains, Gains):
        raise ValueError(f"gains must be a tlfmctl.registry.Gains (designed for this arm: "
                         f"design_gains(arm, {spec.name!r}, sample_time={ts:g})), got "
                         f"{type(gains).__name__}")
    gains.check_sample_time(ts, check_bool("resample", resample))
    gains.check_model(arm, check_bool("remodel", remodel))


def _checked_rate_filter(rate_filter, gains):
    """The rate filter's corner (Hz), or False for none: default `RATE_FILTER` for a
    digital design and none for continuous gains."""
    if rate_filter is None:
        return RATE_FILTER if gains.sample_time is not None else False
    if rate_filter is False:
        return False
    rate_filter = check_real("rate_filter", rate_filter)
    if rate_filter <= 0:
        raise ValueError(f"rate_filter must be a positive corner (Hz) or False, got "
                         f"{rate_filter!r}")
    return rate_filter


def create_digital_controller(arm, gains, controller="composite", sample_time=0.002, *,
                              phi=1.0, delay=False, rate_filter=None, feedback="state",
                              estimator=None, sensors=None, name=None, resample=False,
                              remodel=False):
    """A controller of `CONTROLLERS` with designed `gains` as a discrete-time
    `control.NonlinearIOSystem` (as `control.create_statefbk_iosystem` takes its gain;
    `digital_controller` designs them when none are given).

    At each sample it computes tau = tau_s + tau_f from the joint angles and rates, the
    modal coordinates and rates (in `arm`'s modes) and the reference at that instant;
    `simulate(sample_time=...)` holds it until the next sample (zero-order hold). With the
    default gains it is the controller's digital design for the sample time
    (`design_gains(sample_time=)`: Gao's discrete reaching law for the
    sliding-mode law, fast gains designed on the zero-order-hold fast subsystem, joint
    rates through a `RATE_FILTER` low-pass); with the continuous design's gains
    (``design_gains(arm, controller)``) it is that design evaluated at the samples, eq.
    (34) and all, unfiltered.

    With ``feedback="output"`` it reads what the rig measures instead, the encoder and
    gauge angles, and runs the same law on the estimates of a Kalman filter designed on
    `arm` (`tlfmctl.estimation.design_estimator`): at each sample the filter corrects
    its prediction with the readings, the law acts on the corrected estimate, the
    filter's estimate of the joints' input-disturbance torque (what the model leaves out:
    Coulomb friction) is subtracted (tau = tau_s + tau_f - dist_hat, no steady offset
    from a constant disturbance), the torque is clipped to `arm`'s torque limits (what
    the controller knows its drives can give) and the filter predicts the next sample
    from it. The system's ``estimator`` attribute is the filter; start its states at
    ``estimator.initial_state(y0)`` (`simulate` does).

    Parameters
    ----------
    arm : TLFM
        The controller's design model.
    controller : str
        A name of `CONTROLLERS`.
    sample_time : float
        T (s), the system's ``dt``.
    gains : Gains
        Designed for `arm` (say `design_gains(arm, controller, sample_time=T)`, the
        digital design, or the continuous one).
    phi : float
        Boundary layer of eq. (34)'s tanh (continuous gains only).
    delay : bool
        Apply each sample's torque one sample late (a computation delay): states hold
        the previous sample's outputs (state feedback only).
    rate_filter : float or False, optional
        Corner (Hz) of a first-order low-pass on the joint rates the laws see
        (r(k) = a r(k-1) + (1 - a) theta'(k), a = exp(-2 pi f_c T)); default
        `RATE_FILTER` for a digital design, none (False) for continuous gains.
    feedback : {"state", "output"}
        What it reads: the arm's state, or its encoders and gauges.
    estimator : tlfmctl.estimation.Estimator, optional
        With ``feedback="output"``: default ``design_estimator(arm, sample_time,
        sensors=sensors)``.
    sensors : tlfmctl.sensors.Sensors, optional
        The noise the default estimator is designed for (default the rig's).
    name : str, optional
        Default "digital_<controller>" (state feedback), "output_<controller>" (output).
    resample : bool
        Run a digital design at another sample time than its own (``gains.sample_time``)
        on purpose; without it that is a ValueError (`Gains.check_sample_time`).
    remodel : bool
        Run a digital design on another arm than the one it was designed on
        (``gains.design_model``) on purpose; without it that is a ValueError
        (`Gains.check_model`). A plant the controller does not know is ``plant=`` of
        `simulate`, not this.

    Returns
    -------
    control.NonlinearIOSystem
        ``dt == sample_time``. State feedback: inputs ``theta[i], dtheta[i], eta[j],
        deta[j], theta_d[i], dtheta_d[i], ddtheta_d[i]``; outputs ``tau[i], tau_s[i],
        tau_f[i], s[i]``; states the filtered rates ``dtheta_f[i]`` (with a filter), the
        integral of the joint errors ``e_int[i]`` (with ``gains.integral``: z, the sum of
        T e) and the previous sample's outputs ``last_<output>`` (with `delay`). Output
        feedback: inputs ``theta[i]`` (encoder angle), ``defl[i]`` (gauge angle) and the
        reference; outputs those four and the estimates ``theta_hat[i], eta_hat[j],
        dtheta_hat[i], deta_hat[j], bias_hat[i]`` (and ``dist_hat[i]``); states the
        estimator's prediction (the same names), ``dtheta_f[i]`` and ``e_int[i]``.

    Examples
    --------

    >>> from tlfmctl import TLFM, design_gains
    >>> arm = TLFM()
    >>> gains = design_gains(arm, "rigid_only", sample_time=0.002)
    >>> ctrl = create_digital_controller(arm, gains, "rigid_only")
    >>> ctrl.dt, ctrl.ninputs, ctrl.output_labels[:2], ctrl.state_labels
    (0.002, 18, ['tau[0]', 'tau[1]'], ['dtheta_f[0]', 'dtheta_f[1]'])
    >>> out = create_digital_controller(arm, gains, "rigid_only", feedback="output")
    >>> out.input_labels[:4], out.nstates
    (['theta[0]', 'theta[1]', 'defl[0]', 'defl[1]'], 18)
    """
    spec = controller_spec(controller)
    ts, delay = check_digital_options(arm, sample_time, delay, feedback)
    _check_design_gains(arm, gains, spec, ts, resample, remodel)
    if feedback == "output":
        check_output_delay(delay)
        estimator = _checked_estimator(arm, ts, estimator, sensors)
    elif estimator is not None or sensors is not None:
        raise ValueError("estimator= and sensors= are for feedback='output'")
    rate_filter = _checked_rate_filter(rate_filter, gains)
    law, memory, labels = _law(arm, gains, spec, ts, phi, rate_filter, remodel, resample)
    if feedback == "output":
        name = f"output_{spec.name}" if name is None else name
        return _output_feedback(arm, law, memory, labels, estimator, name)
    name = f"digital_{spec.name}" if name is None else name
    return _state_feedback(law, memory, labels, delay, arm.n_dof - 2, ts, name)


def _state_feedback(law, memory, labels, delay, m, ts, name):
    """The state-feedback controller's system: `law` with its memory (`labels` its
    states: the filtered rates, the integral), its outputs held one sample with
    `delay`."""
    nm = len(labels)
    outputs = _digital_outputs()

    def update(t, x, u, params):
        parts = [memory(x, u)] if nm else []
        if delay:
            parts.append(law(x, u))
        return np.concatenate(parts)

    def output(t, x, u, params):
        return x[nm:] if delay else law(x, u)

    states = labels + ([f"last_{o}" for o in outputs] if delay else [])
    if not states:
        return DigitalController(None, output, inputs=_digital_inputs(m), outputs=outputs,
                                 dt=ts, name=name)
    return DigitalController(update, output, inputs=_digital_inputs(m), outputs=outputs,
                             states=states, dt=ts, name=name)


def _law(arm, gains, spec, ts, phi, rate_filter, remodel, resample):
    """(law, memory, labels): ``law(x, u) -> [tau, tau_s, tau_f, s]`` at one sample and
    ``memory(x, u)`` the law's next memory, x the controller's states (its memory first:
    the rate filter's states, then the integral's, named by `labels`) and u its inputs; a
    batch of one of `DigitalLawBatch` (the law the engine and the C export run), or the
    controller's IO blocks for a law of one's own."""
    m = arm.n_dof - 2
    f0 = 4 + 2 * m
    filtered = rate_filter is not False
    labels = signal_labels("dtheta_f", 2) if filtered else []
    if has_kernel(spec):
        kernel = DigitalLawBatch(arm, gains, spec.name, ts, phi=phi, rate_filter=rate_filter,
                                 remodel=remodel, resample=resample)
        nm = kernel.n_memory
        labels = labels + (signal_labels("e_int", 2) if kernel.integral else [])

        def law(x, u):
            return kernel.law_one(x[:nm] if nm else None, u[0:2], u[2:4], u[4:f0],
                                  (u[f0:f0 + 2], u[f0 + 2:f0 + 4], u[f0 + 4:f0 + 6]))[1]

        def memory(x, u):
            return kernel.memory_one(x[:nm], u[0:2], u[2:4], (u[f0:f0 + 2],))

        return law, memory, labels
    if gains.integral is not None:
        raise ValueError(f"controller {spec.name!r} runs its own blocks, which have no "
                         "integral action: design its gains without integral=")
    rates = _rates(rate_filter, ts)
    blocks = loop_blocks(arm, gains, spec.name, False, False, paper_reference, phi)
    slow, fast = blocks[SLOW_BLOCK].outfcn, blocks[FAST_BLOCK].outfcn
    slow_index = np.r_[0:4, f0:f0 + 6]
    empty = np.zeros(0)

    def law(x, u):
        u = u.copy()
        u[2:4] = rates(x, u)
        out = slow(0.0, empty, u[slow_index], None)
        tau_f = fast(0.0, empty, np.concatenate([u[:f0], out[:2]]), None)
        return np.concatenate([out[:2] + tau_f, out[:2], tau_f, out[2:]])

    return law, rates, labels


def _rates(rate_filter, ts):
    """``rates(x, u)``: the joint rates the law sees, x the rate filter's states and u
    the controller's inputs (the filter's next states)."""
    filtered = rate_filter is not False
    a = math.exp(-2 * math.pi * rate_filter * ts) if filtered else 0.0

    def rates(x, u):
        return a * x[:2] + (1 - a) * u[2:4] if filtered else u[2:4]

    return rates


def _checked_estimator(arm, ts, estimator, sensors):
    """`estimator` if it fits the controller (designed on `arm` at `ts`), or the default
    one designed for `sensors`."""
    if estimator is None:
        return design_estimator(arm, ts, sensors=sensors)
    if not isinstance(estimator, Estimator):
        raise ValueError(f"estimator must be an Estimator, got {type(estimator).__name__}")
    estimator.check_fits(arm, ts)
    return estimator


def _output_feedback(arm, law, memory, labels, estimator, name):
    """The state-feedback `law` on a Kalman filter's estimates (`digital_controller`),
    its memory (`labels`) after the filter's states."""
    n = arm.n_dof
    nx = estimator.nstates
    nm = len(labels)
    limit = np.asarray(arm.params.torque_limit)
    est_labels = estimator.state_labels
    cache = {}

    def step(x, u):
        key = (x.tobytes(), u.tobytes())
        if cache.get("key") != key:
            post = estimator.correct(x[:nx], u[:4])
            full = np.concatenate([post[0:2], post[n:n + 2], post[2:n], post[n + 2:2 * n],
                                   u[4:10]])
            out = law(x[nx:], full)
            if estimator.disturbance:   # cancel the torque the model leaves out
                out[:2] -= post[-2:]
            out[:2] = np.clip(out[:2], -limit, limit)
            cache.update(key=key, post=post, full=full, out=out)
        return cache["post"], cache["full"], cache["out"]

    def output(t, x, u, params):
        post, _, out = step(x, u)
        return np.concatenate([out, post])

    def update(t, x, u, params):
        post, full, out = step(x, u)
        parts = [estimator.predict(post, out[:2], u[1])]
        if nm:
            parts.append(memory(x[nx:], full))
        return np.concatenate(parts)

    inputs = (signal_labels("theta", 2) + signal_labels("defl", 2) + signal_labels("theta_d", 2)
              + signal_labels("dtheta_d", 2) + signal_labels("ddtheta_d", 2))
    return DigitalController(update, output, inputs=inputs,
                             outputs=_digital_outputs() + est_labels,
                             states=est_labels + labels,
                             dt=estimator.sample_time, name=name, estimator=estimator)
