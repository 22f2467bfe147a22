"""Build the notebooks from the cells below and execute them, saving their outputs.

    python notebooks/build.py            # all notebooks
    python notebooks/build.py 02         # the ones whose name starts with 02

The notebooks are committed with the outputs of this fresh run; the test suite executes
them again (tests/test_notebooks.py).
"""

import sys
from pathlib import Path

import nbformat
from nbclient import NotebookClient

HERE = Path(__file__).parent


def md(text):
    return nbformat.v4.new_markdown_cell(text.strip())


def code(text):
    return nbformat.v4.new_code_cell(text.strip())


SETUP = code("""
%matplotlib inline
import numpy as np
import matplotlib.pyplot as plt
import control as ct
import tlfmctl
from tlfmctl import TLFM, TLFMParams, lmi, perturbation, analysis, studies, closedloop, plots
""")

NB01 = [
    md("""
# 01 - Reproducing the paper

This notebook walks through the paper *Tracking Control with Vibration Suppression of a
Two-link Flexible Manipulator using Singular Perturbation with Composite Control Design*
with tlfmctl: the model of the Quanser rig, its slow/fast split, the two LMI designs, the
composite simulation, Figures 2-8 and the claims table. Equation numbers are the paper's;
`docs/model.md` maps each to the code.
"""),
    SETUP,
    md("## The arm\n\nThe parameters, with their sources, and the natural frequencies at rest."),
    code("""
from tlfmctl.cli import info_text
print(info_text())
"""),
    md("Mode shapes of each link (clamped-mass modes, normalised to the link mass)."),
    code("""
arm = TLFM()
fig, axes = plt.subplots(1, 2, figsize=(10, 3.4))
for i, (ax, m) in enumerate(zip(axes, arm.modes)):
    x = np.linspace(0, m.length, 200)
    for j, phi in enumerate(m.shape(x)):
        ax.plot(100 * x, phi, label=f"mode {j + 1}, {m.omega[j] / (2 * np.pi):.2f} Hz")
    ax.set_title(f"link {i + 1}: tip load {m.tip_mass:.3f} kg, {m.tip_inertia:.2e} kg m^2")
    ax.set_xlabel("x (cm)"); ax.set_ylabel("phi (-)"); ax.grid(alpha=0.3); ax.legend()
fig.tight_layout()
"""),
    md("## Singular perturbation (eqs. 5-15)"),
    code("""
eps = perturbation.epsilon(arm)
print(f"epsilon = {eps:.5f}, sqrt(epsilon) = {np.sqrt(eps):.4f}")
slow = perturbation.slow_system(arm)
fast = perturbation.fast_subsystem(arm, 0.0, damping=True)
print(slow)
print("fast subsystem poles (fast time scale):", np.round(np.linalg.eigvals(fast.A), 3))
"""),
    md("## The LMI designs (eqs. 27 and 38)"),
    code("""
surface = lmi.sliding_surface(closedloop.PAPER_ALPHA)
print(surface)
print("lambda =", surface.gain.round(4).tolist())
gains = closedloop.design_gains(arm)
k_result = gains.results["k"]
print(k_result)
print("||k|| of the LMI gain =", np.linalg.norm(k_result.gain, 2).round(3))
print(gains.results["k_loop"].message)
print("||k|| refined on the whole loop =", np.linalg.norm(gains.k, 2).round(3))
"""),
    md("""
The LMI-SFC gives the fast gain the design starts from; `design_gains` then refines it on
the whole loop linearised at rest (`closedloop.continuous_fast_gain`), because the LMI's
minimum-gain bound is an infimum it does not attain: the LMI gain moves with the solver's
path, the refined one does not (docs/model.md, issue 19). The runs below use the refined
gain.
"""),
    md("## The composite simulation, with rigid-only for comparison"),
    code("""
composite = tlfmctl.simulate("composite", T=10.0)
rigid = tlfmctl.simulate("rigid_only", T=10.0)
print(composite.output_labels)
"""),
    md("## Figures 2-8"),
    code("""
for name, draw in plots.FIGURES.items():
    draw(composite, rigid)
"""),
    md("## The paper's claims beside ours"),
    code("""
m_c = studies.run_metrics(composite)
m_r = studies.run_metrics(rigid)
rows = [("settling time (s)", "2 s", m_c["settling_time_s"]),
        ("tip after 2 s (mm)", "0.05, 0.005", [1e3 * v for v in m_c["max_abs_tip_deflection_after_2s_m"]]),
        ("torque min (N m)", "-35, -15", m_c["torque_min_Nm"]),
        ("torque max (N m)", "10, 1", m_c["torque_max_Nm"]),
        ("rigid-only tip after 2 s (mm)", "-", [1e3 * v for v in m_r["max_abs_tip_deflection_after_2s_m"]])]
print(f"{'quantity':<32}{'paper':<14}ours (link 1, link 2)")
for name, paper, ours in rows:
    print(f"{name:<32}{paper:<14}{ours[0]:.4g}, {ours[1]:.4g}")
"""),
    md("""
The joints track within 2 s, and the composite law leaves much less vibration than the SMC
alone, but not the paper's 0.05 / 0.005 mm at 2 s; `docs/reproduction.md` discusses why.
"""),
]

NB02 = [
    md("""
# 02 - Stability margins of the fast loop and of the composite loop

For engineers: the fast loop's Bode plot and margins, the composite loop's own poles and
margins from the full linearisation, and maps over the +-90 deg workspace and over payload
mass. Margins are loop-at-a-time (one channel opened, the other closed); the disk margin
is the balanced one, alpha = 1 / max |S - 1/2|.
"""),
    SETUP,
    code("""
arm = TLFM()
gains = closedloop.design_gains(arm)
lmi_k = gains.results["k"].gain      # the LMI-SFC's gain, designed on the fast subsystem
fast = perturbation.fast_subsystem(arm, 0.0, damping=True)   # on the fast time scale
res = analysis.state_feedback_margins(fast, lmi_k, time_unit="fast time unit")
print("gain margins:", res.gain_margin, "phase margins (deg):", res.phase_margin)
print("disk margins:", res.disk_margin, "-> gain intervals", res.disk_gain_margin.round(3).tolist())
res.plot();
"""),
    md("""
These are the margins of the LMI-SFC's gain on the fast subsystem (15), the model it was
designed on. The design runs that gain refined on the whole loop (`gains.k`,
`closedloop.continuous_fast_gain`), and on (15) alone the refined gain is unstable:
"""),
    code("""
refined = analysis.closed_loop_poles(fast.A, fast.B, gains.k)
print("refined gain on the fast subsystem: largest real part", round(float(refined.poles.real.max()), 3))
"""),
    md("""
## The composite loop, linearised

The fast-subsystem margins assume the slow loop stays out of the way; the refined gain
shows it does not. The composite loop broken at the plant input, linearised at the
reference's end point, says what the whole loop tolerates.
"""),
    code("""
final = (np.pi / 4, np.pi / 6)
lin = closedloop.linearize_loop(arm, gains, final)
poles = lin.poles()
print("slowest composite-loop poles:", np.round(sorted(poles, key=abs)[:6], 3))
L = closedloop.loop_at_plant_input(arm, gains, final)
full = analysis.loop_margins(L)
print("composite loop: gain margins", full.gain_margin.round(3), "phase margins", full.phase_margin.round(1),
      "disk margins", full.disk_margin.round(3))
full.plot();
"""),
    md("""
How to read these: each channel's loop is opened with the other closed. Its open loop
contains the arm's free rigid-body motion, so the loop needs a *minimum* gain: a classical
gain margin below 1 is a downward margin (0.065 means the gain may fall to 6.5 % before
the loop goes unstable), above 1 an upward one. The disk margin alpha covers gain and
phase changes together: alpha = 1.8 tolerates any simultaneous gain change within
[0.053, 19] and phase change within +-84 deg in that channel.
"""),
    md("## Controllability across the workspace\n\nHow weakly the joint torques reach each flexible mode, by the PBH test."),
    code("""
a, b = perturbation.fast_matrices(arm, 0.0, damping=True)
ctrb = analysis.controllability(a, b)
print("Kalman rank", ctrb.rank, "of", ctrb.n_states, "(tolerance", f"{ctrb.tolerance:.2e})")
ctrb.plot();
"""),
    md("""
## One gain over the workspace and over payload mass: the fast subsystem's view

The gain was proven (one Lyapunov matrix) for the nominal payload over +-90 deg. On the
fast subsystem (15) alone, what happens when the payload changes?
"""),
    code("""
payloads = [0.05, 0.157, 0.3, 0.5]
sweep = studies.workspace_sweep(arm, lmi_k, payload_mass=payloads)
for p, mass in enumerate(payloads):
    print(f"payload {mass:5.3f} kg: fast subsystem stable at every theta2: {bool(np.all(sweep.max_real[p] < 0))}, "
          f"largest real part {sweep.max_real[p].max():8.3f}")
sweep.plot();
"""),
    md("""
## The same question asked of the whole loop

(15) assumes the slow law leaves the fast dynamics alone. The SMC's switching term,
rho tanh(s / phi) with rho / phi = 10 N m s/rad on the joint rates, does not: it holds the
joints much stiffer than "free" at the flexible frequencies. Linearising the whole loop
answers the question directly. The controller is the nominal arm's (its gains *and* its
model terms M_s, h_s, delta-bar); only the plant carries the other payload.
`controller_model="plant"` would give the controller each payload instead.
"""),
    code("""
full_sweep = studies.closed_loop_sweep(arm, gains, np.radians(np.linspace(-90, 90, 13)), payload_mass=payloads)
print("whole loop stable everywhere:", full_sweep.stable_everywhere)
weak = np.unravel_index(np.argmax(full_sweep.max_real), full_sweep.max_real.shape)
print(f"slowest decay {full_sweep.max_real.max():.3f} 1/s at theta2 = {np.degrees(full_sweep.theta2[weak[1]]):.0f} deg, "
      f"payload {full_sweep.payload_mass[weak[0]]} kg; least damping ratio {full_sweep.min_damping.min():.4f}; "
      f"smallest disk margin {full_sweep.disk_margin.min():.3f}")
full_sweep.plot();
"""),
    md("""
The fast subsystem alone calls the light-payload arms unstable; the whole loop, with a
controller that knows only the nominal payload, is stable on all of them, with disk
margins near 1.7-1.9. Where the design is weakest is the heavy payload: the slowest
closed-loop decay, about 1.0 1/s. The least-damped mode everywhere, with damping near
0.02, is the third flexible mode, the one the joint torques barely reach: it keeps its
structural damping and nothing more.
"""),
    code("""
for row in full_sweep.table()[::6]:
    print("theta2 %6.1f deg  M_p %.3f kg  rank %d  PBH %.1e  max Re %.3f  zeta %.4f  GM %.3g  PM %.1f  disk %.3f" % row)
"""),
    md("""
## Plants the controller does not know: Monte Carlo

The controller designed once on the nominal arm; each draw a plant with its own payload
(mass and inertia), link stiffnesses, elbow mass, modal damping and 2-4 modes per link.
Each draw runs the paper's scenario (5 s here, 10 s in `tlfmctl reproduce`) and linearises
the loop at rest. Eight draws here
(`tlfmctl reproduce` makes 64; docs/reproduction.md has them).
"""),
    code("""
mc = studies.monte_carlo(8, seed=0, T=5.0)
print(f"stable: {mc.stable_fraction:.0%} of {len(mc.draws)}; largest real part at rest "
      f"{np.nanmax(mc.max_real):.3f} 1/s")
w = mc.worst()
print("worst draw:", {k: round(v, 4) if isinstance(v, float) else v for k, v in mc.draws[w].items()})
print("tip after 2 s follows (Spearman):", {k: round(v, 2) for k, v in mc.correlations().items()})
mc.plot();
"""),
    md("""
## Spillover: modes the design does not model

The fast gain is designed on two modes per link. On a plant with three, what the controller
sees of the third mode depends on how the deflection is sensed: the whole field projected
on its modes (`sensor_points=None`) does not see it at all; two points per link do. The
entries below are how much of link 1's third mode is read as its first two coordinates.
"""),
    code("""
from tlfmctl.controllers import modal_map
plant3 = TLFM(n_modes=3)
for points in (None, (0.5, 1.0), (0.25, 0.5)):
    print(f"sensing {str(points):12s} leak of link 1's mode 3:", modal_map(arm, plant3, points)[:2, 2].round(2))
spill = studies.spillover_study(arm, {"LMI gain": lmi_k, "default": gains.k}, plant_modes=(2, 3),
                                sensor_points=(None, (0.5, 1.0), (0.25, 0.5)),
                                theta2=np.radians([-90, 0, 90]), T=2.5)
for row in spill.rows():
    print(f"{row['design']:8s} {row['sensing']:16s} {row['plant_modes']} modes: max Re at rest {row['max_real']:7.3f}, "
          f"at the start {row['start_max_real']:10.3g}, stable {row['stable']}, "
          f"tip after 2 s {np.round(np.array(row['tip_after_2s_m']) * 1e3, 4)} mm")
spill.plot();
"""),
    md("""
With the LMI gain and the deflection sensed at quarter- and mid-span the loop is stable
*at rest* but the run diverges within milliseconds: at the scenario's first instant, with
the sliding-mode law away from its operating point at rest, the loop through the leaked
third-mode rate is unstable. Sensing at mid-span and tip (or the whole field) fixes it;
docs/model.md ("Spillover") and the reproduction report show what a roll-off does and does
not do. The default's refined gain, half the LMI gain's size, holds with every sensing.
"""),
]

NB03 = [
    md("""
# 03 - LMI-SFC against pole placement, LQR and rigid-only

For researchers: the same scenario, the same slow law (the SMC), four fast laws. Poles,
margins, time responses and the metrics table.
"""),
    SETUP,
    code("""
arm = TLFM()
names = ["composite", "pole_placement", "lqr", "rigid_only"]
gains = {n: closedloop.design_gains(arm, n) for n in names}
a, b = perturbation.fast_matrices(arm, 0.0, damping=True)
# on the fast subsystem, the composite's LMI gain (the runs use it refined on the whole loop)
fast_k = {n: gains[n].results["k"].gain if n == "composite" else gains[n].k for n in names[:3]}
for n in names[:3]:
    p = analysis.closed_loop_poles(a, b, fast_k[n])
    print(f"{n:<15} ||k|| = {np.linalg.norm(fast_k[n], 2):8.3f}  least damping {p.min_damping:.4f}  "
          f"slowest Re {p.poles.real.max():.3f}")
print(f"composite, refined: ||k|| = {np.linalg.norm(gains['composite'].k, 2):.3f}, on the fast "
      f"subsystem slowest Re {analysis.closed_loop_poles(a, b, gains['composite'].k).poles.real.max():.3f}")
"""),
    code("""
fig, axes = plt.subplots(1, 3, figsize=(14, 4.2))
for ax, n in zip(axes, names[:3]):
    analysis.closed_loop_poles(a, b, fast_k[n]).plot(ax=ax)
    ax.set_title(f"{n}: " + ax.get_title(), fontsize=9)
fig.tight_layout()
"""),
    md("## Fast-loop margins"),
    code("""
for n in names[:3]:
    m = analysis.state_feedback_margins((a, b), fast_k[n])
    print(f"{n:<15} GM {np.round(m.gain_margin, 3)}  PM {np.round(m.phase_margin, 1)}  disk {np.round(m.disk_margin, 3)}")
"""),
    md("""
## Time responses on the full arm

The paper's scenario for 5 s (its 10 s in `tlfmctl reproduce`): the metrics read after 2 s
(settling, tip deflection and torque) are the same as over 10 s; the RMS over the run is
over these 5 s.
"""),
    code("""
runs = {n: tlfmctl.simulate(n, T=5.0, gains=gains[n]) for n in names}
fig, axes = plt.subplots(1, 2, figsize=(11, 3.6))
for n, r in runs.items():
    for i, ax in enumerate(axes):
        ax.semilogy(r.time, 1e3 * np.abs(r.outputs[f"tip[{i}]"]) + 1e-9, label=n, lw=1)
for i, ax in enumerate(axes):
    ax.set_title(f"tip deflection, link {i + 1}"); ax.set_xlabel("time (s)"); ax.set_ylabel("|u| (mm)")
    ax.set_ylim(1e-6, None); ax.grid(alpha=0.3); ax.legend(fontsize=8)
fig.tight_layout()
"""),
    md("## Metrics"),
    code("""
fields = ["settling_time_s", "max_abs_tip_deflection_after_2s_m", "rms_tip_deflection_m",
          "max_abs_torque_after_20ms_Nm", "torque_min_Nm"]
print(f"{'controller':<16}" + "".join(f"{f[:24]:>26}" for f in fields))
for n, r in runs.items():
    m = studies.run_metrics(r)
    print(f"{n:<16}" + "".join(f"{m[f][0]:>12.4g},{m[f][1]:>12.4g} " for f in fields))
"""),
    md("""
Fast gains designed on the fast subsystem alone carry over to the full arm unevenly: the
time scales are only sqrt(epsilon) = 0.13 apart on this rig.

## More LMI designs (0.2)

Every design below is verified in NumPy before it is returned (`res.margin` is how far inside
its LMIs the gain is, relative to their size). A discrete-time design on the fast subsystem
sampled by `control.sample_system`, beside `control.dlqr`; an input-bounded design whose
invariant ellipsoid keeps |k_i x| within the rig's torque limits from the given initial
states; and an H-infinity design from input disturbances to (x, u), with its bound beside the
closed loop's norm computed by a frequency sweep.
"""),
    code("""
fast = perturbation.fast_subsystem(arm, 0.0, damping=True)
sampled = ct.sample_system(fast, 0.01)
res = lmi.state_feedback(sampled.A, sampled.B, dt=0.01, decay=0.5)
k_dlqr, _, e_dlqr = ct.dlqr(sampled.A, sampled.B, np.eye(8), np.eye(2))
print(f"discrete LMI: max |z| {np.abs(res.closed_loop_poles).max():.5f} < exp(-0.5 dt) = "
      f"{np.exp(-0.005):.5f};  dlqr: max |z| {np.abs(e_dlqr).max():.5f}")

x0 = np.zeros((4, 8)); x0[0, 0], x0[1, 0], x0[2, 1], x0[3, 1] = 0.01, -0.01, 0.01, -0.01
bounded = lmi.state_feedback(a, b, decay=0.1, input_bound=[8.39, 1.04], initial_states=x0)
closed = ct.ss(a - b @ bounded.gain, np.zeros((8, 1)), -bounded.gain, 0)
peaks = np.max([np.abs(ct.initial_response(closed, np.linspace(0, 40, 4001), x).outputs).max(axis=1)
                for x in x0], axis=0)
print("input-bounded: simulated peaks", peaks.round(3), "N m, bounds [8.39, 1.04]")

hinf = lmi.hinf_state_feedback(a, b, b, np.vstack([np.eye(8), np.zeros((2, 8))]),
                               np.vstack([np.zeros((8, 2)), np.eye(2)]))
print(f"H-infinity: gamma {hinf.gamma:.4f}, closed-loop norm by sweep {hinf.closed_loop_norm:.4f} "
      f"({hinf.status})")
"""),
    md("""
## Can the paper's claims be met? Tip vibration against torque

Each fast design in the composite law on the full arm, the paper's scenario: the tip
deflection left after 2 s against the peak torque after the first sample, with the paper's
claims (black) and the rig's limits (red). `tlfmctl reproduce` runs the whole family (13
designs, the H-infinity ones too: their large gains make the loop stiff, and each run takes
a stiff integrator about 100 s) and tabulates it in its report; here a few of them, 5 s each.
"""),
    code("""
family = studies.fast_design_family(arm, decays=(0.05, 0.2, 1.0), bounded_decays=(0.2,),
                                    hinf_weights=())
trade = studies.fast_design_tradeoff(arm, family, T=5.0)
for row in trade.rows():
    print(f"{row['name']:<24} ||k|| {row['gain_norm']:9.3g}  tip after 2 s "
          f"{np.round(np.array(row['tip_after_m']) * 1e3, 3)} mm  peak torque "
          f"{np.round(row['peak_torque_Nm'], 2)} N m  claims {row['meets_claims']}  "
          f"limits {row['within_limits']}")
trade.plot();
"""),
    md("""
No design meets the claims: the designs that leave least vibration ask link 1 for more
torque than the rig's 8.39 N m right after the start, when the fast state jumps to
-delta-bar(0); those within the limits leave several times more vibration. `min_gain`
minimises the LMI's gain bound, not the gain: the input-bounded design reaches the same
decay with a gain a hundred times smaller, and leaves more vibration.
"""),
    md("""
## On plants the controllers do not know

The same four controllers, designed on the nominal arm, on a plant with a 0.5 kg payload
and on one with three modes per link (fed the plant's deflections in their own two modes).
`tlfmctl reproduce` adds computed torque and the heavy arm known to the controller, and
runs 10 s where these run 5 s (the tip deflection after 2 s is the same).
"""),
    code("""
cases = {k: studies.MISMATCH_CASES[k] for k in ("nominal", "payload 0.5 kg, unknown", "3 modes per link")}
mm = studies.model_mismatch(controllers=names, cases=cases, T=5.0)
for n in names:
    print(f"{n:<15}" + "".join(
        f"  {k}: tip {1e3 * mm.value('max_abs_tip_deflection_after_2s_m', n, k):7.3f} mm"
        for k in cases))
mm.plot();
"""),
]

NB05 = [
    md("""
# 05 - Digital control: why the paper's design fails at 500 Hz, and a digital design

For students. The rig runs its controller at 500 Hz: every T = 2 ms the controller reads the
sensors, computes a torque, and a zero-order hold keeps that torque until the next sample.
The paper designed in continuous time. This notebook shows what happens when its design is
sampled, finds the physical reason, and builds a digital design step by step. Everything is
a python-control object: the digital controller is a discrete-time `NonlinearIOSystem`
whose `dt` is the sample time.
"""),
    SETUP,
    md("""
## 1. The continuous loop has a very fast pole

Linearise the whole continuous loop at rest and look at its fastest pole. Then look at the
arm's *instantaneous* inertia at each joint, 1 / (N^-1)_ii: how hard the joint is to
accelerate in the first instant, before the links have time to bend.
"""),
    code("""
arm = TLFM()
paper = closedloop.design_gains(arm)
poles = closedloop.linearize_loop(arm, paper).poles()
print(f"fastest pole of the continuous loop: {poles.real.min():.3g} 1/s")
n_inv = np.linalg.inv(arm.mass_matrix(np.zeros(arm.n_dof)))
print("instantaneous joint inertias (kg m^2):", (1 / np.diag(n_inv)[:2]).round(6))
print("hub inertias (kg m^2):", np.round(arm.params.hub_inertia, 6))
print(f"rho / phi / J_2 = {10.0 / (1 / n_inv[1, 1]):.3g} 1/s")
"""),
    md("""
Joint 2, the elbow, has an instantaneous inertia of only 6.8e-5 kg m^2, far below its
drive's 3e-3: the elbow torque's reaction is taken up by the tip of link 1, which turns.
The sliding-mode law's switching term rho tanh(s / phi) acts like a rate gain
rho / phi = 10 N m s/rad on that inertia: a pole of order -1.5e5 1/s (with the couplings, the
loop's fastest above). Sampling such a pole every 2 ms is hopeless: a sampled rate gain K on an inertia J is stable only
while K T / J < 2.

## 2. The paper's design, sampled
"""),
    code("""
ts = 0.002
loop = closedloop.linearize_sampled_loop(arm, paper, sample_time=ts)
print(f"largest |z| of the sampled loop at T = 2 ms: {np.abs(loop.poles()).max():.3g}")
limit = studies.max_stable_sample_time(arm, paper)
print(f"largest stable sample time: {limit.sample_time * 1e6:.3g} us ({1e-3 / limit.sample_time:.3g} kHz)")
sampled = tlfmctl.simulate("composite", T=4.0, gains=paper, sample_time=ts, saturate=True)
m = studies.run_metrics(sampled)
print("saturated at the rig's limits: joint errors after 2 s", np.round(m["max_abs_error_after_2s_rad"], 3), "rad")
"""),
    md("""
## 3. A digital design

Two changes make the sliding-mode law digital (`design_gains(sample_time=T)`):

- **Gao's discrete reaching law**: ask the sampled sliding variable for
  s(k+1) - s(k) = -q T s(k) - eps T sat(s(k) / boundary), which on the slow model is the
  torque tau_s = M_s (theta_d'' - lambda e' - q s - eps sat(s / boundary)) + h_s + D_1 theta'.
  The reaching rate q is in acceleration units, the same on both joints.
- **Filtered joint rates** (a first-order 20 Hz low-pass, `closedloop.RATE_FILTER`), so the
  elbow's fast mode is not fed back at full gain.

q is then picked from the sampled loop of the slow law alone: the largest q of a grid
whose linearised sampled loop is stable over the workspace at q *and* at 2 q (a 6 dB
margin). The fast gain starts as the LMI-SFC of (38) on the zero-order-hold fast
subsystem, with the discrete-time LMI, and is then refined on the whole sampled loop
(`closedloop.sampled_fast_gain`): the static gain that minimises a quadratic cost of tip
deflection, joint error and fast torque over the workspace, at q and at 2 q, with every
iterate keeping the loop stable.
"""),
    code("""
digital = closedloop.design_gains(arm, sample_time=ts)
for q, radius in digital.results["reaching"]:
    print(f"q = {q:6.2f} 1/s: largest |z| over the workspace {radius:.4f}")
print("chosen (q, eps, boundary):", np.round(digital.reaching, 4), " fast gain norm",
      round(float(np.linalg.norm(digital.k, 2)), 3))
d = digital.results["k_sampled"]
print(f"sampled-loop cost: LMI gain {d.start_cost:.4g}, refined {d.cost:.4g}; "
      f"largest |z| {d.radius:.4f}")
ctrl = tlfmctl.digital_controller(arm, "composite", ts, digital)
print(ctrl.dt, ctrl.input_labels[:4], ctrl.output_labels[:2], ctrl.state_labels)
"""),
    md("## 4. Digital composite against digital rigid-only at 500 Hz, torques saturated"),
    code("""
runs = {name: tlfmctl.simulate(name, T=10.0, sample_time=ts, saturate=True,
                               gains=closedloop.design_gains(arm, name, sample_time=ts))
        for name in ("composite", "rigid_only")}
for name, r in runs.items():
    m = studies.run_metrics(r)
    print(f"digital {name:<11} error after 2 s {np.round(m['max_abs_error_after_2s_rad'], 5)} rad, "
          f"tip RMS {np.round(np.array(m['rms_tip_deflection_m']) * 1e3, 3)} mm")
plots.joint_tracking_plot(runs["composite"], ("digital rigid_only", runs["rigid_only"]), label="digital composite");
plots.tip_deflection_plot(runs["composite"], ("digital rigid_only", runs["rigid_only"]), label="digital composite");
"""),
    code("""
plots.sampled_pole_plot({"paper's design, sampled": loop,
                         "digital composite": closedloop.linearize_sampled_loop(arm, digital, sample_time=ts)});
"""),
    md("""
The digital composite is stable at 500 Hz, tracks joint 1 within 0.01 rad after 2 s
(joint 2 to 0.015, as digital rigid-only: its slow law is what limits it) and leaves less
tip vibration than the digital rigid-only law on both links. Its fast gain is refined
with the loop held stable also where the reaching law leaves its boundary layer
(`closedloop.SAMPLED_DESIGN_RATES`). The
LMI gain alone does not: it was designed on the sampled fast subsystem (15), which knows
nothing of the rate filter, the hold or the slow law's coupling through the elbow. The
price of the refinement is margin, and a design tuned to its sample time:
"""),
    code("""
lmi_only = type(digital)(**{**digital.__dict__, "k": digital.results["k"].gain})
for label, g in (("refined", digital), ("LMI gain only", lmi_only)):
    L = closedloop.sampled_loop_at_plant_input(arm, g, sample_time=ts)
    m = analysis.loop_margins(L)
    r = studies.run_metrics(tlfmctl.simulate(T=10.0, sample_time=ts, saturate=True, gains=g))
    radii = [float(np.abs(closedloop.linearize_sampled_loop(arm, g, sample_time=t,
                                                            resample=True).poles()).max())
             for t in (0.001, 0.002, 0.003)]
    print(f"{label:<14} disk margins {np.round(m.disk_margin, 3)}, tip RMS "
          f"{np.round(np.array(r['rms_tip_deflection_m']) * 1e3, 3)} mm, largest |z| at "
          f"1/2/3 ms {np.round(radii, 4)}")
analysis.loop_margins(closedloop.sampled_loop_at_plant_input(arm, digital, sample_time=ts)).plot();
"""),
]

_EXERCISES = [
    ("""
## Exercise 1 - epsilon

The paper takes 1/epsilon as the smallest entry of the stiffness matrix K_2. With our
mode normalisation K_2 = diag(omega_ij^2 m_i), m_i = rho_i l_i. Compute epsilon for the
default arm from `arm.modes[i].omega` and `arm.modes[i].link_mass`.
""", "eps_answer = None  # your code here", """
eps_answer = 1 / min(min(m.omega**2 * m.link_mass) for m in arm.modes)
""", "coursework.check_epsilon(arm, eps_answer)"),
    ("""
## Exercise 2 - controllability

Build the fast subsystem on real time, `perturbation.fast_matrices(arm, 0.0,
timescale="real")`, and find its least controllable mode with the PBH test
(sigma_min of [A - lambda I, B] for each eigenvalue lambda). Give its frequency in Hz.
""", "weakest_hz = None  # your code here", """
a, b = perturbation.fast_matrices(arm, 0.0, timescale="real")
values = np.linalg.eigvals(a)
pbh = [np.linalg.svd(np.hstack([a - lam * np.eye(8), b]), compute_uv=False)[-1] for lam in values]
weakest_hz = abs(values[int(np.argmin(pbh))]) / (2 * np.pi)
""", "coursework.check_weakest_mode(arm, 0.0, weakest_hz)"),
    ("""
## Exercise 3 - place the fast poles

On the (damped) fast subsystem at theta2 = 0 (fast time scale), keep each mode's frequency
and move every pole's real part to -0.5. Compute the gain with `ct.place`.
""", "k_place = None  # your code here", """
poles = np.linalg.eigvals(A)
targets = -0.5 + 1j * poles.imag
k_place = ct.place(A, B, targets)
""", "coursework.check_pole_placement(A, B, k_place, -0.5 + 1j * np.linalg.eigvals(A).imag)"),
    ("""
## Exercise 4 - pose the LMI with a decay rate

Pose eq. (38) with a decay rate of 0.3 yourself in PICOS: find P >= I and S with
A P - B S + P A^T - S^T B^T + 2 (0.3) P < 0, solve it with `lmi.solve` (the Clarabel
bridge), and return k = S P^-1. (`lmi.state_feedback(A, B, decay=0.3)` does the same.)
""", "k_lmi = None  # your code here", """
import picos
P = picos.SymmetricVariable("P", 8)
S = picos.RealVariable("S", (2, 8))
problem = picos.Problem()
problem.add_constraint(P >> np.eye(8))
problem.add_constraint(A * P - B * S + P * A.T - S.T * B.T + 2 * 0.3 * P << -1e-6 * np.eye(8))
lmi.solve(problem)
k_lmi = np.array(S.value) @ np.linalg.inv(np.array(P.value))
""", "coursework.check_decay_design(A, B, k_lmi, 0.3)"),
    ("""
## Exercise 5 - read a Bode plot

The Bode plot below is the loop of channel 0 (joint 1 torque) of the fast loop under the
LQR gain, the other channel closed. Read the classical phase margin in degrees: 180 plus
the phase where |L| crosses 1 (the dashed line marks the crossover).
""", """
res = analysis.state_feedback_margins((A, B), k_lqr)
res.plot();
pm_answer = None  # your reading, in degrees
""", """
res = analysis.state_feedback_margins((A, B), k_lqr)
res.plot();
pm_answer = res.phase_margin[0]
""", "coursework.check_phase_margin((A, B), k_lqr, 0, pm_answer)"),
]


def _coursework(solutions):
    cells = [
        md("""
# 04 - Coursework: the fast subsystem of a flexible arm
""" + ("""
**Solutions.** The same exercises with worked answers; every check should say *correct*.
""" if solutions else """
Five short exercises on the paper's fast subsystem. Replace each `None` with your answer
and run the check cell below it: it says whether the answer is right, and what is off if
not. Solutions are in `04_coursework_solutions.ipynb`.
""")),
        SETUP,
        code("""
from tlfmctl import coursework
arm = TLFM()
A, B = perturbation.fast_matrices(arm, 0.0, damping=True)
k_lqr = lmi.lqr_gain(A, B).gain
print("fast subsystem:", A.shape, B.shape)
"""),
    ]
    results = []
    for i, (text, blank, answer, check) in enumerate(_EXERCISES):
        cells += [md(text), code(answer if solutions else blank),
                  code(f"result_{i + 1} = {check}")]
        results.append(f"result_{i + 1}")
    if solutions:
        cells.append(code("assert all([" + ", ".join(results) + "]), 'a solution failed its check'"))
    return cells


NB06 = [
    md("""
# 06 - The model against the real rig

Everything so far was checked against physics. Here the model meets the machine: one
measured run of a real Quanser 2DSFL under Quanser's own 500 Hz LQR, shipped with
tlfmctl (`tlfmctl.rig`, docs/rig.md). We read it, rebuild Quanser's controller, replay it
on the model, and see what the datasheet arm gets wrong and what the identified arm gets
right.
"""),
    SETUP,
    code("""
from tlfmctl import rig, sensors
run = rig.load_run("quanser_2dsfl_fsf")
print(run.name, len(run.t), "samples at", run.sample_time, "s;", list(run.data))
"""),
    md("""
## 1. Quanser's loop

`rig.quanser_lqr()` is the lab controller as a discrete-time python-control system:
40 Hz rate filters on the encoders, bias removal and a 2 Hz low-pass on the gauges,
I = sat(K (x_ref - x)) per stage, forward Euler at 500 Hz.
"""),
    code("""
lqr = rig.quanser_lqr()
print(lqr.dt, lqr.input_labels, lqr.output_labels[:2])
print("encoder counts at the joints (rad):", sensors.encoder_resolution())
"""),
    md("""
## 2. Replay on the datasheet arm and on the identified arm

`rig.replay(run, params)` runs that controller on the model against the run's own
references, through the model's encoders, gauges and drives. The fit is MATLAB's NRMSE
(100 % perfect, 0 % no better than the mean).
"""),
    code("""
sims = {"datasheet": rig.replay(run, TLFMParams()), "identified": rig.replay(run, rig.identified_params())}
for label, sim in sims.items():
    print(f"{label:<11}", {c: round(v, 1) for c, v in sim.nrmse(run).items()})
"""),
    md("""
The datasheet arm has no joint friction: under Quanser's loop its fast joint-velocity loops
are undamped and the currents go into a limit cycle (fits far below zero). The real rig's
joints have viscous and Coulomb friction (they stick between moves), and its links are
softer than beam theory. The identified arm has both:
"""),
    code("""
plots.rig_plot(run, {"identified": sims["identified"]});
"""),
    code("""
p0, p = TLFMParams(), rig.identified_params()
for field in ("flexural_rigidity", "modal_damping", "joint_damping", "joint_coulomb", "drive_efficiency",
              "gauge_gain"):
    print(f"{field:<18} datasheet {getattr(p0, field)}  identified {np.round(getattr(p, field), 4)}")
"""),
    md("""
## 3. A weaker drive or a heavier hub?

On a bare inertia a torque scale and an inertia are the same thing. On this arm the links'
and the elbow's masses are known, so a 10 % weaker drive and a 10 % heavier hub move the
joint differently, and the run tells them apart (`rig.sensitivity` on the whole run finds
their estimates correlated by -0.13 and +0.34: docs/rig_report.md). Here on the first 5 s:
"""),
    code("""
short = run.window(0.0, 5.0)
# three arms in one batched replay (the engine: each the same as its own rig.replay)
base, weak, heavy = rig.replay_batch(short, [
    p, rig.apply_parameters(p, {"torque_scale_1": 0.9}),          # scales of p's values
    rig.apply_parameters(p, {"hub_inertia_scale_1": 1 / 0.9})])
for label, sim in (("weaker drive", weak), ("heavier hub", heavy)):
    print(f"{label:<13} joint 1 moved by up to {np.abs(sim['theta1_deg'] - base['theta1_deg']).max():.3f} deg")
print("between the two:", round(float(np.abs(weak['theta1_deg'] - heavy['theta1_deg']).max()), 3), "deg")
"""),
    md("""
## 4. Partial-state feedback, predicted

Quanser's lab switch masks the deflection states. The shipped run is full-state; the
identified arm predicts the partial-state loop on the same references, without refitting.
"""),
    code("""
partial = rig.replay(run, p, feedback="partial")
plots.rig_plot(run, {"identified, full state": sims["identified"], "identified, partial state": partial});
for c in ("defl1_deg", "defl2_deg"):
    print(c, "RMS full", round(float(np.sqrt(np.mean(sims['identified'][c]**2))), 4),
          "partial", round(float(np.sqrt(np.mean(partial[c]**2))), 4), "deg")
"""),
    md("""
## 5. Fitting your own run

`rig.fit(runs, params, parameters=...)` is simulation-error least squares over replays.
Here it recovers two parameters of a synthetic run (the model itself, with a known link-1
stiffness and drive-1 torque scale, joint 2 sticking and slipping under stage 1's moves)
from a start 30 % off, on stage 1's columns; on your own rig, load your runs with
`rig.load_run(path)` (CSV or QUARC `.mat` logs, docs/rig.md) and start from
`rig.identified_params()`. The encoders' counts make the cost rough at the finest scale,
which is why `fit` differentiates centrally with 5 % steps (`rig.FIT_STEP`, docs/rig.md).
"""),
    code("""
base = p
truth = {"rigidity_scale_1": 0.6, "torque_scale_1": 0.8}
synthetic = rig.replay(run.window(0.0, 2.0), rig.apply_parameters(base, truth))
res = rig.fit(synthetic, base, parameters=list(truth), columns=("theta1_deg", "defl1_deg", "current1_cmd_A"),
              start={"rigidity_scale_1": 0.8, "torque_scale_1": 1.05}, max_nfev=8)
print({k: round(v, 4) for k, v in res.values.items()}, "after", res.nfev, "evaluations;",
      "defl1 fit", round(res.fit_before[0]["defl1_deg"], 1), "->", round(res.fit_after[0]["defl1_deg"], 1), "%")
"""),
]

NB07 = [
    md("""
# 07 - Output feedback from the rig's sensors

The digital composite of notebook 05 reads every modal coordinate and rate. The rig
measures none of them: a quantised encoder per joint and one strain gauge per link. Here
the same law runs on the estimates of a Kalman filter designed on the controller's model,
on the identified arm of notebook 06, against Quanser's own LQR on the same sensors.
"""),
    SETUP,
    code("""
from tlfmctl import rig, estimation
from tlfmctl.sensors import Sensors
run = rig.load_run("quanser_2dsfl_fsf")
noise, stretches = rig.gauge_noise_rms(run)
print("gauge noise measured in the run's quiet stretches (rad):", noise.round(6))
design = TLFM(rig.design_params())     # the controllers' model: no Coulomb friction
plant = TLFM(rig.identified_params())  # the plant: with it
"""),
    md("""
## 1. The estimator

`estimation.design_estimator` discretises the model at rest with a zero-order hold at
theta2 points over a turn, adds a bias state per gauge, and asks `control.dlqe` for the
steady-state Kalman filter. Its error poles are inside the unit circle at every
elbow angle; the slowest are the biases'.
"""),
    code("""
est = estimation.design_estimator(design, 0.002)
for th in (0.0, np.pi / 6, np.pi / 2):
    print(f"theta2 = {th:.2f}: largest |z| of the error {np.abs(est.error_poles(th)).max():.5f}")
"""),
    md("""
## 2. Separation: the observer-based loop's poles

Linearised at rest at a point of the schedule, the output-feedback loop has exactly the
state-feedback loop's poles and the filter's error poles.
"""),
    code("""
gains = closedloop.design_gains(design, "composite", sample_time=0.002)
theta = (np.pi / 4, np.pi / 6)
out = closedloop.linearize_sampled_loop(design, gains, theta, feedback="output", estimator=est).poles()
state = closedloop.linearize_sampled_loop(design, gains, theta).poles()
union = np.concatenate([state, est.error_poles(np.pi / 6)])
print(len(out), "poles; farthest from the union:",
      max(np.abs(union - p).min() for p in out))
for label, fb in (("state feedback", "state"), ("output feedback", "output")):
    L = closedloop.sampled_loop_at_plant_input(design, gains, theta, feedback=fb, estimator=est)
    m = analysis.loop_margins(L)
    print(f"{label:<16} disk margins at the plant input {np.round(m.disk_margin, 3)}")
"""),
    md("""
## 3. The square waves, against Quanser's LQR

The shipped run's own references (25 and 10 deg square waves through the rig's rate
limiters), from rest, with quantised encoders, noisy and biased gauges and the current
limits on. Both controllers read the same sensors.
"""),
    code("""
scene = dict(arm=design, plant=plant, T=19.436, trajectory=rig.LoggedReference(run),
             disturbance=False, theta0=(0.0, 0.0), saturate="current", sensors=Sensors())
runs = {"Quanser's LQR": closedloop.simulate(rig.quanser_lqr(rig.identified_params()), **scene),
        "composite, output feedback": closedloop.simulate("composite", gains=gains,
                                                         sample_time=0.002, **scene)}
for label, r in runs.items():
    tip = [1e3 * np.sqrt(np.mean(np.asarray(r.outputs[f"tip[{i}]"]) ** 2)) for i in range(2)]
    settle = studies.step_settling(r)
    worst = [max(s[1][i] for s in settle) for i in range(2)]
    print(f"{label:<28} tip RMS {np.round(tip, 3)} mm, longest settling to 0.5 deg {worst} s")
plots.sensor_plot(runs);
"""),
    md("""
## 4. Estimates against the truth

The filter's first modal coordinate of each link and its joint rates against the
plant's. The plant has Coulomb friction the filter's model does not: the joints stick
where the model says they glide, and the estimates carry that error.
"""),
    code("""
plots.estimate_plot(runs["composite, output feedback"]);
"""),
    md("""
`tlfmctl reproduce` runs the whole comparison (`rig.sensor_study`: both scenarios, and
the runs that say what limits the composite) in its section "With the rig's sensors".
"""),
]


NOTEBOOKS = {
    "01_reproduce_paper.ipynb": NB01,
    "02_stability_margins.ipynb": NB02,
    "03_pole_placement_baseline.ipynb": NB03,
    "04_coursework.ipynb": _coursework(False),
    "04_coursework_solutions.ipynb": _coursework(True),
    "05_digital_control.ipynb": NB05,
    "06_rig_validation.ipynb": NB06,
    "07_output_feedback.ipynb": NB07,
}


def build(name, cells):
    nb = nbformat.v4.new_notebook(cells=cells)
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3",
                                 "language": "python"}
    NotebookClient(nb, timeout=600, kernel_name="python3",
                   resources={"metadata": {"path": str(HERE)}}).execute()
    nbformat.write(nb, HERE / name)
    print("built", name)


if __name__ == "__main__":
    wanted = sys.argv[1:]
    for name, cells in NOTEBOOKS.items():
        if not wanted or any(name.startswith(w) for w in wanted):
            build(name, cells)
