"""Clamped-mass modes: the published example table, limits, orthogonality, and root finding."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tlfmctl.modes import MAX_MODES, arm_modes, clamped_mass_modes, clamped_mass_roots
from tlfmctl.params import DE_LUCA_SICILIANO_EXAMPLE

# De Luca & Siciliano 1991's example (docs/model.md, "Mode shapes"): f (Hz), phi(l), phi'(l), int rho phi dx, int rho x phi dx.
PUBLISHED = {
    (0, 0): (0.48, 0.186, 0.657, 0.007, 0.002),
    (0, 1): (1.80, 0.215, -0.560, 0.013, 0.004),
    (1, 0): (2.18, 0.883, 2.641, 0.033, 0.012),
    (1, 1): (15.91, -0.069, -10.853, 0.054, 0.016),
}


@pytest.mark.parametrize("link, mode", sorted(PUBLISHED))
def test_published_example_table(link, mode):
    m = arm_modes(DE_LUCA_SICILIANO_EXAMPLE, 2)[link]
    f, tip, slope, integral, moment = PUBLISHED[link, mode]
    sign = np.sign(m.tip_slope[mode]) * np.sign(slope)  # the sign of a mode is free
    ours = (m.omega[mode] / (2 * np.pi), sign * m.tip_value[mode], sign * m.tip_slope[mode],
            sign * m.integral[mode], sign * m.moment[mode])
    for value, printed in zip(ours, (f, tip, slope, integral, moment)):
        decimals = len(repr(printed).split(".")[1])
        # "to the digits printed": ours rounds to the printed value
        assert abs(value - printed) <= 0.5 * 10.0**-decimals + 1e-12, (value, printed)


def test_clamped_free_limit():
    # No tip load: the textbook roots of cos b cosh b = -1.
    expected = [1.875104, 4.694091, 7.854757, 10.995541, 14.137168, 17.278760]
    assert clamped_mass_roots(6) == pytest.approx(expected, abs=1e-6)


@pytest.mark.parametrize("count", range(1, MAX_MODES + 1))
def test_the_first_roots_are_the_first_roots_whatever_the_count(count):
    """Asked for fewer roots, the same first ones: one mode of an unloaded link is
    1.8751 (the search's bound once stopped at pi / 2 + 0.1 = 1.671, and `TLFM` with one
    mode and no payload could not be built); light loads too, and the arm builds."""
    from tlfmctl import TLFM, TLFMParams

    for mu, iota in ((0.0, 0.0), (0.0, 0.01), (0.05, 0.0)):
        every = clamped_mass_roots(MAX_MODES, mu, iota)
        assert clamped_mass_roots(count, mu, iota) == pytest.approx(every[:count], rel=1e-14)
    assert TLFM(TLFMParams(payload_mass=0.0), count).n_modes == (count, count)


def test_heavy_rotary_tip_tends_to_clamped_sliding():
    # A huge tip inertia J turns slowly on the beam's end stiffness EI / l for a pure
    # moment (b^4 = 1 / iota); above it the tip cannot rotate, so the other roots are
    # those of the clamped-sliding beam, tan b + tanh b = 0: 2.3650, 5.4978, 8.6394.
    iota = 1e9
    roots = clamped_mass_roots(4, mass_ratio=0.0, inertia_ratio=iota)
    assert roots[0] == pytest.approx(iota**-0.25, rel=1e-4)
    assert roots[1:] == pytest.approx([2.3650, 5.4978, 8.6394], abs=2e-4)


def test_heavy_point_mass_first_root():
    # A heavy tip mass on a light spring: w^2 = 3 EI / (M l^3), i.e. b^4 = 3 / mu.
    mu = 1e4
    assert clamped_mass_roots(1, mass_ratio=mu)[0] == pytest.approx((3 / mu) ** 0.25, rel=1e-4)


loads = st.tuples(st.floats(0.0, 100.0), st.floats(0.0, 10.0))


@settings(max_examples=40, deadline=None)
@given(loads)
def test_modes_are_orthonormal_and_stiffness_is_omega_squared(load):
    """Orthogonality with the tip load and K = w^2 m only hold if no root was missed or
    repeated and the boundary conditions are right."""
    mu, iota = load
    length, density, rigidity = 0.3, 0.5, 2.0
    m = clamped_mass_modes(length, density, rigidity, mu * density * length,
                           iota * density * length**3, 4)
    mass = density * length
    assert np.all(np.diff(m.beta) > 0)
    np.testing.assert_allclose(m.generalized_mass, mass * np.eye(4), atol=1e-9 * mass)
    np.testing.assert_allclose(m.stiffness, np.diag(m.omega**2) * mass,
                               rtol=1e-7, atol=1e-7 * m.omega[-1] ** 2 * mass)


@settings(max_examples=25, deadline=None)
@given(loads)
def test_tip_loads_only_lower_frequencies(load):
    # Adding mass to the tip cannot raise any frequency (Rayleigh), and each root stays
    # below the clamped-free one of the same index.
    mu, iota = load
    free = clamped_mass_roots(MAX_MODES)
    loaded = clamped_mass_roots(MAX_MODES, mu, iota)
    assert np.all(loaded <= free + 1e-9)
    more = clamped_mass_roots(MAX_MODES, mu * 1.5 + 0.1, iota * 1.5 + 0.01)
    assert np.all(more <= loaded + 1e-9)


def test_boundary_conditions_hold():
    m = arm_modes(DE_LUCA_SICILIANO_EXAMPLE, 3)[0]
    l, ei = m.length, m.rigidity
    w2 = m.omega**2
    np.testing.assert_allclose(m.shape(0.0), 0.0, atol=1e-12)
    np.testing.assert_allclose(m.shape(0.0, 1), 0.0, atol=1e-12)
    np.testing.assert_allclose(ei * m.shape(l, 2), m.tip_inertia * w2 * m.shape(l, 1),
                               rtol=1e-8)
    np.testing.assert_allclose(ei * m.shape(l, 3), -m.tip_mass * w2 * m.shape(l, 0),
                               rtol=1e-8)


@pytest.mark.parametrize("kwargs, words", [
    (dict(n_modes=0), "n_modes must be from 1"),
    (dict(n_modes=MAX_MODES + 1), "n_modes must be from 1"),
    (dict(n_modes=2.5), "n_modes must be an integer"),
    (dict(length=-1.0), "length must be finite and positive"),
    (dict(tip_mass=float("nan")), "tip_mass must be finite"),
])
def test_bad_arguments(kwargs, words):
    args = dict(length=0.2, density=0.3, rigidity=0.5, tip_mass=0.1, tip_inertia=0.0,
                n_modes=2)
    args.update(kwargs)
    with pytest.raises(ValueError, match=words):
        clamped_mass_modes(**args)
