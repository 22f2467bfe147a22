"""Metrics of a closed-loop run: tracking, settling, tip vibration and torque
(`run_metrics`), the steps of a logged reference (`reference_moves`, `step_settling`) and
a step response as a lab measures it (`step_metrics`)."""

from __future__ import annotations

import math

import control as ct
import numpy as np

from ..params import TLFMParams, check_instance, check_positive, check_real


PAPER_TIP_CLAIMS = (0.05e-3, 0.005e-3)
"""The paper's claimed tip deflections after 2 s, links 1 and 2 (m)."""


def metric_fields(after=2.0):
    """The per-run metrics of `run_metrics` with an "after" window starting at `after` (s),
    name -> meaning. The window's start is part of the names (``..._after_2s_...``).

    Examples
    --------
    >>> [k for k in metric_fields(3.0) if "after" in k][:1]
    ['max_abs_error_after_3s_rad']
    """
    after = check_real("after", after)
    tag = f"{after:g}s".replace(".", "p")
    return {
        "settling_time_s": "last time |theta_i - theta_di| >= band (s), per joint; 0 if never",
        f"max_abs_error_after_{tag}_rad": f"max |theta_i - theta_di| for t >= {after:g} s "
                                          "(rad), per joint",
        "torque_min_Nm": "min of the applied joint torque tau_i (N m), per joint",
        "torque_max_Nm": "max of tau_i (N m), per joint",
        "rms_torque_Nm": "RMS of tau_i over the run (N m), per joint",
        "max_abs_torque_after_20ms_Nm": "max |tau_i| for t >= 20 ms, past the initial spike "
                                        "(N m), per joint",
        "torque_limit_Nm": "the rig's continuous torque at the joint (N m), per joint",
        "time_over_torque_limit_s": "time with |tau_i| above the rig's limit (s), per joint",
        f"max_abs_tip_deflection_after_{tag}_m": f"max |u_i(l_i)| for t >= {after:g} s (m), "
                                                 "per link",
        "rms_tip_deflection_m": "RMS of u_i(l_i) over the run (m), per link",
    }


METRIC_FIELDS = metric_fields(2.0)
"""Per-run metrics of `run_metrics` (default window, after 2 s), each a list of two
numbers, and what they mean."""


def _max_abs(values):
    """max |values|, NaN for an empty window (a run shorter than the window's start)."""
    return float(np.abs(values).max()) if values.size else float("nan")


def run_metrics(response, params=None, band=0.01, after=2.0):
    """Tracking, torque and vibration metrics of a closed-loop run.

    Parameters
    ----------
    response : control.TimeResponseData
        From `tlfmctl.simulate`, with outputs ``theta, theta_d, tau, tip``.
    params : TLFMParams, optional
        The arm whose torque limits are reported; default the rig's.
    band : float
        Settling band on the joint error (rad), positive.
    after : float
        Start of the "after" window (s), non-negative; it names the window's keys.

    Returns
    -------
    dict
        The fields of `metric_fields(after)`, each a list of two floats (NaN for a window
        the run does not reach).

    Examples
    --------
    >>> from tlfmctl import simulate
    >>> m = run_metrics(simulate(T=2.5))
    >>> sorted(m)[:2], len(m["settling_time_s"])
    (['max_abs_error_after_2s_rad', 'max_abs_tip_deflection_after_2s_m'], 2)
    """
    params = TLFMParams() if params is None else params
    check_instance("params", params, TLFMParams)
    band = check_positive("band", band, "rad")
    after = check_real("after", after)
    if after < 0:
        raise ValueError(f"after must be non-negative (s), got {after!r}")
    missing = [name for name in ("theta[0]", "theta_d[0]", "tau[0]", "tip[0]")
               if name not in response.output_labels]
    if missing:
        raise ValueError(f"response must have the outputs of tlfmctl.simulate; it lacks "
                         f"{missing}")
    fields = metric_fields(after)
    error_key, tip_key = [k for k in fields if "_after_" in k and "20ms" not in k]
    t = np.asarray(response.time)
    dt = np.diff(t, prepend=t[0])
    late = t >= after
    out = {key: [] for key in fields}
    for i in range(2):
        e = np.asarray(response.outputs[f"theta[{i}]"] - response.outputs[f"theta_d[{i}]"])
        outside = np.nonzero(np.abs(e) >= band)[0]
        out["settling_time_s"].append(float(t[outside[-1]]) if outside.size else 0.0)
        out[error_key].append(_max_abs(e[late]))
        tau = np.asarray(response.outputs[f"tau[{i}]"])
        out["torque_min_Nm"].append(float(tau.min()))
        out["torque_max_Nm"].append(float(tau.max()))
        out["rms_torque_Nm"].append(float(np.sqrt(np.mean(tau**2))))
        out["max_abs_torque_after_20ms_Nm"].append(_max_abs(tau[t >= 0.02]))
        limit = params.torque_limit[i]
        out["torque_limit_Nm"].append(float(limit))
        out["time_over_torque_limit_s"].append(float(np.sum(dt[np.abs(tau) > limit])))
        tip = np.asarray(response.outputs[f"tip[{i}]"])
        out[tip_key].append(_max_abs(tip[late]))
        out["rms_tip_deflection_m"].append(float(np.sqrt(np.mean(tip**2))))
    return out


def reference_moves(references, tolerance=1e-12):
    """Where a reference moves: True at each sample at which any row of `references`,
    shape (joints, samples), differs from the sample before by more than `tolerance`.

    Examples
    --------
    >>> reference_moves([[0.0, 0.0, 1.0, 1.0], [0.0, 0.0, 0.0, 2.0]]).tolist()
    [False, False, True, True]
    """
    ref = np.atleast_2d(np.asarray(references, dtype=float))
    out = np.zeros(ref.shape[1], dtype=bool)
    out[1:] = np.any(np.abs(np.diff(ref, axis=1)) > tolerance, axis=0)
    return out


def step_settling(response, tolerance=math.radians(0.5)):
    """How long the joints take to settle after each step of a stepped reference (s).

    A step is where either joint's reference starts to move; joint i has settled after
    it once abs(theta_i - final_i) <= `tolerance` until the next step, final_i its reference
    just before that next step (or the run's end).

    Returns
    -------
    list of (float, list of float)
        (step time, [settling time of joint 0, joint 1]); a joint that never settles
        before the next step gets the whole interval.

    Examples
    --------
    >>> import control as ct
    >>> t = np.arange(0.0, 4.0, 0.01)
    >>> ref = np.where(t >= 1.0, 0.1, 0.0)
    >>> theta = np.where(t >= 1.5, 0.1, 0.0)
    >>> r = ct.TimeResponseData(t, np.array([theta, theta, ref, ref]),
    ...     output_labels=["theta[0]", "theta[1]", "theta_d[0]", "theta_d[1]"],
    ...     issiso=False)
    >>> step_settling(r)
    [(1.0, [0.5, 0.5])]
    """
    tolerance = check_positive("tolerance", tolerance, "rad")
    labels = list(response.output_labels)
    missing = [s for s in ("theta[0]", "theta_d[0]") if s not in labels]
    if missing:
        raise ValueError(f"response lacks the outputs {missing}")
    t = np.asarray(response.time)
    ref = np.array([response.outputs[labels.index(f"theta_d[{i}]")] for i in range(2)])
    theta = np.array([response.outputs[labels.index(f"theta[{i}]")] for i in range(2)])
    moving = reference_moves(ref)
    starts = np.nonzero(moving & ~np.r_[False, moving[:-1]])[0]
    out = []
    for k, s0 in enumerate(starts):
        s1 = starts[k + 1] if k + 1 < len(starts) else len(t)
        times = []
        for i in range(2):
            off = np.nonzero(np.abs(theta[i, s0:s1] - ref[i, s1 - 1]) > tolerance)[0]
            settled = s0 if not len(off) else min(s0 + off[-1] + 1, s1 - 1)
            times.append(round(float(t[settled] - t[s0]), 6))
        out.append((round(float(t[s0]), 6), times))
    return out


STEADY_WINDOW = 0.5
"""`step_metrics`' steady error is the mean error over the run's last this-many seconds."""


def step_metrics(response, params, joint=0, at=0.0):
    """What a lab measures of a joint's step response: its rise time (10 to 90 %) and
    overshoot (%) from `control.step_info` on theta_joint - theta_joint(at) against the
    reference's step, the largest tip deflection of each link as the angle it makes at the
    hub (u_i(l_i) / l_i, deg: what the rig's strain gauges read), and the steady error
    (deg: the mean of theta_joint - theta_d over the last `STEADY_WINDOW` s).

    Parameters
    ----------
    response : control.TimeResponseData
        A run with ``theta``, ``theta_d`` and ``tip`` outputs whose reference of `joint`
        steps at `at` and holds.
    params : TLFMParams
        The plant's parameters (its link lengths).
    joint : {0, 1}
    at : float
        The step's time (s).

    Returns
    -------
    dict
        ``rise_time_s``, ``overshoot_pct``, ``max_tip_deflection_deg`` (per link),
        ``steady_error_deg``.

    Examples
    --------
    >>> import control as ct
    >>> t = np.linspace(0.0, 5.0, 501)
    >>> theta = np.where(t >= 0.01, 0.2 * (1 - np.exp(-2 * (t - 0.01))), 0.0)
    >>> ref = np.where(t >= 0.01, 0.2, 0.0)
    >>> r = ct.TimeResponseData(t, np.array([theta, 0 * t, ref, 0 * t, 0 * t, 0 * t]),
    ...     output_labels=["theta[0]", "theta[1]", "theta_d[0]", "theta_d[1]", "tip[0]",
    ...                    "tip[1]"], issiso=False)
    >>> m = step_metrics(r, TLFMParams(), at=0.01)
    >>> round(m["rise_time_s"], 2), m["overshoot_pct"]      # ln 9 / 2 = 1.10
    (1.1, 0.0)
    """
    check_instance("params", params, TLFMParams)
    if joint not in (0, 1):
        raise ValueError(f"joint must be 0 or 1, got {joint!r}")
    at = check_real("at", at)
    labels = list(response.output_labels)
    missing = [s for s in (f"theta[{joint}]", f"theta_d[{joint}]", "tip[0]", "tip[1]")
               if s not in labels]
    if missing:
        raise ValueError(f"response lacks the outputs {missing}")
    t = np.asarray(response.time)

    def sig(name):
        return np.asarray(response.outputs[labels.index(name)])

    k0 = int(np.searchsorted(t, at))
    if not 0 < k0 < len(t) - 2 or t[-1] - at <= STEADY_WINDOW:
        raise ValueError(f"at must lie in the run ({t[0]:g} to {t[-1]:g} s) with more "
                         f"than {STEADY_WINDOW} s after it and a sample before, got {at!r}")
    theta, ref = sig(f"theta[{joint}]"), sig(f"theta_d[{joint}]")
    before, size = theta[k0 - 1], float(ref[-1] - ref[k0 - 1])
    if size == 0.0:
        raise ValueError(f"the reference of joint {joint} does not step at {at:g} s")
    info = ct.step_info(theta[k0:] - before, t[k0:] - at, final_output=size)
    last = t >= t[-1] - STEADY_WINDOW
    lengths = params.link_length
    return {"rise_time_s": float(info["RiseTime"]),
            "overshoot_pct": float(info["Overshoot"]),
            "max_tip_deflection_deg": [float(np.degrees(np.abs(sig(f"tip[{i}]")).max()
                                                        / lengths[i])) for i in range(2)],
            "steady_error_deg": float(np.degrees(np.mean(theta[last] - ref[last])))}
