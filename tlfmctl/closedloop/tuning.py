"""Design that needs the loop: the whole design `design_gains` (the registry's LMIs, then
for a digital design the reaching rate scanned on the sampled loop and the fast gain
refined on it, `sampled_fast_gain`; for a continuous one the fast gain refined on the
continuous loop, `continuous_fast_gain`; both in `refinement`), memoised per arm."""

from __future__ import annotations

import dataclasses
import threading

import numpy as np

from .. import registry
from ..lmi import LMISolverError
from ..model import TLFM
from ..params import check_bool
from ..registry import controller_spec
from ..workers import one_blas_thread
from .linear import linearize_loop, sampled_closed_loop
from .refinement import (continuous_fast_gain, disk_multipliers, holds_perturbed,
                         mirrored_grid, sampled_fast_gain)


REACHING_SCAN = 18
"""The digital reaching rate q is chosen on the grid q_j = `registry.REACHING_RATE`
2^(-j/3), j = 0 .. REACHING_SCAN - 1 (50 down to 0.8 1/s): the largest q_j whose sampled
loop is stable at twice the rate as well (q_(j-3) = 2 q_j), a 6 dB margin on q."""


def _digital_reaching(arm, gains, controller, delays=(False,), perturbed=(), start=None):
    """The reaching rate of `REACHING_SCAN`, from `linearize_sampled_loop` at every
    elbow angle of the design grid and its mirror; (q, eps, eps / q) into `gains`, the
    scan (q, largest abs(z)) into ``gains.results["reaching"]``. With `perturbed` (a
    disk margin's multipliers) q must also leave `sampled_fast_gain` a start: the loops
    it designs on stable (`holds_perturbed`) with the gains' k or with `start`."""
    grid = mirrored_grid(arm)
    top, eps, _ = gains.reaching
    scan = []
    for j in range(REACHING_SCAN):
        q = top * 2.0 ** (-j / 3)
        trial = dataclasses.replace(gains, reaching=(q, eps, eps / q))
        radius = max(float(np.abs(sampled_closed_loop(
            arm, trial, (np.pi / 4, t), controller=controller, delay=late,
            sample_time=gains.sample_time).poles()).max()) for t in grid for late in delays)
        scan.append((q, radius))
        if j >= 3 and radius < 1 and scan[j - 3][1] < 1 and (not perturbed or any(
                holds_perturbed(arm, candidate, controller, delays, perturbed)
                for candidate in (trial, dataclasses.replace(trial, k=start))
                if candidate.k is not None)):
            gains.reaching = trial.reaching
            gains.results["reaching"] = scan
            return gains
    raise LMISolverError(
        f"no digital reaching rate from {top:g} down to {scan[-1][0]:.3g} 1/s keeps the "
        f"sampled {controller!r} loop stable at twice the rate"
        + (", with the disk margin's perturbed loops stable at the rate" if perturbed
           else "") + f", at T = {gains.sample_time:g} s (largest |z| per rate: "
        + ", ".join(f"{q:.3g}: {r:.4g}" for q, r in scan) + "); try a shorter sample time")


DESIGN_MEMO_SIZE = 32
"""How many designs `design_gains` remembers (most recently used kept)."""


_DESIGN_MEMO = {}


_DESIGN_MEMO_LOCK = threading.Lock()


def _memo_key(arm, controller, options):
    """The memo key of a design, or None when an argument cannot be hashed (it is then
    designed afresh). The controller's spec is part of it: a controller registered again
    under the same name is a new design."""
    if not isinstance(arm, TLFM):
        return None
    arm = arm.without_coulomb()            # the model the design is made on
    try:
        key = (arm.params, arm.n_modes, controller_spec(controller),
               tuple(sorted(options.items())))
        hash(key)
    except (TypeError, ValueError):
        return None
    return key


def _gains_copy(gains):
    """A copy the caller may change without changing the remembered design."""
    def copy(a):
        return None if a is None else np.array(a, dtype=float)
    return dataclasses.replace(gains, lam=copy(gains.lam), k=copy(gains.k), kp=copy(gains.kp),
                               kd=copy(gains.kd), integral=copy(gains.integral),
                               results=dict(gains.results))


def design_gains(arm, controller="composite", **options):
    """A controller's gains by name: `tlfmctl.registry.lmi_gains`, and for a fast gain
    designed on fewer modes than the arm has (`registry.FAST_DESIGN_MODES`) a proof that
    the whole loop holds: the closed loop linearised at rest (`linearize_loop`) at every
    elbow angle of `registry.fast_design_grid` (and its mirror image, theta2 -> -theta2)
    must have every pole in the open left half-plane, or `tlfmctl.lmi.LMISolverError`
    says where it does not. An arm's Coulomb friction is left out of the design
    (`tlfmctl.TLFM.without_coulomb`: linearised at rest it locks the joints); the gains
    run on the arm with it (docs/model.md, "Coulomb friction is not designed on").

    With ``sample_time`` T (a digital design), the sliding-mode law's reaching rate is
    then chosen from the sampled loop: the largest q of `REACHING_SCAN` for which
    `linearize_sampled_loop` is stable at every grid angle and its mirror at q and at
    2 q, with the digital controller's `RATE_FILTER` on the joint rates (docs/model.md,
    "Digital control"). For a controller whose spec asks for it
    (``ControllerSpec.sampled_design``: the composite), q is chosen for the slow law
    alone (tau_f = 0, as digital rigid-only) and the fast gain is then refined on the
    whole sampled loop from the LMI gain (`sampled_fast_gain`; the LMI gain stays in
    ``gains.results["k"]``, the refinement in ``gains.results["k_sampled"]``).

    Without ``sample_time`` the composite's fast gain is refined in the same way on the
    whole continuous loop (`continuous_fast_gain`, from the LMI gain; the LMI gain stays
    in ``gains.results["k"]``, the refinement in ``gains.results["k_loop"]``): the LMI's
    minimum-gain bound is an infimum it does not attain, so the LMI gain moves with the
    solver's path (23 % for a change of the payload by 1e-12), the refined one does not
    (1.1e-7; issue 19). About 7 s on the datasheet arm (the LMI alone: 0.3 s).

    ``delay=True`` designs for up to one sample of computation delay: the reaching rate
    and the composite's refined fast gain are chosen on the sampled loop both without
    and with one sample of delay (``simulate(..., delay=True)``), so both are stable at
    every grid angle (``gains.results["delay"]`` is True). At T = 2 ms it takes
    q = 1.56 1/s (6.25 without it): a slower slow law, the price of the delay. It is an
    option, not yet the default (issue 22): its balanced disk margins at the joints'
    torques are 0.42 / 0.32 without delay and 0.25 / 0.13 with it, short of 0.5.

    ``disk_margin=alpha`` (with ``sample_time``, for the composite) refines the fast gain
    on the loops with each joint's torque perturbed as a balanced disk margin alpha
    stands for as well (`sampled_fast_gain`'s ``disk_margin``), and takes the largest
    reaching rate of the scan that leaves it a start (``gains.results["disk_margin"]``).
    Measured with alpha = 0.5 (2026-12-20; docs/model.md, "Designed for a disk margin"):
    at 2 ms on the datasheet arm the disk margins at the joints' torques at (pi/4, pi/6)
    are 0.54 / 0.70 against the default's 0.29 / 0.32 (at least 0.53 over theta2 against
    0.20), the paper's run (saturated) is 0.0003 / 0.0046 rad off after 2 s (0.0005 /
    0.0067) with about the same tip RMS, and one sample late it still tracks (0.0007 /
    0.013 rad, where the default's rings), one whole sample of delay margin against none.
    At 1 ms (q 15.7 against 25): 0.52 / 0.55 against 0.18 / 0.17. On the identified arm
    (designed without its Coulomb friction, run with it) the margins are 0.49 / 0.60
    against 0.27 / 0.19, but joint 2 tracks worse (0.047 rad after 2 s against 0.021).
    A design took 85-110 s (the default 12-20 s) before the complex solves of `_linalg`
    made it about 0.7 of that. With alpha = 0.6 (2026-12-21, docs/model.md): at least
    0.5 at each joint in state and output feedback over theta2 = pi/6, 0, +-pi/2, on the
    identified arm at 1, 2 and 5 ms and the datasheet's at 2 ms, stable one sample late;
    27-48 s a design against 8-9 s, and on 48 Monte Carlo plants around the identified
    arm stable in 91.7 % with full state (the default: all). An option, not yet the
    default (issue 22).

    ``integral=True`` (with ``sample_time``, for a controller with the digital reaching
    law) adds integral action to the slow law: s = e' + lambda e + lambda_I z, z the sum
    of T e over the past samples (a state of the digital law, ``e_int[i]``), lambda_I =
    lambda^2 / 4 (on s = 0 the error obeys e'' + lambda e' + lambda_I e = 0, critically
    damped), and the reaching rate and the refined fast gain are chosen with it in the
    loop (``gains.integral``). It is the full-state law's answer to a joint held off its
    reference by a torque the model leaves out: on the identified arm with its Coulomb
    friction, full state, the paper's run saturated, joint 2 ends 6e-4 rad off at 6 s
    where the default design stays 0.125 rad off (tests/test_digital.py). On the rig's
    sensors the Kalman filter's disturbance estimate already does that job, and the two
    together track a little worse (joint 2 0.012 rad after 2 s against 0.004). With
    ``disk_margin=0.6`` it meets issue 22's margin, delay and tracking items on the
    identified arm at 1, 2 and 5 ms and on the datasheet arm at 2 ms (at 1 and 5 ms
    that loop is unstable one sample late; docs/model.md, "Integral action against
    Coulomb friction"). An option, not the default (issue 22).

    A design is remembered: the last `DESIGN_MEMO_SIZE` by the arm's parameters and
    mode count, the controller's spec and the options; a repeated design returns a copy
    of the first one (a digital design takes about 12 s). ``design_gains.cache_clear()``
    forgets them.

    Parameters
    ----------
    arm : TLFM
    controller : str
    **options
        ``alpha``, ``rho``, ``solver``, ``sample_time`` of
        `tlfmctl.registry.lmi_gains`, ``delay`` (bool, with ``sample_time``),
        ``disk_margin`` (float in (0, 2), with ``sample_time``) and ``integral`` (bool,
        with ``sample_time``).

    Returns
    -------
    Gains

    Examples
    --------

    >>> g = design_gains(TLFM(n_modes=3))
    >>> g.design_modes, g.k.shape
    ((2, 2), (2, 12))
    """
    key = _memo_key(arm, controller, options)
    if key is not None:
        with _DESIGN_MEMO_LOCK:
            gains = _DESIGN_MEMO.pop(key, None)
            if gains is not None:
                _DESIGN_MEMO[key] = gains          # now the most recently used
                return _gains_copy(gains)
    gains = _design_gains(arm, controller, **options)
    if key is not None:
        with _DESIGN_MEMO_LOCK:
            _DESIGN_MEMO[key] = _gains_copy(gains)
            while len(_DESIGN_MEMO) > DESIGN_MEMO_SIZE:
                _DESIGN_MEMO.pop(next(iter(_DESIGN_MEMO)))
    return gains


design_gains.cache_clear = _DESIGN_MEMO.clear


@one_blas_thread
def _design_gains(arm, controller="composite", **options):
    """The design behind `design_gains`, made afresh, on the arm without its Coulomb
    friction (`tlfmctl.TLFM.without_coulomb`)."""
    if isinstance(arm, TLFM):
        arm = arm.without_coulomb()
    delay = check_bool("delay", options.pop("delay", False))
    if delay and options.get("sample_time") is None:
        raise ValueError("delay=True designs for one sample of computation delay and "
                         "needs sample_time=: a continuous design has no samples")
    delays = (False, True) if delay else (False,)
    integral = check_bool("integral", options.pop("integral", False))
    if integral and options.get("sample_time") is None:
        raise ValueError("integral=True adds integral action to the digital reaching law "
                         "and needs sample_time=")
    disk = options.pop("disk_margin", None)
    if disk is not None:
        disk_multipliers(disk)                     # checked before any design
        if options.get("sample_time") is None:
            raise ValueError(f"disk_margin={disk!r} shapes a digital fast gain and needs "
                             "sample_time=")
        if not controller_spec(controller).sampled_design:
            raise ValueError(f"disk_margin={disk!r} shapes the fast gain refined on the "
                             f"sampled loop, which {controller!r} does not have (the "
                             "composite has)")
    if integral and not controller_spec(controller).reaching_law:
        raise ValueError(f"integral=True is integral action in the digital reaching law, "
                         f"which {controller!r} does not have")
    gains = registry.lmi_gains(arm, controller, **options)
    if integral:
        # on s = 0, e'' + lam e' + lam_I e = 0: critically damped with lam_I = lam^2 / 4
        gains.integral = gains.lam @ gains.lam / 4
    if gains.reaching is not None and controller_spec(gains.controller).sampled_design:
        start = gains.k
        gains.k = np.zeros_like(start)
        gains = _digital_reaching(arm, gains, gains.controller, delays,
                                  () if disk is None else disk_multipliers(disk), start)
        gains.k = start
        design = sampled_fast_gain(arm, gains, delays=delays, disk_margin=disk)
        gains.k, gains.results["k_sampled"] = design.gain, design
        if disk is not None:
            gains.results["disk_margin"] = float(disk)
    elif gains.reaching is not None:
        gains = _digital_reaching(arm, gains, gains.controller, delays)
    elif gains.k is not None and controller_spec(gains.controller).sampled_design:
        design = continuous_fast_gain(arm, gains)
        gains.k, gains.results["k_loop"] = design.gain, design
    if delay:
        gains.results["delay"] = True
    if gains.design_modes is None or gains.sample_time is not None:
        return gains
    for theta2 in mirrored_grid(arm):
        poles = linearize_loop(arm, gains, (np.pi / 4, theta2),
                               controller=gains.controller).poles()
        if not np.all(poles.real < 0):
            worst = poles[np.argmax(poles.real)]
            raise LMISolverError(
                f"the {gains.controller!r} loop with its fast gain designed on "
                f"{gains.design_modes} modes per link is not stable on the arm's "
                f"{arm.n_modes}: linearised at theta2 = {theta2:.3g} rad it has a pole at "
                f"{worst:.4g} 1/s")
    return gains

