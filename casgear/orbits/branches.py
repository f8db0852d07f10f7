"""Pseudo-arclength continuation of periodic orbits, with detection and
localisation of their bifurcations and of the gearbox's grazings.

::

    from casgear.orbits import find_orbit, continuation
    orbit = find_orbit(system, {"omega": 0.3, "backlash": 2.0})
    branch = continuation(orbit, "omega", (0.3, 0.7), switch_pd=3)
    branch.points            # PeriodicOrbit each, in order along the branch
    branch.special_points    # fold, period-doubling, neimark-sacker, branch-point, grazing
    branch.frame()           # one row per orbit (and per special point)
    pd_cascade(branch)       # the period-doubling cascade and its ratios

The four roles of BifurcationKit.jl: the *problem* is the orbit one starts
from (its System, parameter vector, ``periods``, ``cycle0``) and the name of
the parameter; the *method* is the orbit's (shooting on the RK4 map,
multiple shooting or collocation, with the orbit's settings); the
*settings* are :class:`ContinuationSettings` (frozen, validated); the
*results* are :class:`Branch` and :class:`SpecialPoint`.

Conventions
-----------
* **Unknowns and metric.**  A point of a branch is ``u = (w, lam)``, ``w``
  the discretisation's unknowns (shooting: the start state ``x0``), ``lam``
  the parameter.  Arclength is measured in ``(x0, lam)`` only, with
  ``<u, v> = theta/nx x0_u . x0_v + (1 - theta) lam_u lam_v`` (``theta`` in
  the settings, default 0.5); steps ``ds`` are in that norm.
* **Direction.**  The branch is followed in both directions from the start
  unless ``direction`` says otherwise; "forward" is the direction in which
  the parameter increases *at the start*.  ``branch.points`` runs from the
  far end of the backward half to the far end of the forward half;
  ``branch.s`` is the arclength, 0 at the start, negative backward.
* **Special points** (:data:`SPECIAL_KINDS`) are detected between
  consecutive points and *localised* by a secant/bisection (Illinois) on a
  test function, with a pseudo-arclength corrector at every trial (on the
  hyperplane orthogonal to the tangent of the point before, at distance
  ``sigma``):

  ==================  ==============================================  ==========================
  kind                detected by                                     localised on
  ==================  ==============================================  ==========================
  ``fold``            the parameter component of the tangent          ``t_lam = 0``
                      changes sign (a multiplier crosses +1)
  ``branch-point``    a multiplier crosses +1 and the parameter does  ``|mu| - 1`` of it
                      not turn back (the bordered Jacobian's
                      determinant changes sign when it is simple)
  ``period-doubling`` a real multiplier crosses -1                    ``|mu| - 1`` of it
  ``neimark-sacker``  a complex pair crosses the unit circle          ``|mu| - 1`` of the pair
  ``grazing``         an extremum of a mesh deflection reaches        see "Grazing"
                      ``+-b`` (a contact change appears or vanishes)
  ==================  ==============================================  ==========================

  ``SpecialPoint.value`` is the parameter at the localised point and
  ``SpecialPoint.error`` the width of the last bracket in the parameter (an
  estimate of the localisation error; for a fold the parameter is
  stationary there, so its error is much smaller than the bracket in
  arclength suggests).  Multipliers are matched between consecutive points
  by proximity; crossings of several equal multipliers (the identical
  planets of a symmetric gear set) are one special point with
  ``multiplicity`` > 1.
* **Grazing.**  ``value`` is the parameter at which the orbit's extremum of
  a mesh deflection touches the dead-zone edge (``d = +b``, ``flank
  "drive"``) or the back flank (``d = -b``, ``flank "back"``); ``event``
  says what appears on the side ``appears`` ("increasing" or "decreasing"
  parameter): ``contact-loss`` (a separation from the drive flank),
  ``impact`` (a drive contact from separation), ``back-contact``,
  ``back-release``.  Shooting tests the orbit's global extrema (from the RK4
  steps, parabola-refined); collocation follows the contact signature and
  finds every grazing, global or local: where the number of events of a
  mesh changes between two points, the short excursion on one side is
  shrunk to zero (its duration squared is linear in the parameter) by
  one-sided Newton steps from the side where it exists, and the branch goes
  on with the new signature.
* **Failures.**  A corrector that does not converge (``ConvergenceError``
  inside) halves the step; below ``ds_min`` the direction stops and
  ``branch.status`` is ``not-converged`` with a message (the parameter, the
  step, why).  Other stops: the parameter bounds (the last point is
  corrected onto the bound), ``max_steps`` (per direction), a closed loop
  (the branch returns to its start), a period-doubled branch merging back
  into its parent.
"""
from __future__ import annotations

import json
import math
import time
from dataclasses import asdict, dataclass, field
from typing import Any, Callable, Iterable, Sequence

import numpy as np

from casgear.errors import ConvergenceError, InputError, Status
from casgear.orbits.orbit import PeriodicOrbit
from casgear.solve.settings import check_float, check_int

__all__ = [
    "SPECIAL_KINDS",
    "ContinuationSettings",
    "SpecialPoint",
    "Branch",
    "continuation",
    "switch_period_doubling",
    "pd_cascade",
    "period1_branches",
    "switchable",
    "switch_order",
    "child_label",
]

#: The kinds of special points (module docstring).
SPECIAL_KINDS = ("fold", "period-doubling", "neimark-sacker", "branch-point", "grazing")

_DIRECTIONS = {"both": (1, -1), "forward": (1,), "up": (1,), "+": (1,), "backward": (-1,), "down": (-1,), "-": (-1,)}

#: Multipliers closer than this (relative) to each other are one crossing.
_SAME_MU = 1e-6


@dataclass(frozen=True)
class ContinuationSettings:
    """Step control, tolerances and detection of :func:`continuation` (frozen, validated).

    Parameters
    ----------
    ds : float
        First step (arclength metric of the module docstring).
    ds_min, ds_max : float
        Step bounds.  Below ``ds_min`` a failing corrector stops the direction.
    max_steps : int
        Accepted steps per direction.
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
        times the orbit's number of base periods, so
        that two crossings close together (a period doubling and its
        reverse) are not stepped over; as for the angle, three rejections
        in a row accept the step (a non-smooth map's multipliers jump).
    scan : int, optional
        Interior points at which a step is sampled before the search for
        special points when a multiplier is near the unit circle (within
        0.1); default 0.
    near_step : float, optional
        Largest parameter step (relative to ``max(1, |lam|)``) while a
        multiplier is within 0.15 of the unit circle (the first step too); default 5e-4 for
        shooting, none for collocation.  The RK4 map's multipliers jump by
        O(h) where a contact change crosses a stage time (measured 0.08 on
        the gearbox at 256 steps per period: a saw-tooth in the parameter),
        so a crossing and its return can both fall inside a longer step.
    loc_tol : float
        Localisation: relative bracket width in the parameter.
    loc_max_iter : int
        Localisation trials per special point.
    detect : tuple of str
        Kinds to detect and localise (:data:`SPECIAL_KINDS`).
    closed_loop : bool
        Stop when the branch returns to its start.
    max_switch : int
        Period-doubling branch switches per branch (cascades).
    """

    ds: float = 0.01
    ds_min: float = 1e-6
    ds_max: float = 0.05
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
        object.__setattr__(self, "max_steps", check_int("max_steps", self.max_steps, 1, "steps"))
        f("theta", self.theta, lo=0, hi=1, lo_open=True, hi_open=True)
        f("tol", self.tol, lo=0, lo_open=True)
        object.__setattr__(self, "max_iter", check_int("max_iter", self.max_iter, 1, "iterations"))
        f("grow", self.grow, lo=1)
        f("shrink", self.shrink, lo=0, hi=1, lo_open=True)
        object.__setattr__(self, "fast_iter", check_int("fast_iter", self.fast_iter, 0, "iterations"))
        object.__setattr__(self, "slow_iter", check_int("slow_iter", self.slow_iter, 1, "iterations"))
        f("max_angle", self.max_angle, lo=0, hi=math.pi, lo_open=True)
        f("max_dmu", self.max_dmu, lo=0, lo_open=True)
        if self.scan is not None:
            object.__setattr__(self, "scan", check_int("scan", self.scan, 0, "points"))
        if self.near_step is not None:
            f("near_step", self.near_step, lo=0)
        f("loc_tol", self.loc_tol, lo=0, lo_open=True)
        object.__setattr__(self, "loc_max_iter", check_int("loc_max_iter", self.loc_max_iter, 1, "trials"))
        object.__setattr__(self, "detect", _kinds(self.detect))
        object.__setattr__(self, "closed_loop", bool(self.closed_loop))
        object.__setattr__(self, "max_switch", check_int("max_switch", self.max_switch, 0, "branches"))

    def as_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["detect"] = list(self.detect)
        return d


def _kinds(detect) -> tuple[str, ...]:
    if detect is True or detect is None:
        return SPECIAL_KINDS
    if detect is False:
        return ()
    if isinstance(detect, str):
        detect = [detect]
    out = []
    for k in detect:
        if k not in SPECIAL_KINDS:
            raise InputError(f"detect: {k!r} is not a kind of special point; allowed: {', '.join(SPECIAL_KINDS)}")
        out.append(k)
    return tuple(dict.fromkeys(out))


# ---------------------------------------------------------------------------
# results
# ---------------------------------------------------------------------------
@dataclass(eq=False)
class SpecialPoint:
    """A localised special point of a branch.

    Attributes
    ----------
    kind : str
        One of :data:`SPECIAL_KINDS`.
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
        Number of multipliers crossing together (symmetric gear sets).
    error : float
        Width of the last localisation bracket in the parameter.
    converged : bool
        The localisation met its tolerance.
    mesh : str or None
        Grazing: the switching variable (the mesh, e.g. ``"sp1"``);
        ``meshes`` all that graze together.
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
    orbit: PeriodicOrbit | None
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

    def summary(self) -> dict[str, Any]:
        mu = self.multiplier
        return {"kind": self.kind, "value": float(self.value), "s": float(self.s), "index": int(self.index),
                "multiplier_re": float(np.real(mu)), "multiplier_im": float(np.imag(mu)),
                "multiplier_abs": float(abs(mu)), "angle": float(self.angle), "multiplicity": int(self.multiplicity),
                "error": float(self.error), "converged": bool(self.converged), "mesh": self.mesh or "",
                "meshes": ",".join(self.meshes), "flank": self.flank or "", "event": self.event or "",
                "appears": self.appears or "", "periods": int(self.orbit.periods) if self.orbit is not None else 0}

    def describe(self, param: str = "lambda") -> str:
        """One line, e.g. ``period-doubling at omega = 0.5371 (mu = -1, |mu|-1 < 1e-12)``."""
        v = f"{param} = {self.value:.10g}"
        if self.kind == "grazing":
            return (f"grazing at {v}: {self.event} on {','.join(self.meshes) or self.mesh} ({self.flank} edge), "
                    f"for {self.appears} {param}")
        extra = ""
        if self.kind == "neimark-sacker":
            extra = f", angle {self.angle:.6g} rad"
        if self.multiplicity > 1:
            extra += f", multiplicity {self.multiplicity}"
        per = f"period-{self.orbit.periods} " if self.orbit is not None else ""
        return f"{self.kind} of the {per}orbit at {v} (mu = {self.multiplier:.6g}{extra})"


@dataclass(eq=False)
class Branch:
    """A branch of periodic orbits (the result of :func:`continuation`).

    Attributes
    ----------
    system : System
    param : str
        The continuation parameter.
    bounds : (float, float)
    method : str
        The orbit method (``shooting``, ``multiple-shooting``, ``collocation``).
    periods : int
        Base periods of every orbit of the branch.
    points : list of PeriodicOrbit
        In order along the branch (module docstring, "Direction").
    s : ndarray
        Arclength of every point (0 at the start).
    special_points : list of SpecialPoint
        In order along the branch.
    status : Status
        ``ok``, or ``not-converged`` when a direction stopped on a failing
        corrector (``stops`` says which and why).
    stops : dict
        ``{"forward": reason, "backward": reason}``: ``bound``, ``max-steps``,
        ``closed-loop``, ``merged``, or the corrector failure.
    settings : ContinuationSettings
    children : list of Branch
        Branches switched to from this one's period doublings.
    parent : SpecialPoint or None
        The period doubling this branch was switched from.
    label : str
        ``"P1"``, ``"P1>P2"``, ... (period and ancestry).
    seconds : float
    """

    system: Any = field(repr=False)
    param: str
    bounds: tuple[float, float]
    method: str
    periods: int
    points: list[PeriodicOrbit]
    s: np.ndarray
    special_points: list[SpecialPoint]
    status: Status
    stops: dict[str, str]
    settings: ContinuationSettings
    p: np.ndarray = field(repr=False, default=None)
    cycle0: int = 0
    children: list["Branch"] = field(default_factory=list, repr=False)
    parent: SpecialPoint | None = field(default=None, repr=False)
    label: str = "P1"
    seconds: float = 0.0
    _records: list[dict] = field(default_factory=list, repr=False)
    _pts: list[Any] = field(default_factory=list, repr=False)
    _method: Any = field(default=None, repr=False)

    @property
    def ok(self) -> bool:
        return self.status.ok

    @property
    def values(self) -> np.ndarray:
        """The parameter along the branch."""
        return np.array([r["value"] for r in self._records])

    def all_branches(self) -> list["Branch"]:
        """This branch and its descendants (depth first)."""
        out = [self]
        for c in self.children:
            out += c.all_branches()
        return out

    def special(self, kind: str) -> list[SpecialPoint]:
        """Special points of one kind."""
        if kind not in SPECIAL_KINDS:
            raise InputError(f"kind = {kind!r}: must be one of {', '.join(SPECIAL_KINDS)}")
        return [sp for sp in self.special_points if sp.kind == kind]

    # --- tables -------------------------------------------------------------
    def frame(self):
        """Tidy table: one row per orbit of the branch (``point_type``
        "regular") and per special point ("special"), in order of ``s``.

        Columns: ``branch``, ``point_type``, ``step`` (index of the regular
        point, of the one before for special rows), ``s``, ``value`` and a
        column named after the parameter (the same numbers), ``periods``,
        ``method``, ``special`` (kind or ""), ``stable``, ``instability``,
        ``n_unstable``, ``mu_max_abs``, ``mu_max_arg`` (the largest
        multiplier's modulus and argument), ``t_param`` (parameter component
        of the unit tangent), ``residual``, ``<mesh>_min``/``<mesh>_max`` (the
        orbit's extrema of every mesh deflection, named after the output
        ``dte_<mesh>`` when the system has it: the DTE), and ``x0_<state>``.
        """
        import pandas as pd

        rows = []
        for r in self._records:
            rows.append({**{k: v for k, v in r.items() if not k.startswith("_")}, "point_type": "regular"})
        for sp in self.special_points:
            rec = _record(self, sp._pt, sp.orbit, sp.index, sp.s) if sp._pt is not None else {}
            rec = {k: v for k, v in rec.items() if not k.startswith("_")}
            rec.update(point_type="special", special=sp.kind, value=float(sp.value))
            rec[self.param] = float(sp.value)
            rows.append(rec)
        df = pd.DataFrame(rows)
        if len(df):
            df = df.sort_values(["s", "point_type"], kind="stable").reset_index(drop=True)
            df.insert(0, "branch", self.label)
            first = ["branch", "point_type", "step", "s", "value", self.param, "periods", "method", "special"]
            df = df[[c for c in first if c in df] + [c for c in df.columns if c not in first]]
        return df

    def special_frame(self):
        """One row per special point (:meth:`SpecialPoint.summary`) with the branch label."""
        import pandas as pd

        df = pd.DataFrame([sp.summary() for sp in self.special_points])
        if len(df):
            df.insert(0, "branch", self.label)
            df.insert(1, "param", self.param)
        return df

    def poincare_frame(self):
        """One row per Poincaré point of every orbit and special point (the
        brute-force diagram's coordinates): ``branch``, ``point_type``,
        ``special``, ``step``, ``s``, ``value``, the parameter, ``j`` (base
        period), ``cycle``, ``stable``, ``periods``, states and outputs."""
        import pandas as pd

        rows = [(r, "regular", "") for r in self._records]
        for sp in self.special_points:
            if sp._pt is not None and sp.orbit is not None:
                r = _record(self, sp._pt, sp.orbit, sp.index, sp.s)
                r["value"] = float(sp.value)
                rows.append((r, "special", sp.kind))
        rows = [(r, typ, kind) for r, typ, kind in rows if r.get("_poincare")]
        if not rows:
            return pd.DataFrame()
        # one column at a time over all orbits (a frame per orbit and a concat cost ~1 ms each)
        ns = np.array([len(r["_poincare"]["cycle"]) for r, _, _ in rows])
        rep = lambda vals: np.repeat(np.asarray(vals), ns)  # noqa: E731 - one value per orbit, per point
        d = {"branch": np.repeat(self.label, ns.sum()), "point_type": rep([t for _, t, _ in rows]),
             "special": rep([k for _, _, k in rows]), "step": rep([r["step"] for r, _, _ in rows]),
             "s": rep([r["s"] for r, _, _ in rows]), "value": rep([r["value"] for r, _, _ in rows])}
        d[self.param] = d["value"]
        d.update({"j": np.concatenate([np.arange(n) for n in ns]), "stable": rep([r["stable"] for r, _, _ in rows]),
                  "periods": rep([r["periods"] for r, _, _ in rows])})
        for k in rows[0][0]["_poincare"]:
            d[k] = np.concatenate([np.asarray(r["_poincare"][k]) for r, _, _ in rows])
        return pd.DataFrame(d).sort_values(["s", "point_type", "j"], kind="stable", ignore_index=True)

    def metadata(self) -> dict[str, Any]:
        """Provenance and the branch's definition (plain JSON types)."""
        from casgear.io import provenance

        return provenance(self.system, continuation={
            "param": self.param, "bounds": list(self.bounds), "method": self.method, "periods": int(self.periods),
            "cycle0": int(self.cycle0), "p": [float(v) for v in self.p], "label": self.label,
            "settings": self.settings.as_dict(), "status": self.status.code, "message": self.status.message,
            "stops": dict(self.stops), "seconds": float(self.seconds),
            "orbit_settings": (self.points[0].settings.as_dict() if self.points and
                               hasattr(self.points[0].settings, "as_dict") else None),
            "integrator": (self.points[0].integrator.as_dict() if self.points and
                           hasattr(self.points[0].integrator, "as_dict") else None),
            "special_points": [sp.summary() for sp in self.special_points],
            "parent": self.parent.summary() if self.parent is not None else None})

    def save(self, out, name: str | None = None) -> dict[str, Any]:
        """Write ``<name>.parquet`` (:meth:`frame`), ``<name>_special.parquet``
        and ``<name>_poincare.parquet`` into directory ``out`` (each
        atomically, with :meth:`metadata`); ``name`` defaults to the label
        (``>`` becomes ``-``).  Returns the paths."""
        from pathlib import Path

        from casgear.io import safe_filename, write_table

        out = Path(out)
        name = safe_filename(name or self.label.replace(">", "-"), what="branch name")
        meta = self.metadata()
        paths = {"frame": write_table(self.frame(), out / f"{name}.parquet", meta),
                 "special": write_table(self.special_frame(), out / f"{name}_special.parquet", meta),
                 "poincare": write_table(self.poincare_frame(), out / f"{name}_poincare.parquet", meta)}
        return paths


def _record(branch_or_meta, pt, orbit: PeriodicOrbit, step: int, s: float) -> dict[str, Any]:
    """The table row of one point."""
    sysm = orbit.system
    param = branch_or_meta.param
    mu = orbit.multipliers
    mmax = orbit.max_multiplier
    prof = pt.profile if pt is not None else {}
    rec = {"step": int(step), "s": float(s), "value": float(orbit.p[sysm.param_index(param)]),
           param: float(orbit.p[sysm.param_index(param)]), "periods": int(orbit.periods), "method": orbit.method,
           "special": "", "stable": bool(orbit.stable), "instability": orbit.instability,
           "n_unstable": int(np.sum(np.abs(mu) > 1 + 1e-9)), "mu_max_abs": float(abs(mmax)),
           "mu_max_arg": float(np.angle(mmax)), "t_param": float(pt.tl) if pt is not None else float("nan"),
           "residual": float(orbit.residual)}
    outs = set(sysm.output_names)
    for nm, (lo, hi) in prof.get("extrema", {}).items():
        col = f"dte_{nm}" if f"dte_{nm}" in outs else nm
        rec[f"{col}_min"], rec[f"{col}_max"] = float(lo), float(hi)
    for i, st in enumerate(sysm.states):
        rec[f"x0_{st}"] = float(orbit.x0[i])
    rec["_poincare"] = prof.get("poincare")
    return rec


# ---------------------------------------------------------------------------
# internal point
# ---------------------------------------------------------------------------
class _Pt:
    """An accepted (or trial) point: the method's context and unknowns, the
    linearisation there, the unit tangent in ``(x0, lam)`` and ``w``."""

    __slots__ = ("ctx", "w", "lam", "lin", "x0", "tx", "tl", "tw", "mu", "det", "iters", "s", "_profile",
                 "_orbit", "meth", "key")

    def __init__(self, meth, ctx, w, lam, lin, iters=0):
        self.meth, self.ctx, self.w, self.lam, self.lin, self.iters = meth, ctx, w, float(lam), lin, iters
        self.x0 = np.asarray(lin.x0, dtype=float).copy()
        self.tx = self.tl = self.tw = None
        self.mu = None
        self.det = 0.0
        self.s = 0.0
        self._profile = None
        self._orbit = None
        self.key = None

    @property
    def profile(self):
        if self._profile is None:
            self._profile = self.meth.profile(self.ctx, self.w, self.lam, self.lin)
        return self._profile

    @property
    def orbit(self) -> PeriodicOrbit:
        if self._orbit is None:
            self._orbit = self.meth.orbit(self.ctx, self.w, self.lam, self.lin, mu=self.mu, iterations=self.iters)
        return self._orbit

    def slim(self):
        """Drop the linearisation's bulk (keep what the orbit and the table need)."""
        if isinstance(self.lin, _Slim):
            return
        _ = self.orbit
        _ = self.profile
        self.lin = _Slim(self.lin)


class _Slim:
    """What remains of a linearisation on a stored point."""

    def __init__(self, lin):
        self.x0 = lin.x0
        self.res = lin.res
        self.Px = lin.Px
        self.Pl = lin.Pl
        self.prob = getattr(lin, "prob", None)


# ---------------------------------------------------------------------------
# the engine
# ---------------------------------------------------------------------------
class _Engine:
    def __init__(self, meth, settings: ContinuationSettings, bounds, param: str, show_progress=False):
        self.m = meth
        self.st = settings
        self.lo, self.hi = bounds
        self.param = param
        nx = meth.nx
        self._sb = 1.0
        shooting = hasattr(meth, "residual")
        self.near_step = settings.near_step if settings.near_step is not None else (5e-4 if shooting else 0.0)
        self.A, self.B = settings.theta / nx, 1.0 - settings.theta
        self.show_progress = show_progress

    # --- metric ---------------------------------------------------------------
    def dot(self, x1, l1, x2, l2) -> float:
        return float(self.A * np.dot(x1, x2) + self.B * l1 * l2)

    def norm(self, x, l) -> float:
        return math.sqrt(max(self.dot(x, l, x, l), 0.0))

    # --- corrector -------------------------------------------------------------
    def correct(self, ctx, w, lam, row, target, max_iter=None, chord=None):
        """Newton on ``F = 0, cx.x0 + cl lam = target``; returns ``(ctx, w, lam, lin, iterations)``.

        ``chord``: a linearisation near the solution (the point the step
        starts from) whose bordered matrix is reused with cheap residuals
        (shooting: the map without its tangent); the full linearisation is
        taken once, at the converged point.  Falls back to Newton when the
        chord iteration does not contract."""
        cx, cl = row
        st = self.st
        max_iter = st.max_iter if max_iter is None else max_iter
        m = self.m
        if chord is not None and hasattr(m, "residual") and hasattr(chord, "Js") and not hasattr(chord, "Bs"):
            out = self._chord(ctx, w, lam, row, target, chord)
            if out is not None:
                return out
        res0 = None
        for it in range(max_iter + 1):
            lin = m.linearize(ctx, w, lam)
            N = float(cx @ lin.x0 + cl * lam - target)
            if not (np.isfinite(lin.res) and np.isfinite(N)):
                raise ConvergenceError("corrector: non-finite residual")
            if lin.res <= st.tol * lin.xscale and abs(N) <= st.tol * (1.0 + abs(target)):
                return (getattr(lin, "prob", ctx)), w, lam, lin, it
            if it == max_iter:
                break
            if res0 is not None and lin.res > 1e3 * max(res0, st.tol):
                raise ConvergenceError(f"corrector diverging (residual {lin.res:.3g})")
            res0 = lin.res if res0 is None else min(res0, lin.res)
            try:
                dw, dl = lin.solve(cx, cl, N)
            except np.linalg.LinAlgError as exc:
                raise ConvergenceError(f"corrector: singular bordered matrix ({exc})") from None
            w = m.step(ctx, w, dw)
            lam = lam + dl
        raise ConvergenceError(f"corrector: no convergence in {max_iter} iterations (residual {lin.res:.3g})")

    def _chord(self, ctx, w, lam, row, target, lin0):
        """Quasi-Newton corrector: the inverse of the bordered matrix of
        ``lin0`` (the step's start), updated by Broyden's rank-one formula
        (good Broyden; superlinear).  Residuals cost one map evaluation
        without tangents; the tangent is taken once, at the converged point."""
        cx, cl = row
        st = self.st
        m = self.m
        prev = None
        H = None
        K = None
        if hasattr(lin0, "Bs"):          # multiple shooting: the sparse bordered matrix, densified
            K = lin0._matrix(cx, cl).toarray()
        elif hasattr(lin0, "Px"):
            nx = lin0.Px.shape[0]
            K = np.empty((nx + 1, nx + 1))
            K[:nx, :nx] = lin0.Px - np.eye(nx)
            K[:nx, nx] = lin0.Pl
            K[nx, :nx] = cx
            K[nx, nx] = cl
        if K is not None:
            try:
                H = np.linalg.inv(K)
            except np.linalg.LinAlgError:
                return None
            if not np.all(np.isfinite(H)):
                return None
        G_old = du_old = None
        u = None
        for it in range(2 * st.max_iter):
            try:
                F, xs = m.residual(ctx, w, lam)
            except ConvergenceError:
                return None
            N = float(cx @ m.x0_of(ctx, w) + cl * lam - target)
            if not (np.all(np.isfinite(F)) and np.isfinite(N)):
                return None
            r = float(np.max(np.abs(F)))
            if r <= st.tol * xs and abs(N) <= st.tol * (1.0 + abs(target)):
                lin = m.linearize(ctx, w, lam)
                if lin.res <= 10 * st.tol * lin.xscale:
                    # quasi-Newton iterations converge more slowly than Newton's:
                    # count two as one for the step control
                    return ctx, w, lam, lin, (it + 1) // 2
                return None
            if prev is not None and r > 0.5 * prev:
                break  # not contracting: Newton instead
            prev = r
            if H is not None:
                G = np.append(F, N)
                if G_old is not None:
                    y = G - G_old
                    Hy = H @ y
                    den = du_old @ Hy
                    if abs(den) > 1e-300:
                        H = H + np.outer(du_old - Hy, du_old @ H) / den
                du = -(H @ G)
                if not np.all(np.isfinite(du)):
                    return None
                G_old, du_old = G, du
                dw, dl = du[:-1], float(du[-1])
            else:
                try:
                    dw, dl = lin0.solve(cx, cl, N, F=F)
                except (ConvergenceError, np.linalg.LinAlgError):
                    return None
            w = m.step(ctx, w, dw)
            lam = lam + dl
        return None

    def row(self, pt: _Pt):
        return self.A * pt.tx, self.B * pt.tl

    def arc_target(self, pt: _Pt, sigma: float) -> float:
        cx, cl = self.row(pt)
        return float(cx @ pt.x0 + cl * pt.lam + sigma)

    # --- tangent, multipliers --------------------------------------------------
    def finish(self, pt: _Pt, ref: tuple[np.ndarray, float] | None):
        """Tangent oriented along ``ref`` (``(tx, tl)``; None: increasing
        parameter), multipliers, bordered determinant sign."""
        lin = pt.lin
        nx = self.m.nx
        if ref is None:
            rx, rl = np.zeros(nx), 1.0
        else:
            rx, rl = ref
        try:
            dw, dz, dl = lin.null(self.A * rx, self.B * rl)
        except (ConvergenceError, np.linalg.LinAlgError):
            # the reference is orthogonal to the tangent (a start at a fold): the
            # null vector of [Px - I, Pl]
            K = np.hstack([lin.Px - np.eye(nx), lin.Pl[:, None]])
            v = np.linalg.svd(K)[2][-1]
            dz, dl = v[:nx], float(v[nx])
            if self.dot(dz, dl, rx, rl) < 0:
                dz, dl = -dz, -dl
            dw = self._direction(lin, dz, dl)
        nrm = self.norm(dz, dl)
        if not (np.isfinite(nrm) and nrm > 0):
            raise ConvergenceError("tangent: zero or non-finite")
        pt.tx, pt.tl, pt.tw = dz / nrm, dl / nrm, dw / nrm
        pt.mu = lin.multipliers()
        pt.det = lin.bordered_sign(self.A * pt.tx, self.B * pt.tl)
        pt.key = self.m.signature_key(pt.ctx)
        return pt

    def _direction(self, lin, dz, dl):
        """Full ``dw`` of a homogeneous direction ``(dz, dl)`` (no residual)."""
        if hasattr(lin, "_backsub"):
            return lin._backsub(np.append(dz, dl), False)
        if hasattr(lin, "Js") and hasattr(lin, "m"):  # multiple shooting: chain the segments
            out = [dz]
            v = dz
            for J, B in zip(lin.Js[:-1], lin.Bs[:-1]):
                v = J @ v + B * dl
                out.append(v)
            return np.concatenate(out)
        return dz

    # --- one step --------------------------------------------------------------
    def predict(self, pt: _Pt, sigma: float, force: bool = False):
        """``(ctx, w, lam)`` of the predictor; collocation re-segments when a
        segment would collapse (an event passing a fixed boundary, the
        window's end or another event, or a contact excursion vanishing), or
        when ``force``."""
        m = self.m
        w = pt.w + sigma * pt.tw
        lam = pt.lam + sigma * pt.tl
        if hasattr(m, "durations"):
            prob = m.problem_at(pt.ctx, lam)
            dur = m.durations(prob, w)
            if force or np.min(dur) <= 1e-9 * prob.Ttot:
                xf = m.predicted_trajectory(pt.ctx, pt.w, pt.lam, pt.tw, pt.tl, sigma)
                ctx, w0 = m.resignature(pt.ctx, xf, lam)
                return ctx, w0, lam
        return pt.ctx, w, lam

    def step_from(self, pt: _Pt, sigma: float, anchor: _Pt | None = None) -> _Pt:
        """Predictor from ``pt``, corrector on the hyperplane of ``anchor``
        (default ``pt``) at ``sigma`` from it.  Raises ConvergenceError."""
        anchor = pt if anchor is None else anchor
        if anchor is pt:
            dsig = sigma
        else:
            c = self.dot(anchor.tx, anchor.tl, pt.tx, pt.tl)
            s_pt = self.dot(anchor.tx, anchor.tl, pt.x0 - anchor.x0, pt.lam - anchor.lam)
            dsig = (sigma - s_pt) / c if abs(c) > 1e-3 else sigma - s_pt
        row, target = self.row(anchor), self.arc_target(anchor, sigma)
        ctx, w, lam = self.predict(pt, dsig)
        try:
            ctx, w, lam, lin, it = self.correct(ctx, w, lam, row, target, chord=pt.lin)
        except ConvergenceError:
            if not hasattr(self.m, "durations"):
                raise
            # an event may cross a boundary inside the corrector: detect the
            # signature on the predicted orbit and try once more
            ctx, w, lam = self.predict(pt, dsig, force=True)
            ctx, w, lam, lin, it = self.correct(ctx, w, lam, row, target)
        for _ in range(3):
            ok, ctx2, w2 = self.m.post_check(ctx, w, lam, lin)
            if ok:
                break
            ctx, w, lam, lin, it2 = self.correct(ctx2, w2, lam, row, target)
            it += it2
        else:
            raise ConvergenceError("collocation: the contact signature does not fit after re-segmenting")
        new = _Pt(self.m, ctx, w, lam, lin, it)
        return self.finish(new, (anchor.tx, anchor.tl))

    def natural(self, pt: _Pt, lam_target: float) -> _Pt:
        """The point at ``lam = lam_target`` near ``pt`` (a bound)."""
        sig = (lam_target - pt.lam) / pt.tl if abs(pt.tl) > 1e-12 else 0.0
        ctx, w, lam = self.predict(pt, sig)
        ctx, w, lam, lin, it = self.correct(ctx, w, lam_target, (np.zeros(self.m.nx), 1.0), lam_target)
        ok, ctx2, w2 = self.m.post_check(ctx, w, lam, lin)
        if not ok:
            ctx, w, lam, lin, it = self.correct(ctx2, w2, lam, (np.zeros(self.m.nx), 1.0), lam_target)
        new = _Pt(self.m, ctx, w, lam, lin, it)
        return self.finish(new, (pt.tx, pt.tl))

    # --- detection -------------------------------------------------------------
    def detect(self, a: _Pt, b: _Pt, sigma_b: float, switched: bool = False) -> list[SpecialPoint]:
        """Special points between consecutive points ``a`` and ``b``.

        Near the unit circle (a multiplier within 0.15 of it at either end)
        the step is first sampled at ``scan`` interior points (shooting:
        the RK4 map's multipliers jump where a contact change crosses a
        stage time, so a crossing and its return may both lie inside one
        step), and every sub-interval is searched."""
        n = self.st.scan if self.st.scan is not None else 0
        near = min(float(np.min(np.abs(np.abs(p.mu) - 1.0))) if np.all(np.isfinite(p.mu)) else 1.0
                   for p in (a, b))
        if n <= 0 or near > 0.1 or not self.st.detect or abs(sigma_b) < 4 * self.st.ds_min or \
                abs(b.lam - a.lam) < 1e-4 * max(1.0, abs(a.lam)):
            return self._detect_pair(a, b, sigma_b, switched)
        self._sb = sigma_b
        pts = [(0.0, a)]
        for i in range(1, n + 1):
            s_i = sigma_b * i / (n + 1)
            pt = self.trial(a, b, s_i)
            if pt is not None:
                pts.append((s_i, pt))
        pts.append((sigma_b, b))
        out: list[SpecialPoint] = []
        for (s0, p0), (s1, p1) in zip(pts[:-1], pts[1:]):
            sub = self.dot(p0.tx, p0.tl, p1.x0 - p0.x0, p1.lam - p0.lam)
            for sp in self._detect_pair(p0, p1, sub, switched and s0 == 0.0):
                sp.s += s0
                out.append(sp)
        return out

    def _detect_pair(self, a: _Pt, b: _Pt, sigma_b: float, switched: bool = False) -> list[SpecialPoint]:
        kinds = self.st.detect
        if switched:
            kinds = tuple(k for k in kinds if k in ("period-doubling", "neimark-sacker", "grazing"))
        if not kinds:
            return []
        found: list[SpecialPoint] = []
        fold = np.sign(a.tl) != np.sign(b.tl) and a.tl != 0 and b.tl != 0 and not switched
        crossings = _crossings(a.mu, b.mu)
        plus = [c for c in crossings if c["type"] == "+1"] if not switched else []
        if fold:
            if plus:
                plus.sort(key=lambda c: abs(c["mu_x"] - 1))
                plus = plus[1:]
            if "fold" in kinds:
                found.append(self.localise(a, b, sigma_b, "fold", None))
        for c in plus:
            if "branch-point" in kinds:
                found.append(self.localise(a, b, sigma_b, "branch-point", c))
        if not fold and not plus and a.det != b.det and a.det != 0 and b.det != 0 and "branch-point" in kinds \
                and not switched:
            found.append(self.localise(a, b, sigma_b, "branch-point", {"type": "det", "mu_x": 1.0 + 0j, "n": 1}))
        for c in crossings:
            if c["type"] == "-1" and "period-doubling" in kinds:
                found.append(self.localise(a, b, sigma_b, "period-doubling", c))
            elif c["type"] == "complex" and "neimark-sacker" in kinds:
                found.append(self.localise(a, b, sigma_b, "neimark-sacker", c))
        if "grazing" in kinds:
            found += self.grazings(a, b, sigma_b)
        return [sp for sp in found if sp is not None]

    def trial(self, a: _Pt, b: _Pt, sigma: float) -> _Pt | None:
        """Corrected point on ``a``'s hyperplane at ``sigma``, from ``a``'s
        context first, then from ``b``'s."""
        for start in ((a, b) if sigma <= 0.5 * self._sb else (b, a)):
            try:
                return self.step_from(start, sigma, anchor=a)
            except (ConvergenceError, np.linalg.LinAlgError, ValueError):
                continue
        return None

    def localise(self, a: _Pt, b: _Pt, sigma_b: float, kind: str, cross: dict | None) -> SpecialPoint | None:
        self._sb = sigma_b
        use_det = cross is not None and cross.get("type") == "det"
        # the crossing multiplier at every evaluated sigma: a trial takes the
        # multiplier nearest to the interpolation between its bracket's ends
        known: dict[float, complex] = {}
        if cross is not None and not use_det:
            known = {0.0: complex(cross["mu_a"]), float(sigma_b): complex(cross["mu_b"])}

        def psi(pt: _Pt, s: float | None = None) -> float:
            if kind == "fold":
                return float(pt.tl)
            if use_det:
                return float(pt.det)
            mu = pt.mu
            cand = mu
            if s in known:
                est = known[s]
            else:
                ks = np.array(sorted(known))
                lo_ = ks[ks <= s].max() if np.any(ks <= s) else ks.min()
                hi_ = ks[ks >= s].min() if np.any(ks >= s) else ks.max()
                th = 0.0 if hi_ == lo_ else (s - lo_) / (hi_ - lo_)
                est = known[lo_] + th * (known[hi_] - known[lo_])
            c = complex(cand[np.argmin(np.abs(cand - est))])
            known[s] = c
            return float(abs(c) - 1.0)

        fa = psi(a, 0.0)
        fb = psi(b, float(sigma_b))
        best, info = self._illinois(a, b, 0.0, fa, sigma_b, fb, psi, kind)
        if best is None:
            return None
        pt, err, conv, trials = best
        if kind != "fold" and not use_det:
            c = known[self._best_s]
        else:
            c = pt.mu[np.argmin(np.abs(pt.mu - 1.0))]
        if kind in ("period-doubling", "neimark-sacker", "branch-point") and not use_det:
            # the localised multiplier decides the kind (a crossing near -1 that is complex is NS)
            real = abs(c.imag) <= 1e-6 * max(abs(c), 1e-300)
            if real and c.real < 0:
                kind = "period-doubling"
            elif real:
                kind = "branch-point" if kind != "fold" else kind
            else:
                kind = "neimark-sacker"
        sp = SpecialPoint(kind=kind, value=pt.lam, orbit=pt.orbit, multiplier=complex(c), angle=float(abs(np.angle(c))),
                          multiplicity=int(cross["n"]) if cross else 1, error=err, converged=conv,
                          info={"test": "t_param" if kind == "fold" else ("bordered determinant" if use_det else
                                                                          "|mu| - 1"),
                                "trials": trials, "bordered_det_changes": bool(a.det != b.det),
                                "test_jumps": bool(self._jump)})
        sp._pt = pt
        sp.s = float(self.dot(a.tx, a.tl, pt.x0 - a.x0, pt.lam - a.lam))
        return sp

    def _illinois(self, a, b, s0, f0, s1, f1, psi, kind):
        """Illinois (modified regula falsi) on ``psi(trial(sigma))``."""
        st = self.st
        best = None   # (|f|, pt)
        pts = {}
        hist: list[float] = []
        self._jump = False
        side = 0
        trials = 0
        lam0, lam1 = a.lam, b.lam
        conv = False
        for it in range(st.loc_max_iter):
            if f1 == f0:
                s = 0.5 * (s0 + s1)
            else:
                s = (s0 * f1 - s1 * f0) / (f1 - f0)
            lo, hi = min(s0, s1), max(s0, s1)
            if not (lo < s < hi):
                s = 0.5 * (s0 + s1)
            pt = self.trial(a, b, s)
            trials += 1
            if pt is None:
                # no orbit there on either signature: bisect towards the nearer end
                s_alt = 0.5 * (s0 + s)
                pt = self.trial(a, b, s_alt)
                trials += 1
                if pt is None:
                    break
                s = s_alt
            f = psi(pt, s)
            pts[s] = pt
            if best is None or abs(f) < best[0]:
                best = (abs(f), pt, s)
            if f == 0.0:
                s0 = s1 = s
                lam0 = lam1 = pt.lam
                conv = True
                break
            if np.sign(f) == np.sign(f1):
                s1, f1, lam1 = s, f, pt.lam
                if side == -1:
                    f0 *= 0.5
                side = -1
            else:
                s0, f0, lam0 = s, f, pt.lam
                if side == 1:
                    f1 *= 0.5
                side = 1
            dl = abs(lam1 - lam0)
            ds_ = abs(s1 - s0)
            scale = max(1.0, abs(pt.lam))
            hist.append(abs(f))
            if len(hist) >= 5 and min(hist[-2:]) > 0.1 * min(hist[-5:-2]) and \
                    dl <= 1e-7 * scale and min(hist[-2:]) > 1e-8:
                # (a test function stalled at its round-off, 1e-14, is converged, not jumping;
                # the RK4 map's jumps are 1e-3..1e-1)
                # |psi| stops decreasing while the bracket shrinks: the test function
                # jumps there (a non-smooth map); the bracket is the answer
                conv = True
                self._jump = True
                break
            if kind == "fold":
                if ds_ <= 1e-7 * abs(self._sb) or abs(f) <= 1e-13:
                    conv = True
                    break
            elif dl <= st.loc_tol * scale or ds_ <= 1e-14 * abs(self._sb) or abs(f) <= 1e-15:
                conv = True
                break
        if best is None:
            return None, {}
        err = abs(lam1 - lam0)
        self._best_s = best[2]
        return (best[1], err, conv, trials), {}

    # --- grazing ------------------------------------------------------------
    def grazings(self, a: _Pt, b: _Pt, sigma_b: float) -> list[SpecialPoint]:
        if hasattr(self.m, "excursions"):
            return self._coll_grazings(a, b, sigma_b)
        return self._global_grazings(a, b, sigma_b)

    def _global_grazings(self, a, b, sigma_b):
        sysm = self.m.system
        if sysm.switching is None:
            return []
        out = []
        pa, pb = self.m.p_at(a.lam), self.m.p_at(b.lam)
        ba = np.asarray(sysm.switching.half_width(pa), float).ravel()
        bb = np.asarray(sysm.switching.half_width(pb), float).ravel()
        ea, eb = a.profile["extrema"], b.profile["extrema"]
        names = list(sysm.switching.names)
        groups: dict = {}
        for i, nm in enumerate(names):
            for test, (ext, lev) in _GRAZE_TESTS.items():
                ga = ea[nm][ext] - lev * ba[i]
                gb = eb[nm][ext] - lev * bb[i]
                if np.sign(ga) != np.sign(gb) and ga != 0 and gb != 0:
                    # symmetric meshes graze together: one special point
                    key = (test, round(ga, 9), round(gb, 9))
                    groups.setdefault(key, []).append(i)
        for (test, _, _), idx in groups.items():
            i0 = idx[0]
            ext, lev = _GRAZE_TESTS[test]

            def psi(pt, s=None, *, i0=i0, ext=ext, lev=lev):
                bi = float(np.asarray(sysm.switching.half_width(self.m.p_at(pt.lam)), float).ravel()[i0])
                return float(pt.profile["extrema"][names[i0]][ext] - lev * bi)

            self._sb = sigma_b
            fa, fb = psi(a), psi(b)
            best, _ = self._illinois(a, b, 0.0, fa, sigma_b, fb, psi, "grazing")
            if best is None:
                continue
            pt, err, conv, trials = best
            # the excursion exists where the test is negative (min tests) or positive (max tests)
            exists_b = (fb < 0) if ext == 0 else (fb > 0)
            lam_exc = b.lam if exists_b else a.lam
            other = a.lam if exists_b else b.lam
            sp = SpecialPoint(kind="grazing", value=pt.lam, orbit=pt.orbit, error=err, converged=conv,
                              mesh=names[i0], meshes=tuple(names[i] for i in idx), flank="drive" if lev > 0 else "back",
                              event=_GRAZE_EVENT[test], appears="increasing" if lam_exc > other else "decreasing",
                              info={"test": f"{'min' if ext == 0 else 'max'} d {'-' if lev > 0 else '+'} b "
                                            "(RK4 steps, parabola-refined)", "trials": trials})
            sp._pt = pt
            sp.s = float(self.dot(a.tx, a.tl, pt.x0 - a.x0, pt.lam - a.lam))
            out.append(sp)
        return out

    def _coll_grazings(self, a, b, sigma_b):
        """Collocation: the events per (variable, level) differ between ``a``
        and ``b`` -> a contact excursion appeared or vanished in between;
        shrink it to zero from the side where it exists."""
        if a.key == b.key:
            return []
        m = self.m
        out = []
        ka, kb = a.key, b.key
        diff_vars = {k for k in set(ka) | set(kb) if ka.get(k, 0) != kb.get(k, 0)}
        done = set()
        for side, other, sig_side in ((b, a, sigma_b), (a, b, 0.0)):
            ks, ko = side.key, other.key
            more = {k for k in diff_vars if ks.get(k, 0) > ko.get(k, 0)}
            if not more:
                continue
            prob = side.ctx
            exc = [e for e in m.excursions(prob) if any((v, e["level"]) in more for v in e["vars"])]
            if not exc:
                continue

            def dur(e):
                t0, t1 = m.excursion_times(prob, side.w, e)
                return t1 - t0

            e = min(exc, key=dur)
            key = (tuple(e["vars"]), e["level"])
            if key in done:
                continue
            done.add(key)
            sp = self._shrink_excursion(a, b, side, sig_side, other, e, sigma_b)
            if sp is not None:
                out.append(sp)
        return out

    def _shrink_excursion(self, a, b, side, sig_side, other, exc, sigma_b):
        """Localise a grazing from the side where the excursion (segment
        ``j``, toggling ``changes``) exists: its depth (the extremum of the
        deflection inside the segment beyond the level) is linear in the
        parameter near the grazing, its duration goes like a square root
        (``exc``: :meth:`CollocationMethod.excursions`).
        The first step is Newton on the squared duration (its rate from the
        tangent), then secant steps on the depth, each damped to 0.9 so the
        trials stay on the valid side; the value is the secant's zero."""
        m = self.m
        self._sb = sigma_b
        var0, lev = exc["vars"][0], exc["level"]
        prob0 = side.ctx
        inside, outside = exc["inside"], exc["outside"]
        above = (lev > 0 and inside == 1) or (lev < 0 and inside == 0)

        ref = {"t0": m.excursion_times(prob0, side.w, exc)[0]}

        def find(pt: _Pt):
            """The excursion in ``pt``'s signature (events may have moved past
            fixed boundaries or the window's end): same variables and level,
            start nearest to the previous one's."""
            prob = pt.ctx
            Ttot = prob.Ttot
            cands = [e for e in m.excursions(prob) if e["level"] == lev and set(e["vars"]) == set(exc["vars"])
                     and e["inside"] == inside]
            if not cands:
                return None

            def gap(e):
                d_ = abs(m.excursion_times(prob, pt.w, e)[0] - ref["t0"]) % Ttot
                return min(d_, Ttot - d_)

            return min(cands, key=gap)

        def depth(pt: _Pt, e=None) -> tuple[float, float]:
            e = exc if e is None else e
            prob = pt.ctx
            X, te, Ttot = prob.unpack(pt.w)
            tb = prob.boundary_times(te, Ttot)
            t0, t1 = m.excursion_times(prob, pt.w, e)
            t = np.linspace(t0, t1, 65)
            tt = prob.tau0 + np.mod(t - prob.tau0, Ttot)
            tt[-1] = t1 if t1 <= tb[-1] else t1 - Ttot
            seg = np.clip(np.searchsorted(tb, tt, side="right") - 1, 0, prob.nb - 2)
            xs = prob.trajectory(X, tb)(tt)
            S, _ = prob.excitation_points(tt, seg)
            D = prob.fns.mapped("defl", t.size)(tt[None, :], xs.T, prob.p, S)[0].reshape(prob.nsw, t.size)[var0]
            g = (1.0 if above else -1.0) * (D - lev * prob.b[var0])
            i = int(np.argmax(g))
            if 0 < i < t.size - 1:
                gm = -_vertex(-g[i - 1], -g[i], -g[i + 1])
            else:
                gm = float(g[i])
            return gm, float(t1 - t0)

        def dur_rate(pt: _Pt, e=None) -> float:
            e = exc if e is None else e
            j0, j1 = e["b0"], e["b1"]
            prob = pt.ctx
            _, dte, _ = prob.unpack(pt.tw)
            dtb = np.zeros(prob.nb)
            fixed = ~prob.kind
            dT = m.dT(prob.p) * pt.tl
            dtb[fixed] = prob.cycle0 * dT + prob.sigma[fixed] * prob.periods * dT
            dtb[prob.ev_b] = dte
            r = dtb[j1] - dtb[j0] + (prob.periods * dT if e["wrap"] else 0.0)
            return float(r) / self.dot(a.tx, a.tl, pt.tx, pt.tl)

        def dlds(pt):
            return pt.tl / self.dot(a.tx, a.tl, pt.tx, pt.tl)

        cur, cur_e, s_in = side, exc, sig_side
        s_out = 0.0 if sig_side != 0.0 else sigma_b
        hist = [(s_in, *depth(cur))]        # (sigma, depth, duration) of valid trials
        trials, conv = 0, False
        s_g = s_in
        for it in range(self.st.loc_max_iter):
            s_c, D_c, d_c = hist[-1]
            if len(hist) >= 2 and hist[-2][1] != D_c:
                s_p, D_p, _ = hist[-2]
                s_g = s_c - D_c * (s_c - s_p) / (D_c - D_p)
            else:
                r = dur_rate(cur, cur_e)
                s_g = s_c - 0.5 * d_c / r if r else float("nan")
            if not np.isfinite(s_g):
                s_g = s_c
                break
            step = s_g - s_c
            if abs(step) <= 1e-13 * abs(sigma_b) or \
                    abs(step * dlds(cur)) <= self.st.loc_tol * max(1.0, abs(cur.lam)):
                conv = True
                break
            target = s_in + 0.9 * step
            if not (min(s_in, s_out) < target < max(s_in, s_out)):
                target = 0.5 * (s_in + s_out)
            trials += 1
            try:
                pt = self.step_from(cur, target, anchor=a)
                if pt.key != side.key:
                    raise ConvergenceError("the events per mesh changed")
                e_new = find(pt)
                if e_new is None:
                    raise ConvergenceError("excursion gone")
                Dn, dn = depth(pt, e_new)
                if not Dn > 0:
                    raise ConvergenceError("excursion gone")
            except (ConvergenceError, np.linalg.LinAlgError, ValueError):
                s_out = target
                continue
            ref["t0"] = m.excursion_times(pt.ctx, pt.w, e_new)[0]
            cur, cur_e, s_in = pt, e_new, target
            hist.append((target, Dn, dn))
        # the parameter at the zero of the depth (first order from the last valid trial)
        lam_g = cur.lam + (s_g - s_in) * dlds(cur)
        names = m.system.switching.names
        event = _EXCURSION_EVENT.get((lev, outside, inside), f"{outside}->{inside}")
        sp = SpecialPoint(kind="grazing", value=float(lam_g), orbit=cur.orbit, error=abs(lam_g - cur.lam),
                          converged=conv, mesh=names[var0],
                          meshes=tuple(names[v] for v in exc["vars"]), flank="drive" if lev > 0 else "back",
                          event=event, appears="increasing" if side.lam > other.lam else "decreasing",
                          info={"test": "depth of the excursion beyond the level (one-sided secant, collocation)",
                                "trials": trials, "depth": float(hist[-1][1]), "duration": float(hist[-1][2]),
                                "distance": float(abs(lam_g - cur.lam))})
        sp._pt = cur
        sp.s = float(self.dot(a.tx, a.tl, cur.x0 - a.x0, cur.lam - a.lam))
        return sp


def _vertex(a: float, b: float, c: float) -> float:
    """Minimum of the parabola through three equally spaced values."""
    den = a - 2 * b + c
    if den <= 0:
        return float(min(a, b, c))
    return float(b - 0.125 * (c - a) ** 2 / den)


#: Shooting's global grazing tests: name -> (0 min / 1 max, level sign).
_GRAZE_TESTS = {"min+": (0, 1), "min-": (0, -1), "max+": (1, 1), "max-": (1, -1)}
_GRAZE_EVENT = {"min+": "contact-loss", "min-": "back-contact", "max+": "impact", "max-": "back-release"}
#: (level, region outside, region inside the excursion) -> event.
_EXCURSION_EVENT = {(1, 1, 0): "contact-loss", (1, 0, 1): "impact", (-1, 0, -1): "back-contact",
                    (-1, -1, 0): "back-release"}


def _match(mu_a: np.ndarray, mu_b: np.ndarray) -> list[tuple[int, int]]:
    """Greedy nearest pairs of two multiplier sets."""
    n = mu_a.size
    D = np.abs(mu_a[:, None] - mu_b[None, :])
    pairs, used_a, used_b = [], set(), set()
    for flat in np.argsort(D, axis=None):
        i, j = divmod(int(flat), n)
        if i in used_a or j in used_b:
            continue
        pairs.append((i, j))
        used_a.add(i)
        used_b.add(j)
        if len(pairs) == n:
            break
    return pairs


def _mu_move(mu_a, mu_b) -> float:
    """Largest distance between matched multipliers of two points, among
    those near the unit circle (``|mu|`` in [1/2, 2] at either point: only
    these can cross it)."""
    mu_a, mu_b = np.asarray(mu_a, complex), np.asarray(mu_b, complex)
    if mu_a.size != mu_b.size or not (np.all(np.isfinite(mu_a)) and np.all(np.isfinite(mu_b))):
        return 0.0
    out = 0.0
    for i, j in _match(mu_a, mu_b):
        r = (abs(mu_a[i]), abs(mu_b[j]))
        if any(0.5 <= v <= 2.0 for v in r):
            out = max(out, float(abs(mu_a[i] - mu_b[j])))
    return out


def _crossings(mu_a: np.ndarray, mu_b: np.ndarray) -> list[dict]:
    """Multipliers crossing the unit circle between two points (matched by
    proximity): ``type`` "+1", "-1" or "complex", ``mu_x`` the interpolated
    crossing, ``n`` how many equal ones cross together."""
    mu_a = np.asarray(mu_a, dtype=complex)
    mu_b = np.asarray(mu_b, dtype=complex)
    if mu_a.size != mu_b.size or not (np.all(np.isfinite(mu_a)) and np.all(np.isfinite(mu_b))):
        return []
    pairs = _match(mu_a, mu_b)
    raw = []
    for i, j in pairs:
        ra, rb = abs(mu_a[i]) - 1.0, abs(mu_b[j]) - 1.0
        if ra * rb < 0:
            th = ra / (ra - rb)
            mx = mu_a[i] + th * (mu_b[j] - mu_a[i])
            real_a = abs(mu_a[i].imag) <= 1e-9 * abs(mu_a[i])
            real_b = abs(mu_b[j].imag) <= 1e-9 * abs(mu_b[j])
            ang = abs(np.angle(mx))
            if real_a and real_b:
                typ = "-1" if mx.real < 0 else "+1"
            elif real_a or real_b:
                # a complex pair that met on the real axis within the step (or split
                # from it): the real end decides; the localisation checks
                rr = mu_a[i] if real_a else mu_b[j]
                typ = "-1" if rr.real < 0 else "+1"
            elif ang < 1e-3:
                typ = "+1"
            elif ang > math.pi - 1e-3:
                typ = "-1"
            else:
                typ = "complex"
            raw.append({"type": typ, "mu_x": complex(mx), "mu_a": mu_a[i], "mu_b": mu_b[j]})
    # one of each conjugate pair crossing together
    keep = []
    for c in raw:
        if c["type"] == "complex" and c["mu_x"].imag < 0 and any(
                o["type"] == "complex" and abs(o["mu_x"] - np.conj(c["mu_x"])) <= 1e-6 * (1 + abs(c["mu_x"]))
                for o in raw):
            continue
        keep.append(c)
    raw = keep
    # equal multipliers crossing together (symmetric systems): one crossing
    out: list[dict] = []
    for c in raw:
        for o in out:
            if o["type"] == c["type"] and abs(o["mu_a"] - c["mu_a"]) <= _SAME_MU * (1 + abs(c["mu_a"])) \
                    and abs(o["mu_b"] - c["mu_b"]) <= _SAME_MU * (1 + abs(c["mu_b"])):
                o["n"] += 1
                break
        else:
            out.append({**c, "n": 1})
    return out


# ---------------------------------------------------------------------------
# the verb
# ---------------------------------------------------------------------------
def continuation(orbit: PeriodicOrbit, param: str, bounds: Sequence[float], *, ds: float | None = None,
                 ds_min: float | None = None, ds_max: float | None = None, max_steps: int | None = None,
                 direction: str = "both", detect: Any = None, switch_pd: int = 0,
                 settings: ContinuationSettings | None = None, show_progress: bool = False,
                 checkpoint=None, resume: bool = False, label: str | None = None) -> Branch:
    """Follow the branch of periodic orbits through ``orbit`` in parameter ``param``.

    Parameters
    ----------
    orbit : PeriodicOrbit
        A converged orbit (``orbit.ok``); its method, settings, integrator,
        ``periods`` and ``cycle0`` are used all along the branch.
    param : str
        Any scalar parameter of the orbit's System (``omega``, ``backlash``,
        ``zeta_sp``, ``ste``, ``load``, ...).
    bounds : (lo, hi)
        The branch stays in ``[lo, hi]``; the start must lie inside.
    ds, ds_min, ds_max, max_steps : optional
        Override the fields of ``settings``.
    direction : {"both", "forward", "backward"}
        "forward": increasing parameter at the start ("up", "+" also accepted).
    detect : True, False or kinds
        Special points to detect (default: the settings', i.e. all).
    switch_pd : int
        Depth of period-doubling branch switching: at each period doubling
        follow the doubled branch (:func:`switch_period_doubling`), recursively
        ``switch_pd`` levels deep (1 -> 2 -> 4 -> 8 for 3).  The switched
        branches are ``branch.children``.
    settings : ContinuationSettings, optional
    show_progress : bool
        A progress bar per direction.
    checkpoint : path, optional
        Write the branch's state there (``.npz``, atomically) after every
        few accepted steps and at the end of each direction.
    resume : bool
        With ``checkpoint``: continue from the state stored there (same
        definition required), keeping every point already found.
    label : str, optional
        The branch's label (default ``P<periods>``).

    Returns
    -------
    Branch
        ``status`` ``ok`` or ``not-converged`` (a corrector that failed down
        to ``ds_min``; ``branch.stops`` names the direction and the reason).

    Raises
    ------
    InputError
        An orbit that did not converge, an unknown parameter, a start
        outside the bounds, bad settings.
    """
    t_start = time.perf_counter()
    if not isinstance(orbit, PeriodicOrbit):
        raise InputError(f"orbit: got {type(orbit).__name__}, must be a PeriodicOrbit (casgear.orbits.find_orbit)")
    if not orbit.ok:
        raise InputError(f"orbit: status {orbit.status.code} ({orbit.status.message}); continue a converged orbit")
    if orbit.autonomous:
        raise InputError("orbit: continuation of autonomous orbits (unknown period) is not implemented")
    sysm = orbit.system
    if param not in sysm.params:
        raise InputError(f"param = {param!r}: not a parameter of {sysm.name!r} ({', '.join(sysm.params)})")
    st = _settings(settings, ds=ds, ds_min=ds_min, ds_max=ds_max, max_steps=max_steps, detect=detect)
    lo, hi = _bounds(bounds, param)
    idx = sysm.param_index(param)
    lam0 = float(orbit.p[idx])
    if not lo <= lam0 <= hi:
        raise InputError(f"bounds = ({lo:g}, {hi:g}): the orbit's {param} = {lam0:g} lies outside")
    if direction not in _DIRECTIONS:
        raise InputError(f"direction = {direction!r}: must be 'both', 'forward' or 'backward'")
    switch_pd = check_int("switch_pd", switch_pd, 0, "levels")
    from casgear.orbits._cont_methods import make_method

    meth = make_method(orbit, idx)
    eng = _Engine(meth, st, (lo, hi), param, show_progress)
    w, ctx = meth.w_from_orbit(orbit)
    start = _start_point(eng, ctx, w, lam0)
    store = _Checkpoint(checkpoint, orbit, param, (lo, hi), st, direction) if checkpoint is not None else None
    branch = _run(eng, start, _DIRECTIONS[direction], orbit, param, (lo, hi), st, store=store, resume=resume,
                  label=label or f"P{orbit.periods}")
    branch.seconds = time.perf_counter() - t_start
    if switch_pd:
        _switch_all(branch, switch_pd, show_progress)
    branch.seconds = time.perf_counter() - t_start
    return branch


def _settings(settings, **over) -> ContinuationSettings:
    st = ContinuationSettings() if settings is None else settings
    if not isinstance(st, ContinuationSettings):
        raise InputError(f"settings: got {type(st).__name__}, must be a ContinuationSettings(...)")
    ch = {k: v for k, v in over.items() if v is not None}
    if "ds" in ch or "ds_min" in ch or "ds_max" in ch:
        ds_ = ch.get("ds", st.ds)
        dmin = ch.get("ds_min", min(st.ds_min, ds_))
        dmax = ch.get("ds_max", max(st.ds_max, ds_))
        ch.update(ds=ds_, ds_min=dmin, ds_max=dmax)
    if ch:
        import dataclasses

        st = dataclasses.replace(st, **ch)
    return st


def _bounds(bounds, param) -> tuple[float, float]:
    try:
        lo, hi = (float(v) for v in bounds)
    except (TypeError, ValueError):
        raise InputError(f"bounds = {bounds!r}: must be (lo, hi), two numbers (the range of {param})") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        raise InputError(f"bounds = ({lo:g}, {hi:g}): must be finite with lo < hi")
    return lo, hi


def _start_point(eng: _Engine, ctx, w, lam0, ref=None) -> _Pt:
    """Correct the orbit at fixed ``lam`` (to the continuation's tolerance) and take its tangent."""
    ctx, w, lam, lin, it = eng.correct(ctx, w, lam0, (np.zeros(eng.m.nx), 1.0), lam0, max_iter=eng.st.max_iter + 6)
    pt = _Pt(eng.m, ctx, w, lam, lin, it)
    return eng.finish(pt, ref)


def _run(eng: _Engine, start: _Pt, dirs, orbit, param, bounds, st, *, store=None, resume=False, label="P1",
         first_step_detect=True, parent_periods=None) -> Branch:
    halves: dict[int, dict] = {}
    restored = store.load(eng, start) if (store is not None and resume) else {}
    status = Status()
    stops: dict[str, str] = {}
    closed = False
    for d in dirs:
        name = "forward" if d > 0 else "backward"
        if closed:
            stops[name] = "closed-loop (the other direction closed the loop)"
            continue
        h = restored.get(d)
        if h is None:
            h = {"pts": [], "special": [], "done": False, "reason": "", "ds": st.ds}
        if not h["done"]:
            _direction(eng, start, d, h, bounds, st, store, halves, restored_first=first_step_detect,
                       parent_periods=parent_periods)
        halves[d] = h
        stops[name] = h["reason"]
        if h["reason"].startswith("closed-loop"):
            closed = True
        if h["reason"].startswith("corrector"):
            status = Status("not-converged", f"{name}: {h['reason']}")
    # assemble in branch order
    back = halves.get(-1, {"pts": [], "special": []})
    fwd = halves.get(1, {"pts": [], "special": []})
    pts = list(reversed(back["pts"])) + [start] + fwd["pts"]
    for p_ in pts:
        p_.slim()
    branch = Branch(system=orbit.system, param=param, bounds=tuple(bounds), method=eng.m.name,
                    periods=eng.m.periods, points=[p_.orbit for p_ in pts], s=np.array([p_.s for p_ in pts]),
                    special_points=[], status=status, stops=stops, settings=st, p=eng.m.p_base.copy(),
                    cycle0=eng.m.cycle0, label=label)
    branch._pts = pts
    branch._method = eng.m
    n_back = len(back["pts"])
    sps = []
    for sp in back["special"]:
        sp.s = -sp.s
        sps.append(sp)
    sps += fwd["special"]
    s_arr = branch.s
    for sp in sps:
        sp.index = int(max(np.searchsorted(s_arr, sp.s, side="right") - 1, 0))
        if sp._pt is not None:
            sp._pt.s = sp.s
            sp._pt.slim()
    branch.special_points = sorted(sps, key=lambda q: q.s)
    branch._records = [_record(branch, p_, p_.orbit, i, p_.s) for i, p_ in enumerate(pts)]
    _ = n_back
    return branch


def _direction(eng: _Engine, start: _Pt, d: int, h: dict, bounds, st, store, halves, restored_first=True,
               parent_periods=None):
    lo, hi = bounds
    bar = None
    if eng.show_progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=st.max_steps, desc=f"continuation {'forward' if d > 0 else 'backward'}", unit="step",
                   leave=False)
    try:
        cur = h["pts"][-1] if h["pts"] else start
        if not h["pts"]:
            # the start's tangent points forward; backward flips it
            cur = _flipped(start, d)
        ds_ = h.get("ds", st.ds)
        if not h["pts"]:
            # the first step too: a start next to a crossing must not step over it
            ds_ = max(min(ds_, _step_cap(eng, cur)), st.ds_min)
        s_acc = abs(cur.s)
        n_done = len(h["pts"])
        detect_first = restored_first or n_done > 0
        # consecutive rejections for the angle or the multipliers' move: a change that
        # does not shrink with the step (a corner, a jump of a non-smooth map's
        # multipliers) is accepted
        turned, last_bad = 0, None
        while n_done < st.max_steps:
            try:
                new = eng.step_from(cur, ds_)
                cosang = eng.dot(cur.tx, cur.tl, new.tx, new.tl)
                ang = math.acos(max(-1.0, min(1.0, cosang)))
                dmu = _mu_move(cur.mu, new.mu)
                # a k-period map's multipliers are products of k factors: their moves
                # (and a non-smooth map's jumps) scale with k
                bad = max(ang / st.max_angle, dmu / (st.max_dmu * eng.m.periods))
                if bad > 1 and ds_ > st.ds_min * 1.0001 and turned < 3 and \
                        (last_bad is None or bad < 0.9 * last_bad):
                    turned += 1
                    last_bad = bad
                    raise _Turned(f"tangent turned by {math.degrees(ang):.1f} deg, a multiplier moved by {dmu:.3g}")
                if not detect_first and ds_ > st.ds_min * 1.0001:
                    # leaving a pitchfork (a switched branch): lam - lam* ~ c sigma^2, so the
                    # half step must lie on the same side, closer; otherwise the branch turns
                    # (a fold, a grazing) inside this first step: take a shorter one
                    half = eng.step_from(cur, 0.5 * ds_)
                    d1, dh = new.lam - cur.lam, half.lam - cur.lam
                    if not (d1 * dh > 0 and abs(dh) < abs(d1)) or half.key != new.key:
                        ds_ = max(0.25 * ds_, st.ds_min)
                        continue
            except (ConvergenceError, np.linalg.LinAlgError, ValueError) as exc:
                if not isinstance(exc, _Turned):
                    turned, last_bad = 0, None
                if ds_ <= st.ds_min * 1.0001:
                    h["reason"] = (f"corrector failed at {eng.param} = {cur.lam:.10g} with the step shrunk to "
                                   f"ds_min = {st.ds_min:g} ({exc})")
                    break
                ds_ = max(0.5 * ds_, st.ds_min)
                continue
            turned, last_bad = 0, None
            sigma = ds_
            out_of = new.lam < lo or new.lam > hi
            if out_of:
                bound = hi if new.lam > hi else lo
                try:
                    edge = eng.natural(cur, bound)
                    sigma = eng.dot(cur.tx, cur.tl, edge.x0 - cur.x0, edge.lam - cur.lam)
                    new = edge
                except (ConvergenceError, np.linalg.LinAlgError):
                    pass
            # the first step from a switching point starts on a multiplier +1 (the
            # doubled map's pitchfork): only grazings and -1/complex crossings there
            sps = eng.detect(cur, new, sigma, switched=not detect_first)
            detect_first = True
            for sp in sps:
                sp.s = s_acc + sp.s
            s_acc += sigma
            new.s = s_acc * (1 if d > 0 else -1)
            h["pts"].append(new)
            for sp in sps:
                h["special"].append(sp)
            n_done += 1
            if bar is not None:
                bar.update(1)
                bar.set_postfix({eng.param: f"{new.lam:.5g}", "ds": f"{ds_:.2g}"})
            if parent_periods and any(sp.kind == "fold" and _merged(sp, parent_periods) for sp in sps):
                h["reason"] = "merged (the doubled branch returned to its parent at a period doubling)"
                break
            if out_of:
                h["reason"] = "bound"
                break
            if st.closed_loop and n_done >= 3:
                dist = eng.norm(new.x0 - start.x0, new.lam - start.lam)
                if dist < 0.75 * sigma and eng.dot(new.tx, new.tl, *(_flipped(start, d).tx, _flipped(start, d).tl)) > 0:
                    h["reason"] = "closed-loop"
                    break
            cap = _step_cap(eng, new)
            if new.iters <= st.fast_iter:
                ds_ = min(ds_ * st.grow, cap)
            elif new.iters >= st.slow_iter:
                ds_ = max(ds_ * st.shrink, st.ds_min)
            else:
                ds_ = min(ds_ * (1 + 0.2 * (st.grow - 1)), cap)
            ds_ = max(ds_, st.ds_min)
            h["ds"] = ds_
            cur = new
            if store is not None and n_done % store.every == 0:
                store.save(eng, start, halves | {d: h})
        else:
            h["reason"] = "max-steps"
        h["done"] = True
        if store is not None:
            store.save(eng, start, halves | {d: h})
    finally:
        if bar is not None:
            bar.close()


def _step_cap(eng: _Engine, pt: _Pt) -> float:
    """Largest next step from ``pt``: near the unit circle a multiplier may
    cross and cross back within one step unseen (a period-doubling bubble),
    so shorter steps there; for shooting, parameter steps below
    ``near_step`` (the RK4 map's multipliers jump where contact changes cross
    stage times)."""
    st = eng.st
    near = float(np.min(np.abs(np.abs(pt.mu) - 1.0))) if pt.mu is not None and np.all(np.isfinite(pt.mu)) else 1.0
    cap = st.ds_max * min(1.0, max(near / 0.05, 0.1))
    if near < 0.15 and eng.near_step and pt.tl is not None and abs(pt.tl) > 0:
        cap = min(cap, eng.near_step * max(1.0, abs(pt.lam)) / abs(pt.tl))
    return cap


class _Turned(ConvergenceError):
    """A step rejected for the angle between its tangents."""


def _merged(sp: SpecialPoint, parent_periods: int) -> bool:
    """The doubled orbit equals its parent twice over (its halves agree)."""
    o = sp.orbit
    if o is None or o.periods != 2 * parent_periods:
        return False
    pts = np.asarray(o.points)
    half = pts[parent_periods]
    return float(np.max(np.abs(half - pts[0]))) <= 1e-5 * (1 + float(np.max(np.abs(pts[0]))))


def _flipped(pt: _Pt, d: int) -> _Pt:
    if d > 0:
        return pt
    q = _Pt.__new__(_Pt)
    for k in _Pt.__slots__:
        setattr(q, k, getattr(pt, k))
    q.tx, q.tl, q.tw = -pt.tx, -pt.tl, -pt.tw
    q.det = -pt.det  # the bordered matrix has the tangent as its last row
    return q


# ---------------------------------------------------------------------------
# period-doubling branch switching
# ---------------------------------------------------------------------------
def switch_period_doubling(branch: Branch, sp: SpecialPoint, *, ds: float | None = None,
                           settings: ContinuationSettings | None = None, show_progress: bool = False,
                           label: str | None = None, checkpoint=None, resume: bool = False) -> Branch:
    """Follow the branch of doubled period born at a period doubling.

    At a period doubling of the ``k``-period orbit ``x*`` (multiplier -1,
    eigenvector ``v``), ``x*`` is a pitchfork point of the ``2k``-period
    map and the new branch leaves it with the tangent ``(v, 0)`` (projected
    orthogonally to the old branch's tangent).  The first step is a
    pseudo-arclength corrector on the hyperplane orthogonal to that tangent,
    at ``ds`` from ``x*``; the branch is then followed (one direction: the
    other one gives the same orbits shifted by ``k`` periods) within the
    parent's bounds.  Collocation doubles the parent's window, signature
    and mesh exactly.

    Parameters
    ----------
    branch : Branch
    sp : SpecialPoint
        A ``period-doubling`` point of ``branch``.
    ds : float, optional
        First step (default the settings' ``ds``).
    checkpoint, resume :
        As :func:`continuation`.

    Returns
    -------
    Branch
        Its first point is the period-doubling orbit itself (as a ``2k``
        orbit); ``parent`` is ``sp``.
    """
    t_start = time.perf_counter()
    if sp.kind != "period-doubling":
        raise InputError(f"sp: a {sp.kind} point; branch switching here is at period doublings")
    if sp._pt is None:
        raise InputError("sp: carries no continuation state (a point loaded from a table?)")
    st = _settings(settings or branch.settings, ds=ds)
    m = branch._method
    pt = sp._pt
    k = m.periods
    from casgear.orbits import _cont_methods as CM

    if isinstance(m, CM.CollocationMethod):
        m2 = CM.CollocationMethod(m.system, m.p_at(pt.lam), m.index, 2 * k, m.cycle0, m.settings)
        prob = m.problem_at(pt.ctx, pt.lam)
        prob2 = _doubled_problem(m2, prob, pt.w, pt.lam)
        ctx2 = prob2
        from casgear.orbits.collocation import _initial_values

        X, te, Ttot = prob.unpack(pt.w)
        tb = prob.boundary_times(te, Ttot)
        xf = prob.trajectory(X, tb)
        t0 = prob.tau0
        w2 = _initial_values(prob2, lambda t: xf(t0 + np.mod(np.atleast_1d(t) - t0, Ttot)))
    elif isinstance(m, CM.MultipleShootingMethod):
        m2 = CM.MultipleShootingMethod(m.system, m.p_at(pt.lam), m.index, 2 * k, m.cycle0, m.orbit_settings, m.pm)
        ctx2, w2 = None, np.concatenate([pt.w, pt.w])
    else:
        m2 = CM.ShootingMethod(m.system, m.p_at(pt.lam), m.index, 2 * k, m.cycle0, m.orbit_settings, m.pm)
        ctx2, w2 = None, pt.w.copy()
    m2.orbit_settings = m.orbit_settings
    m2.p_base = m.p_base.copy()
    eng = _Engine(m2, st, branch.bounds, branch.param, show_progress)
    lin2 = m2.linearize(ctx2, w2, pt.lam)
    # eigenvector of the doubled monodromy for +1 (the parent's -1)
    evals, evecs = np.linalg.eig(lin2.Px)
    i = int(np.argmin(np.abs(evals - 1.0)))
    v = np.real(evecs[:, i])
    # orthogonal (in the metric) to the parent's tangent
    tx, tl = pt.tx, pt.tl
    c = eng.dot(v, 0.0, tx, tl) / eng.dot(tx, tl, tx, tl)
    dz, dl = v - c * tx, -c * tl
    nrm = eng.norm(dz, dl)
    dz, dl = dz / nrm, dl / nrm
    start = _Pt(m2, getattr(lin2, "prob", ctx2), w2, pt.lam, lin2, 0)
    start.tx, start.tl = dz, dl
    start.tw = eng._direction(lin2, dz, dl)
    start.mu = lin2.multipliers()
    start.det = lin2.bordered_sign(eng.A * dz, eng.B * dl)
    start.key = m2.signature_key(start.ctx)
    lab = label or f"{branch.label}>P{2 * k}"
    store = (_Checkpoint(checkpoint, start.orbit, branch.param, branch.bounds, st, "forward", label=lab)
             if checkpoint is not None else None)
    child = _run(eng, start, (1,), start.orbit, branch.param, branch.bounds, st, label=lab, first_step_detect=False,
                 parent_periods=k, store=store, resume=resume)
    child.parent = sp
    child.seconds = time.perf_counter() - t_start
    return child


def _doubled_problem(m2, prob, w, lam):
    """The collocation problem of the doubled window: the parent's
    boundaries, modes and mesh twice over."""
    from casgear.orbits.collocation import Boundary, Signature, _Problem

    X, te, Ttot = prob.unpack(w)
    tb = prob.boundary_times(te, Ttot)
    bd = prob.sig.boundaries
    new_b, times = [], []
    for rep in (0, 1):
        for jb, b in enumerate(bd):
            if rep == 1 and jb == 0:
                continue
            if b.kind == "fixed":
                new_b.append(Boundary("fixed", 0.5 * rep + 0.5 * float(b.sigma)))
            else:
                new_b.append(b)
            times.append(tb[jb] + rep * Ttot)
    modes = np.vstack([prob.sig.modes, prob.sig.modes])
    sig = Signature(tuple(new_b), modes, np.array(times), prob.sig.names)
    p = m2.p_at(lam)
    T = float(m2.system.base_period(p))
    k2 = 2 * prob.periods
    return _Problem(m2.system, p, sig, m2.settings, periods=k2, cycle0=prob.cycle0, autonomous=False,
                    intervals=m2.settings.intervals_per_period * k2, Ttot=k2 * T, tau0=prob.cycle0 * T)


def switchable(sp: SpecialPoint) -> bool:
    """A period doubling a doubled branch can leave from: its multiplier is
    -1 (not a crossing by a jump of a non-smooth map's multiplier)."""
    return (sp.kind == "period-doubling" and sp._pt is not None and not sp.info.get("test_jumps")
            and abs(sp.multiplier + 1) < 1e-3)


def switch_order(branch: Branch) -> list[SpecialPoint]:
    """The switchable period doublings of a branch, those of orbits whose
    other multipliers all lie inside the unit circle first (the ones a
    sweep can see: the doubled orbit born there may be stable), then along
    the branch."""
    def others_out(sp):
        mu = np.asarray(sp.orbit.multipliers) if sp.orbit is not None else np.zeros(0)
        if mu.size == 0:
            return 0
        i = int(np.argmin(np.abs(mu - sp.multiplier)))
        return int(np.sum(np.abs(np.delete(mu, i)) > 1 + 1e-6))

    pds = [sp for sp in branch.special_points if switchable(sp)]
    # a return of the period-1 orbit to stability (the end of a bubble) after a PD
    # of the same stretch comes after the other PDs: its doubled branch is the bubble
    return sorted(pds, key=lambda sp: (others_out(sp), _stable_side(branch, sp), sp.s))


def _stable_side(branch: Branch, sp: SpecialPoint) -> int:
    """0 when the orbit just before ``sp`` along the branch is stable (a
    period doubling that destabilises a stable stretch), else 1."""
    i = sp.index
    return 0 if 0 <= i < len(branch.points) and branch.points[i].stable else 1


def child_label(branch: Branch) -> str:
    """``P1>P2``, then ``P1>P2b``, ``P1>P2c``, ... for more children of the same branch."""
    base = f"{branch.label}>P{2 * branch.periods}"
    n = len(branch.children)
    return base if n == 0 else base + "bcdefghijklmnopqrstuvwxyz"[min(n - 1, 24)]


def _switch_all(branch: Branch, depth: int, show_progress: bool) -> None:
    if depth <= 0:
        return
    pds = switch_order(branch)[: branch.settings.max_switch]
    for sp in pds:
        # a PD the previous child already reached (a period-doubling bubble) gives the same branch
        if any(_passes(c, sp) for c in branch.children):
            continue
        try:
            child = switch_period_doubling(branch, sp, show_progress=show_progress, label=child_label(branch))
        except (InputError, ConvergenceError, np.linalg.LinAlgError) as exc:
            sp.info["switch_error"] = str(exc)
            continue
        branch.children.append(child)
        _switch_all(child, depth - 1, show_progress)


def _passes(child: Branch, sp: SpecialPoint) -> bool:
    """The doubled branch ``child`` reached the period doubling ``sp`` of its
    parent (a period-doubling bubble: it returns to its parent there, where
    its parameter turns: a fold of the doubled branch)."""
    if sp.kind != "period-doubling":
        return False
    tol = 1e-7 * (1 + abs(sp.value))
    if child.parent is not None and abs(child.parent.value - sp.value) <= tol:
        return True
    return any(q.kind == "fold" and abs(q.value - sp.value) <= 1e-6 * (1 + abs(sp.value))
               for q in child.special_points)


def pd_cascade(branch: Branch):
    """The period-doubling cascade reached by branch switching.

    From ``branch``, take its first period doubling along the branch that a
    child was switched at (without children: its first period doubling),
    that child, its own first switched (or first) period doubling, and so on.

    Returns
    -------
    pandas.DataFrame
        One row per level: ``level`` (0 for ``branch``), ``label``,
        ``periods`` (of the orbit that doubles), ``value`` (the PD's
        parameter), ``interval`` (``value_n - value_{n-1}``), ``ratio``
        ``(v_{n-1} - v_{n-2}) / (v_n - v_{n-1})`` (Feigenbaum's 4.669... in
        the limit), NaN where undefined.
    """
    import pandas as pd

    rows = []
    b = branch
    level = 0
    while b is not None:
        pds = [sp for sp in b.special_points if sp.kind == "period-doubling"]
        if not pds:
            break
        # the first (along the branch) that a child was switched at, else the first
        switched = [q for q in pds if any(c.parent is q for c in b.children)]
        sp = switched[0] if switched else pds[0]
        rows.append({"level": level, "label": b.label, "periods": int(b.periods), "value": float(sp.value),
                     "error": float(sp.error)})
        nxt = [c for c in b.children if c.parent is sp]
        b = nxt[0] if nxt else None
        level += 1
    df = pd.DataFrame(rows, columns=["level", "label", "periods", "value", "error"])
    v = df["value"].to_numpy() if len(df) else np.zeros(0)
    iv = np.full(len(v), np.nan)
    rt = np.full(len(v), np.nan)
    if len(v) > 1:
        iv[1:] = np.diff(v)
    if len(v) > 2:
        rt[2:] = iv[1:-1] / iv[2:]
    df["interval"] = iv
    df["ratio"] = rt
    return df


# ---------------------------------------------------------------------------
# the helper for studies and the report
# ---------------------------------------------------------------------------
def period1_branches(system, param: str, bounds: Sequence[float], p: Any = None, *, start: float | None = None,
                     method: str = "shooting", integrator=None, switch_pd: int = 2, periods: int | None = None,
                     settings: ContinuationSettings | None = None, show_progress: bool = False,
                     transient: int = 500, x0=None) -> Branch:
    """The period-``k`` branch (``k`` the excitation period: 1 healthy, ``z_s``
    with a chipped sun) over a sweep's range, its special points and the
    period-doubled branches: what a bifurcation diagram is overlaid with.

    Parameters
    ----------
    system : System
    param : str
        The swept parameter.
    bounds : (lo, hi)
        The sweep's range.
    p : parameters, optional
        The sweep's fixed parameters (``fix=``).
    start : float, optional
        Where the orbit is found (default ``lo``: at low speed the period-1
        orbit is the attractor a transient reaches).
    method : {"shooting", "multiple-shooting", "collocation"}
    integrator : RK4, optional
        The sweep's integrator (so that the branch is the sweep's map's).
    switch_pd : int
        Period-doubling switching depth.
    periods : int, optional
        Default ``system.period_cycles``.

    Returns
    -------
    Branch
        With ``children``; ``branch.all_branches()`` lists every branch.
    """
    from casgear.orbits.find import find_orbit

    lo, hi = _bounds(bounds, param)
    pv = system.p_vector(p)
    at = lo if start is None else float(start)
    pv[system.param_index(param)] = at
    k = system.period_cycles if periods is None else periods
    orbit = find_orbit(system, pv, periods=k, method=method, integrator=integrator, transient=transient, x0=x0,
                       estimate_accuracy=False)
    if not orbit.ok:
        raise ConvergenceError(f"no periodic orbit found at {param} = {at:g}: {orbit.status.message}")
    return continuation(orbit, param, (lo, hi), switch_pd=switch_pd, settings=settings, show_progress=show_progress)


# ---------------------------------------------------------------------------
# checkpoints
# ---------------------------------------------------------------------------
class _Checkpoint:
    """The state of a running continuation in one ``.npz`` (atomic writes):
    every accepted point's unknowns, parameter and tangent orientation, the
    special points, and the directions done; no pickles."""

    every = 5

    def __init__(self, path, orbit, param, bounds, st, direction, label=""):
        from pathlib import Path

        self.path = Path(path)
        self.definition = {"system": orbit.system.code_hash(), "model": orbit.system.name, "param": param,
                           "bounds": list(bounds), "settings": st.as_dict(), "direction": direction,
                           "periods": int(orbit.periods), "method": orbit.method, "label": label,
                           "x0": [float(v) for v in np.round(orbit.x0, 12)],
                           "p": [float(v) for v in np.round(orbit.p, 12)]}

    def save(self, eng, start, halves):
        from casgear.io import atomic_write, jsonable

        arrays: dict[str, np.ndarray] = {}
        meta = {"definition": self.definition, "halves": {}}
        for d, h in halves.items():
            hm = {"done": bool(h["done"]), "reason": h["reason"], "ds": float(h.get("ds", 0.0)), "pts": [],
                  "special": []}
            for i, pt in enumerate(h["pts"]):
                key = f"d{d}_p{i}"
                arrays[key] = np.asarray(pt.w, dtype=float)
                hm["pts"].append(self._pt_meta(eng, pt))
            for i, sp in enumerate(h["special"]):
                key = f"d{d}_s{i}"
                arrays[key] = np.asarray(sp._pt.w, dtype=float)
                spm = {k: v for k, v in sp.summary().items()}
                spm.update(self._pt_meta(eng, sp._pt), s_local=float(sp.s), info=jsonable(sp.info))
                hm["special"].append(spm)
            meta["halves"][str(d)] = hm
        arrays["meta"] = np.frombuffer(json.dumps(jsonable(meta)).encode(), dtype=np.uint8)
        atomic_write(self.path, lambda tmp: np.savez(tmp, **arrays))

    @staticmethod
    def _pt_meta(eng, pt):
        return {"lam": float(pt.lam), "tx": [float(v) for v in pt.tx], "tl": float(pt.tl), "s": float(pt.s),
                "iters": int(pt.iters), "ctx": eng.m.ctx_state(pt.ctx)}

    def load(self, eng, start) -> dict:
        if not self.path.exists():
            return {}
        try:
            with np.load(self.path) as z:
                meta = json.loads(bytes(z["meta"]).decode())
                arrays = {k: z[k] for k in z.files if k != "meta"}
        except (OSError, ValueError, KeyError) as exc:
            raise InputError(f"{self.path}: not a readable continuation checkpoint ({exc})") from None
        if meta.get("definition") != json.loads(json.dumps(self.definition)):
            raise InputError(f"{self.path}: the checkpoint belongs to another continuation (model, parameter, "
                             "bounds, settings or start differ); remove it or drop resume")
        out = {}
        for ds_, hm in meta["halves"].items():
            d = int(ds_)
            pts = []
            for i, pm in enumerate(hm["pts"]):
                pts.append(self._rebuild(eng, arrays[f"d{d}_p{i}"], pm))
            sps = []
            for i, spm in enumerate(hm["special"]):
                pt = self._rebuild(eng, arrays[f"d{d}_s{i}"], spm)
                num = lambda v: float("nan") if v is None else float(v)  # noqa: E731 - JSON null is NaN
                mu = complex(num(spm["multiplier_re"]), num(spm["multiplier_im"]))
                sp = SpecialPoint(kind=spm["kind"], value=spm["value"], orbit=pt.orbit, s=spm["s_local"],
                                  multiplier=mu, angle=num(spm["angle"]), multiplicity=spm["multiplicity"],
                                  error=num(spm["error"]), converged=spm["converged"], mesh=spm["mesh"] or None,
                                  meshes=tuple(x for x in spm["meshes"].split(",") if x), flank=spm["flank"] or None,
                                  event=spm["event"] or None, appears=spm["appears"] or None, info=spm.get("info", {}))
                sp._pt = pt
                sps.append(sp)
            out[d] = {"pts": pts, "special": sps, "done": hm["done"], "reason": hm["reason"], "ds": hm["ds"]}
        return out

    @staticmethod
    def _rebuild(eng, w, pm) -> _Pt:
        m = eng.m
        ctx = m.ctx_from_state(pm["ctx"], pm["lam"]) if pm["ctx"] is not None else None
        lin = m.linearize(ctx, w, pm["lam"])
        pt = _Pt(m, getattr(lin, "prob", ctx), w, pm["lam"], lin, pm["iters"])
        eng.finish(pt, (np.asarray(pm["tx"]), pm["tl"]))
        pt.s = pm["s"]
        return pt
