"""tlfmctl: composite control of a two-link flexible manipulator, built on python-control.

The package follows the data flow of the toolbox: `params` (numbers of the arm), `modes`
(beam math), `model` (the arm's dynamics), `perturbation` (slow and fast subsystems),
`lmi` (LMI synthesis), `controllers` and `closedloop` (IO systems and simulation),
`analysis` (linear analysis, sweeps, metrics), `plots`, `reproduction` and `cli`. The
names most people need are re-exported here.
"""

__version__ = "0.1.0"

from . import analysis, closedloop, controllers, lmi, modes, perturbation  # noqa: E402
from .closedloop import SimulationDiverged, design_gains, simulate  # noqa: E402
from .model import TLFM  # noqa: E402
from .params import TLFMParams  # noqa: E402

__all__ = ["TLFM", "TLFMParams", "simulate", "design_gains", "SimulationDiverged",
           "analysis", "closedloop", "controllers", "lmi", "modes", "perturbation"]
