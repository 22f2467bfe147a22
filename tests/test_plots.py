"""Figures of runs: ControlPlot returns, axes from the caller, labels that say what ran."""

import control as ct
import matplotlib
import matplotlib.pyplot as plt
import numpy as np
import pytest

from tlfmctl import simulate
from tlfmctl.plots import FIGURES, joint_tracking_plot, modes_plot

matplotlib.use("Agg")


@pytest.fixture(scope="module")
def runs():
    return simulate("composite", T=0.05), simulate("rigid_only", T=0.05)


@pytest.mark.parametrize("stem", list(FIGURES))
def test_every_figure_returns_a_control_plot(stem, runs):
    cplt = FIGURES[stem](*runs)
    assert isinstance(cplt, ct.ControlPlot)
    assert cplt.figure.get_suptitle().startswith("Fig.")
    assert any(len(lines) for lines in cplt.lines.ravel())
    plt.close(cplt.figure)


def test_runs_are_labelled_by_what_they_are(runs):
    """0.1 called the first run 'composite' whatever it was."""
    rigid, composite = runs[1], runs[0]
    cplt = joint_tracking_plot(rigid, composite)
    labels = [line.get_label() for line in cplt.axes[0, 0].get_lines()]
    assert labels[1:] == ["rigid_only", "composite"]
    cplt = joint_tracking_plot(rigid, ("baseline", composite), label="mine")
    assert [line.get_label() for line in cplt.axes[0, 0].get_lines()][1:] == ["mine",
                                                                               "baseline"]
    plt.close("all")


def test_modes_are_titled_by_link_for_unequal_mode_counts():
    """n_modes=(3, 1): 0.1 titled link 1's third mode as link 2's first."""
    run = simulate("rigid_only", T=0.02, n_modes=(3, 1))
    titles = [a.get_title() for a in modes_plot(run).axes.ravel() if a.get_visible()]
    assert titles == ["mode 1 of link 1", "mode 2 of link 1", "mode 3 of link 1",
                      "mode 1 of link 2"]
    with pytest.raises(ValueError, match="does not add up"):
        modes_plot(run, n_modes=(2, 1))
    plt.close("all")


def test_figures_draw_into_given_axes(runs):
    fig, axes = plt.subplots(1, 2)
    cplt = joint_tracking_plot(runs[0], ax=axes)
    assert cplt.figure is fig and cplt.axes[0, 1] is axes[1]
    assert np.allclose(axes[0].get_lines()[1].get_ydata(), runs[0].outputs["theta[0]"])
    plt.close(fig)
