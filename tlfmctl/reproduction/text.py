"""Numbers as the reports write them: pairs of values and table cells."""

from __future__ import annotations


def pair_text(values, scale=1.0, fmt="{:.3g}"):
    """Values times `scale`, each as `fmt` writes it, joined by commas.

    >>> pair_text([0.000512, 0.00558], 1e3)
    '0.512, 5.58'
    """
    return ", ".join(fmt.format(v * scale) for v in values)


def cell_text(metrics, name, scale=1.0):
    """A run's pair of one metric for a table cell, or "diverged"."""
    return pair_text(metrics[name], scale) if metrics else "diverged"
