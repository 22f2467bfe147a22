"""The fast design's trade-off: tip vibration against torque over a family of fast
designs (`fast_design_tradeoff`)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from .. import lmi
from .._plotting import axes_grid, control_plot
from ..closedloop import SimulationDiverged, design_gains, simulate
from ..model import TLFM
from ..params import check_instance, check_real
from ..perturbation import epsilon, fast_matrices, quasi_steady_deflection
from ..registry import FAST_DAMPING, fast_design_grid
from .jobs import check_executor, run_jobs
from .metrics import PAPER_TIP_CLAIMS, metric_fields, run_metrics


def initial_fast_state(arm):
    """The fast state x_f(0) = [delta - delta-bar; sqrt(epsilon) delta'] the fast law sees
    at t = 0 of the paper's scenario: the links are straight (delta = 0, delta' = 0), so
    x_f(0) = [-delta-bar(0); 0], with delta-bar (eq. 12) from the initial joint state and
    the SMC's first torque, which no fast gain changes. Its size is what the start-up
    spike tau_f(0) = -k x_f(0) is made of.

    Examples
    --------
    >>> x0 = initial_fast_state(TLFM())
    >>> x0.shape, bool(np.all(x0[4:] == 0))
    ((8,), True)
    """
    probe = simulate("rigid_only", T=2e-3, arm=arm)
    first = {name: probe.outputs[name][0] for name in probe.output_labels}
    theta = np.array([first["theta[0]"], first["theta[1]"]])
    dtheta = np.array([first["dtheta[0]"], first["dtheta[1]"]])
    tau_s = np.array([first["tau_s[0]"], first["tau_s[1]"]])
    dbar = quasi_steady_deflection(arm, theta, dtheta, tau_s)
    return np.concatenate([-dbar, np.zeros_like(dbar)])


def fast_design_family(arm, decays=(0.05, 0.1, 0.2, 0.3, 0.5, 1.0, 2.0),
                       bounded_decays=(0.2, 0.5, 1.0), hinf_weights=(0.1, 1.0)):
    """A family of fast gains for the composite law, all on the damped fast subsystem.

    - ``"min-gain decay d"``: `lmi.robust_state_feedback` over `fast_design_grid` with
      decay d and ``objective="min_gain"`` (d = 0.2 is the default design);
    - ``"input-bounded decay d"``: the same decay with ``input_bound`` = the rig's torque
      limits from the initial states +-`initial_fast_state` (the invariant ellipsoid bounds
      tau_f = -k x_f along the fast subsystem from the start-up state);
    - ``"H-infinity tip r"``: `lmi.hinf_state_feedback` at theta2 = 0 from torque
      disturbances (Bw = B) to z = (tip deflections in mm, r tau_f);
    - ``"no fast loop"``: k = 0 (the SMC alone).

    Returns
    -------
    dict of str to ndarray or Exception
        Name to gain (2 x 2m), or the error of a design that could not be made.

    Examples
    --------
    >>> family = fast_design_family(TLFM(), decays=(0.2,), bounded_decays=(),
    ...                             hinf_weights=())
    >>> sorted(family)
    ['min-gain decay 0.2', 'no fast loop']
    """
    plants = [fast_matrices(arm, t, damping=FAST_DAMPING) for t in fast_design_grid(arm)]
    family = {}

    def attempt(name, design):
        try:
            family[name] = design().gain
        except lmi.LMIError as error:
            family[name] = error

    for decay in decays:
        attempt(f"min-gain decay {decay:g}", lambda d=decay: lmi.robust_state_feedback(
            plants, decay=d, objective="min_gain"))
    if bounded_decays:
        x0 = initial_fast_state(arm)
        for decay in bounded_decays:
            attempt(f"input-bounded decay {decay:g}", lambda d=decay: lmi.robust_state_feedback(
                plants, decay=d, input_bound=arm.params.torque_limit,
                initial_states=np.vstack([x0, -x0])))
    if hinf_weights:
        a, b = plants[0]
        n1, n2 = arm.n_modes
        eps = epsilon(arm)
        tip = np.zeros((2, a.shape[0]))   # tip deflection (mm) of eta = eps x_1
        tip[0, :n1] = 1e3 * eps * arm.modes[0].shape(arm.modes[0].length)
        tip[1, n1:n1 + n2] = 1e3 * eps * arm.modes[1].shape(arm.modes[1].length)
        cz = np.vstack([tip, np.zeros((2, a.shape[0]))])
        for r in hinf_weights:
            dzu = np.vstack([np.zeros((2, 2)), r * np.eye(2)])
            attempt(f"H-infinity tip r {r:g}",
                    lambda d=dzu: lmi.hinf_state_feedback(a, b, b, cz, d))
    family["no fast loop"] = np.zeros_like(plants[0][1].T)
    return family


@dataclass
class TradeoffResult:
    """Tip vibration against torque over a family of fast designs, on the full arm.

    Attributes
    ----------
    names : list of str
    gain_norm : ndarray, shape (n,)
        ||k||_2 (nan where the design failed).
    tip_after : ndarray, shape (n, 2)
        Largest tip deflection after `after` s, links 1 and 2 (m); nan where no run.
    peak_torque : ndarray, shape (n, 2)
        Largest joint torque after the first output sample (N m).
    errors : list of str or None
        Why a design has no run (the design failed, or the run diverged).
    claims : ndarray, shape (2,)
        The paper's tip claims (m).
    limits : ndarray, shape (2,)
        The rig's torque limits (N m).
    after : float
    """

    names: list
    gain_norm: np.ndarray
    tip_after: np.ndarray
    peak_torque: np.ndarray
    errors: list
    claims: np.ndarray
    limits: np.ndarray
    after: float = 2.0

    @property
    def meets_claims(self):
        """Both tips within the paper's claims (nan rows: False)."""
        return np.all(self.tip_after <= self.claims, axis=1)

    @property
    def within_limits(self):
        """Both peak torques within the rig's limits."""
        return np.all(self.peak_torque <= self.limits, axis=1)

    @property
    def best(self):
        """Index of the design within the limits whose worse tip, relative to its claim,
        is least; None when no design stays within the limits."""
        score = np.max(self.tip_after / self.claims, axis=1)   # nan where no run
        score = np.where(self.within_limits & np.isfinite(score), score, np.inf)
        return None if not np.isfinite(score.min()) else int(np.argmin(score))

    def rows(self):
        """One dict per design, for tables and JSON."""
        return [{"name": n, "gain_norm": float(g), "tip_after_m": t.tolist(),
                 "peak_torque_Nm": p.tolist(), "meets_claims": bool(c),
                 "within_limits": bool(w), "error": e}
                for n, g, t, p, c, w, e in zip(self.names, self.gain_norm, self.tip_after,
                                               self.peak_torque, self.meets_claims,
                                               self.within_limits, self.errors)]

    def plot(self, ax=None):
        """Draw with `tradeoff_plot`."""
        return tradeoff_plot(self, ax=ax)


def with_fast_gain(base, name, k):
    """`base` (the default design's Gains) with the fast gain of ``designs[name]``."""
    shape = base.k.shape
    k = np.asarray(k, dtype=float)
    if k.shape != shape or not np.all(np.isfinite(k)):
        raise ValueError(f"designs[{name!r}] must be a finite gain of shape {shape}, "
                         f"got shape {k.shape}")
    return dataclasses.replace(base, k=k, results=dict(base.results))


def _tradeoff_run(params, n_modes, gains, T, after):
    try:
        response = simulate("composite", T=T, arm=params, n_modes=n_modes, gains=gains)
    except SimulationDiverged as error:
        return None, None, str(error)
    metrics = run_metrics(response, params, after=after)
    torque = np.vstack([response.outputs["tau[0]"], response.outputs["tau[1]"]])[:, 1:]
    key = next(k for k in metric_fields(after) if k.startswith("max_abs_tip_deflection"))
    return np.array(metrics[key]), np.abs(torque).max(axis=1), None


def fast_design_tradeoff(arm=None, designs=None, *, T=10.0, after=2.0,
                         claims=PAPER_TIP_CLAIMS, executor=None, progress=None):
    """Tip deflection after `after` s against peak torque, for fast designs on the full arm.

    Each design keeps the composite law's SMC (lambda, rho of the default design) and
    replaces its fast gain; each runs the paper's scenario on the full nonlinear arm.
    The peak torque is the largest ``|tau_i|`` after the first output sample (t = 0 is the
    instant the fast state jumps; the sample after it is what a drive would be asked for).

    Parameters
    ----------
    arm : TLFM, optional
        Default the rig with two modes per link.
    designs : dict of str to array_like or Exception, optional
        Name to fast gain; default `fast_design_family(arm)`. An Exception value is a
        design that could not be made (kept in the result, without a run).
    T : float
        Length of each run (s), more than `after`.
    after : float
    claims : (float, float)
        Tip deflections to meet after `after` s (m); default the paper's.
    executor : concurrent.futures.Executor, optional
    progress : bool or callable, optional
        A progress bar (`tlfmctl.workers.Progress`): None shows one for a study that
        runs more than a few seconds (a bar in a terminal or notebook, lines in a log);
        False none; a callable gets the lines.

    Returns
    -------
    TradeoffResult

    Examples
    --------
    >>> arm = TLFM()
    >>> res = fast_design_tradeoff(arm, {"none": np.zeros((2, 8))}, T=2.2)
    >>> res.names, res.peak_torque.shape
    (['none'], (1, 2))
    """
    arm = TLFM() if arm is None else arm
    check_instance("arm", arm, TLFM)
    T, after = check_real("T", T), check_real("after", after)
    if not 0 < after < T:
        raise ValueError(f"after must be in (0, T) = (0, {T!r}), got {after!r}")
    claims = np.array([check_real("claims", c) for c in claims], dtype=float)
    if claims.shape != (2,) or np.any(claims <= 0):
        raise ValueError(f"claims must be two positive tip deflections (m), got {claims!r}")
    check_executor(executor)
    designs = fast_design_family(arm) if designs is None else designs
    if not isinstance(designs, dict) or not designs:
        raise ValueError(f"designs must be a non-empty dict of name to gain, got {designs!r}")
    base = design_gains(arm)
    gains_of, errors = {}, {}
    for name, k in designs.items():
        if isinstance(k, Exception):
            errors[name] = f"the design failed: {k}"
            continue
        gains_of[name] = with_fast_gain(base, name, k)
    jobs = [(arm.params, arm.n_modes, gains, T, after) for gains in gains_of.values()]
    runs = dict(zip(gains_of, run_jobs(_tradeoff_run, jobs, executor, progress=progress,
                                          desc="fast_design_tradeoff")))
    names = list(designs)
    nan2 = np.full(2, np.nan)
    tip = np.array([runs[n][0] if n in runs and runs[n][0] is not None else nan2
                    for n in names])
    peak = np.array([runs[n][1] if n in runs and runs[n][1] is not None else nan2
                     for n in names])
    errs = [errors.get(n) or (runs[n][2] if n in runs else None) for n in names]
    norms = np.array([np.linalg.norm(gains_of[n].k, 2) if n in gains_of else np.nan
                      for n in names])
    return TradeoffResult(names=names, gain_norm=norms, tip_after=tip, peak_torque=peak,
                          errors=errs, claims=claims,
                          limits=np.array(arm.params.torque_limit, dtype=float), after=after)


def tradeoff_plot(result, ax=None):
    """Tip deflection after 2 s against peak torque, one panel per link, with the
    paper's claims (horizontal) and the rig's torque limits (vertical) drawn in: a design
    meeting both sits in the lower-left box of both panels.

    Parameters
    ----------
    result : TradeoffResult
    ax : array of two matplotlib.axes.Axes, optional

    Returns
    -------
    control.ControlPlot
        ``axes`` has shape (1, 2).

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> res = TradeoffResult(names=["a"], gain_norm=np.array([1.0]),
    ...     tip_after=np.array([[1e-4, 1e-4]]), peak_torque=np.array([[2.0, 0.5]]),
    ...     errors=[None], claims=np.array([5e-5, 5e-6]), limits=np.array([8.39, 1.04]))
    >>> tradeoff_plot(res).axes.shape
    (1, 2)
    """
    fig, grid = axes_grid(ax, (1, 2), (11, 4.2))
    markers = {"min-gain": "o", "input-bounded": "s", "H-infinity": "^", "no fast loop": "x"}
    for i, a in enumerate(grid[0]):
        for j, name in enumerate(result.names):
            if not np.isfinite(result.tip_after[j, i]):
                continue
            marker = next((m for key, m in markers.items() if name.startswith(key)), "d")
            a.semilogy(result.peak_torque[j, i], 1e3 * result.tip_after[j, i], marker,
                       label=name, ms=7)
            a.annotate(name, (result.peak_torque[j, i], 1e3 * result.tip_after[j, i]),
                       fontsize=6, xytext=(3, 3), textcoords="offset points")
        a.axhline(1e3 * result.claims[i], color="k", ls="--", lw=1)
        a.axvline(result.limits[i], color="r", ls="--", lw=1)
        a.set_xlabel(f"peak |tau_{i + 1}| after the first sample (N m); "
                     f"rig limit {result.limits[i]:g}")
        a.set_ylabel(f"max |tip {i + 1}| after {result.after:g} s (mm); "
                     f"paper {1e3 * result.claims[i]:g}")
        a.set_title(f"link {i + 1}", fontsize=10)
        a.grid(True, which="both", alpha=0.3)
    grid[0, 1].legend(fontsize=6, loc="center left", bbox_to_anchor=(1.02, 0.5))
    fig.suptitle("Fast designs on the full arm: meeting the paper's claim within the rig's "
                 "limit means below the black line and left of the red one")
    fig.tight_layout()
    return control_plot(grid, fig)
