"""tlfmctl: composite control of a two-link flexible manipulator, built on python-control.

The package follows the data flow of the toolbox: `params` (numbers of the arm), `modes`
(beam math), `model` (the arm's dynamics), and the control and analysis modules built on
them. The names most people need are re-exported here.
"""

from .model import TLFM
from .params import TLFMParams

__all__ = ["TLFM", "TLFMParams"]
__version__ = "0.1.0"
