"""The continuous engine: one run of the closed loop through
`control.input_output_response` with an implicit method, the loop fused into one
right-hand side with its Jacobian (`FusedClosedLoop`), watched for divergence, BLAS held
to one thread."""

from __future__ import annotations

import control as ct
import numpy as np

from ..interconnect import NonFiniteSignal
from ..params import check_array
from ..workers import blas_held
from .divergence import DivergenceWatch, SimulationDiverged, out_of_range
from .response import LoopResponse
from .wiring import FusedClosedLoop, closed_loop, initial_angles

IMPLICIT_METHODS = ("Radau", "BDF", "LSODA")
"""The implicit methods of `scipy.integrate.solve_ivp` (handed the fused loop's Jacobian)."""

METHODS = IMPLICIT_METHODS + ("RK45", "RK23", "DOP853", "RODAS4")
"""The methods `simulate` takes: solve_ivp's (the explicit ones are unstable on the stiff
loop at any useful step, and there for comparison), and "RODAS4", the batched continuous
engine's (`tlfmctl.closedloop.batch`)."""


def continuous_response(design, plant, gains, name, *, T, output_dt, theta0, disturbance,
                        saturate, trajectory, phi, method, rtol, atol, ordered,
                        sensor_points, roll_off):
    """The continuous run of `simulate` with its arguments checked and its gains given: the
    loop of controller `name` with `gains` on `design`, run on `plant`."""
    options = dict(controller=name, disturbance=disturbance, saturate=saturate,
                   trajectory=trajectory, phi=phi, plant=plant, sensor_points=sensor_points,
                   roll_off=roll_off)
    loop = system = closed_loop(design, gains, ordered=ordered, name=name, **options)
    fused = FusedClosedLoop(design, gains, **options)
    if ordered:
        # the same blocks in one pass (the interconnection's right-hand side to
        # round-off, its signals too: tests hold them), in fewer calls
        system = fused.system(loop)
    extra = system.nstates - 2 * plant.n_dof   # the roll-off's torques (N m), from 0
    x0 = np.zeros(system.nstates)
    x0[:2] = initial_angles(theta0)
    if atol is None:
        atol = np.concatenate([np.full(2 * plant.n_dof, 1e-9), np.full(extra, 1e-6)])
        atol[[0, 1, plant.n_dof, plant.n_dof + 1]] = 1e-7
    else:
        atol = check_array("atol", atol)
        if atol.shape not in ((), (system.nstates,)) or np.any(atol <= 0):
            raise ValueError(f"atol must be positive, a number or {system.nstates} of them, "
                             f"got {atol!r}")
    watch = DivergenceWatch(plant)
    steps = int(round(T / output_dt))
    timepts = np.linspace(0.0, steps * output_dt, steps + 1)
    kwargs = dict(method=method, rtol=rtol, atol=atol, events=watch)
    if method in IMPLICIT_METHODS:
        kwargs["jac"] = fused.jacobian
    try:
        # The loop has no external input: a two-point input grid spares python-control's
        # input interpolation a search over the 10,001 output times on every call.
        # BLAS is held to one thread: the run's matrices are far too small to gain from
        # threads, and a thread count changes round-off, which the adaptive step control
        # turns into differences of ~1e-5 between otherwise identical runs (say, on a
        # process pool and on a Dask worker, which sets its own thread count).
        with blas_held(), np.errstate(all="ignore"):
            response = ct.input_output_response(system, [0.0, timepts[-1]], 0, x0,
                                                evaluation_times=timepts,
                                                solve_ivp_kwargs=kwargs)
            if ordered:
                response = fused.response(loop, response)
    except NonFiniteSignal as error:
        raise SimulationDiverged(f"simulation of {name!r} diverged: {error}",
                                 error.time, error.block) from error
    except RuntimeError as error:
        raise SimulationDiverged(
            f"the integrator failed near t = {watch.last_time:.4f} s: {error}",
            watch.last_time, "integrator") from error
    if response.time[-1] < timepts[-1] - 0.5 * output_dt:
        t = watch.time if watch.time is not None else watch.last_time
        raise out_of_range(f"simulation of {name!r}", t, watch.signal)
    return LoopResponse.of(response, n_modes=plant.n_modes, design_modes=design.n_modes,
                           design_model=design.fingerprint)
