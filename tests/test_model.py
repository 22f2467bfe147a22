"""The assumed-modes model against physics: definiteness, energy, limits, convergence, FEM."""

import warnings

import numpy as np
import pytest
from fem_reference import arm_frequencies
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from tlfmctl import TLFM, TLFMParams
from tlfmctl.params import DE_LUCA_SICILIANO_EXAMPLE

ARM = TLFM()


def _deflections(arm, unit, fraction):
    """Modal coordinates whose largest deflection along each link is fraction * l_i."""
    out = []
    for link, m in enumerate(arm.modes):
        d = unit[arm._d1 if link == 0 else arm._d2]
        x = np.linspace(0.0, m.length, 41)
        peak = np.abs(d @ m.shape(x)).max()
        # d / peak first: a subnormal d (hypothesis draws 2.2e-311) would overflow
        # fraction * length / peak to inf
        out.append(d / peak * fraction * m.length if peak > 1e-300 else 0.0 * d)
    return np.concatenate(out)


def _random_state(arm, rng, joint_speed=5.0, fraction=0.02):
    q = np.zeros(arm.n_dof)
    q[:2] = rng.uniform(-np.pi, np.pi, 2)
    q[2:] = _deflections(arm, rng.uniform(-1, 1, arm.n_dof), fraction)
    qd = np.zeros(arm.n_dof)
    qd[:2] = rng.uniform(-joint_speed, joint_speed, 2)
    # deflection rates of the size a joint swing excites: omega * deflection
    omega = np.concatenate([m.omega for m in arm.modes])
    qd[2:] = omega * _deflections(arm, rng.uniform(-1, 1, arm.n_dof), fraction)
    return q, qd


@settings(max_examples=60, deadline=None)
@given(st.sampled_from([(TLFMParams(), 2), (TLFMParams(), 4), (DE_LUCA_SICILIANO_EXAMPLE, 2),
                        (TLFMParams(payload_mass=0.5), 3)]),
       st.floats(-np.pi, np.pi), st.lists(st.floats(-1, 1), min_size=14, max_size=14),
       st.floats(0.0, 0.1))
def test_mass_matrix_symmetric_positive_definite(case, theta2, unit, fraction):
    """Over configurations and deflections up to 10 % of the link length (far beyond the
    rig's few millimetres, and the small-deflection range the closed form assumes)."""
    params, n_modes = case
    arm = TLFM(params, n_modes)
    q = np.zeros(arm.n_dof)
    q[1] = theta2
    q[2:] = _deflections(arm, np.array(unit[:arm.n_dof]), fraction)
    n = arm.mass_matrix(q)
    np.testing.assert_allclose(n, n.T, rtol=0, atol=1e-15)
    assert np.linalg.eigvalsh(n).min() > 0


def test_mass_matrix_is_first_order_kinetic_energy():
    """N(q) agrees with the exact kinetic energy of the arm (written here by quadrature
    over the links, exact rotations) to first order: the error falls like delta^2."""
    arm = TLFM(DE_LUCA_SICILIANO_EXAMPLE, 2)
    p = arm.params
    rng = np.random.default_rng(3)
    q0, _ = _random_state(arm, rng, fraction=0.05)
    xg, wg = np.polynomial.legendre.leggauss(40)

    def exact_mass(q):
        # Velocity Jacobians of every mass element, by complex-step differentiation.
        def positions(q):
            m1, m2 = arm.modes
            l1, l2 = p.link_length
            d1, d2 = q[2:4], q[4:6]
            th1, th2 = q[0], q[1]
            x1 = 0.5 * l1 * (xg + 1)
            x2 = 0.5 * l2 * (xg + 1)
            rot = lambda a: np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
            link1 = rot(th1) @ np.vstack([x1, d1 @ m1.shape(x1)])
            elbow = rot(th1) @ np.array([l1, d1 @ m1.tip_value])
            a2 = th1 + th2 + d1 @ m1.tip_slope
            link2 = elbow[:, None] + rot(a2) @ np.vstack([x2, d2 @ m2.shape(x2)])
            tip = elbow + rot(a2) @ np.array([l2, d2 @ m2.tip_value])
            angles = np.array([th1, a2, a2 + d2 @ m2.tip_slope])
            return link1, elbow, link2, tip, angles

        # Jacobian columns by complex-step differentiation (exact to round-off).
        h = 1e-30
        cols = []
        for e in np.eye(arm.n_dof):
            cols.append([np.imag(v) / h for v in positions(q + 1j * h * e)])
        weights1 = p.link_density[0] * 0.5 * p.link_length[0] * wg
        weights2 = p.link_density[1] * 0.5 * p.link_length[1] * wg
        n = np.zeros((arm.n_dof, arm.n_dof))
        for a in range(arm.n_dof):
            for b in range(arm.n_dof):
                ja, jb = cols[a], cols[b]
                n[a, b] = (np.sum(weights1 * np.sum(ja[0] * jb[0], axis=0))
                           + p.elbow_mass * ja[1] @ jb[1]
                           + np.sum(weights2 * np.sum(ja[2] * jb[2], axis=0))
                           + p.payload_mass * ja[3] @ jb[3]
                           + p.hub_inertia[0] * ja[4][0] * jb[4][0]
                           + p.hub_inertia[1] * ja[4][1] * jb[4][1]
                           + p.payload_inertia * ja[4][2] * jb[4][2])
        return n

    errors = []
    for scale in (1.0, 0.5, 0.25):
        q = q0.copy()
        q[2:] *= scale
        errors.append(np.abs(arm.mass_matrix(q) - exact_mass(q)).max())
    assert errors[0] > 1e-9  # the truncation is visible at 5 % deflection...
    assert errors[1] / errors[0] == pytest.approx(0.25, rel=0.1)  # ...and quadratic
    assert errors[2] / errors[1] == pytest.approx(0.25, rel=0.1)
    np.testing.assert_allclose(arm.mass_matrix(arm.rest_state(q0[1])),
                               exact_mass(arm.rest_state(q0[1])), atol=1e-13)


def test_bias_forces_are_christoffel_of_mass_matrix():
    """h = N' q' - grad(q'^T N q') / 2, with derivatives of N by central differences."""
    rng = np.random.default_rng(7)
    arm = TLFM(TLFMParams(), (2, 3))
    for _ in range(5):
        q, qd = _random_state(arm, rng)
        step = 1e-6
        dn = np.array([(arm.mass_matrix(q + step * e) - arm.mass_matrix(q - step * e))
                       / (2 * step) for e in np.eye(arm.n_dof)])
        expected = np.einsum("kij,k,j->i", dn, qd, qd) - 0.5 * np.einsum("ijk,j,k->i", dn,
                                                                          qd, qd)
        np.testing.assert_allclose(arm.bias_forces(q, qd), expected,
                                   atol=1e-7 * np.abs(expected).max())


def _integrate(arm, q0, qd0, torque, t_end, method="DOP853", rtol=1e-12):
    n = arm.n_dof

    def rhs(t, x):
        q, qd = x[:n], x[n:2 * n]
        tau = torque(t)
        qdd = arm.accelerations(q, qd, tau)
        power = qd[:2] @ tau - qd[2:] @ arm.damping_matrix[2:, 2:] @ qd[2:] \
            - qd[:2] @ arm.friction(qd)
        return np.concatenate([qd, qdd, [power]])

    x0 = np.concatenate([q0, qd0, [0.0]])
    return solve_ivp(rhs, (0.0, t_end), x0, method=method, rtol=rtol, atol=rtol * 0.1,
                     dense_output=True)


def test_energy_conserved_without_damping_or_torque():
    arm = TLFM(TLFMParams(modal_damping=0.0))
    rng = np.random.default_rng(11)
    q0, qd0 = _random_state(arm, rng, joint_speed=8.0)
    sol = _integrate(arm, q0, qd0, lambda t: np.zeros(2), 2.0)
    assert sol.success
    n = arm.n_dof
    energy = arm.energy(sol.y[:n].T, sol.y[n:2 * n].T)
    assert np.abs(energy - energy[0]).max() <= 1e-8 * energy[0]
    # and the motion is not trivial: the joints travelled several radians
    assert np.ptp(sol.y[0]) > 1.0


def test_energy_balance_with_torque_and_damping():
    """E(t) - E(0) = int theta'^T tau - q'^T D q' dt along the trajectory."""
    arm = TLFM(TLFMParams(modal_damping=0.05, joint_damping=(0.02, 0.005)))
    rng = np.random.default_rng(5)
    q0, qd0 = _random_state(arm, rng)
    torque = lambda t: np.array([0.5 * np.sin(7 * t), -0.1 * np.cos(11 * t)])
    sol = _integrate(arm, q0, qd0, torque, 2.0)
    n = arm.n_dof
    energy = arm.energy(sol.y[:n].T, sol.y[n:2 * n].T)
    work = sol.y[2 * n]
    scale = np.abs(energy).max()
    np.testing.assert_allclose(energy - energy[0], work, atol=1e-8 * scale)
    assert np.ptp(work) > 0.1 * scale  # the torques and damping did real work


def test_energy_balance_with_coulomb_friction():
    """E(t) - E(0) = int theta'^T tau - q'^T D q' - theta'^T F tanh(theta' / v_s) dt: the
    smoothed Coulomb friction only dissipates, and the model accounts for all of it."""
    arm = TLFM(TLFMParams(modal_damping=0.03, joint_damping=(0.05, 0.01),
                          joint_coulomb=(0.4, 0.15)))
    rng = np.random.default_rng(8)
    q0, qd0 = _random_state(arm, rng)
    torque = lambda t: np.array([1.5 * np.sin(5 * t), 0.3 * np.cos(9 * t)])
    sol = _integrate(arm, q0, qd0, torque, 1.0, method="LSODA", rtol=1e-10)
    assert sol.success
    n = arm.n_dof
    energy = arm.energy(sol.y[:n].T, sol.y[n:2 * n].T)
    work = sol.y[2 * n]
    scale = np.abs(energy).max()
    np.testing.assert_allclose(energy - energy[0], work, atol=1e-6 * scale)
    friction = np.array([arm.friction(v) for v in sol.y[n:2 * n].T])
    assert np.all(np.einsum("ij,ij->i", friction, sol.y[n:n + 2].T) >= 0)
    assert np.ptp(work) > 0.1 * scale


def test_coulomb_friction_holds_a_joint_below_its_breakaway_torque():
    """A joint pushed by less than F creeps at most at v_s; by more, it moves off."""
    from tlfmctl.model import COULOMB_SMOOTHING
    arm = TLFM(TLFMParams(joint_coulomb=(0.4, 0.0), joint_damping=(0.0, 0.0)))
    n = arm.n_dof
    for push, moves in ((0.3, False), (0.6, True)):
        sol = _integrate(arm, np.zeros(n), np.zeros(n), lambda t: np.array([push, 0.0]),
                         0.5, method="LSODA", rtol=1e-9)
        speed = np.abs(sol.y[n, sol.t > 0.1]).max()
        assert (speed > 10 * COULOMB_SMOOTHING) == moves, (push, speed)


def _rigid_arm_mass(params, theta2):
    """The rigid two-link arm with the same mass distribution, from scratch: link i a
    uniform rod, hubs and drive rotors, elbow point mass, payload point mass and inertia."""
    l1, l2 = params.link_length
    m1, m2 = (r * l for r, l in zip(params.link_density, params.link_length))
    mp = params.payload_mass
    # Link 2 + payload as one rigid body about the elbow.
    mass2 = m2 + mp
    first2 = m2 * l2 / 2 + mp * l2
    inertia2 = m2 * l2**2 / 3 + mp * l2**2 + params.payload_inertia + params.hub_inertia[1]
    a = (params.hub_inertia[0] + m1 * l1**2 / 3 + (params.elbow_mass + mass2) * l1**2
         + inertia2 + 2 * l1 * first2 * np.cos(theta2))
    b = inertia2 + l1 * first2 * np.cos(theta2)
    return np.array([[a, b], [b, inertia2]])


@pytest.mark.parametrize("theta2", [0.0, 0.7, np.pi / 2, -2.5])
def test_rigid_limit_joint_block(theta2):
    stiff = TLFMParams().replace(flexural_rigidity=tuple(
        1e6 * v for v in TLFMParams().flexural_rigidity))
    arm = TLFM(stiff)
    np.testing.assert_allclose(arm.mass_matrix(arm.rest_state(theta2))[:2, :2],
                               _rigid_arm_mass(stiff, theta2), rtol=1e-12)


def test_stiff_links_move_like_the_rigid_arm():
    """With stiffer links the joint motion under a torque tends to the rigid arm's, the
    deviation shrinking like 1/EI (the quasi-static deflection does)."""
    torque = lambda t: np.array([0.3, 0.05]) * np.cos(3 * t)
    deviations = []
    for scale in (1e1, 1e2, 1e3):
        params = TLFMParams(modal_damping=0.3).replace(flexural_rigidity=tuple(
            scale * v for v in TLFMParams().flexural_rigidity))
        arm = TLFM(params)
        q0 = arm.rest_state(0.4)
        sol = _integrate(arm, q0, np.zeros(arm.n_dof), torque, 0.5, "LSODA", 1e-10)

        def rigid(t, x, params=params):
            m = _rigid_arm_mass(params, x[1])
            c = params.link_length[0] * (params.link_mass[1] * params.link_length[1] / 2
                                         + params.payload_mass * params.link_length[1])
            s = np.sin(x[1])
            h = c * s * np.array([-2 * x[2] * x[3] - x[3] ** 2, x[2] ** 2])
            return np.concatenate([x[2:], np.linalg.solve(m, torque(t) - h)])

        ref = solve_ivp(rigid, (0, 0.5), [0.0, 0.4, 0.0, 0.0], rtol=1e-11, atol=1e-12,
                        dense_output=True)
        t = np.linspace(0, 0.5, 51)
        deviations.append(np.abs(sol.sol(t)[:2] - ref.sol(t)[:2]).max())
    ratios = np.array(deviations[1:]) / deviations[:-1]
    np.testing.assert_allclose(ratios, 0.1, rtol=0.3)
    assert deviations[-1] < 1e-4


def test_rayleigh_ritz_convergence():
    previous = {}
    for n in range(1, 7):
        arm = TLFM(TLFMParams(), n)
        for joints in ("clamped", "free"):
            for theta2 in (0.0, np.pi / 3):
                f = arm.natural_frequencies(theta2, joints)
                if n > 1:
                    old = previous[joints, theta2]
                    assert np.all(f[:old.size] <= old * (1 + 1e-12))
                    if n == 6:
                        # the four lowest have converged to 0.05 % between 5 and 6 modes
                        np.testing.assert_allclose(f[:4], old[:4], rtol=5e-4)
                previous[joints, theta2] = f


@pytest.mark.parametrize("theta2", [0.0, np.pi / 4, np.pi / 2])
def test_frequencies_match_finite_elements(theta2):
    params = TLFMParams()
    arm = TLFM(params, 2)
    fem_clamped = arm_frequencies(params, theta2, "clamped")[:4]
    fem_free = arm_frequencies(params, theta2, "free")[:3]
    np.testing.assert_allclose(arm.natural_frequencies(theta2, "clamped")[:4], fem_clamped,
                               rtol=0.01)
    np.testing.assert_allclose(arm.natural_frequencies(theta2, "free")[:3], fem_free,
                               rtol=0.01)


def test_design_notes_independent_frequencies():
    f_clamped = ARM.natural_frequencies(0.0, "clamped") / (2 * np.pi)
    f_free = ARM.natural_frequencies(0.0, "free") / (2 * np.pi)
    np.testing.assert_allclose(f_clamped, [2.67, 6.63, 22.8, 61.2], rtol=0.005)
    np.testing.assert_allclose(f_free[:3], [5.54, 9.31, 61.1], rtol=0.005)


def test_batched_calls_match_single_calls():
    rng = np.random.default_rng(2)
    states = [_random_state(ARM, rng) for _ in range(5)]
    q = np.array([s[0] for s in states])
    qd = np.array([s[1] for s in states])
    tau = rng.normal(size=(5, 2))
    batch = ARM.accelerations(q, qd, tau)
    for i in range(5):
        single = ARM.accelerations(q[i], qd[i], tau[i])
        # same arithmetic, but batched LAPACK may order the sums differently
        np.testing.assert_allclose(batch[i], single, rtol=0, atol=1e-12 * np.abs(single).max())
    np.testing.assert_allclose(ARM.energy(q, qd)[3], ARM.energy(q[3], qd[3]))


def test_tip_position_and_deflection():
    q = ARM.rest_state(np.pi / 2)
    np.testing.assert_allclose(ARM.tip_position(q), [0.201, 0.2], atol=1e-15)
    q[2] = 1e-3
    u = ARM.tip_deflections(q)
    assert u[0] == pytest.approx(1e-3 * ARM.modes[0].tip_value[0])
    # link 1 bends: the elbow moves by u1 sideways and link 2 turns with the tip slope
    a1 = 1e-3 * ARM.modes[0].tip_slope[0]
    expected = [0.201 - 0.2 * np.sin(a1), u[0] + 0.2 * np.cos(a1)]
    np.testing.assert_allclose(ARM.tip_position(q), expected, atol=1e-15)


@pytest.mark.parametrize("call, words", [
    (lambda: ARM.mass_matrix(np.zeros(5)), r"q must have shape \(6,\)"),
    (lambda: ARM.mass_matrix(np.full(6, np.nan)), "q must be finite"),
    (lambda: ARM.bias_forces(np.zeros(6), [0, 0, np.inf, 0, 0, 0]), "qd must be finite"),
    (lambda: ARM.accelerations(np.zeros(6), np.zeros(6), [1.0]), r"tau must have shape \(2,\)"),
    (lambda: ARM.accelerations(np.zeros(6), np.zeros(6), [np.nan, 0]), "tau must be finite"),
    (lambda: ARM.energy(np.zeros((2, 2, 6)), np.zeros(6)), "q must have shape"),
    (lambda: ARM.natural_frequencies(joints="pinned"), "joints must be 'clamped' or 'free'"),
    (lambda: ARM.natural_frequencies(theta2=np.nan), "theta2 must be finite"),
    (lambda: TLFM(n_modes=0), "n_modes must be from 1"),
    (lambda: TLFM(n_modes=(2, 2, 2)), "n_modes must be an integer or a pair"),
    (lambda: TLFM(params={"link_length": 1}), "params must be a TLFMParams"),
])
def test_bad_inputs(call, words):
    with pytest.raises(ValueError, match=words):
        call()


# -- regressions of the 0.1 API probe (issue 8) -------------------------------------------

def test_bad_state_arguments_name_the_argument():
    arm = TLFM()
    with pytest.raises(ValueError, match="q must be an array of real numbers"):
        arm.mass_matrix("abc")
    with pytest.raises(ValueError, match="q and qd must have the same shape"):
        arm.bias_forces(np.zeros((3, 6)), np.zeros((2, 6)))
    with pytest.raises(ValueError, match="tau must have shape"):
        arm.accelerations(np.zeros((3, 6)), np.zeros((3, 6)), np.zeros((2, 2)))
    with pytest.raises(ValueError, match="theta2 must be a real number"):
        arm.rest_state("x")


def test_warning_outside_the_small_deflection_range():
    """The first-order closed form loses meaning (and at about 1.35 m of tip deflection its
    mass matrix loses definiteness): say so rather than return numbers silently."""
    arm = TLFM()
    q = np.zeros(6)
    q[2] = 0.2 * arm.params.link_length[0] / arm.modes[0].tip_value[0] * 1.01
    with pytest.warns(RuntimeWarning, match="small-deflection|assumed-modes model"):
        arm.mass_matrix(q)
    q[2] *= 0.5
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        arm.mass_matrix(q)


def test_rates_whose_squares_overflow_are_an_error_naming_qd():
    # issue 20 (BAD): a velocity of 1e200 returned NaN forces silently
    arm = TLFM()
    with pytest.warns(RuntimeWarning), pytest.raises(ValueError, match="qd holds rates up to 1e"):
        arm.bias_forces(np.zeros(6), np.full(6, 1e200))
    with pytest.warns(RuntimeWarning), pytest.raises(ValueError, match="qd holds rates"):
        arm.accelerations(np.zeros(6), np.full(6, 1e200), [0.0, 0.0])
    assert np.all(np.isfinite(arm.bias_forces(np.zeros(6), np.full(6, 1e100))))


def test_public_seams_rebuild_the_mass_matrix_and_bias():
    arm = TLFM(n_modes=(2, 1))
    n0, p, q = arm.mass_matrix_terms()
    rng = np.random.default_rng(3)
    x = np.concatenate([rng.normal(size=2), 1e-3 * rng.normal(size=3)])
    expected = n0 + np.cos(x[1]) * p + np.sin(x[1]) * np.einsum("k,kij->ij", x[2:], q)
    np.testing.assert_allclose(arm.mass_matrix(x), expected, rtol=1e-13, atol=1e-15)
    n0[0, 0] = 1e9  # a copy: the arm is unchanged
    np.testing.assert_allclose(arm.mass_matrix(x), expected, rtol=1e-13, atol=1e-15)
    rest = arm.rest_state(x[1])
    qd = np.concatenate([rng.normal(size=2), rng.normal(size=3)])
    t = arm.rest_bias_tensor()
    np.testing.assert_allclose(arm.bias_forces(rest, qd),
                               np.sin(x[1]) * np.einsum("j,ijk,k->i", qd, t, qd), rtol=1e-12,
                               atol=1e-15)


def test_unchecked_accelerations_equal_checked():
    arm = TLFM()
    q, qd, tau = np.r_[0.1, 0.4, 1e-3, 0, 0, 2e-4], np.r_[1.0, -1, 0, 0.1, 0, 0], np.r_[1.0, .2]
    np.testing.assert_array_equal(arm.accelerations(q, qd, tau),
                                  arm.accelerations(q, qd, tau, check=False))


@pytest.mark.parametrize("modes, params", [
    (2, TLFMParams()),
    ((4, 3), TLFMParams(payload_mass=0.4, modal_damping=0.05, joint_damping=(0.02, 0.01),
                        joint_coulomb=(0.3, 0.1)))])
def test_the_compiled_state_derivative_is_the_models(modes, params):
    """`_kernels.state_derivative` (what the continuous runs integrate, through
    FusedClosedLoop) against TLFM.accelerations (numpy) at random states and torques:
    the same equations to round-off."""
    from tlfmctl import _kernels

    arm = TLFM(params, modes)
    tables = tuple(t[0] for t in _kernels.tables([arm]))
    n = arm.n_dof
    rng = np.random.default_rng(3)
    for _ in range(20):
        q = np.concatenate([rng.uniform(-3, 3, 2), 1e-3 * rng.normal(size=n - 2)])
        qd = rng.normal(size=n) * np.r_[3.0, 3.0, np.full(n - 2, 0.1)]
        tau = rng.normal(size=2)
        expected = np.concatenate([qd, arm.accelerations(q, qd, tau)])
        got = _kernels.state_derivative(*tables, np.concatenate([q, qd]), tau[0], tau[1])
        np.testing.assert_allclose(got, expected, rtol=1e-9, atol=1e-12 * np.abs(expected).max())
