"""Monte-Carlo robustness of a design over random arms (`monte_carlo`), continuous or
digital."""

from __future__ import annotations

import dataclasses
import warnings
from dataclasses import dataclass

import numpy as np

from .._plotting import axes_grid, control_plot
from ..closedloop import (BATCH_MIN, SimulationDiverged, continuous_runs, design_gains,
                          linearize_loop, linearize_sampled_loop, simulate)
from ..engine import member_estimators, sampled_runs
from ..laws import check_output_delay, has_kernel
from ..model import TLFM
from ..modes import MAX_MODES
from ..params import (TLFMParams, check_bool, check_count, check_instance, check_positive,
                      check_real)
from ..registry import controller_spec
from ..sensors import Sensors
from ..workers import blas_held
from .jobs import check_executor, run_jobs
from .metrics import PAPER_TIP_CLAIMS, run_metrics
from .sweeps import check_controller_model


MONTE_CARLO_RANGES = {"payload_mass": (0.05, 0.5), "payload_inertia": (1e-5, 1e-4),
                      "rigidity_scale_1": (0.8, 1.2), "rigidity_scale_2": (0.8, 1.2),
                      "elbow_mass_scale": (0.9, 1.1), "modal_damping": (0.005, 0.05),
                      "modes_1": (2, 4), "modes_2": (2, 4)}
"""Default ranges of a Monte-Carlo plant, each drawn uniformly and independently: payload
mass (kg) and rotary inertia (kg m^2; the rig's is 3.25e-5), a factor on each link's
flexural rigidity EI, a factor on the elbow drive's mass, the modal damping ratio
(0.005-0.05: lightly to well damped steel strips, docs/model.md) and the plant's modes on
each link (integers, both ends included)."""


_MODE_KEYS = ("modes_1", "modes_2")


_UNITS = {"payload_mass": "kg", "payload_inertia": "kg m^2", "rigidity_scale_1": "x EI_1",
          "rigidity_scale_2": "x EI_2", "elbow_mass_scale": "x m_h2", "modal_damping": "-",
          "modes_1": "modes", "modes_2": "modes"}


def monte_carlo_plant(params, draw):
    """The plant of one Monte-Carlo draw: `params` changed as `draw` says.

    Parameters
    ----------
    params : TLFMParams
        The nominal arm.
    draw : dict
        Keys of `MONTE_CARLO_RANGES` (missing keys keep the nominal value; modes
        default to 2).

    Returns
    -------
    TLFM

    Examples
    --------
    >>> monte_carlo_plant(TLFMParams(), {"payload_mass": 0.5, "modes_1": 3})
    TLFM(n_modes=(3, 2), n_dof=7)
    """
    check_instance("params", params, TLFMParams)
    unknown = sorted(set(draw) - set(MONTE_CARLO_RANGES))
    if unknown:
        raise ValueError(f"draw has unknown keys {unknown}; known: {sorted(MONTE_CARLO_RANGES)}")
    ei = params.flexural_rigidity
    p = params.replace(
        payload_mass=draw.get("payload_mass", params.payload_mass),
        payload_inertia=draw.get("payload_inertia", params.payload_inertia),
        flexural_rigidity=(draw.get("rigidity_scale_1", 1.0) * ei[0],
                           draw.get("rigidity_scale_2", 1.0) * ei[1]),
        elbow_mass=draw.get("elbow_mass_scale", 1.0) * params.elbow_mass,
        modal_damping=draw.get("modal_damping", params.modal_damping))
    return TLFM(p, tuple(int(draw.get(k, 2)) for k in _MODE_KEYS))


@dataclass
class MonteCarloResult:
    """Metrics of a nominal controller on random plants, one row per draw.

    Attributes
    ----------
    draws : list of dict
        The drawn plant of each draw (keys of `MONTE_CARLO_RANGES`); `plant(i)` builds it.
    metrics : list of dict
        `run_metrics` of each draw's run (empty dict for a run that diverged).
    diverged : list of str or None
        The `SimulationDiverged` message of each draw (or the worker's error), or None.
    max_real : ndarray
        Largest real part (1/s) of the whole loop linearised at rest at the paper's final
        configuration (pi/4, pi/6), per draw (nan where it could not be computed).
    controller : str
    seed : int
    params : TLFMParams
        The nominal arm.
    n_modes : tuple of int
        The design model's modes per link.
    gains : Gains
        The nominal gains, kept for every draw.
    controller_model : str
        What the controller knew (`CONTROLLER_MODELS`).
    sample_time : float or None
        The digital controller's sample time (s), None for the continuous loop.
    delay : bool
        Digital runs with one sample of computation delay.
    sensors : Sensors or None
        Output feedback: the sensors the draws read through (draw i with
        `draw_sensors` (i), its own seed); None for state feedback.
    T : float or None
        Each run's length (s).
    saturate : bool or "current"
        The runs' saturation (`simulate`'s).
    methods : list of str or None
        Continuous: the integrator of each draw's run, ``simulate``'s `method` that gives
        it bit for bit ("RODAS4": the batched continuous engine; "Radau"); None digital.
    """

    draws: list
    metrics: list
    diverged: list
    controller: str
    seed: int
    max_real: np.ndarray = None
    params: TLFMParams = None
    n_modes: tuple = (2, 2)
    gains: object = None
    controller_model: str = "nominal"
    sample_time: float = None
    delay: bool = False
    sensors: object = None
    T: float = None
    saturate: object = False
    methods: list = None

    def column(self, name, index):
        """One metric of one joint/link over the draws (NaN where the run diverged)."""
        return np.array([m[name][index] if m else np.nan for m in self.metrics])

    def plant(self, i):
        """The plant of draw `i` (a `TLFM`): ``simulate(..., plant=result.plant(i))`` is
        the draw's run."""
        return monte_carlo_plant(self.params, self.draws[i])

    def draw_sensors(self, i):
        """The sensors draw `i` read through (output feedback; None for state feedback):
        ``simulate(..., plant=result.plant(i), sensors=result.draw_sensors(i))`` is the
        draw's run."""
        return None if self.sensors is None else draw_sensors(self.sensors, i)

    @property
    def stable(self):
        """Per draw: the run did not diverge and the linearised loop is stable."""
        ran = np.array([d is None for d in self.diverged])
        return ran & (np.asarray(self.max_real) < 0)

    @property
    def stable_fraction(self):
        """Fraction of the draws that are `stable`."""
        return float(np.mean(self.stable))

    def worst(self, name="max_abs_tip_deflection_after_2s_m"):
        """Index of the worst draw: an unstable one if any (the largest max_real), else
        the one with the largest `name` over both joints/links."""
        if not np.all(self.stable):
            score = np.where(self.stable, -np.inf, np.nan_to_num(self.max_real, nan=np.inf))
            return int(np.argmax(score))
        return int(np.argmax(np.maximum(self.column(name, 0), self.column(name, 1))))

    def correlations(self, name="max_abs_tip_deflection_after_2s_m"):
        """Spearman rank correlation, over the stable draws, between each drawn parameter
        and the worse joint/link of metric `name` (nan for a parameter held fixed or too
        few draws): which parameter the metric follows.

        Returns
        -------
        dict of str to float
        """
        from scipy.stats import spearmanr

        keep = self.stable
        y = np.maximum(self.column(name, 0), self.column(name, 1))[keep]
        out = {}
        for key in (self.draws[0] if self.draws else {}):
            x = np.array([d[key] for d in self.draws], dtype=float)[keep]
            out[key] = (float(spearmanr(x, y).statistic)
                        if y.size > 2 and np.ptp(x) > 0 and np.ptp(y) > 0 else float("nan"))
        return out

    def summary(self):
        """Distribution of each metric over the stable draws: per metric and joint/link,
        (median, 5th percentile, 95th percentile, max). Rows of (metric, index, median,
        p5, p95, max)."""
        keep = self.stable
        rows = []
        names = next((list(m) for m in self.metrics if m), [])
        for name in names:
            if name == "torque_limit_Nm":
                continue
            for i in range(2):
                v = self.column(name, i)[keep]
                v = v[np.isfinite(v)]
                if v.size:
                    rows.append((name, i, float(np.median(v)), float(np.percentile(v, 5)),
                                 float(np.percentile(v, 95)), float(v.max())))
        return rows

    def plot(self, ax=None):
        """Draw with `monte_carlo_plot`."""
        return monte_carlo_plot(self, ax=ax)


def _draw_arms(params, n_modes, draws, controller_model):
    """(the plants, the controllers' design models) of Monte Carlo draws: the nominal arm
    for all, or each plant's own parameters (``controller_model="plant"``)."""
    plants = [monte_carlo_plant(params, draw) for draw in draws]
    nominal = TLFM(params, n_modes)
    return plants, [nominal if controller_model == "nominal" else TLFM(p.params, n_modes)
                    for p in plants]


def _rest_max_real(design, gains, controller, plant):
    """The largest real part (1/s) of the continuous loop linearised at rest at the final
    configuration, NaN where the numerics of the draw fail."""
    try:
        lin = linearize_loop(design, gains, (np.pi / 4, np.pi / 6), controller=controller,
                             plant=plant)
        return float(lin.poles().real.max())
    except np.linalg.LinAlgError:   # numerics of this draw; a ValueError is a bug
        return float("nan")


def _monte_carlo_draw(params, n_modes, draw, gains, controller, T, controller_model,
                      saturate=False):
    with blas_held():
        (plant,), (design,) = _draw_arms(params, n_modes, [draw], controller_model)
        max_real = _rest_max_real(design, gains, controller, plant)
    try:
        response = simulate(controller, T=T, arm=design, gains=gains, plant=plant,
                            saturate=saturate)
    except SimulationDiverged as error:
        return {}, str(error), max_real
    return run_metrics(response, plant.params), None, max_real


def _continuous_chunk(params, n_modes, draws, gains, controller, T, controller_model,
                      saturate, method):
    """Continuous draws of one mode count, one batch of the batched continuous engine
    (`tlfmctl.closedloop.continuous_runs`, `method` "RODAS4") or Radau's runs one at a
    time ("Radau"): (metrics, diverged, max_real, method) per draw, as
    `_monte_carlo_draw` gives them with the method that ran them."""
    with blas_held():
        plants, designs = _draw_arms(params, n_modes, draws, controller_model)
        rates = [_rest_max_real(d, gains, controller, p) for d, p in zip(designs, plants)]
        runs, method = continuous_runs(designs, plants, gains, controller, T=T,
                                       saturate=saturate, method=method)
    return [({}, str(run), rate, method) if isinstance(run, SimulationDiverged)
            else (run_metrics(run, plant.params), None, rate, method)
            for run, plant, rate in zip(runs, plants, rates)]


def draw_sensors(sensors, i):
    """The sensors of Monte Carlo draw `i`: `sensors` with the seed ``sensors.seed + i``
    (each draw its own noise, the same whichever executor runs it)."""
    return dataclasses.replace(sensors, seed=int(sensors.seed) + int(i))


def _monte_carlo_chunk(params, n_modes, draws, gains, controller, T, controller_model,
                       sample_time, delay, chunk, sensors=None, saturate=False):
    """The digital draws of one chunk through the batched engine: (metrics, diverged,
    max_real) per draw, as `_monte_carlo_draw` gives them; with `sensors` (one per draw)
    on the rig's readings (output feedback)."""
    with blas_held():
        plants, designs = _draw_arms(params, n_modes, draws, controller_model)
        remodel = controller_model != "nominal"   # the nominal gains on each plant's model
        estimators = ([None] * len(plants) if sensors is None
                      else member_estimators(designs, sensors, sample_time))
        loop = dict(controller=controller, sample_time=sample_time, delay=delay,
                    remodel=remodel, feedback="state" if sensors is None else "output")
        rates = []
        for design, plant, estimator in zip(designs, plants, estimators):
            try:
                lin = linearize_sampled_loop(design, gains, (np.pi / 4, np.pi / 6),
                                             plant=plant, estimator=estimator, **loop)
                rates.append(float(np.log(np.abs(lin.poles()).max()) / sample_time))
            except np.linalg.LinAlgError:   # numerics of this draw; a ValueError is a bug
                rates.append(float("nan"))
        runs = sampled_runs(controller, plants, arm=designs, gains=gains,
                            sample_time=sample_time, T=T, delay=delay, chunk=chunk,
                            keep_states=False, remodel=remodel, sensors=sensors,
                            saturate=saturate)
    return [({}, str(run), rate) if isinstance(run, SimulationDiverged)
            else (run_metrics(run, plant.params), None, rate)
            for run, plant, rate in zip(runs, plants, rates)]


def _monte_carlo_bounds(ranges):
    bounds = dict(MONTE_CARLO_RANGES)
    for key, value in (ranges or {}).items():
        if key == "stiffness_scale":   # 0.1's one factor on both rigidities
            warnings.warn("ranges['stiffness_scale'] is deprecated: use 'rigidity_scale_1' "
                          "and 'rigidity_scale_2' (each link's EI is drawn on its own)",
                          DeprecationWarning, stacklevel=3)
            for k in ("rigidity_scale_1", "rigidity_scale_2"):
                bounds.update(_monte_carlo_bounds({k: value}))
            continue
        if key not in bounds:
            raise ValueError(f"ranges has unknown key {key!r}; known: {sorted(bounds)}")
        try:
            low, high = (check_real(f"ranges[{key!r}]", v) for v in value)
        except (TypeError, ValueError):
            raise ValueError(f"ranges[{key!r}] must be finite (low, high), got "
                             f"{value!r}") from None
        if low > high:
            raise ValueError(f"ranges[{key!r}] must have low <= high, got {value!r}")
        if key in _MODE_KEYS and not (low == int(low) and high == int(high)
                                      and 1 <= low and high <= MAX_MODES):
            raise ValueError(f"ranges[{key!r}] must be whole mode counts in [1, "
                             f"{MAX_MODES}], got {value!r}")
        bounds[key] = (low, high)
    return {k: bounds[k] for k in MONTE_CARLO_RANGES}


def monte_carlo(n_draws=16, *, seed=0, ranges=None, controller="composite", T=10.0,
                params=None, n_modes=2, gains=None, executor=None,
                controller_model="nominal", sample_time=None, delay=False, chunk=64,
                progress=None, feedback="state", sensors=None, saturate=False):
    """Robustness of a controller designed on the nominal arm, over random plants.

    The controller is designed once on the nominal arm (`params`, `n_modes`) and kept:
    its gains and its model terms (M_s, h_s, delta-bar) are the nominal arm's, and it is
    fed each plant's deflections in its own modes (`tlfmctl.closedloop.closed_loop`).
    Each draw is a plant it does not know (`monte_carlo_plant`: payload mass and inertia,
    each link's EI, the elbow mass, the modal damping and the plant's mode count, drawn
    uniformly within `ranges`), run in the paper's scenario and linearised at rest at
    the final configuration. Draw i is exactly ``simulate(controller, T=T,
    arm=TLFM(params, n_modes), gains=result.gains, plant=result.plant(i),
    method=result.methods[i])``: the draws of a plant mode count drawn
    `tlfmctl.closedloop.BATCH_MIN` times or more run through the batched continuous
    engine (`tlfmctl.closedloop.continuous_batch_response`, method "RODAS4", a member the
    same bit for bit in any batch), which solves the loop as Radau does, to the same
    tolerances; the others, and a controller without an array kernel, through Radau one
    at a time, as ``simulate`` runs them. All draws come from one seeded generator
    in the caller, so the numbers are the same whichever executor runs the draws.

    Parameters
    ----------
    n_draws : int
    seed : int
    ranges : dict, optional
        Keys of `MONTE_CARLO_RANGES` to (low, high); missing keys keep the defaults;
        (x, x) holds a parameter at x.
    controller : str
        One of `tlfmctl.closedloop.CONTROLLERS`.
    T : float
        Length of each run (s).
    params : TLFMParams, optional
        The nominal arm.
    n_modes : int or tuple
        Modes per link of the design model.
    gains : Gains, optional
        Default: designed on the nominal arm.
    executor : concurrent.futures.Executor, optional
        Serial when None; a `ProcessPoolExecutor`, or a Dask client's
        ``client.get_executor()``, runs draws in parallel.
    progress : bool or callable, optional
        A progress bar (`tlfmctl.workers.Progress`): None shows one for a study that
        runs more than a few seconds (a bar in a terminal or notebook, lines in a log);
        False none; a callable gets the lines.
    controller_model : {"nominal", "plant"}
        ``"plant"`` builds each draw's controller on the drawn parameters (the gains stay
        nominal): the optimistic reading of 0.1, for comparison (`CONTROLLER_MODELS`).
    sample_time : float, optional
        Run the controller digitally at this sample time (s), the rig's question: draw i
        is then ``simulate(..., sample_time=sample_time, delay=delay)`` (default gains:
        the digital design), run by the batched engine (`tlfmctl.engine.sampled_runs`)
        `chunk` draws at a time, and ``max_real`` is log(max abs(z)) / T of the sampled loop
        linearised at rest (`linearize_sampled_loop`: negative when it is stable).
    delay : bool
        With `sample_time`: one sample of computation delay.
    chunk : int
        Draws per batch (continuous: of one plant mode count), and per job given to
        `executor` (the same numbers whatever runs them).
    feedback : {"state", "output"}
        With `sample_time`: ``"output"`` runs the controller on the rig's readings
        through its Kalman filter (``digital_controller(feedback="output")``), draw i
        reading its plant through `sensors` with its own seed (`draw_sensors`: the seed
        plus i): ``simulate(..., sample_time=sample_time,
        sensors=result.draw_sensors(i))``; ``max_real`` is then the observer-based
        sampled loop's (the filter `simulate` designs).
    sensors : Sensors, optional
        With ``feedback="output"``: default `tlfmctl.sensors.Sensors` () (the rig's).
    saturate : bool or "current"
        As in `simulate`: each plant's torque limits, or (digital) its drives' current
        limits; default none.

    Returns
    -------
    MonteCarloResult

    Examples
    --------
    >>> mc = monte_carlo(2, T=0.2, seed=1)
    >>> len(mc.metrics), mc.diverged, mc.stable_fraction
    (2, [None, None], 1.0)
    """
    check_count("n_draws", n_draws)
    controller_spec(controller)
    check_controller_model(controller_model)
    T = check_positive("T", T, "s")
    check_executor(executor)
    bounds = _monte_carlo_bounds(ranges)
    params = TLFMParams() if params is None else params
    check_instance("params", params, TLFMParams)
    if sample_time is not None:
        sample_time = check_positive("sample_time", sample_time, "s")
    elif check_bool("delay", delay):
        raise ValueError("delay=True needs sample_time=: a continuous loop has no samples")
    check_count("chunk", chunk)
    if saturate != "current":
        saturate = check_bool("saturate", saturate)
    elif sample_time is None:
        raise ValueError("saturate='current' runs the drives of a digital loop and needs "
                         "sample_time=")
    if feedback not in ("state", "output"):
        raise ValueError(f"feedback must be 'state' or 'output', got {feedback!r}")
    if feedback == "state" and sensors is not None:
        raise ValueError("sensors= is what an output-feedback controller reads: give "
                         "feedback='output' too")
    if feedback == "output":
        if sample_time is None:
            raise ValueError("feedback='output' needs sample_time=: the rig's sensors are "
                             "read at samples")
        check_output_delay(delay)
        sensors = Sensors() if sensors is None else sensors
        check_instance("sensors", sensors, Sensors)
    design = TLFM(params, n_modes)
    if gains is None:
        gains = design_gains(design, controller, sample_time=sample_time)
    for key, c in zip(_MODE_KEYS, design.n_modes):
        if bounds[key][0] < c:
            raise ValueError(f"ranges[{key!r}] = {bounds[key]} allows plants with fewer modes "
                             f"than the design model's {c} on that link: start it at {c} or "
                             f"more")
    draws = _monte_carlo_draws(n_draws, seed, bounds)
    if sample_time is None and not has_kernel(controller_spec(controller)):
        jobs = [(params, design.n_modes, draw, gains, controller, T, controller_model,
                 saturate) for draw in draws]
        # a draw whose worker fails (not a diverged run: a crash, a lost worker) is
        # reported in its place; the finished draws are kept
        results = [_failed_draw(r) if isinstance(r, Exception) else r
                   for r in run_jobs(_monte_carlo_draw, jobs, executor, keep_errors=True,
                                       progress=progress, desc="monte_carlo")]
    elif sample_time is None:
        # the draws of each plant mode count in batches of at most `chunk`, a batch a job,
        # all batched if the mode count was drawn BATCH_MIN times or more, else Radau's
        # (a member is its own run in any batch: the numbers do not depend on the batches)
        groups = {}
        for i, draw in enumerate(draws):
            groups.setdefault((draw["modes_1"], draw["modes_2"]), []).append(i)
        parts = [(g[j:j + chunk], "RODAS4" if len(g) >= BATCH_MIN else "Radau")
                 for g in groups.values() for j in range(0, len(g), chunk)]
        jobs = [(params, design.n_modes, [draws[i] for i in part], gains, controller, T,
                 controller_model, saturate, method) for part, method in parts]
        parts = [part for part, _ in parts]
        results = [None] * len(draws)
        for part, rows in zip(parts, run_jobs(_continuous_chunk, jobs, executor,
                                                keep_errors=True, progress=progress,
                                                desc="monte_carlo",
                                                sizes=[len(p) for p in parts])):
            if isinstance(rows, Exception):
                rows = [_failed_draw(rows)] * len(part)
            for i, row in zip(part, rows):
                results[i] = row
    else:
        jobs = [(params, design.n_modes, draws[i:i + chunk], gains, controller, T,
                 controller_model, sample_time, delay, chunk,
                 None if sensors is None else [draw_sensors(sensors, j) for j in
                                               range(i, min(i + chunk, len(draws)))],
                 saturate)
                for i in range(0, len(draws), chunk)]
        results = []
        for job, rows in zip(jobs, run_jobs(_monte_carlo_chunk, jobs, executor,
                                              keep_errors=True, progress=progress,
                                              desc="monte_carlo",
                                              sizes=[len(j[2]) for j in jobs])):
            if isinstance(rows, Exception):
                rows = [_failed_draw(rows)] * len(job[2])
            results.extend(rows)
    methods = [r[3] if len(r) > 3 else ("Radau" if sample_time is None else None)
               for r in results]
    return MonteCarloResult(draws=draws, metrics=[r[0] for r in results],
                            diverged=[r[1] for r in results], controller=controller,
                            methods=methods,
                            seed=seed, max_real=np.array([r[2] for r in results]),
                            params=params, n_modes=design.n_modes, gains=gains,
                            controller_model=controller_model, sample_time=sample_time,
                            delay=bool(delay), sensors=sensors, T=T, saturate=saturate)


def _monte_carlo_draws(n_draws, seed, bounds):
    """The draws of `monte_carlo`, from one generator seeded with `seed`: per draw, each
    key of `bounds` drawn uniformly (the mode counts as integers, both ends included)."""
    rng = np.random.default_rng(seed)
    draws = []
    for _ in range(int(n_draws)):
        draw = {}
        for key, (low, high) in bounds.items():
            draw[key] = (int(rng.integers(int(low), int(high) + 1)) if key in _MODE_KEYS
                         else float(rng.uniform(low, high)))
        draws.append(draw)
    return draws


def _failed_draw(error):
    """The row of a draw whose job raised: a crash or a lost worker is recorded in its
    place; a ValueError or TypeError (an option the draws share, wrong for all of them)
    is raised, not recorded once per draw (issue 20)."""
    if isinstance(error, (ValueError, TypeError)):
        raise error
    return {}, f"the draw failed: {type(error).__name__}: {error}", float("nan")


def monte_carlo_plot(result, ax=None):
    """The Monte-Carlo study at a glance: distributions on top, the drawn parameters below.

    Row 1: histograms of the tip deflection after 2 s (both links, mm, against the
    paper's claims), the joint error after 2 s (rad) and the peak torque after 20 ms as a
    fraction of the rig's limit. Rows 2-3: the worse link's tip deflection after 2 s
    against each drawn parameter; unstable or diverged draws are red crosses at the top.

    Parameters
    ----------
    result : MonteCarloResult
    ax : array of matplotlib.axes.Axes, shape (3, 4), optional

    Returns
    -------
    control.ControlPlot
        ``axes`` has shape (3, 4).

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> monte_carlo_plot(monte_carlo(2, T=2.1, seed=3)).axes.shape
    (3, 4)
    """
    fig, axes = axes_grid(ax, (3, 4), (15, 10))
    tip_key = "max_abs_tip_deflection_after_2s_m"
    tips = 1e3 * np.vstack([result.column(tip_key, i) for i in range(2)])
    errors = np.vstack([result.column("max_abs_error_after_2s_rad", i) for i in range(2)])
    torque = np.vstack([result.column("max_abs_torque_after_20ms_Nm", i)
                        / result.column("torque_limit_Nm", i) for i in range(2)])
    stable = result.stable

    def hist(a, values, xlabel, claims=None, log=True):
        finite = values[np.isfinite(values) & (values > 0)] if log else values[
            np.isfinite(values)]
        if finite.size:
            low, high = finite.min(), finite.max() * 1.0001 + 1e-300
            bins = np.geomspace(low, high, 16) if log else np.linspace(low, high, 16)
            for i in range(2):
                v = values[i][stable]
                v = v[np.isfinite(v)]
                a.hist(v, bins=bins, alpha=0.6, label=f"{'link' if claims is not None else 'joint'} {i + 1}")
            if log:
                a.set_xscale("log")
        if claims is not None:
            for i, c in enumerate(claims):
                a.axvline(c, color=f"C{i}", ls="--", lw=1)
        a.set_xlabel(xlabel)
        a.set_ylabel("draws")
        a.legend(fontsize=7)

    hist(axes[0, 0], tips, "max |tip| after 2 s (mm); dashed: paper's claims",
         claims=[1e3 * c for c in PAPER_TIP_CLAIMS])
    hist(axes[0, 1], errors, "max |theta - theta_d| after 2 s (rad)")
    hist(axes[0, 2], torque, "peak |tau| after 20 ms / rig limit", log=False)
    axes[0, 2].axvline(1.0, color="r", ls="--", lw=1)
    summary = axes[0, 3]
    summary.axis("off")
    n = len(result.draws)
    lines = [f"{n} draws, controller {result.controller!r}",
             f"controller knows: the {result.controller_model} arm",
             f"stable: {int(np.sum(stable))} of {n} ({100 * result.stable_fraction:.0f} %)"]
    if n:
        w = result.worst()
        lines += ["", f"worst draw ({w}):"] + [
            f"  {k} = {v:.4g}" if isinstance(v, float) else f"  {k} = {v}"
            for k, v in result.draws[w].items()]
    summary.text(0.0, 1.0, "\n".join(lines), va="top", family="monospace", fontsize=8,
                 transform=summary.transAxes)
    worse = np.nanmax(tips, axis=0) if tips.size else tips
    top = np.nanmax(worse[stable]) * 1.5 if np.any(stable) else 1.0
    keys = list(result.draws[0]) if result.draws else []
    for a, key in zip(axes[1:].ravel(), keys):
        x = np.array([d[key] for d in result.draws], dtype=float)
        a.semilogy(x[stable], worse[stable], "o", ms=4, label="stable")
        if not np.all(stable):
            a.semilogy(x[~stable], np.full((~stable).sum(), top), "rx", ms=7,
                       label="unstable or diverged")
        a.set_xlabel(f"{key} ({_UNITS.get(key, '')})")
        a.set_ylabel("worse tip after 2 s (mm)")
        a.grid(True, which="both", alpha=0.3)
    for a in axes[1:].ravel()[len(keys):]:
        a.axis("off")
    if keys:
        axes[1, 0].legend(fontsize=7)
    fig.suptitle(f"Monte Carlo: a controller designed on the nominal arm on {n} plants it "
                 f"does not know (seed {result.seed})")
    fig.tight_layout()
    return control_plot(axes, fig)
