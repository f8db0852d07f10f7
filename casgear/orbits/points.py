"""Continuation settings and special points (the engine's and the branch's vocabulary)."""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from casgear.errors import InputError
from casgear.orbits.kinds import SPECIAL_KINDS, Kind
from casgear.solve.settings import check_float, check_int

__all__ = ["ContinuationSettings", "SpecialPoint", "kinds_of"]


def kinds_of(detect) -> tuple[str, ...]:
    """The kinds to detect from ``True``/``None`` (all), ``False`` (none), a
    kind or a sequence of kinds; InputError otherwise."""
    if detect is True or detect is None:
        return SPECIAL_KINDS
    if detect is False:
        return ()
    if isinstance(detect, str):
        detect = [detect]
    try:
        items = list(detect)
    except TypeError:
        raise InputError(f"detect = {detect!r}: must be True, False, a kind or a list of kinds "
                         f"({', '.join(SPECIAL_KINDS)})") from None
    out = []
    for k in items:
        if not isinstance(k, str) or k not in SPECIAL_KINDS:
            raise InputError(f"detect: {k!r} is not a kind of special point; allowed: {', '.join(SPECIAL_KINDS)}")
        out.append(Kind(k).value)
    return tuple(dict.fromkeys(out))


@dataclass(frozen=True)
class ContinuationSettings:
    """Step control, tolerances and detection of :func:`~casgear.orbits.continuation` (frozen, validated).

    Parameters
    ----------
    ds : float
        First step (arclength metric of docs/continuation.md).
    ds_min, ds_max : float
        Step bounds.  Below ``ds_min`` a failing corrector stops the direction.
    max_steps : int
        Accepted steps per direction; a direction that uses them all before a
        bound is incomplete (stop ``max-steps``, branch status ``not-converged``).
    theta : float
        Weight of the state in the arclength metric, in (0, 1).
    tol : float
        Corrector convergence: ``max|F| <= tol (1 + max|x|)`` and the
        arclength condition to ``tol``.
    max_iter : int
        Corrector (Newton) iterations.
    grow, shrink : float
        Step factors after a fast (``<= fast_iter`` iterations) or slow
        (``>= slow_iter``) corrector (in between: ``1 + (grow - 1) / 5``); a
        failed one halves the step.
    fast_iter, slow_iter : int
    max_angle : float
        Largest angle (rad) between consecutive tangents; a larger one is
        rejected (the step halved) unless the step is already ``ds_min``.
    max_dmu : float
        Largest move of a multiplier (matched by proximity) in one step,
        times the orbit's number of base periods, so that two crossings close
        together (a period doubling and its reverse) are not stepped over; as
        for the angle, three rejections in a row accept the step (a
        non-smooth map's multipliers jump).
    scan : int, optional
        Interior points at which a step is sampled before the search for
        special points when a multiplier is near the unit circle (within
        0.1); default 0.
    near_step : float, optional
        Largest parameter step (relative to ``max(1, |lam|)``) while a
        multiplier is within 0.15 of the unit circle; default none.  (For a
        map whose multipliers jump where a contact change crosses a stage
        time, the plain RK4 grid: a crossing and its return can both fall
        inside a longer step.)
    loc_tol : float
        Localisation: relative bracket width in the parameter.
    loc_max_iter : int
        Localisation trials per special point.
    detect : tuple of str
        Kinds to detect and localise (:data:`~casgear.orbits.SPECIAL_KINDS`).
    closed_loop : bool
        Stop when the branch returns to its start.
    max_switch : int
        Period-doubling branch switches per branch (cascades).
    """

    ds: float = 0.01
    ds_min: float = 1e-6
    ds_max: float = 0.5
    max_steps: int = 400
    theta: float = 0.5
    tol: float = 1e-11
    max_iter: int = 8
    grow: float = 1.5
    shrink: float = 0.7
    fast_iter: int = 3
    slow_iter: int = 6
    max_angle: float = 0.35
    max_dmu: float = 0.2
    scan: int | None = None
    near_step: float | None = None
    loc_tol: float = 1e-12
    loc_max_iter: int = 60
    detect: tuple[str, ...] = SPECIAL_KINDS
    closed_loop: bool = True
    max_switch: int = 4

    def __post_init__(self):
        f = lambda n, v, **kw: object.__setattr__(self, n, check_float(n, v, "-", **kw))  # noqa: E731
        f("ds", self.ds, lo=0, lo_open=True)
        f("ds_min", self.ds_min, lo=0, lo_open=True)
        f("ds_max", self.ds_max, lo=0, lo_open=True)
        if not self.ds_min <= self.ds <= self.ds_max:
            raise InputError(f"ds = {self.ds:g} (arclength): must lie in [ds_min, ds_max] = "
                             f"[{self.ds_min:g}, {self.ds_max:g}]")
        object.__setattr__(self, "max_steps", check_int("max_steps", self.max_steps, 1, "steps", hi=10 ** 7))
        f("theta", self.theta, lo=0, hi=1, lo_open=True, hi_open=True)
        f("tol", self.tol, lo=0, lo_open=True)
        object.__setattr__(self, "max_iter", check_int("max_iter", self.max_iter, 1, "iterations", hi=10 ** 4))
        f("grow", self.grow, lo=1)
        f("shrink", self.shrink, lo=0, hi=1, lo_open=True)
        object.__setattr__(self, "fast_iter", check_int("fast_iter", self.fast_iter, 0, "iterations"))
        object.__setattr__(self, "slow_iter", check_int("slow_iter", self.slow_iter, 1, "iterations"))
        f("max_angle", self.max_angle, lo=0, hi=math.pi, lo_open=True)
        f("max_dmu", self.max_dmu, lo=0, lo_open=True)
        if self.scan is not None:
            object.__setattr__(self, "scan", check_int("scan", self.scan, 0, "points", hi=1000))
        if self.near_step is not None:
            f("near_step", self.near_step, lo=0)
        f("loc_tol", self.loc_tol, lo=0, lo_open=True)
        object.__setattr__(self, "loc_max_iter", check_int("loc_max_iter", self.loc_max_iter, 1, "trials", hi=10 ** 4))
        object.__setattr__(self, "detect", kinds_of(self.detect))
        if not isinstance(self.closed_loop, (bool, np.bool_)):
            raise InputError(f"closed_loop = {self.closed_loop!r}: must be True or False")
        object.__setattr__(self, "closed_loop", bool(self.closed_loop))
        object.__setattr__(self, "max_switch", check_int("max_switch", self.max_switch, 0, "branches", hi=1000))

    def as_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["detect"] = list(self.detect)
        return d


@dataclass(eq=False)
class SpecialPoint:
    """A localised special point of a branch.

    Attributes
    ----------
    kind : Kind
        One of :data:`~casgear.orbits.SPECIAL_KINDS` (a string enum: compares
        equal to its text).
    value : float
        The parameter at the localised point (grazing: where the extremum
        touches the level).
    orbit : PeriodicOrbit
        The orbit there (grazing: the last corrected orbit on the side where
        the excursion exists, within ``error`` of ``value``).
    s : float
        Arclength along the branch.
    index : int
        Index in ``branch.points`` of the point before it.
    multiplier : complex
        The critical multiplier (NaN for a grazing).
    angle : float
        ``arg`` of the critical multiplier (Neimark-Sacker: the rotation per
        period; pi at a period doubling, 0 at a fold or branch point).
    multiplicity : int
        Number of multipliers crossing together (symmetric gear sets: ``N - 1``
        equal planet-mode multipliers cross at one parameter value).
    error : float
        An estimate of ``|value - exact|`` (docs/continuation.md, "Error of a
        special point"): the localisation's bracket and, where estimated
        (folds, multiplier crossings, grazings), the discretisation's share
        and the corrector's tolerance.
    converged : bool
        The localisation met its tolerance.
    mesh : str or None
        Grazing: the dead zone (the mesh, e.g. ``"sp1"``) whose depth the
        localisation followed; ``meshes`` all that graze together, in the
        system's order of its dead zones (a set: which one was found first
        does not show).
    flank : {"drive", "back"} or None
        Grazing: the dead-zone edge ``d = +b`` ("drive") or the back flank ``d = -b``.
    event : str or None
        Grazing: ``contact-loss``, ``impact``, ``back-contact`` or ``back-release``.
    appears : {"increasing", "decreasing"} or None
        Grazing: on which side of ``value`` (in the parameter) the event exists.
    info : dict
        Test function, trials, bordered-determinant change, ...
    """

    kind: str
    value: float
    orbit: Any
    s: float = float("nan")
    index: int = -1
    multiplier: complex = complex("nan")
    angle: float = float("nan")
    multiplicity: int = 1
    error: float = float("nan")
    converged: bool = True
    mesh: str | None = None
    meshes: tuple[str, ...] = ()
    flank: str | None = None
    event: str | None = None
    appears: str | None = None
    info: dict = field(default_factory=dict)
    _pt: Any = field(default=None, repr=False)

    def __post_init__(self):
        self.kind = Kind.of(self.kind)

    def summary(self) -> dict[str, Any]:
        mu = self.multiplier
        return {"kind": str(self.kind), "value": float(self.value), "s": float(self.s), "index": int(self.index),
                "multiplier_re": float(np.real(mu)), "multiplier_im": float(np.imag(mu)),
                "multiplier_abs": float(abs(mu)), "angle": float(self.angle), "multiplicity": int(self.multiplicity),
                "error": float(self.error), "converged": bool(self.converged), "mesh": self.mesh or "",
                "meshes": ",".join(self.meshes), "flank": self.flank or "", "event": self.event or "",
                "appears": self.appears or "", "periods": int(self.orbit.periods) if self.orbit is not None else 0}

    def at(self, param: str = "lambda", fmt: str = ".10g") -> str:
        """``omega = 0.5393721852``, or with ``(not localised: within 4.2e-04)``
        where the localisation did not converge (its error is then the
        interval it left): the value as the CLI and the report write it."""
        out = f"{param} = {self.value:{fmt}}"
        if not self.converged:
            out += f" (not localised: within {self.error:.1e})"
        return out

    def describe(self, param: str = "lambda") -> str:
        """One line, e.g. ``period-doubling of the period-1 orbit at omega = 0.5371 (mu = -1)``."""
        v = self.at(param)
        if self.kind == Kind.GRAZING:
            return (f"grazing at {v}: {self.event} on {','.join(self.meshes) or self.mesh} ({self.flank} edge), "
                    f"for {self.appears} {param}")
        extra = ""
        if self.kind == Kind.NEIMARK_SACKER:
            extra = f", angle {self.angle:.6g} rad"
        if self.multiplicity > 1:
            extra += f", multiplicity {self.multiplicity}"
        per = f"period-{self.orbit.periods} " if self.orbit is not None else ""
        return f"{self.kind} of the {per}orbit at {v} (mu = {self.multiplier:.6g}{extra})"
