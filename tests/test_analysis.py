"""Linear analysis: controllability, poles, loop transfer, margins and sweeps, on cases
whose answers are known in closed form, then on the arm."""

import control as ct
import matplotlib
import numpy as np
import pytest

from tlfmctl import TLFM, analysis
from tlfmctl.analysis import (channel_loop, closed_loop_poles, controllability,
                              loop_transfer, state_feedback_margins)
from tlfmctl.lmi import lqr_gain
from tlfmctl.perturbation import fast_matrices, fast_subsystem

matplotlib.use("Agg")
ARM = TLFM()


def test_controllability_detects_an_unreached_mode_and_a_weak_one():
    a = np.diag([-1.0, -2.0, -3.0])
    b = np.array([[1.0], [1e-6], [0.0]])
    res = controllability(a, b)
    assert res.rank == 2 and not res.controllable
    order = np.argsort(res.eigenvalues.real)[::-1]  # -1, -2, -3
    pbh = res.pbh[order]
    assert pbh[2] == pytest.approx(0.0, abs=1e-15)
    assert 0 < pbh[1] < 1e-5 < pbh[0]
    assert res.weakest == order[2]


def test_controllability_tolerance_is_stated_and_used():
    a = np.diag([-1.0, -2.0])
    b = np.array([[1.0], [1e-9]])
    assert controllability(a, b).rank == 2
    assert controllability(a, b, tol=1e-6).rank == 1
    with pytest.raises(ValueError, match="tol must be non-negative"):
        controllability(a, b, tol=-1.0)


def test_fast_subsystem_weakest_mode_is_where_free_and_clamped_frequencies_meet():
    """A torque at the joints reaches a flexible mode through the joint motion of that
    mode; the third free mode (61.14 Hz) barely moves the joints, its frequency nearly the
    clamped one (61.18 Hz), so it is the weakest by far."""
    a, b = fast_matrices(ARM, 0.0, timescale="real")
    res = controllability(a, b)
    weakest = abs(res.eigenvalues[res.weakest]) / (2 * np.pi)
    assert weakest == pytest.approx(ARM.natural_frequencies(0.0, "free")[2] / (2 * np.pi))
    distinct = np.unique(res.pbh.round(12))  # each mode appears twice (+-j)
    assert distinct[0] < 0.05 * distinct[1]


def test_closed_loop_poles_damping_and_frequency():
    # double integrator with k = [wn^2, 2 zeta wn]
    res = closed_loop_poles([[0, 1], [0, 0]], [[0], [1]], [[4.0, 2 * 0.3 * 2.0]])
    np.testing.assert_allclose(res.natural_frequency, [2.0, 2.0])
    np.testing.assert_allclose(res.damping, [0.3, 0.3])
    assert res.stable


def test_loop_transfer_closes_to_the_state_feedback_loop():
    sys = fast_subsystem(ARM, 0.4)
    k = lqr_gain(sys.A, sys.B).gain
    loop = loop_transfer(sys, k)
    assert loop.input_labels == ["tau_f[0]", "tau_f[1]"]
    closed = ct.feedback(loop, np.eye(2))  # u = -L u: poles of A - B k
    np.testing.assert_allclose(np.sort_complex(closed.poles()),
                               np.sort_complex(np.linalg.eigvals(sys.A - sys.B @ k)),
                               rtol=1e-8)


def test_margins_of_a_first_order_loop():
    """L = 3 / (s + 1): the phase never reaches -180 deg (GM inf), |L| = 1 at w = sqrt(8)
    so PM = 180 - atan(sqrt 8); S = 1 / (1 + L) goes from 1/4 at w = 0 to 1 at w -> inf,
    so max |S - 1/2| = 1/2 and the balanced disk margin is alpha = 2."""
    res = state_feedback_margins(([[-1.0]], [[1.0]]), [[3.0]])
    assert res.gain_margin[0] == np.inf
    assert res.phase_margin[0] == pytest.approx(180 - np.degrees(np.arctan(np.sqrt(8))),
                                                abs=1e-6)
    assert res.disk_margin[0] == pytest.approx(2.0, rel=1e-3)


def test_disk_margin_of_a_resonant_loop_matches_dense_evaluation():
    a = np.array([[0.0, 1.0], [-1.0, -0.05]])
    b = np.array([[0.0], [1.0]])
    k = np.array([[0.5, 0.2]])
    res = state_feedback_margins((a, b), k)
    w = np.geomspace(1e-3, 1e3, 400001)
    loop = channel_loop((a, b), k, 0)
    s = 1 / (1 + np.array(loop(1j * w)).ravel())
    assert res.disk_margin[0] == pytest.approx(1 / np.abs(s - 0.5).max(), rel=1e-6)
    # the disk's guarantees are inside the classical ones
    assert res.disk_phase_margin[0] <= res.phase_margin[0] + 1e-9


def test_margins_zero_disk_for_unstable_loop():
    res = state_feedback_margins(([[1.0]], [[1.0]]), [[0.5]])
    assert not res.closed_loop_stable
    assert res.disk_margin[0] == 0.0


@pytest.mark.parametrize("call, words", [
    (lambda: closed_loop_poles(np.eye(2), np.ones((2, 1)), np.ones((2, 2))), r"k must be a gain of shape"),
    (lambda: channel_loop((np.eye(2), np.ones((2, 1))), np.ones((1, 2)), 3), "channel must be"),
])
def test_bad_inputs(call, words):
    with pytest.raises(ValueError, match=words):
        call()




# -- regressions of the 0.1 API probe (issue 8) -------------------------------------------

def test_controllability_without_inputs_is_rank_zero_not_nan():
    res = controllability(np.diag([-1.0, -2.0]), np.zeros((2, 1)))
    assert res.rank == 0 and not res.controllable
    assert np.all(np.isfinite(res.pbh)) and np.all(np.isfinite(res.kalman_singular_values))
    np.testing.assert_array_equal(res.pbh, 0.0)


@pytest.mark.parametrize("channel", [0.0, True, -1, "0"])
def test_channel_must_be_an_integer_index(channel):
    with pytest.raises(ValueError, match="channel must be an integer in 0..1"):
        channel_loop((np.eye(2) * -1.0, np.eye(2)), np.eye(2), channel)


def test_disk_margin_of_a_defective_plant_agrees_with_python_control():
    """A double integrator has a defective A; 0.1's eigendecomposition returned |L| = 0
    and a disk margin of 2.0 here. python-control's disk_margins gives 0.894."""
    a, b, k = [[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]], [[1.0, 1.0]]
    res = state_feedback_margins((a, b), k)
    loop = channel_loop((a, b), k, 0)
    w = np.geomspace(1e-3, 1e3, 200001)
    assert res.disk_margin[0] == pytest.approx(ct.disk_margins(loop, w)[0], rel=1e-5)
    assert res.disk_margin[0] == pytest.approx(0.8944, abs=1e-4)


def test_margin_plots_name_the_channels_of_the_loop_they_draw():
    """0.1 titled every channel 'tau_f[i]' and every figure 'Fast loop', also for the
    whole composite loop broken at tau_in."""
    from tlfmctl.analysis import loop_margins

    loop = ct.ss([[-1.0, 0], [0, -2.0]], np.eye(2), np.eye(2), np.zeros((2, 2)),
                 inputs=["tau_in[0]", "tau_in[1]"], name="L")
    cplt = loop_margins(loop).plot()
    assert isinstance(cplt, ct.ControlPlot)
    assert cplt.axes[0, 1].get_title().startswith("loop at tau_in[1]")
    assert "'L'" in cplt.figure.get_suptitle()


def test_margin_plots_say_the_time_unit_and_keep_the_phase_in_one_window():
    # issue 20 (POOR, notebook 02): the axis read "rad per time unit" for a loop in
    # seconds, and the composite loop's joint-2 phase climbed to +600 deg unwrapped
    from tlfmctl.analysis import loop_margins, readable_phase

    # 12 lightly damped pole pairs: the unwrapped phase falls by 12 x 180 deg
    poles = np.concatenate([[-0.01 * w + 1j * w, -0.01 * w - 1j * w]
                            for w in np.geomspace(1, 100, 12)])
    loop = ct.ss(ct.zpk([], poles, 1.0))
    cplt = loop_margins(loop).plot()
    phase_ax = cplt.axes[1, 0]
    assert phase_ax.get_xlabel() == "frequency (rad/s)"
    y = np.concatenate([line.get_ydata() for line in phase_ax.get_lines()
                        if len(line.get_ydata()) > 2])
    finite = y[np.isfinite(y)]
    assert finite.min() > -315 - 1e-9 and finite.max() <= 45 + 1e-9
    # the wrapped phase is the phase: same angle mod 360 wherever it is drawn
    resp = ct.frequency_response(loop, np.geomspace(0.1, 1e3, 500)).complex.ravel()
    wrapped = readable_phase(resp)
    keep = np.isfinite(wrapped)
    np.testing.assert_allclose(np.exp(1j * np.radians(wrapped[keep])),
                               resp[keep] / np.abs(resp[keep]), atol=1e-9)
    fast = state_feedback_margins(([[-1.0]], [[1.0]]), [[3.0]], time_unit="fast time unit")
    assert fast.plot().axes[1, 0].get_xlabel() == "frequency (rad per fast time unit)"
    with pytest.raises(ValueError, match="time_unit must be a non-empty string"):
        state_feedback_margins(([[-1.0]], [[1.0]]), [[3.0]], time_unit="")


def test_plots_draw_into_the_axes_they_are_given():
    import matplotlib.pyplot as plt

    res = closed_loop_poles([[0, 1], [0, 0]], [[0], [1]], [[4.0, 1.2]])
    fig, (left, right) = plt.subplots(1, 2)
    cplt = res.plot(ax=right)
    assert cplt.axes[0, 0] is right and cplt.figure is fig
    assert len(right.get_lines()) > 0 and len(left.get_lines()) == 0
    with pytest.raises(ValueError, match="ax must hold 2 axes"):
        state_feedback_margins(([[-1.0]], [[1.0]]), [[3.0]]).plot(ax=right)
    plt.close(fig)


@pytest.mark.parametrize("k", [0.2, 0.5, 0.9, 1.5])
def test_delay_margin_of_a_sampled_integrator_is_where_its_polynomial_leaves_the_circle(k):
    """L(z) = k / (z - 1) with d samples of delay closes to z^d (z - 1) + k: the margin
    is the largest d whose roots (numpy's, an independent computation) are all inside
    the unit circle."""
    dt = 0.01
    res = analysis.delay_margin(ct.ss([[1.0]], [[1.0]], [[k]], [[0.0]], dt))
    inside = [bool(np.all(np.abs(np.roots(np.polyadd(np.polymul([1.0] + [0.0] * d,
                                                                   [1.0, -1.0]), [k])))
                          < 1)) for d in range(30)]
    expected = (inside.index(False) - 1) if False in inside else 29
    assert res.closed_loop_stable == inside[0]
    assert res.samples == expected
    assert res.seconds == pytest.approx(max(expected, 0) * dt)


def test_delay_margin_of_continuous_loops_is_phase_margin_over_crossover():
    """k / s: pi / (2 k). k / (s (s + 1)): omega_c with omega_c^2 sqrt(omega_c^2 + 1) = k
    ... solved below, PM = 90 deg - atan(omega_c); with two channels the smaller."""
    assert analysis.delay_margin(ct.ss([[0.0]], [[1.0]], [[2.0]], [[0.0]])).seconds == \
        pytest.approx(np.pi / 4, rel=1e-6)
    k = 3.0
    wc = np.sqrt((-1 + np.sqrt(1 + 4 * k ** 2)) / 2)     # k = wc sqrt(wc^2 + 1)
    expected = (np.pi / 2 - np.arctan(wc)) / wc
    two = ct.append(ct.tf2ss(ct.tf([k], [1, 1, 0])), ct.ss([[0.0]], [[1.0]], [[0.5]], [[0.0]]))
    res = analysis.delay_margin(two)
    assert res.channel_seconds == pytest.approx([expected, np.pi], rel=1e-4)
    assert res.seconds == pytest.approx(expected, rel=1e-4) and res.samples is None


def test_delay_margin_of_a_two_channel_sampled_loop_is_its_weaker_channel():
    dt = 0.01
    loop = ct.append(ct.ss([[1.0]], [[1.0]], [[0.2]], [[0.0]], dt),
                     ct.ss([[1.0]], [[1.0]], [[0.9]], [[0.0]], dt))
    one = [analysis.delay_margin(ct.ss([[1.0]], [[1.0]], [[k]], [[0.0]], dt)).samples
           for k in (0.2, 0.9)]
    assert analysis.delay_margin(loop).samples == min(one)


def test_delay_margin_says_unstable_and_refuses_bad_input():
    res = analysis.delay_margin(ct.ss([[1.0]], [[1.0]], [[2.5]], [[0.0]], 0.1))  # pole -1.5
    assert not res.closed_loop_stable and res.samples == -1 and res.seconds == 0.0
    with pytest.raises(ValueError, match="max_samples must be a whole number"):
        analysis.delay_margin(ct.ss([[1.0]], [[1.0]], [[0.5]], [[0.0]], 0.1), max_samples=-1)
    with pytest.raises(ValueError, match="loop must be a square StateSpace"):
        analysis.delay_margin(ct.ss([[1.0]], [[1.0, 1.0]], [[0.5]], [[0.0, 0.0]], 0.1))


def _integrator_margin(k, dt, step=0.05):
    """The first input delay (s) at which 1 / s under u = -k y, sampled at dt with its
    command held and delayed by tau = d dt + delta, leaves the unit circle: the loop
    x[k+1] = x[k] - k (dt - delta) x[k-d] - k delta x[k-d-1] has the characteristic
    polynomial z^(d+2) - z^(d+1) + k (dt - delta) z + k delta (numpy's roots, an
    independent computation), scanned in steps of `step` samples then bisected."""
    def stable(tau):
        d = int(np.floor(tau / dt + 1e-12))
        delta = tau - d * dt
        poly = np.zeros(d + 3)
        poly[0], poly[1] = 1.0, -1.0
        poly[-2], poly[-1] = k * (dt - delta), k * delta
        return bool(np.all(np.abs(np.roots(poly)) < 1))

    tau = 0.0
    while stable(tau + step * dt):
        tau += step * dt
    lo, hi = tau, tau + step * dt
    for _ in range(40):
        lo, hi = ((lo + hi) / 2, hi) if stable((lo + hi) / 2) else (lo, (lo + hi) / 2)
    return hi


@pytest.mark.parametrize("k, dt", [(5.0, 0.01), (20.0, 0.01), (60.0, 0.01), (20.0, 0.004)])
def test_sampled_delay_margin_of_an_integrator_is_where_its_polynomial_leaves_the_circle(
        k, dt):
    """Fractional delays exactly: the margin of a held, delayed command is the first
    delay at which the closed-form polynomial's roots leave the unit circle, and its
    whole samples are `delay_margin`'s on the ZOH loop."""
    plant = ct.ss([[0.0]], [[1.0]], [[1.0]], [[0.0]])
    res = analysis.sampled_delay_margin(plant, ct.ss([[0.0]], [[0.0]], [[0.0]], [[-k]], dt),
                                        max_delay=0.5, resolution=0.25)
    assert res.seconds == pytest.approx(_integrator_margin(k, dt), abs=2e-4 * dt)
    zoh = analysis.delay_margin(ct.ss([[1.0]], [[1.0]], [[k * dt]], [[0.0]], dt), 400)
    assert res.samples == zoh.samples
    assert res.radius[0] == pytest.approx(abs(1 - k * dt))        # undelayed: z = 1 - k dt


def test_sampled_delay_margin_tends_to_the_continuous_one_less_half_a_sample():
    """As the sample time shrinks the margin tends to the continuous pi / (2 k), less
    about half a sample (the hold's delay)."""
    k, plant = 20.0, ct.ss([[0.0]], [[1.0]], [[1.0]], [[0.0]])
    gaps = []
    for dt in (4e-3, 2e-3, 1e-3):
        res = analysis.sampled_delay_margin(
            plant, ct.ss([[0.0]], [[0.0]], [[0.0]], [[-k]], dt), max_delay=0.1,
            resolution=4.0)
        gaps.append((np.pi / (2 * k) - res.seconds) / dt)
    assert gaps == pytest.approx([0.5] * 3, abs=0.05)


def test_sampled_delay_margin_of_the_arm_at_whole_samples_is_the_delayed_zoh_loop():
    """On the arm's sampled loop (digital LQR at 2 ms): at whole samples of delay the
    loop's largest abs(z) is that of the ZOH loop with the delay as shift registers
    (`delay_margin`'s construction), its whole-sample margin is `delay_margin`'s, and
    the largest abs(z) is continuous as the delay crosses a sample."""
    from tlfmctl.delays import _delayed, _delayed_sampled_loop, unit_feedback
    from tlfmctl.closedloop import design_gains, sampled_delay_parts, sampled_loop_at_plant_input
    from tlfmctl.studies import digital_delay_margin

    ts, loop = 0.002, dict(controller="lqr", sample_time=0.002)
    gains = design_gains(ARM, "lqr", sample_time=ts)
    plant, law = sampled_delay_parts(ARM, gains, **loop)
    parts = tuple(np.asarray(v, dtype=float) for v in (plant.A, plant.B, plant.C, law.A,
                                                       law.B, law.C, law.D))
    broken = sampled_loop_at_plant_input(ARM, gains, **loop)

    def radius(tau):
        return np.abs(np.linalg.eigvals(_delayed_sampled_loop(parts, ts, tau))).max()

    for d in range(4):
        closed = unit_feedback(broken if d == 0 else _delayed(broken, d))[0]
        assert radius(d * ts) == pytest.approx(np.abs(closed.poles()).max(), abs=1e-9)
        if d:
            assert radius(d * ts - 1e-9 * ts) == pytest.approx(radius(d * ts), abs=1e-6)
    res = digital_delay_margin(ARM, gains, **loop)
    assert res.samples == analysis.delay_margin(broken).samples == 1
    assert ts < res.seconds < 2 * ts and radius(res.seconds - res.tolerance) < 1 <= radius(
        res.seconds)


def test_sampled_delay_margin_refuses_bad_input():
    plant = ct.ss([[0.0]], [[1.0]], [[1.0]], [[0.0]])
    law = ct.ss([[0.0]], [[0.0]], [[0.0]], [[-5.0]], 0.01)
    for args, kwargs, words in (
            ((ct.c2d(plant, 0.01), law), {}, "plant must be a continuous-time StateSpace"),
            ((plant, ct.ss([[0.0]], [[0.0]], [[0.0]], [[-5.0]])), {},
             "controller must be a discrete-time StateSpace"),
            ((plant, ct.ss(np.zeros((1, 1)), np.zeros((1, 2)), np.zeros((1, 1)),
                           np.zeros((1, 2)), 0.01)), {}, "controller must read the plant's 1"),
            ((ct.ss([[0.0]], [[1.0]], [[1.0]], [[1.0]]), law), {}, "strictly proper"),
            ((plant, law), {"max_delay": -1.0}, "max_delay must be positive"),
            ((plant, law), {"resolution": np.nan}, "resolution must be positive")):
        with pytest.raises(ValueError, match=words):
            analysis.sampled_delay_margin(*args, **kwargs)
    unstable = analysis.sampled_delay_margin(plant, ct.ss([[0.0]], [[0.0]], [[0.0]], [[5.0]],
                                                          0.01))
    assert unstable.seconds == 0.0 and unstable.samples == -1
    calm = analysis.sampled_delay_margin(plant, ct.ss([[0.0]], [[0.0]], [[0.0]], [[-0.5]], 0.01),
                                         max_delay=0.5, resolution=1.0)
    assert calm.seconds == np.inf and calm.samples == 50


def test_a_sampled_delay_margin_plots_its_scan():
    res = analysis.sampled_delay_margin(ct.ss([[0.0]], [[1.0]], [[1.0]], [[0.0]]),
                                        ct.ss([[0.0]], [[0.0]], [[0.0]], [[-20.0]], 0.01),
                                        max_delay=0.2, resolution=1.0)
    cplt = res.plot()
    assert isinstance(cplt, ct.ControlPlot) and cplt.axes.shape == (1, 1)
    line = cplt.lines[0, 0][0]
    assert np.array_equal(line.get_xdata(), 1e3 * res.delays)
    matplotlib.pyplot.close(cplt.figure)
