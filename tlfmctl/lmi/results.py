"""What a design returns: `GainResult`, `LMIResult`, `HinfResult`."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


# -- results ------------------------------------------------------------------------------

@dataclass(kw_only=True)
class GainResult:
    """A state-feedback gain u = -gain x and what is known about it.

    Attributes
    ----------
    gain : ndarray
    solver : str
        What computed it ("control.place", "control.lqr", "clarabel", ...).
    solve_time : float
        Wall time of the computation (s).
    closed_loop_poles : ndarray
        Poles of A - B gain, recomputed here.
    variables : dict of str to ndarray
        Other matrices of the design (a Riccati solution, LMI variables, ...).
    design : str
        What was asked, in words.
    """

    gain: np.ndarray
    solver: str
    solve_time: float
    closed_loop_poles: np.ndarray = field(default_factory=lambda: np.zeros(0))
    variables: dict = field(default_factory=dict)
    design: str = ""

    def __repr__(self):
        return (f"{type(self).__name__}({self.design}: solver={self.solver!r}, "
                f"solve_time={self.solve_time * 1e3:.1f} ms, gain shape={self.gain.shape})")


@dataclass(kw_only=True)
class LMIResult(GainResult):
    """A gain from an LMI design, with what was checked about it.

    Attributes
    ----------
    gain : ndarray
        lambda of eq. (27) or k of eq. (38).
    status : str
        The solver's status ("Solved", "AlmostSolved", "optimal").
    solver : str
    iterations : int
    solve_time : float
        Wall time of the solve (s).
    objective : float or None
    variables : dict of str to ndarray
        Values of the LMI variables (X, Y or P, S, ...).
    lmi_max_eigenvalues : dict of str to float
        For every strict LMI F < 0, the largest eigenvalue of F at the returned point,
        recomputed here: negative means satisfied strictly.
    lmi_relative_margins : dict of str to float
        -lambda_max(F) / ||F||_2 of each: how deep inside the LMI the point is, relative
        to the LMI's size (0 on its boundary, 1 at most).
    closed_loop_poles : ndarray
        Poles of A - B gain (eq. 26 or eq. 39); for a robust design, shape
        (n_systems, n_states).
    design : str
        What was asked, in words.
    """

    status: str
    iterations: int
    objective: float | None
    lmi_max_eigenvalues: dict = field(default_factory=dict)
    lmi_relative_margins: dict = field(default_factory=dict)

    @property
    def margin(self):
        """The verified margin: the least `lmi_relative_margins` entry, -lambda_max(F) /
        ||F||_2 over the strict LMIs F (positive: every one holds strictly; the factor by
        which the least satisfied F may be perturbed, relative to its size, before it
        fails)."""
        if not self.lmi_relative_margins:
            return float("nan")
        return min(self.lmi_relative_margins.values())

    def __repr__(self):
        return (f"LMIResult({self.design}: status={self.status!r}, solver={self.solver!r}, "
                f"iterations={self.iterations}, solve_time={self.solve_time * 1e3:.1f} ms, "
                f"margin={self.margin:.3g}, gain shape={self.gain.shape})")


@dataclass(kw_only=True)
class HinfResult(LMIResult):
    """An H-infinity state-feedback gain and its bound.

    Attributes
    ----------
    gamma : float
        The verified bound: the LMI of the bounded real lemma holds at the returned point
        with this gamma, so ||T_zw||_inf < gamma.
    closed_loop_norm : float
        ||T_zw||_inf of the closed loop with the returned gain, computed independently
        by a frequency sweep refined at its peak.
    """

    gamma: float
    closed_loop_norm: float
