"""tlfmctl: composite control of a two-link flexible manipulator, built on python-control.

The package follows the data flow of the toolbox (docs/architecture.md has the map):
`params` (numbers of the arm), `modes` (beam math), `model` (the arm's dynamics),
`perturbation` (slow and fast subsystems), `lmi` (LMI synthesis), `controllers` (the laws
as IO blocks), `registry` (controllers by name: designs and blocks), `interconnect` (the
ordered interconnection), `closedloop` (wiring and simulation), `analysis` (linear tools on
(A, B, k) and loops), `studies` (sweeps, run metrics, Monte Carlo), `plots`,
`reproduction` and `cli`. The names most people need are re-exported here.
"""

__version__ = "0.2.0.dev0"

from . import (analysis, closedloop, controllers, lmi, modes, perturbation,  # noqa: E402
               registry, studies)
from .closedloop import (SimulationDiverged, design_gains, digital_controller,  # noqa: E402
                         simulate)
from .model import TLFM  # noqa: E402
from .params import TLFMParams  # noqa: E402
from .registry import CONTROLLERS  # noqa: E402
from . import _deprecated  # noqa: E402

_deprecated.install()

__all__ = ["TLFM", "TLFMParams", "simulate", "design_gains", "digital_controller",
           "SimulationDiverged",
           "CONTROLLERS", "analysis", "closedloop", "controllers", "lmi", "modes",
           "perturbation", "registry", "studies"]
