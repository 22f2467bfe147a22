"""Baselines with the designs' call shape: pole placement and LQR."""

from __future__ import annotations

import time
import warnings

import control as ct
import numpy as np

from ..params import check_real
from .plants import check_matrix, plant_matrices
from .results import GainResult


# -- baselines with the same call shape ----------------------------------------------------

def place_gain(A, B, poles):
    """Fast-subsystem baseline: k from `control.place`, so that eig(A - B k) = poles.

    Returns
    -------
    GainResult
        ``closed_loop_poles`` recomputed.

    Examples
    --------
    >>> A = np.array([[0.0, 1.0], [-1.0, 0.0]])
    >>> B = np.array([[0.0], [1.0]])
    >>> np.sort(place_gain(A, B, [-1, -2]).closed_loop_poles.real).round(6)
    array([-2., -1.])
    """
    a, b = plant_matrices((A, B))
    poles = np.asarray(poles, dtype=complex).ravel()
    if poles.size != a.shape[0]:
        raise ValueError(f"poles must have {a.shape[0]} entries, got {poles.size}")
    start = time.perf_counter()
    k = np.asarray(ct.place(a, b, poles))
    elapsed = time.perf_counter() - start
    return GainResult(gain=k, solver="control.place", solve_time=elapsed,
                      closed_loop_poles=np.linalg.eigvals(a - b @ k), design="pole placement")


def lqr_gain(A, B, Q=None, R=None, *, dt=None):
    """Fast-subsystem baseline: k from `control.lqr` (identity weights by default), or
    with ``dt`` (the sample time of a discrete-time (A, B)) from `control.dlqr`.

    Returns
    -------
    GainResult
        The Riccati solution is in ``variables["X"]``.

    Examples
    --------
    >>> A = np.array([[0.0, 1.0], [0.0, 0.0]])
    >>> B = np.array([[0.0], [1.0]])
    >>> lqr_gain(A, B).gain.round(3)  # k = [1, sqrt(3)] for identity weights
    array([[1.   , 1.732]])
    """
    a, b = plant_matrices((A, B))
    q = np.eye(a.shape[0]) if Q is None else check_matrix("Q", Q, a.shape)
    r = np.eye(b.shape[1]) if R is None else check_matrix("R", R, (b.shape[1],) * 2)
    if dt is not None:
        dt = check_real("dt", dt)
        if dt <= 0:
            raise ValueError(f"dt must be a positive sample time (s), got {dt!r}")
    start = time.perf_counter()
    k, x, poles = (ct.lqr if dt is None else ct.dlqr)(a, b, q, r)
    elapsed = time.perf_counter() - start
    return GainResult(gain=np.asarray(k), solver="control.lqr" if dt is None else "control.dlqr",
                      solve_time=elapsed,
                      variables={"X": np.asarray(x)},
                      closed_loop_poles=np.linalg.eigvals(a - b @ np.asarray(k)), design="LQR")


def pole_placement(A, B, poles):
    """Deprecated alias of `place_gain` (0.1 name; removed in 0.3).

    Examples
    --------
    >>> import warnings
    >>> with warnings.catch_warnings(record=True):
    ...     res = pole_placement([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]], [-1, -2])
    >>> res.solver
    'control.place'
    """
    warnings.warn("tlfmctl.lmi.pole_placement is deprecated: use tlfmctl.lmi.place_gain",
                  DeprecationWarning, stacklevel=2)
    return place_gain(A, B, poles)


def lqr(A, B, Q=None, R=None):
    """Deprecated alias of `lqr_gain` (0.1 name, which shadowed `control.lqr` with another
    signature and return; removed in 0.3).

    Examples
    --------
    >>> import warnings
    >>> with warnings.catch_warnings(record=True):
    ...     res = lqr([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]])
    >>> res.solver
    'control.lqr'
    """
    warnings.warn("tlfmctl.lmi.lqr is deprecated: use tlfmctl.lmi.lqr_gain (control.lqr "
                  "returns (K, S, E); this returns a GainResult)", DeprecationWarning,
                  stacklevel=2)
    return lqr_gain(A, B, Q, R)
