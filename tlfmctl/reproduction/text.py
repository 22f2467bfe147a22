"""Numbers as the reports write them: pairs of values, table cells and delay margins."""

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


def delay_text(seconds, samples, dt, max_samples):
    """A delay margin as the reports give it: ms with the whole samples in brackets,
    "unstable", or at least the scan's end (`max_samples` of `dt`); a result made before
    margins had parts of a sample (``seconds`` None) in whole samples; "-" without one.

    >>> delay_text(0.00159, 0, 0.002, 10), delay_text(float("inf"), 10, 0.002, 10)
    ('1.59 (0)', 'at least 20')
    """
    if samples is None:
        return "-"
    if samples < 0:
        return "unstable"
    if seconds is None:
        return f"{samples} samples" if samples < max_samples else f"at least {samples} samples"
    if seconds == float("inf"):
        return f"at least {1e3 * max_samples * dt:.3g}"
    return f"{1e3 * seconds:.3g} ({samples})"
