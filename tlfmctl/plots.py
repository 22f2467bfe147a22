"""Figures of closed-loop runs: the paper's Figures 2-8, each readable on its own.

Every function takes `control.TimeResponseData` from `tlfmctl.simulate` (the composite
run, and optionally a comparison run drawn dashed), draws, and returns the figure and
axes. Nothing here computes a result; the linear-analysis plots live with their results
in `tlfmctl.analysis`.
"""

from __future__ import annotations

import numpy as np

from .params import TLFMParams

__all__ = ["FIGURES", "joint_tracking_plot", "modes_plot", "tip_deflection_plot",
           "sliding_surface_plot", "slow_torque_plot", "fast_torque_plot",
           "composite_torque_plot"]


def _signal(response, name):
    return np.asarray(response.outputs[list(response.output_labels).index(name)])


def _axes(n, title, figsize=(10, 3.6)):
    import matplotlib.pyplot as plt

    rows = 1 if n <= 2 else 2
    cols = n if n <= 2 else (n + 1) // 2
    fig, axes = plt.subplots(rows, cols, figsize=(figsize[0], figsize[1] * rows),
                             squeeze=False)
    fig.suptitle(title)
    return fig, axes.ravel()


def _finish(fig, axes, xlabel="time (s)"):
    for ax in axes:
        ax.set_xlabel(xlabel)
        ax.grid(True, alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=8)
    fig.tight_layout()
    return fig, axes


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


def _named(response, other):
    runs = [("composite" if other is not None else "run", response)]
    if other is not None:
        runs.append(other)
    return runs


def joint_tracking_plot(response, other=None):
    """Figure 2: joint angles against the reference of eqs. (42)-(43).

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> from tlfmctl import simulate
    >>> fig, axes = joint_tracking_plot(simulate(T=0.05))
    >>> bool(fig.get_suptitle().startswith("Fig."))
    True
    """
    fig, axes = _axes(2, "Fig. 2 - joint trajectory tracking")
    runs = _named(response, other)
    for i, ax in enumerate(axes):
        ax.plot(response.time, _signal(response, f"theta_d[{i}]"), "k:", lw=1.5,
                label="reference theta_d")
        ax.set_title(f"link {i + 1}")
        ax.set_ylabel(f"theta_{i + 1} (rad)")
    _series(axes, runs, [f"theta[{i}]" for i in range(2)])
    return _finish(fig, axes)


def modes_plot(response, other=None):
    """Figure 3: the modal coordinates eta_ij (m) of each link.

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> from tlfmctl import simulate
    >>> fig, axes = modes_plot(simulate(T=0.05))
    >>> bool(fig.get_suptitle().startswith("Fig."))
    True
    """
    m = sum(1 for label in response.output_labels if label.startswith("eta["))
    n1 = m // 2
    fig, axes = _axes(m, "Fig. 3 - modal coordinates", figsize=(10, 3.2))
    runs = _named(response, other)
    _series(axes, runs, [f"eta[{j}]" for j in range(m)], scale=1e3)
    for j, ax in enumerate(axes[:m]):
        link, mode = (1, j + 1) if j < n1 else (2, j - n1 + 1)
        ax.set_title(f"mode {mode} of link {link}")
        ax.set_ylabel(f"eta_{link}{mode} (mm)")
    return _finish(fig, axes[:m])


def tip_deflection_plot(response, other=None, claims=(0.05e-3, 0.005e-3)):
    """Figure 4: elastic tip deflection of each link (mm), and its magnitude on a log
    scale against the paper's claimed bounds after 2 s.

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> from tlfmctl import simulate
    >>> fig, axes = tip_deflection_plot(simulate(T=0.05))
    >>> bool(fig.get_suptitle().startswith("Fig."))
    True
    """
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(10, 6.4), sharex=True)
    fig.suptitle("Fig. 4 - tip deflection of the links")
    runs = _named(response, other)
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
    _finish(fig, axes.ravel())
    for ax in axes[0]:
        ax.set_xlabel("")
    fig.tight_layout()
    return fig, axes


def sliding_surface_plot(response, other=None):
    """Figure 5: the sliding variables s_i = e_i' + lambda e_i (eq. 24).

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> from tlfmctl import simulate
    >>> fig, axes = sliding_surface_plot(simulate(T=0.05))
    >>> bool(fig.get_suptitle().startswith("Fig."))
    True
    """
    fig, axes = _axes(2, "Fig. 5 - sliding surfaces of the slow subsystem")
    _series(axes, _named(response, other), ["s[0]", "s[1]"])
    for i, ax in enumerate(axes):
        ax.set_title(f"link {i + 1}")
        ax.set_ylabel(f"s_{i + 1} (rad/s)")
    return _finish(fig, axes)


def _torque_figure(response, other, base, title, limits=None):
    fig, axes = _axes(2, title)
    runs = _named(response, other)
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
    return _finish(fig, axes)


def slow_torque_plot(response, other=None):
    """Figure 6: the slow (SMC) torque tau_s of eq. (34).

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> from tlfmctl import simulate
    >>> fig, axes = slow_torque_plot(simulate(T=0.05))
    >>> bool(fig.get_suptitle().startswith("Fig."))
    True
    """
    return _torque_figure(response, other, "tau_s", "Fig. 6 - torque of the slow subsystem")


def fast_torque_plot(response, other=None):
    """Figure 7: the fast (state-feedback) torque tau_f of eq. (37).

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> from tlfmctl import simulate
    >>> fig, axes = fast_torque_plot(simulate(T=0.05))
    >>> bool(fig.get_suptitle().startswith("Fig."))
    True
    """
    return _torque_figure(response, other, "tau_f", "Fig. 7 - torque of the fast subsystem")


def composite_torque_plot(response, other=None, limits=None):
    """Figure 8: the composite torque tau = tau_s + tau_f (eq. 11), with the rig's limits
    (default `TLFMParams().torque_limit`).

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> from tlfmctl import simulate
    >>> fig, axes = composite_torque_plot(simulate(T=0.05))
    >>> bool(fig.get_suptitle().startswith("Fig."))
    True
    """
    limits = TLFMParams().torque_limit if limits is None else limits
    return _torque_figure(response, other, "tau", "Fig. 8 - composite control torque",
                          limits=limits)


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
