"""Frozen, validated settings shared by every analysis verb.

Every verb of casgear (``simulate``, ``attractor``, ``sweep``, ``lyapunov``,
``lyapunov_spectrum``, ``find_orbit``, ``continuation``) takes the same
keywords for the same things (docs/architecture.md, "One vocabulary"):

=================  ===========================================================
``p``              parameters: None (the defaults), a mapping name -> value
                   (overrides of the defaults) or a full vector;
                   :meth:`casgear.System.p_vector` validates all three.
``x0``             initial state at ``tau = cycle0 * T(p)``; default the
                   static state (:func:`casgear.solve.static_state`).
``cycle0``         base cycle of ``x0`` (the excitation phase).
``transient``      base periods discarded before anything is kept (rounded
                   up so that the samples fall on the section's phase);
                   default 500, the paper's protocol.  The verbs that
                   sample attractors also take ``'auto'`` (as many as the
                   motion needs to settle, at most 500:
                   :class:`casgear.dynamics.AutoTransient`), and for
                   ``sweep`` it is the default (``transient='auto'``):
                   brute-force diagrams spend most of their time on
                   transients.
``samples``        Poincaré samples kept, one per section period.
``integrator``     an :class:`RK4` or :class:`CVODES` settings object (or
                   ``"rk4"``, ``"compiled"``, ``"cvodes"``, or a map already
                   built from one, e.g. for a sweep).
``section``        a :class:`Section` or ``"mesh"`` / ``"fault"``.
``show_progress``  a progress bar for long work.
=================  ===========================================================

The orbit layer adds ``periods`` (an orbit repeats after ``periods`` base
periods); nowhere else does that word appear.

Settings objects are immutable and validated once, at construction: a bad
value raises :class:`casgear.errors.InputError` naming the key, the value,
the unit and what is allowed.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from casgear.errors import InputError

__all__ = [
    "RK4",
    "CVODES",
    "Section",
    "GRIDS",
    "SECTION_KINDS",
    "MIN_STEPS_PER_PERIOD",
    "as_integrator",
    "as_section",
    "check_int",
    "check_float",
]

#: RK4 step grids (see :func:`casgear.solve.period_map`).
GRIDS = ("uniform", "aligned")

#: Section kinds.
SECTION_KINDS = ("mesh", "fault", "hyperplane")

#: Fewest RK4 steps per base period accepted (a coarser step is no
#: integration of a gear mesh, whatever the model).
MIN_STEPS_PER_PERIOD = 4


def check_int(name: str, value: Any, lo: int, unit: str = "-", hi: int | None = None) -> int:
    """``value`` as an int in ``[lo, hi]``; numpy integers are accepted,
    bools and non-integral numbers are not.

    Raises
    ------
    InputError
        Naming ``name``, the value, the unit and the allowed range.
    """
    allowed = f"an integer >= {lo}" + (f" and <= {hi}" if hi is not None else "")
    if isinstance(value, (bool, np.bool_)):
        raise InputError(f"{name} = {value!r} ({unit}): must be {allowed}")
    if isinstance(value, (int, np.integer)):
        iv = int(value)
    elif isinstance(value, (float, np.floating)) and math.isfinite(value) and float(value).is_integer():
        iv = int(value)
    else:
        raise InputError(f"{name} = {value!r} ({unit}): must be {allowed}")
    if iv < lo or (hi is not None and iv > hi):
        raise InputError(f"{name} = {value!r} ({unit}): must be {allowed}")
    return iv


def check_float(name: str, value: Any, unit: str = "-", *, lo: float | None = None, hi: float | None = None,
                lo_open: bool = False, hi_open: bool = False) -> float:
    """``value`` as a finite float in the given range (open or closed ends).

    Raises
    ------
    InputError
        Naming ``name``, the value, the unit and the allowed range.
    """
    parts = []
    if lo is not None:
        parts.append(("> " if lo_open else ">= ") + f"{lo:g}")
    if hi is not None:
        parts.append(("< " if hi_open else "<= ") + f"{hi:g}")
    allowed = "a finite number" + (" " + " and ".join(parts) if parts else "")
    if isinstance(value, (bool, np.bool_)):
        raise InputError(f"{name} = {value!r} ({unit}): must be {allowed}")
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{name} = {value!r} ({unit}): must be {allowed}") from None
    bad = not math.isfinite(v)
    if lo is not None:
        bad |= v <= lo if lo_open else v < lo
    if hi is not None:
        bad |= v >= hi if hi_open else v > hi
    if bad:
        raise InputError(f"{name} = {value!r} ({unit}): must be {allowed}")
    return v


@dataclass(frozen=True)
class RK4:
    """Fixed-step classical Runge-Kutta over whole base periods.

    Parameters
    ----------
    steps_per_period : int
        ``S`` steps per base period (``h = T(p) / S``), ``>= 4``; default
        256, the paper's order of resolution.
    grid : {"aligned", "uniform"}
        ``"aligned"`` (default): still ``S`` steps per base period, spread
        over the pieces between the excitation's breakpoints, so every jump
        of the TVMS is a step boundary (fourth order again across the
        jumps; needs ``S`` at least the pieces per base period).
        ``"uniform"``: equal steps (the paper's scheme; first order where
        the TVMS jumps inside a step).  On a system without breakpoints the
        two are the same steps.
    compiled : bool
        Generate C, compile it (``gcc -O3``) and cache it by content hash
        (default); falls back to the interpreted CasADi graph with one
        warning when no compiler works.  ``False``: the interpreted graph.
    cache_dir : str, optional
        Compiled-code cache (default ``$CASGEAR_CACHE_DIR`` or
        ``~/.cache/casgear``).
    block_periods : int
        Minimum base periods per compiled call (rounded up to whole
        excitation periods).
    events : bool
        ``True`` (default): the event-located step -- a step in which a
        switching function of the state (``fmax``/``fmin``/``fabs``/``sign``/
        comparisons found in the rhs: ``System.switching``) changes sign is
        split at the located crossing, so the map stays fourth order across
        contact changes (:mod:`casgear.solve.events`, docs/events.md).
        ``False``: the plain fixed grid (the paper's scheme, first order
        across a contact change).  A smooth system runs the plain map either
        way.

    Examples
    --------
    >>> RK4(steps_per_period=512, grid="aligned")
    RK4(steps_per_period=512, grid='aligned', compiled=True, cache_dir=None, block_periods=64, events=True)
    """

    steps_per_period: int = 256
    grid: str = "aligned"
    compiled: bool = True
    cache_dir: str | None = None
    block_periods: int = 64
    events: bool = True

    #: Name of the method family (results record it).
    kind = "rk4"

    def __post_init__(self):
        object.__setattr__(self, "steps_per_period",
                           check_int("steps_per_period", self.steps_per_period, MIN_STEPS_PER_PERIOD,
                                     "RK4 steps per base period"))
        if self.grid not in GRIDS:
            raise InputError(f"grid = {self.grid!r}: must be one of {', '.join(repr(g) for g in GRIDS)}")
        if not isinstance(self.compiled, (bool, np.bool_)):
            raise InputError(f"compiled = {self.compiled!r}: must be True or False")
        object.__setattr__(self, "compiled", bool(self.compiled))
        if self.cache_dir is not None:
            object.__setattr__(self, "cache_dir", str(self.cache_dir))
        object.__setattr__(self, "block_periods", check_int("block_periods", self.block_periods, 1, "base periods"))
        if not isinstance(self.events, (bool, np.bool_)):
            raise InputError(f"events = {self.events!r}: must be True (event-located step) or False (plain grid)")
        object.__setattr__(self, "events", bool(self.events))

    @property
    def method(self) -> str:
        """``"compiled"`` or ``"rk4"`` (interpreted)."""
        return "compiled" if self.compiled else "rk4"

    def build(self, system):
        """The :class:`casgear.solve.PeriodMap` of ``system`` with these settings."""
        from casgear.solve.rk4 import period_map

        return period_map(system, self)

    def as_dict(self) -> dict[str, Any]:
        return {"integrator": "RK4", **asdict(self)}


@dataclass(frozen=True)
class CVODES:
    """Adaptive SUNDIALS CVODES (BDF, Newton), for accuracy checks.

    Parameters
    ----------
    rtol, atol : float
        Relative and absolute tolerances on the states, in ``(0, 1)``.
    max_num_steps : int
        CVODES' internal step limit per output interval.
    excitation : {"auto", "table", "exact"} or other modes of
        :class:`casgear.solve.CvodesMap`
        How the excitation enters continuous time (see ``CvodesMap``).
    dense_points : int
        Points per base period of dense output (``simulate(dense=True)``).
    """

    rtol: float = 1e-10
    atol: float = 1e-12
    max_num_steps: int = 200000
    excitation: str = "auto"
    dense_points: int = 256

    kind = "cvodes"

    def __post_init__(self):
        object.__setattr__(self, "rtol", check_float("rtol", self.rtol, "-", lo=0, hi=1, lo_open=True, hi_open=True))
        object.__setattr__(self, "atol", check_float("atol", self.atol, "state units", lo=0, lo_open=True))
        object.__setattr__(self, "max_num_steps", check_int("max_num_steps", self.max_num_steps, 1, "steps"))
        if not isinstance(self.excitation, str):
            raise InputError(f"excitation = {self.excitation!r}: must be a string (see CvodesMap)")
        object.__setattr__(self, "dense_points", check_int("dense_points", self.dense_points, 1,
                                                           "points per base period"))

    @property
    def method(self) -> str:
        return "cvodes"

    @property
    def steps_per_period(self) -> int:
        """The dense-output grid (points per base period)."""
        return self.dense_points

    def build(self, system):
        """The :class:`casgear.solve.CvodesMap` of ``system``."""
        from casgear.solve.cvodes import CvodesMap

        m = CvodesMap(system, rtol=self.rtol, atol=self.atol, excitation=self.excitation,
                      max_num_steps=self.max_num_steps)
        m._settings = self  # keeps dense_points
        return m

    def as_dict(self) -> dict[str, Any]:
        return {"integrator": "CVODES", **asdict(self)}


def as_integrator(value: Any = None):
    """Settings from what a verb's ``integrator`` keyword accepts.

    Parameters
    ----------
    value : None, RK4, CVODES, str, or a built map
        None: ``RK4()`` (compiled, 256 steps).  ``"compiled"``: ``RK4()``;
        ``"rk4"``: ``RK4(compiled=False)``; ``"cvodes"``: ``CVODES()``.  A
        built :class:`~casgear.solve.PeriodMap` or
        :class:`~casgear.solve.CvodesMap` is returned as is (its
        ``settings`` say what it is).

    Raises
    ------
    InputError
        Anything else.
    """
    if value is None:
        return RK4()
    if isinstance(value, (RK4, CVODES)):
        return value
    if isinstance(value, str):
        table = {"compiled": RK4, "rk4": lambda: RK4(compiled=False), "cvodes": CVODES}
        if value not in table:
            raise InputError(f"integrator = {value!r}: must be an RK4(...) or CVODES(...) object, "
                             f"or one of 'compiled', 'rk4', 'cvodes'")
        return table[value]()
    if hasattr(value, "settings") and isinstance(getattr(value, "settings"), (RK4, CVODES)):
        return value  # a built map
    raise InputError(f"integrator = {value!r}: must be an RK4(...) or CVODES(...) object, a map built from "
                     f"one, or one of 'compiled', 'rk4', 'cvodes'")


@dataclass(frozen=True, eq=False)
class Section:
    """Where Poincaré samples are taken.

    Parameters
    ----------
    kind : {"mesh", "fault", "hyperplane"}
        ``"mesh"``: stroboscopic, one sample every base (mesh) period, at
        ``tau = c T(p)``.  ``"fault"``: one sample every excitation period
        (``period_cycles`` base periods, 18 for a chipped 18-tooth sun), at
        ``tau`` a multiple of ``period_cycles * T`` -- a fixed phase of the
        fault excitation.  ``"hyperplane"``: crossings of ``x[state] =
        value`` in ``direction`` (simulate only; from the dense output).
    state : str or int, optional
        The hyperplane's state (name or index).
    value : float
        The hyperplane's level.
    direction : {+1, -1, 0}
        Crossings upwards, downwards or both.

    Motion periods ("period-n") count in the section that produced the
    samples, and every label says which.
    """

    kind: str = "mesh"
    state: str | int | None = None
    value: float = 0.0
    direction: int = 1

    def __post_init__(self):
        if self.kind not in SECTION_KINDS:
            raise InputError(f"section = {self.kind!r}: must be one of {', '.join(repr(k) for k in SECTION_KINDS)}")
        if self.kind == "hyperplane":
            if self.state is None:
                raise InputError("section 'hyperplane': give state= (a state name or index)")
            if self.direction not in (-1, 0, 1):
                raise InputError(f"section direction = {self.direction!r}: must be +1, -1 or 0")
            object.__setattr__(self, "value", check_float("section value", self.value, "state units"))
        elif self.state is not None:
            raise InputError(f"section {self.kind!r}: state= is only for the 'hyperplane' section")

    @property
    def stroboscopic(self) -> bool:
        return self.kind in ("mesh", "fault")

    def every(self, system) -> int:
        """Base periods between two samples (mesh: 1, fault: ``period_cycles``)."""
        if self.kind == "fault":
            return int(system.period_cycles)
        if self.kind == "mesh":
            return 1
        raise InputError("section 'hyperplane': samples are not periodic in base periods")

    def __str__(self) -> str:
        return self.kind

    def __eq__(self, other) -> bool:
        """Equal to a section with the same fields, and to its kind (``"mesh"``)."""
        if isinstance(other, str):
            return self.kind == other
        if isinstance(other, Section):
            return (self.kind, self.state, self.value, self.direction) == \
                (other.kind, other.state, other.value, other.direction)
        return NotImplemented

    def __hash__(self) -> int:
        return hash(self.kind)

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def as_section(value: Any = "mesh", *, stroboscopic: bool = False) -> Section:
    """A :class:`Section` from a section or its kind.

    Parameters
    ----------
    stroboscopic : bool
        Accept only "mesh" and "fault" (verbs that sample by period).
    """
    sec = value if isinstance(value, Section) else Section(value) if isinstance(value, str) else None
    if sec is None:
        raise InputError(f"section = {value!r}: must be 'mesh', 'fault' or a Section(...)")
    if stroboscopic and not sec.stroboscopic:
        raise InputError(f"section = {sec.kind!r}: this analysis samples once per period; use 'mesh' or 'fault'")
    return sec
