"""Designs compared at equal tracking (issue 22): the reference shaped by a prefilter of
falling bandwidth (`ShapedReference`), every family run on it with the rig's sensors and
drives, and the front of tip vibration against tracking each family draws
(`tracking_front`)."""

from __future__ import annotations

import dataclasses
import math
import time

import control as ct
import numpy as np

from .._plotting import axes_grid, control_plot
from ..closedloop import SimulationDiverged, design_gains, simulate
from ..model import TLFM
from ..params import check_positive
from ..studies import step_settling
from ..studies.jobs import check_executor, run_jobs
from .quanser import QUANSER_SAMPLE_TIME, quanser_lqr
from .sensing import (SETTLE_BAND, LoggedReference, TabulatedReference, design_params,
                      rig_inputs, sensor_run_metrics)

FRONT_BANDWIDTHS = (None, 4.0, 2.0, 1.0, 0.5)
"""The prefilter bandwidths (Hz) `tracking_front` sweeps; None: the reference as logged."""


class ShapedReference(TabulatedReference):
    """A reference through a critically damped second-order prefilter of `bandwidth`
    (Hz): theta_s'' = w^2 (theta_d - theta_s) - 2 w theta_s', w = 2 pi bandwidth, from
    rest at theta_d(0), computed once on a 1 ms grid over `duration` (s) with the input
    linear between grid points (`scipy.signal.lsim`, exact for it) and interpolated
    linearly between; held after `duration`. The knob a reference-shaping front sweeps
    (`tracking_front`): a slower reference leaves less vibration and follows the
    original less closely.

    Examples
    --------
    >>> ref = ShapedReference(LoggedReference(load_run("quanser_2dsfl_fsf")), 1.0, 19.4)
    >>> raw = LoggedReference(load_run("quanser_2dsfl_fsf"))
    >>> bool(abs(ref(1.0)[0][0]) < abs(raw(1.0)[0][0]))
    True
    """

    GRID = 1e-3

    def __init__(self, reference, bandwidth, duration):
        from scipy.signal import lsim

        self.bandwidth = check_positive("bandwidth", bandwidth, "Hz")
        self.duration = check_positive("duration", duration, "s")
        self.reference = reference
        w = 2 * math.pi * self.bandwidth
        t = np.arange(0.0, self.duration + 0.5 * self.GRID, self.GRID)
        raw = np.array([np.asarray(reference(tk)[0], dtype=float) for tk in t])
        table = np.empty((3, 2, len(t)))
        system = (np.array([[0.0, 1.0], [-w**2, -2 * w]]), np.array([[0.0], [w**2]]),
                  np.eye(2), np.zeros((2, 1)))
        for i in range(2):
            _, _, x = lsim(system, raw[:, i] - raw[0, i], t)
            table[0, i], table[1, i] = x[:, 0] + raw[0, i], x[:, 1]
            table[2, i] = w**2 * (raw[:, i] - table[0, i]) - 2 * w * x[:, 1]
        self.t, self._table, self._ts = t, table, self.GRID


@dataclasses.dataclass
class TrackingFront:
    """What `tracking_front` found: one row per (family, bandwidth), dicts with
    ``family``, ``bandwidth_hz`` (None: unshaped), ``tip_rms_m`` and
    ``error_rms_rad`` (against the reference as logged, both links / joints),
    ``max_settling_s`` (to `SETTLE_BAND` of the logged reference's final value after each
    of its steps), ``error`` (None, or why the run stopped) and ``seconds``; and the
    set-up."""

    rows: list
    setup: dict

    def family(self, name):
        """The rows of one family, in the sweep's order."""
        rows = [r for r in self.rows if r["family"] == name]
        if not rows:
            raise KeyError(f"no family {name!r}; the front has "
                           f"{sorted({r['family'] for r in self.rows})}")
        return rows

    def tip_at_error(self, name, joint, error):
        """The family's tip RMS (m) on link `joint` at tracking-error RMS `error` (rad) on
        that joint, interpolated linearly along its front (in error); None outside it.

        Examples
        --------
        >>> f = TrackingFront([{"family": "a", "bandwidth_hz": b, "error": None,
        ...                     "tip_rms_m": [t, t], "error_rms_rad": [e, e]}
        ...                    for b, t, e in ((None, 3.0, 0.1), (1.0, 1.0, 0.3))], {})
        >>> f.tip_at_error("a", 0, 0.2), f.tip_at_error("a", 0, 0.5)
        (2.0, None)
        """
        points = sorted((r["error_rms_rad"][joint], r["tip_rms_m"][joint])
                        for r in self.family(name) if r["error"] is None)
        errors, tips = np.array(points).T if points else (np.zeros(0), np.zeros(0))
        if not len(errors) or not errors[0] <= error <= errors[-1]:
            return None
        return float(np.interp(error, errors, tips))

    def plot(self, ax=None):
        """Tip RMS against tracking-error RMS, one panel per link, one line per family
        (markers at the bandwidths, the unshaped run filled).

        Returns
        -------
        control.ControlPlot
        """
        fig, axes = axes_grid(ax, (1, 2), (11, 4.2))
        for j, name in enumerate(dict.fromkeys(r["family"] for r in self.rows)):
            rows = [r for r in self.family(name) if r["error"] is None]
            for i in range(2):
                a = axes[0, i]
                e = [1e3 * r["error_rms_rad"][i] for r in rows]
                t = [1e3 * r["tip_rms_m"][i] for r in rows]
                a.plot(e, t, "-o", color=f"C{j}", mfc="none", label=name)
                for r, x, y in zip(rows, e, t):
                    if r["bandwidth_hz"] is None:
                        a.plot(x, y, "o", color=f"C{j}")
                    else:
                        a.annotate(f"{r['bandwidth_hz']:g} Hz", (x, y), fontsize=7,
                                   textcoords="offset points", xytext=(4, 3))
        for i in range(2):
            axes[0, i].set_xlabel(f"joint {i + 1} tracking-error RMS (mrad)")
            axes[0, i].set_ylabel(f"link {i + 1} tip RMS (mm)")
            axes[0, i].grid(alpha=0.3)
        axes[0, 0].legend(fontsize=8)
        fig.suptitle("tip vibration against tracking, the reference shaped (filled: as "
                     "logged)", fontsize=10)
        return control_plot(axes, fig)


def _front_row(response, plant, raw, family, bandwidth):
    """A row of `tracking_front` from one run: tips, the tracking error and settling
    against the reference as logged (`raw`)."""
    t = np.asarray(response.time)
    logged = np.array([raw(tk)[0] for tk in t]).T
    theta = np.array([np.asarray(response.outputs[f"theta[{i}]"]) for i in range(2)])
    against = ct.TimeResponseData(t, np.vstack([theta, logged]), issiso=False,
                                  output_labels=["theta[0]", "theta[1]", "theta_d[0]",
                                                 "theta_d[1]"])
    settling = step_settling(against, SETTLE_BAND)
    m = sensor_run_metrics(response, plant, square=False)
    return {"family": family, "bandwidth_hz": bandwidth, "error": None,
            "tip_rms_m": m["tip_rms_m"],
            "error_rms_rad": [float(np.sqrt(np.mean((theta[i] - logged[i])**2)))
                              for i in range(2)],
            "max_settling_s": [max(s[1][i] for s in settling) for i in range(2)]}


def tracking_front(params=None, *, run=None, bandwidths=FRONT_BANDWIDTHS,
                   controllers=("composite",), sensors=None, progress=None, executor=None):
    """Each family's tip vibration against its tracking on the shipped run's square
    waves, the reference shaped to each of `bandwidths` (`ShapedReference`; None: as
    logged): a front per family, compared at equal tracking (issue 22).

    The set-up of `tlfmctl.rig.sensor_study`: the plant is the arm of `params` (default
    the identified arm) with its Coulomb friction, the rig's sensors (`sensors`, default
    `Sensors()`), the drives' current limits, 500 Hz; the laws of `controllers` are
    designed on `design_params(params)` and run on their Kalman filter
    (``feedback="output"``); Quanser's LQR (`quanser_lqr`) on the same readings. The
    tracking error, and the settling, are against the reference as logged: a slower
    reference leaves less vibration and follows the square waves less closely, which is
    the trade each family's front draws; `TrackingFront.tip_at_error` reads a family's
    tip RMS at another's tracking.

    Parameters
    ----------
    params : TLFMParams, optional
    run : RigRun, optional
        Whose logged references are the square waves; default the shipped run.
    bandwidths : sequence of float or None
        Prefilter bandwidths (Hz); None runs the reference as logged.
    controllers : sequence of str
    sensors : Sensors, optional
    progress, executor
        As in `sensor_study`.

    Returns
    -------
    TrackingFront
    """
    params, run, sensors = rig_inputs(params, run, sensors, progress)
    check_executor(executor)
    bandwidths = [None if b is None else check_positive(f"bandwidths[{i}]", b, "Hz")
                  for i, b in enumerate(bandwidths)]
    if not bandwidths:
        raise ValueError("bandwidths must name at least one bandwidth (or None)")
    say = progress if callable(progress) else (lambda text: None)
    ts = QUANSER_SAMPLE_TIME
    design, plant = TLFM(design_params(params)), TLFM(params)
    gains = {c: design_gains(design, c, sample_time=ts) for c in controllers}
    raw = LoggedReference(run)
    duration = round(raw.duration / ts) * ts
    cases = []
    for bandwidth in bandwidths:
        reference = raw if bandwidth is None else ShapedReference(raw, bandwidth, duration)
        scene = dict(T=duration, trajectory=reference, disturbance=False, theta0=(0.0, 0.0),
                     saturate="current", sensors=sensors)
        cases += [(family, bandwidth, scene) for family in ("Quanser's LQR",) + tuple(controllers)]
    rows = run_jobs(_front_case, [(params, design, plant, gains, ts, raw) + case
                                  for case in cases], executor, progress=progress,
                    desc="tracking_front")
    for (family, bandwidth, _), row in zip(cases, rows):
        shaped = "as logged" if bandwidth is None else f"shaped to {bandwidth:g} Hz"
        say(f"ran {family} on the square waves {shaped} in {row['seconds']:.1f} s")
    return TrackingFront(rows, {"sample_time_s": ts, "duration_s": duration,
                                "bandwidths_hz": bandwidths, "settle_band_rad": SETTLE_BAND,
                                "sensors": dataclasses.asdict(sensors),
                                "controllers": list(controllers)})


def _front_case(params, design, plant, gains, ts, raw, family, bandwidth, scene):
    """One run of `tracking_front`: its row."""
    start = time.perf_counter()
    try:
        if family == "Quanser's LQR":
            response = simulate(quanser_lqr(params), arm=design, plant=plant, **scene)
        else:
            response = simulate(family, arm=design, plant=plant, gains=gains[family],
                                sample_time=ts, **scene)
        row = _front_row(response, plant, raw, family, bandwidth)
    except SimulationDiverged as error:
        row = {"family": family, "bandwidth_hz": bandwidth, "error": str(error)}
    row["seconds"] = time.perf_counter() - start
    return row
