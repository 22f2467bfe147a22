"""One ordered pass through an interconnection: the only place that reads python-control's
internals.

python-control's `InterconnectedSystem` finds the signals of an interconnection by
re-evaluating every block until the inputs stop changing, up to n_blocks + 1 passes per
right-hand-side call. `OrderedInterconnect` evaluates each block once, in dependency order,
which gives the same signals whenever the stateless blocks form an acyclic graph and the
blocks with states have no direct feedthrough. To do that it reads the attributes
python-control keeps on an interconnection (``syslist``, ``connect_map``, ``input_map``,
the offsets) and overrides its private ``_compute_static_io`` and ``_rhs``. Those are
not public API: pyproject.toml pins the python-control versions this is tested against,
`check_internals` says loudly when they move, and `OrderedInterconnect.from_interconnect`
compares the ordered pass with python-control's own before it returns.

It knows nothing of arms or controllers; `tlfmctl.closedloop` uses it.
"""

from __future__ import annotations

import inspect

import control as ct
import numpy as np

__all__ = ["OrderedInterconnect", "NonFiniteSignal", "check_internals", "TESTED_CONTROL"]

TESTED_CONTROL = ("0.10.2",)
"""python-control versions whose interconnection internals this module is tested against;
pyproject.toml pins ``control>=0.10.2,<0.11`` (0.10.1 lacks `disk_margins`, and a 0.11
may move the internals)."""

_ATTRIBUTES = ("syslist", "connect_map", "input_map", "input_offset", "output_offset",
               "state_offset")


class NonFiniteSignal(RuntimeError):
    """A block of an interconnection produced NaN or infinity.

    Attributes
    ----------
    block : str
        The block's name.
    time : float
    """

    def __init__(self, message, block, time):
        super().__init__(message)
        self.block = block
        self.time = time

    def __reduce__(self):
        # rebuilt from all three arguments when it crosses a process boundary
        return type(self), (str(self), self.block, self.time)


def check_internals(system=None):
    """Check that python-control keeps the internals `OrderedInterconnect` reads.

    Parameters
    ----------
    system : control.InterconnectedSystem, optional
        An interconnection to check; default a two-block one built here.

    Raises
    ------
    RuntimeError
        Naming what moved, and the installed python-control version.

    Examples
    --------
    >>> check_internals()
    """
    if system is None:
        a = ct.nlsys(lambda t, x, u, p: -x + u, None, inputs="u", states="x", outputs="x",
                     name="a")
        b = ct.nlsys(None, lambda t, x, u, p: 2 * u, inputs="x", outputs="u", name="b")
        system = ct.interconnect([a, b], connections=[["a.u", "b.u"], ["b.x", "a.x"]],
                                 inplist=[], outlist=["a.x"])
    where = f"python-control {ct.__version__} (tested: {', '.join(TESTED_CONTROL)})"
    missing = [name for name in _ATTRIBUTES if not hasattr(system, name)]
    if missing:
        raise RuntimeError(f"{where}: InterconnectedSystem no longer has {missing}; "
                           "tlfmctl.interconnect.OrderedInterconnect must be updated")
    for name in ("_compute_static_io", "_rhs"):
        method = getattr(ct.InterconnectedSystem, name, None)
        if method is None or list(inspect.signature(method).parameters) != ["self", "t", "x",
                                                                             "u"]:
            raise RuntimeError(f"{where}: InterconnectedSystem.{name}(t, x, u) moved; "
                               "tlfmctl.interconnect.OrderedInterconnect must be updated")
    for sub in system.syslist:
        if not callable(getattr(sub, "_out", None)):
            raise RuntimeError(f"{where}: subsystem {sub.name!r} has no _out(t, x, u)")
    n_in, n_out = system.connect_map.shape
    if system.input_map.shape[0] != n_in or len(system.input_offset) != len(system.syslist):
        raise RuntimeError(f"{where}: the shapes of connect_map / input_map / offsets "
                           "changed meaning")


class OrderedInterconnect(ct.InterconnectedSystem):
    """An `InterconnectedSystem` that resolves its static signals in one ordered pass.

    Everything else (names, maps, `input_output_response`, `linearize`) is
    python-control's own. A block output that is NaN or infinite raises
    `NonFiniteSignal` naming the block, where python-control's fixed-point iteration
    would report an algebraic loop.

    Build it with `from_interconnect`, which checks the schedule against
    python-control's own solution.
    """

    @classmethod
    def from_interconnect(cls, system, strictly_proper, check_points=3, seed=0):
        """Wrap an interconnection built by `control.interconnect`.

        Parameters
        ----------
        system : control.InterconnectedSystem
        strictly_proper : iterable of str
            Names of blocks whose outputs do not depend on their current inputs.
        check_points : int
            Random (t, x) at which the ordered pass must equal python-control's.
        seed : int

        Returns
        -------
        OrderedInterconnect

        Raises
        ------
        ValueError
            If the static blocks form an algebraic loop, or the ordered pass disagrees
            with python-control's (a block declared strictly proper that is not).

        Examples
        --------
        >>> a = ct.nlsys(lambda t, x, u, p: -x + u, None, inputs="u", states="x",
        ...              outputs="x", name="a")
        >>> b = ct.nlsys(None, lambda t, x, u, p: 2 * u, inputs="x", outputs="u", name="b")
        >>> sys = ct.interconnect([a, b], connections=[["a.u", "b.u"], ["b.x", "a.x"]],
        ...                       inplist=[], outlist=["a.x"])
        >>> fast = OrderedInterconnect.from_interconnect(sys, ["a"])
        >>> float(fast._rhs(0.0, np.array([1.0]), np.zeros(0))[0])
        1.0
        """
        if not isinstance(system, ct.InterconnectedSystem):
            raise ValueError(f"system must be a control.InterconnectedSystem, got "
                             f"{type(system).__name__}")
        check_internals(system)
        new = cls.__new__(cls)
        new.__dict__.update(system.__dict__)
        new._schedule(set(strictly_proper))
        rng = np.random.default_rng(seed)
        for _ in range(check_points):
            t = float(rng.uniform(0, 1))
            x = 0.01 * rng.normal(size=new.nstates)
            u = rng.normal(size=new.ninputs)
            try:
                ours = new._compute_static_io(t, x, u)
            except NonFiniteSignal:
                continue  # a block undefined at this point: nothing to compare there
            theirs = ct.InterconnectedSystem._compute_static_io(new, t, x, u)
            for a, b in zip(ours, theirs):
                if not np.allclose(a, b, rtol=1e-12, atol=1e-12):
                    raise ValueError("ordered evaluation differs from python-control's: a "
                                     "block declared strictly proper has feedthrough")
            if not np.array_equal(new._rhs(t, x, u), ct.InterconnectedSystem._rhs(new, t, x, u)):
                raise ValueError("the ordered right-hand side differs from python-control's "
                                 "assembly of the same signals")
        return new

    def _schedule(self, strictly_proper):
        n_out = self.connect_map.shape[1]
        spans = []
        for j, sub in enumerate(self.syslist):
            spans.append((self.input_offset[j], sub.ninputs, self.output_offset[j],
                          sub.noutputs, self.state_offset[j], sub.nstates))
        depends = []
        for j, sub in enumerate(self.syslist):
            i0, ni = spans[j][:2]
            used = np.any(self.connect_map[i0:i0 + ni] != 0, axis=0)
            depends.append(set() if sub.name in strictly_proper else {
                k for k, sp in enumerate(spans) if used[sp[2]:sp[2] + sp[3]].any()})
        order, done = [], set()
        while len(order) < len(spans):
            ready = [j for j in range(len(spans)) if j not in done and depends[j] <= done]
            if not ready:
                loop = [self.syslist[j].name for j in range(len(spans)) if j not in done]
                raise ValueError(f"algebraic loop among blocks {loop}")
            order += ready
            done |= set(ready)
        self._plan = [self._feed(self.syslist[j], spans[j]) for j in order]
        self._dynamic = [(self.syslist[j], slice(x0, x0 + nx), slice(i0, i0 + ni))
                         for j, (i0, ni, _, _, x0, nx) in enumerate(spans) if nx]
        self._n_out = n_out
        self._external = bool(np.any(self.input_map))

    def _rhs(self, t, x, u):
        # python-control's own, with the blocks that have states listed once
        x = np.asarray(x, dtype=float).reshape(-1)
        ulist, _ = self._compute_static_io(t, x, np.asarray(u, dtype=float).reshape(-1))
        xdot = np.empty(self.nstates)
        for sub, states, inputs in self._dynamic:
            xdot[states] = sub._rhs(t, x[states], ulist[inputs])
        return xdot

    def _feed(self, sub, span):
        """How a block's inputs are gathered: by index when each input is one output
        with unit gain (the usual case), else by the connection matrix rows."""
        i0, ni, o0, no, x0, nx = span
        rows = self.connect_map[i0:i0 + ni]
        external = self.input_map[i0:i0 + ni]
        simple = (not np.any(external) and np.all(np.count_nonzero(rows, axis=1) == 1)
                  and np.all(rows[rows != 0] == 1))
        gather = np.argmax(rows != 0, axis=1) if simple else None
        return sub, slice(o0, o0 + no), slice(x0, x0 + nx), gather, rows, external

    def _compute_static_io(self, t, x, u):
        y = np.zeros(self._n_out + self.connect_map.shape[0])
        outputs = y[:self._n_out]
        for sub, out, states, gather, rows, external in self._plan:
            if gather is not None:
                u_sub = outputs[gather]
            else:
                u_sub = rows @ outputs
                if self._external:
                    u_sub = u_sub + external @ u
            y[out] = sub._out(t, x[states], u_sub)
        # one sum screens every signal for NaN and inf; only a hit looks for the block
        if not np.isfinite(outputs.sum()):
            self._raise_non_finite(t, outputs)
        ulist = self.connect_map @ outputs
        if self._external:
            ulist = ulist + self.input_map @ u
        y[self._n_out:] = ulist
        return ulist, y

    def _raise_non_finite(self, t, outputs):
        for sub, out, *_ in self._plan:
            values = outputs[out]
            if not np.all(np.isfinite(values)):
                bad = [sub.output_labels[i] for i in np.nonzero(~np.isfinite(values))[0]]
                raise NonFiniteSignal(f"block {sub.name!r} produced a non-finite "
                                      f"{', '.join(bad)} at t = {t:.6g} s", sub.name, float(t))
