"""The arm's dynamics: the De Luca-Siciliano closed-form assumed-modes model (eqs. 1-4).

q = [theta1, theta2, eta_11..eta_1n1, eta_21..eta_2n2], the joint angles and the modal
coordinates (m, the paper's eta; `tlfmctl.perturbation` scales them to delta = eta / epsilon),
and

    N(q) q'' + h(q, q') + K q + D q' = [I; 0] tau                              (eq. 4)

for the planar arm in a horizontal plane (no gravity). Each link deflects in its clamped-mass
modes (`tlfmctl.modes`); the frame of link 2 turns with the tip slope of link 1; the elbow
drive (mass m_h2, inertia J_h2) sits at the tip of link 1; the payload (M_p, J_p) at the tip
of link 2.

The kinetic energy is kept to first order in the deflections, as in the closed form
(De Luca & Siciliano 1991), which makes the mass matrix

    N(q) = N_0 + cos(theta2) P + sin(theta2) sum_k eta_k Q_k,

with constant N_0, P, Q_k built once. The Coriolis/centrifugal vector h is then derived
from N by the Christoffel symbols, evaluated in closed form from the same matrices, so that
the model conserves E = q'^T N q' / 2 + q^T K q / 2 exactly. The singular-perturbation split
and everything about control live downstream (`tlfmctl.perturbation` onwards).
"""

from __future__ import annotations

import dataclasses
import functools
import math
import warnings

import numpy as np
from scipy.linalg import eigh

from . import _linalg
from .modes import arm_modes
from .params import TLFMParams, check_array, check_instance, check_real

__all__ = ["TLFM", "SMALL_DEFLECTION_RANGE", "COULOMB_SMOOTHING"]

COULOMB_SMOOTHING = 1e-3
"""v_s (rad/s) of the smoothed Coulomb friction F tanh(theta' / v_s) (`TLFMParams.joint_coulomb`):
a sign that is Lipschitz, so the equations stay an ODE. Under a holding torque below F the
joint creeps at most at v_s (0.06 deg/s), as the rig's joints stick between moves; the
slope F / v_s is stiff on joint 2 (its instantaneous inertia is 6.8e-5 kg m^2), which the
sampled-data driver's L-stable Rosenbrock steps take (docs/rig.md)."""

SMALL_DEFLECTION_RANGE = 0.2
"""Largest tip deflection, as a fraction of the link length, at which the first-order
assumed-modes model is used without a warning. The closed form keeps the kinetic energy to
first order in the deflections; far beyond this the mass matrix can lose definiteness
(it does at about 1.35 m tip deflection on the default arm)."""


def _sym(a, b):
    """a b^T + b a^T."""
    return np.outer(a, b) + np.outer(b, a)


class TLFM:
    """Assumed-modes model of a planar two-link flexible arm (eq. 4).

    Parameters
    ----------
    params : TLFMParams, optional
        The arm; defaults to the Quanser rig of Table 1.
    n_modes : int or tuple of int
        Clamped-mass modes per link, the same for both or (link 1, link 2), 1 to 6.

    Attributes
    ----------
    params : TLFMParams
    modes : tuple of LinkModes
        Mode shapes of link 1 and link 2.
    n_modes : tuple of int
        Modes of link 1 and link 2.
    n_dof : int
        2 + n1 + n2, the length of q.
    stiffness_matrix : ndarray, shape (n_dof, n_dof)
        K = diag(0, 0, omega_ij^2 m_i): K_1 = 0 and K_2 of eq. (5).
    damping_matrix : ndarray, shape (n_dof, n_dof)
        D = diag(b_1, b_2, 2 zeta omega_ij m_i): D_1 and D_2 of eq. (5).
    state_names : list of str
        ``theta[0], theta[1], eta[0], ...`` in the order of q.

    Examples
    --------
    >>> arm = TLFM()
    >>> arm.n_dof
    6
    >>> (arm.natural_frequencies(joints="clamped") / (2 * np.pi)).round(2)
    array([ 2.67,  6.63, 22.85, 61.18])
    """

    def __init__(self, params=None, n_modes=2):
        if params is None:
            params = TLFMParams()
        check_instance("params", params, TLFMParams)
        self.params = params
        self.modes = arm_modes(params, n_modes)
        m1, m2 = self.modes
        self.n_modes = (m1.n_modes, m2.n_modes)
        n1, n2 = self.n_modes
        n = self.n_dof = 2 + n1 + n2
        self._d1 = slice(2, 2 + n1)
        self._d2 = slice(2 + n1, n)
        self.state_names = (["theta[0]", "theta[1]"]
                            + [f"eta[{j}]" for j in range(n1 + n2)])
        self._build_mass_terms()

        stiffness = np.concatenate([m1.omega**2 * m1.link_mass, m2.omega**2 * m2.link_mass])
        damping = np.concatenate([2 * params.modal_damping * m1.omega * m1.link_mass,
                                  2 * params.modal_damping * m2.omega * m2.link_mass])
        self.stiffness_matrix = np.diag(np.concatenate([[0.0, 0.0], stiffness]))
        self.damping_matrix = np.diag(np.concatenate([params.joint_damping, damping]))
        self._k_diag = np.diag(self.stiffness_matrix).copy()
        self._d_diag = np.diag(self.damping_matrix).copy()
        self._coulomb = (np.asarray(params.joint_coulomb, dtype=float)
                         if any(params.joint_coulomb) else None)
        self._tip_limit = SMALL_DEFLECTION_RANGE * np.asarray(params.link_length)
        self._tip_screen = max(np.linalg.norm(m1.tip_value), np.linalg.norm(m2.tip_value))

    def __repr__(self):
        return f"TLFM(n_modes={self.n_modes}, n_dof={self.n_dof})"

    @functools.cached_property
    def fingerprint(self):
        """A short digest of the arm (its parameters, exactly, and its mode count): two
        arms have the same one when they are the same model. Designed gains carry their
        design model's (``Gains.design_model``), so that a run can refuse gains made for
        another arm. Computed once per arm (the design's refinement and a batch check it
        on every controller they build).

        Examples
        --------
        >>> TLFM().fingerprint == TLFM(TLFMParams()).fingerprint
        True
        >>> TLFM().fingerprint == TLFM(TLFMParams(payload_mass=0.5)).fingerprint
        False
        """
        import hashlib

        def plain(value):   # numpy scalars and Python floats of one value print alike
            if isinstance(value, (tuple, list, np.ndarray)):
                return tuple(plain(v) for v in value)
            return float(value)

        text = repr((plain(dataclasses.astuple(self.params)), self.n_modes))
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    def without_coulomb(self):
        """The arm without its Coulomb friction (``joint_coulomb`` zero, the same modes):
        the model every design and rest linearisation uses (issue 22). Linearised at rest,
        the smoothed friction F tanh(theta' / v_s) has slope F / v_s, hundreds of N m
        s/rad on the identified arm (a pole near -5e6 1/s): it locks the joints, so a
        design or a margin computed through it sees an arm that does not move. The
        friction stays in the plant a design runs on, a disturbance to the laws (the
        output-feedback laws estimate it, `tlfmctl.estimation`). The arm itself when it has
        no Coulomb friction; made once per arm.

        Examples
        --------
        >>> arm = TLFM(TLFMParams(joint_coulomb=(0.4, 0.3)))
        >>> arm.without_coulomb().params.joint_coulomb, arm.without_coulomb().n_modes
        ((0.0, 0.0), (2, 2))
        >>> plain = TLFM()
        >>> plain.without_coulomb() is plain
        True
        """
        if self._coulomb is None:
            return self
        twin = self.__dict__.get("_without_coulomb")
        if twin is None:
            twin = TLFM(self.params.replace(joint_coulomb=(0.0, 0.0)), self.n_modes)
            self.__dict__["_without_coulomb"] = twin
        return twin

    # -- construction -----------------------------------------------------------------

    def _embed(self, link, vector):
        """A length-n_dof vector holding `vector` in the deflection slots of `link`."""
        out = np.zeros(self.n_dof)
        out[self._d1 if link == 0 else self._d2] = vector
        return out

    def _build_mass_terms(self):
        """N_0, P and Q_k of the first-order kinetic energy (De Luca & Siciliano 1991).

        In the frame of link 1, the elbow moves with a = [-theta1' w1e, r],
        r = l1 theta1' + w1e', and a point x of link 2 with a + R(theta2 + alpha1) b,
        b = [-omega2 w2, omega2 x + w2'], omega2 = theta1' + theta2' + alpha1'
        (alpha1 = w1'(l1), the tip slope of link 1). Each scalar velocity is a row vector
        u acting on q'; a term c (u.q')(v.q') of 2T adds c (u v^T + v u^T) / 2 to N.
        """
        p = self.params
        m1, m2 = self.modes
        n = self.n_dof
        l1 = p.link_length[0]
        l2 = p.link_length[1]
        mp, jp = p.payload_mass, p.payload_inertia

        # Link 2 together with the payload point mass at x = l2.
        mass2 = m2.link_mass + mp                                  # kg
        first2 = m2.link_mass * l2 / 2 + mp * l2                   # int x dm, kg m
        second2 = m2.density * l2**3 / 3 + mp * l2**2              # int x^2 dm, kg m^2
        integral2 = m2.integral + mp * m2.tip_value                # int phi dm
        moment2 = m2.moment + mp * l2 * m2.tip_value               # int x phi dm
        modal2 = m2.mass + mp * np.outer(m2.tip_value, m2.tip_value)

        e1 = np.zeros(n)
        e1[0] = 1.0
        e2 = np.zeros(n)
        e2[1] = 1.0
        u_r = l1 * e1 + self._embed(0, m1.tip_value)               # r = l1 th1' + w1e'
        u_w = e1 + e2 + self._embed(0, m1.tip_slope)               # omega2
        u_i = first2 * u_w + self._embed(1, integral2)             # int (omega2 x + w2') dm
        u_p = u_w + self._embed(1, m2.tip_slope)                   # payload rotation rate

        n0 = np.zeros((n, n))
        # Hub 1 and link 1 about the joint: J_h1 th1'^2 + int rho (th1' x + w1')^2.
        n0[0, 0] = p.hub_inertia[0] + m1.density * l1**3 / 3
        n0 += _sym(e1, self._embed(0, m1.moment))
        n0[self._d1, self._d1] += m1.mass
        # Elbow drive mass and link 2 + payload carried along by the elbow: (m_h2 + m2*) r^2.
        n0 += (p.elbow_mass + mass2) * np.outer(u_r, u_r)
        # Elbow drive rotor and link 2 + payload turning and bending about the elbow.
        n0 += (p.hub_inertia[1] + second2) * np.outer(u_w, u_w)
        n0 += _sym(u_w, self._embed(1, moment2))
        n0[self._d2, self._d2] += modal2
        n0 += jp * np.outer(u_p, u_p)

        # 2 a . R(theta2 + alpha1) b to first order in the deflections.
        ri = _sym(u_r, u_i)
        self._n0 = n0
        self._p = ri
        q = np.empty((m1.n_modes + m2.n_modes, n, n))
        for j in range(m1.n_modes):
            q[j] = -m1.tip_slope[j] * ri + m1.tip_value[j] * _sym(e1, u_i)
        rw = _sym(u_r, u_w)
        for j in range(m2.n_modes):
            q[m1.n_modes + j] = -integral2[j] * rw
        self._q = q
        # Both N and h are linear in g = [cos, sin, cos eta, sin eta] (theta2 in the
        # trigonometric terms), so each is one matmul against a constant table.
        nd = q.shape[0]
        n_table = np.zeros((2 + 2 * nd, n, n))
        n_table[0] = ri
        n_table[2 + nd:] = q
        h_table = np.zeros((2 + 2 * nd, n, n, n))
        christoffel = self._christoffel_tensors()
        self._rest_bias = christoffel[0]
        h_table[1] = christoffel[0]
        h_table[2:2 + nd] = christoffel[1:]
        self._n_table = n_table.reshape(2 + 2 * nd, n * n)
        self._h_table = h_table.reshape(-1, n * n).T.copy()

    def _christoffel_tensors(self):
        """Constant tensors of h(q, q') = sin th2 T(q', q') + cos th2 sum_k eta_k U_k(q', q').

        From h = N' q' - (1/2) [q'^T (dN/dq_i) q']_i with dN/dtheta1 = 0,
        dN/dtheta2 = -sin P + cos Q(eta) and dN/deta_k = sin Q_k, where
        Q(v) = sum_k v_k Q_k. Slot 0 holds T, slot 1 + k holds U_k; entry [., i] is the
        matrix of the quadratic form giving h_i.
        """
        n = self.n_dof
        p, q = self._p, self._q
        e2 = np.zeros(n)
        e2[1] = 1.0
        out = np.zeros((1 + q.shape[0], n, n, n))
        t = out[0]
        for i in range(n):
            t[i] -= np.outer(e2, p[i])                       # -theta2' (P q')_i
            for k in range(q.shape[0]):
                t[i, 2 + k] += q[k, i]                       # (Q(eta') q')_i
        t[1] += 0.5 * p
        for k in range(q.shape[0]):
            t[2 + k] -= 0.5 * q[k]
            u = out[1 + k]
            for i in range(n):
                u[i] += np.outer(e2, q[k, i])                # theta2' (Q_k q')_i
            u[1] -= 0.5 * q[k]
        return out

    # -- validation --------------------------------------------------------------------

    def _check(self, name, value, size=None):
        size = self.n_dof if size is None else size
        if isinstance(value, np.ndarray) and value.dtype == np.float64:
            array = value  # the common case, checked cheaply below
        else:
            array = check_array(name, value)
        if array.ndim not in (1, 2) or array.shape[-1] != size:
            raise ValueError(f"{name} must have shape ({size},) or (m, {size}), "
                             f"got shape {array.shape}")
        # One dot product screens for NaN and inf cheaply; only a hit pays the full test
        # (finite values above ~1e154 overflow the screen but pass the test).
        flat = array.ravel()
        if not math.isfinite(flat @ flat) and not np.all(np.isfinite(array)):
            raise ValueError(f"{name} must be finite, got {value!r}")
        return array

    def _check_state(self, q, qd=None):
        """q (and qd) checked, with one batch shape between them, and a warning when a
        tip leaves the small-deflection range."""
        q = self._check("q", q)
        if qd is not None:
            qd = self._check("qd", qd)
            if qd.shape != q.shape:
                raise ValueError(f"q and qd must have the same shape, got {q.shape} and "
                                 f"{qd.shape}")
        # |tip_i| <= ||phi_i(l)|| ||eta||: only a state that may be out of range pays for
        # the tip deflections themselves
        eta = q[..., 2:].ravel()
        if self._tip_screen * math.sqrt(eta @ eta) > self._tip_limit.min():
            m1, m2 = self.modes
            tips = np.abs(np.stack([q[..., self._d1] @ m1.tip_value,
                                    q[..., self._d2] @ m2.tip_value], axis=-1))
            if np.any(tips > self._tip_limit):
                warnings.warn(f"q holds a tip deflection of {tips.max():.3g} m, beyond "
                              f"{SMALL_DEFLECTION_RANGE:g} x the link length: the "
                              "first-order assumed-modes model does not hold there",
                              RuntimeWarning, stacklevel=3)
        return q, qd

    # -- dynamics ----------------------------------------------------------------------

    @staticmethod
    def _trig_terms(q):
        """g = [cos th2, sin th2, cos th2 eta, sin th2 eta], the only q-dependence."""
        c = np.cos(q[..., 1:2])
        s = np.sin(q[..., 1:2])
        return np.concatenate([c, s, c * q[..., 2:], s * q[..., 2:]], axis=-1)

    def _mass(self, q, g=None):
        g = self._trig_terms(q) if g is None else g
        return self._n0 + (g @ self._n_table).reshape(q.shape[:-1] + (self.n_dof,) * 2)

    def _bias(self, q, qd, g=None):
        """h(q, q') from the precomputed Christoffel tensors (see `_christoffel_tensors`).

        Written with matmul broadcasting so one path serves a state and a batch.
        """
        n = self.n_dof
        g = self._trig_terms(q) if g is None else g
        quadratic = (qd[..., :, None] * qd[..., None, :]).reshape(qd.shape[:-1] + (n * n,))
        forms = (quadratic @ self._h_table).reshape(qd.shape[:-1] + (-1, n))
        return (g[..., None, :] @ forms)[..., 0, :]

    def mass_matrix(self, q):
        """Inertia matrix N(q) of eq. (4).

        Parameters
        ----------
        q : array_like, shape (n_dof,) or (m, n_dof)
            Joint angles (rad) and modal coordinates.

        Returns
        -------
        ndarray, shape (n_dof, n_dof) or (m, n_dof, n_dof)
            Symmetric and positive definite for deflections within the model's range.

        Examples
        --------
        >>> arm = TLFM()
        >>> N = arm.mass_matrix(np.zeros(arm.n_dof))
        >>> bool(np.allclose(N, N.T))
        True
        """
        return self._mass(self._check_state(q)[0])

    def bias_forces(self, q, qd):
        """Coriolis and centrifugal forces h(q, q') of eq. (4), from Christoffel symbols.

        Parameters
        ----------
        q, qd : array_like, shape (n_dof,) or (m, n_dof)
            Coordinates and their rates (rad/s and 1/s).

        Returns
        -------
        ndarray, same shape as q
            h, quadratic in qd (N m for the joints).

        Examples
        --------
        >>> arm = TLFM()
        >>> arm.bias_forces(np.zeros(6), np.zeros(6))  # quadratic in the rates
        array([0., 0., 0., 0., 0., 0.])
        """
        q, qd = self._check_state(q, qd)
        return self._finite_bias(self._bias(q, qd), qd)

    @staticmethod
    def _finite_bias(h, qd):
        """h, or a ValueError naming qd where its squares overflow (h is quadratic in the
        rates: 1e200 squared is inf, and inf times a zero Christoffel symbol NaN)."""
        if not np.all(np.isfinite(h)):
            raise ValueError(f"qd holds rates up to {np.abs(qd).max():.3g}: their squares "
                             "overflow the bias forces h(q, q') (not finite): no state "
                             "of the arm moves that fast")
        return h

    @property
    def input_matrix(self):
        """[I; 0], shape (n_dof, 2): how the joint torques enter eq. (4)."""
        b = np.zeros((self.n_dof, 2))
        b[0, 0] = b[1, 1] = 1.0
        return b

    def accelerations(self, q, qd, tau, *, check=True):
        """q'' from eq. (4): N(q) q'' = [I; 0] tau - h(q, q') - K q - D q'.

        Parameters
        ----------
        q, qd : array_like, shape (n_dof,) or (m, n_dof)
            Coordinates and rates; a leading axis evaluates m states in one call.
        tau : array_like, shape (2,) or (m, 2)
            Joint torques (N m).
        check : bool
            Validate the arguments (shapes, finiteness, deflection range). False is for
            integrators' inner loops, which pass float arrays of the right shapes.

        Returns
        -------
        ndarray, same shape as q

        Examples
        --------
        >>> arm = TLFM()
        >>> qdd = arm.accelerations(np.zeros(6), np.zeros(6), [1.0, 0.0])
        >>> bool(qdd[0] > 0)
        True
        """
        if check:
            q, qd = self._check_state(q, qd)
            tau = self._check("tau", tau, size=2)
            if tau.shape[:-1] != q.shape[:-1]:
                raise ValueError(f"tau must have shape {q.shape[:-1] + (2,)} to match q, "
                                 f"got {tau.shape}")
        g = self._trig_terms(q)
        h = self._bias(q, qd, g)
        if check:
            h = self._finite_bias(h, qd)
        rhs = -h - self._k_diag * q - self._d_diag * qd
        rhs[..., :2] += tau
        if self._coulomb is not None:
            rhs[..., :2] -= self._coulomb * np.tanh(qd[..., :2] / COULOMB_SMOOTHING)
        solve = np.linalg.solve if check else _linalg.solve   # the same gesv, unchecked
        if q.ndim == 1:
            return solve(self._mass(q, g), rhs)
        return solve(self._mass(q, g), rhs[..., None])[..., 0]

    def friction(self, qd):
        """Joint friction torques, viscous and Coulomb: b_i theta_i' + F_i tanh(theta_i' /
        `COULOMB_SMOOTHING`) (N m), the torques the joints lose; the modal damping is
        separate (``damping_matrix``).

        Parameters
        ----------
        qd : array_like, shape (n_dof,) or (m, n_dof)

        Returns
        -------
        ndarray, shape (2,) or (m, 2)

        Examples
        --------
        >>> arm = TLFM(TLFMParams(joint_damping=(0.5, 0.0), joint_coulomb=(0.4, 0.2)))
        >>> arm.friction([1.0, -1.0, 0.0, 0.0, 0.0, 0.0]).round(3)
        array([ 0.9, -0.2])
        """
        qd = self._check("qd", qd, size=self.n_dof)
        out = self._d_diag[:2] * qd[..., :2]
        if self._coulomb is not None:
            out = out + self._coulomb * np.tanh(qd[..., :2] / COULOMB_SMOOTHING)
        return out

    def energy(self, q, qd):
        """Kinetic plus elastic energy q'^T N q' / 2 + q^T K q / 2 (J).

        Parameters
        ----------
        q, qd : array_like, shape (n_dof,) or (m, n_dof)

        Returns
        -------
        float or ndarray, shape (m,)

        Examples
        --------
        >>> arm = TLFM()
        >>> qd = np.zeros(6); qd[0] = 1.0
        >>> bool(np.isclose(arm.energy(np.zeros(6), qd), arm.mass_matrix(np.zeros(6))[0, 0] / 2))
        True
        """
        q, qd = self._check_state(q, qd)
        kinetic = 0.5 * np.einsum("...i,...ij,...j->...", qd, self._mass(q), qd)
        return kinetic + 0.5 * np.sum(self._k_diag * q**2, axis=-1)

    def tip_deflections(self, q):
        """Elastic tip deflection u_i(l_i) = sum_j phi_ij(l_i) eta_ij of each link (m).

        Parameters
        ----------
        q : array_like, shape (n_dof,) or (m, n_dof)

        Returns
        -------
        ndarray, shape (2,) or (m, 2)

        Examples
        --------
        >>> arm = TLFM()
        >>> q = np.zeros(6); q[2] = 1e-3
        >>> arm.tip_deflections(q).round(6)
        array([0.00027, 0.     ])
        """
        q = self._check_state(q)[0]
        m1, m2 = self.modes
        return np.stack([q[..., self._d1] @ m1.tip_value, q[..., self._d2] @ m2.tip_value],
                        axis=-1)

    @property
    def tip_matrix(self):
        """T, shape (2, n_dof): the tip deflections are T q (`tip_deflections` as a
        matrix, for batched and linear uses).

        Examples
        --------
        >>> arm = TLFM()
        >>> q = np.zeros(6); q[2] = 1e-3
        >>> bool(np.allclose(arm.tip_matrix @ q, arm.tip_deflections(q)))
        True
        """
        t = np.zeros((2, self.n_dof))
        t[0, self._d1] = self.modes[0].tip_value
        t[1, self._d2] = self.modes[1].tip_value
        return t

    def tip_position(self, q):
        """Position (x, y) of the payload in the base frame (m), exact planar kinematics.

        Parameters
        ----------
        q : array_like, shape (n_dof,) or (m, n_dof)

        Returns
        -------
        ndarray, shape (2,) or (m, 2)

        Examples
        --------
        >>> TLFM().tip_position(np.zeros(6)).round(3)
        array([0.401, 0.   ])
        """
        q = self._check_state(q)[0]
        m1, m2 = self.modes
        l1, l2 = self.params.link_length
        w1 = q[..., self._d1] @ m1.tip_value
        w2 = q[..., self._d2] @ m2.tip_value
        a1 = q[..., self._d1] @ m1.tip_slope
        th1 = q[..., 0]
        th12 = th1 + q[..., 1] + a1
        x = l1 * np.cos(th1) - w1 * np.sin(th1) + l2 * np.cos(th12) - w2 * np.sin(th12)
        y = l1 * np.sin(th1) + w1 * np.cos(th1) + l2 * np.sin(th12) + w2 * np.cos(th12)
        return np.stack([x, y], axis=-1)

    def rest_state(self, theta2=0.0):
        """The configuration q at rest with theta1 = 0, the given theta2 and no deflection.

        Examples
        --------
        >>> TLFM().rest_state(0.5)
        array([0. , 0.5, 0. , 0. , 0. , 0. ])
        """
        q = np.zeros(self.n_dof)
        q[1] = check_real("theta2", theta2)
        return q

    def mass_matrix_terms(self):
        """The constant matrices of N(q) = N_0 + cos(theta2) P + sin(theta2) sum_k eta_k Q_k.

        Returns
        -------
        N0, P : ndarray, shape (n_dof, n_dof)
        Q : ndarray, shape (n1 + n2, n_dof, n_dof)
            Copies: changing them does not change the arm.

        Examples
        --------
        >>> arm = TLFM()
        >>> n0, p, q = arm.mass_matrix_terms()
        >>> bool(np.allclose(n0 + p, arm.mass_matrix(arm.rest_state(0.0))))
        True
        """
        return self._n0.copy(), self._p.copy(), self._q.copy()

    def rest_bias_tensor(self):
        """T with h(q, q') = sin(theta2) [q'^T T_i q']_i at zero deflection (eta = 0).

        The Coriolis/centrifugal forces of the undeflected arm, which the slow subsystem
        (eq. 14) and the quasi-steady deflection (eq. 12) need.

        Returns
        -------
        ndarray, shape (n_dof, n_dof, n_dof)
            Entry [i] is the matrix of the quadratic form giving h_i (a copy).

        Examples
        --------
        >>> arm = TLFM()
        >>> q = arm.rest_state(0.4); qd = np.r_[1.0, -0.5, np.zeros(4)]
        >>> t = arm.rest_bias_tensor()
        >>> bool(np.allclose(np.sin(0.4) * np.einsum("j,ijk,k->i", qd, t, qd),
        ...                  arm.bias_forces(q, qd)))
        True
        """
        return self._rest_bias.copy()

    def natural_frequencies(self, theta2=0.0, joints="clamped"):
        """Flexible natural frequencies of the arm linearised at rest (rad/s, ascending).

        Parameters
        ----------
        theta2 : float
            Elbow angle of the rest configuration (rad).
        joints : {"clamped", "free"}
            "clamped" holds both joint angles; "free" lets the joints turn with only the
            hub inertias (no torque), so the two rigid-body modes at zero are dropped.

        Returns
        -------
        ndarray, shape (n1 + n2,)
            Undamped frequencies omega (rad/s).

        Examples
        --------
        >>> (TLFM().natural_frequencies(joints="free")[:3] / (2 * np.pi)).round(2)
        array([ 5.54,  9.31, 61.14])
        """
        theta2 = check_real("theta2", theta2)
        if joints not in ("clamped", "free"):
            raise ValueError(f"joints must be 'clamped' or 'free', got {joints!r}")

        mass = self._mass(self.rest_state(theta2))
        k = self.stiffness_matrix
        if joints == "clamped":
            values = eigh(k[2:, 2:], mass[2:, 2:], eigvals_only=True)
        else:
            # Eliminate the unloaded joints: their rows of N q'' = -K q carry no stiffness.
            schur = mass[2:, 2:] - mass[2:, :2] @ np.linalg.solve(mass[:2, :2], mass[:2, 2:])
            values = eigh(k[2:, 2:], schur, eigvals_only=True)
        return np.sqrt(np.clip(values, 0.0, None))
