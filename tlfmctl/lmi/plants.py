"""The arguments of a design read and checked: plants as (A, B), matrices, positive numbers,
sample times, iteration caps, initial states and input bounds."""

from __future__ import annotations

import control as ct
import numpy as np

from ..params import check_array, check_count, check_real


def plant_matrices(system, index=None):
    """(A, B) of a `control.StateSpace` or an (A, B) pair, checked: finite, A square, B
    with as many rows as A. `index` names the plant in a list in the messages.

    Examples
    --------
    >>> a, b = plant_matrices(([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]]))
    >>> a.shape, b.shape
    ((2, 2), (2, 1))
    """
    where = "" if index is None else f"[{index}]"
    if isinstance(system, ct.StateSpace):
        a, b = system.A, system.B
    else:
        try:
            a, b = system
        except (TypeError, ValueError):
            raise ValueError(f"systems{where} must be a StateSpace or an (A, B) pair, got "
                             f"{type(system).__name__}") from None
    a = check_matrix(f"A{where}", a)
    if a.shape[0] != a.shape[1]:
        raise ValueError(f"A{where} must be square, got shape {a.shape}")
    b = check_matrix(f"B{where}", b)
    if b.shape[0] != a.shape[0]:
        raise ValueError(f"B{where} must have {a.shape[0]} rows like A, got shape {b.shape}")
    return a, b


def check_matrix(name, value, shape=None):
    array = np.asarray(value, dtype=float)
    if array.ndim != 2 or (shape is not None and array.shape != shape):
        want = "a 2-D array" if shape is None else f"shape {shape}"
        raise ValueError(f"{name} must be {want}, got shape {array.shape}")
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name} must be finite, it holds NaN or inf")
    return array


def check_positive(name, value, *, allow_zero=False):
    number = check_real(name, value)
    if number < 0 or (number == 0 and not allow_zero):
        raise ValueError(f"{name} must be {'non-negative' if allow_zero else 'positive'}, "
                         f"got {value!r}")
    return number


def check_sample_time(dt):
    if dt is None:
        return None
    dt = check_real("dt", dt)
    if dt <= 0:
        raise ValueError(f"dt must be positive (s), got {dt!r}; None is continuous time")
    return dt


def check_iterations(max_iterations):
    return check_count("max_iterations", max_iterations)


def check_initial_states(initial_states, n):
    x0 = np.atleast_2d(check_array("initial_states", initial_states))
    if x0.ndim != 2 or x0.shape[1] != n or x0.shape[0] == 0:
        raise ValueError(f"initial_states must have shape (k, {n}) (one initial state a "
                         f"row), got shape {np.shape(initial_states)}")
    return x0


def check_input_bound(input_bound, m):
    bound = np.broadcast_to(check_array("input_bound", input_bound), (m,)) \
        if np.ndim(input_bound) == 0 else check_array("input_bound", input_bound, (m,))
    if np.any(bound <= 0):
        raise ValueError(f"input_bound must be positive, got {input_bound!r}")
    return np.array(bound, dtype=float)
