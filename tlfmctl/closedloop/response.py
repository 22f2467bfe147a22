"""What a closed-loop run returns: `LoopResponse`, python-control's `TimeResponseData`
with the run's design model, plant modes and sample times as documented fields."""

from __future__ import annotations

import control as ct
import numpy as np

from ..controllers import signal_labels

__all__ = ["LoopResponse", "sampled_run_labels"]


def sampled_run_labels(n_flex, law_labels, *, measured=False, current=False,
                       disturbance=True):
    """The output labels of a sampled-data run, in its row order: the plant's joints,
    rates, reference, modal coordinates and rates, tips and gauge angles, the law's own
    outputs `law_labels`, the torques, and (each when the run has it) the sensors'
    readings, the drives' currents and the disturbance. One order for `simulate`'s
    sampled runs and for the members of `tlfmctl.engine.sampled_batch_response`.

    Examples
    --------
    >>> sampled_run_labels(4, ["s[0]", "s[1]"], disturbance=False)[-4:]
    ['s[0]', 's[1]', 'tau[0]', 'tau[1]']
    """
    return (signal_labels("theta", 2) + signal_labels("dtheta", 2)
            + signal_labels("theta_d", 2) + signal_labels("eta", n_flex)
            + signal_labels("deta", n_flex) + signal_labels("tip", 2)
            + signal_labels("defl", 2) + list(law_labels) + signal_labels("tau", 2)
            + (signal_labels("theta_m", 2) + signal_labels("defl_m", 2) if measured else [])
            + (signal_labels("current", 2) if current else [])
            + (signal_labels("d", 2) if disturbance else []))


class LoopResponse(ct.TimeResponseData):
    """A run of `simulate` (continuous or sampled) or a member of a batched run: a
    `control.TimeResponseData` (named outputs and states, ``time``, ``outputs``,
    ``states``, ``plot()``, ``to_pandas()``) and what the run was.

    Attributes
    ----------
    n_modes : tuple of int
        Modes per link of the plant as integrated.
    design_modes : tuple of int
        Modes per link of the controller's design model.
    design_model : str or None
        The design model's `tlfmctl.TLFM.fingerprint` (None where it was not given).
    sample_time : float or None
        The controller's sample time (s); None for a continuous run.
    sample_times : ndarray or None
        The controller's sample instants (s), the last one at T excluded; None for a
        continuous run.
    substeps : int or None
        Integrator steps per sample (`tlfmctl.stepping.sample_substeps`); None for a
        continuous run (the integrator picks its own steps).

    Examples
    --------
    >>> import control as ct
    >>> from tlfmctl import simulate
    >>> r = simulate("rigid_only", T=0.02, sample_time=0.002)
    >>> isinstance(r, ct.TimeResponseData), r.sample_time, r.substeps, r.n_modes
    (True, 0.002, 4, (2, 2))
    >>> len(r.sample_times), r.design_modes
    (10, (2, 2))
    """

    def __init__(self, *args, n_modes=None, design_modes=None, design_model=None,
                 sample_time=None, sample_times=None, substeps=None, **kwargs):
        super().__init__(*args, **kwargs)
        self._set(n_modes, design_modes, design_model, sample_time, sample_times, substeps)

    def _set(self, n_modes, design_modes, design_model, sample_time, sample_times,
             substeps):
        self.n_modes = None if n_modes is None else tuple(n_modes)
        self.design_modes = None if design_modes is None else tuple(design_modes)
        self.design_model = design_model
        self.sample_time = None if sample_time is None else float(sample_time)
        self.sample_times = None if sample_times is None else np.asarray(sample_times)
        self.substeps = None if substeps is None else int(substeps)

    @classmethod
    def of(cls, response, *, n_modes=None, design_modes=None, design_model=None,
           sample_time=None, sample_times=None, substeps=None):
        """The `LoopResponse` of a `control.TimeResponseData` (as
        `control.input_output_response` returns it): the same data, not copied, and
        these fields."""
        if not isinstance(response, ct.TimeResponseData):
            raise ValueError(f"response must be a control.TimeResponseData, got "
                             f"{type(response).__name__}")
        new = cls.__new__(cls)
        new.__dict__.update(response.__dict__)
        new._set(n_modes, design_modes, design_model, sample_time, sample_times, substeps)
        return new
