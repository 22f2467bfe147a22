"""Metrics of a closed-loop run: tracking, settling, tip vibration and torque
(`run_metrics`), and the steps of a logged reference (`reference_moves`, `step_settling`)."""

from __future__ import annotations

import math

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
