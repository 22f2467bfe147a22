"""The real rig: measured runs, Quanser's own loop, replay on the model, identification.

A `RigRun` is a measured (or replayed) run in the CSV format of the Quanser 2DSFL logs
(`COLUMNS`: degrees, amps, seconds). `load_run` reads one, checking what a hand-made file
gets wrong; the run shipped with the package (`SHIPPED_RUNS`, with its attribution notice in
``tlfmctl/data/NOTICE.md``) is found by name. `quanser_lqr` is Quanser's lab controller as a
discrete-time python-control system, exactly as it ran (docs/rig.md); `replay` runs it on
the arm model against a run's references with the rig's sensors and drives
(`tlfmctl.sensors`) and returns the simulated run in the same columns; `fit` identifies the
parameters the data determine by simulation-error least squares, and `identified_params`
is the set fitted to the shipped run. This module reads only its own package data.

The rooms, each importing only those before it: `runs` (measured runs and their files),
`quanser` (Quanser's lab controller), `replays` (a run replayed on the model), `identify`
(`fit` and the identified arm), `sensing` (the rig's sensors, and output feedback on
them against Quanser's LQR), `trust` (fits from several starts, and scored on data
they did not see) and `fronts` (the designs compared at equal tracking, the reference
shaped). This face re-exports their names, so every
``tlfmctl.rig.<name>`` of 0.2 keeps working.
"""

import numpy as np  # noqa: F401 (the examples of the names below run here)

from .._faces import own_public_classes
from ..model import TLFM  # noqa: F401 (as numpy, for the examples)
from .identify import (DEFAULT_FIT, FIT_PARAMETERS, FIT_STEP, FitResult, HAND_CALIBRATION,
                       SEPARABLE, apply_parameters, default_start, fit, fit_provenance,
                       identified_params, run_feedbacks, sensitivity)
from .quanser import (QUANSER_BIAS_WINDOW, QUANSER_GAINS, QUANSER_GAUGE_FILTER,
                      QUANSER_RATE_FILTER, QUANSER_SAMPLE_TIME, QuanserBatch, quanser_lqr)
from .replays import replay, replay_batch
from .runs import COLUMNS, FIT_COLUMNS, RigRun, SHIPPED_RUNS, UNITS, load_run
from .sensing import (ANCHOR_STEP, ANCHOR_STEP_MEASURED, LoggedReference, QUIET_AFTER,
                      SENSOR_SCENARIOS, SETTLE_BAND,
                           SETTLE_WITHIN, SensorStudy, design_params, gauge_noise_rms,
                           quanser_delay_margin, quanser_monte_carlo, raw_gauge,
                           sensor_run_metrics, sensor_study)
from .trust import (NEAR_BEST, START_FACTOR, CrossValidation, MultiStartFit,
                    cross_validation, fit_multistart)
from .fronts import FRONT_BANDWIDTHS, ShapedReference, TrackingFront, tracking_front

__all__ = ["COLUMNS", "UNITS", "SHIPPED_RUNS", "RigRun", "load_run", "QUANSER_GAINS",
           "QUANSER_RATE_FILTER", "QUANSER_GAUGE_FILTER", "QUANSER_BIAS_WINDOW",
           "QUANSER_SAMPLE_TIME", "QuanserBatch", "quanser_lqr", "replay", "replay_batch",
           "FIT_PARAMETERS",
           "FIT_COLUMNS", "FitResult", "fit", "fit_provenance", "apply_parameters",
           "identified_params", "DEFAULT_FIT", "HAND_CALIBRATION", "SEPARABLE", "sensitivity",
           "FIT_STEP", "raw_gauge", "gauge_noise_rms", "QUIET_AFTER", "LoggedReference",
           "design_params", "SENSOR_SCENARIOS", "SensorStudy", "sensor_study",
           "quanser_delay_margin", "quanser_monte_carlo",
           "sensor_run_metrics", "SETTLE_BAND", "SETTLE_WITHIN", "default_start",
           "NEAR_BEST", "START_FACTOR", "MultiStartFit", "fit_multistart", "CrossValidation",
           "cross_validation", "run_feedbacks", "ANCHOR_STEP", "ANCHOR_STEP_MEASURED",
           "FRONT_BANDWIDTHS", "ShapedReference", "TrackingFront", "tracking_front"]

own_public_classes(globals())
