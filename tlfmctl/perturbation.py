"""Slow and fast subsystems of the arm by singular perturbation (eqs. 5-15).

With eta = epsilon delta and K_s = epsilon K_2 (eq. 9-10), setting epsilon = 0 leaves the
slow (rigid) subsystem (eq. 14) and the quasi-steady deflection delta-bar (eq. 12); the
boundary layer x_f = [delta - delta-bar; sqrt(epsilon) delta'] on the fast time scale
gamma = t / sqrt(epsilon) is the fast subsystem (eq. 15). Every "barred" quantity is
evaluated at eta = 0, eta' = 0 (Siciliano & Book 1988).

This module builds those systems as python-control objects; it designs no controller
(`tlfmctl.lmi`, `tlfmctl.controllers`) and analyses nothing (`tlfmctl.analysis`).
"""

from __future__ import annotations

import math
import threading
import weakref

import control as ct
import numpy as np

from .model import TLFM
from .params import check_array, check_bool, check_instance, check_real

__all__ = ["epsilon", "scaled_stiffness", "partition", "slow_mass_matrix",
           "slow_bias_forces", "SlowTerms", "slow_terms", "slow_system", "quasi_steady_deflection",
           "fast_matrices", "fast_subsystem"]


def _check_arm(arm):
    check_instance("arm", arm, TLFM)


def epsilon(arm):
    """Perturbation parameter epsilon = 1 / (smallest modal stiffness) (1/(N/m)).

    The paper takes 1/epsilon as "the smallest value of the stiffness constant matrix K",
    which depends on the mode normalisation: here the clamped-mass modes are normalised to
    the link mass m_i (`tlfmctl.modes`), so K_2 = diag(omega_ij^2 m_i) and
    1/epsilon = min_ij omega_ij^2 m_i.

    Parameters
    ----------
    arm : TLFM

    Returns
    -------
    float

    Examples
    --------
    >>> from tlfmctl import TLFM
    >>> round(1 / epsilon(TLFM()), 2)  # N/m: omega_11^2 m_1
    61.33
    """
    _check_arm(arm)
    return float(1.0 / np.diag(arm.stiffness_matrix)[2:].min())


def scaled_stiffness(arm):
    """K_s = epsilon K_2 (eq. 9), whose smallest entry is 1.

    Examples
    --------
    >>> from tlfmctl import TLFM
    >>> float(np.diag(scaled_stiffness(TLFM())).min())
    1.0
    """
    _check_arm(arm)
    return epsilon(arm) * arm.stiffness_matrix[2:, 2:]


def partition(arm, theta2):
    """Blocks B11, B12, B21, B22 of B = N^-1 at rest (eta = 0) and elbow angle theta2 (eq. 6).

    Parameters
    ----------
    arm : TLFM
    theta2 : float
        Elbow angle (rad). N at eta = 0 depends on theta2 only.

    Returns
    -------
    tuple of ndarray
        (B11 (2x2), B12 (2xm), B21 (mx2), B22 (mxm)), m = n1 + n2.

    Examples
    --------
    >>> from tlfmctl import TLFM
    >>> [b.shape for b in partition(TLFM(), 0.0)]
    [(2, 2), (2, 4), (4, 2), (4, 4)]
    """
    _check_arm(arm)
    theta2 = check_real("theta2", theta2)
    b = np.linalg.inv(arm.mass_matrix(arm.rest_state(theta2)))
    return b[:2, :2], b[:2, 2:], b[2:, :2], b[2:, 2:]


def slow_mass_matrix(arm, theta2):
    """M_s = (B11 - B12 B22^-1 B21)^-1 (eq. 6), the rigid arm's inertia N_theta,theta.

    Computed as the Schur complement of eq. (6), not by taking the block of N, so that the
    identity M_s = N_theta,theta is something the tests can check.

    Examples
    --------
    >>> from tlfmctl import TLFM
    >>> arm = TLFM()
    >>> bool(np.allclose(slow_mass_matrix(arm, 0.3), arm.mass_matrix(arm.rest_state(0.3))[:2, :2]))
    True
    """
    b11, b12, b21, b22 = partition(arm, theta2)
    return np.linalg.inv(b11 - b12 @ np.linalg.solve(b22, b21))


def slow_bias_forces(arm, theta, dtheta):
    """h_s at eta = 0, eta' = 0: the Coriolis/centrifugal torques of the slow arm (N m).

    Examples
    --------
    >>> from tlfmctl import TLFM
    >>> slow_bias_forces(TLFM(), [0.0, 0.0], [0.0, 0.0])
    array([0., 0.])
    """
    _check_arm(arm)
    q = np.zeros(arm.n_dof)
    qd = np.zeros(arm.n_dof)
    q[:2] = check_array("theta", theta, (2,))
    qd[:2] = check_array("dtheta", dtheta, (2,))
    return arm.bias_forces(q, qd)[:2]


class SlowTerms:
    """The barred (eta = 0, eta' = 0) terms of eqs. (12)-(14), cheap enough for a
    controller's inner loop.

    At eta = 0 the mass matrix is N_0 + cos(theta2) P and the bias forces are
    sin(theta2) T(q', q') with q' = [theta', 0] (see `tlfmctl.model`), so every barred
    quantity is a handful of small products; only the two joint columns of N are needed.
    Built once per arm.

    Parameters
    ----------
    arm : TLFM
    """

    def __init__(self, arm):
        _check_arm(arm)
        n = arm.n_dof
        self.n_dof = n
        n0, p, _ = arm.mass_matrix_terms()
        self._n0 = n0[:, :2].copy()
        self._p = p[:, :2].copy()
        # at eta = 0 only the joint rates move: keep the joint-rate block of the tensor
        self._t = arm.rest_bias_tensor()[:, :2, :2].reshape(n, 4).copy()
        self.joint_damping = np.diag(arm.damping_matrix)[:2].copy()
        self._ks = np.diag(scaled_stiffness(arm)).copy()
        # The joint rows as plain floats, and the tensor's two cross terms summed (h is
        # quadratic in theta' alone at eta' = 0): the continuous loop's laws run on floats
        # (rigid_terms, quasi_steady_basis), several times cheaper than numpy on arrays
        # of two.
        t = self._t
        self._rigid = (tuple(self._n0[:2].ravel().tolist()), tuple(self._p[:2].ravel().tolist()),
                       tuple((t[:2, 0]).tolist()), tuple((t[:2, 1] + t[:2, 2]).tolist()),
                       tuple((t[:2, 3]).tolist()))
        self.quasi_steady_matrix = np.column_stack(
            [self._n0[2:], self._p[2:], -t[2:, 0], -(t[2:, 1] + t[2:, 2]), -t[2:, 3]]
        ) / self._ks[:, None]
        """Q, shape (n_dof - 2, 7): delta-bar = Q z with z from `quasi_steady_basis`."""
        self._damping = tuple(self.joint_damping.tolist())

    def joint_columns(self, theta2):
        """The two joint columns of N at eta = 0, shape (n_dof, 2): M_s on top, then
        N_eta,theta."""
        return self._n0 + math.cos(float(theta2)) * self._p

    def bias(self, theta2, dtheta):
        """h at eta = 0, eta' = 0, shape (n_dof,): the joint rows are h_s, the others h_f."""
        a, b = float(dtheta[0]), float(dtheta[1])
        return math.sin(float(theta2)) * (self._t @ np.array([a * a, a * b, a * b, b * b]))

    def rigid_terms(self, theta2, w1, w2):
        """M_s and h_s at eta = 0 as six floats ``(m11, m12, m21, m22, h1, h2)``, with
        theta2 and the joint rates w1, w2 given as floats: the same quantities as
        `joint_columns` and `bias`, for the laws' inner loops."""
        return self._rigid_at(math.cos(theta2), math.sin(theta2), w1 * w1, w1 * w2, w2 * w2)

    def _rigid_at(self, c, s, aa, ab, bb):
        """`rigid_terms` from cos theta2, sin theta2 and the rates' products."""
        (a11, a12, a21, a22), (p11, p12, p21, p22), t0, t1, t2 = self._rigid
        return (a11 + c * p11, a12 + c * p12, a21 + c * p21, a22 + c * p22,
                s * (t0[0] * aa + t1[0] * ab + t2[0] * bb),
                s * (t0[1] * aa + t1[1] * ab + t2[1] * bb))

    def quasi_steady_basis(self, theta2, w1, w2, tau1, tau2):
        """The seven numbers z with delta-bar = `quasi_steady_matrix` @ z (eq. 12), from
        floats: ``(i1, i2, c i1, c i2, s w1^2, s w1 w2, s w2^2)``, with c, s the cosine
        and sine of theta2 and i = M_s^-1 (D_1 theta' + h_s - tau_s). A law that applies
        a fixed matrix to delta-bar folds it into `quasi_steady_matrix` once."""
        c, s = math.cos(theta2), math.sin(theta2)
        aa, ab, bb = w1 * w1, w1 * w2, w2 * w2
        m11, m12, m21, m22, h1, h2 = self._rigid_at(c, s, aa, ab, bb)
        d1, d2 = self._damping
        r1, r2 = d1 * w1 + h1 - tau1, d2 * w2 + h2 - tau2
        det = m11 * m22 - m12 * m21
        i1, i2 = (m22 * r1 - m12 * r2) / det, (m11 * r2 - m21 * r1) / det
        return np.array([i1, i2, c * i1, c * i2, s * aa, s * ab, s * bb])

    def slow_accelerations(self, theta, dtheta, tau_s):
        """theta'' of eq. (14)."""
        cols = self.joint_columns(theta[1])
        h = self.bias(theta[1], dtheta)
        return _solve2(cols[:2], tau_s - h[:2] - self.joint_damping * dtheta)

    def quasi_steady(self, theta, dtheta, tau_s):
        """delta-bar of eq. (12), written with B22^-1 B21 = -N_eta,theta N_theta,theta^-1
        (block inversion) so that no n x n inverse is needed:
        delta-bar = K_s^-1 (N_eta,theta M_s^-1 (D_1 theta' + h_s - tau_s) - h_f)."""
        cols = self.joint_columns(theta[1])
        h = self.bias(theta[1], dtheta)
        inner = _solve2(cols[:2], self.joint_damping * dtheta + h[:2] - tau_s)
        return (cols[2:] @ inner - h[2:]) / self._ks


_SLOW_TERMS = weakref.WeakKeyDictionary()
_SLOW_TERMS_LOCK = threading.Lock()


def slow_terms(arm):
    """The `SlowTerms` of an arm, built once and shared by every block made from it.

    The memo is keyed weakly by the arm object, so it neither writes into the arm nor
    keeps it alive.

    Examples
    --------
    >>> from tlfmctl import TLFM
    >>> arm = TLFM()
    >>> slow_terms(arm) is slow_terms(arm)
    True
    """
    _check_arm(arm)
    with _SLOW_TERMS_LOCK:
        terms = _SLOW_TERMS.get(arm)
        if terms is None:
            terms = _SLOW_TERMS[arm] = SlowTerms(arm)
    return terms


def _solve2(m, v):
    """Solve a 2 x 2 system by Cramer's rule (M_s is well conditioned: it is the rigid
    arm's inertia), several times cheaper than a LAPACK call at this size."""
    det = m[0, 0] * m[1, 1] - m[0, 1] * m[1, 0]
    return np.array([m[1, 1] * v[0] - m[0, 1] * v[1], m[0, 0] * v[1] - m[1, 0] * v[0]]) / det


def slow_system(arm, name="slow"):
    """The slow (rigid) subsystem of eq. (14) as a `control.NonlinearIOSystem`.

    theta'' = M_s^-1 (-D_1 theta' - h_s + tau_s), with M_s and h_s at eta = 0.

    Parameters
    ----------
    arm : TLFM
    name : str
        System name.

    Returns
    -------
    control.NonlinearIOSystem
        Inputs ``tau_s[0], tau_s[1]`` (N m); states and outputs ``theta[0], theta[1],
        dtheta[0], dtheta[1]`` (rad, rad/s).

    Examples
    --------
    >>> from tlfmctl import TLFM
    >>> sys = slow_system(TLFM())
    >>> sys.input_labels, sys.output_labels
    (['tau_s[0]', 'tau_s[1]'], ['theta[0]', 'theta[1]', 'dtheta[0]', 'dtheta[1]'])
    """
    terms = slow_terms(arm)

    def update(t, x, u, params):
        return np.concatenate([x[2:], terms.slow_accelerations(x[:2], x[2:], u)])

    labels = ["theta[0]", "theta[1]", "dtheta[0]", "dtheta[1]"]
    return ct.nlsys(update, None, inputs=["tau_s[0]", "tau_s[1]"], states=labels,
                    outputs=labels, name=name)


def quasi_steady_deflection(arm, theta, dtheta, tau_s):
    """delta-bar of eq. (12), the deflection the slow motion holds the links at.

    delta-bar = -K_s^-1 B22^-1 (B21 D_1 theta' + B21 h_s + B22 h_f - B21 tau_s), all
    evaluated at eta = 0, eta' = 0. The modal coordinates themselves are
    eta-bar = epsilon delta-bar (m).

    Parameters
    ----------
    arm : TLFM
    theta, dtheta : array_like, shape (2,)
        Joint angles (rad) and rates (rad/s).
    tau_s : array_like, shape (2,)
        Slow torque (N m).

    Returns
    -------
    ndarray, shape (n1 + n2,)
        delta-bar, in the scaled units of eq. (9).

    Examples
    --------
    >>> from tlfmctl import TLFM
    >>> arm = TLFM()
    >>> d = quasi_steady_deflection(arm, [0, 0], [0, 0], [1.0, 0.0])
    >>> b11, b12, b21, b22 = partition(arm, 0.0)
    >>> bool(np.allclose(scaled_stiffness(arm) @ d, np.linalg.solve(b22, b21 @ [1.0, 0.0])))
    True
    """
    _check_arm(arm)
    theta = check_array("theta", theta, (2,))
    dtheta = check_array("dtheta", dtheta, (2,))
    tau_s = check_array("tau_s", tau_s, (2,))
    q = np.zeros(arm.n_dof)
    qd = np.zeros(arm.n_dof)
    q[:2] = theta
    qd[:2] = dtheta
    b = np.linalg.inv(arm.mass_matrix(q))
    b21, b22 = b[2:, :2], b[2:, 2:]
    h = arm.bias_forces(q, qd)
    d1 = np.diag(arm.damping_matrix)[:2]
    inner = b21 @ (d1 * dtheta + h[:2] - tau_s) + b22 @ h[2:]
    return -np.linalg.solve(scaled_stiffness(arm), np.linalg.solve(b22, inner))


def fast_matrices(arm, theta2, timescale="fast", damping=False):
    """A_f, B_f of the fast subsystem (eq. 15) frozen at elbow angle theta2.

    A_f = [[0, I], [-B22 K_s, 0]], B_f = [[0], [B21]] on the fast time scale
    gamma = t / sqrt(epsilon); on real time both are divided by sqrt(epsilon).

    Parameters
    ----------
    arm : TLFM
    theta2 : float
        Elbow angle of the slow configuration (rad).
    timescale : {"fast", "real"}
    damping : bool
        If True, keep the modal damping term -B22 D_2 sqrt(epsilon) x_2 that eq. (15) drops
        (it is of the same order as the others when D_2 comes from a damping ratio).

    Returns
    -------
    A, B : ndarray
        Shapes (2m, 2m) and (2m, 2), m = n1 + n2.

    Examples
    --------
    >>> from tlfmctl import TLFM
    >>> a, b = fast_matrices(TLFM(), 0.0)
    >>> a.shape, b.shape
    ((8, 8), (8, 2))
    """
    if timescale not in ("fast", "real"):
        raise ValueError(f"timescale must be 'fast' or 'real', got {timescale!r}")
    damping = check_bool("damping", damping)
    _, _, b21, b22 = partition(arm, theta2)
    m = b22.shape[0]
    a = np.zeros((2 * m, 2 * m))
    a[:m, m:] = np.eye(m)
    a[m:, :m] = -b22 @ scaled_stiffness(arm)
    if damping:
        a[m:, m:] = -b22 @ arm.damping_matrix[2:, 2:] * np.sqrt(epsilon(arm))
    b = np.zeros((2 * m, 2))
    b[m:] = b21
    if timescale == "real":
        scale = 1.0 / np.sqrt(epsilon(arm))
        a, b = a * scale, b * scale
    return a, b


def fast_subsystem(arm, theta2, timescale="fast", damping=False, name=None):
    """The fast subsystem of eq. (15) as a `control.StateSpace` with named signals.

    Parameters
    ----------
    arm : TLFM
    theta2 : float
        Elbow angle the slow configuration is frozen at (rad).
    timescale : {"fast", "real"}
        "fast" is the boundary-layer time gamma = t / sqrt(epsilon) of eq. (15); "real"
        divides A_f and B_f by sqrt(epsilon), for comparison with the full arm in seconds.
    damping : bool
        Keep the modal damping that eq. (15) drops (see `fast_matrices`).
    name : str, optional

    Returns
    -------
    control.StateSpace
        States and outputs ``x1[j]`` (delta - delta-bar) and ``x2[j]``
        (sqrt(epsilon) delta'), j over all modes; inputs ``tau_f[0], tau_f[1]``.

    Examples
    --------
    >>> from tlfmctl import TLFM
    >>> arm = TLFM()
    >>> sys = fast_subsystem(arm, 0.0, timescale="real")
    >>> wn = np.sort(np.abs(np.linalg.eigvals(sys.A)))[::2]
    >>> bool(np.allclose(wn, arm.natural_frequencies(0.0, "free")))
    True
    """
    a, b = fast_matrices(arm, theta2, timescale, damping)
    m = a.shape[0] // 2
    states = [f"x1[{j}]" for j in range(m)] + [f"x2[{j}]" for j in range(m)]
    if name is None:  # python-control forbids '.' in names: theta2 in whole degrees
        name = f"fast_{timescale}_{np.degrees(float(theta2)):+.0f}deg"
    return ct.ss(a, b, np.eye(2 * m), np.zeros((2 * m, 2)), inputs=["tau_f[0]", "tau_f[1]"],
                 states=states, outputs=states, name=name)
