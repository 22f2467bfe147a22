"""Check functions for the teaching notebook (``notebooks/04_coursework.ipynb``).

Each check compares a student's answer with what the toolbox computes, prints a short
verdict that says what is wrong when it is, and returns True or False. An answer left as
None is "not answered yet", never an error, so the notebook runs top to bottom unfilled.
"""

from __future__ import annotations

import numpy as np

from .analysis import controllability, state_feedback_margins
from .perturbation import epsilon, fast_matrices

__all__ = ["check_epsilon", "check_weakest_mode", "check_pole_placement",
           "check_decay_design", "check_phase_margin"]


def _verdict(ok, good, bad):
    print(("correct: " + good) if ok else ("not yet: " + bad))
    return bool(ok)


def _missing(answer):
    if answer is None:
        print("not answered yet: replace None with your answer")
        return True
    return False


def check_epsilon(arm, answer):
    """Is `answer` the perturbation parameter epsilon of `arm` (to 0.1 %)?

    Examples
    --------
    >>> from tlfmctl import TLFM
    >>> check_epsilon(TLFM(), None)
    not answered yet: replace None with your answer
    False
    """
    if _missing(answer):
        return False
    true = epsilon(arm)
    ok = np.isclose(float(answer), true, rtol=1e-3)
    return _verdict(ok, f"epsilon = {true:.5g} (1/epsilon = {1 / true:.4g} N/m)",
                    f"{float(answer):.5g} is off; 1/epsilon is the smallest diagonal entry "
                    "of K_2 = diag(omega_ij^2 m_i)")


def check_weakest_mode(arm, theta2, answer_hz):
    """Is `answer_hz` the frequency (Hz, real time) of the fast subsystem's least
    controllable mode by the PBH test (to 0.5 %)?

    Examples
    --------
    >>> from tlfmctl import TLFM
    >>> check_weakest_mode(TLFM(), 0.0, 61.14)
    correct: the weakest mode is at 61.14 Hz
    True
    """
    if _missing(answer_hz):
        return False
    a, b = fast_matrices(arm, theta2, timescale="real")
    res = controllability(a, b)
    true = abs(res.eigenvalues[res.weakest]) / (2 * np.pi)
    ok = np.isclose(float(answer_hz), true, rtol=5e-3)
    return _verdict(ok, f"the weakest mode is at {true:.2f} Hz",
                    f"{float(answer_hz):.3g} Hz is not the mode with the smallest PBH value")


def check_pole_placement(A, B, k, target_poles):
    """Does u = -k x put the poles of A - B k at `target_poles` (to 1e-6 relative)?

    Examples
    --------
    >>> check_pole_placement([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]], [[2.0, 3.0]], [-1, -2])
    correct: the closed-loop poles are where you asked
    True
    """
    if _missing(k):
        return False
    k = np.asarray(k, dtype=float)
    if k.shape != (np.shape(B)[1], np.shape(A)[0]):
        return _verdict(False, "", f"k must have shape {(np.shape(B)[1], np.shape(A)[0])}, "
                        f"got {k.shape}")
    poles = np.linalg.eigvals(np.asarray(A) - np.asarray(B) @ k)
    want = np.asarray(target_poles, dtype=complex)
    missing = [p for p in want if np.min(np.abs(poles - p)) > 1e-6 * max(1, abs(p))]
    return _verdict(not missing, "the closed-loop poles are where you asked",
                    f"{len(missing)} target pole(s) not reached, e.g. {missing[:1]}")


def check_decay_design(A, B, k, decay):
    """Do all poles of A - B k have real part below -decay?

    Examples
    --------
    >>> check_decay_design([[0.0]], [[1.0]], [[0.1]], 0.5)
    not yet: the slowest pole has real part -0.1, not below -0.5
    False
    """
    if _missing(k):
        return False
    poles = np.linalg.eigvals(np.asarray(A) - np.asarray(B) @ np.asarray(k, dtype=float))
    worst = poles.real.max()
    return _verdict(worst < -decay, f"slowest pole real part {worst:.4g} < -{decay}",
                    f"the slowest pole has real part {worst:.4g}, not below -{decay}")


def check_phase_margin(system, k, channel, answer_deg):
    """Is `answer_deg` the classical phase margin (deg) of `channel` of the loop u = -k x
    (to 2 deg)?

    Examples
    --------
    >>> check_phase_margin(([[-1.0]], [[1.0]]), [[3.0]], 0, 109.5)
    correct: phase margin 109.5 deg
    True
    """
    if _missing(answer_deg):
        return False
    true = state_feedback_margins(system, k).phase_margin[channel]
    ok = np.isclose(float(answer_deg), true, atol=2.0)
    return _verdict(ok, f"phase margin {true:.1f} deg",
                    f"{float(answer_deg):.4g} deg; read 180 + the phase where |L| crosses 1")
