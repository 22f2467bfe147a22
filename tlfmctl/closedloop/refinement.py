"""The fast gain refined on the whole loop: `sampled_fast_gain` (on the sampled loop,
a digital composite's, with the perturbed loops a disk margin stands for) and
`continuous_fast_gain` (on the continuous loop), each from the LMI gain, and the
helpers the design's reaching-rate scan shares with them (`mirrored_grid`,
`holds_perturbed`). `design_gains` (`tuning`) calls them."""

from __future__ import annotations

import dataclasses
import itertools
import math

import numpy as np

from .. import registry
from .._linalg import eigvals, lyapunov_pairs
from ..lmi import LMISolverError
from ..params import check_real
from ..registry import fast_design_grid
from ..workers import one_blas_thread
from .linear import (linearize_loop, sampled_controller_jacobian, sampled_loop_parts,
                     sampled_plant)


def mirrored_grid(arm):
    """`registry.fast_design_grid` and its mirror image theta2 -> -theta2 (rad)."""
    grid = fast_design_grid(arm)
    return np.unique(np.concatenate([grid, -grid]))


def _perturbed_loops_at(arm, q):
    """Where `sampled_fast_gain` designs on the loops a disk margin stands for: every
    `DISK_MARGIN_SUBGRID`-th angle of the mirrored grid, at the rates of
    `DISK_MARGIN_RATES` (multiples of q), as (theta2, rate) pairs."""
    return [(theta2, f * q) for theta2 in mirrored_grid(arm)[::DISK_MARGIN_SUBGRID]
            for f in DISK_MARGIN_RATES]


def holds_perturbed(arm, gains, controller, delays, perturbed):
    """Whether the sampled loop with its gains, linearised at rest with the torque
    multiplied by each of `perturbed`, is stable (abs(z) < 1) wherever
    `sampled_fast_gain` designs on it (`_perturbed_loops_at`): what the refinement's
    start (k = 0 or the LMI gain) must hold."""
    q, eps, _ = gains.reaching
    for (theta2, rate), late in itertools.product(_perturbed_loops_at(arm, q), delays):
        model = dataclasses.replace(gains, reaching=(rate, eps, eps / rate))
        sampled, _, jac, _ = sampled_loop_parts(
            arm, model, (np.pi / 4, theta2), controller=controller,
            sample_time=gains.sample_time, delay=late)
        if any(np.abs(eigvals(_torque_perturbed(sampled, jac, f))).max() >= 1
               for f in perturbed):
            return False
    return True


def _torque_perturbed(sampled, jac, f=None):
    """The sampled loop's matrix at rest, [[A + B f J_x, B f J_c], [J_update]], with
    the torque the controller commands multiplied by f on its way to the plant (none:
    as it is)."""
    n2 = sampled.nstates
    held = sampled.B if f is None else sampled.B @ f
    a = np.zeros((jac.shape[1], jac.shape[1]), dtype=held.dtype)
    a[:n2, :n2] = sampled.A + held @ jac[:2, :n2]
    a[:n2, n2:] = held @ jac[:2, n2:]
    a[n2:] = jac[2:]
    return a



SAMPLED_DESIGN_RATES = (0.5, 1.0, 2.0)
"""Multiples of the reaching rate q at which `sampled_fast_gain` holds the sampled loop
stable and sums its cost. Gao's law q s + eps sat(s / phi), phi = eps / q, has slope 2 q
inside its boundary layer and q outside it, where a large error puts it: 1 is the
linearisation at rest (slope 2 q), 0.5 the law outside the layer (slope q), 2 the 6 dB
margin on q that `design_gains` asks of the slow law. Without 0.5 (as in 0.2's first
digital design) the refined loop was unstable outside the layer: radius 1.0006 on the
datasheet arm and 1.03 on the identified one, where it diverged from a 0.01 rad offset
(docs/model.md, "Digital control", "The reaching law outside its boundary layer")."""


SAMPLED_DESIGN_SCALES = {"tip": 1e-3, "error": 0.01, "initial_error": 0.05, "kick": 1.0}
"""Scales of the cost `sampled_fast_gain` minimises (Bryson's rule: each term divided
by its acceptable size): tip deflection 1 mm, joint error 0.01 rad, the fast torque by
the joint's torque limit; the loop started from a 0.05 rad error at each joint and, in
turn, kicked by a torque of 1 N m at each joint held over one sample."""


SAMPLED_GAIN_WEIGHT = 1e-4
"""Weight w of the tie-break `sampled_fast_gain` adds to its cost: w J_0 ||k||_F^2, J_0
the cost with no fast loop. The quadratic cost alone is flat along some directions of k
near its minimum (on the datasheet arm at 2 ms, gains of norm 4.9 and 16.3 came within
0.1 % of each other's cost), so where the optimiser stopped picked the gain: a change of
the payload mass by one part in 1e12 moved it by 37 %. With the term the minimum is
strict (the Hessian's least eigenvalue there is the term's own 2 w J_0), and Newton steps
on the exact gradient (`POLISH_STEPS`) end at it to round-off whatever the path. The
quadratic cost there is 0.02 % above that of the gain found without the term, and 0.1 %
above the least found without it (docs/model.md)."""


POLISH_STEPS = 30
"""Damped Newton steps at most that `sampled_fast_gain` takes after L-BFGS-B (the
Hessian by forward differences of the exact gradient); it stops sooner when a step is
below 1e-8 of the gain's size."""


@dataclasses.dataclass
class SampledDesign:
    """The fast gain of a digital composite design, refined on the sampled loop.

    Attributes
    ----------
    gain : ndarray, shape (2, 2 m)
        The fast gain k (tau_f = -k x_f, x_f as in eq. 37).
    cost, start_cost, slow_cost : float
        The cost of `sampled_fast_gain`, its tie-break (`SAMPLED_GAIN_WEIGHT`) included,
        at the refined gain, at the gain it started from
        (the LMI gain, or zero when the LMI gain does not keep the sampled loop stable)
        and with no fast loop (k = 0, digital rigid-only's slow law); inf where a loop
        is unstable.
    start : str
        "lmi" or "zero".
    radius : float
        Largest abs(z) of the refined sampled loop over the design grid, at the rates of
        `SAMPLED_DESIGN_RATES` (the loop as designed, without the disk's perturbations).
    iterations : int
    message : str
        The optimiser's (`scipy.optimize.minimize`, L-BFGS-B), and the Newton steps
        after it.
    newton_steps : int
        The Newton steps taken after L-BFGS-B (0: none was accepted, and the gain is
        where L-BFGS-B stopped).
    """

    gain: np.ndarray
    cost: float
    start_cost: float
    slow_cost: float
    start: str
    radius: float
    iterations: int
    message: str
    newton_steps: int = 0


def _gain_parts(arm, gains, theta, controller, ts, delay, multipliers=()):
    """The sampled loop at rest at theta as an affine function of the fast gain,
    A(k) = a0 - bk k x: the controller is linear in k, and tau_f = -k x z is its fast
    torque on the loop's state z. b is where a torque held on the plant enters. Without
    delay tau_f acts through the torque (bk = b); with one sample of delay it enters the
    stored command (the controller's ``last_tau`` and ``last_tau_f``). x and bk come from
    unit perturbations of k: each enters the controller's Jacobian with coefficient 1.

    Returns (a0, b, bk, x), then one (a0, b, bk, x) for each of `multipliers`: the same
    loop with the torque reaching the plant multiplied by F (a (2, 2) diagonal, complex
    for a phase), the perturbations a disk margin stands for."""
    def jacobian(k):
        return sampled_controller_jacobian(arm, dataclasses.replace(gains, k=k), theta,
                                           controller=controller, sample_time=ts,
                                           delay=delay)[1]

    sampled = sampled_plant(arm, theta, ts)          # the same whatever the gain
    jac0 = jacobian(np.zeros_like(gains.k))
    n2, nz = sampled.nstates, jac0.shape[1]
    c, x = _rank_one_parts(jac0, jacobian, gains.k.shape)
    c = np.round(c, 6)                               # entries are 0 or 1
    out = []
    for f in (None, *multipliers):
        held = sampled.B if f is None else sampled.B @ f   # the torque as the plant takes it
        b = np.zeros((nz, 2), dtype=held.dtype)
        b[:n2] = held
        bk = np.zeros((nz, 2), dtype=held.dtype)
        bk[:n2] = held @ c[:2]
        bk[n2:] = c[2:]
        out.append((_torque_perturbed(sampled, jac0, f), b, bk, x))
    return out


DISK_MARGIN_SUBGRID = 3
"""`sampled_fast_gain` with a disk margin adds the loops with the torque perturbed at
every this-many-th angle of the mirrored design grid (every 30 deg on the default grid):
the margin moves slowly with the elbow, the perturbed loops are costly (complex ones)."""


DISK_MARGIN_RATES = (0.5, 1.0)
"""The multiples of the reaching rate q at which `sampled_fast_gain` adds a disk
margin's perturbed loops: those of `SAMPLED_DESIGN_RATES` but 2 q, itself a gain margin
on the slow law, which with the torque's gain on top of it leaves the slow law
unstable."""


DISK_POINTS = 5
"""How many points of the disk's boundary `disk_multipliers` takes at each joint, from
the largest gain through the largest phase to the smallest gain (the other half of the
boundary gives the conjugate loops, the same stability and cost). With three (the two
gains and the phase) the margins measured after the design were 0.47 where 0.5 was asked;
with five, 0.53 (docs/model.md, "Designed for a disk margin")."""


def disk_multipliers(alpha):
    """The torque multipliers a balanced disk margin alpha stands for at each joint, one
    joint at a time (the others nominal): `DISK_POINTS` points
    f = (1 + d alpha/2) / (1 - d alpha/2), d = exp(i theta), theta from 0 to pi, of the
    disk's boundary. For alpha 0.5: the gains 1.67 and 0.6 (theta 0 and pi) and the
    phase 28.1 deg at unit gain (theta pi/2).

    Examples
    --------
    >>> [complex(np.round(f[0, 0], 3)) for f in disk_multipliers(0.5)[:5]]
    [(1.667+0j), (1.322+0.499j), (0.882+0.471j), (0.662+0.25j), (0.6+0j)]
    """
    alpha = check_real("disk_margin", alpha)
    if not 0 < alpha < 2:
        raise ValueError(f"disk_margin must be in (0, 2) (a balanced disk: gains "
                         f"(1 - a/2)/(1 + a/2) to its inverse), got {alpha!r}")
    out = []
    for joint in (0, 1):
        for theta in np.linspace(0.0, math.pi, DISK_POINTS):
            d = np.exp(1j * theta)
            m = np.eye(2, dtype=complex)
            m[joint, joint] = (1 + d * alpha / 2) / (1 - d * alpha / 2)
            out.append(m)
    return out


def _checked_scales(scales):
    """`SAMPLED_DESIGN_SCALES` with the entries of `scales` over it, each checked."""
    given = {} if scales is None else dict(scales)
    checked = dict(SAMPLED_DESIGN_SCALES)
    for key, value in given.items():
        if key not in checked:
            raise ValueError(f"scales has unknown entry {key!r}; known: "
                             f"{list(SAMPLED_DESIGN_SCALES)}")
        checked[key] = check_real(f"scales[{key!r}]", value)
        if checked[key] <= 0:
            raise ValueError(f"scales[{key!r}] must be positive, got {value!r}")
    return checked


def _loop_weights(arm, scales, b, kick):
    """(Q, W) of a loop's quadratic cost with the scales of `SAMPLED_DESIGN_SCALES`: Q
    on the tips and the joint errors (the loop's state starts with the arm's q), W from a
    starting error at each joint and, in turn, a kick of size `kick` through each column
    of b (the torque as the plant takes it)."""
    nz, n = b.shape[0], arm.n_dof
    c = np.zeros((4, nz))
    c[:2, :n] = arm.tip_matrix / scales["tip"]
    c[2, 0] = c[3, 1] = 1.0 / scales["error"]
    start = np.zeros((nz, 2))
    start[0, 0] = start[1, 1] = scales["initial_error"]
    w = (b @ b.conj().T).real * kick**2 + start @ start.T
    return c.T @ c, w


def _design_loops(arm, gains, scales, delays, perturbed):
    """The loops `sampled_fast_gain` designs on, each (a0, bk, x, Q, W) of its quadratic
    cost: every angle of the mirrored grid at every rate of `SAMPLED_DESIGN_RATES` and
    delay of `delays`, and, where `_perturbed_loops_at` says, the same loop with the
    torque multiplied by each of `perturbed`. Returns (all of them, the unperturbed
    ones)."""
    ts, controller = gains.sample_time, gains.controller or "composite"
    q, eps, _ = gains.reaching
    where = set(_perturbed_loops_at(arm, q))
    parts, nominal = [], []
    for theta2, rate, late in itertools.product(mirrored_grid(arm), SAMPLED_DESIGN_RATES,
                                                delays):
        model = dataclasses.replace(gains, reaching=(rate * q, eps, eps / (rate * q)))
        robust = perturbed if (theta2, rate * q) in where else ()
        for j, (a0, b, bk, x) in enumerate(_gain_parts(arm, model, (np.pi / 4, theta2),
                                                       controller, ts, late, robust)):
            parts.append((a0, bk, x, *_loop_weights(arm, scales, b, scales["kick"])))
            if j == 0:
                nominal.append(parts[-1])
    return parts, nominal


def _free_entries(arm, gains):
    """Which entries of the fast gain the refinement may move: all of them, or with a
    design on fewer modes than `arm` (``gains.design_modes``) those of its own modes."""
    if gains.design_modes is None:
        return np.ones_like(gains.k, dtype=bool)
    return registry.embed_fast_gain(np.ones((2, 2 * sum(gains.design_modes))),
                                    gains.design_modes, arm.n_modes) != 0


def _no_start(gains, disk_margin, parts):
    """The `LMISolverError` of a refinement with no stable start: neither the LMI gain
    nor k = 0 keeps every design loop `parts` stable."""
    asked = (f" with each joint's torque perturbed as disk_margin={disk_margin!r} "
             "stands for" if disk_margin is not None else "")
    return LMISolverError(
        f"no start for the fast gain at T = {gains.sample_time:g} s: neither the LMI gain "
        f"nor k = 0 (the slow law alone, reaching rate {gains.reaching[0]:.3g} 1/s) keeps "
        f"every design loop stable{asked} (largest abs(z) with k = 0: "
        f"{max(float(np.abs(eigvals(p[0])).max()) for p in parts):.4g}); "
        "ask a smaller disk margin, or a shorter sample time")


@one_blas_thread
def sampled_fast_gain(arm, gains, scales=None, delays=(False,), disk_margin=None):
    """The fast gain of a digital design refined on the whole sampled loop.

    The LMI-SFC designed on the ZOH fast subsystem (15) alone ignores what the sampled
    loop adds: the rate filter, the slow law's coupling through the elbow and the hold.
    Here k of tau_f = -k x_f is the static structured gain minimising the quadratic cost
    sum over theta2 of trace(P W), A' P A - P + Q + X' k' R k X = 0, of the sampled
    loop linearised at rest (`linearize_sampled_loop`, A(k) = A_0 - B k X exactly: the
    controller is linear in k) at every elbow angle of the design grid and its mirror,
    each at the multiples of the design's reaching rate q of `SAMPLED_DESIGN_RATES` (the
    law outside its boundary layer, at rest, and the 6 dB margin on q that
    `design_gains` asks of the slow law), with the weights of `SAMPLED_DESIGN_SCALES` (Q
    on tips and joint errors, R on the fast torque, W the starting errors and kicks).
    This is discrete-time optimal static output feedback (Levine and Athans 1970, IEEE
    TAC 15(1); its discrete form, e.g. Makila and Toivonen 1987, Automatica 23(6)),
    solved by L-BFGS-B from the LMI gain with the exact gradient (two Lyapunov
    equations per angle); every accepted iterate keeps the loop stable at every angle.
    The cost carries a tie-break, `SAMPLED_GAIN_WEIGHT` times the cost without a fast
    loop times ||k||_F^2, which makes its minimum strict, and Newton steps on the exact
    gradient (`POLISH_STEPS`) end there: the gain is the same to about 1e-9 relative
    whatever the start, the BLAS kernel or a last-bit change of the arm (issue 19).

    Parameters
    ----------
    arm : TLFM
        The design model.
    gains : Gains
        A digital design (``sample_time``, ``reaching`` and the starting ``k`` set).
    scales : dict, optional
        Entries replacing those of `SAMPLED_DESIGN_SCALES` (a larger "tip" trades tip
        deflection for margin and tracking).
    delays : tuple of bool
        The loops designed on, each at every angle and rate: without delay (False) and
        with one sample of computation delay (True); the cost is summed over them.
    disk_margin : float, optional
        Also design on the loops with the torque perturbed as a balanced disk margin of
        this size stands for (`disk_multipliers`: one joint at a time, `DISK_POINTS`
        points of the disk's boundary, for 0.5 from gain 1.67 through 28 deg of phase to
        gain 0.6), at every `DISK_MARGIN_SUBGRID`-th angle and at the rates of
        `DISK_MARGIN_RATES`: their cost is added, so each is kept stable. This
        does not certify the margin (the disk's other points are not in the set):
        `tlfmctl.analysis.loop_margins` measures it. No start that holds them is an
        `LMISolverError`.

    Returns
    -------
    SampledDesign

    Examples
    --------
    >>> from tlfmctl import TLFM, design_gains
    >>> g = design_gains(TLFM(), sample_time=0.002)
    >>> d = g.results["k_sampled"]
    >>> d.start, bool(d.cost < d.start_cost), bool(d.radius < 1)
    ('lmi', True, True)
    """
    if gains.sample_time is None or gains.k is None:
        raise ValueError("gains must be a digital design with a fast gain (sample_time "
                         f"and k set), got sample_time={gains.sample_time!r}, k "
                         f"{'None' if gains.k is None else 'set'}")
    scales = _checked_scales(scales)
    perturbed = () if disk_margin is None else disk_multipliers(disk_margin)
    limits = np.asarray(arm.params.torque_limit, dtype=float)
    r = np.diag(1.0 / limits**2)
    free = _free_entries(arm, gains)
    parts, nominal = _design_loops(arm, gains, scales, delays, perturbed)

    def radius(k):
        return max(float(np.abs(eigvals(a0 - b @ k @ x)).max())
                   for a0, b, x, _, _ in nominal)

    k, value, start_cost, slow_cost, where, res, steps, largest = _refine_gain(
        parts, nominal, gains.k, free, r, True, lambda: _no_start(gains, disk_margin, parts))
    return SampledDesign(gain=k, cost=value, start_cost=start_cost, slow_cost=slow_cost,
                         start=where, radius=radius(k), iterations=int(res.nit),
                         message=f"{res.message}; {steps} Newton steps, largest gradient "
                                 f"entry {largest:.3g}", newton_steps=steps)


CONTINUOUS_KICK_TIME = 0.002
"""`continuous_fast_gain`'s kick: the torque of ``SAMPLED_DESIGN_SCALES["kick"]`` held
this long (s), an impulse (the digital design's one-sample kick at the rig's 2 ms)."""


AFFINE_TOLERANCE = 1e-6
"""How far (relative to the loop's largest entry) the continuous loop linearised at the
LMI gain may lie from its affine model A(k) = a0 - b k x before `continuous_fast_gain`
says the loop is not affine in the fast gain."""


@dataclasses.dataclass
class ContinuousDesign:
    """The fast gain of a continuous composite design, refined on the whole loop
    (`continuous_fast_gain`).

    Attributes
    ----------
    gain : ndarray, shape (2, 2 m)
        The fast gain k (tau_f = -k x_f, x_f as in eq. 37).
    cost, start_cost, slow_cost : float
        The cost, its tie-break (`SAMPLED_GAIN_WEIGHT`) included, at the refined gain,
        at the gain it started from (the LMI gain, or zero when the LMI gain leaves a
        loop unstable) and with no fast loop (k = 0, rigid-only).
    start : str
        "lmi" or "zero".
    abscissa : float
        The largest real part of the refined loop's poles over the design grid (1/s).
    iterations : int
    message : str
        The optimiser's (L-BFGS-B), and the Newton steps after it.
    newton_steps : int
    """

    gain: np.ndarray
    cost: float
    start_cost: float
    slow_cost: float
    start: str
    abscissa: float
    iterations: int
    message: str
    newton_steps: int = 0


def _rank_one_parts(a0, matrix, shape):
    """(b, x) with matrix(k) = a0 - b k x for a gain k of `shape` (2, m), a0 = matrix(0),
    from unit perturbations of k's entries: each enters rank one, a0 - matrix(E_ij) =
    b[:, i] x[j], so the first row's m of them give x (scaled on the largest entry) and
    b[:, 0], one of the second row b[:, 1]."""
    zero = np.zeros(shape)

    def step(i, j):
        unit = zero.copy()
        unit[i, j] = 1.0
        return a0 - matrix(unit)

    steps = [step(0, j) for j in range(shape[1])]
    j0 = int(np.argmax([np.abs(d).max() for d in steps]))
    r0, c0 = np.unravel_index(np.argmax(np.abs(steps[j0])), steps[j0].shape)
    x = np.array([d[r0] for d in steps])
    b = np.stack([steps[j0][:, c0], step(1, j0)[:, c0]], axis=1) / x[j0, c0]
    return b, x


def _affine_in_gain(matrix, k):
    """(a0, b, x) with matrix(k) = a0 - b k x (`_rank_one_parts`), checked at k itself
    (`AFFINE_TOLERANCE`)."""
    a0 = matrix(np.zeros_like(k))
    b, x = _rank_one_parts(a0, matrix, k.shape)
    off = float(np.abs(matrix(k) - (a0 - b @ k @ x)).max())
    if off > AFFINE_TOLERANCE * max(float(np.abs(a0).max()), 1.0):
        raise LMISolverError(
            f"the loop is not affine in the fast gain: linearised at the LMI gain it lies "
            f"{off:.3g} from a0 - b k x (largest entry {np.abs(a0).max():.3g}); "
            "continuous_fast_gain needs a law linear in k")
    return a0, b, x


def _continuous_loops(arm, gains, scales):
    """The loops `continuous_fast_gain` designs on: the whole continuous loop linearised
    at rest (`linearize_loop`) at (pi/4, theta2) for every theta2 of the mirrored grid,
    each (a0, b, x, Q, W) of its quadratic cost."""
    controller = gains.controller or "composite"
    parts = []
    for theta2 in mirrored_grid(arm):
        def matrix(k, theta2=theta2):
            return linearize_loop(arm, dataclasses.replace(gains, k=k), (np.pi / 4, theta2),
                                  controller=controller).A
        a0, b, x = _affine_in_gain(matrix, gains.k)
        parts.append((a0, b, x, *_loop_weights(arm, scales, b, scales["kick"]
                                               * CONTINUOUS_KICK_TIME)))
    return parts


@one_blas_thread
def continuous_fast_gain(arm, gains, scales=None):
    """The fast gain of a continuous composite design refined on the whole loop.

    `sampled_fast_gain` in continuous time: k of tau_f = -k x_f minimising the sum over
    the mirrored design grid of trace(P W), A' P + P A + Q + X' k' R k X = 0, where A(k) =
    A_0 - B k X is the whole continuous loop linearised at rest at (pi/4, theta2)
    (`linearize_loop`, affine in k: `_affine_in_gain` checks it), with the weights of
    `SAMPLED_DESIGN_SCALES` (the kick an impulse: `CONTINUOUS_KICK_TIME`), R on the fast
    torque by the torque limits, and the tie-break `SAMPLED_GAIN_WEIGHT` that makes the
    minimum strict; L-BFGS-B from the LMI gain with the exact gradient, then Newton
    steps (`POLISH_STEPS`). The LMI's minimum-gain bound is an infimum it does not attain
    (docs/model.md, "Why the min-gain design moves with the machine"), so the LMI gain
    itself moves with the solver's path; this minimum does not: on the datasheet arm a
    change of the payload by 1e-12 moves the gain by 1.1e-7 relative (the LMI gains it
    starts from differ by 23 %), and from k = 0 it ends within 1e-6 of it (issue 19).
    The refined gain is judged on the whole loop; the fast subsystem (15) alone is no
    longer what holds it (docs/model.md).

    Parameters
    ----------
    arm : TLFM
        The design model.
    gains : Gains
        A continuous design with the starting fast gain ``k`` set.
    scales : dict, optional
        Entries replacing those of `SAMPLED_DESIGN_SCALES`.

    Returns
    -------
    ContinuousDesign

    Examples
    --------
    >>> from tlfmctl import TLFM, design_gains
    >>> d = design_gains(TLFM()).results["k_loop"]
    >>> d.start, bool(d.cost < d.start_cost), bool(d.abscissa < 0)
    ('lmi', True, True)
    """
    if gains.sample_time is not None or gains.k is None:
        raise ValueError("gains must be a continuous design with a fast gain (no "
                         f"sample_time, k set), got sample_time={gains.sample_time!r}, k "
                         f"{'None' if gains.k is None else 'set'}")
    scales = _checked_scales(scales)
    limits = np.asarray(arm.params.torque_limit, dtype=float)
    parts = _continuous_loops(arm, gains, scales)

    def no_start():
        return LMISolverError(
            "no start for the continuous fast gain: neither the LMI gain nor k = 0 keeps "
            "the whole loop stable at every angle of the design grid")

    k, value, start_cost, slow_cost, where, res, steps, largest = _refine_gain(
        parts, parts, gains.k, _free_entries(arm, gains), np.diag(1.0 / limits**2), False,
        no_start)
    return ContinuousDesign(
        gain=k, cost=value, start_cost=start_cost, slow_cost=slow_cost, start=where,
        abscissa=max(float(eigvals(a0 - b @ k @ x).real.max()) for a0, b, x, _, _ in parts),
        iterations=int(res.nit), newton_steps=steps,
        message=f"{res.message}; {steps} Newton steps, largest gradient entry {largest:.3g}")


def _loop_stacks(models):
    """The loops `models` (each (a0, b, x, Q, W)) stacked, one stack of each shape and
    kind (real or complex): what `_loop_cost` evaluates a stack at a time."""
    groups = {}
    for model in models:
        key = tuple((np.shape(m), np.iscomplexobj(m)) for m in model)
        groups.setdefault(key, []).append(model)
    return [tuple(np.stack(column) for column in zip(*group)) for group in groups.values()]


def _loop_cost(k, models, r, discrete):
    """The quadratic cost sum of trace(P W) over the loops `models` (each (a0, b, x, Q,
    W), A(k) = a0 - b k x, stacked by `_loop_stacks`) at the static gain k, and its
    gradient: A' P A - P + Q + X' k' R k X = 0 and A G A' - G + W = 0 (`discrete`), or
    A' P + P A + Q + X' k' R k X = 0 and A G + G A' + W = 0 (`lyapunov_pairs`, one Schur
    form a loop); inf where a loop is not stable."""
    total, grad = 0.0, np.zeros_like(k)
    weight = k.T @ r @ k
    for a0, b, x, q, w in models:
        a = a0 - b @ k @ x
        if not np.isfinite(a).all():
            return math.inf, grad
        x_t = x.swapaxes(-1, -2)
        pair = lyapunov_pairs(a, q + x_t @ weight @ x, w, discrete, stable=True)
        if pair is None:                             # a loop is not stable
            return math.inf, grad
        p, gram = pair
        total += float(np.einsum("lij,lji->", p, w).real)
        ahead = p @ a if discrete else p             # A' P A - P: P A; A' P + P A: P
        grad += (2 * r @ k @ (x @ gram @ x_t).sum(axis=0)
                 - 2 * (b.conj().swapaxes(-1, -2) @ ahead @ gram @ x_t).sum(axis=0)).real
    return total, grad


def _refine_gain(parts, nominal, begin, free, r, discrete, no_start):
    """The static gain minimising `_loop_cost` over the loops `parts` plus the tie-break
    `SAMPLED_GAIN_WEIGHT` J_0 ||k||_F^2 (J_0 the cost with k = 0, of the loops `nominal`
    when the slow law alone does not hold all of `parts`), by L-BFGS-B from `begin` (or
    from k = 0 where `begin` leaves a loop unstable; neither: ``raise no_start()``) and
    `_newton_polish`, moving the entries `free` only. Returns (k, cost, start cost, cost
    at k = 0, "lmi" or "zero", the L-BFGS-B result, Newton steps, largest gradient
    entry); the start itself when the end does not lower the cost."""
    from scipy.optimize import minimize

    parts, nominal = _loop_stacks(parts), _loop_stacks(nominal)

    def quadratic(k, models=parts):
        return _loop_cost(k, models, r, discrete)

    zero = np.zeros_like(begin)
    slow_cost = quadratic(zero)[0]
    weight = SAMPLED_GAIN_WEIGHT * (slow_cost if math.isfinite(slow_cost) else
                                    quadratic(zero, nominal)[0])

    def cost(k):   # with the tie-break that makes the minimum strict
        value, grad = quadratic(k)
        return value + weight * float(np.sum(k * k)), grad + 2 * weight * k

    begin, where = (begin, "lmi") if math.isfinite(cost(begin)[0]) else (zero, "zero")
    start_cost = cost(begin)[0]
    if not math.isfinite(start_cost):
        raise no_start()
    barrier = 1e3 * start_cost

    def objective(v):
        k = zero.copy()
        k[free] = v
        value, grad = cost(k)
        return (barrier, np.zeros(v.size)) if not math.isfinite(value) else (value,
                                                                            grad[free])

    res = minimize(objective, begin[free], jac=True, method="L-BFGS-B")
    v, steps, largest = _newton_polish(objective, res.x)
    k = zero.copy()
    k[free] = v
    value = cost(k)[0]
    if not value <= start_cost:
        k, value = begin.copy(), start_cost
    return k, value, start_cost, slow_cost, where, res, steps, largest


def _newton_polish(objective, v, steps=POLISH_STEPS):
    """Damped Newton steps on ``objective(v) -> (value, gradient)`` from v: the Hessian by
    forward differences of the gradient, its eigenvalues taken in magnitude (a saddle's
    direction is descended, not climbed), damped by mu until a step does not raise the
    value beyond round-off. Returns (v, steps taken, largest gradient entry); it stops
    at a step below 1e-8 of v's size, or when no damping gives a step that is accepted."""
    value, grad = objective(v)
    taken = 0
    for _ in range(steps):
        hessian = np.empty((v.size, v.size))
        for i in range(v.size):
            delta = np.zeros(v.size)
            delta[i] = 1e-6 * max(1.0, abs(v[i]))
            hessian[:, i] = (objective(v + delta)[1] - grad) / delta[i]
        w, basis = np.linalg.eigh((hessian + hessian.T) / 2)
        top = float(np.abs(w).max())
        w = np.maximum(np.abs(w), 1e-9 * top)
        along = basis.T @ grad
        for mu in (0.0, 1e-6, 1e-4, 1e-2, 1.0):
            step = -basis @ (along / (w + mu * top))
            new_value, new_grad = objective(v + step)
            if new_value <= value + 1e-10 * abs(value):
                break
        else:
            break
        v, value, grad = v + step, new_value, new_grad
        taken += 1
        if np.abs(step).max() <= 1e-8 * max(1.0, np.abs(v).max()):
            break
    return v, taken, float(np.abs(grad).max())
