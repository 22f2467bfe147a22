"""The loop linearised, from designed gains: continuous (`linearize_loop`,
`loop_at_plant_input`) and sampled (`sampled_loop_parts` and its two views)."""

from __future__ import annotations

import warnings

import control as ct
import numpy as np

from ..controllers import ConstantReference, modal_map, plant_system, signal_labels
from ..laws import DigitalLawBatch, has_kernel
from ..params import check_array
from ..registry import Gains, controller_spec
from ..sensors import gauge_matrix
from .digital import create_digital_controller
from .wiring import (FAST_BLOCK, ROLL_OFF_BLOCK, SLOW_BLOCK, closed_loop,
                     controller_connections, loop_blocks, plant_arm, same_model, state_labels)


def rest_models(arm, plant=None):
    """The design model and the plant of a rest linearisation: `plant_arm`'s, each
    without its Coulomb friction (`tlfmctl.TLFM.without_coulomb`: its smoothed slope
    would lock the joints), the plant the design model itself when it was."""
    plant = plant_arm(arm, plant)
    design = arm.without_coulomb()
    return design, design if plant is arm else plant.without_coulomb()


def linearize_loop(arm, gains, theta=(np.pi / 4, np.pi / 6), *, controller="composite",
                   disturbance=False, plant=None, **options):
    """Linearise the full interconnected closed loop at rest at a configuration.

    Uses python-control's `linearize` on `closed_loop` with a reference held at `theta`
    (`ConstantReference`), at the state with those joint angles, no deflection and no
    motion: an equilibrium of the loop, whatever the configuration. The disturbance is
    left out by default: the paper's d depends on the state (d_i ~ 0.1 pi sin(pi theta_i)
    theta_i' at rest), so including it changes the linearised loop. Coulomb friction is
    left out of the design model and the plant (`rest_models`): linearised at rest it
    would lock the joints.

    Parameters
    ----------
    arm : TLFM
        The controller's design model.
    gains : Gains
    theta : array_like, shape (2,)
        Joint angles (rad); default the paper's final configuration.
    controller : str
    disturbance : bool
    plant : TLFM, optional
        The arm linearised under the controller (see `closed_loop`); default `arm`.
    **options
        Passed to `closed_loop` (not ``trajectory``).

    Returns
    -------
    control.StateSpace
        States the plant's q, q'; outputs those of `closed_loop`.

    Examples
    --------
    >>> from tlfmctl import TLFM, design_gains
    >>> arm = TLFM()
    >>> lin = linearize_loop(arm, design_gains(arm))
    >>> bool(np.all(lin.poles().real < 0))
    True
    """
    theta = check_array("theta", theta, (2,))
    arm, plant = rest_models(arm, plant)
    system = closed_loop(arm, gains, controller=controller, disturbance=disturbance,
                         trajectory=ConstantReference(theta), plant=plant, **options)
    x0 = np.zeros(system.nstates)
    x0[:2] = theta
    return system.linearize(x0, [], t=0.0)


def linearize(arm, gains, theta=(np.pi / 4, np.pi / 6), **options):
    """Deprecated alias of `linearize_loop` (0.1 name, which shadowed
    `control.linearize` with another signature; removed in 0.3).

    Examples
    --------
    >>> import warnings
    >>> from tlfmctl import TLFM, design_gains
    >>> arm = TLFM()
    >>> with warnings.catch_warnings(record=True):
    ...     lin = linearize(arm, design_gains(arm, "rigid_only"), controller="rigid_only")
    >>> lin.nstates
    12
    """
    warnings.warn("tlfmctl.closedloop.linearize is deprecated: use linearize_loop",
                  DeprecationWarning, stacklevel=2)
    return linearize_loop(arm, gains, theta, **options)


def loop_at_plant_input(arm, gains, theta=(np.pi / 4, np.pi / 6), *, controller="composite",
                        phi=1.0, plant=None, sensor_points=None, roll_off=None):
    """The composite loop broken at the plant input and linearised at rest at theta.

    The connection tau <- tau_s + tau_f is cut: the plant takes an external torque
    ``tau_in[i]`` and the controllers' sum is an output. Linearised with python-control's
    `linearize` at joint angles theta, no deflection, the reference held there
    (`ConstantReference`), the transfer from tau_in to the controllers' torque is -L(s):
    L in the negative-feedback convention of `tlfmctl.analysis.loop_margins`. Without
    the disturbance, as in `linearize_loop`. With `plant`, the controller designed on
    `arm` is broken at the input of that plant (see `closed_loop`, also for
    `sensor_points` and `roll_off`). Coulomb friction left out, as in `linearize_loop`.

    Returns
    -------
    control.StateSpace
        L(s), inputs ``tau_in[i]``, outputs ``tau_c[i]``.

    Examples
    --------
    >>> from tlfmctl import TLFM, design_gains
    >>> arm = TLFM()
    >>> L = loop_at_plant_input(arm, design_gains(arm))
    >>> L.input_labels, L.nstates
    (['tau_in[0]', 'tau_in[1]'], 12)
    """
    theta = check_array("theta", theta, (2,))
    arm, plant = rest_models(arm, plant)
    blocks = loop_blocks(arm, gains, controller, False, False, ConstantReference(theta), phi,
                     plant, sensor_points, roll_off)
    fast = ROLL_OFF_BLOCK if ROLL_OFF_BLOCK in blocks else FAST_BLOCK
    connections = controller_connections(blocks)
    system = ct.interconnect(list(blocks.values()), connections=connections,
                             inplist=["arm.tau"], inputs=signal_labels("tau_in", 2),
                             outlist=[[f"{SLOW_BLOCK}.tau_s[{i}]", f"{fast}.tau_f[{i}]"]
                                      for i in range(2)],
                             outputs=signal_labels("tau_c", 2),
                             ignore_inputs=["arm.d[0]", "arm.d[1]"],
                             ignore_outputs=["arm.tip[0]", "arm.tip[1]", f"{SLOW_BLOCK}.s[0]",
                                             f"{SLOW_BLOCK}.s[1]"],
                             states=state_labels(blocks), name="open_loop")
    x0 = np.zeros(system.nstates)
    x0[:2] = theta
    lin = system.linearize(x0, np.zeros(2), t=0.0)
    return ct.ss(lin.A, lin.B, -lin.C, -lin.D, inputs=signal_labels("tau_in", 2),
                 outputs=signal_labels("tau_c", 2), states=state_labels(blocks), name="L")


def sampled_closed_loop(arm, gains, theta=(np.pi / 4, np.pi / 6), **options):
    """The sampled loop of designed `gains` linearised at rest at theta (the options of
    `sampled_loop_parts`): `linearize_sampled_loop` with its gains given."""
    sampled, ctrl, jac, labels = sampled_loop_parts(arm, gains, theta, **options)
    n2 = sampled.nstates
    a = np.zeros((len(labels), len(labels)))
    a[:n2, :n2] = sampled.A + sampled.B @ jac[:2, :n2]
    a[:n2, n2:] = sampled.B @ jac[:2, n2:]
    a[n2:] = jac[2:]
    return ct.ss(a, np.zeros((a.shape[0], 0)), np.eye(a.shape[0]), np.zeros((a.shape[0], 0)),
                 dt=ctrl.dt, states=labels, outputs=labels, name="sampled_loop")


def sampled_loop_parts(arm, gains, theta, *, controller, sample_time, delay=False,
                       rate_filter=None, plant=None, sensor_points=None, phi=1.0,
                       feedback="state", estimator=None, resample=False, remodel=False):
    """The pieces of the sampled loop linearised at rest at theta: the plant's ZOH
    discretisation (A_d, B_d on its states q, q'), the digital controller, and the
    Jacobians of its torque and update with respect to [plant state, controller state]
    (central differences at the rest point, the reference held there). Coulomb friction
    left out (`rest_models`)."""
    theta = check_array("theta", theta, (2,))
    arm, plant = rest_models(arm, plant)
    ctrl, jac = sampled_controller_jacobian(
        arm, gains, theta, controller=controller, sample_time=sample_time, delay=delay,
        rate_filter=rate_filter, plant=plant, sensor_points=sensor_points, phi=phi,
        feedback=feedback, estimator=estimator, resample=resample, remodel=remodel)
    labels = list(plant_system(plant).state_labels) + [f"{ctrl.name}_{s}"
                                                       for s in ctrl.state_labels]
    return sampled_plant(plant, theta, ctrl.dt), ctrl, jac, labels


def rest_plant(plant, theta):
    """The plant linearised at rest at theta, its Coulomb friction left out: a
    continuous StateSpace from its torques to its states q, q'."""
    plant = plant.without_coulomb()
    x0 = np.zeros(2 * plant.n_dof)
    x0[:2] = theta
    lin = plant_system(plant).linearize(x0, np.zeros(4))
    return ct.ss(lin.A, lin.B[:, :2], np.eye(2 * plant.n_dof), 0)


def sampled_plant(plant, theta, sample_time):
    """The plant linearised at rest at theta (`rest_plant`) and discretised with a
    zero-order hold of `sample_time` on its torques: (A_d, B_d) on its states q, q'
    (`sampled_loop_parts`' first part, which does not depend on the controller)."""
    return ct.sample_system(rest_plant(plant, theta), sample_time, "zoh")


def sampled_controller_jacobian(arm, gains, theta, *, controller, sample_time, delay=False,
                                rate_filter=None, plant=None, sensor_points=None, phi=1.0,
                                feedback="state", estimator=None, resample=False,
                                remodel=False):
    """The digital controller of `sampled_loop_parts` and the Jacobian of its torque and
    update with respect to [plant state, controller state] at rest at theta: (ctrl, jac),
    without the plant's discretisation (`sampled_plant`), for a caller that varies the
    gains on one plant."""
    theta = check_array("theta", theta, (2,))
    arm, plant = rest_models(arm, plant)
    if not isinstance(gains, Gains):
        raise ValueError(f"gains must be a tlfmctl.registry.Gains, got {type(gains).__name__}")
    output = feedback == "output"
    ctrl = create_digital_controller(arm, gains, controller, sample_time, phi=phi,
                                     delay=delay, rate_filter=rate_filter, feedback=feedback,
                                     resample=resample, remodel=remodel,
                                     **({"estimator": estimator} if output else {}))
    n = plant.n_dof
    nc = ctrl.nstates
    x0 = np.zeros(2 * n)
    x0[:2] = theta
    gauge = gauge_matrix(plant)
    sensed = sensor_points is not None or not same_model(arm, plant)
    tmap = modal_map(arm, plant, sensor_points) if sensed else np.eye(n - 2)
    ref = np.concatenate([theta, np.zeros(4)])

    def step(z):
        x, xc = z[:2 * n], z[2 * n:]
        if output:
            u = np.concatenate([x[:2], gauge @ x[:n], ref])
        else:
            u = np.concatenate([x[:2], x[n:n + 2], tmap @ x[2:n], tmap @ x[n + 2:], ref])
        tau = ctrl.outfcn(0.0, xc, u, None)[:2]
        nxt = ctrl.updfcn(0.0, xc, u, None) if nc else np.zeros(0)
        return np.concatenate([tau, nxt])

    xc0 = np.zeros(nc)
    if output:   # the estimator at rest with the arm: its prediction the arm's state
        xc0[:2] = theta
    z0 = np.concatenate([x0, xc0])
    steps = [1e-6 if (i in (0, 1, n, n + 1) or i >= 2 * n) else 1e-9
             for i in range(2 * n + nc)]
    if output or sensed or not has_kernel(controller_spec(controller)):
        return ctrl, central_jacobian(step, z0, steps)
    # the law's kernel over every perturbed point at once: a batch's member is the
    # controller's single step (the same operations, `DigitalLawBatch.law_one`)
    batch = DigitalLawBatch(arm, gains, controller, sample_time, phi=phi, delay=delay,
                            rate_filter=rate_filter, size=2 * len(z0), resample=resample,
                            remodel=remodel)

    def steps_at(z):
        x, xc = z[:, :2 * n], z[:, 2 * n:]
        tau, nxt = batch.step(xc, x[:, :2], x[:, n:n + 2],
                              np.concatenate([x[:, 2:n], x[:, n + 2:]], axis=1),
                              (theta, np.zeros(2), np.zeros(2)))
        return np.concatenate([tau[:, :2], nxt if nc else np.zeros((len(z), 0))], axis=1)

    return ctrl, central_jacobian(step, z0, steps, batched=steps_at)


def central_jacobian(step, z0, steps, batched=None):
    """The Jacobian of ``step`` (a vector function) at `z0` by central differences, the
    step along coordinate i ``steps[i]``: the digital controllers' linearisation at rest
    (`sampled_controller_jacobian`, `tlfmctl.rig.quanser_delay_margin`). `batched`, if
    given, is ``step`` over a stack of points (2 len(z0), len(z0)) -> (2 len(z0), ...),
    row 2 i at z0 + h_i e_i and row 2 i + 1 at z0 - h_i e_i, called once."""
    if batched is not None:
        points = np.repeat(z0[None], 2 * len(z0), axis=0)
        for i, h in enumerate(steps):
            points[2 * i, i] = z0[i] + h
            points[2 * i + 1, i] = z0[i] - h
        values = batched(points)
        return np.stack([(values[2 * i] - values[2 * i + 1]) / (2 * h)
                         for i, h in enumerate(steps)], axis=1)
    columns = []
    for i, h in enumerate(steps):
        e = np.zeros_like(z0)
        e[i] = h
        columns.append((step(z0 + e) - step(z0 - e)) / (2 * h))
    return np.stack(columns, axis=1)


def law_state_space(jac, n2, dt, **labels):
    """A digital controller linearised at rest as a discrete StateSpace from the plant's
    state (its first `n2` columns) to its torque: `jac` the Jacobian of [torque (2 rows),
    controller update] with respect to [plant state, controller state]
    (`sampled_controller_jacobian`'s); `labels` are StateSpace's (``inputs``, ...)."""
    return ct.ss(jac[2:, n2:], jac[2:, :n2], jac[:2, n2:], jac[:2, :n2], dt, **labels)


def sampled_delay_parts(arm, gains, theta=(np.pi / 4, np.pi / 6), **options):
    """The two parts of `tlfmctl.analysis.sampled_delay_margin` for designed `gains` (the
    options of `sampled_loop_parts`): the plant linearised at rest at theta, continuous
    (`rest_plant`, torques to q, q'), and the digital controller linearised there as a
    discrete StateSpace from q, q' to the torque it commands."""
    theta = check_array("theta", theta, (2,))
    arm, plant = rest_models(arm, options.pop("plant", None))
    ctrl, jac = sampled_controller_jacobian(arm, gains, theta, plant=plant, **options)
    controller = law_state_space(jac, 2 * plant.n_dof, ctrl.dt,
                                 inputs=list(plant_system(plant).state_labels),
                                 outputs=signal_labels("tau", 2),
                                 name=f"{ctrl.name}_linearised")
    return rest_plant(plant, theta), controller


def sampled_open_loop(arm, gains, theta=(np.pi / 4, np.pi / 6), **options):
    """The sampled loop of designed `gains` broken at the plant input and linearised at
    rest at theta: `sampled_loop_at_plant_input` with its gains given."""
    sampled, ctrl, jac, labels = sampled_loop_parts(arm, gains, theta, **options)
    n2, nz = sampled.nstates, len(labels)
    a = np.zeros((nz, nz))
    a[:n2, :n2] = sampled.A
    a[n2:] = jac[2:]
    b = np.zeros((nz, 2))
    b[:n2] = sampled.B
    return ct.ss(a, b, -jac[:2], np.zeros((2, 2)), dt=ctrl.dt, states=labels,
                 inputs=signal_labels("tau_in", 2), outputs=signal_labels("tau_c", 2),
                 name="L")
