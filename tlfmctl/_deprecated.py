"""The deprecated names of 0.1 and 0.2 (removed in 0.3), in one room above the modules
they point into, so that no module imports up the layers to keep an old name alive:
`tlfmctl.registry.design_gains` (now the whole design, `tlfmctl.closedloop.design_gains`)
and the studies 0.1 kept in `tlfmctl.analysis`. The package's ``__init__`` installs them
when tlfmctl is imported."""

import warnings

from . import analysis, registry, studies
from .closedloop import design_gains as _whole_design

MOVED_TO_STUDIES = ("SweepResult", "workspace_sweep", "closed_loop_sweep", "sweep_plot",
                    "METRIC_FIELDS", "run_metrics", "MONTE_CARLO_RANGES", "MonteCarloResult",
                    "monte_carlo", "monte_carlo_plot")
"""The names of `tlfmctl.studies` that 0.1 kept in `tlfmctl.analysis`."""


def registry_design_gains(arm, controller="composite", **options):
    """Deprecated name of the first stage `tlfmctl.registry.lmi_gains`: it now returns the
    whole design, `tlfmctl.closedloop.design_gains` (the same as ``tlfmctl.design_gains``).

    Until 0.3 this name gave the first stage only, whose digital designs differ from the
    whole design's (the reaching rate before the sampled-loop scan: 50 1/s for digital
    rigid-only at 2 ms, a loop that diverges, against the scan's 6.25).
    """
    warnings.warn("tlfmctl.registry.design_gains is deprecated: use "
                  "tlfmctl.design_gains for a design, registry.lmi_gains for its first "
                  "stage", DeprecationWarning, stacklevel=2)
    return _whole_design(arm, controller, **options)


def analysis_getattr(name):
    """``tlfmctl.analysis.<name>`` for the studies 0.1 kept there, with a warning."""
    if name in MOVED_TO_STUDIES:
        warnings.warn(f"tlfmctl.analysis.{name} moved to tlfmctl.studies.{name}",
                      DeprecationWarning, stacklevel=2)
        return getattr(studies, name)
    raise AttributeError(f"module 'tlfmctl.analysis' has no attribute {name!r}")


def install():
    """Give the old names their places: ``registry.design_gains`` and the module
    ``__getattr__`` (PEP 562) of `tlfmctl.analysis`."""
    registry_design_gains.__name__ = "design_gains"
    registry_design_gains.__qualname__ = "design_gains"
    registry.design_gains = registry_design_gains
    analysis.__getattr__ = analysis_getattr
