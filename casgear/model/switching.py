"""Switching surfaces found in a system's CasADi graph, and the smooth branches of its field.

A model written the natural way -- ``ca.fmax(d - b, 0) + ca.fmin(d + b, 0)`` for
a backlash, ``ca.sign(v)`` for Coulomb friction, ``ca.if_else(x > 0, ...)`` for
a step force -- is piecewise smooth.  :func:`detect` walks the instructions of
the right-hand side ``rhs(tau, x, p, s)`` (an SX function: ``instruction_id``,
``instruction_input``, ``instruction_output``) once and rebuilds it, replacing
every non-smooth operation whose switching argument depends on the state by
the branch it selects:

================================  =============================  ==============================
operation                         switching function ``g``       branch for ``sigma = +1 / -1``
================================  =============================  ==============================
``fmax(a, b)``                    ``a - b``                      ``a`` / ``b``
``fmin(a, b)``                    ``a - b``                      ``b`` / ``a``
``fabs(a)``                       ``a``                          ``a`` / ``-a``
``sign(a)``                       ``a``                          ``+1`` / ``-1``
``copysign(a, b)``                ``b``                          ``|a|`` / ``-|a|``
``a < b``, ``a <= b``             ``b - a``                      ``1`` / ``0`` (true / false)
================================  =============================  ==============================

(``if_else(c, u, v)`` is ``c ? u : 0 + !c ? v : 0`` in CasADi: its condition is
one of the comparisons above, so ``if_else`` needs no rule of its own.)  So
``rhs_sigma(tau, x, p, s, sigma)`` is smooth for fixed modes ``sigma_i in
{-1, +1}`` and equals ``rhs`` where ``sigma = sign(g)`` (bit for bit up to the
sign of a zero: the branches are ``a * w + b * (1 - w)`` with ``w`` exactly 0
or 1).  Identical switching arguments (the same CasADi nodes, in either
order) are one surface: the comparisons in CasADi's derivative of ``fmax``
are the surface of that ``fmax``.

What is not a surface
---------------------
* A switching argument that does not depend on the state ``x`` but on time,
  the excitation or the parameters (``if_else(sin(tau) > 0, ...)``, a TVMS
  written with ``floor`` of the phase): *time-only*, kept as it is (the
  solvers put the excitation's jumps on step boundaries,
  ``RK4(grid="aligned")``); listed in :attr:`Switching.time_only`.
* ``==`` and ``!=`` (and a real number used as a truth value in ``if_else``,
  ``not``, ``and``, ``or``) on the state hold on a set of measure zero: they
  are replaced by their value off it and listed in :attr:`Switching.notes`.
* ``floor``, ``ceil``, ``fmod``, ``remainder`` of the state have infinitely
  many surfaces: they are kept, listed in :attr:`Switching.unsupported`, and
  the event-located map refuses the system with an
  :class:`~casgear.errors.InputError` (use ``RK4(events=False)``).
* An ``atan2`` branch cut is not detected.

Continuity across a surface
---------------------------
Exact for a surface that only ``fmax``, ``fmin`` and ``fabs`` use: their two
branches agree where ``g = 0``.  Otherwise it is measured: at
:data:`CONTINUITY_SAMPLES` points projected onto ``g_i = 0`` (Newton along
``grad_x g_i`` from seeded random states, the default parameters and a
reference excitation) the two branches ``rhs_sigma(sigma_i = +-1)`` are
compared; the field counts as continuous when they agree to
:data:`CONTINUITY_TOL` (relative).  The exact dead zone written with
``if_else`` is found continuous, ``sign(v)`` friction is not.

Dead zones (the view the orbit layer reads)
-------------------------------------------
Two continuous surfaces whose switching functions differ by a function of
the parameters only (``g_drive = d - b``, ``g_back = d + b`` with the same
deflection ``d``; the Jacobians of ``g`` in ``(tau, x, s)`` agree, up to
orientation, at seeded random points) form one dead zone of half-width
``b = (g_back - g_drive) / 2 >= 0`` at the defaults.  Their modes ``(sigma_d,
sigma_b)`` are ``(+1, +1)`` drive flank, ``(-1, +1)`` separated, ``(-1, -1)``
back flank: the codes ``m = +1, 0, -1`` of :attr:`Switching.rhs_mode`.  A
builder may pass :class:`SwitchingHints` (names and deflections, e.g. the
gear meshes): a dead zone whose deflection equals a hinted one at the sample
points takes that name (``sp1``, surfaces ``sp1:drive`` and ``sp1:back``); an
unhinted dead zone is named after its deflection if that is a state
(``x``), else ``dz1``, ``dz2``, ...  Surfaces that are not in a dead zone
(friction, a step force, a one-sided stop) are in :attr:`Switching.surfaces`
but not in the view.

Cost: one pass over the instructions (196 for the planetary model), a few
ms; nothing runs at import or when a System is built:
:attr:`casgear.model.system.System.switching` detects on first use.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

import casadi as ca
import numpy as np

__all__ = ["Surface", "Switching", "SwitchingHints", "detect", "CONTINUITY_SAMPLES", "CONTINUITY_TOL"]

#: Points on each surface at which the continuity of a field that is not
#: built from fmax/fmin/fabs is measured.
CONTINUITY_SAMPLES = 4
#: Largest relative difference of the two branches on a surface that still
#: counts as continuous (the projection onto the surface is accurate to
#: ~1e-13; a continuous field's branches differ there by O(L * 1e-13)).
CONTINUITY_TOL = 1e-8

_TAU, _X, _P, _S = 1, 2, 4, 8          # dependence bits: time, state, parameters, excitation
_INPUT_BITS = (_TAU, _X, _P, _S)
_OPNAME = {ca.OP_FMAX: "fmax", ca.OP_FMIN: "fmin", ca.OP_FABS: "fabs", ca.OP_SIGN: "sign",
           ca.OP_COPYSIGN: "copysign", ca.OP_LT: "<", ca.OP_LE: "<=", ca.OP_EQ: "==", ca.OP_NE: "!=",
           ca.OP_FLOOR: "floor", ca.OP_CEIL: "ceil", ca.OP_FMOD: "fmod", ca.OP_REMAINDER: "remainder",
           ca.OP_IF_ELSE_ZERO: "if_else", ca.OP_NOT: "not", ca.OP_AND: "and", ca.OP_OR: "or"}
_CONTINUOUS_KINDS = frozenset({"fmax", "fmin", "fabs"})
_UNSUPPORTED = (ca.OP_FLOOR, ca.OP_CEIL, ca.OP_FMOD, ca.OP_REMAINDER)
_UNARY_CONST = {ca.OP_CONST, ca.OP_INPUT, ca.OP_OUTPUT}


class _NotAnalysable(Exception):
    """The rhs cannot be walked (an MX function with calls that do not expand)."""


@dataclass(frozen=True)
class SwitchingHints:
    """Names for dead zones, given by a model builder.

    Parameters
    ----------
    names : tuple of str
        One per hinted deflection (e.g. the meshes ``sp1..spN, rp1..rpN``).
    deflection : casadi.Function
        ``(tau, x, p, s) -> d[len(names)]``: the deflections the builder put
        into dead zones.  A detected dead zone whose deflection equals
        ``d_i`` (at the sample points) is named ``names[i]``; the view
        lists hinted dead zones in this order.  A hint never creates a
        surface.
    """

    names: tuple[str, ...]
    deflection: ca.Function

    def __post_init__(self):
        object.__setattr__(self, "names", tuple(str(v) for v in self.names))
        if self.deflection.n_in() != 4 or tuple(self.deflection.size_out(0)) != (len(self.names), 1):
            raise ValueError(f"SwitchingHints: deflection must be (tau, x, p, s) -> d[{len(self.names)}], got "
                             f"{self.deflection.n_in()} inputs and output {self.deflection.size_out(0)}")


@dataclass(frozen=True)
class Surface:
    """One switching surface ``g(tau, x, p, s) = 0`` of a system.

    Attributes
    ----------
    index : int
        Position in :attr:`Switching.surfaces` and in the output of
        :attr:`Switching.g` (and the input ``sigma`` of ``rhs_sigma``).
    name : str
        ``g1, g2, ...`` (numbered in the order of the graph), or, in a dead
        zone, ``<zone>:drive`` / ``<zone>:back``.
    kinds : tuple of str
        The operations that switch on it (``fmax``, ``<``, ``sign``, ...).
    continuous : bool
        Whether the vector field is continuous across it (module notes).
    continuity : str
        How that was decided (``exact (fmax/fmin/fabs)`` or the measured
        jump).
    depends : tuple of str
        Which inputs ``g`` depends on (``tau``, ``x``, ``p``, ``s``).
    group : str or None
        The dead zone it belongs to.
    role : {"drive", "back"} or None
        Its side of the dead zone.
    orientation : int
        ``+1`` or ``-1``: ``orientation * g`` is the zone's ``d - b``
        (drive) or ``d + b`` (back).
    """

    index: int
    name: str
    kinds: tuple[str, ...]
    continuous: bool
    continuity: str
    depends: tuple[str, ...]
    group: str | None = None
    role: str | None = None
    orientation: int = 1


@dataclass(frozen=True, eq=False)
class Switching:
    """The non-smooth structure of a system: its switching surfaces, the
    smooth branches of its field, and the dead-zone view.

    Built by :func:`detect` (``System.switching``); never by hand in the
    package.  The first four fields are the dead-zone view that the orbit
    layer reads (their meaning has not changed); the rest is the general
    object.

    Parameters
    ----------
    names : tuple of str
        One per dead zone (the meshes ``sp1..spN, rp1..rpN`` of a gearbox).
    deflection : casadi.Function
        ``(tau, x, p, s) -> d[n]``, the dead zones' deflections.
    half_width : casadi.Function
        ``(p) -> b[n]``, their half-widths (>= 0).
    rhs_mode : casadi.Function
        ``(tau, x, p, s, m[n]) -> xdot``: the field with dead zone ``i`` on
        its smooth branch ``m_i`` (+1 drive flank ``f = d - b``, 0 separated
        ``f = 0``, -1 back flank ``f = d + b``) and every other surface as in
        ``rhs``.  With ``m = contact(d, b)`` it equals ``rhs`` (bit for bit
        up to the sign of a zero; tested).
    surfaces : tuple of Surface
        Every state-dependent switching surface, dead zones included.
    g : casadi.Function or None
        ``(tau, x, p, s) -> g[len(surfaces)]``.
    rhs_sigma : casadi.Function or None
        ``(tau, x, p, s, sigma[len(surfaces)]) -> xdot``, smooth for fixed
        ``sigma_i in {-1, +1}``; equals ``rhs`` at ``sigma = sign(g)``.
    time_only : tuple of str
        Non-smooth operations whose argument depends on time, excitation or
        parameters only (not surfaces).
    unsupported : tuple of str
        Non-smooth operations of the state that have no binary surface
        (``floor``, ``ceil``, ``fmod``, ``remainder``).
    notes : tuple of str
        Replacements made on sets of measure zero (``==``, truth values).
    origin : object
        What it was detected from (``(rhs, hints)``; None when built by
        hand): a System copied with ``dataclasses.replace`` keeps a detected
        object only if its rhs and hints are the same.

    Notes
    -----
    Across a dead zone's surfaces the field is continuous (the branches
    agree there), so the saltation matrix of a contact change is the
    identity (docs/orbits.md); a discontinuous surface needs ``S = I + (f+ -
    f-) g_x^T / (g_x^T f-)`` (docs/nonsmooth.md).
    """

    names: tuple[str, ...]
    deflection: ca.Function
    half_width: ca.Function
    rhs_mode: ca.Function
    surfaces: tuple[Surface, ...] = ()
    g: ca.Function | None = None
    rhs_sigma: ca.Function | None = None
    time_only: tuple[str, ...] = ()
    unsupported: tuple[str, ...] = ()
    notes: tuple[str, ...] = ()
    origin: Any = field(default=None, repr=False)

    #: Branch codes and their names.
    MODES = {1: "drive", 0: "separated", -1: "back"}

    def __post_init__(self):
        object.__setattr__(self, "names", tuple(str(v) for v in self.names))
        object.__setattr__(self, "surfaces", tuple(self.surfaces))
        n = len(self.names)
        if self.deflection.n_in() != 4 or tuple(self.deflection.size_out(0)) != (n, 1):
            raise ValueError(f"Switching: deflection must be (tau, x, p, s) -> d[{n}], got "
                             f"{self.deflection.n_in()} inputs and output {self.deflection.size_out(0)}")
        if self.half_width.n_in() != 1 or tuple(self.half_width.size_out(0)) != (n, 1):
            raise ValueError(f"Switching: half_width must be (p) -> b[{n}]")
        if self.rhs_mode.n_in() != 5 or tuple(self.rhs_mode.size_in(4)) != (n, 1):
            raise ValueError(f"Switching: rhs_mode must be (tau, x, p, s, m[{n}]) -> xdot")

    # --- the dead-zone view -------------------------------------------------
    @property
    def n(self) -> int:
        """Number of dead zones (the view); :attr:`n_surfaces` counts every surface."""
        return len(self.names)

    @staticmethod
    def contact(d: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Branch codes ``+1`` (``d > b``), ``-1`` (``d < -b``), else 0, as
        :func:`casgear.model.components.contact_state`; ``d`` of shape
        ``(n, ...)`` and ``b`` of ``(n,)``."""
        d = np.asarray(d, dtype=float)
        b = np.asarray(b, dtype=float).reshape((-1,) + (1,) * (d.ndim - 1))
        return np.where(d > b, 1, np.where(d < -b, -1, 0)).astype(int)

    # --- the general object -------------------------------------------------
    @property
    def n_surfaces(self) -> int:
        return len(self.surfaces)

    @property
    def discontinuous(self) -> tuple[int, ...]:
        """Indices of the surfaces across which the field jumps."""
        return tuple(s.index for s in self.surfaces if not s.continuous)

    def check(self, system) -> None:
        """Raise ``ValueError`` unless the functions fit ``system``'s sizes."""
        want = [(1, 1), (system.nx, 1), (system.n_params, 1), (system.n_exc, 1)]
        fns = [(self.deflection, "deflection"), (self.rhs_mode, "rhs_mode")]
        fns += [(fn, what) for fn, what in ((self.g, "g"), (self.rhs_sigma, "rhs_sigma")) if fn is not None]
        for fn, what in fns:
            got = [tuple(fn.size_in(i)) for i in range(4)]
            if got != want:
                raise ValueError(f"System {system.name!r}: switching.{what} takes {got}, expected {want} (+ modes)")
        if tuple(self.rhs_mode.size_out(0)) != (system.nx, 1):
            raise ValueError(f"System {system.name!r}: switching.rhs_mode must return x'[{system.nx}]")
        if tuple(self.half_width.size_in(0)) != (system.n_params, 1):
            raise ValueError(f"System {system.name!r}: switching.half_width must take p[{system.n_params}]")

    def as_dict(self) -> dict[str, Any]:
        """What was found, as plain data (``casgear model --json``)."""
        return {
            "surfaces": [{"name": s.name, "kinds": list(s.kinds), "continuous": s.continuous,
                          "continuity": s.continuity, "depends": list(s.depends), "dead_zone": s.group,
                          "role": s.role} for s in self.surfaces],
            "dead_zones": list(self.names),
            "time_only": list(self.time_only),
            "unsupported": list(self.unsupported),
            "notes": list(self.notes),
        }

    def describe(self) -> list[str]:
        """Lines saying what was found (``casgear model``)."""
        ns = self.n_surfaces
        jumps = len(self.discontinuous)
        lines = [f"{ns} switching surface{'s' if ns != 1 else ''} "
                 f"({ns - jumps} continuous, {jumps} discontinuous), {self.n} dead zone{'s' if self.n != 1 else ''}"
                 + (f": {', '.join(self.names)}" if self.n else "")]
        for s in self.surfaces:
            where = f"dead zone {s.group} ({s.role} flank)" if s.group else "not in a dead zone"
            lines.append(f"  {s.name:<12} {'/'.join(s.kinds):<10} {'continuous' if s.continuous else 'jump':<10} "
                         f"{where}; {s.continuity}")
        for what, items in (("time-only (grid-aligned, not surfaces)", self.time_only),
                            ("unsupported by the event-located map", self.unsupported), ("notes", self.notes)):
            if items:
                lines.append(f"  {what}: " + "; ".join(items))
        return lines


# --------------------------------------------------------------------------
# the graph walk
# --------------------------------------------------------------------------
def _key(v: ca.SX):
    return ("c", float(v)) if v.is_constant() else ("n", v.element_hash())


def _bits_text(bits: int) -> str:
    return ", ".join(n for b, n in zip(_INPUT_BITS, ("tau", "x", "p", "s")) if bits & b) or "constants"


class _Walk:
    """Rebuild an SX function instruction by instruction, replacing the
    state-dependent non-smooth operations by their branches."""

    def __init__(self, fn: ca.Function):
        self.fn = fn
        self.syms = [ca.SX.sym(nm, fn.sparsity_in(i)) for i, nm in enumerate(("tau", "x", "p", "s"))]
        self.surf: list[dict] = []      # a, b (nodes: g = a - b), sigma, kinds, bits
        self.keys: dict = {}
        self.time_only: dict[str, None] = {}
        self.unsupported: dict[str, None] = {}
        self.notes: dict[str, None] = {}

    def surface(self, a: ca.SX, b: ca.SX, kind: str, bits: int) -> tuple[int, int]:
        """Index and orientation of the surface ``a - b`` (created if new)."""
        ka, kb = _key(a), _key(b)
        if (ka, kb) in self.keys:
            i, o = self.keys[(ka, kb)], 1
        elif (kb, ka) in self.keys:
            i, o = self.keys[(kb, ka)], -1
        else:
            i, o = len(self.surf), 1
            sig = ca.SX.sym(f"sigma_{i}")
            self.surf.append({"a": a, "b": b, "sigma": sig, "kinds": {}, "bits": bits,
                              "w": (0.5 + 0.5 * sig, 0.5 - 0.5 * sig)})
            self.keys[(ka, kb)] = i
        self.surf[i]["kinds"][kind] = None
        return i, o

    def weights(self, i: int, o: int):
        """``(w, 1 - w)`` with ``w = 1`` on the side ``o * g > 0``."""
        w = self.surf[i]["w"]
        return w if o > 0 else (w[1], w[0])

    def run(self) -> ca.SX:
        fn = self.fn
        work: dict[int, ca.SX] = {}
        bits: dict[int, int] = {}
        outs = [[None] * fn.nnz_out(i) for i in range(fn.n_out())]
        X = _X
        for k in range(fn.n_instructions()):
            op = fn.instruction_id(k)
            ins = fn.instruction_input(k)
            o = fn.instruction_output(k)
            if op == ca.OP_INPUT:
                i, nz = ins
                work[o[0]], bits[o[0]] = self.syms[i].nz[nz], _INPUT_BITS[i]
                continue
            if op == ca.OP_OUTPUT:
                outs[o[0]][o[1]] = work[ins[0]]
                continue
            if op == ca.OP_CONST:
                work[o[0]], bits[o[0]] = ca.SX(fn.instruction_constant(k)), 0
                continue
            if op == ca.OP_CALL:
                raise _NotAnalysable("the rhs calls another function (OP_CALL)")
            args = [work[j] for j in ins]
            ab = [bits[j] for j in ins]
            mb = 0
            for v in ab:
                mb |= v
            name = _OPNAME.get(op)
            val = None
            if name is not None:
                val, mb = self._nonsmooth(op, name, args, ab, mb)
            if val is None:
                val = ca.SX.unary(op, args[0]) if len(args) == 1 else ca.SX.binary(op, args[0], args[1])
            work[o[0]], bits[o[0]] = val, mb
        out = []
        for i in range(fn.n_out()):
            sp = fn.sparsity_out(i)
            col = ca.SX.zeros(sp.size1(), sp.size2())
            for j, (r, c) in enumerate(zip(sp.row(), sp.get_col())):
                col[r, c] = outs[i][j]
            out.append(col)
        return out[0]

    def _nonsmooth(self, op, name, args, ab, mb):
        """``(replacement or None, its dependence bits)`` of a non-smooth op."""
        X = _X
        if op in (ca.OP_FMAX, ca.OP_FMIN, ca.OP_LT, ca.OP_LE, ca.OP_FABS, ca.OP_SIGN, ca.OP_COPYSIGN,
                  ca.OP_EQ, ca.OP_NE) + _UNSUPPORTED:
            sw_bits = ab[1] if op == ca.OP_COPYSIGN else mb
            if not sw_bits & X:
                if sw_bits & (_TAU | _S):
                    self.time_only[f"{name} of {_bits_text(sw_bits)}"] = None
                return None, mb
        a = args[0]
        b = args[1] if len(args) > 1 else None
        if op in _UNSUPPORTED:
            self.unsupported[f"{name} of the state"] = None
            return None, mb
        if op == ca.OP_FMAX:
            i, o = self.surface(a, b, name, mb)
            w, v = self.weights(i, o)
            return a * w + b * v, mb
        if op == ca.OP_FMIN:
            i, o = self.surface(a, b, name, mb)
            w, v = self.weights(i, o)
            return a * v + b * w, mb
        if op in (ca.OP_LT, ca.OP_LE):          # a < b  <=>  b - a > 0
            i, o = self.surface(b, a, name, mb)
            return self.weights(i, o)[0], 0
        if op == ca.OP_FABS:
            i, o = self.surface(a, ca.SX(0), name, mb)
            return a * (o * self.surf[i]["sigma"]), mb
        if op == ca.OP_SIGN:
            i, o = self.surface(a, ca.SX(0), name, mb)
            return o * self.surf[i]["sigma"], 0
        if op == ca.OP_COPYSIGN:                # |a| with the sign of b
            i, o = self.surface(b, ca.SX(0), name, ab[1])
            mag, mbits = (self._nonsmooth(ca.OP_FABS, "fabs", [a], [ab[0]], ab[0]) if ab[0] & X
                          else (ca.fabs(a), ab[0]))
            return mag * (o * self.surf[i]["sigma"]), mbits
        if op in (ca.OP_EQ, ca.OP_NE):
            self.notes[f"'{name}' on the state holds on a set of measure zero: replaced by its value off "
                       f"it ({0 if op == ca.OP_EQ else 1})"] = None
            return ca.SX(0.0 if op == ca.OP_EQ else 1.0), 0
        # truth values: a comparison's replacement no longer depends on x, so an
        # input that still does is a real number used as a condition (true off a
        # set of measure zero)
        if op == ca.OP_IF_ELSE_ZERO:
            if ab[0] & X:
                self.notes["a real number of the state used as an if_else condition: taken as true "
                           "(it is zero on a set of measure zero)"] = None
                return args[1], ab[1]
            return None, mb
        if op == ca.OP_NOT:
            if ab[0] & X:
                self.notes["'not' of a real number of the state: taken as false (measure zero)"] = None
                return ca.SX(0.0), 0
            return None, mb
        if op in (ca.OP_AND, ca.OP_OR):
            if mb & X:
                self.notes[f"'{name}' of a real number of the state: the number taken as true (measure zero)"] = None
                a2 = [ca.SX(1.0) if v & X else u for u, v in zip(args, ab)]
                return ca.SX.binary(op, a2[0], a2[1]), (ab[0] | ab[1]) & ~X
            return None, mb
        return None, mb


def _as_sx(fn: ca.Function) -> ca.Function:
    if fn.is_a("SXFunction"):
        return fn
    try:
        return fn.expand()
    except RuntimeError as exc:
        raise _NotAnalysable(f"the rhs does not expand to SX ({str(exc).splitlines()[0][:80]})") from None


# --------------------------------------------------------------------------
# detection
# --------------------------------------------------------------------------
def detect(rhs: ca.Function, *, defaults: Sequence[float], states: Sequence[str] = (),
           s_ref: np.ndarray | None = None, hints: SwitchingHints | None = None, name: str = "model",
           seed: int = 7) -> Switching | None:
    """Find the switching surfaces of ``rhs(tau, x, p, s)`` (module notes).

    Parameters
    ----------
    rhs : casadi.Function
        ``(tau, x, p, s) -> xdot``, SX or expandable to SX.
    defaults : sequence of float
        Parameter values at which continuity and dead-zone orientation are
        decided.
    states : sequence of str
        State names (a dead zone whose deflection is a state is named after it).
    s_ref : array (ns,), optional
        A typical excitation value (default zeros).
    hints : SwitchingHints, optional
        Dead-zone names from the model builder.
    name : str
        Prefix of the CasADi function names.
    seed : int
        Seed of the sample points (results never depend on it unless a
        field is continuous to within ``CONTINUITY_TOL``).

    Returns
    -------
    Switching or None
        None when ``rhs`` has no state-dependent non-smooth operation
        (whatever time-only ones it has), or cannot be walked (an MX
        function that does not expand).
    """
    try:
        f = _as_sx(rhs)
        walk = _Walk(f)
        xdot = walk.run()
    except _NotAnalysable:
        return None
    if not walk.surf and not walk.unsupported:
        return None
    tau, x, p, s = walk.syms
    nx, npar, ns = x.numel(), p.numel(), s.numel()
    states = tuple(states) if len(states) == nx else tuple(f"x{i}" for i in range(nx))
    args, argn = [tau, x, p, s], ["tau", "x", "p", "s"]
    G = [u["a"] - u["b"] for u in walk.surf]
    gvec = ca.vertcat(*G) if G else ca.SX(0, 1)
    sigma = ca.vertcat(*[u["sigma"] for u in walk.surf]) if walk.surf else ca.SX(0, 1)
    g_fn = ca.Function(f"{name}_switching", args, [gvec], argn, ["g"])
    rs_fn = ca.Function(f"{name}_rhs_sigma", args + [sigma], [xdot], argn + ["sigma"], ["xdot"])
    rng = np.random.default_rng(seed)
    p0 = np.asarray(defaults, dtype=float).ravel()
    s0 = np.zeros(ns) if s_ref is None else np.asarray(s_ref, dtype=float).ravel()
    depends = [tuple(n for b, n in zip(_INPUT_BITS, ("tau", "x", "p", "s")) if u["bits"] & b) for u in walk.surf]
    # derivatives of g in (tau, x, s): continuity projection and dead-zone pairing
    v = ca.vertcat(tau, x, s)
    Jg = ca.Function("Jg", args, [ca.jacobian(gvec, v)]) if G else None
    cont = [_continuity(i, u, g_fn, Jg, rs_fn, rng, p0, s0, nx) for i, u in enumerate(walk.surf)]
    groups = _pair(walk, gvec, Jg, cont, rng, p0, s0, nx, ns, npar)
    # names: hinted dead zones first, in the hints' order
    named = _name_groups(groups, walk, x, states, hints, rng, p0, s0, nx)
    surf_info = {}
    for zname, gi in named:
        surf_info[gi["drive"]] = (zname, "drive", gi["o_drive"])
        surf_info[gi["back"]] = (zname, "back", gi["o_back"])
    surfaces = []
    for i, u in enumerate(walk.surf):
        zn, role, o = surf_info.get(i, (None, None, 1))
        surfaces.append(Surface(index=i, name=f"{zn}:{role}" if zn else f"g{i + 1}", kinds=tuple(u["kinds"]),
                                continuous=cont[i][0], continuity=cont[i][1], depends=depends[i],
                                group=zn, role=role, orientation=o))
    # the dead-zone view
    m = ca.SX.sym("m", len(named))
    subs_from, subs_to = [], []
    d_list, b_list = [], []
    grouped = set()
    zero_tx = [tau, x, s]
    for k, (zname, gi) in enumerate(named):
        i, j, oi, oj = gi["drive"], gi["back"], gi["o_drive"], gi["o_back"]
        grouped.update((i, j))
        mk = m[k]
        subs_from += [walk.surf[i]["sigma"], walk.surf[j]["sigma"]]
        subs_to += [oi * (mk * mk + mk - 1), oj * (1 - mk * mk + mk)]
        d_list.append(gi["d"])
        bexpr = 0.5 * (oj * G[j] - oi * G[i])
        b_list.append(ca.substitute([bexpr], zero_tx, [ca.SX.zeros(tau.sparsity()), ca.SX.zeros(x.sparsity()),
                                                       ca.SX.zeros(s.sparsity())])[0])
    for i, u in enumerate(walk.surf):
        if i not in grouped:
            subs_from.append(u["sigma"])
            subs_to.append(ca.if_else(G[i] > 0, 1, -1))
    rhs_m = ca.substitute([xdot], subs_from, subs_to)[0] if subs_from else xdot
    dvec = ca.vertcat(*d_list) if d_list else ca.SX(0, 1)
    bvec = ca.vertcat(*b_list) if b_list else ca.SX(0, 1)
    return Switching(
        names=tuple(zn for zn, _ in named),
        deflection=ca.Function(f"{name}_deflection", args, [dvec], argn, ["d"]),
        half_width=ca.Function(f"{name}_half_width", [p], [bvec], ["p"], ["b"]),
        rhs_mode=ca.Function(f"{name}_rhs_mode", args + [m], [rhs_m], argn + ["m"], ["xdot"]),
        surfaces=tuple(surfaces), g=g_fn, rhs_sigma=rs_fn,
        time_only=tuple(walk.time_only), unsupported=tuple(walk.unsupported), notes=tuple(walk.notes),
        origin=(rhs, hints))


def _sample(rng, nx: int, ns: int, s0: np.ndarray):
    return float(rng.uniform(0.0, 10.0)), rng.normal(size=nx), s0 + 0.1 * rng.normal(size=ns) * (s0 != 0)


def _continuity(i, u, g_fn, Jg, rs_fn, rng, p0, s0, nx) -> tuple[bool, str]:
    """``(continuous, how it was decided)`` for surface ``i`` (module notes)."""
    if set(u["kinds"]) <= _CONTINUOUS_KINDS:
        return True, "exact (" + "/".join(u["kinds"]) + ")"
    jumps = []
    ns = s0.size
    ix = 1  # the state block of v = (tau, x, s)
    for _ in range(CONTINUITY_SAMPLES * 3):
        if len(jumps) >= CONTINUITY_SAMPLES:
            break
        t, xx, ss = _sample(rng, nx, ns, s0)
        ok = False
        for _it in range(30):  # Newton along grad_x g_i onto g_i = 0
            gi = float(np.asarray(g_fn(t, xx, p0, ss)).ravel()[i])
            gx = np.asarray(Jg(t, xx, p0, ss))[i, ix:ix + nx]
            nn = float(gx @ gx)
            if not (np.isfinite(gi) and nn > 0):
                break
            if abs(gi) <= 1e-13 * (1 + np.abs(xx).max()):
                ok = True
                break
            xx = xx - gi / nn * gx
        if not ok:
            continue
        g = np.asarray(g_fn(t, xx, p0, ss)).ravel()
        sig = np.where(g >= 0, 1.0, -1.0)
        sp, sm = sig.copy(), sig.copy()
        sp[i], sm[i] = 1.0, -1.0
        fp = np.asarray(rs_fn(t, xx, p0, ss, sp)).ravel()
        fm = np.asarray(rs_fn(t, xx, p0, ss, sm)).ravel()
        if np.all(np.isfinite(fp)) and np.all(np.isfinite(fm)):
            jumps.append(float(np.max(np.abs(fp - fm)) / (1.0 + max(np.abs(fp).max(), np.abs(fm).max()))))
    if not jumps:
        return False, "jump not measurable (no finite point found on the surface): treated as a jump"
    jmax = max(jumps)
    if jmax <= CONTINUITY_TOL:
        return True, f"measured: branches agree to {jmax:.1e} at {len(jumps)} points on the surface"
    return False, f"measured: the field jumps by up to {jmax:.3g} (relative) across the surface"


def _pair(walk, gvec, Jg, cont, rng, p0, s0, nx, ns, npar) -> list[dict]:
    """Dead zones: pairs of continuous state surfaces whose ``g`` differ by a
    function of ``p`` only (module notes)."""
    idx = [i for i, u in enumerate(walk.surf) if u["bits"] & _X and cont[i][0]]
    if len(idx) < 2:
        return []
    pts = [_sample(rng, nx, ns, s0) for _ in range(3)]
    J = [np.asarray(Jg(t, xx, p0, ss)) for t, xx, ss in pts]
    g_fn = ca.Function("g", walk.syms, [gvec])
    p1 = p0 + 0.37 + 0.1 * np.abs(p0)
    used: set[int] = set()
    out = []
    for a_ in range(len(idx)):
        i = idx[a_]
        if i in used:
            continue
        for b_ in range(a_ + 1, len(idx)):
            j = idx[b_]
            if j in used:
                continue
            o = 0
            for sgn in (1, -1):
                if all(np.allclose(Jk[i], sgn * Jk[j], rtol=1e-12, atol=1e-12 * (1 + np.abs(Jk[i]).max()))
                       for Jk in J):
                    o = sgn
                    break
            if o == 0 or not np.any(J[0][i] != 0):
                continue
            # the difference o g_j - g_i, a function of p only: at the defaults and elsewhere
            t, xx, ss = pts[0]
            g0 = np.asarray(g_fn(t, xx, p0, ss)).ravel()
            g1 = np.asarray(g_fn(t, xx, p1, ss)).ravel()
            dl0, dl1 = o * g0[j] - g0[i], o * g1[j] - g1[i]
            if dl0 == 0 and dl1 == 0:
                continue  # the same surface twice, not a dead zone
            ref = dl0 if dl0 != 0 else dl1
            if ref > 0:  # g_i = d - b (drive), o g_j = d + b (back)
                gi = {"drive": i, "back": j, "o_drive": 1, "o_back": o}
            else:
                gi = {"drive": j, "back": i, "o_drive": o, "o_back": 1}
            out.append(gi)
            used.update((i, j))
            break
    return out


def _deflection_expr(walk, gi) -> ca.SX:
    """``d`` of a dead zone: the common state-dependent node of ``d - b`` and
    ``d + b`` when the graph has one (bit-exact: ``fmax(d - b, 0)``,
    ``d > b``), else ``(g_drive + g_back) / 2``."""
    x = walk.syms[1]

    def cands(u, o):
        a, b = (u["a"], u["b"]) if o > 0 else (u["b"], u["a"])
        out = [a]
        if _key(b) == ("c", 0.0) and (a.is_op(ca.OP_SUB) or a.is_op(ca.OP_ADD)):
            out += [a.dep(0), a.dep(1)]
        return [c for c in out if not c.is_constant() and ca.depends_on(c, x)]

    sd, sb = walk.surf[gi["drive"]], walk.surf[gi["back"]]
    c2 = {_key(c) for c in cands(sb, gi["o_back"])}
    for c in cands(sd, gi["o_drive"]):
        if _key(c) in c2:
            return c
    return 0.5 * (gi["o_drive"] * (sd["a"] - sd["b"]) + gi["o_back"] * (sb["a"] - sb["b"]))


def _name_groups(groups, walk, x, states, hints, rng, p0, s0, nx) -> list[tuple[str, dict]]:
    if not groups:
        return []
    tau, xs, p, s = walk.syms
    ns = s.numel()
    pts = [_sample(rng, nx, ns, s0) for _ in range(3)]
    for gi in groups:
        gi["d"] = _deflection_expr(walk, gi)
        sd, sb = walk.surf[gi["drive"]], walk.surf[gi["back"]]
        half = 0.5 * (gi["o_drive"] * (sd["a"] - sd["b"]) + gi["o_back"] * (sb["a"] - sb["b"]))
        chk = ca.Function("chk", walk.syms, [gi["d"], half])
        for t, xx, ss in pts:  # the common node must be the half-sum (else take the half-sum)
            dv, hv = (float(v) for v in chk(t, xx, p0, ss))
            if not abs(dv - hv) <= 1e-12 * (1 + abs(hv)):
                gi["d"] = half
                break
    d_fn = ca.Function("d", walk.syms, [ca.vertcat(*[gi["d"] for gi in groups])])
    D = np.array([np.asarray(d_fn(t, xx, p0, ss)).ravel() for t, xx, ss in pts])  # (3, n_groups)
    names: list[str | None] = [None] * len(groups)
    order: list[int] = []
    if hints is not None and hints.names:
        H = np.array([np.asarray(hints.deflection(t, xx, p0, ss)).ravel() for t, xx, ss in pts])
        for h, hn in enumerate(hints.names):
            for k in range(len(groups)):
                if names[k] is None and np.allclose(D[:, k], H[:, h], rtol=1e-10, atol=1e-12 * (1 + np.abs(H).max())):
                    names[k] = hn
                    order.append(k)
                    break
    syms = {xs.nz[i].element_hash(): states[i] for i in range(nx)}
    taken = set(n for n in names if n)
    count = 0
    for k, gi in enumerate(groups):
        if names[k] is None:
            nm = syms.get(gi["d"].element_hash()) if gi["d"].is_symbolic() else None
            if nm is None or nm in taken:
                count += 1
                nm = f"dz{count}"
                while nm in taken:
                    count += 1
                    nm = f"dz{count}"
            names[k] = nm
            taken.add(nm)
            order.append(k)
    return [(names[k], groups[k]) for k in order]
