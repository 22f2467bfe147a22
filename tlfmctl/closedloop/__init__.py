"""The closed loop: interconnection by signal names, and simulation (eq. 11).

`closed_loop` wires the blocks of a controller (looked up in `tlfmctl.registry`) to the
plant, the reference and the disturbance with `control.interconnect`; `simulate` runs the
paper's scenario (or another) through `control.input_output_response` and returns a
`LoopResponse`: python-control's `TimeResponseData` with named signals and the run's
design model, plant modes and sample times.

The closed loop is stiff: the SMC's switching term rho tanh(s / phi) acting on joint rates
through the small effective inertias puts a closed-loop pole far out on the negative real
axis (`tlfmctl reproduce` reports where), while the flexible modes ring at a few to some
tens of Hz, so an explicit integrator is unstable at any useful step. `simulate` uses an
implicit method (Radau by default) with the Jacobian of a fused right-hand side
(`FusedClosedLoop`, the same closed loop written as one function, which the tests check
against the interconnection), and stops with `SimulationDiverged` naming the time and
signal when a state leaves its plausible range. Designs are upstream (`tlfmctl.registry`);
figures, reports and the CLI are downstream.

The rooms, each importing only those before it: `divergence` (the watch over a run),
`response` (what a run returns, `LoopResponse`), `wiring` (the loop by signal names and fused), `continuous` (the continuous engine),
`batch` (the batched continuous engine: many plants at once, `continuous_batch_response`),
`digital` (a digital controller from designed gains, `create_digital_controller`),
`sampled` (the sampled-data engine of one run), `linear` (the loop linearised, gains
given), `refinement` (the fast gain refined on the whole loop: `sampled_fast_gain`,
`continuous_fast_gain`), `tuning` (design that needs the loop: `design_gains`) and
`api` (the front door: `simulate`, and the views that design their gains when none are
given). This face re-exports their names, so every ``tlfmctl.closedloop.<name>`` of 0.2
keeps working.
"""

import numpy as np  # noqa: F401 (the examples of the names below run here)

from .._faces import own_public_classes
from ..laws import RATE_FILTER
from ..model import TLFM  # noqa: F401 (as numpy, for the examples)

from ..registry import (CONTROLLERS, FAST_DAMPING, FAST_DECAY, PAPER_ALPHA,  # noqa: F401
                        PAPER_RHO, Gains)
from ..stepping import (ROSENBROCK_GAMMA, ROSENBROCK_STEP, SUBSTEP_PHASE, held_stepper,
                        sample_substeps)
from .api import (continuous_runs, digital_controller, linearize_sampled_loop,
                  sampled_loop_at_plant_input, simulate)
from .digital import DigitalController, create_digital_controller
from .divergence import DIVERGENCE_LIMITS, SimulationDiverged
from .response import LoopResponse, sampled_run_labels
from .linear import (central_jacobian, law_state_space, linearize, linearize_loop,
                     loop_at_plant_input, rest_plant, sampled_closed_loop,
                     sampled_delay_parts, sampled_loop_parts, sampled_open_loop)
from .refinement import (AFFINE_TOLERANCE, CONTINUOUS_KICK_TIME, POLISH_STEPS,
                         SAMPLED_DESIGN_RATES, SAMPLED_DESIGN_SCALES, SAMPLED_GAIN_WEIGHT,
                         ContinuousDesign, SampledDesign, continuous_fast_gain,
                         sampled_fast_gain)
from .tuning import REACHING_SCAN, design_gains
from .wiring import (FAST_BLOCK, PAPER_INITIAL_ANGLE, ROLL_OFF_BLOCK, SENSOR_BLOCK,
                     SLOW_BLOCK, FusedClosedLoop, closed_loop, design_arm, initial_angles,
                     plant_arm, same_model)
from .batch import BATCH_MIN, continuous_batch_response

# CONTROLLERS, PAPER_ALPHA, PAPER_RHO, FAST_DECAY and FAST_DAMPING are importable from
# here as in 0.1; they live in (and are documented with) tlfmctl.registry, the stepping
# rules in tlfmctl.stepping.
__all__ = ["PAPER_INITIAL_ANGLE", "SLOW_BLOCK", "FAST_BLOCK", "SENSOR_BLOCK", "ROLL_OFF_BLOCK",
           "DIVERGENCE_LIMITS", "Gains", "design_gains", "design_arm", "plant_arm",
           "closed_loop", "FusedClosedLoop", "RATE_FILTER", "digital_controller",
           "BATCH_MIN", "continuous_batch_response", "continuous_runs",
           "SUBSTEP_PHASE",
           "SimulationDiverged", "LoopResponse", "sampled_run_labels", "simulate",
           "linearize_loop", "loop_at_plant_input",
           "linearize_sampled_loop", "sampled_loop_at_plant_input", "SAMPLED_DESIGN_SCALES",
           "SAMPLED_GAIN_WEIGHT", "POLISH_STEPS",
           "SAMPLED_DESIGN_RATES", "SampledDesign", "sampled_fast_gain", "ROSENBROCK_GAMMA",
           "ROSENBROCK_STEP",
           "sample_substeps", "held_stepper", "linearize", "create_digital_controller",
           "DigitalController", "sampled_closed_loop", "sampled_open_loop", "sampled_delay_parts",
           "rest_plant", "central_jacobian", "law_state_space",
           "ContinuousDesign", "continuous_fast_gain", "CONTINUOUS_KICK_TIME",
           "AFFINE_TOLERANCE"]

own_public_classes(globals())
