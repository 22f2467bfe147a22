"""Figures of closed-loop runs: the paper's Figures 2-8, each readable on its own.

Every function takes `control.TimeResponseData` from `tlfmctl.simulate` (a run, and
optionally a comparison run drawn dashed), draws, and returns a `control.ControlPlot`, as
python-control's plots do; each takes ``ax=`` to draw into axes of the caller's. A run is
labelled with `label`, else with its ``sysname`` (the controller's name, for runs of
`tlfmctl.simulate`). Nothing here computes a result; the linear-analysis plots live with
their results in `tlfmctl.analysis` and `tlfmctl.studies`.
"""

from __future__ import annotations

import numpy as np

from ._plotting import axes_grid, control_plot
from .params import TLFMParams

__all__ = ["FIGURES", "sampled_pole_plot", "joint_tracking_plot", "modes_plot",
           "tip_deflection_plot", "sliding_surface_plot", "slow_torque_plot",
           "fast_torque_plot", "composite_torque_plot", "rig_plot", "sensor_plot",
           "estimate_plot"]


def _signal(response, name):
    return np.asarray(response.outputs[name])


def _axes(n, title, ax=None, figsize=(10, 3.6)):
    rows = 1 if n <= 2 else 2
    cols = n if n <= 2 else (n + 1) // 2
    fig, grid = axes_grid(ax, (rows, cols), (figsize[0], figsize[1] * rows))
    fig.suptitle(title)
    return fig, grid


def _finish(fig, grid, used=None, xlabel="time (s)"):
    """Label, grid and legend the axes in use (the first `used`), hide the rest, and
    return the ControlPlot."""
    flat = grid.ravel()
    used = flat.size if used is None else used
    for a in flat[:used]:
        a.set_xlabel(xlabel)
        a.grid(True, alpha=0.3)
        if a.get_legend_handles_labels()[0]:
            a.legend(fontsize=8)
    for a in flat[used:]:
        a.set_visible(False)
    fig.tight_layout()
    return control_plot(grid, fig)


def _series(axes, runs, names, scale=1.0):
    for (label, run), style in zip(runs, ("-", "--", ":", "-.")):
        for ax, name in zip(axes, names):
            ax.plot(run.time, scale * _signal(run, name), style, lw=1.2, label=label)


def _clip_spike(ax, runs, names, scale=1.0, after=0.02, floor=0.0):
    """Zoom the y-axis past the initial torque spike and say how big the spike was."""
    late = [np.abs(scale * _signal(r, n)[r.time >= after]).max() for _, r in runs for n in names]
    peak = [np.abs(scale * _signal(r, n)).max() for _, r in runs for n in names]
    top = max(1.3 * max(late), 1.1 * floor)
    if max(peak) > 2 * top:
        ax.set_ylim(-top, top)
        ax.text(0.98, 0.04, f"initial spike to {max(peak):.3g} N m clipped",
                transform=ax.transAxes, ha="right", fontsize=8, color="0.3")


def _named(response, other, label):
    """[(label, run)] for the run and the comparison. `other` is a response or a
    (label, response) pair."""
    runs = [(label or getattr(response, "sysname", None) or "run", response)]
    if other is not None:
        if isinstance(other, tuple):
            runs.append(other)
        else:
            runs.append((getattr(other, "sysname", None) or "comparison", other))
    return runs


_COMMON = """
    response : control.TimeResponseData
        A run of `tlfmctl.simulate`.
    other : TimeResponseData or (str, TimeResponseData), optional
        A comparison run, drawn dashed.
    label : str, optional
        Legend entry of `response`; default its ``sysname``.
    ax : array of matplotlib.axes.Axes, optional
        Axes to draw into."""


def joint_tracking_plot(response, other=None, *, label=None, ax=None):
    """Figure 2: joint angles against the reference of eqs. (42)-(43).

    Parameters
    ----------{common}

    Returns
    -------
    control.ControlPlot

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> from tlfmctl import simulate
    >>> cplt = joint_tracking_plot(simulate(T=0.05))
    >>> bool(cplt.figure.get_suptitle().startswith("Fig."))
    True
    """
    fig, grid = _axes(2, "Fig. 2 - joint trajectory tracking", ax)
    axes = grid.ravel()
    runs = _named(response, other, label)
    for i, ax in enumerate(axes):
        ax.plot(response.time, _signal(response, f"theta_d[{i}]"), "k:", lw=1.5,
                label="reference theta_d")
        ax.set_title(f"link {i + 1}")
        ax.set_ylabel(f"theta_{i + 1} (rad)")
    _series(axes, runs, [f"theta[{i}]" for i in range(2)])
    return _finish(fig, grid)


def modes_plot(response, other=None, *, n_modes=None, label=None, ax=None):
    """Figure 3: the modal coordinates eta_ij (m) of each link.

    Parameters
    ----------{common}
    n_modes : tuple of int, optional
        Modes of (link 1, link 2) behind ``eta[j]``; default the response's ``n_modes``
        (set by `tlfmctl.simulate`), else an even split.

    Returns
    -------
    control.ControlPlot

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> from tlfmctl import simulate
    >>> cplt = modes_plot(simulate(T=0.05, n_modes=(2, 1)))
    >>> [a.get_title() for a in cplt.axes.ravel()[:3]]
    ['mode 1 of link 1', 'mode 2 of link 1', 'mode 1 of link 2']
    """
    m = sum(1 for name in response.output_labels if name.startswith("eta["))
    n_modes = getattr(response, "n_modes", None) if n_modes is None else n_modes
    if n_modes is None:
        if m % 2:
            raise ValueError(f"the response has {m} modal coordinates: pass n_modes=(n1, n2)")
        n_modes = (m // 2, m // 2)
    n_modes = tuple(int(n) for n in np.broadcast_to(n_modes, (2,)))
    if sum(n_modes) != m:
        raise ValueError(f"n_modes={n_modes} does not add up to the response's {m} modal "
                         "coordinates")
    n1 = n_modes[0]
    fig, grid = _axes(m, "Fig. 3 - modal coordinates", ax, figsize=(10, 3.2))
    axes = grid.ravel()
    runs = _named(response, other, label)
    _series(axes, runs, [f"eta[{j}]" for j in range(m)], scale=1e3)
    for j, ax in enumerate(axes[:m]):
        link, mode = (1, j + 1) if j < n1 else (2, j - n1 + 1)
        ax.set_title(f"mode {mode} of link {link}")
        ax.set_ylabel(f"eta_{link}{mode} (mm)")
    return _finish(fig, grid, used=m)


def tip_deflection_plot(response, other=None, claims=(0.05e-3, 0.005e-3), *, label=None,
                        ax=None):
    """Figure 4: elastic tip deflection of each link (mm), and its magnitude on a log
    scale against the paper's claimed bounds after 2 s.

    Parameters
    ----------{common}
    claims : (float, float)
        The bounds drawn (m), default the paper's 0.05 and 0.005 mm.

    Returns
    -------
    control.ControlPlot

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> from tlfmctl import simulate
    >>> cplt = tip_deflection_plot(simulate(T=0.05))
    >>> cplt.axes.shape
    (2, 2)
    """
    fig, axes = axes_grid(ax, (2, 2), (10, 6.4))
    fig.suptitle("Fig. 4 - tip deflection of the links")
    runs = _named(response, other, label)
    _series(axes[0], runs, ["tip[0]", "tip[1]"], scale=1e3)
    for (label, run), style in zip(runs, ("-", "--")):
        for i, ax in enumerate(axes[1]):
            ax.semilogy(run.time, 1e3 * np.abs(_signal(run, f"tip[{i}]")) + 1e-9, style,
                        lw=1.0, label=label)
    for i in range(2):
        axes[0, i].set_title(f"link {i + 1}")
        axes[0, i].set_ylabel(f"u_{i + 1}(l_{i + 1}) (mm)")
        axes[1, i].axhline(claims[i] * 1e3, color="C2", lw=1.2,
                           label=f"paper's claim after 2 s: {claims[i] * 1e3:g} mm")
        axes[1, i].axvline(2.0, color="0.5", lw=0.8, ls=":")
        axes[1, i].set_ylim(1e-6, None)
        axes[1, i].set_ylabel(f"|u_{i + 1}(l_{i + 1})| (mm, log)")
    cplt = _finish(fig, axes)
    for a in axes[0]:
        a.set_xlabel("")
    fig.tight_layout()
    return cplt


def sliding_surface_plot(response, other=None, *, label=None, ax=None):
    """Figure 5: the sliding variables s_i = e_i' + lambda e_i (eq. 24).

    Parameters
    ----------{common}

    Returns
    -------
    control.ControlPlot

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> from tlfmctl import simulate
    >>> cplt = sliding_surface_plot(simulate(T=0.05))
    >>> bool(cplt.figure.get_suptitle().startswith("Fig."))
    True
    """
    fig, grid = _axes(2, "Fig. 5 - sliding surfaces of the slow subsystem", ax)
    axes = grid.ravel()
    _series(axes, _named(response, other, label), ["s[0]", "s[1]"])
    for i, ax in enumerate(axes):
        ax.set_title(f"link {i + 1}")
        ax.set_ylabel(f"s_{i + 1} (rad/s)")
    return _finish(fig, grid)


def _torque_figure(response, other, base, title, limits, label, ax):
    fig, grid = _axes(2, title, ax)
    axes = grid.ravel()
    runs = _named(response, other, label)
    names = [f"{base}[{i}]" for i in range(2)]
    _series(axes, runs, names)
    for i, ax in enumerate(axes):
        ax.set_title(f"link {i + 1}")
        ax.set_ylabel(f"{base}_{i + 1} (N m)")
        if limits is not None:
            for sign in (1, -1):
                ax.axhline(sign * limits[i], color="C3", lw=0.8, ls="--",
                           label="rig's continuous torque" if sign == 1 else None)
        _clip_spike(ax, runs, [names[i]], floor=0.0 if limits is None else limits[i])
    return _finish(fig, grid)


def slow_torque_plot(response, other=None, *, label=None, ax=None):
    """Figure 6: the slow (SMC) torque tau_s of eq. (34).

    Parameters
    ----------{common}

    Returns
    -------
    control.ControlPlot

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> from tlfmctl import simulate
    >>> cplt = slow_torque_plot(simulate(T=0.05))
    >>> bool(cplt.figure.get_suptitle().startswith("Fig."))
    True
    """
    return _torque_figure(response, other, "tau_s", "Fig. 6 - torque of the slow subsystem",
                          None, label, ax)


def fast_torque_plot(response, other=None, *, label=None, ax=None):
    """Figure 7: the fast (state-feedback) torque tau_f of eq. (37).

    Parameters
    ----------{common}

    Returns
    -------
    control.ControlPlot

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> from tlfmctl import simulate
    >>> cplt = fast_torque_plot(simulate(T=0.05))
    >>> bool(cplt.figure.get_suptitle().startswith("Fig."))
    True
    """
    return _torque_figure(response, other, "tau_f", "Fig. 7 - torque of the fast subsystem",
                          None, label, ax)


def composite_torque_plot(response, other=None, limits=None, *, label=None, ax=None):
    """Figure 8: the composite torque tau = tau_s + tau_f (eq. 11), with the rig's limits.

    Parameters
    ----------{common}
    limits : (float, float), optional
        Torque limits drawn (N m); default `TLFMParams().torque_limit`.

    Returns
    -------
    control.ControlPlot

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> from tlfmctl import simulate
    >>> cplt = composite_torque_plot(simulate(T=0.05))
    >>> bool(cplt.figure.get_suptitle().startswith("Fig."))
    True
    """
    limits = TLFMParams().torque_limit if limits is None else limits
    return _torque_figure(response, other, "tau", "Fig. 8 - composite control torque",
                          limits, label, ax)


def sampled_pole_plot(loops, *, ax=None):
    """Poles of sampled loops in the z-plane, with the unit circle: a pole outside it is
    an unstable loop.

    Parameters
    ----------
    loops : dict of str to control.StateSpace
        Discrete-time loops (e.g. `tlfmctl.closedloop.linearize_sampled_loop`), by label.
    ax : array of two matplotlib.axes.Axes, optional
        The whole plane and a zoom on z = 1.

    Returns
    -------
    control.ControlPlot
        ``axes`` has shape (1, 2).

    Examples
    --------
    >>> import control as ct, matplotlib; matplotlib.use("Agg")
    >>> loop = ct.ss([[0.5]], [[1.0]], [[1.0]], [[0.0]], dt=0.01)
    >>> sampled_pole_plot({"a": loop}).axes.shape
    (1, 2)
    """
    if not isinstance(loops, dict) or not loops:
        raise ValueError(f"loops must be a non-empty dict of label to StateSpace, got {loops!r}")
    fig, grid = _axes(2, "Poles of the sampled loops (z-plane)", ax=ax, figsize=(11, 4.6))
    circle = np.exp(1j * np.linspace(0, 2 * np.pi, 400))
    markers = "xo+s^v"
    for a, zoom in zip(grid[0], (False, True)):
        a.plot(circle.real, circle.imag, "k-", lw=0.8)
        for (label, loop), marker in zip(loops.items(), markers):
            z = np.asarray(loop.poles())
            radius = np.abs(z).max()
            a.plot(z.real, z.imag, marker, ms=6, mfc="none",
                   label=f"{label} (largest |z| {radius:.4g})")
        if not zoom:
            a.set_aspect("equal", adjustable="datalim")
        a.set_xlabel("Re z")
        a.set_ylabel("Im z")
        a.grid(True, alpha=0.3)
        if zoom:
            a.set_xlim(0.9, 1.02)
            a.set_ylim(-0.06, 0.06)
            a.set_title("near z = 1 (slow poles)", fontsize=9)
        else:
            a.set_title("whole plane", fontsize=9)
    grid[0, 0].legend(fontsize=7, loc="lower left")
    fig.tight_layout()
    return control_plot(grid, fig)


FIGURES = {
    "fig2_joint_tracking": joint_tracking_plot,
    "fig3_modes": modes_plot,
    "fig4_tip_deflection": tip_deflection_plot,
    "fig5_sliding_surfaces": sliding_surface_plot,
    "fig6_slow_torque": slow_torque_plot,
    "fig7_fast_torque": fast_torque_plot,
    "fig8_composite_torque": composite_torque_plot,
}
"""The paper's Figures 2-8 by file stem."""


for _draw in FIGURES.values():
    _draw.__doc__ = _draw.__doc__.replace("{common}", _COMMON)


def rig_plot(measured, simulated, *, ax=None):
    """A measured rig run against simulated ones, every column: joint angles with their
    references, deflection angles (as the controller saw them) and current commands, per
    stage, each panel titled with the simulated runs' NRMSE fits.

    Parameters
    ----------
    measured : tlfmctl.rig.RigRun
    simulated : dict of str to tlfmctl.rig.RigRun
        Label -> a run on the same time points (e.g. `tlfmctl.rig.replay`).
    ax : array of matplotlib.axes.Axes, shape (3, 2), optional

    Returns
    -------
    control.ControlPlot
        ``axes`` has shape (3, 2): rows joint, deflection, current; columns the stages.

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> from tlfmctl.rig import load_run
    >>> run = load_run("quanser_2dsfl_fsf").window(0.0, 1.0)
    >>> rig_plot(run, {"itself": run}).axes.shape
    (3, 2)
    """
    if not isinstance(simulated, dict):
        raise ValueError(f"simulated must be a dict of label to RigRun, got "
                         f"{type(simulated).__name__}")
    fig, grid = axes_grid(ax, (3, 2), (12, 9))
    fig.suptitle(f"{measured.name}: measured (black) and simulated")
    rows = (("theta{}_deg", "joint angle (deg)"), ("defl{}_deg", "deflection angle (deg)"),
            ("current{}_cmd_A", "current command (A)"))
    for r, (column, unit) in enumerate(rows):
        for i in (1, 2):
            a = grid[r, i - 1]
            name = column.format(i)
            if r == 0:
                a.plot(measured.t, measured[f"theta{i}_ref_deg"], color="0.6", lw=0.8,
                       ls="--", label="reference")
            a.plot(measured.t, measured[name], "k-", lw=1.0, label="measured")
            fits = []
            for (label, sim), color in zip(simulated.items(), ("C0", "C3", "C2", "C1")):
                fit = sim.nrmse(measured, [name])[name]
                a.plot(sim.t, sim[name], color=color, lw=0.9, alpha=0.85,
                       label=f"{label} (fit {fit:.1f} %)")
                fits.append(f"{label} {fit:.1f} %")
            a.set_title(f"stage {i}: {name}  -  fit " + ", ".join(fits), fontsize=8)
            a.set_ylabel(unit)
    return _finish(fig, grid)


def sensor_plot(responses, *, ax=None):
    """Closed-loop runs side by side: joint angles with the reference (deg), tip
    deflections (mm) and the torques the joints got (N m), per joint.

    Parameters
    ----------
    responses : dict of str to control.TimeResponseData
        Label -> a run of `tlfmctl.closedloop.simulate` (sampled, with or without
        sensors).
    ax : array of matplotlib.axes.Axes, shape (3, 2), optional

    Returns
    -------
    control.ControlPlot
        ``axes`` has shape (3, 2): rows joint, tip, torque; columns the joints.

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> from tlfmctl import simulate
    >>> r = simulate("rigid_only", T=0.02, sample_time=0.002)
    >>> sensor_plot({"rigid_only": r}).axes.shape
    (3, 2)
    """
    if not isinstance(responses, dict) or not responses:
        raise ValueError(f"responses must be a non-empty dict of label to response, got "
                         f"{type(responses).__name__}")
    fig, grid = axes_grid(ax, (3, 2), (12, 8.5))
    first = next(iter(responses.values()))
    for i in range(2):
        grid[0, i].plot(first.time, np.degrees(_signal(first, f"theta_d[{i}]")), color="0.6",
                        ls="--", lw=0.8, label="reference")
    for (label, r), color in zip(responses.items(), ("k", "C0", "C3", "C2", "C1")):
        for i in range(2):
            grid[0, i].plot(r.time, np.degrees(_signal(r, f"theta[{i}]")), color=color,
                            lw=0.9, label=label)
            grid[1, i].plot(r.time, 1e3 * _signal(r, f"tip[{i}]"), color=color, lw=0.8,
                            label=label)
            grid[2, i].plot(r.time, _signal(r, f"tau[{i}]"), color=color, lw=0.7, label=label)
    for i in range(2):
        grid[0, i].set_ylabel(f"theta{i + 1} (deg)")
        grid[1, i].set_ylabel(f"tip {i + 1} (mm)")
        grid[2, i].set_ylabel(f"torque {i + 1} (N m)")
    return _finish(fig, grid)


def estimate_plot(response, *, ax=None):
    """An output-feedback run's estimates against the truth: each link's first modal
    coordinate and each joint rate, true and estimated (``eta_hat``, ``dtheta_hat``).

    Parameters
    ----------
    response : control.TimeResponseData
        From `tlfmctl.closedloop.simulate` with ``sensors=``.
    ax : array of matplotlib.axes.Axes, shape (2, 2), optional

    Returns
    -------
    control.ControlPlot

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> from tlfmctl import simulate
    >>> from tlfmctl.sensors import Sensors
    >>> r = simulate("rigid_only", T=0.02, sample_time=0.002, sensors=Sensors())
    >>> estimate_plot(r).axes.shape
    (2, 2)
    """
    labels = list(response.output_labels)
    if "eta_hat[0]" not in labels:
        raise ValueError("response has no estimates (eta_hat[j]): run simulate with sensors=")
    m = sum(1 for s in labels if s.startswith("eta_hat["))
    first = (0, (getattr(response, "design_modes", None) or (m // 2, m // 2))[0])
    fig, grid = axes_grid(ax, (2, 2), (12, 6.4))
    for i, j in enumerate(first):
        a = grid[0, i]
        a.plot(response.time, 1e3 * _signal(response, f"eta[{j}]"), "k-", lw=0.9,
               label="true")
        a.plot(response.time, 1e3 * _signal(response, f"eta_hat[{j}]"), "C0-", lw=0.8,
               alpha=0.8, label="estimate")
        a.set_ylabel(f"eta[{j}], link {i + 1} (mm)")
        b = grid[1, i]
        b.plot(response.time, _signal(response, f"dtheta[{i}]"), "k-", lw=0.9, label="true")
        b.plot(response.time, _signal(response, f"dtheta_hat[{i}]"), "C0-", lw=0.8,
               alpha=0.8, label="estimate")
        b.set_ylabel(f"theta{i + 1}' (rad/s)")
    return _finish(fig, grid)
