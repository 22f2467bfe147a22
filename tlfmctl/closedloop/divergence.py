"""The watch over a run: `SimulationDiverged`, and the limits past which a run is
stopped and told when and where."""

from __future__ import annotations

import numpy as np

from ..model import SMALL_DEFLECTION_RANGE


class SimulationDiverged(RuntimeError):
    """A closed-loop run left the model's range or the integrator failed.

    Attributes
    ----------
    time : float
        When (s).
    signal : str
        Which signal went out of range (or "integrator").
    """

    def __init__(self, message, time, signal):
        super().__init__(message)
        self.time = time
        self.signal = signal

    def __reduce__(self):
        # errors cross process boundaries (a diverged member of a batch run in a worker):
        # rebuilt from all three arguments, not from ``args`` (the message alone)
        return type(self), (str(self), self.time, self.signal)


class DivergenceWatch:
    """Terminal event of solve_ivp: zero when the first signal leaves its range.

    Ranges (`DIVERGENCE_LIMITS`): joint angles within 2 pi rad, joint rates within
    100 rad/s, tip deflections within `tlfmctl.model.SMALL_DEFLECTION_RANGE` of the
    link length (beyond which the small-deflection model means nothing). Records the
    earliest time and signal seen out of range.
    """

    terminal = True
    direction = -1

    def __init__(self, arm):
        n = arm.n_dof
        self._tip = np.hstack([arm.tip_matrix, np.zeros((2, n))])
        self._index = np.r_[0:2, n:n + 2]
        self._limits = np.concatenate([[DIVERGENCE_LIMITS["theta"]] * 2,
                                       [DIVERGENCE_LIMITS["dtheta"]] * 2,
                                       SMALL_DEFLECTION_RANGE
                                       * np.asarray(arm.params.link_length)])
        self.names = ["theta[0]", "theta[1]", "dtheta[0]", "dtheta[1]", "tip[0]", "tip[1]"]
        self.time = None
        self.signal = None
        self.last_time = 0.0

    def __call__(self, t, x):
        self.last_time = t
        values = np.concatenate([x[self._index], self._tip @ x[:self._tip.shape[1]]])
        ratio = np.abs(values) / self._limits
        if not np.all(np.isfinite(ratio)):
            ratio = np.where(np.isfinite(ratio), ratio, np.inf)
        worst = int(np.argmax(ratio))
        margin = 1.0 - ratio[worst]
        if margin <= 0 and (self.time is None or t < self.time):
            self.time, self.signal = float(t), self.names[worst]
        return margin if np.isfinite(margin) else -1.0


def out_of_range(what, t, signal):
    """The `SimulationDiverged` of a run whose `signal` left its range at `t`."""
    return SimulationDiverged(
        f"{what} diverged at t = {t:.4f} s: {signal} left its range (|theta| < 2 pi rad, "
        f"|dtheta| < 100 rad/s, |tip| < {SMALL_DEFLECTION_RANGE:g} l)", t, signal)


DIVERGENCE_LIMITS = {"theta": 2 * np.pi, "dtheta": 100.0}
"""Where `simulate` calls a run diverged: the largest abs(theta_i) (rad) and abs(theta_i')
(rad/s); the tip deflections are held to `tlfmctl.model.SMALL_DEFLECTION_RANGE` x the link
length."""
