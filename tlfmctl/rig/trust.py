"""How far a fit can be trusted: `fit` from several seeded starts (`fit_multistart`), and
scored on data it was not fitted on (`cross_validation`)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ..params import TLFMParams, check_count, check_real
from .identify import (DEFAULT_FIT, FIT_PARAMETERS, check_parameters, check_runs, default_start,
                       fit, run_feedbacks)
from .replays import replay
from .runs import FIT_COLUMNS


NEAR_BEST = 0.05
"""How close (relative) to the best cost a start's optimum must end to count as one the
data cannot tell from the best (`MultiStartFit.spread`, the rig report's refit table)."""


START_FACTOR = 2.0
"""`fit_multistart` draws each further start's parameters log-uniformly within this factor
of the default start (`identify.default_start`), inside `FIT_PARAMETERS`' bounds."""


@dataclasses.dataclass
class MultiStartFit:
    """What `fit_multistart` found: one `FitResult` per start, the default start first.

    Attributes
    ----------
    fits : list of FitResult
    seed : int
    """

    fits: list
    seed: int

    @property
    def best(self):
        """The fit of the least cost."""
        return min(self.fits, key=lambda f: f.cost)

    def spread(self, within=NEAR_BEST):
        """Per parameter: (least, largest, relative range) of the optima whose cost is
        within `within` (relative) of the best's, the range over the best's value: how
        far apart the ends the data cannot tell from the best lie.

        Returns
        -------
        dict of str to (float, float, float)
        """
        within = check_real("within", within)
        if within < 0:
            raise ValueError(f"within must be non-negative, got {within!r}")
        best = self.best
        near = [f for f in self.fits if f.cost <= best.cost * (1 + within)]
        out = {}
        for name, value in best.values.items():
            ends = [f.values[name] for f in near]
            out[name] = (min(ends), max(ends), (max(ends) - min(ends)) / abs(value)
                         if value else math.inf)
        return out

    def rows(self):
        """One row per start: (start index, cost, evaluations, {parameter: value}, mean
        NRMSE fit (%) over the runs and columns after the fit)."""
        return [(i, f.cost, f.nfev, f.values, float(np.mean(
            [v for run in f.fit_after for v in run.values()])))
                for i, f in enumerate(self.fits)]


def fit_multistart(runs, params=None, *, starts=4, seed=0, parameters=DEFAULT_FIT,
                   **options):
    """`fit` from `starts` starts: the default one (`identify.default_start`, with
    `options`' ``start`` over it), then seeded draws, each parameter log-uniform within
    `START_FACTOR` of it (a value of 0 drawn uniform in its lower fifth of the bounds),
    clipped to the bounds.

    A single start ends in the local minimum its path finds: on the shipped run two
    refits of the same code and data end up to 26 % apart in a parameter with costs
    0.120 and 0.130 (issue 23). The spread of the optima near the best
    (`MultiStartFit.spread`) says which parameters the run determines.

    Parameters
    ----------
    runs : RigRun or list of RigRun
    params : TLFMParams, optional
    starts : int
    seed : int
    parameters : sequence of str
    **options
        Of `fit` (``n_modes``, ``feedback``, ``columns``, ``max_nfev``, ``jobs``,
        ``diff_step``, ``start``).

    Returns
    -------
    MultiStartFit
    """
    runs = check_runs(runs)
    starts = check_count("starts", starts)
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise ValueError(f"seed must be a whole number, got {seed!r}")
    base = TLFMParams() if params is None else params
    names = check_parameters(parameters)
    given = dict(options.pop("start", None) or {})
    first = {**default_start(names, base), **given}
    rng = np.random.default_rng(int(seed))
    points = [given or None]
    for _ in range(starts - 1):
        point = {}
        for n in names:
            low, high = FIT_PARAMETERS[n][3]
            value = first[n]
            drawn = (value * START_FACTOR ** rng.uniform(-1.0, 1.0) if value > 0
                     else low + (high - low) * rng.uniform(0.0, 0.2))
            point[n] = float(np.clip(drawn, low, high))
        points.append(point)
    fits = [fit(runs, base, parameters=names, start=point, **options) for point in points]
    return MultiStartFit(fits=fits, seed=int(seed))


@dataclasses.dataclass
class CrossValidation:
    """What `cross_validation` found: per fold, the arm fitted on the training data and
    its NRMSE fit (%) on the data it did not see, beside the same for a reference arm.

    Attributes
    ----------
    folds : list of dict
        ``trained_on`` and ``scored_on`` (descriptions), ``fit`` (the `FitResult`),
        ``train`` and ``held_out`` ({column: NRMSE %} of the fitted arm), and
        ``reference_held_out`` (the reference arm's on the held-out data).
    columns : list of str
    """

    folds: list
    columns: list

    def rows(self):
        """(trained on, scored on, column, fit on the training data, score on the held-out
        data, the reference arm's score there) for every fold and column."""
        return [(f["trained_on"], f["scored_on"], c, f["train"][c], f["held_out"][c],
                 f["reference_held_out"][c]) for f in self.folds for c in self.columns]


def _held_out_score(run, arm, start, feedback, options):
    """NRMSE (%) of `arm`'s replay of the whole `run` (under its loop, `feedback`) from
    rest, on its samples from `start` (s) on: the part a fit on the samples before it
    did not see."""
    sim = replay(run, arm, n_modes=options.get("n_modes", 2), feedback=feedback)
    return sim.window(start).nrmse(run.window(start), options.get("columns", FIT_COLUMNS))


def cross_validation(runs, params=None, *, split=0.5, reference=None, **options):
    """Fit on some data and score on data the fit did not see.

    With several runs, each run in turn is held out and the arm fitted on the others
    (leave one run out). With one run, the fit is made on its first `split` of the time
    and scored on the rest of the run replayed from rest (the replay starts where the
    run started, so the held-out samples are predicted, not fitted: forward validation).

    Parameters
    ----------
    runs : RigRun or list of RigRun
    params : TLFMParams, optional
        The base the fit's parameters apply to.
    split : float
        With one run: the fraction of its duration fitted on, in (0, 1).
    reference : TLFMParams, optional
        An arm scored on the same held-out data beside each fold's (default
        `tlfmctl.rig.identified_params()`: fitted on the whole shipped run, so on that
        run its "held-out" score is not out of sample; it is the ceiling).
    **options
        Of `fit`.

    Returns
    -------
    CrossValidation
    """
    from .identify import identified_params

    runs = check_runs(runs)
    split = check_real("split", split)
    if not 0 < split < 1:
        raise ValueError(f"split must be in (0, 1), got {split!r}")
    reference = identified_params() if reference is None else reference
    columns = list(options.get("columns", FIT_COLUMNS))
    feedbacks = run_feedbacks(runs, options.pop("feedback", "full"))
    folds = []
    if len(runs) == 1:
        run, loop = runs[0], feedbacks[0]
        cut = run.t[0] + split * (run.t[-1] - run.t[0])
        cut = float(run.t[np.searchsorted(run.t, cut)])
        train = run.window(run.t[0], cut)
        fitted = fit(train, params, feedback=loop, **options)
        folds.append(dict(trained_on=f"{run.name} t < {cut:g} s",
                          scored_on=f"{run.name} t >= {cut:g} s", fit=fitted,
                          train=fitted.fit_after[0],
                          held_out=_held_out_score(run, fitted.params, cut, loop, options),
                          reference_held_out=_held_out_score(run, reference, cut, loop,
                                                             options)))
    else:
        for i, (held, loop) in enumerate(zip(runs, feedbacks)):
            others = runs[:i] + runs[i + 1:]
            fitted = fit(others, params, feedback=feedbacks[:i] + feedbacks[i + 1:],
                         **options)
            folds.append(dict(
                trained_on=", ".join(r.name for r in others), scored_on=held.name,
                fit=fitted, train={c: float(np.mean([f[c] for f in fitted.fit_after]))
                                   for c in columns},
                held_out=_held_out_score(held, fitted.params, held.t[0], loop, options),
                reference_held_out=_held_out_score(held, reference, held.t[0], loop,
                                                   options)))
    return CrossValidation(folds=folds, columns=columns)


__all__ = ["NEAR_BEST", "START_FACTOR", "MultiStartFit", "fit_multistart", "CrossValidation",
           "cross_validation"]
