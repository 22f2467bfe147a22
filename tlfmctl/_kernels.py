"""The sampled-data engine's inner loop, compiled: the arm's q'' and its RK4 and ROS2
steps under a held torque, for B members at once (numba, `cache=True`); and the
continuous runs' plant right-hand side for one state (`state_derivative`, 6 to 7 times
cheaper a call than the numpy path, measured 2026-12-21).

Between two samples a digital run integrates the arm with 4 to 40 sub-steps, each 4
(RK4) or 2 (ROS2) evaluations of q''. As numpy calls each evaluation cost 25 to 65 us
whatever the batch size below a few hundred (the cost is the calls, not the
arithmetic), which made a single 10 s run at 500 Hz take seconds. Here one call
advances every member by a chunk of sub-steps, with the same equations, tables and
rules as `tlfmctl.engine.ArmBatch.accelerations` and `tlfmctl.stepping.held_stepper`.

The arithmetic is the numpy path's, summed in loop order: a member's result agrees
with the numpy path to round-off (the tests hold it to 1e-12 relative for q'' and to
1e-9 for a whole run), and it is the same bit for bit whatever the batch it runs in,
because every member is computed alone, in the same order.
"""

import math

import numba
import numpy as np

from .model import COULOMB_SMOOTHING

__all__ = ["tables", "accelerations", "state_derivative", "rk4_steps", "ros2_matrix",
           "ros2_steps"]

_V_S = COULOMB_SMOOTHING
ROS2_GAMMA = 1 + 1 / math.sqrt(2)
"""gamma of ROS2, `tlfmctl.stepping.ROSENBROCK_GAMMA` (which is this one)."""

ROS2_RATE_TOLERANCE = COULOMB_SMOOTHING
"""Largest difference (rad/s) between a ROS2 step's joint rates and its embedded
first-order solution's before the step is taken again in finer steps (`_held_steps`):
v_s, the width of the friction's sign, which a step must resolve where a joint sticks or
slips (`tlfmctl.stepping.ROSENBROCK_STEP`)."""

ROS2_MOST_SPLITS = 64
"""Most finer steps one ROS2 step is taken again in."""


def tables(arms):
    """The model tables of B arms of one mode count, stacked on a leading member axis:
    (n0 (B, n, n), nt (B, ng, n n), ht (B, n n, ng n), k (B, n), d (B, n), c (B, 2), hti
    (B, n n, ng n + 1)), ng = 2 n - 2: `TLFM`'s constant mass term, its trig-term tables,
    the Christoffel table, stiffness, damping and Coulomb friction (zero where there is
    none), and where the Christoffel table is not zero (`_nonzero`: 14 % of it with 2
    modes a link, 8 % with 4). The kernels sum its nonzero terms alone, in the dense
    table's order: a term skipped adds a zero, so the sums are the dense ones bit for bit
    (the arm's state finite), q'' at 0.55 to 0.9 of their cost."""
    stacks = (np.stack([a._n0 for a in arms]), np.stack([a._n_table for a in arms]),
              np.stack([a._h_table for a in arms]), np.stack([a._k_diag for a in arms]),
              np.stack([a._d_diag for a in arms]),
              np.stack([np.zeros(2) if a._coulomb is None else a._coulomb for a in arms]))
    n0, nt, ht, k, d, c = (np.ascontiguousarray(t, dtype=float) for t in stacks)
    return n0, nt, ht, k, d, c, _nonzero(ht)


def _nonzero(table):
    """Where the rows of B stacked tables (B, rows, width) are not zero: (B, rows, width
    + 1) integers, a row's count first, then its nonzero columns in order (the rest of
    the row unused)."""
    nonzero = table != 0
    index = np.empty(table.shape[:2] + (table.shape[2] + 1,), dtype=np.int64)
    index[..., 0] = nonzero.sum(axis=-1)
    index[..., 1:] = np.argsort(~nonzero, axis=-1, kind="stable")
    return index


@numba.njit(cache=True)
def _scratch(n):
    """Work arrays of `_qdd` for n degrees of freedom: the mass matrix, the trig terms
    and the Christoffel forms."""
    return np.empty((n, n)), np.empty(2 * n - 2), np.empty((2 * n - 2) * n)


@numba.njit(cache=True)
def _qdd(arm, q, qd, tau0, tau1, out, mass, g, forms):
    """q'' of one member at (q, q'), joint torques (tau0, tau1), into `out`: the terms of
    `TLFM.accelerations` (mass from the trig terms, bias from the Christoffel table,
    stiffness, damping, smoothed Coulomb friction) and a Cholesky solve; `arm` is one
    member's `tables`, `mass`, `g` and `forms` scratch (`_scratch`). Its parts (`_mass`,
    `_forms`, `_forces`, `_cholesky`, `_solve`) are what `ros2_matrix` reuses between the
    Jacobian's columns: the forms depend on q' alone, the mass on q alone."""
    _mass(arm, q, mass, g)
    _forms(arm, qd, forms)
    _forces(arm, q, qd, tau0, tau1, out, g, forms)
    _cholesky(mass)
    _solve(mass, out)


@numba.njit(cache=True, inline="always")
def _mass(arm, q, mass, g):
    """The trig terms g of q and the mass matrix from them, its lower triangle."""
    n0, nt = arm[0], arm[1]
    n = q.shape[0]
    m = n - 2
    cs = math.cos(q[1])
    sn = math.sin(q[1])
    g[0] = cs
    g[1] = sn
    for i in range(m):
        g[2 + i] = cs * q[2 + i]
        g[2 + m + i] = sn * q[2 + i]
    ng = 2 + 2 * m
    for i in range(n):
        for j in range(i + 1):   # the lower triangle: all the Cholesky factor reads
            v = n0[i, j]
            for l in range(ng):
                v += g[l] * nt[l, i * n + j]
            mass[i, j] = v


@numba.njit(cache=True, inline="always")
def _forms(arm, qd, forms):
    """The Christoffel forms of q': (q'_a q'_e) @ the table, row by row of it."""
    ht, hti = arm[2], arm[6]
    n = qd.shape[0]
    width = ht.shape[1]
    for col in range(width):
        forms[col] = 0.0
    for a in range(n):
        for e in range(n):
            w = qd[a] * qd[e]
            row = a * n + e
            for p in range(hti[row, 0]):
                col = hti[row, 1 + p]
                forms[col] += w * ht[row, col]


@numba.njit(cache=True, inline="always")
def _forces(arm, q, qd, tau0, tau1, out, g, forms):
    """The generalised forces at (q, q') into `out`: the torques less the bias (the trig
    terms g on the forms), stiffness, damping and smoothed Coulomb friction."""
    k, d, c = arm[3], arm[4], arm[5]
    n = q.shape[0]
    ng = g.shape[0]
    for j in range(n):
        v = 0.0
        for l in range(ng):
            v += g[l] * forms[l * n + j]
        out[j] = v
    for j in range(n):
        out[j] = -out[j] - k[j] * q[j] - d[j] * qd[j]
    out[0] += tau0 - c[0] * math.tanh(qd[0] / _V_S)
    out[1] += tau1 - c[1] * math.tanh(qd[1] / _V_S)


@numba.njit(cache=True, inline="always")
def _cholesky(mass):
    """mass = L L^T, the lower triangle of `mass` overwritten by L."""
    n = mass.shape[0]
    for j in range(n):
        v = mass[j, j]
        for p in range(j):
            v -= mass[j, p] * mass[j, p]
        v = math.sqrt(v)
        mass[j, j] = v
        for i in range(j + 1, n):
            w = mass[i, j]
            for p in range(j):
                w -= mass[i, p] * mass[j, p]
            mass[i, j] = w / v


@numba.njit(cache=True, inline="always")
def _solve(mass, out):
    """out <- M^-1 out through the Cholesky factor in `mass`'s lower triangle."""
    n = mass.shape[0]
    for i in range(n):
        v = out[i]
        for p in range(i):
            v -= mass[i, p] * out[p]
        out[i] = v / mass[i, i]
    for i in range(n - 1, -1, -1):
        v = out[i]
        for p in range(i + 1, n):
            v -= mass[p, i] * out[p]
        out[i] = v / mass[i, i]


@numba.njit(cache=True)
def accelerations(n0, nt, ht, k, d, c, hti, q, qd, tau):
    """q'' of B members at M states each: q, qd (B, M, n), tau (B, M, 2); the tables
    as `ArmBatch` stacks them (`tables`)."""
    b, m, n = q.shape
    out = np.empty((b, m, n))
    mass, g, forms = _scratch(n)
    for i in range(b):
        arm = (n0[i], nt[i], ht[i], k[i], d[i], c[i], hti[i])
        for j in range(m):
            _qdd(arm, q[i, j], qd[i, j], tau[i, j, 0], tau[i, j, 1], out[i, j], mass, g,
                 forms)
    return out


@numba.njit(cache=True)
def state_derivative(n0, nt, ht, k, d, c, hti, x, tau0, tau1):
    """x' = (q', q'') of one arm at x = (q, q') (2 n), joint torques (tau0, tau1); the
    tables of one member (`tables` without the member axis). What the continuous runs
    integrate for the plant (`tlfmctl.closedloop.FusedClosedLoop`); the plant block of
    `tlfmctl.controllers.plant_system` computes the same with numpy."""
    mass, g, forms = _scratch(x.shape[0] // 2)
    out = np.empty(x.shape[0])
    tau = np.empty(2)
    tau[0] = tau0
    tau[1] = tau1
    _rhs((n0, nt, ht, k, d, c, hti), x, tau, 0.0, out, mass, g, forms)   # no disturbance
    return out


@numba.njit(cache=True)
def _rhs(arm, x, tau, amp, out, mass, g, forms):
    """x' = (q', q'') of one member, the paper's disturbance amp sin(pi theta_i)
    sin(pi theta_i') added to the held torque (amp 0: none)."""
    n = x.shape[0] // 2
    for i in range(n):
        out[i] = x[n + i]
    t0 = tau[0] + amp * math.sin(math.pi * x[0]) * math.sin(math.pi * x[n])
    t1 = tau[1] + amp * math.sin(math.pi * x[1]) * math.sin(math.pi * x[n + 1])
    _qdd(arm, x[:n], x[n:], t0, t1, out[n:], mass, g, forms)


@numba.njit(cache=True)
def rk4_steps(n0, nt, ht, k, d, c, hti, x, tau, h, amp, steps, skip):
    """`steps` classical RK4 steps of h for every member not in `skip`: x (B, 2 n) is
    advanced in place."""
    none = np.empty((0, 0, 0))
    _held_steps(n0, nt, ht, k, d, c, hti, none, np.empty((0, 0), dtype=np.int64),
                none, np.empty((0, 0)), none, none, x, tau, h, amp, steps, skip, False)


@numba.njit(cache=True)
def _held_steps(n0, nt, ht, k, d, c, hti, lu, piv, z, slope, jac, inv, x, tau, h, amp,
                steps, skip, ros2):
    """`steps` steps of h under the held torque for every member not in `skip`, x (B, 2 n)
    advanced in place: ROS2 on the sample's matrices of `ros2_matrix` (`ros2`; W = I -
    gamma h J with the friction columns of J at each step's own state, k1 = W^-1 f(x),
    k2 = W^-1 (f(x + h k1) - 2 k1), x + h (1.5 k1 + 0.5 k2)), else classical RK4. A ROS2
    step whose joint rates differ from its embedded first-order solution's (h (k1 + k2)
    / 2) by more than `ROS2_RATE_TOLERANCE` is taken again as m steps of h / m
    (`_fine_steps`, m from that difference)."""
    b, size = x.shape
    n = size // 2
    mass, g, forms = _scratch(n)
    k1 = np.empty(size)
    k2 = np.empty(size)
    k3 = np.empty(size)
    k4 = np.empty(size)
    y = np.empty(size)
    change = np.empty(2)
    start = np.empty(size)
    w = np.empty((size, size))
    pv = np.empty(size, dtype=np.int64)
    gh = ROS2_GAMMA * h
    for i in range(b):
        arm = (n0[i], nt[i], ht[i], k[i], d[i], c[i], hti[i])
        if skip[i]:
            continue
        xi = x[i]
        for _ in range(steps):
            _rhs(arm, xi, tau[i], amp, k1, mass, g, forms)
            if ros2:
                for j in range(size):
                    start[j] = xi[j]
                for j in range(2):
                    change[j] = gh * (_friction_slope(c[i][j], xi[n + j]) - slope[i, j])
                _ros2_stages(arm, xi, tau[i], amp, h, lu[i], piv[i], z[i], change, k1, k2, y,
                             mass, g, forms)
                miss = max(abs(k1[n] + k2[n]), abs(k1[n + 1] + k2[n + 1])) * h / 2
                if miss > ROS2_RATE_TOLERANCE:
                    m = min(ROS2_MOST_SPLITS, math.ceil(math.sqrt(miss / ROS2_RATE_TOLERANCE)))
                    for j in range(size):
                        xi[j] = start[j]
                    _fine_steps(arm, xi, tau[i], amp, jac[i], inv[i], slope[i], c[i], h / m,
                                m, k1, k2, y, w, pv, mass, g, forms)
                continue
            for j in range(size):
                y[j] = xi[j] + h / 2 * k1[j]
            _rhs(arm, y, tau[i], amp, k2, mass, g, forms)
            for j in range(size):
                y[j] = xi[j] + h / 2 * k2[j]
            _rhs(arm, y, tau[i], amp, k3, mass, g, forms)
            for j in range(size):
                y[j] = xi[j] + h * k3[j]
            _rhs(arm, y, tau[i], amp, k4, mass, g, forms)
            for j in range(size):
                xi[j] = xi[j] + h / 6 * (k1[j] + 2 * k2[j] + 2 * k3[j] + k4[j])


@numba.njit(cache=True)
def _friction_slope(c, v):
    """d/dv of the smoothed Coulomb friction c tanh(v / v_s): c sech^2(v / v_s) / v_s."""
    t = math.tanh(v / _V_S)
    return c * (1.0 - t * t) / _V_S


@numba.njit(cache=True, inline="always")
def _moved_qdd(arm, y, col, tau0, tau1, out, mass, g, forms, moved, g_moved, forms_moved):
    """q'' at y, a state moved from x in its entry `col` alone, into `out`, as `_qdd`
    computes it operation for operation, from the parts that move: a position column
    moves the mass (into `moved`, `g_moved`) and not x's forms, a rate column the forms
    (into `forms_moved`) and not x's mass (`mass`: x's Cholesky factor, `g`)."""
    n = y.shape[0] // 2
    if col < n:
        _mass(arm, y[:n], moved, g_moved)
        _forces(arm, y[:n], y[n:], tau0, tau1, out, g_moved, forms)
        _cholesky(moved)
        _solve(moved, out)
    else:
        _forms(arm, y[n:], forms_moved)
        _forces(arm, y[:n], y[n:], tau0, tau1, out, g, forms_moved)
        _solve(mass, out)


@numba.njit(cache=True)
def ros2_matrix(n0, nt, ht, k, d, c, hti, x, tau, h):
    """What ROS2's steps in a sample are built from, for every member at the sample's
    first state x: (lu (B, 2n, 2n), piv (B, 2n), z (B, 2n, 2), slope (B, 2), jac (B, n,
    2n), inv (B, n, 2)). jac holds the q'' rows of J, the Jacobian of the held arm
    (central differences of step 1e-7 max(1, |x_j|), the disturbance left out, as
    `held_stepper`); lu, piv factorise A = I - gamma h J (LU with partial pivoting, as
    LAPACK's getrf); inv holds M^-1's joint columns (dq''/dtau: q'' is linear in the
    torques); slope the joints' friction slopes (`_friction_slope`); z = A^-1 u_j, u_j
    zero on q' and inv's column j on q''. A step's own matrix W = A + gamma h (s_j(x) -
    slope_j) u_j e_(n+j)^T, its friction columns at its own state, is solved through A's
    factors (`_w_solve`): a joint that begins to stick within the sample is stiff there
    (F / v_s on joint 2's inertia, about 3e6 1/s), and with A alone the steps were a
    chaotic map (`tlfmctl.stepping.ROSENBROCK_STEP`). jac and inv build the matrices of
    the finer steps (`_fine_steps`).

    Each perturbed q'' is `_qdd`'s, operation for operation, from the parts that move:
    the forms depend on q' alone and the mass on q alone, so a position column reuses
    the sample's forms, a rate column and the torque columns its mass's factor (the
    Jacobian bit for bit what 28 calls of `_qdd` gave, at 0.6 of their cost)."""
    b, size = x.shape
    n = size // 2
    mass, g, forms = _scratch(n)          # at the sample's state
    moved, g_moved, forms_moved = _scratch(n)   # at a column's perturbed state
    plus = np.empty(n)
    minus = np.empty(n)
    y = np.empty(size)
    gh = ROS2_GAMMA * h
    lu = np.zeros((b, size, size))
    piv = np.zeros((b, size), dtype=np.int64)
    z = np.zeros((b, size, 2))
    slope = np.zeros((b, 2))
    jac = np.zeros((b, n, size))
    inv = np.zeros((b, n, 2))
    column = np.empty(size)
    for i in range(b):
        arm = (n0[i], nt[i], ht[i], k[i], d[i], c[i], hti[i])
        a = lu[i]
        for j in range(size):
            a[j, j] = 1.0
        for j in range(n):
            a[j, n + j] = -gh
        xi = x[i]
        _mass(arm, xi[:n], mass, g)
        _cholesky(mass)
        _forms(arm, xi[n:], forms)
        for col in range(size):
            e = 1e-7 * max(1.0, abs(xi[col]))
            for j in range(size):
                y[j] = xi[j]
            for sign in range(2):
                y[col] = xi[col] + e if sign == 0 else xi[col] - e
                out = plus if sign == 0 else minus
                _moved_qdd(arm, y, col, tau[i, 0], tau[i, 1], out, mass, g, forms, moved,
                           g_moved, forms_moved)
            for j in range(n):
                jac[i, j, col] = (plus[j] - minus[j]) / (2 * e)
                a[n + j, col] -= gh * jac[i, j, col]
        _lu_factor(a, piv[i])
        for col in range(2):
            e0 = 1.0 if col == 0 else 0.0
            e1 = 1.0 - e0
            t0, t1 = tau[i, 0], tau[i, 1]
            _forces(arm, xi[:n], xi[n:], t0 + e0, t1 + e1, plus, g, forms)
            _solve(mass, plus)
            _forces(arm, xi[:n], xi[n:], t0 - e0, t1 - e1, minus, g, forms)
            _solve(mass, minus)
            for j in range(n):
                inv[i, j, col] = (plus[j] - minus[j]) / 2
                column[j] = 0.0
                column[n + j] = inv[i, j, col]
            _lu_solve(a, piv[i], column)
            for j in range(size):
                z[i, j, col] = column[j]
            slope[i, col] = _friction_slope(c[i][col], xi[n + col])
    return lu, piv, z, slope, jac, inv


@numba.njit(cache=True)
def qdd_jacobian(n0, nt, ht, k, d, c, hti, x, tau):
    """d q''/d x at a held torque (B, n, 2n) and d q''/d tau (B, n, 2) of every member
    at x (B, 2n), tau (B, 2): forward differences of step 1.5e-8 max(1e-3, |x_j|), each
    perturbed q'' from the parts that move (as `ros2_matrix`'s), and M^-1's joint
    columns exactly (q'' is linear in the torques). The batched continuous engine's
    Jacobian (`tlfmctl.closedloop.batch`)."""
    b, size = x.shape
    n = size // 2
    mass, g, forms = _scratch(n)
    moved, g_moved, forms_moved = _scratch(n)
    base = np.empty(n)
    out = np.empty(n)
    y = np.empty(size)
    jac = np.zeros((b, n, size))
    inv = np.zeros((b, n, 2))
    for i in range(b):
        arm = (n0[i], nt[i], ht[i], k[i], d[i], c[i], hti[i])
        xi = x[i]
        _mass(arm, xi[:n], mass, g)
        _forms(arm, xi[n:], forms)
        _forces(arm, xi[:n], xi[n:], tau[i, 0], tau[i, 1], base, g, forms)
        _cholesky(mass)
        _solve(mass, base)
        for col in range(size):
            e = 1.5e-8 * max(1e-3, abs(xi[col]))
            for j in range(size):
                y[j] = xi[j]
            y[col] = xi[col] + e
            e = y[col] - xi[col]          # the step as represented
            _moved_qdd(arm, y, col, tau[i, 0], tau[i, 1], out, mass, g, forms, moved,
                       g_moved, forms_moved)
            for j in range(n):
                jac[i, j, col] = (out[j] - base[j]) / e
        for col in range(2):
            for j in range(n):
                out[j] = 0.0
            out[col] = 1.0
            _solve(mass, out)
            for j in range(n):
                inv[i, j, col] = out[j]
    return jac, inv


@numba.njit(cache=True)
def _fine_steps(arm, x, tau, amp, jac, inv, slope, c, h, m, k1, k2, y, w, piv, mass, g,
                forms):
    """m ROS2 steps of h from x (advanced in place), each on its own W = I - gamma h J,
    J the sample's Jacobian (`jac`: its q'' rows) with the friction columns at the
    step's state, factorised there."""
    size = x.shape[0]
    n = size // 2
    gh = ROS2_GAMMA * h
    none, unchanged = np.zeros((size, 2)), np.zeros(2)
    for _ in range(m):
        for r in range(size):
            for col in range(size):
                w[r, col] = 0.0
            w[r, r] = 1.0
        for r in range(n):
            w[r, n + r] = -gh
            for col in range(size):
                w[n + r, col] -= gh * jac[r, col]
        for j in range(2):
            drop = _friction_slope(c[j], x[n + j]) - slope[j]
            for r in range(n):
                w[n + r, n + j] += gh * inv[r, j] * drop
        _lu_factor(w, piv)
        _rhs(arm, x, tau, amp, k1, mass, g, forms)
        _ros2_stages(arm, x, tau, amp, h, w, piv, none, unchanged, k1, k2, y, mass, g, forms)


@numba.njit(cache=True)
def _ros2_stages(arm, x, tau, amp, h, lu, piv, z, change, k1, k2, y, mass, g, forms):
    """A ROS2 step of h from x (advanced in place), k1 holding f(x): k1 = W^-1 f(x), k2 =
    W^-1 (f(x + h k1) - 2 k1), x + h (1.5 k1 + 0.5 k2), W^-1 through LU factors and the
    friction columns' correction (`_w_solve`; `change` zero: W is the factorised matrix
    itself). k1 and k2 are left for the caller's check of the joint rates."""
    size = x.shape[0]
    _w_solve(lu, piv, z, change, k1)
    for j in range(size):
        y[j] = x[j] + h * k1[j]
    _rhs(arm, y, tau, amp, k2, mass, g, forms)
    for j in range(size):
        k2[j] -= 2 * k1[j]
    _w_solve(lu, piv, z, change, k2)
    for j in range(size):
        x[j] = x[j] + h * (1.5 * k1[j] + 0.5 * k2[j])


@numba.njit(cache=True)
def _w_solve(lu, piv, z, change, v):
    """v <- W^-1 v for W = A + sum_j change_j u_j e_(n+j)^T (`ros2_matrix`), through A's
    factors and z = A^-1 [u_0 u_1] (Sherman-Morrison-Woodbury: a 2 x 2 system on the two
    joint-rate components)."""
    _lu_solve(lu, piv, v)
    if change[0] == 0.0 and change[1] == 0.0:
        return
    n = v.shape[0] // 2
    m00 = 1.0 + z[n, 0] * change[0]
    m01 = z[n, 1] * change[1]
    m10 = z[n + 1, 0] * change[0]
    m11 = 1.0 + z[n + 1, 1] * change[1]
    det = m00 * m11 - m01 * m10
    w0 = change[0] * (m11 * v[n] - m01 * v[n + 1]) / det
    w1 = change[1] * (m00 * v[n + 1] - m10 * v[n]) / det
    for j in range(v.shape[0]):
        v[j] -= z[j, 0] * w0 + z[j, 1] * w1


@numba.njit(cache=True)
def _lu_factor(a, piv):
    """a = P L U in place, partial pivoting, as LAPACK's getrf (piv its row swaps)."""
    size = a.shape[0]
    for col in range(size):
        p = col
        big = abs(a[col, col])
        for r in range(col + 1, size):
            if abs(a[r, col]) > big:
                big = abs(a[r, col])
                p = r
        piv[col] = p
        if p != col:
            for j in range(size):
                a[col, j], a[p, j] = a[p, j], a[col, j]
        for r in range(col + 1, size):
            a[r, col] /= a[col, col]
            f = a[r, col]
            for j in range(col + 1, size):
                a[r, j] -= f * a[col, j]


@numba.njit(cache=True)
def _lu_solve(a, piv, v):
    size = v.shape[0]
    for j in range(size):
        p = piv[j]
        if p != j:
            v[j], v[p] = v[p], v[j]
    for r in range(size):
        s = v[r]
        for j in range(r):
            s -= a[r, j] * v[j]
        v[r] = s
    for r in range(size - 1, -1, -1):
        s = v[r]
        for j in range(r + 1, size):
            s -= a[r, j] * v[j]
        v[r] = s / a[r, r]


@numba.njit(cache=True)
def ros2_steps(n0, nt, ht, k, d, c, hti, lu, piv, z, slope, jac, inv, x, tau, h, amp,
               steps, skip):
    """`steps` ROS2 steps of h on the sample's matrices of `ros2_matrix`, each step's W
    with the friction columns at its own state (`_w_solve`): k1 = W^-1 f(x), k2 = W^-1
    (f(x + h k1) - 2 k1), x + h (1.5 k1 + 0.5 k2); x advanced in place."""
    _held_steps(n0, nt, ht, k, d, c, hti, lu, piv, z, slope, jac, inv, x, tau, h, amp,
                steps, skip, True)
