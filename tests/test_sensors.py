"""The rig's sensors and drives against their definitions and against beam theory."""

import numpy as np
import pytest

from tlfmctl.model import TLFM
from tlfmctl.modes import clamped_mass_modes
from tlfmctl.params import TLFMParams
from tlfmctl.sensors import (drive_system, encoder_resolution, encoder_system, gauge_matrix,
                             gauge_system, quantise)


def test_encoder_counts_at_the_joints():
    """4096 counts per motor revolution through 100:1 and 50:1 gearheads (design notes:
    1.534e-5 and 3.068e-5 rad per count)."""
    res = encoder_resolution()
    assert res == pytest.approx([2 * np.pi / 409600, 2 * np.pi / 204800])
    theta = np.array([0.123456, -0.654321])
    q = encoder_system().output(0.0, [], theta)
    assert np.all(np.abs(q - theta) <= res / 2 + 1e-15)
    assert np.allclose(q / res, np.round(q / res), atol=1e-9)
    assert float(quantise(0.49 * res[0], res[0])) == 0.0


def test_the_gauge_reads_tip_deflection_over_length_of_a_tip_loaded_cantilever():
    """A clamped beam under a static tip load F has u(l) = F l^3 / (3 EI) and base
    curvature u''(0) = F l / EI, so Quanser's theta_defl = (l/3) u''(0) = u(l) / l. Here the
    static shape is built from many clamped-free modes by the modal stiffness (an
    independent computation): the gauge angle tends to u(l) / l."""
    p = TLFMParams()
    length, rho, ei = p.link_length[0], p.link_density[0], p.flexural_rigidity[0]
    force = 1.0
    modes = clamped_mass_modes(length, rho, ei, 0.0, 0.0, 6)
    # static modal deflections eta_j = F phi_j(l) / (omega_j^2 m_j), m_j the link mass
    eta = force * modes.tip_value / (modes.omega**2 * modes.link_mass)
    curvature = modes.shape(0.0, 2) @ eta
    tip = modes.tip_value @ eta
    assert tip == pytest.approx(force * length**3 / (3 * ei), rel=1e-3)
    assert length / 3 * curvature == pytest.approx(tip / length, rel=0.03)
    # and gauge_matrix is that map on the arm's own modes
    arm = TLFM(p)
    q = np.zeros(arm.n_dof)
    q[2:4] = [1e-3, -2e-4]
    expected = p.link_length[0] / 3 * arm.modes[0].shape(0.0, 2) @ q[2:4]
    assert gauge_matrix(arm) @ q == pytest.approx([expected, 0.0])
    assert gauge_system(arm).output(0.0, [], q[2:]) == pytest.approx([expected, 0.0])


def test_the_drive_turns_current_into_torque_within_its_limits():
    p = TLFMParams()
    drive = drive_system(p)
    assert drive.output(0.0, [], [1.0, 1.0]) == pytest.approx(
        [0.75 * 0.119 * 100 * 0.94, 0.75 * 0.0234 * 50 * 1.0])
    assert drive.output(0.0, [], [5.0, -5.0]) == pytest.approx(
        np.array(p.torque_per_amp) * [0.94, -1.2])
    # the torque limits of the datasheet are these current limits through the drives
    # (to 1.3 %: Table 1's Kt 0.0234 against the 0.0232 of Quanser's files)
    assert np.array(p.torque_per_amp) * p.current_limit == pytest.approx(p.torque_limit,
                                                                         rel=0.013)
    with pytest.raises(ValueError, match="params must be a TLFMParams"):
        drive_system("rig")
