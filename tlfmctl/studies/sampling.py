"""How slowly a design can be sampled (`max_stable_sample_time`) and how late its
command may come (`digital_delay_margin`)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..closedloop import design_gains, linearize_sampled_loop, sampled_delay_parts
from ..delays import sampled_delay_margin
from ..model import TLFM
from ..params import check_instance, check_real
from .sweeps import workspace_grid


@dataclass
class SampleTimeResult:
    """The largest sample time at which a design's sampled loop is stable.

    Attributes
    ----------
    sample_time : float or None
        The largest stable T found (s): the end of the first stable stretch of the scan,
        refined by bisection; None when even the shortest T of the scan is unstable.
    bounded : bool
        False when every T of the scan is stable (`sample_time` is then the scan's end).
    scan : list of (float, float)
        (T, largest abs(z) over the elbow angles) of the scan and the bisection.
    """

    sample_time: float | None
    bounded: bool
    scan: list


def max_stable_sample_time(arm=None, gains=None, *, controller="composite", theta2=None,
                           low=1e-7, high=0.05, points=31, rtol=1e-3, delay=False,
                           rate_filter=None):
    """The largest T at which a given design's sampled loop is stable.

    The design (`gains`, fixed) is run as `tlfmctl.closedloop.digital_controller` at T;
    its loop is linearised at rest (`tlfmctl.closedloop.linearize_sampled_loop`) at each
    elbow angle, and stable means every pole inside the unit circle. T is scanned over
    `points` geometric steps from `low` to `high`; the first stable-to-unstable step is
    then bisected to `rtol`.

    Parameters
    ----------
    arm : TLFM, optional
    gains : Gains, optional
        Default the continuous design (`tlfmctl.closedloop.design_gains(arm, controller)`):
        the paper's design sampled.
    controller : str
    theta2 : array_like, optional
        Elbow angles (rad); default 7 over the joint range.
    low, high : float
        The scan's ends (s), 0 < low < high.
    points : int
    rtol : float
        Relative width of the final bisection bracket.
    delay, rate_filter
        As `tlfmctl.closedloop.digital_controller`.

    Returns
    -------
    SampleTimeResult

    Examples
    --------
    >>> res = max_stable_sample_time(theta2=[0.0], points=9, rtol=0.1)
    >>> res.bounded, res.sample_time < 1e-4
    (True, True)
    """
    arm = TLFM() if arm is None else arm
    check_instance("arm", arm, TLFM)
    gains = design_gains(arm, controller) if gains is None else gains
    grid = workspace_grid(arm, theta2, 7)
    low, high, rtol = (check_real(n, v) for n, v in (("low", low), ("high", high),
                                                     ("rtol", rtol)))
    if not 0 < low < high:
        raise ValueError(f"low and high must satisfy 0 < low < high (s), got {low!r}, {high!r}")
    if not 0 < rtol < 1:
        raise ValueError(f"rtol must be in (0, 1), got {rtol!r}")
    if isinstance(points, bool) or not isinstance(points, (int, np.integer)) or points < 2:
        raise ValueError(f"points must be an integer of at least 2, got {points!r}")
    scan = []

    def radius(ts):
        r = max(float(np.abs(linearize_sampled_loop(
            arm, gains, (np.pi / 4, t), controller=controller, sample_time=ts, delay=delay,
            rate_filter=rate_filter, resample=True).poles()).max()) for t in grid)
        scan.append((float(ts), r))
        return r

    times = np.geomspace(low, high, int(points))
    if radius(times[0]) >= 1:
        return SampleTimeResult(None, True, scan)
    stable = times[0]
    for ts in times[1:]:
        if radius(ts) >= 1:
            unstable = ts
            break
        stable = ts
    else:
        return SampleTimeResult(float(stable), False, scan)
    while unstable - stable > rtol * stable:
        mid = np.sqrt(stable * unstable)
        if radius(mid) < 1:
            stable = mid
        else:
            unstable = mid
    return SampleTimeResult(float(stable), True, scan)


def digital_delay_margin(arm, gains=None, theta=(np.pi / 4, np.pi / 6), *,
                         controller="composite", sample_time=0.002, max_delay=None,
                         resolution=0.05, **options):
    """The largest input delay a digital controller's loop tolerates at rest at theta,
    a part of a sample included (`tlfmctl.analysis.sampled_delay_margin` on
    `tlfmctl.closedloop.sampled_delay_parts`): the plant's rest linearisation with its
    held torque delayed, exactly between samples, under the controller's linearisation,
    the same delay on both joints. The digital design for the sample time when `gains`
    is None; any controller of `tlfmctl.closedloop.CONTROLLERS`, in state or output
    feedback (``feedback="output"``, `estimator`), with its own computation delay
    (``delay=True``) if asked: one function for every design (issue 22).

    Parameters
    ----------
    max_delay, resolution
        Of `tlfmctl.analysis.sampled_delay_margin` (default 50 samples, 0.05 sample).
    **options
        ``delay``, ``rate_filter``, ``plant``, ``sensor_points``, ``phi``,
        ``feedback``, ``estimator``, ``resample``, ``remodel`` of
        `tlfmctl.closedloop.linearize_sampled_loop`.

    Returns
    -------
    tlfmctl.analysis.SampledDelayMargin

    Examples
    --------
    >>> from tlfmctl import TLFM
    >>> res = digital_delay_margin(TLFM(), controller="rigid_only", sample_time=0.002)
    >>> res.samples, round(1e3 * res.seconds, 2)   # ms: less than one sample
    (0, 1.29)
    """
    if gains is None:
        gains = design_gains(arm, controller, sample_time=sample_time)
    plant, law = sampled_delay_parts(arm, gains, theta, controller=controller,
                                     sample_time=sample_time, **options)
    return sampled_delay_margin(plant, law, max_delay=max_delay, resolution=resolution)
