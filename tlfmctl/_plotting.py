"""Plot plumbing shared by the plotting functions (as python-control's ctrlplot.py serves
its plot modules): the axes a plot draws on, new or the user's ``ax=``, and the
`control.ControlPlot` it returns."""

import control as ct
import numpy as np


def axes_grid(ax, shape, figsize):
    """A figure and an axes array of `shape`: new, or the user's `ax` reshaped."""
    import matplotlib.pyplot as plt

    if ax is None:
        fig, axes = plt.subplots(*shape, figsize=figsize, squeeze=False)
        return fig, axes
    axes = np.asarray(ax, dtype=object)
    if axes.size != shape[0] * shape[1]:
        raise ValueError(f"ax must hold {shape[0] * shape[1]} axes (shape {shape}), got "
                         f"{axes.size}")
    axes = axes.reshape(shape)
    return axes.flat[0].figure, axes


def control_plot(axes, fig):
    """A `control.ControlPlot` of every line on `axes`, as python-control returns."""
    lines = np.empty(axes.shape, dtype=object)
    for index, a in np.ndenumerate(axes):
        lines[index] = list(a.get_lines())
    return ct.ControlPlot(lines, axes, fig)
