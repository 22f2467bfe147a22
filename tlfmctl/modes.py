"""Beam math: clamped-mass Euler-Bernoulli modes of each link and their modal integrals.

Each link is a clamped Euler-Bernoulli beam whose tip carries the rest of the arm as a rigid
load (De Luca & Siciliano 1991). This module solves the frequency equation of such a beam,
builds the mode shapes phi_ij(x) normalised to the link mass, and integrates the quantities
the dynamics needs (tip value and slope, int rho phi dx, int rho x phi dx, modal mass and
stiffness). It knows nothing of joints or control; `tlfmctl.model` assembles the arm.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

from .params import TLFMParams, check_instance

__all__ = ["LinkModes", "MAX_MODES", "clamped_mass_roots", "clamped_mass_modes",
           "mode_projection", "tip_loads", "arm_modes"]

MAX_MODES = 6
"""Most modes per link. Beyond it the hyperbolic terms of the shapes (~e^{beta l}, beta l
~ 20) cost more digits than the modal integrals can spare."""

_QUADRATURE_POINTS = 96  # Gauss-Legendre: exact to round-off for beta l up to ~20.


@dataclass(frozen=True)
class LinkModes:
    """The first n clamped-mass modes of one link.

    Attributes
    ----------
    length, density, rigidity : float
        l (m), rho (kg/m), EI (N m^2) of the link.
    tip_mass, tip_inertia : float
        M_L (kg) and J_L (kg m^2) of the rigid load at the tip.
    beta : ndarray, shape (n,)
        Wave numbers beta_j (1/m), ascending.
    omega : ndarray, shape (n,)
        Clamped-mass natural frequencies omega_j = beta_j^2 sqrt(EI / rho) (rad/s).
    coefficients : ndarray, shape (n, 2)
        (C1, C2) of phi_j = C1 (sin bx - sinh bx) + C2 (cos bx - cosh bx).
    tip_value, tip_slope : ndarray, shape (n,)
        phi_j(l) and phi_j'(l).
    integral, moment : ndarray, shape (n,)
        int_0^l rho phi_j dx (kg) and int_0^l rho x phi_j dx (kg m).
    mass : ndarray, shape (n, n)
        int_0^l rho phi_j phi_k dx, the bare beam's share of the modal mass (kg).
    stiffness : ndarray, shape (n, n)
        int_0^l EI phi_j'' phi_k'' dx (N/m); equals omega_j^2 m delta_jk for exact modes.
    """

    length: float
    density: float
    rigidity: float
    tip_mass: float
    tip_inertia: float
    beta: np.ndarray
    omega: np.ndarray
    coefficients: np.ndarray
    tip_value: np.ndarray
    tip_slope: np.ndarray
    integral: np.ndarray
    moment: np.ndarray
    mass: np.ndarray
    stiffness: np.ndarray

    @property
    def n_modes(self):
        """Number of modes."""
        return self.beta.size

    @property
    def link_mass(self):
        """m = rho l, the normalisation mass (kg)."""
        return self.density * self.length

    @property
    def generalized_mass(self):
        """Modal mass with the tip load, int rho phi phi + M_L phi phi + J_L phi' phi' (kg).

        Equals ``link_mass * I`` by construction of the normalisation.
        """
        return (self.mass + self.tip_mass * np.outer(self.tip_value, self.tip_value)
                + self.tip_inertia * np.outer(self.tip_slope, self.tip_slope))

    def shape(self, x, derivative=0):
        """Mode shapes or their derivatives at positions x along the link.

        Parameters
        ----------
        x : array_like
            Positions from the joint (m), 0 <= x <= l.
        derivative : int
            Order of the x-derivative, 0 to 3.

        Returns
        -------
        ndarray, shape (n_modes,) + shape(x)
            d^k phi_j / dx^k at x.

        Examples
        --------
        >>> m = clamped_mass_modes(1.0, 1.0, 1.0, 0.0, 0.0, 2)
        >>> m.shape([0.0, 1.0]).shape
        (2, 2)
        """
        return _shapes(self.beta, self.coefficients, np.asarray(x, dtype=float), derivative)


def _hyperbolic_rows(b):
    """sin, cos, sinh, cosh of b and their derivatives up to order 3, as rows."""
    s, c, sh, ch = np.sin(b), np.cos(b), np.sinh(b), np.cosh(b)
    sin_d = (s, c, -s, -c)
    cos_d = (c, -s, -c, s)
    sinh_d = (sh, ch, sh, ch)
    cosh_d = (ch, sh, ch, sh)
    return sin_d, cos_d, sinh_d, cosh_d


def _shapes(beta, coefficients, x, derivative):
    if derivative not in (0, 1, 2, 3):
        raise ValueError(f"derivative must be 0, 1, 2 or 3, got {derivative!r}")
    bx = np.multiply.outer(beta, x)
    sin_d, cos_d, sinh_d, cosh_d = _hyperbolic_rows(bx)
    k = derivative
    c1 = coefficients[:, 0].reshape((-1,) + (1,) * x.ndim)
    c2 = coefficients[:, 1].reshape((-1,) + (1,) * x.ndim)
    scale = beta.reshape((-1,) + (1,) * x.ndim) ** k
    return scale * (c1 * (sin_d[k] - sinh_d[k]) + c2 * (cos_d[k] - cosh_d[k]))


def _boundary_matrix(b, mass_ratio, inertia_ratio):
    """Tip boundary conditions acting on (C1, C2), in b = beta l, each row scaled to O(1).

    Rows: EI phi''(l) = J_L w^2 phi'(l) and EI phi'''(l) = -M_L w^2 phi(l), divided by
    EI beta^2 and EI beta^3, with mu = M_L / (rho l), iota = J_L / (rho l^3). Each row is
    then divided by cosh(b) (1 + load term), which keeps its sign and bounds it.
    """
    s, c, sh, ch = np.sin(b), np.cos(b), np.sinh(b), np.cosh(b)
    j = inertia_ratio * b**3
    m = mass_ratio * b
    row1 = np.array([-(s + sh) - j * (c - ch), -(c + ch) + j * (s + sh)]) / (ch * (1.0 + j))
    row2 = np.array([-(c + ch) + m * (s - sh), (s - sh) + m * (c - ch)]) / (ch * (1.0 + m))
    return np.array([row1, row2])


def _frequency_function(b, mass_ratio, inertia_ratio):
    a = _boundary_matrix(b, mass_ratio, inertia_ratio)
    return a[0, 0] * a[1, 1] - a[0, 1] * a[1, 0]


def clamped_mass_roots(n_modes, mass_ratio=0.0, inertia_ratio=0.0):
    """The first roots b_j = beta_j l of the clamped-mass beam's frequency equation.

    Parameters
    ----------
    n_modes : int
        How many roots, 1 to `MAX_MODES`.
    mass_ratio : float
        mu = M_L / (rho l), tip mass over beam mass (>= 0).
    inertia_ratio : float
        iota = J_L / (rho l^3), tip rotary inertia over rho l^3 (>= 0).

    Returns
    -------
    ndarray, shape (n_modes,)
        Ascending, simple roots.

    Notes
    -----
    The scaled determinant is sampled on a grid fine enough that two roots can never share
    a cell (roots of this equation are separated by more than 1 in b for b > 2, and the
    first lies in (0, 1.8751]), with a geometric grid near zero for heavy tip loads; each
    sign change is refined by Brent's method.

    Examples
    --------
    >>> clamped_mass_roots(3).round(4)  # clamped-free beam
    array([1.8751, 4.6941, 7.8548])
    """
    n_modes = _check_n_modes(n_modes)
    for name, value in (("mass_ratio", mass_ratio), ("inertia_ratio", inertia_ratio)):
        if not np.isfinite(value) or value < 0:
            raise ValueError(f"{name} must be finite and non-negative, got {value!r}")
    return np.array(_roots(n_modes, float(mass_ratio), float(inertia_ratio)))


@functools.lru_cache(maxsize=256)
def _roots(n_modes, mass_ratio, inertia_ratio):
    """`clamped_mass_roots` of checked arguments, as a tuple, remembered: the roots
    depend on the tip loads' ratios alone, which a fit or a sweep of stiffness, damping
    or friction leaves as they are (building an arm was 36 ms, 30 % of a short fit)."""
    # Every root of the clamped-mass equation lies below the matching clamped-free one,
    # and (j - 1/2) pi + 0.35 bounds those (1.8751 is 0.30 above pi / 2, the others
    # within 0.02 of (j - 1/2) pi; the bound's 0.1 of before left out the first root of
    # an unloaded link, so `TLFM` with one mode and no payload could not be built).
    upper = (n_modes - 0.5) * np.pi + 0.35
    grid = np.concatenate([np.geomspace(1e-6, 0.5, 400, endpoint=False),
                           np.arange(0.5, upper, 0.005)])
    values = _frequency_function(grid, mass_ratio, inertia_ratio)   # (signs only)
    sign_change = np.nonzero(np.sign(values[:-1]) * np.sign(values[1:]) < 0)[0]
    roots = [brentq(_frequency_function, grid[i], grid[i + 1],
                    args=(mass_ratio, inertia_ratio), xtol=1e-14, rtol=1e-15)
             for i in sign_change]
    if len(roots) < n_modes:
        raise RuntimeError(
            f"found {len(roots)} roots of the frequency equation below b = {upper:.3f}, "
            f"expected {n_modes} (mass_ratio={mass_ratio!r}, inertia_ratio={inertia_ratio!r})")
    return tuple(roots[:n_modes])


@functools.lru_cache(maxsize=1)
def _gauss_legendre():
    """Gauss-Legendre nodes and weights on [-1, 1] of `_QUADRATURE_POINTS`, read-only,
    computed once (3 ms a call, two thirds of building an arm once its roots are known)."""
    x, w = np.polynomial.legendre.leggauss(_QUADRATURE_POINTS)
    x.flags.writeable = w.flags.writeable = False
    return x, w


def _check_n_modes(n_modes):
    if isinstance(n_modes, bool) or not isinstance(n_modes, (int, np.integer)):
        raise ValueError(f"n_modes must be an integer from 1 to {MAX_MODES}, got {n_modes!r}")
    if not 1 <= n_modes <= MAX_MODES:
        raise ValueError(f"n_modes must be from 1 to {MAX_MODES}, got {n_modes!r}")
    return int(n_modes)


def clamped_mass_modes(length, density, rigidity, tip_mass, tip_inertia, n_modes):
    """Clamped-mass modes of one link, normalised to the link mass.

    The shapes phi = C1 (sin bx - sinh bx) + C2 (cos bx - cosh bx) satisfy
    phi(0) = phi'(0) = 0, EI phi''(l) = J_L w^2 phi'(l), EI phi'''(l) = -M_L w^2 phi(l),
    and int rho phi_j phi_k dx + M_L phi_j(l) phi_k(l) + J_L phi_j'(l) phi_k'(l) = m
    delta_jk with m = rho l (De Luca & Siciliano 1991), so that the modal stiffness is
    omega_j^2 m. The free sign of each shape is fixed by a positive curvature at the clamp,
    phi_j''(0) > 0.

    Parameters
    ----------
    length, density, rigidity : float
        l (m), rho (kg/m), EI (N m^2), all positive.
    tip_mass, tip_inertia : float
        M_L (kg), J_L (kg m^2) at the tip, non-negative.
    n_modes : int
        1 to `MAX_MODES`.

    Returns
    -------
    LinkModes

    Examples
    --------
    >>> m = clamped_mass_modes(1.0, 1.0, 1.0, 0.0, 0.0, 2)
    >>> m.omega.round(3)  # 1.8751^2, 4.6941^2 for a unit clamped-free beam
    array([ 3.516, 22.034])
    """
    for name, value in (("length", length), ("density", density), ("rigidity", rigidity)):
        if not np.isfinite(value) or value <= 0:
            raise ValueError(f"{name} must be finite and positive, got {value!r}")
    for name, value in (("tip_mass", tip_mass), ("tip_inertia", tip_inertia)):
        if not np.isfinite(value) or value < 0:
            raise ValueError(f"{name} must be finite and non-negative, got {value!r}")
    b = clamped_mass_roots(n_modes, tip_mass / (density * length),
                           tip_inertia / (density * length**3))
    beta = b / length
    omega = beta**2 * np.sqrt(rigidity / density)

    coefficients = np.empty((b.size, 2))
    for j, bj in enumerate(b):
        a = _boundary_matrix(bj, tip_mass / (density * length),
                             tip_inertia / (density * length**3))
        row = a[np.argmax(np.abs(a).sum(axis=1))]
        c = np.array([-row[1], row[0]])
        coefficients[j] = c / np.linalg.norm(c)

    x, w = _gauss_legendre()
    x = 0.5 * length * (x + 1.0)
    w = 0.5 * length * w
    phi = _shapes(beta, coefficients, x, 0)
    tip = _shapes(beta, coefficients, np.array(length), 0)
    slope = _shapes(beta, coefficients, np.array(length), 1)
    generalized = (density * (phi * w) @ phi.T + tip_mass * np.outer(tip, tip)
                   + tip_inertia * np.outer(slope, slope))
    scale = np.sqrt(density * length / np.diag(generalized))
    # Fix the free sign of each mode: positive curvature at the clamp.
    curvature0 = _shapes(beta, coefficients, np.array(0.0), 2)
    scale *= np.where(curvature0 >= 0, 1.0, -1.0)
    coefficients = coefficients * scale[:, None]

    phi = _shapes(beta, coefficients, x, 0)
    phi2 = _shapes(beta, coefficients, x, 2)
    return LinkModes(
        length=float(length), density=float(density), rigidity=float(rigidity),
        tip_mass=float(tip_mass), tip_inertia=float(tip_inertia), beta=beta, omega=omega,
        coefficients=coefficients,
        tip_value=_shapes(beta, coefficients, np.array(length), 0),
        tip_slope=_shapes(beta, coefficients, np.array(length), 1),
        integral=density * phi @ w,
        moment=density * phi @ (w * x),
        mass=density * (phi * w) @ phi.T,
        stiffness=rigidity * (phi2 * w) @ phi2.T,
    )


def mode_projection(target, source):
    """Express a deflection in one link's modes in another set of modes of that link.

    A deflection w(x) = sum_k phi_k(x) eta_k of `source` is fitted by `target`'s shapes in
    `target`'s own modal inner product (the one its shapes are orthogonal in):
    <f, g> = int rho f g dx + M_L f(l) g(l) + J_L f'(l) g'(l), with rho, M_L, J_L of
    `target`. The fit's coordinates are T eta with T = G^-1 <phi_target, phi_source>,
    G = ``target.generalized_mass`` (= rho l I). Positions are matched as fractions of
    the length, x_target / l_target = x_source / l_source, so tip goes to tip even where
    the lengths differ (the slope is rescaled by l_source / l_target).

    When both are the same link (the same beam and tip load), the shapes are orthogonal
    and T is the identity on the common modes and zero on the others, to round-off: the
    first modes of each link are passed on and the higher ones are invisible.

    Parameters
    ----------
    target, source : LinkModes

    Returns
    -------
    ndarray, shape (target.n_modes, source.n_modes)

    Examples
    --------
    >>> a = clamped_mass_modes(0.2, 0.3, 0.46, 0.157, 3e-5, 2)
    >>> b = clamped_mass_modes(0.2, 0.3, 0.46, 0.157, 3e-5, 4)
    >>> np.round(mode_projection(a, b), 12) + 0.0
    array([[1., 0., 0., 0.],
           [0., 1., 0., 0.]])
    """
    for name, value in (("target", target), ("source", source)):
        if not isinstance(value, LinkModes):
            raise ValueError(f"{name} must be a LinkModes, got {type(value).__name__}")
    xi, w = _gauss_legendre()
    xi = 0.5 * (xi + 1.0)
    w = 0.5 * target.length * w
    phi_t = target.shape(xi * target.length)
    phi_s = source.shape(xi * source.length)
    scale = source.length / target.length
    inner = (target.density * (phi_t * w) @ phi_s.T
             + target.tip_mass * np.outer(target.tip_value, source.tip_value)
             + target.tip_inertia * scale * np.outer(target.tip_slope, source.tip_slope))
    return np.linalg.solve(target.generalized_mass, inner)


def tip_loads(params):
    """Rigid tip loads (M_L, J_L) of each link for its clamped-mass modes.

    Link 1 carries the elbow drive, link 2 and the payload; link 2 carries the payload
    (De Luca & Siciliano 1991):
    M_L1 = m_h2 + m_2 + M_p, J_L1 = J_h2 + rho_2 l_2^3 / 3 + J_p + M_p l_2^2,
    M_L2 = M_p, J_L2 = J_p.

    Parameters
    ----------
    params : TLFMParams

    Returns
    -------
    tuple of (float, float)
        ((M_L1, J_L1), (M_L2, J_L2)) in kg and kg m^2.

    Examples
    --------
    >>> from tlfmctl.params import DE_LUCA_SICILIANO_EXAMPLE
    >>> (m1, j1), (m2, j2) = tip_loads(DE_LUCA_SICILIANO_EXAMPLE)
    >>> round(m1, 3), round(j1, 6), m2
    (1.2, 0.133833, 0.1)
    """
    l2 = params.link_length[1]
    m2 = params.link_mass[1]
    j_o2 = params.link_density[1] * l2**3 / 3.0
    load1 = (params.elbow_mass + m2 + params.payload_mass,
             params.hub_inertia[1] + j_o2 + params.payload_inertia + params.payload_mass * l2**2)
    load2 = (params.payload_mass, params.payload_inertia)
    return load1, load2


def arm_modes(params, n_modes=2):
    """Clamped-mass modes of both links of an arm.

    Parameters
    ----------
    params : TLFMParams
    n_modes : int or tuple of int
        Modes per link, the same for both or (link 1, link 2).

    Returns
    -------
    tuple of LinkModes
        (link 1, link 2).

    Examples
    --------
    >>> from tlfmctl.params import DE_LUCA_SICILIANO_EXAMPLE
    >>> m1, m2 = arm_modes(DE_LUCA_SICILIANO_EXAMPLE)
    >>> (m1.omega / (2 * np.pi)).round(2)
    array([0.48, 1.8 ])
    """
    check_instance("params", params, TLFMParams)
    counts = _mode_counts(n_modes)
    return tuple(
        clamped_mass_modes(params.link_length[i], params.link_density[i],
                           params.flexural_rigidity[i], *load, counts[i])
        for i, load in enumerate(tip_loads(params)))


def _mode_counts(n_modes):
    if isinstance(n_modes, (tuple, list)):
        if len(n_modes) != 2:
            raise ValueError(f"n_modes must be an integer or a pair, got {n_modes!r}")
        return tuple(_check_n_modes(n) for n in n_modes)
    n = _check_n_modes(n_modes)
    return (n, n)
