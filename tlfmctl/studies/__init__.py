"""Studies of a design: sweeps over the workspace and payloads, run metrics, Monte Carlo.

A study asks one question of many linearisations or runs: does one gain hold across the
workspace (`workspace_sweep`, on the fast subsystem; `closed_loop_sweep`, on the whole
linearised loop), how well does a run track and how much does it vibrate (`run_metrics`),
how robust is a design over random arms (`monte_carlo`). It composes `tlfmctl.analysis`
(the linear tools) and `tlfmctl.closedloop` (the loop and its simulation), and computes
nothing they do not. Every study takes any `concurrent.futures.Executor` and returns the
same numbers whichever runs it.

The rooms, each importing only those before it: `jobs` (a study's jobs on any executor,
with progress), `metrics` (of a run), `sweeps` (the workspace and payloads),
`robustness` (Monte Carlo), `tradeoff` (the fast design's), `unknown_plant` (spillover and model
mismatch) and `sampling` (the largest stable sample time). This face re-exports their
names, so every ``tlfmctl.studies.<name>`` of 0.2 keeps working.
"""

import numpy as np  # noqa: F401 (the examples of the names below run here)

from .._faces import own_public_classes
from ..model import TLFM  # noqa: F401 (as numpy, for the examples)
from .metrics import (METRIC_FIELDS, PAPER_TIP_CLAIMS, STEADY_WINDOW, metric_fields,
                      reference_moves, run_metrics, step_metrics, step_settling)
from .sweeps import (CONTROLLER_MODELS, SweepResult, closed_loop_sweep, sweep_plot,
                     workspace_sweep)
from .robustness import (MONTE_CARLO_RANGES, MonteCarloResult, monte_carlo, monte_carlo_plant,
                          monte_carlo_plot)
from .tradeoff import (TradeoffResult, fast_design_family, fast_design_tradeoff,
                       initial_fast_state, tradeoff_plot)
from .unknown_plant import (MISMATCH_CASES, MismatchResult, SPILLOVER_DEFAULT,
                            SPILLOVER_ROLL_OFF, SPILLOVER_SENSING, SpilloverResult,
                            mismatch_plot, model_mismatch, spillover_plot, spillover_study)
from .sampling import SampleTimeResult, digital_delay_margin, max_stable_sample_time

__all__ = ["SweepResult", "workspace_sweep", "CONTROLLER_MODELS", "closed_loop_sweep",
           "sweep_plot", "metric_fields", "METRIC_FIELDS", "run_metrics", "MONTE_CARLO_RANGES",
           "monte_carlo_plant", "MonteCarloResult", "monte_carlo", "monte_carlo_plot",
           "PAPER_TIP_CLAIMS", "initial_fast_state", "fast_design_family", "TradeoffResult",
           "fast_design_tradeoff", "tradeoff_plot", "SPILLOVER_SENSING", "SPILLOVER_ROLL_OFF",
           "SPILLOVER_DEFAULT",
           "SpilloverResult", "spillover_study", "spillover_plot", "MISMATCH_CASES",
           "MismatchResult", "model_mismatch", "mismatch_plot", "SampleTimeResult",
           "max_stable_sample_time", "digital_delay_margin", "step_settling",
           "reference_moves", "step_metrics", "STEADY_WINDOW"]

own_public_classes(globals())
