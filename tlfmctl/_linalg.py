"""The LAPACK calls of the inner loops, without the per-call checks around them.

`numpy.linalg.solve`, `numpy.linalg.eigvals` and scipy's `lu_factor` / `lu_solve` spend
most of their time on a small matrix checking and converting their arguments, and the
engine and the steppers call them hundreds of thousands of times on float64 arrays they
built themselves. The functions here make the same LAPACK calls, in the same order and
with the same arguments, as those do (numpy's own gufuncs; scipy's ``getrf`` and
``getrs``), so their results are the same bit for bit (tests/test_linalg.py holds them
to it); they only skip the checks. They take finite float64 arrays and do not check
that: the callers do (the engine's divergence watch, the refinement's stability test).
One is not a library's: `lyapunov_pairs`, the sampled-loop refinement's Lyapunov
equations, a loop's two from one Schur form (scipy's ``gees`` and ``trsyl``) for a stack
of loops at once, equal to scipy's one-at-a-time solutions to round-off.
"""

from __future__ import annotations

import warnings

import numpy as np
from numpy.linalg import LinAlgError
from scipy.linalg import LinAlgWarning, get_lapack_funcs

try:                                        # numpy's own gufuncs behind numpy.linalg
    from numpy.linalg import _umath_linalg as _gufuncs
except ImportError:                         # pragma: no cover - another numpy layout
    _gufuncs = None

__all__ = ["solve", "lu_factor", "lu_solve", "eigvals", "lyapunov_pairs"]

_GEES, _GETRF, _GETRS = get_lapack_funcs(("gees", "getrf", "getrs"), (np.zeros((1, 1)),))
_TRSYL, = get_lapack_funcs(("trsyl",), (np.zeros((1, 1)), np.zeros((1, 1))))
_ZGEES, _ZTRSYL = get_lapack_funcs(("gees", "trsyl"), (np.zeros((1, 1), dtype=complex),))
_LWORK = {}
"""gees's optimal workspace by order (and kind), as `scipy.linalg.schur` asks it on
every call."""


def _no_sort(x, y=None):
    return None


def solve(a, b):
    """`numpy.linalg.solve(a, b)` for float64 a (..., n, n) and b (n,) or (..., n, k):
    the same gufunc (LAPACK gesv). A singular member gives NaN and sets the invalid flag
    (numpy's errstate decides what that does) instead of raising."""
    if _gufuncs is None:                    # pragma: no cover
        return np.linalg.solve(a, b)
    if b.ndim == 1:
        return _gufuncs.solve1(a, b, signature="dd->d")
    return _gufuncs.solve(a, b, signature="dd->d")


def lu_factor(a):
    """`scipy.linalg.lu_factor(a)` of a float64 matrix: LAPACK getrf, a left as it is.
    An exactly singular matrix warns, as scipy does (the solves then give inf or NaN,
    which the drivers' divergence watch reports)."""
    lu, piv, info = _GETRF(a, overwrite_a=False)
    if info > 0:
        warnings.warn(f"Diagonal number {info} is exactly zero. Singular matrix.",
                      LinAlgWarning, stacklevel=2)
    return lu, piv


def lu_solve(factors, b):
    """`scipy.linalg.lu_solve(factors, b)`: LAPACK getrs, b left as it is."""
    lu, piv = factors
    x, info = _GETRS(lu, piv, b, trans=0, overwrite_b=False)
    if info != 0:                           # pragma: no cover - a bug of ours
        raise ValueError(f"getrs: illegal value in argument {-info}")
    return x


def eigvals(a):
    """`numpy.linalg.eigvals(a)` of a float64 (or complex128) stack (..., n, n), always
    complex (numpy drops a zero imaginary part; `abs` of either is the same)."""
    if _gufuncs is None:                    # pragma: no cover
        return np.linalg.eigvals(a)
    return _gufuncs.eigvals(a, signature="D->D" if np.iscomplexobj(a) else "d->D")


def _inv(a):
    if _gufuncs is None:                    # pragma: no cover
        return np.linalg.inv(a)
    return _gufuncs.inv(a, signature="D->D" if np.iscomplexobj(a) else "d->d")


def _schur(a):
    """`scipy.linalg.schur(a, output="real")` of a float64 matrix (of a complex128 one:
    its complex Schur form, as scipy gives it for complex input), and the real parts of
    a's eigenvalues, which LAPACK's gees returns with it: (T, Z, Re lambda)."""
    n, gees = a.shape[0], _ZGEES if np.iscomplexobj(a) else _GEES
    lwork = _LWORK.get((n, gees.typecode))
    if lwork is None:
        lwork = _LWORK[n, gees.typecode] = gees(_no_sort, a, lwork=-1)[-2][0].real.astype(
            np.int_)
    result = gees(_no_sort, a, lwork=lwork, overwrite_a=False, sort_t=0)
    info = result[-1]
    if info < 0:                            # pragma: no cover - a bug of ours
        raise ValueError(f"illegal value in {-info}-th argument of internal gees")
    if info > 0:
        raise LinAlgError("Schur form not found. Possibly ill-conditioned.")
    return result[0], result[-3], result[2].real


def _trsyl(r, f, trana, tranb):
    """Y of op(R) Y + Y op(R) = F for a (quasi-)triangular R (LAPACK ?trsyl), scaled."""
    if np.iscomplexobj(r) or np.iscomplexobj(f):
        y, scale, info = _ZTRSYL(r, r, f.astype(complex), trana=trana, tranb=tranb)
    else:
        y, scale, info = _TRSYL(r, r, f, trana=trana.replace("C", "T"),
                                tranb=tranb.replace("C", "T"))
    if info < 0:                            # pragma: no cover - a bug of ours
        raise ValueError(f"?TRSYL exited with illegal value in argument {-info}")
    if info == 1:
        warnings.warn('Input "a" has an eigenvalue pair whose sum is very close to or '
                      "exactly zero. The solution is obtained via perturbing the "
                      "coefficients.", RuntimeWarning, stacklevel=3)
    return y * scale


def lyapunov_pairs(a, q, w, discrete, stable=False):
    """Both Lyapunov solutions of each loop of a stack, from one Schur form a loop.

    For a (L, n, n) and Hermitian q, w (L, n, n): P and G of A^H P A - P + Q = 0 and
    A G A^H - G + W = 0 (`discrete`), or of A^H P + P A + Q = 0 and A G + G A^H + W = 0,
    a quadratic cost's value matrix and Gramian. P's equation is G's with A^H for A, so
    one Schur form S = U R U^H serves both (Bartels-Stewart, LAPACK ?trsyl on R and on
    R^H): S = A in continuous time, S = (A + I)^-1 (A - I) in discrete time (the bilinear
    transformation `scipy.linalg.solve_discrete_lyapunov` uses from n = 10, with the same
    right-hand sides). Everything but the Schur forms and the triangular solves runs on
    the whole stack at once. The solutions are scipy's one-at-a-time ones to round-off,
    not bit for bit (tests/test_linalg.py). Returns (P, G), each (L, n, n).

    With `stable`, None as soon as a loop is not stable (a discrete one with an
    eigenvalue on or outside the unit circle, a continuous one on or right of the
    imaginary axis): both are an eigenvalue of S with a real part >= 0 (the bilinear
    map takes |z| < 1 to Re < 0), and LAPACK gives S's eigenvalues with its Schur form,
    so the check costs no eigenvalue solve of its own."""
    if discrete:
        eye = np.eye(a.shape[-1])
        try:
            inv = _inv(a + eye)
        except LinAlgError:                 # an eigenvalue at -1: on the unit circle
            if stable:
                return None
            raise
        inv_h = inv.conj().swapaxes(-1, -2)
        s = inv @ (a - eye)
        minus_q, minus_w = -2 * (inv_h @ q @ inv), -2 * (inv @ w @ inv_h)
    else:
        s, minus_q, minus_w = a, -q, -w
    if stable and not np.isfinite(s).all():  # (A + I) near singular: |z| = 1 about
        return None
    complex_ = np.iscomplexobj(s) or np.iscomplexobj(minus_q) or np.iscomplexobj(minus_w)
    r = np.empty(s.shape, dtype=complex if complex_ else float)
    u = np.empty_like(r)
    for i in range(s.shape[0]):
        r[i], u[i], real = _schur(s[i].astype(r.dtype, copy=False))
        if stable and not real.max() < 0:
            return None
    u_h = u.conj().swapaxes(-1, -2)
    f_p, f_g = u_h @ minus_q @ u, u_h @ minus_w @ u
    p, g = np.empty_like(r), np.empty_like(r)
    for i in range(s.shape[0]):
        p[i] = _trsyl(r[i], f_p[i], "C", "N")
        g[i] = _trsyl(r[i], f_g[i], "N", "C")
    return u @ p @ u_h, u @ g @ u_h
