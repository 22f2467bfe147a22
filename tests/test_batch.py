"""The batched continuous engine: each member is the same bit for bit in any batch, the
runs are the loop's solution (held to a tightly converged Radau run, as Radau at the
default tolerance is), a member that diverges is stopped while the others go on, and the
arguments it cannot take are named."""

import numpy as np
import pytest

from tlfmctl import TLFM, TLFMParams, simulate
from tlfmctl.closedloop import SimulationDiverged, continuous_batch_response, design_gains
from tlfmctl.studies.tradeoff import with_fast_gain


@pytest.fixture(scope="module")
def arm():
    return TLFM()


@pytest.fixture(scope="module")
def gains(arm):
    return design_gains(arm)


def _error(run, reference, labels):
    """Largest difference of the `labels` signals, relative to their largest value."""
    rows = [reference.output_labels.index(s) for s in labels]
    ref = reference.outputs[rows]
    got = run.outputs[[run.output_labels.index(s) for s in labels]]
    return float((np.abs(got - ref).max(axis=1) / np.abs(ref).max(axis=1)).max())


SIGNALS = ["theta[0]", "theta[1]", "tip[0]", "tip[1]", "tau[0]", "tau[1]"]


@pytest.mark.parametrize("case", ["paper", "3 modes, points, roll-off, saturation"])
def test_a_member_is_the_loop_s_solution_as_radau_s_run_is(arm, gains, case):
    """Against Radau at rtol 1e-9 (converged, to the errors here), the engine at its
    default tolerance is off by about what Radau at simulate's is: the largest error of
    the joints, tips and torques relative to each signal's largest value, 0.8 and 2.0
    times Radau's on the two cases where measured (4.6e-6 and 2.8e-5); and its signals
    carry simulate's names in simulate's order."""
    options = dict(T=3.0)
    plant = arm
    if case != "paper":
        plant = TLFM(TLFMParams(payload_mass=0.3), n_modes=3)
        options.update(sensor_points=(0.5, 1.0), roll_off=20.0, saturate=True)
    (run,) = continuous_batch_response(arm, [plant], gains, **options)
    radau = simulate("composite", arm=arm, gains=gains, plant=plant, **options)
    tight = simulate("composite", arm=arm, gains=gains, plant=plant, rtol=1e-9, **options)
    assert run.output_labels == radau.output_labels
    assert run.state_labels == radau.state_labels
    engine, default = _error(run, tight, SIGNALS), _error(radau, tight, SIGNALS)
    assert engine <= 3 * default and engine < 1e-4, (engine, default)


def test_members_are_the_same_in_any_batch(arm, gains):
    """Three plants, two designs (the default and the LMI-SFC gain), two sensings and
    their own theta(0) in one batch; each member is its batch of one bit for bit."""
    lmi = with_fast_gain(gains, "lmi", gains.results["k"].gain)
    plants = [TLFM(TLFMParams(payload_mass=m), n_modes=3) for m in (0.1, 0.3, 0.45)]
    per = dict(gains=[gains, lmi, gains], sensor_points=[None, (0.5, 1.0), None],
               theta0=[(0.05, 0.0), (0.0, 0.1), (-0.05, 0.05)])
    batch = continuous_batch_response(arm, plants, T=1.5, **per)
    for i, plant in enumerate(plants):
        (one,) = continuous_batch_response(arm, [plant], per["gains"][i], T=1.5,
                                           sensor_points=per["sensor_points"][i],
                                           theta0=per["theta0"][i])
        assert np.isfinite(batch[i].outputs).all()
        np.testing.assert_array_equal(batch[i].outputs, one.outputs)
        np.testing.assert_array_equal(batch[i].states, one.states)
    assert batch[1].outputs[0, 0] == 0.0 and batch[2].outputs[0, 0] == -0.05


def test_a_diverged_member_is_stopped_and_the_others_go_on(arm, gains):
    """A member whose fast gain has its sign turned leaves its range; its place holds the
    SimulationDiverged (time and signal, as simulate's), and the other member is its
    single run bit for bit."""
    bad = with_fast_gain(gains, "turned", -3.0 * gains.k)
    runs = continuous_batch_response(arm, [arm, arm], [gains, bad], T=3.0)
    assert isinstance(runs[1], SimulationDiverged)
    assert 0.0 < runs[1].time < 3.0 and "diverged at t = " in str(runs[1])
    with pytest.raises(SimulationDiverged) as single:
        simulate("composite", T=3.0, arm=arm, gains=bad)
    assert abs(single.value.time - runs[1].time) < 0.05
    (alone,) = continuous_batch_response(arm, [arm], gains, T=3.0)
    np.testing.assert_array_equal(runs[0].outputs, alone.outputs)


def test_what_it_cannot_run_is_named(arm, gains):
    with pytest.raises(ValueError, match="digital design"):
        continuous_batch_response(arm, [arm], design_gains(arm, sample_time=0.002), T=0.1)
    with pytest.raises(ValueError, match=r"n_modes=\(1, 1\), fewer than its design"):
        continuous_batch_response(arm, [TLFM(n_modes=1)], gains, T=0.1)
    with pytest.raises(ValueError, match="one mode count"):
        continuous_batch_response(arm, [arm, TLFM(n_modes=3)], gains, T=0.1)
    with pytest.raises(ValueError, match="disturbance must be True or False"):
        continuous_batch_response(arm, [arm], gains, T=0.1, disturbance=None)
    with pytest.raises(ValueError, match=r"gains must be one for all or one per plant \(1\)"):
        continuous_batch_response(arm, [arm], [gains, gains], T=0.1)
    with pytest.raises(ValueError, match="saturate"):   # "current" is the digital drives'
        continuous_batch_response(arm, [arm], gains, T=0.1, saturate="current")
    with pytest.raises(ValueError, match="rtol"):
        continuous_batch_response(arm, [arm], gains, T=0.1, rtol=0.0)
