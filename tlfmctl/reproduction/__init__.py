"""The paper's scenario reproduced: runs, metrics, Figures 2-8 and a report.

`reproduce(out)` designs the gains, simulates the composite controller and the baselines
on the full arm, and writes ``metrics.json``, the figures and ``report.md`` (the paper's
claims beside ours, and where and why they differ). It composes `closedloop`,
`studies` and `plots`; it computes nothing they do not.

A user's files are never overwritten unasked: `reproduce` keeps a manifest
(``.tlfmctl-reproduce.json``) of what it wrote, with each file's SHA-256, and refuses to
replace a file that it did not write or that has changed since, unless ``force=True``. It
checks this, and that it can write there, before any simulation.

The rooms, each importing only those before it: `outputs` (the output folder and its
manifest, the figures' names, the paper's numbers), `text` (numbers as the reports write
them), `rig_sections` (the report's sections on the digital loop and the rig's sensors),
`report` (the paper's sections and the report), `reproduce` (the driver),
`rig_validation` (``tlfmctl rig``) and `arm_design` (``tlfmctl design``). This face
re-exports their names, so every ``tlfmctl.reproduction.<name>`` of 0.2 keeps working.
"""

import numpy as np  # noqa: F401 (the examples of the names below run here)

from .._faces import own_public_classes
from ..model import TLFM  # noqa: F401 (as numpy, for the examples)
from .arm_design import (DESIGN_AT, DESIGN_CONTROLLERS, DESIGN_FIGURE, design_markdown,
                            design_report)
from .outputs import INTEGRATION_CHECK, MANIFEST, PAPER_CLAIMS, PAPER_K, PARAMS_FILE
from .report import report_markdown
from .reproduce import reproduce
from .rig_sections import SENSOR_FIGURES
from .rig_validation import RIG_FIGURES, RIG_FLOORS, rig_markdown, rig_report

__all__ = ["PAPER_CLAIMS", "PAPER_K", "MANIFEST", "INTEGRATION_CHECK", "reproduce",
           "report_markdown", "RIG_FIGURES", "RIG_FLOORS", "rig_report", "rig_markdown",
           "SENSOR_FIGURES", "PARAMS_FILE", "DESIGN_CONTROLLERS", "DESIGN_FIGURE", "DESIGN_AT",
           "design_report", "design_markdown"]

own_public_classes(globals())
