"""The frozen ``System``: a periodically forced (or autonomous) ODE in CasADi.

Every analysis in casgear (solvers, Poincaré sections, sweeps, Lyapunov
exponents, periodic orbits) works on a :class:`System`, never on gear
objects.  A gearbox, a single spur pair, the Duffing, Ueda or Lorenz systems
all run through the same code.

Conventions
-----------
* Time is dimensionless, ``tau``.  The *base period* ``T(p)`` (the mesh
  period of a gearbox, ``2 pi / Omega``) is a CasADi function of the
  parameters, so the period depends on the symbolic parameter ``omega``.
* The excitation is a vector ``s`` of signals that depend only on the
  *forcing phase* ``phi = tau / T(p)`` measured in base periods (cycles),
  e.g. the normalised mesh stiffness of every mesh and ``sin``/``cos`` of the
  static-transmission-error phase.  Because ``s`` depends on the phase only,
  the samples of ``s`` at the RK4 stage times of step ``k`` of a period are
  the same for every ``Omega``: solvers pre-sample them once, exactly (no
  interpolation in the hot loop, jumps of the TVMS land where they belong).
* The excitation repeats after ``excitation.period_cycles`` base periods
  (1 for a healthy gearbox, ``z_s`` with a chipped sun tooth).
* The right-hand side is ``rhs(tau, x, p, s) -> dx/dtau``.  A system may use
  ``tau`` directly (Ueda: ``cos(tau)``), the excitation ``s``, or both.

Symbolic excitation
-------------------
An ``evaluate`` callable may also offer ``casadi(phi, at=None)``: the same
signals as a CasADi SX column ``(ns, 1)`` of a symbolic scalar phase ``phi``
(cycles, any real value, wrapped over ``period_cycles``), C-infinity between
the breakpoints (:meth:`Excitation.breakpoints`).  At a breakpoint it is
*right-continuous* (the value of the piece that starts there; a phase less
than :data:`SNAP` = 1e-13 cycles below a breakpoint counts as on it, so that
the float phases ``breakpoints()`` returns select the piece that starts
there whatever their last-bit rounding).  ``at``
(optional, SX scalar) selects the smooth piece: the piece that contains
``at`` is evaluated at ``phi`` (continued analytically beyond its ends), so
an integrator that knows which interval it is in gets the one-sided limit
at both ends of it (e.g. ``at`` = the interval's midpoint).  Every floor,
comparison and wrap is taken from ``at``, only the smooth formulas see
``phi``.  :meth:`Excitation.function` wraps it as a cached
``casadi.Function``.  ``sample`` (the numeric path every RK4 table comes
from) is never changed by any of this.
"""
from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping, Sequence

import casadi as ca
import numpy as np

from casgear.errors import InputError
from casgear.model.switching import Switching, SwitchingHints

__all__ = ["Excitation", "TableExcitation", "Switching", "SwitchingHints", "System", "chebyshev_casadi",
           "wrap_phase", "SNAP"]


#: Snapping tolerance (cycles) of the symbolic piece selection: a selector phase
#: this close below a breakpoint counts as on it (so the float breakpoints that
#: ``breakpoints()`` returns select the piece that starts there, whatever their
#: last-bit rounding); a jump thus sits at most this far before its phase.
SNAP = 1e-13


def chebyshev_casadi(t, c) -> ca.SX:
    """``sum_k c_k T_k(t)`` by Clenshaw's recurrence (numerically stable for
    ``|t| <= 1`` and a little beyond), ``t`` symbolic, ``c`` numbers."""
    c = [float(v) for v in np.asarray(c, dtype=float).ravel()]
    if len(c) == 1:
        return ca.SX(c[0]) + 0 * t
    b1, b2 = ca.SX(0), ca.SX(0)
    t2 = 2 * t
    for ck in c[:0:-1]:
        b1, b2 = ck + t2 * b1 - b2, b1
    return c[0] + t * b1 - b2


def wrap_phase(phi, at, period: float):
    """``(A, Phi)``: the selector ``at`` wrapped into ``[0, period)`` and
    ``phi`` shifted by the same whole number of periods (so ``Phi`` is
    continuous where ``A`` wraps).  ``at=None`` uses ``phi`` for both."""
    sel = phi if at is None else at
    n = ca.floor((sel + SNAP) / period)
    A = sel - period * n
    return A, (A if at is None else phi - period * n)


@dataclass(frozen=True)
class Excitation:
    """Periodic excitation signals ``s(phi)`` of the forcing phase ``phi``.

    Parameters
    ----------
    names : tuple of str
        One name per signal.
    period_cycles : int
        The signals repeat after this many base periods.
    evaluate : callable
        ``evaluate(phi) -> ndarray (n_signals, len(phi))``: the exact signal
        values at the phases ``phi`` (in base cycles, any real value; the
        callable wraps periodically).  Must be picklable (solvers ship it to
        worker processes).
    table_points_per_cycle : int
        Resolution of :meth:`table`, the uniform samples that continuous-time
        solvers (CVODES) interpolate linearly.
    breakpoint_phases : tuple of float, optional
        Phases (cycles, in ``[0, period_cycles)``) where a signal jumps or
        changes its smooth piece (contact changes of a TVMS).  ``None``: ask
        ``evaluate.breakpoints()`` if the callable has that method, else the
        signals are smooth (or their breakpoints unknown); see
        :meth:`breakpoints`.
    """

    names: tuple[str, ...]
    period_cycles: int
    evaluate: Callable[[np.ndarray], np.ndarray]
    table_points_per_cycle: int = 1024
    breakpoint_phases: tuple[float, ...] | None = None

    def __post_init__(self):
        if self.breakpoint_phases is not None:  # hashable and immutable whatever was passed
            object.__setattr__(self, "breakpoint_phases",
                               tuple(float(v) for v in np.asarray(self.breakpoint_phases, dtype=float).ravel()))

    @property
    def n(self) -> int:
        return len(self.names)

    def sample(self, phi: np.ndarray) -> np.ndarray:
        """Exact values at phases ``phi`` (cycles); shape ``(n, len(phi))``."""
        phi = np.asarray(phi, dtype=float)
        out = np.asarray(self.evaluate(phi), dtype=float)
        if out.shape != (self.n, phi.size):
            raise ValueError(f"excitation returned shape {out.shape}, expected {(self.n, phi.size)}")
        return out

    def breakpoints(self) -> np.ndarray | None:
        """Phases where the signals jump or change their smooth piece.

        Returns
        -------
        ndarray or None
            Sorted, distinct phases (cycles) in ``[0, period_cycles)``, from
            :attr:`breakpoint_phases` if given, else from
            ``evaluate.breakpoints()`` if the callable has that method (e.g.
            :class:`casgear.model.planetary.PlanetaryExcitation`); ``None``
            for smooth signals (or unknown breakpoints).  Away from them
            every signal must be smooth; at a breakpoint ``sample`` may
            return either one-sided limit or neither (solvers that step onto
            it sample just inside the step instead).

        Raises
        ------
        ValueError
            A phase that is not finite or lies outside ``[0, period_cycles)``.
        """
        raw = self.breakpoint_phases
        if raw is None:
            fn = getattr(self.evaluate, "breakpoints", None)
            raw = fn() if callable(fn) else None
        if raw is None:
            return None
        b = np.unique(np.asarray(raw, dtype=float).ravel())
        if b.size and not (np.all(np.isfinite(b)) and b[0] >= 0.0 and b[-1] < self.period_cycles):
            raise ValueError(f"excitation breakpoints: phases in [{b.min():g}, {b.max():g}] (cycles); "
                             f"must be finite and in [0, {self.period_cycles}) (the excitation period)")
        return b

    def table(self, points_per_cycle: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Uniform samples over one excitation period, endpoint included.

        Returns ``(phi, values)`` with ``phi`` in cycles, shape ``(m + 1,)``
        and ``values`` shape ``(n, m + 1)``, ``m = period_cycles * points``.
        """
        ppc = points_per_cycle or self.table_points_per_cycle
        m = self.period_cycles * ppc
        phi = np.arange(m + 1) / ppc
        return phi, self.sample(phi)

    def digest(self) -> str:
        """Hash of the excitation's values (tables are inputs, not code, so
        this never keys compiled code; it keys results).  Computed once
        (the signals of an excitation do not change; every sweep's
        provenance asks for it)."""
        d = self.__dict__.get("_digest")
        if d is None:
            _, vals = self.table(64)
            d = hashlib.sha256(np.ascontiguousarray(vals).tobytes()).hexdigest()[:16]
            object.__setattr__(self, "_digest", d)
        return d

    def function(self, *, select: bool = False) -> ca.Function | None:
        """The signals as CasADi code: ``casadi.Function("excitation", [phi], [s])``
        (SX, ``phi`` scalar in cycles, ``s`` of shape ``(n, 1)``), built once
        from ``evaluate.casadi(phi)`` and cached.

        Parameters
        ----------
        select : bool
            ``True``: ``Function("excitation_at", [phi, at], [s])``, the smooth
            piece containing phase ``at`` evaluated at ``phi`` (one-sided
            limits for integrators that restart at breakpoints; module
            docstring, "Symbolic excitation").

        Returns
        -------
        casadi.Function or None
            ``None`` when ``evaluate`` has no ``casadi`` method (or it raises
            ``NotImplementedError``, e.g. a stiffness provider without a
            symbolic form).  C-infinity between :meth:`breakpoints`,
            right-continuous at them; agrees with :meth:`sample` up to the
            representation error stated by the evaluate class
            (docs/solvers.md, "Symbolic excitation").
        """
        cache = self.__dict__.get("_function_cache")
        if cache is None:
            cache = {}
            object.__setattr__(self, "_function_cache", cache)  # derived data on a frozen dataclass
        if select in cache:
            return cache[select]
        fn = getattr(self.evaluate, "casadi", None)
        out = None
        if callable(fn):
            phi = ca.SX.sym("phi")
            at = ca.SX.sym("at") if select else None
            try:
                s = fn(phi) if at is None else fn(phi, at)
            except NotImplementedError:
                s = None
            if s is not None:
                s = ca.SX(s)
                if s.shape != (self.n, 1):
                    raise ValueError(f"excitation.casadi returned shape {s.shape}, expected {(self.n, 1)}")
                ins, names = ([phi], ["phi"]) if at is None else ([phi, at], ["phi", "at"])
                out = ca.Function("excitation" if at is None else "excitation_at", ins, [s], names, ["s"])
        cache[select] = out
        return out

    def __getstate__(self):
        # the cached CasADi functions are derived data: never pickled (workers rebuild them)
        return {k: v for k, v in self.__dict__.items() if k != "_function_cache"}


class TableExcitation:
    """Picklable ``evaluate`` for signals given as periodic tables sampled
    uniformly over ``period_cycles`` (linear interpolation between samples).

    Parameters
    ----------
    values : ndarray (n_signals, m)
        Samples at ``phi = j * period_cycles / m``, ``j = 0..m-1``.
    period_cycles : int
    """

    def __init__(self, values: np.ndarray, period_cycles: int):
        self.values = np.atleast_2d(np.asarray(values, dtype=float))
        self.period_cycles = int(period_cycles)

    def __call__(self, phi: np.ndarray) -> np.ndarray:
        m = self.values.shape[1]
        u = np.mod(np.asarray(phi, dtype=float), self.period_cycles) * (m / self.period_cycles)
        i0 = np.floor(u).astype(int) % m
        w = u - np.floor(u)
        return self.values[:, i0] * (1 - w) + self.values[:, (i0 + 1) % m] * w

    def knots(self) -> np.ndarray:
        """Phases of the samples (cycles, ``[0, period_cycles)``): the
        interpolant is linear between them and has a kink at each.  They are
        deliberately not :meth:`Excitation.breakpoints` (the RK4 grids keep
        treating a table as smooth); a method that wants every smooth piece
        (collocation) asks for them."""
        m = self.values.shape[1]
        return np.arange(m) * (self.period_cycles / m)

    def casadi(self, phi, at=None) -> ca.SX:
        """The same linear interpolation as CasADi SX (see
        :meth:`Excitation.function`): exact up to rounding, C-infinity
        (linear) between consecutive samples, a kink at every sample (the
        samples are not published as breakpoints).

        Cost: one comparison and one multiply-add per sample and signal
        (SX has no indexed lookup), so meant for short tables; the piece is
        selected by ``at`` (default ``phi``).
        """
        m = self.values.shape[1]
        P = float(self.period_cycles)
        A, Phi = wrap_phase(phi, at, P)
        ua = A * (m / P)
        ia = ca.floor(ua)
        w = Phi * (m / P) - ia
        v0 = self.values
        dv = np.roll(self.values, -1, axis=1) - self.values
        rows = [ca.SX(0)] * v0.shape[0]
        for i in range(m):
            # the last piece also takes ia == m (A rounded up to P)
            sel = (ia >= m - 1) if i == m - 1 else (ia == i)
            for r in range(v0.shape[0]):
                rows[r] = rows[r] + ca.if_else(sel, float(v0[r, i]) + float(dv[r, i]) * w, 0)
        return ca.vertcat(*rows)


class _SwitchingField:
    """``System.switching``: the switching structure found in the rhs.

    A data descriptor used as the dataclass field's default: ``System(...,
    switching=obj)`` (or ``dataclasses.replace``) stores an explicit object,
    ``None`` (the default) means *detect*: the first read walks the rhs
    (:func:`casgear.model.switching.detect`, a few ms) and caches the
    result on the System; building a System costs nothing.  A detected
    object copied by ``dataclasses.replace`` is kept only if the rhs and the
    hints are the same objects (else it is detected again)."""

    _KEY = "_switching_given"

    def __get__(self, obj, owner=None):
        if obj is None:  # the dataclass asks for the default
            return None
        given = obj.__dict__.get(self._KEY)
        if given is not None:
            return given
        return obj.cached("switching", obj._detect_switching)

    def __set__(self, obj, value):
        obj.__dict__[self._KEY] = None if isinstance(value, _SwitchingField) else value


@dataclass(frozen=True)
class System:
    """A frozen ODE ``dx/dtau = rhs(tau, x, p, s(phi))`` with named states,
    parameters and outputs.

    Attributes
    ----------
    name : str
    states : tuple of str
        State names, in the order of ``x``.
    params : tuple of str
        Symbolic parameter names, in the order of ``p``.  Changing a value
        never rebuilds or recompiles anything.
    defaults : ndarray
        Default parameter vector.
    rhs : casadi.Function
        ``(tau[1], x[nx], p[np], s[ns]) -> xdot[nx]``.
    period : casadi.Function
        ``(p[np]) -> T[1]``: the base period in ``tau`` (the mesh period).
    excitation : Excitation or None
        ``None`` when ``rhs`` does not use ``s`` (``ns == 0``).
    outputs : casadi.Function or None
        ``(tau, x, p, s) -> y[ny]``, named by ``output_names``.
    output_names : tuple of str
    output_units : mapping of str to str
    meta : mapping
        Free metadata (model hash, scales used to convert back to SI, ...).
    """

    name: str
    states: tuple[str, ...]
    params: tuple[str, ...]
    defaults: np.ndarray
    rhs: ca.Function
    period: ca.Function
    excitation: Excitation | None = None
    outputs: ca.Function | None = None
    output_names: tuple[str, ...] = ()
    output_units: Mapping[str, str] = field(default_factory=dict)
    meta: Mapping[str, Any] = field(default_factory=dict)
    #: Allowed ranges ``name -> (lo, hi)`` (inclusive) checked by
    #: :meth:`p_vector` (and so by every verb); parameters not listed are
    #: only required to be finite.
    param_bounds: Mapping[str, tuple[float, float]] = field(default_factory=dict)
    #: Optional closed-form static state ``(p, s_mean) -> x`` (a CasADi
    #: Function or callable): a starting guess that
    #: :func:`casgear.solve.static_state` returns as is when it already meets
    #: its convergence test (the planetary model: every mesh on its drive
    #: flank).
    static_guess: Callable[..., Any] | None = None
    #: Optional energy terms ``(tau, x, p, s) -> (T, V, P_loads, P_error,
    #: P_dissipated)`` for energy-balance checks.
    energy: ca.Function | None = None
    #: The switching surfaces of ``rhs`` and its smooth branches
    #: (:class:`casgear.model.switching.Switching`, with the dead-zone view
    #: the orbit layer reads), found in the CasADi graph on first use; None
    #: for a smooth system (time-only non-smooth operations do not count).
    #: Leave it to the detector: an explicit object overrides it (tests).
    switching: Switching | None = field(default=_SwitchingField(), repr=False, compare=False)
    #: Names for the dead zones the detector finds (a builder's hint,
    #: :class:`casgear.model.switching.SwitchingHints`: e.g. the meshes).
    switching_hints: SwitchingHints | None = field(default=None, repr=False, compare=False)
    #: Per-object caches keyed by content (mapped functions, mean excitation);
    #: never compared, hashed, printed or pickled.
    _cache: dict = field(default_factory=dict, init=False, repr=False, compare=False, hash=False)

    def __post_init__(self):
        nx, npar, ns = len(self.states), len(self.params), self.n_exc
        want = [(1, 1), (nx, 1), (npar, 1), (ns, 1)]
        got = [self.rhs.size_in(i) for i in range(self.rhs.n_in())]
        if self.rhs.n_in() != 4 or [tuple(g) for g in got] != want:
            raise ValueError(f"System {self.name!r}: rhs must take (tau[1], x[{nx}], p[{npar}], s[{ns}]), got {got}")
        if tuple(self.rhs.size_out(0)) != (nx, 1):
            raise ValueError(f"System {self.name!r}: rhs must return x'[{nx}], got {self.rhs.size_out(0)}")
        if len(self.defaults) != npar:
            raise ValueError(f"System {self.name!r}: {len(self.defaults)} defaults for {npar} params")
        object.__setattr__(self, "defaults", np.asarray(self.defaults, dtype=float).copy())
        self.defaults.setflags(write=False)
        given = self.__dict__.get(_SwitchingField._KEY)
        if given is not None:
            origin = getattr(given, "origin", None)
            if origin is not None:  # a detected object: valid for the same rhs and hints only
                object.__setattr__(self, "switching", None)
                if origin[0] is self.rhs and origin[1] is self.switching_hints:
                    self._cache["switching"] = given
            else:
                given.check(self)
        if self.switching_hints is not None:
            h = self.switching_hints
            want = [(1, 1), (nx, 1), (npar, 1), (ns, 1)]
            if [tuple(h.deflection.size_in(i)) for i in range(4)] != want:
                raise ValueError(f"System {self.name!r}: switching_hints.deflection must take (tau, x, p, s) "
                                 f"of sizes {want}")

    def _detect_switching(self):
        from casgear.model.switching import detect

        s_ref = None
        if self.excitation is not None:  # a typical excitation value for the sample points
            pc = self.excitation.period_cycles
            s_ref = self.excitation.sample(np.arange(64 * pc) / 64.0).mean(axis=1)
        return detect(self.rhs, defaults=self.defaults, states=self.states, s_ref=s_ref,
                      hints=self.switching_hints, name=self.name)

    # --- pickling: drop the caches (workers rebuild what they need) ---------
    def __getstate__(self):
        state = dict(self.__dict__)
        state["_cache"] = {}
        return state

    def __setstate__(self, state):
        self.__dict__.update(state)
        self.__dict__["_cache"] = {}

    def cached(self, key: Any, make: Callable[[], Any]) -> Any:
        """``make()`` once per ``key`` for this object (e.g. a mapped CasADi
        function); the cache lives on the System, so it can never serve
        another System's value."""
        c = self._cache
        if key not in c:
            if len(c) > 256:
                c.clear()
            c[key] = make()
        return c[key]

    # --- sizes and names ---------------------------------------------------
    @property
    def label(self) -> str:
        """The name to show a user: the model's own ``meta["model_name"]``
        (``newgear-A``) for a gearbox built from a model file, not the
        identifier of its CasADi functions (``planetary_newgear_A_exact``);
        ``name`` otherwise."""
        meta = self.meta if isinstance(self.meta, Mapping) else {}
        return str(meta.get("model_name") or self.name or "")

    @property
    def nx(self) -> int:
        return len(self.states)

    @property
    def n_params(self) -> int:
        return len(self.params)

    @property
    def n_exc(self) -> int:
        return 0 if self.excitation is None else self.excitation.n

    @property
    def period_cycles(self) -> int:
        """Base periods per excitation period (``z_s`` for a chipped sun)."""
        return 1 if self.excitation is None else self.excitation.period_cycles

    def param_index(self, name: str) -> int:
        try:
            return self.params.index(name)
        except ValueError:
            raise KeyError(f"System {self.name!r} has no parameter {name!r}; parameters: {', '.join(self.params)}") from None

    def state_index(self, name: str) -> int:
        try:
            return self.states.index(name)
        except ValueError:
            raise KeyError(f"System {self.name!r} has no state {name!r}; states: {', '.join(self.states)}") from None

    def p(self, values: Mapping[str, float] | None = None, **kw: float) -> np.ndarray:
        """Parameter vector from the defaults with named overrides
        (``system.p(omega=0.5)``); :meth:`p_vector` of the merged mapping."""
        return self.p_vector({**(values or {}), **kw})

    def p_vector(self, p: Any = None) -> np.ndarray:
        """The validated parameter vector, from what every verb's ``p`` accepts.

        Parameters
        ----------
        p : None, mapping name -> value, or sequence of ``n_params`` values
            None: the defaults.  A mapping: the defaults with these named
            overrides.  A sequence or array: the full vector, in the order of
            :attr:`params`.

        Returns
        -------
        ndarray (n_params,)
            A fresh copy.

        Raises
        ------
        casgear.errors.InputError
            An unknown name (with the closest match), a value that is not a
            finite number, a vector of the wrong length, or a value outside
            :attr:`param_bounds` (naming the parameter, the value, its unit
            and the allowed range).
        """
        if type(p) is np.ndarray and p.shape == (self.n_params,) and p.dtype == np.float64:
            out = p.copy()                                   # the verbs' common case, first
        elif p is None:
            out = self.defaults.copy()
        elif isinstance(p, Mapping):
            out = self.defaults.copy()
            for k, v in p.items():
                out[self._index_or_error(k)] = self._number(k, v)
        else:
            if isinstance(p, (str, bytes)):
                raise InputError(f"p = {p!r}: must be None, a mapping name -> value or {self.n_params} numbers")
            try:
                out = np.array(p, dtype=float).ravel()
            except (TypeError, ValueError):
                raise InputError(f"p = {p!r}: must be None, a mapping name -> value or {self.n_params} numbers "
                                 f"({', '.join(self.params)})") from None
            if out.size != self.n_params:
                raise InputError(f"p: {out.size} values given, system {self.name!r} has {self.n_params} parameters "
                                 f"({', '.join(self.params)})")
        self.check_params(out)
        return out

    def _index_or_error(self, name: Any) -> int:
        if isinstance(name, str) and name in self.params:
            return self.params.index(name)
        import difflib

        close = difflib.get_close_matches(str(name), self.params, n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise InputError(f"parameter {name!r}: system {self.name!r} has no such parameter{hint}; "
                         f"parameters: {', '.join(self.params)}")

    def _number(self, name: str, v: Any) -> float:
        unit = self.param_unit(name)
        if isinstance(v, (bool, np.bool_)):
            raise InputError(f"parameter {name} = {v!r} ({unit}): must be a number")
        try:
            return float(v)
        except (TypeError, ValueError):
            raise InputError(f"parameter {name} = {v!r} ({unit}): must be a number") from None

    def param_unit(self, name: str) -> str:
        """Unit of a parameter (``meta['param_units']``), ``"-"`` if not given."""
        units = self.meta.get("param_units", {}) if isinstance(self.meta, Mapping) else {}
        return str(units.get(name, "-"))

    def check_params(self, p: np.ndarray) -> None:
        """Raise :class:`casgear.errors.InputError` naming the first parameter
        of ``p`` outside :attr:`param_bounds` (or not finite)."""
        if not (type(p) is np.ndarray and p.ndim == 1 and p.dtype == np.float64):
            p = np.asarray(p, dtype=float).ravel()
        if p.size != self.n_params:
            raise InputError(f"System {self.name!r}: parameter vector has {p.size} values, expected {self.n_params}")
        bounds = self._cache.get("param_bounds")
        try:
            stale = bounds is None or bounds[0] != self.param_bounds
        except (TypeError, ValueError):                      # bounds given as arrays: compare no further
            stale = True
        if stale:
            # the bounds as two arrays, built again only when the dict changed (it is a plain,
            # mutable dict, and a model may share one between its Systems)
            inf = (-np.inf, np.inf)
            bounds = self._cache["param_bounds"] = (
                dict(self.param_bounds),
                np.array([self.param_bounds.get(n, inf)[0] for n in self.params], dtype=float),
                np.array([self.param_bounds.get(n, inf)[1] for n in self.params], dtype=float))
        _, lo, hi = bounds
        if ((lo <= p) & (p <= hi)).all() and np.isfinite(p).all():  # the common case; else name the first
            return
        for i, name in enumerate(self.params):
            v = p[i]
            unit = self.param_unit(name)
            if not np.isfinite(v):
                raise InputError(f"parameter {name} = {float(v)} ({unit}): must be finite")
            lo, hi = self.param_bounds.get(name, (-np.inf, np.inf))
            if not lo <= v <= hi:
                raise InputError(f"parameter {name} = {v:g} ({unit}): must be in [{lo:g}, {hi:g}]")

    def base_period(self, p: Any = None) -> float:
        """The base (mesh) period ``T(p)`` in ``tau`` (``2 pi / Omega`` for a
        gearbox), for a parameter vector as :meth:`p_vector` accepts it
        (unchecked vectors are evaluated as given)."""
        if p is None or isinstance(p, Mapping):
            p = self.p_vector(p)
        p = np.asarray(p, dtype=float)
        # the last vector's period kept: the verbs of one parameter point ask again and again
        # (~1100 times per detectability map, 0.12 ms each through the CasADi call)
        key = p.tobytes()
        last = self._cache.get("base_period_last")
        if last is not None and last[0] == key:
            return last[1]
        T = float(self.period(p))
        self._cache["base_period_last"] = (key, T)
        return T

    # --- numeric helpers ---------------------------------------------------
    def excitation_at(self, tau: float | np.ndarray, p: np.ndarray) -> np.ndarray:
        """Excitation values ``(ns, len(tau))`` at times ``tau``."""
        tau = np.atleast_1d(np.asarray(tau, dtype=float))
        if self.excitation is None:
            return np.zeros((0, tau.size))
        T = float(self.period(np.asarray(p, dtype=float)))
        return self.excitation.sample(tau / T)

    def f(self, tau: float, x: np.ndarray, p: np.ndarray) -> np.ndarray:
        """Evaluate ``dx/dtau`` numerically (slow path; for checks and plots)."""
        s = self.excitation_at(tau, p)[:, 0]
        return np.asarray(self.rhs(tau, x, p, s)).ravel()

    def jacobian(self) -> ca.Function:
        """``(tau, x, p, s) -> df/dx`` (nx x nx)."""
        tau, x, p, s = (ca.MX.sym(n, *self.rhs.size_in(i)) for i, n in enumerate(["tau", "x", "p", "s"]))
        return ca.Function(f"{self.name}_jac", [tau, x, p, s], [ca.jacobian(self.rhs(tau, x, p, s), x)],
                           ["tau", "x", "p", "s"], ["J"])

    def output(self, tau: np.ndarray, X: np.ndarray, p: np.ndarray) -> dict[str, np.ndarray]:
        """Evaluate the outputs along a trajectory ``X`` (n, nx) at ``tau`` (n,)."""
        if self.outputs is None:
            return {}
        tau = np.atleast_1d(np.asarray(tau, dtype=float))
        X = np.atleast_2d(X)
        S = self.excitation_at(tau, p)
        n = tau.size
        Fm = self.cached(("outputs_map", n), lambda: self.outputs.map(n))
        Y = np.asarray(Fm(tau[None, :], X.T, np.repeat(np.asarray(p, dtype=float)[:, None], n, 1), S)).reshape(-1, n)
        return {name: Y[i].copy() for i, name in enumerate(self.output_names)}

    def code_hash(self) -> str:
        """Hash of the serialized rhs, period and outputs: keys compiled code."""
        h = hashlib.sha256()
        for fn in (self.rhs, self.period, self.outputs):
            if fn is not None:
                h.update(fn.serialize().encode() if isinstance(fn.serialize(), str) else fn.serialize())
        h.update(repr((self.states, self.params, self.n_exc)).encode())
        return h.hexdigest()[:20]

    # --- construction from a plain CasADi ODE ------------------------------
    @classmethod
    def from_ode(
        cls,
        name: str,
        x: ca.SX | ca.MX,
        rhs: ca.SX | ca.MX,
        *,
        p: ca.SX | ca.MX | None = None,
        tau: ca.SX | ca.MX | None = None,
        states: Sequence[str] | None = None,
        params: Sequence[str] | None = None,
        defaults: Sequence[float] | Mapping[str, float] = (),
        period: float | ca.SX | ca.MX = 2 * np.pi,
        outputs: Mapping[str, ca.SX | ca.MX] | None = None,
        meta: Mapping[str, Any] | None = None,
    ) -> "System":
        """Wrap any CasADi ODE ``dx/dtau = rhs(tau, x, p)`` as a System.

        Parameters
        ----------
        name : str
        x, rhs : CasADi column vectors of equal length
        p : CasADi column vector, optional
            Symbolic parameters (default: none).
        tau : CasADi scalar, optional
            The time symbol if ``rhs`` depends on time explicitly.
        states, params : names; default ``x0, x1, ...`` / ``p0, ...``
        defaults : parameter values (sequence or mapping by name)
        period : float or expression of ``p``
            The base (stroboscopic) period, e.g. ``2*pi/omega`` for a forced
            oscillator, or a sampling interval for an autonomous system.
        outputs : mapping name -> expression of (tau, x, p), optional

        Examples
        --------
        >>> x = ca.SX.sym("x", 2); p = ca.SX.sym("p", 1); t = ca.SX.sym("t")
        >>> sys = System.from_ode("duffing", x, ca.vertcat(x[1], -0.1*x[1] - x[0]**3 + p[0]*ca.cos(t)),
        ...                       p=p, tau=t, params=["gamma"], defaults=[7.5])
        """
        Sym = ca.MX if isinstance(x, ca.MX) else ca.SX
        p = Sym(0, 1) if p is None else p
        tau_sym = Sym.sym("tau") if tau is None else tau
        s = Sym(0, 1)
        nx, npar = x.numel(), p.numel()
        states = tuple(states) if states is not None else tuple(f"x{i}" for i in range(nx))
        params = tuple(params) if params is not None else tuple(f"p{i}" for i in range(npar))
        if isinstance(defaults, Mapping):
            missing = [n for n in params if n not in defaults]
            if missing:
                raise ValueError(f"System {name!r}: no default for parameters {missing}")
            defaults = [defaults[n] for n in params]
        if len(defaults) == 0 and npar:
            raise ValueError(f"System {name!r}: give defaults for parameters {list(params)}")
        f = ca.Function(f"{name}_rhs", [tau_sym, x, p, s], [rhs], ["tau", "x", "p", "s"], ["xdot"])
        T = ca.Function(f"{name}_period", [p], [ca.DM(period) if isinstance(period, (int, float)) else period],
                        ["p"], ["T"])
        out_fn, out_names = None, ()
        if outputs:
            out_names = tuple(outputs)
            out_fn = ca.Function(f"{name}_out", [tau_sym, x, p, s], [ca.vertcat(*outputs.values())],
                                 ["tau", "x", "p", "s"], ["y"])
        return cls(name=name, states=states, params=params, defaults=np.asarray(defaults, dtype=float),
                   rhs=f, period=T, excitation=None, outputs=out_fn, output_names=out_names,
                   meta=dict(meta or {}))
