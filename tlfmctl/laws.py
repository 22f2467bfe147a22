"""The digital state-feedback laws of `CONTROLLERS` as array kernels over a batch axis:
`DigitalLawBatch`, B members each with its own design model and gains.

One kernel serves every digital run: the batched engine (`tlfmctl.engine`) runs `law`
over B members; `tlfmctl.closedloop.create_digital_controller`'s IO system steps
`law_one`, the same operations in the same order on one member's rows (state feedback,
and the law on a Kalman filter's estimates); `tlfmctl.export` writes it as C. So a member
of a batch is its single run (bit for bit on the machines measured; the tests hold it to
1e-9 relative and a Monte Carlo draw's chaotic metrics exactly). A controller whose slow
or fast law has no kernel (a block registered by a user) runs on its IO blocks
(`has_kernel`). The continuous loop's IO blocks (`tlfmctl.controllers`) compute the same
equations on floats, one state at a time; tests/test_digital.py holds the two together at
a sample.
"""

from __future__ import annotations

import copy
import math

import numpy as np

from .estimation import Estimator
from .params import check_bool, check_positive, check_real
from .perturbation import epsilon, scaled_stiffness
from .registry import Gains, controller_spec
from .stepping import arms_of_one_count

__all__ = ["RATE_FILTER", "DigitalLawBatch", "OutputFeedbackBatch", "check_output_delay",
           "has_kernel", "member_matvec"]


RATE_FILTER = 20.0
"""Corner (Hz) of the first-order low-pass on the joint rates of a digital design. Why a
filter: the elbow drive's torque acts on an instantaneous inertia of only 6.8e-5 kg m^2
(1 / (N^-1)_22 at rest: its reaction is taken up by link 1's tip rotation), so an
unfiltered rate gain above about 2 x 6.8e-5 / T = 0.07 N m s/rad on joint 2 makes the
sampled loop unstable at T = 2 ms. Why 20 Hz, not the 40 Hz of Quanser's lab controller:
with 40 Hz the largest stable reaching rate at 2 ms is about 5 1/s, which leaves joint 2
0.1 rad off the paper's reference after 2 s (docs/model.md, "Digital control")."""


def _slow_kind(spec, gains):
    """How a controller's slow law enters the kernel: "sliding" (eq. 34), "reaching"
    (Gao's reaching law) or "computed_torque"; a user's block has no kernel."""
    if spec.slow_kernel == "sliding":
        return "sliding" if gains.reaching is None else "reaching"
    if spec.slow_kernel == "computed_torque":
        return "computed_torque"
    raise ValueError(f"controller {spec.name!r} has a slow law the batched engine has no "
                     "kernel for (a registered block of one's own): run it with simulate()")


class DigitalLawBatch:
    """The digital state-feedback law of a controller of `CONTROLLERS` for B members, as
    one array kernel: `tlfmctl.closedloop.digital_controller`'s law (state feedback),
    member b with its own design model and gains.

    Per member: s = e' + lambda e on the rates the law sees (filtered or not), plus
    lambda_I z with the gains' integral action (`tlfmctl.registry.Gains.integral`; z the
    sum of T e over the past samples, the law's own state),
    tau_s = M_s (theta_d'' - G_1 e' - G_2 e - a(s)) + h_s + D_1 theta' - r(s) with
    (G_1, G_2, a, r) = (lambda, 0, 0, rho tanh(s / phi)) for eq. (34),
    (lambda, 0, q s + eps sat(s / boundary), 0) for the digital reaching law
    ((lambda, lambda_I, ...) with integral action) and
    (k_d, k_p, 0, 0) for computed torque; tau_f = k_1 delta-bar - k x_f measured
    (`tlfmctl.controllers.fast_controller_system`), zero without a fast loop.

    Parameters
    ----------
    designs : TLFM or sequence of TLFM
        The design models (one for all, or one per member; one mode count).
    gains : Gains or sequence of Gains
        One for all or one per member, all digital designs or all continuous ones.
    controller : str
        A name of `CONTROLLERS`.
    sample_time : float
    phi : float
        Boundary layer of eq. (34)'s tanh.
    delay : bool
        Each sample's torque applied one sample late.
    rate_filter : float or False, optional
        As in `digital_controller` (default `RATE_FILTER` for digital gains).
    size : int, optional
        B, when both designs and gains are one for all.
    remodel : bool
        Run digital gains on another design model than their own on purpose; without
        it that is a ValueError (`tlfmctl.registry.Gains.check_model`).
    resample : bool
        Run digital gains at another sample time than their own on purpose; without it
        that is a ValueError (`tlfmctl.registry.Gains.check_sample_time`).
    """

    def __init__(self, designs, gains, controller="composite", sample_time=0.002, *,
                 phi=1.0, delay=False, rate_filter=None, size=None, remodel=False,
                 resample=False):
        spec = controller_spec(controller)
        remodel = check_bool("remodel", remodel)
        resample = check_bool("resample", resample)
        designs = arms_of_one_count("designs", designs)
        gains = tuple(gains) if isinstance(gains, (list, tuple)) else (gains,)
        for i, g in enumerate(gains):
            if not isinstance(g, Gains):
                raise ValueError(f"gains[{i}] must be a Gains (from design_gains), got "
                                 f"{type(g).__name__}")
        counts = {len(designs), len(gains), 1 if size is None else int(size)} - {1}
        if len(counts) > 1:
            raise ValueError(f"designs ({len(designs)}), gains ({len(gains)}) and size "
                             f"({size}) must agree on the number of members (or be one)")
        b = counts.pop() if counts else 1
        self.size = b
        self.sample_time = ts = check_positive("sample_time", sample_time, "s")
        self.delay = check_bool("delay", delay)
        if not np.isfinite(phi) or phi <= 0:
            raise ValueError(f"phi must be positive and finite, got {phi!r}")
        for g in gains:
            g.check_sample_time(ts, resample)
        for i in range(b):
            gains[i % len(gains)].check_model(designs[i % len(designs)], remodel)
        digital = {g.sample_time is not None for g in gains}
        if len(digital) > 1:
            raise ValueError("gains mix digital and continuous designs: the rate filter "
                             "would differ between members")
        if rate_filter is None:
            rate_filter = RATE_FILTER if digital.pop() else False
        if rate_filter is not False:
            rate_filter = check_real("rate_filter", rate_filter)
            if rate_filter <= 0:
                raise ValueError(f"rate_filter must be a positive corner (Hz) or False, "
                                 f"got {rate_filter!r}")
        self.filtered = rate_filter is not False
        self._a = math.exp(-2 * math.pi * rate_filter * ts) if self.filtered else 0.0
        designs = designs * b if len(designs) == 1 else designs
        gains = gains * b if len(gains) == 1 else gains
        self.designs = designs
        n = self.n_dof = designs[0].n_dof
        m = self.n_flex = n - 2
        kinds = {_slow_kind(spec, g) for g in gains}
        if len(kinds) > 1:
            raise ValueError(f"gains mix slow laws {sorted(kinds)}")
        self.kind = kinds.pop()
        integral = {g.integral is not None for g in gains}
        if len(integral) > 1:
            raise ValueError("gains mix designs with and without integral action: the "
                             "law's states would differ between members")
        self.integral = integral.pop()
        if self.integral and self.kind != "reaching":
            raise ValueError(f"integral action is part of the digital reaching law; these "
                             f"gains have the {self.kind!r} slow law")
        terms = {}
        rows = [{**_slow_rows(self.kind, g),
                 **_fast_rows(spec, g, i, arm, (2, 2 * m), terms)}
                for i, (arm, g) in enumerate(zip(designs, gains))]
        for name in ("lam", "lam_i", "g1", "g2", "rho", "k1", "kmeas", "n0", "p", "t", "d1",
                     "ks"):
            setattr(self, f"_{name}", np.stack([r[name] for r in rows]))
        for name in ("rate", "eps", "boundary"):
            setattr(self, f"_{name}", np.array([r[name] for r in rows])[:, None])
        self._phi = float(phi)
        self.n_memory = (2 if self.filtered else 0) + (2 if self.integral else 0)
        self.n_states = self.n_memory + (8 if self.delay else 0)
        self._set_one()

    _MEMBER_ROWS = ("lam", "lam_i", "g1", "g2", "rho", "k1", "kmeas", "n0", "p", "t", "d1",
                    "ks", "rate", "eps", "boundary")
    """The law's per-member rows (attributes with a leading underscore)."""

    def _set_one(self):
        """Member 0's rows, for law_one; k1 None where the member has no fast gain (kmeas
        is k rescaled: zero exactly when k is)."""
        self._one = {name: getattr(self, f"_{name}")[0] for name in self._MEMBER_ROWS}
        if not np.any(self._one["kmeas"]):
            self._one["k1"] = None

    def take(self, members):
        """The law of `members` (indices, repeats allowed) of this batch: the same rows,
        indexed, not designed again (what the batched continuous engine runs as members
        finish, and for the rows of its Jacobians).

        Examples
        --------
        >>> from tlfmctl import TLFM, design_gains
        >>> law = DigitalLawBatch(TLFM(), design_gains(TLFM()), size=3)
        >>> law.take([2, 2, 0]).size
        3
        """
        members = np.asarray(members, dtype=np.intp).reshape(-1)
        new = copy.copy(self)
        for name in self._MEMBER_ROWS:   # C order, as numpy's matmul then takes one path
            setattr(new, f"_{name}", np.ascontiguousarray(getattr(self, f"_{name}")[members]))
        new.designs = tuple(self.designs[i] for i in members)
        new.size = members.size
        new._set_one()
        return new

    def initial_state(self):
        """The law's states at t = 0: filtered rates, integral of the error and (with
        delay) last outputs, zero."""
        return np.zeros((self.size, self.n_states))

    def law(self, xm, theta, dtheta, x_fast, ref):
        """(next memory, [tau, tau_s, tau_f, s]) of every member: xm the law's memory
        (B, `n_memory`: the filter states, then the integral states; None without
        either), theta and dtheta (B, 2), x_fast = [eta; eta'] in the design model's
        modes (B, 2 m), ref the reference (theta_d, theta_d', theta_d'') each (2,) or
        (B, 2). The next memory is (B, `n_memory`): the rates seen and z + T e."""
        nf = 2 if self.filtered else 0
        r = self._a * xm[:, :2] + (1 - self._a) * dtheta if self.filtered else dtheta
        e = theta - ref[0]
        de = r - ref[1]
        s = de + member_matvec(self._lam, e)
        if self.integral:
            z = xm[:, nf:nf + 2]
            s = s + member_matvec(self._lam_i, z)
        c, sn = np.cos(theta[:, 1:2, None]), np.sin(theta[:, 1:2])
        cols = self._n0 + c * self._p
        a, bb = r[:, 0:1], r[:, 1:2]
        h = sn * member_matvec(self._t, np.concatenate([a * a, a * bb, a * bb, bb * bb], axis=1))
        wanted = ref[2] - member_matvec(self._g1, de) - member_matvec(self._g2, e)
        wanted = wanted - (self._rate * s + self._eps * np.clip(s / self._boundary, -1, 1))
        tau_s = member_matvec(cols[:, :2], wanted) + h[:, :2] + self._d1 * r
        tau_s = tau_s - self._rho * np.tanh(s / self._phi)
        inner = _solve2(cols[:, :2], self._d1 * r + h[:, :2] - tau_s)
        dbar = (member_matvec(cols[:, 2:], inner) - h[:, 2:]) / self._ks
        tau_f = member_matvec(self._k1, dbar) - member_matvec(self._kmeas, x_fast)
        return (self._memory(r, z + self.sample_time * e if self.integral else None, 1),
                np.concatenate([tau_s + tau_f, tau_s, tau_f, s], axis=1))

    def _memory(self, r, z, axis):
        """The next memory from the rates seen `r` (kept with a filter) and the next
        integral `z` (None without): one array, no copy for the filter alone."""
        if z is None:
            return r if self.filtered else r[..., :0]
        return np.concatenate([r, z], axis=axis) if self.filtered else z

    def memory_one(self, xm, theta, dtheta, ref):
        """The next memory of `law_one` alone (the filtered rates, z + T e), for the
        controller system's update: the same operations as `law_one`'s."""
        r = self._a * xm[:2] + (1 - self._a) * dtheta if self.filtered else dtheta
        if not self.integral:
            return self._memory(r, None, 0)
        nf = 2 if self.filtered else 0
        return self._memory(r, xm[nf:nf + 2] + self.sample_time * (theta - ref[0]), 0)

    def law_one(self, xm, theta, dtheta, x_fast, ref):
        """`law` of a batch of one, on 1-D arrays (xm (`n_memory`,) or None, theta,
        dtheta (2,), x_fast (2 m,), ref three (2,)): the same operations in the same
        order on the member's rows, less the terms that are zero for its kind (exactly
        zero: the sums are unchanged), without the batch axis's reshapes, which would
        make a single run's law twice as slow. `create_digital_controller` steps it; the
        tests hold a batch's members to their single runs (bit for bit where measured).
        The delay, a state of the controller, is the caller's (`step` holds it for a
        batch)."""
        if self.size != 1:
            raise ValueError(f"law_one is the law of a batch of one; this batch has "
                             f"{self.size} members: use law")
        one = self._one
        nf = 2 if self.filtered else 0
        r = self._a * xm[:2] + (1 - self._a) * dtheta if self.filtered else dtheta
        e = theta - ref[0]
        de = r - ref[1]
        s = de + one["lam"] @ e
        if self.integral:
            z = xm[nf:nf + 2]
            s = s + one["lam_i"] @ z
        theta2 = float(theta[1])
        cols = one["n0"] + math.cos(theta2) * one["p"]
        a, bb = float(r[0]), float(r[1])
        h = math.sin(theta2) * (one["t"] @ np.array([a * a, a * bb, a * bb, bb * bb]))
        wanted = ref[2] - one["g1"] @ de
        if self.kind == "computed_torque" or self.integral:
            wanted = wanted - one["g2"] @ e
        if self.kind == "reaching":
            wanted = wanted - (one["rate"] * s + one["eps"] * np.minimum(np.maximum(
                s / one["boundary"], -1), 1))
        tau_s = cols[:2] @ wanted + h[:2] + one["d1"] * r
        if self.kind == "sliding":
            tau_s = tau_s - one["rho"] * np.tanh(s / self._phi)
        if one["k1"] is None:
            tau_f = np.zeros(2)
        else:
            m, v = cols[:2], one["d1"] * r + h[:2] - tau_s
            det = m[0, 0] * m[1, 1] - m[0, 1] * m[1, 0]
            inner = np.array([m[1, 1] * v[0] - m[0, 1] * v[1],
                              m[0, 0] * v[1] - m[1, 0] * v[0]]) / det
            dbar = (cols[2:] @ inner - h[2:]) / one["ks"]
            tau_f = one["k1"] @ dbar - one["kmeas"] @ x_fast
        return (self._memory(r, z + self.sample_time * e if self.integral else None, 0),
                np.concatenate([tau_s + tau_f, tau_s, tau_f, s]))

    def step(self, xc, theta, dtheta, x_fast, ref):
        """(outputs at this sample, next states), as the controller system's output and
        update functions."""
        nm = self.n_memory
        memory, out = self.law(xc[:, :nm] if nm else None, theta, dtheta, x_fast, ref)
        parts = [memory] if nm else []
        if self.delay:
            parts.append(out)
            out = xc[:, -8:]
        return out, (np.concatenate(parts, axis=1) if parts else xc)


def _slow_rows(kind, g):
    """One member's slow-law numbers for `DigitalLawBatch`: lambda, lambda_I (zero
    without integral action), G_1, G_2, rho and the reaching law's (q, eps, boundary)."""
    eye = np.eye(2)

    def square(v):
        return np.asarray(v, dtype=float) * (eye if np.ndim(v) == 0 else 1)

    lam = square(g.lam)
    if kind == "computed_torque":
        g1 = (np.asarray(g.kd, dtype=float) * np.ones((2, 2)) if np.ndim(g.kd)
              else g.kd * eye)
        g2 = (np.asarray(g.kp, dtype=float) * np.ones((2, 2)) if np.ndim(g.kp)
              else g.kp * eye)
        lam_i = np.zeros((2, 2))
    else:
        lam_i = np.zeros((2, 2)) if g.integral is None else square(g.integral)
        g1, g2 = lam, lam_i
    q, e, bd = g.reaching if kind == "reaching" else (0.0, 0.0, 1.0)
    return {"lam": lam, "lam_i": lam_i, "g1": g1, "g2": g2,
            "rho": np.broadcast_to(g.rho, (2,)) if kind == "sliding" else np.zeros(2),
            "rate": q, "eps": e, "boundary": bd}


def _fast_rows(spec, g, i, arm, shape, terms):
    """One member's fast-law numbers and model terms for `DigitalLawBatch`: k_1 and the
    measured k rescaled, M's columns (N_0, P), the bias tensor, D_1 and the scaled
    stiffness; each design model's terms computed once (`terms`, by identity)."""
    fast = spec.fast_block is not None
    if fast and spec.fast_kernel != "state_feedback":
        raise ValueError(f"controller {spec.name!r} has a fast law the batched "
                         "engine has no kernel for: run it with simulate()")
    if fast and g.k is None:
        raise ValueError(f"gains[{i}] has no fast gain (k is None) for {spec.name!r}")
    k = np.zeros(shape) if not fast else np.asarray(getattr(g.k, "gain", g.k), float)
    if k.shape != shape:
        raise ValueError(f"gains[{i}] has a fast gain of shape {k.shape}; the design "
                         f"model has n_modes={arm.n_modes} (shape {shape})")
    if id(arm) not in terms:      # each design model's terms once
        n = arm.n_dof
        cols, pm, _ = arm.mass_matrix_terms()
        terms[id(arm)] = (epsilon(arm), cols[:, :2], pm[:, :2],
                          arm.rest_bias_tensor()[:, :2, :2].reshape(n, 4),
                          np.diag(arm.damping_matrix)[:2], np.diag(scaled_stiffness(arm)))
    ep, n0, p, t, d1, ks = terms[id(arm)]
    m = shape[1] // 2
    return {"k1": k[:, :m], "kmeas": np.hstack([k[:, :m] / ep, k[:, m:] / np.sqrt(ep)]),
            "n0": n0, "p": p, "t": t, "d1": d1, "ks": ks}


def check_output_delay(delay):
    """The ValueError of a computation delay asked of an output-feedback controller (its
    estimator would need the delayed torque too), else nothing."""
    if delay:
        raise ValueError("delay=True is for state feedback; an output-feedback "
                         "controller's estimator would need the delayed torque too")


class OutputFeedbackBatch:
    """The output-feedback law of ``digital_controller(..., feedback="output")`` for B
    members: each member's Kalman filter (`tlfmctl.estimation.Estimator`, scheduled in
    the encoder's theta2) corrects its prediction with the member's readings
    y = [theta_enc, defl], `law` (a `DigitalLawBatch` without delay) acts on the
    corrected estimates, the filter's input-disturbance estimate is subtracted, the
    torque is clipped to the design model's torque limits and the filter predicts the
    next sample from it. The same operations in the same order as the single
    controller's (`Estimator.correct` and `predict`, `DigitalLawBatch.law_one`), over
    the batch axis: a member is its single run (bit for bit where measured; the tests
    hold it to 1e-9 relative).

    Parameters
    ----------
    law : DigitalLawBatch
        The state-feedback law (``delay=False``), B members.
    estimators : Estimator or sequence of Estimator
        One for all members or one per member, each designed on its member's design
        model at the law's sample time, all on one schedule (the same grid size).

    Examples
    --------
    >>> from tlfmctl import TLFM
    >>> from tlfmctl.closedloop import design_gains
    >>> from tlfmctl.estimation import design_estimator
    >>> arm = TLFM()
    >>> gains = design_gains(arm, "rigid_only", sample_time=0.002)
    >>> law = DigitalLawBatch(arm, gains, "rigid_only", size=3)
    >>> batch = OutputFeedbackBatch(law, design_estimator(arm, grid=1))
    >>> batch.initial_state(np.zeros((3, 4))).shape, batch.n_outputs
    ((3, 18), 24)
    """

    reads_sensors = True
    """The engine reads each member's plant through its sensors for it."""

    def __init__(self, law, estimators):
        if not isinstance(law, DigitalLawBatch):
            raise ValueError(f"law must be a DigitalLawBatch, got {type(law).__name__}")
        check_output_delay(law.delay)
        ests = (tuple(estimators) if isinstance(estimators, (list, tuple))
                else (estimators,))
        for i, e in enumerate(ests):
            if not isinstance(e, Estimator):
                raise ValueError(f"estimators[{i}] must be an Estimator, got "
                                 f"{type(e).__name__}")
        if len(ests) not in (1, law.size):
            raise ValueError(f"estimators must be one for all or one per member "
                             f"({law.size}), got {len(ests)}")
        grids = {len(e.theta2) for e in ests}
        if len(grids) > 1 or len({e.nstates for e in ests}) > 1:
            raise ValueError("estimators must share one schedule (grid size) and state "
                             "size")
        for i, e in enumerate(ests):
            e.check_fits(law.designs[i if len(ests) > 1 else 0], law.sample_time,
                         f"estimators[{i}]", "its member's design model", "the law's")
        self.law, self.estimators, self.size = law, ests, law.size
        self.sample_time, self.designs, self.n_flex = law.sample_time, law.designs, law.n_flex
        self.nx = ests[0].nstates
        self.n_states = self.nx + law.n_states
        self.n_outputs = 8 + self.nx
        self.disturbance = ests[0].disturbance
        if any(e.disturbance != self.disturbance for e in ests):
            raise ValueError("estimators must all estimate the disturbance, or none")
        self.state_labels = list(ests[0].state_labels)
        labels = [f"{g}[{i}]" for g in ("s", "tau_s", "tau_f") for i in range(2)]
        self.record = ((6, 7, 2, 3, 4, 5, *range(8, 8 + self.nx)),
                       labels + self.state_labels)
        self._member = np.arange(law.size) if len(ests) > 1 else np.zeros(law.size, int)
        self._a = np.stack([e.a for e in ests])
        self._b = np.stack([e.b for e in ests])
        self._m = np.stack([e.m for e in ests])
        self._c = np.stack([e.c for e in ests])[self._member]
        self._grid0 = np.array([e.theta2[0] for e in ests])[self._member]
        self._points = len(ests[0].theta2)
        self._limit = np.array([d.params.torque_limit for d in law.designs], dtype=float)

    def initial_state(self, y):
        """The states at t = 0 from the first readings y (B, 4): each filter's
        `Estimator.initial_state`, the law's (filtered rates, integral) zero."""
        y = np.asarray(y, dtype=float)
        x = np.zeros((self.size, self.n_states))
        for i, e in enumerate(self._member):
            x[i, :self.nx] = self.estimators[e].initial_state(y[i])
        return x

    def _matrices(self, theta2):
        """(A, B, M) of every member at its theta2 (B,): `Estimator.matrices`."""
        e = self._member
        if self._points == 1:
            return self._a[e, 0], self._b[e, 0], self._m[e, 0]
        turn = 2 * math.pi
        x = (theta2 - self._grid0) % turn
        step = turn / self._points
        i = np.minimum((x / step).astype(int), self._points - 1)
        j = (i + 1) % self._points
        w = x / step - i
        wa = w[:, None, None]
        return ((1 - wa) * self._a[e, i] + wa * self._a[e, j],
                (1 - wa) * self._b[e, i] + wa * self._b[e, j],
                (1 - wa) * self._m[e, i] + wa * self._m[e, j])

    def step(self, xc, y, ref, t=None):
        """(outputs [tau, tau_s, tau_f, s, x(k|k)] (B, `n_outputs`), next states) from
        the states xc (B, `n_states`), the readings y (B, 4) and the reference (`t`, the
        sample's time, is not needed)."""
        nx, n = self.nx, self.designs[0].n_dof
        a, b, m = self._matrices(y[:, 1])
        prior = xc[:, :nx]
        post = prior + member_matvec(m, y - member_matvec(self._c, prior))
        x_fast = np.concatenate([post[:, 2:n], post[:, n + 2:2 * n]], axis=1)
        nm = self.law.n_memory
        xm = xc[:, nx:nx + nm] if nm else None
        memory, out = self.law.law(xm, post[:, 0:2], post[:, n:n + 2], x_fast, ref)
        if self.disturbance:          # cancel the torque the model leaves out
            out[:, :2] -= post[:, -2:]
        out[:, :2] = np.clip(out[:, :2], -self._limit, self._limit)
        parts = [member_matvec(a, post) + member_matvec(b, out[:, :2])]
        if nm:
            parts.append(memory)
        return np.concatenate([out, post], axis=1), np.concatenate(parts, axis=1)


def member_matvec(a, v):
    """a[b] @ v[b] for every member b: a (B, r, c), v (B, c) -> (B, r)."""
    return (a @ v[..., None])[..., 0]


def _solve2(m, v):
    """A 2 x 2 solve by Cramer's rule (as `tlfmctl.perturbation.SlowTerms` does) over
    members: m (B, 2, 2), v (B, 2)."""
    det = m[:, 0, 0] * m[:, 1, 1] - m[:, 0, 1] * m[:, 1, 0]
    return np.stack([m[:, 1, 1] * v[:, 0] - m[:, 0, 1] * v[:, 1],
                     m[:, 0, 0] * v[:, 1] - m[:, 1, 0] * v[:, 0]], axis=1) / det[:, None]


def has_kernel(spec):
    """Whether `DigitalLawBatch` has a kernel for controller spec `spec`: a slow law of
    eq. (34), the reaching law or computed torque, and no fast law or the state feedback
    of eq. (37).

    Examples
    --------
    >>> from tlfmctl.registry import controller_spec
    >>> has_kernel(controller_spec("composite"))
    True
    """
    return spec.slow_kernel in ("sliding", "computed_torque") and (
        spec.fast_block is None or spec.fast_kernel == "state_feedback")
