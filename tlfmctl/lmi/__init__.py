"""LMI synthesis: the paper's LMIs posed in PICOS and solved by Clarabel (eqs. 27, 38).

PICOS lets an LMI read like the paper; PICOS 2.6 cannot call Clarabel, so this module
carries a small bridge (`solve_clarabel`): it reads a PICOS problem's affine equalities,
affine inequalities and LMIs and its linear objective, builds Clarabel's conic form (zero,
nonnegative and PSD-triangle cones), solves, and writes the values back into the PICOS
variables. CVXOPT through PICOS stays available (``solver="cvxopt"``), always with a
bounded iteration count.

Designs return an `LMIResult` whose gain has been checked: the largest eigenvalue of every
LMI at the returned point and the closed-loop poles are recomputed here in NumPy, and a
gain from an infeasible or failed solve is never returned (`LMIInfeasibleError`,
`LMISolverError`). The plants come from `tlfmctl.perturbation`; the controllers that use
the gains are in `tlfmctl.controllers`.

The rooms: `solver` (the bridge, the errors and the check of a solver's point),
`results`, `plants` (the arguments of a design), `regions`, `designs` (eqs. 27 and 38),
`hinf` and `baselines`. This face re-exports their public names, so every
``tlfmctl.lmi.<name>`` of 0.2 keeps working.
"""

import numpy as np  # noqa: F401 (the examples of the names below run here)

from .._faces import own_public_classes
from .baselines import lqr, lqr_gain, place_gain, pole_placement
from .designs import (FALLBACK_RATIO, REACH_RATIO, TIGHTENING, robust_state_feedback,
                      sliding_surface, state_feedback)
from .hinf import hinf_state_feedback
from .plants import plant_matrices
from .regions import Disk, HalfPlane, Sector
from .results import GainResult, HinfResult, LMIResult
from .solver import (CERTIFICATE_RADIUS, CERTIFICATE_TOLERANCE, BridgeSolution, LMIError,
                     LMIInfeasibleError, LMISolverError, UnsupportedProblemError, solve,
                     solve_clarabel)

__all__ = ["LMIError", "LMIInfeasibleError", "LMISolverError", "UnsupportedProblemError",
           "GainResult", "LMIResult", "BridgeSolution", "solve_clarabel", "solve",
           "plant_matrices", "HalfPlane", "Disk", "Sector", "sliding_surface",
           "state_feedback", "robust_state_feedback", "hinf_state_feedback", "HinfResult",
           "CERTIFICATE_TOLERANCE", "CERTIFICATE_RADIUS", "TIGHTENING", "REACH_RATIO",
           "FALLBACK_RATIO", "place_gain", "lqr_gain", "pole_placement", "lqr"]

own_public_classes(globals())
