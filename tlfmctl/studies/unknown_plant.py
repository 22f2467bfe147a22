"""A design on plants it does not know: spillover into higher modes (`spillover_study`)
and the controller's model against the plant (`model_mismatch`)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._plotting import axes_grid, control_plot
from ..closedloop import (FusedClosedLoop, PAPER_INITIAL_ANGLE, SimulationDiverged,
                          continuous_runs, design_gains, linearize_loop, simulate)
from ..model import TLFM
from ..modes import MAX_MODES
from ..params import TLFMParams, check_instance, check_positive, check_real
from ..registry import controller_spec
from ..workers import blas_held
from .jobs import check_executor, run_jobs
from .metrics import run_metrics
from .sweeps import workspace_grid
from .tradeoff import fast_design_family, with_fast_gain


SPILLOVER_SENSING = (None, (0.5, 1.0), (0.25, 0.5))
"""Default deflection sensing of `spillover_study`: the whole field (no observation
spillover), then two point pairs (fractions of each link's length): mid-span and tip,
where the third mode of link 1 leaks into the first two's coordinates with gains -7.6 and
12.8, and quarter- and mid-span, where it leaks with -51 and 33 (docs/model.md,
"Spillover")."""


SPILLOVER_DEFAULT = "default (LMI gain refined on the loop)"
"""The name of `spillover_study`'s first default design: ``design_gains(arm).k``."""


SPILLOVER_ROLL_OFF = 200.0
"""Corner (Hz) of the roll-off tried on the LMI gain in `spillover_study`: above
the design model's modes (the second clamped modes are at 22.9 and 61.2 Hz) and just
above the third (146 and 154 Hz). Lower corners destabilise the loop through their phase
lag at the leaked third mode (measured: 100 and 50 Hz do)."""


@dataclass
class SpilloverResult:
    """Fast designs made on the design model, run on plants with more modes per link.

    Arrays have leading shape (n_designs, n_sensing, n_plants).

    Attributes
    ----------
    designs : list of str
    sensing : list of str
        "whole field" (the plant's deflection projected on the design model's modes) or
        "points a, b" (`tlfmctl.controllers.modal_map`).
    plant_modes : list of int
        Modes per link of each plant.
    theta2 : ndarray
        Elbow angles of the linearisations (rad).
    gain_norm : ndarray, shape (n_designs,)
        ||k||_2 of each fast gain.
    roll_off : list of float or None
        Roll-off corner (Hz) of each design's fast loop, or None.
    max_real : ndarray
        Largest real part (1/s) of the whole loop linearised at rest over `theta2`.
    start_max_real : ndarray
        Largest real part (1/s) of the loop's Jacobian at the scenario's first instant
        (theta1 = 0.05 rad, the reference moving): a loop stable at rest can be unstable
        there, where the SMC's tanh is off its steepest slope.
    higher_modes : ndarray, object
        Per case, a list of (link, mode, open-loop Hz, structural damping, closed-loop
        Hz, closed-loop damping) for each plant mode the design model does not have, at
        the elbow angle where the loop's largest real part is largest.
    tip_after : ndarray, shape (..., 2)
        Largest tip deflection after 2 s of the paper's scenario (m); nan if it diverged.
    errors : ndarray, object
        Why a case has no run (`SimulationDiverged`), or None.
    """

    designs: list
    sensing: list
    plant_modes: list
    theta2: np.ndarray
    gain_norm: np.ndarray
    roll_off: list
    max_real: np.ndarray
    start_max_real: np.ndarray
    higher_modes: np.ndarray
    tip_after: np.ndarray
    errors: np.ndarray

    @property
    def stable(self):
        """Per case: the linearised loop is stable everywhere on the grid and the run
        did not diverge."""
        ran = np.vectorize(lambda e: e is None, otypes=[bool])(self.errors)
        return (self.max_real < 0) & ran

    def rows(self):
        """One dict per case, for tables and JSON."""
        out = []
        for index in np.ndindex(self.max_real.shape):
            d, s, p = index
            out.append({"design": self.designs[d], "sensing": self.sensing[s],
                        "plant_modes": self.plant_modes[p],
                        "gain_norm": float(self.gain_norm[d]),
                        "roll_off_Hz": self.roll_off[d],
                        "max_real": float(self.max_real[index]),
                        "start_max_real": float(self.start_max_real[index]),
                        "stable": bool(self.stable[index]),
                        "tip_after_2s_m": self.tip_after[index].tolist(),
                        "higher_modes": [[int(m[0]), int(m[1])] + [float(v) for v in m[2:]]
                                         for m in self.higher_modes[index]],
                        "error": self.errors[index]})
        return out

    def plot(self, ax=None):
        """Draw with `spillover_plot`."""
        return spillover_plot(self, ax=ax)


def _higher_mode_poles(lin, design, plant):
    """The closed-loop pole each plant mode beyond the design model's moves to: the
    eigenvalue (upper half-plane) whose eigenvector is most in that modal coordinate.
    Rows (link, mode, open Hz, open damping, closed Hz, closed damping)."""
    values, vectors = np.linalg.eig(lin.A)
    n = plant.n_dof
    upper = values.imag > 0
    q = np.abs(vectors[:n])
    share = q / np.maximum(np.linalg.norm(q, axis=0), 1e-300)
    rows = []
    offset = 2
    for link, (modes, c) in enumerate(zip(plant.modes, design.n_modes)):
        for j in range(c, modes.n_modes):
            k = offset + j
            pick = int(np.argmax(np.where(upper, share[k], -1.0)))
            s = values[pick]
            rows.append((link + 1, j + 1, modes.omega[j] / (2 * np.pi),
                         plant.params.modal_damping, abs(s) / (2 * np.pi), -s.real / abs(s)))
        offset += modes.n_modes
    return rows


def _spillover_case(params, design_modes, gains, roll_off, plant_modes, points, grid):
    """The linear part of one spillover case: (the largest real part at rest over
    `grid`, the largest at the scenario's first instant, the higher modes' poles)."""
    with blas_held():
        design = TLFM(params, design_modes)
        plant = TLFM(params, plant_modes)
        loop = dict(plant=plant, sensor_points=points, roll_off=roll_off)
        worst, worst_lin = -np.inf, None
        for t in grid:
            lin = linearize_loop(design, gains, (np.pi / 4, t), **loop)
            m = float(lin.poles().real.max())
            if m > worst:
                worst, worst_lin = m, lin
        higher = _higher_mode_poles(worst_lin, design, plant)
        fused = FusedClosedLoop(design, gains, **loop)
        x0 = np.zeros(2 * plant.n_dof + (0 if roll_off is None else 2))
        x0[0] = PAPER_INITIAL_ANGLE
        start = float(np.linalg.eigvals(fused.jacobian(0.0, x0)).real.max())
    return worst, start, higher


def _spillover_runs(params, design_modes, gains, points, plant_modes, roll_off, T):
    """The runs of spillover cases on one plant and roll-off, one batch of the batched
    continuous engine (`tlfmctl.closedloop.continuous_runs`; `gains` and `points` one
    per case): per case (the tips' largest deflection after 2 s, or NaN, and the error
    of a diverged run or None)."""
    with blas_held():
        plant = TLFM(params, plant_modes)
        runs, _ = continuous_runs(TLFM(params, design_modes), [plant] * len(gains),
                                  list(gains), sensor_points=list(points),
                                  roll_off=roll_off, T=T)
    return [(np.full(2, np.nan), str(run)) if isinstance(run, SimulationDiverged) else
            (np.array(run_metrics(run, params)["max_abs_tip_deflection_after_2s_m"]), None)
            for run in runs]


def spillover_study(arm=None, designs=None, *, plant_modes=(2, 3, 4),
                    sensor_points=SPILLOVER_SENSING, theta2=None, T=10.0, executor=None,
                    progress=None):
    """Control and observation spillover: fast designs made on the design model's modes,
    run on plants with more modes per link.

    Each case is one fast design (a gain kept with the default design's SMC, with or
    without a roll-off), one sensing of the deflections (`sensor_points` entry: None,
    the whole field, which leaves no observation spillover; or points, which the higher
    modes leak into) and one plant (the same parameters with `plant_modes` modes per
    link). Each case is linearised at rest over `theta2` (the whole loop,
    `tlfmctl.closedloop.linearize_loop`), its Jacobian taken at the scenario's first
    instant, and simulated in the paper's scenario: the cases on one plant with one
    roll-off in one batch of the batched continuous engine
    (`tlfmctl.closedloop.continuous_runs`: a case's run is ``simulate("composite", ...,
    method="RODAS4")`` bit for bit, Radau's to the tolerances; Radau's itself for fewer
    than `tlfmctl.closedloop.BATCH_MIN` such cases).

    Parameters
    ----------
    arm : TLFM, optional
        The design model; default the rig with two modes per link.
    designs : dict of str to array_like or (array_like, float), optional
        Name to fast gain, or to (gain, roll-off corner in Hz). Default: the default
        design's (`SPILLOVER_DEFAULT`: the LMI gain refined on the whole loop), and from
        `fast_design_family` the LMI gain it starts from ("min-gain decay 0.2"), the same
        with a `SPILLOVER_ROLL_OFF` roll-off, an aggressive one ("min-gain decay 2"), an
        H-infinity tip design ("H-infinity tip r 1") and "no fast loop". The first is
        the one the reproduction's words are about.
    plant_modes : sequence of int
        Modes per link of the plants, each at least the design model's.
    sensor_points : sequence of (None or sequence of float)
    theta2 : array_like, optional
        Elbow angles of the linearisations (rad); default 7 over the joint range.
    T : float
        Length of each run (s), more than 2.
    executor : concurrent.futures.Executor, optional
    progress : bool or callable, optional
        A progress bar (`tlfmctl.workers.Progress`): None shows one for a study that
        runs more than a few seconds (a bar in a terminal or notebook, lines in a log);
        False none; a callable gets the lines.

    Returns
    -------
    SpilloverResult

    Examples
    --------
    >>> res = spillover_study(designs={"none": np.zeros((2, 8))}, plant_modes=(3,),
    ...                       sensor_points=(None,), theta2=[0.0], T=2.1)
    >>> res.max_real.shape, bool(res.stable.all())
    ((1, 1, 1), True)
    """
    arm = TLFM() if arm is None else arm
    check_instance("arm", arm, TLFM)
    T = check_real("T", T)
    if T <= 2.0:
        raise ValueError(f"T must be more than 2 s (the tip is measured after 2 s), got {T!r}")
    grid = workspace_grid(arm, theta2, 7)
    counts = []
    for n in plant_modes:
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or not (
                min(arm.n_modes) <= n <= MAX_MODES):
            raise ValueError(f"plant_modes must hold mode counts from the design model's "
                             f"{max(arm.n_modes)} to {MAX_MODES}, got {plant_modes!r}")
        counts.append(int(n))
    if not counts:
        raise ValueError("plant_modes must not be empty")
    check_executor(executor)
    base = design_gains(arm)
    if designs is None:
        family = fast_design_family(arm, decays=(0.2, 2.0), bounded_decays=(),
                                    hinf_weights=(1.0,))
        designs = {name: k for name, k in family.items() if not isinstance(k, Exception)}
        lmi = "min-gain decay 0.2"
        if lmi in designs:
            designs = {lmi: designs[lmi],
                       f"{lmi} + roll-off {SPILLOVER_ROLL_OFF:g} Hz":
                       (designs[lmi], SPILLOVER_ROLL_OFF),
                       **{n: k for n, k in designs.items() if n != lmi}}
        designs = {SPILLOVER_DEFAULT: design_gains(arm).k, **designs}
    gains_of, roll_offs = {}, {}
    for name, k in designs.items():
        roll_offs[name] = None
        if isinstance(k, tuple):
            if len(k) != 2:
                raise ValueError(f"designs[{name!r}] must be a gain or (gain, roll-off Hz), "
                                 f"got a tuple of {len(k)}")
            k, roll_offs[name] = k[0], check_real(f"designs[{name!r}] roll-off", k[1])
        gains_of[name] = with_fast_gain(base, name, k)
    sensing = [None if p is None else tuple(float(v) for v in np.ravel(p))
               for p in sensor_points]
    if not sensing:
        raise ValueError("sensor_points must not be empty")
    labels = ["whole field" if p is None else "points " + ", ".join(f"{v:g}" for v in p)
              for p in sensing]
    cases = [(d, s, p) for d in range(len(gains_of)) for s in range(len(sensing))
             for p in range(len(counts))]
    names = list(gains_of)
    jobs = [(arm.params, arm.n_modes, gains_of[names[d]], roll_offs[names[d]], counts[p],
             sensing[s], grid) for d, s, p in cases]
    # the runs: the cases on one plant with one roll-off in one batch
    batches = {}
    for case in cases:
        batches.setdefault((case[2], roll_offs[names[case[0]]]), []).append(case)
    members = list(batches.values())
    run_args = [(arm.params, arm.n_modes, [gains_of[names[d]] for d, _, _ in batch],
                 [sensing[s] for _, s, _ in batch], counts[p], roll_off, T)
                for (p, roll_off), batch in batches.items()]
    results = run_jobs(_spillover_case, jobs, executor, progress=progress,
                       desc="spillover_study (linear)")
    ran = run_jobs(_spillover_runs, run_args, executor, progress=progress,
                   desc="spillover_study (runs)", sizes=[len(b) for b in members])
    shape3 = (len(names), len(sensing), len(counts))
    max_real, start = np.empty(shape3), np.empty(shape3)
    higher = np.empty(shape3, dtype=object)
    tips = np.empty(shape3 + (2,))
    errors = np.empty(shape3, dtype=object)
    for case, (worst, first, modes) in zip(cases, results):
        max_real[case], start[case], higher[case] = worst, first, modes
    for batch, rows in zip(members, ran):
        for case, (tip, error) in zip(batch, rows):
            tips[case], errors[case] = tip, error
    return SpilloverResult(designs=names, sensing=labels, plant_modes=counts, theta2=grid,
                           gain_norm=np.array([np.linalg.norm(gains_of[n].k, 2)
                                               for n in names]),
                           roll_off=[roll_offs[n] for n in names], max_real=max_real,
                           start_max_real=start, higher_modes=higher, tip_after=tips,
                           errors=errors)


def spillover_plot(result, ax=None):
    """Where spillover bites: the loop's largest real part at rest against the plant's
    modes per link, one panel per sensing, one line per design; a crossing of zero is a
    design the unmodelled modes destabilise at rest, a black square one whose run in the
    paper's scenario diverges although it is stable at rest.

    Parameters
    ----------
    result : SpilloverResult
    ax : array of matplotlib.axes.Axes, one per sensing, optional

    Returns
    -------
    control.ControlPlot
        ``axes`` has shape (1, n_sensing).

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> res = SpilloverResult(["a"], ["whole field"], [2, 3], np.zeros(1), np.ones(1),
    ...     [None], np.array([[[-1.0, -0.5]]]), np.array([[[-1.0, -0.5]]]),
    ...     np.empty((1, 1, 2), dtype=object),
    ...     np.zeros((1, 1, 2, 2)), np.full((1, 1, 2), None, dtype=object))
    >>> spillover_plot(res).axes.shape
    (1, 1)
    """
    n = len(result.sensing)
    fig, grid = axes_grid(ax, (1, n), (5.5 * n, 4.2))
    for s, a in enumerate(grid[0]):
        for d, name in enumerate(result.designs):
            values = result.max_real[d, s]
            line, = a.plot(result.plant_modes, values, "o-",
                           label=f"{name} (||k|| {result.gain_norm[d]:.3g})")
            modes = np.array(result.plant_modes)
            unstable = values >= 0
            diverged = ~result.stable[d, s] & ~unstable
            a.plot(modes[unstable], values[unstable], "x", ms=10, color="r")
            a.plot(modes[diverged], values[diverged], "s", ms=11, mfc="none", color="k")
        a.axhline(0, color="k", lw=0.8)
        a.set_yscale("symlog", linthresh=1.0)
        a.set_xticks(result.plant_modes)
        a.set_xlabel("plant's modes per link (the design has 2)")
        a.set_ylabel("largest real part of the loop over theta2 (1/s)")
        a.set_title(f"deflections sensed: {result.sensing[s]}", fontsize=10)
        a.grid(True, alpha=0.3)
    grid[0, -1].legend(fontsize=7)
    fig.suptitle("Spillover: designs on two modes per link, plants with more (red x: "
                 "unstable at rest; black square: stable at rest, the run diverged)")
    fig.tight_layout()
    return control_plot(grid, fig)


MISMATCH_CASES = {
    "nominal": {},
    "payload 0.5 kg, unknown": {"plant": {"payload_mass": 0.5}},
    "payload 0.5 kg, known": {"plant": {"payload_mass": 0.5}, "design": {"payload_mass": 0.5}},
    "3 modes per link": {"plant_modes": 3},
}
"""The plants of `model_mismatch`, by name: ``plant`` changes the plant's parameters,
``design`` the controller's (its gains redesigned there), ``plant_modes`` the plant's
modes per link (the controller keeps two)."""


@dataclass
class MismatchResult:
    """Each controller on each plant of `MISMATCH_CASES` (or the caller's).

    Attributes
    ----------
    controllers : list of str
    cases : list of str
    metrics : dict
        (controller, case) -> `run_metrics` of the run, or {} when it diverged.
    errors : dict
        (controller, case) -> the `SimulationDiverged` message, or None.
    gain_norm : dict
        (controller, case) -> ||k||_2 of the fast gain the controller was designed with
        (0 without a fast loop).
    """

    controllers: list
    cases: list
    metrics: dict
    errors: dict
    gain_norm: dict = None

    def value(self, name, controller, case, reduce=max):
        """A metric of one run reduced over its two joints/links (nan if it diverged)."""
        m = self.metrics[(controller, case)]
        return float(reduce(m[name])) if m else float("nan")

    def rows(self):
        """One dict per run, for tables and JSON."""
        return [{"controller": c, "case": k, "metrics": self.metrics[(c, k)],
                 "error": self.errors[(c, k)],
                 "fast_gain_norm": (self.gain_norm or {}).get((c, k))}
                for c in self.controllers for k in self.cases]

    def plot(self, ax=None):
        """Draw with `mismatch_plot`."""
        return mismatch_plot(self, ax=ax)


def _mismatch_run(params, controller, case, T):
    with blas_held():
        design = TLFM(params.replace(**case.get("design", {})))
        plant = TLFM(params.replace(**case.get("plant", {})), case.get("plant_modes", 2))
        gains = design_gains(design, controller)
    norm = 0.0 if gains.k is None else float(np.linalg.norm(gains.k, 2))
    try:
        response = simulate(controller, T=T, arm=design, gains=gains, plant=plant)
    except SimulationDiverged as error:
        return {}, str(error), norm
    return run_metrics(response, plant.params), None, norm


def model_mismatch(params=None, controllers=None, cases=None, *, T=10.0, executor=None,
                   progress=None):
    """Controllers in the paper's scenario on plants they do (not) know.

    Each controller is designed on its case's design model (the nominal arm unless the
    case says ``design``) and run on the case's plant.

    Parameters
    ----------
    params : TLFMParams, optional
        The nominal arm.
    controllers : sequence of str, optional
        Default every controller of `tlfmctl.registry.CONTROLLERS`.
    cases : dict, optional
        Name to case, as `MISMATCH_CASES` (the default).
    T : float
    executor : concurrent.futures.Executor, optional
    progress : bool or callable, optional
        A progress bar (`tlfmctl.workers.Progress`): None shows one for a study that
        runs more than a few seconds (a bar in a terminal or notebook, lines in a log);
        False none; a callable gets the lines.

    Returns
    -------
    MismatchResult

    Examples
    --------
    >>> res = model_mismatch(controllers=["rigid_only"], cases={"3 modes": {"plant_modes": 3}},
    ...                      T=0.2)
    >>> res.errors
    {('rigid_only', '3 modes'): None}
    """
    from ..registry import CONTROLLERS

    params = TLFMParams() if params is None else params
    check_instance("params", params, TLFMParams)
    controllers = list(CONTROLLERS) if controllers is None else list(controllers)
    for c in controllers:
        controller_spec(c)
    cases = dict(MISMATCH_CASES if cases is None else cases)
    for name, case in cases.items():
        unknown = set(case) - {"plant", "design", "plant_modes"}
        if not isinstance(case, dict) or unknown:
            raise ValueError(f"cases[{name!r}] must be a dict with keys 'plant', 'design', "
                             f"'plant_modes', got {case!r}")
    T = check_positive("T", T, "s")
    keys = [(c, k) for c in controllers for k in cases]
    results = run_jobs(_mismatch_run, [(params, c, cases[k], T) for c, k in keys], executor,
                       progress=progress, desc="model_mismatch")
    return MismatchResult(controllers=controllers, cases=list(cases),
                          metrics={key: r[0] for key, r in zip(keys, results)},
                          errors={key: r[1] for key, r in zip(keys, results)},
                          gain_norm={key: r[2] for key, r in zip(keys, results)})


def mismatch_plot(result, ax=None):
    """Tip vibration and tracking error after 2 s, per controller and case (log bars;
    a diverged run is marked above its group).

    Parameters
    ----------
    result : MismatchResult
    ax : array of two matplotlib.axes.Axes, optional

    Returns
    -------
    control.ControlPlot
        ``axes`` has shape (1, 2).

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> res = MismatchResult(["a"], ["nominal"], {("a", "nominal"): {}},
    ...                      {("a", "nominal"): "diverged"})
    >>> mismatch_plot(res).axes.shape
    (1, 2)
    """
    fig, grid = axes_grid(ax, (1, 2), (13, 4.5))
    width = 0.8 / max(len(result.cases), 1)
    x = np.arange(len(result.controllers))
    panels = (("max_abs_tip_deflection_after_2s_m", 1e3, "worse tip after 2 s (mm)"),
              ("max_abs_error_after_2s_rad", 1.0, "worse joint error after 2 s (rad)"))
    for a, (name, scale, label) in zip(grid[0], panels):
        for j, case in enumerate(result.cases):
            values = np.array([result.value(name, c, case) * scale
                               for c in result.controllers])
            a.bar(x + (j - (len(result.cases) - 1) / 2) * width,
                  np.where(np.isfinite(values), values, 0.0), width, label=case,
                  color=f"C{j}")
            for i in np.nonzero(~np.isfinite(values))[0]:
                a.annotate("diverged", (x[i] + (j - (len(result.cases) - 1) / 2) * width, 0),
                           xycoords=("data", "axes fraction"), xytext=(0, 4),
                           textcoords="offset points", rotation=90, fontsize=7,
                           color=f"C{j}", ha="center")
        if any(b.get_height() > 0 for b in a.patches):
            a.set_yscale("log")
        a.set_xticks(x)
        a.set_xticklabels(result.controllers, rotation=15)
        a.set_ylabel(label)
        a.grid(True, axis="y", which="both", alpha=0.3)
    grid[0, 0].legend(fontsize=7)
    fig.suptitle("Each controller on plants it knows and does not know")
    fig.tight_layout()
    return control_plot(grid, fig)
