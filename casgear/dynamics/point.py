"""One parameter point: its attractor, motion type and Lyapunov exponents.

:func:`attractor` is the per-point analysis of every sweep, usable on its
own (DynamicalSystems.jl style: one function per analysis, the shared
keywords of :mod:`casgear.solve.settings`).

Shared keywords
---------------
transient : int, "auto" or AutoTransient
    Base periods discarded at each point (rounded up so that samples fall
    on the section's phase: a multiple of ``period_cycles`` for the fault
    section); ``"auto"`` (:class:`AutoTransient`): as many as the motion
    needs to settle, at most 500.
samples : int
    Poincaré samples kept per point, in *section* periods (``samples *
    period_cycles`` base periods for the fault section).
integrator : RK4, optional
    The period map's settings (default ``RK4()``: 256 steps per base
    period, compiled); see :mod:`casgear.solve.settings`.
section : {"mesh", "fault"}
    ``mesh``: a sample every base period; ``fault``: every excitation period
    (``period_cycles`` base periods, 18 for a chipped 18-tooth sun).  Motion
    periods count in this section.
x0 : array, optional
    Initial state of every cold start; default ``static_state(system, p)``.
lyapunov : bool or int
    ``True``: the largest Lyapunov exponent over the sampled periods;
    an integer ``k``: the ``k`` largest exponents (``system.nx``: the whole
    spectrum, by QR).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping, NamedTuple

import numpy as np
import pandas as pd

from casgear.dynamics.classify import Motion, _size, classify_motion, find_period, same_attractor
from casgear.dynamics.lyapunov import _initial_tangent
from casgear.errors import HasStatus, InputError, Status, stop_requested
from casgear.solve.simulation import initial_state, solver_for, static_state
from casgear.solve.settings import RK4, as_integrator, as_section, check_float, check_int

__all__ = ["Attractor", "AutoTransient", "attractor", "fault_period"]


@dataclass(frozen=True)
class AutoTransient:
    """``transient="auto"``: discard base periods until the motion has settled.

    Parameters
    ----------
    max : int
        Base periods discarded at most (default 500, the paper's fixed
        protocol): a motion that has not settled by then is sampled after
        exactly ``max`` periods, as the fixed protocol would.
    rtol : float, optional
        Recurrence tolerance relative to the attractor size (max-norm over
        all states, the classifier's size and floor); default a tenth of
        the classification's ``rtol`` (1e-3 unless ``classify`` sets it),
        so that the samples that follow pass the classifier's test with a
        margin.

    Notes
    -----
    The state is integrated in blocks (``block_periods`` of the period
    map: 64 base periods, 72 = 4 fault periods for the chipped sun) and
    checked after each block:

    * **periodic**: for a window of the last ``W`` base periods, ``W`` = 2, 4
      or 8 times ``L`` (``L`` the excitation period, 16 base periods without
      a fault), some lag ``n <= W/2`` gives ``max_k |x_{k+n} - x_k| <= rtol *
      size`` over the whole window (the recurrence of a period-``n`` orbit
      over at least two of its periods and whole excitation periods), and the
      mismatch is not growing (its maximum over the last ``n`` lags is
      at most that over the first ``n`` lags: the map contracts onto the
      orbit), and no divisor ``m`` of ``n`` has a mismatch that still
      shrinks over the window, compared over a whole period ``n`` at its
      start and at its end (a transient decaying onto a period-``m``
      orbit can recur at a multiple of ``m`` first).
      Sampling starts at the window's start (its states are on the orbit to
      the tolerance), so a period-1 orbit that settles after 40 periods is
      sampled from period 64 - 32 = 32 or 64 on.
    * **not periodic**: a motion that never recurs is sampled after ``max -
      samples`` periods when it looks stationary then (the last two windows
      of ``4 L`` periods agree in their 10/50/90 % quantiles to 25 % of the
      size, :func:`same_attractor` for clouds), so the samples end where the
      fixed protocol's transient ends; and it is watched until ``max``
      periods all the same (the checks go on through the samples): a
      chaotic transient that settles onto a periodic orbit before ``max``
      restarts the samples there.  So auto gives the fixed protocol's
      answer for every motion that settles within ``max`` periods, and saves
      time where it settles early (periodic points: the transient shrinks to
      the settling time) and where samples and watch overlap (non-periodic
      points: ``samples`` periods fewer).
    * **the orbit refined**: once the window recurs at lag ``n``, one Newton
      step on ``P^n(x) = x`` from the state at the sampling start, with the
      exact tangent of the RK4 map (the monodromy ``M`` over the ``n``
      periods, ``nx`` directions), lands on the fixed point (quadratic
      convergence from the watch's tolerance: ~1e-12 of the orbit's size);
      the samples are the refined orbit's ``n`` period-end states repeated,
      and the Lyapunov exponents are its Floquet exponents ``log|mu_i| /
      (n T)`` (``mu`` the eigenvalues of ``M``, sorted by modulus,
      largest first): exact for the map, where Benettin's loop over the
      samples only approaches them (its error ~ 1/samples).  The step is
      kept only if the residual after it is within the watch's tolerance
      and not above the one before, ``M - I`` is regular and the orbit
      attracts (``|mu_1| < 1``); otherwise the samples are integrated as
      the fixed protocol does.  Without exponents the step is taken only
      where it is cheaper than integrating the samples (``n (nx + 2) <
      samples``).  Non-periodic motions keep Benettin's loop over their
      samples.

    The transient used is recorded per point (``transient`` in the points
    table).
    """

    max: int = 500
    rtol: float | None = None

    def __post_init__(self):
        object.__setattr__(self, "max", check_int("transient max", self.max, 0, "base periods"))
        if self.rtol is not None:
            object.__setattr__(self, "rtol", check_float("transient rtol", self.rtol, "-", lo=0, hi=1,
                                                         lo_open=True, hi_open=True))

    def as_dict(self) -> dict[str, Any]:
        return {"mode": "auto", "max": self.max, "rtol": self.rtol}


def as_transient(value: Any) -> "int | AutoTransient":
    """An int (fixed), or :class:`AutoTransient` for ``"auto"``."""
    if isinstance(value, AutoTransient):
        return value
    if isinstance(value, str):
        if value.strip().lower() == "auto":
            return AutoTransient()
        raise InputError(f"transient = {value!r}: must be a number of base periods (an integer >= 0) or 'auto'")
    return check_int("transient", value, 0, "base periods")


@dataclass(frozen=True)
class _Settings:
    transient: "int | AutoTransient" = 500
    samples: int = 200
    integrator: RK4 = RK4()
    section: str = "mesh"
    lyapunov: int = 0
    outputs: bool = True
    keep_samples: int | None = None
    x0: tuple[float, ...] | None = None
    classify: tuple[tuple[str, Any], ...] = ()

    def as_dict(self) -> dict[str, Any]:
        d = {k: getattr(self, k) for k in self.__dataclass_fields__ if k != "integrator"}
        d["classify"] = dict(self.classify)
        d["x0"] = None if self.x0 is None else list(self.x0)
        if isinstance(self.transient, AutoTransient):
            d["transient"] = self.transient.as_dict()
        return d


def _validate_settings(system, *, transient, samples, integrator, section, lyapunov, outputs, keep_samples, x0,
                       classify) -> tuple[_Settings, Any]:
    """Validated settings and the built period map (a map given as
    ``integrator`` is used as is)."""
    transient = as_transient(transient)
    samples = check_int("samples", samples, 1, "section periods")
    sec = as_section(section, stroboscopic=True).kind
    if lyapunov is True:
        k = 1
    elif lyapunov is False or lyapunov is None:
        k = 0
    else:
        k = check_int("lyapunov", lyapunov, 0, "exponents")
        if k > system.nx:
            raise InputError(f"lyapunov = {k} (exponents): the system {system.name!r} has {system.nx} states, "
                             f"must be True/False or 1..{system.nx}")
    integ = as_integrator(integrator)
    if getattr(integ, "kind", None) == "cvodes" or getattr(getattr(integ, "settings", None), "kind", None) == "cvodes":
        raise InputError("integrator: sweeps and attractors iterate the RK4 period map; give RK4(...) "
                         "(CVODES is for accuracy checks with simulate)")
    pm = solver_for(system, integ)
    if keep_samples is not None:
        keep_samples = check_int("keep_samples", keep_samples, 0, "samples")
    if x0 is not None:
        x0 = np.asarray(x0, dtype=float).ravel()
        if x0.size != system.nx or not np.all(np.isfinite(x0)):
            raise InputError(f"x0: {x0.size} values, must be {system.nx} finite values "
                             f"({', '.join(system.states)})")
        x0 = tuple(float(v) for v in x0)
    cl = dict(classify or {})
    allowed = {"rtol", "max_period", "lle_tol", "floor", "scale", "divergence_threshold"}
    bad = set(cl) - allowed
    if bad:
        raise InputError(f"classify: unknown keys {sorted(bad)}; allowed: {', '.join(sorted(allowed))}")
    st = _Settings(transient, samples, pm.settings, sec, k, bool(outputs), keep_samples, x0,
                   tuple(sorted(cl.items())))
    return st, pm


@dataclass(frozen=True)
class Attractor(HasStatus):
    """The attractor reached at one parameter point.

    Attributes
    ----------
    p : ndarray
        Parameter vector.
    samples : ndarray (n, nx)
        Poincaré samples (section states after the transient).
    tau_samples : ndarray (n,)
    cycles : ndarray (n,) of int
        Base cycle of each sample (``tau_samples = cycles * T``), counted
        from ``tau = 0`` of this point's run, which starts at base cycle
        ``cycle0 mod period_cycles``.
    outputs : dict of name -> ndarray (n,)
        System outputs at the samples (e.g. the dynamic transmission errors).
    motion : Motion
    exponents : ndarray
        Lyapunov exponents per unit time (empty if not computed).
    x_final : ndarray (nx,)
    cycle_final : int
        Base cycle at the end (continue with ``x0=x_final, cycle0=cycle_final``).
    status : casgear.errors.Status
        ``ok``, ``diverged`` or ``failed`` with its message; ``.ok``.
    section : str
    states : tuple of str
    x0 : ndarray or None
        The start state of the run.
    transient : int
        Base periods discarded before the first sample (what ``"auto"``
        chose, or the fixed number rounded up to the section's phase).
    diverged_period, diverged_tau : int, float
        Where a diverged run became non-finite: the base period of this run
        (1 = the first) and the time at its end; 0 and NaN otherwise.  A
        diverged run keeps no samples (its last finite states may be
        anything up to 1e308).
    """

    p: np.ndarray
    samples: np.ndarray
    tau_samples: np.ndarray
    cycles: np.ndarray
    outputs: dict
    motion: Motion
    exponents: np.ndarray
    x_final: np.ndarray
    cycle_final: int
    status: Status
    section: str
    states: tuple[str, ...] = ()
    x0: np.ndarray | None = None
    transient: int = 0
    diverged_period: int = 0
    diverged_tau: float = float("nan")

    @property
    def lle(self) -> float:
        return float(self.exponents[0]) if len(self.exponents) else float("nan")

    def frame(self) -> pd.DataFrame:
        """Samples as a DataFrame: ``tau``, ``cycle``, states, outputs (the
        schema of every result's ``frame()``)."""
        df = pd.DataFrame(self.samples, columns=list(self.states) or None)
        df.insert(0, "cycle", self.cycles)
        df.insert(0, "tau", self.tau_samples)
        for k, v in self.outputs.items():
            df[k] = v
        return df


class _Diverged(Exception):
    def __init__(self, period: int):
        self.period = int(period)


#: A state beyond this magnitude counts as diverged (dimensionless states are O(1..1e3); a run past
#: 1e100 is on its way to overflow, and its samples would scale every figure to them).
DIVERGED_ABS = 1e100


def _first_bad(X: np.ndarray) -> int | None:
    """Row of the first period-end state that is non-finite or beyond :data:`DIVERGED_ABS`."""
    with np.errstate(invalid="ignore"):
        bad = ~np.all(np.abs(X) < DIVERGED_ABS, axis=1)
    return int(np.argmax(bad)) if bad.any() else None


class _Watch:
    """The checks of ``transient="auto"`` on a growing record of period-end
    states (:class:`AutoTransient`)."""

    def __init__(self, system, st: _Settings, cl: dict):
        pc = max(int(system.period_cycles), 1)
        L = pc if pc > 1 else 16
        self.windows = (2 * L, 4 * L, 8 * L)
        self.W_est = 4 * L
        # a tenth of the classification's tolerance: the samples that follow must pass it with margin
        self.rtol = st.transient.rtol if st.transient.rtol is not None else 0.1 * float(cl.get("rtol", 1e-3))
        self.floor = float(cl.get("floor", 1e-3))
        self.scale = cl.get("scale")

    def settled(self, X: np.ndarray, t: int) -> tuple[int, int, float] | None:
        """``(start, n, tol)`` of a window ending at ``t`` that recurs at lag
        ``n`` (base periods) to ``tol`` (state units); None if none does."""
        for W in self.windows:
            if W > t:
                break
            Y = X[t - W:t]
            tol = self.rtol * _size(Y, self.floor, self.scale)
            N = W // 2
            # candidate lags from the last state alone (cheap: a chaotic window has none)
            last = np.max(np.abs(Y[-1] - Y[W - 1 - np.arange(1, N + 1)]), axis=1)
            for n in np.flatnonzero(last <= tol) + 1:
                d = np.max(np.abs(Y[n:] - Y[:-n]), axis=1)
                if d.max() > tol or not self._not_growing(d, n, tol):
                    continue
                if any(self._converging_to(Y, m, n, tol) for m in range(1, n) if n % m == 0):
                    return None  # still settling onto a shorter period: not yet
                return t - W, int(n), float(tol)
        return None

    @staticmethod
    def _not_growing(d: np.ndarray, n: int, tol: float) -> bool:
        # compare whole orbit periods (the first n and the last n lags): a
        # converged orbit repeats its phases, a contracting one shrinks
        return float(np.max(d[-n:])) <= max(float(np.max(d[:n])), 1e-6 * tol)

    @staticmethod
    def _converging_to(Y: np.ndarray, m: int, n: int, tol: float) -> bool:
        """The mismatch at lag ``m`` still shrinks by more than 10 % over the
        window: a transient decaying onto a period-``m`` orbit, which a
        longer lag ``n`` can match first (e.g. a period-5 orbit whose
        transient rotates with period 3 recurs at lag 15 before it does at
        lag 5).  The mismatch is compared over whole periods ``n`` of the
        recurrence at its start and end (on a converged period-``n`` orbit
        the lag-``m`` mismatch is itself ``n``-periodic: comparing ``m``
        phases at the start with ``m`` other phases at the end would call a
        period-18 orbit of the chipped sun "still converging" for ever)."""
        d = np.max(np.abs(Y[m:] - Y[:-m]), axis=1)
        first, last = float(np.max(d[:n])), float(np.max(d[-n:]))
        return first > tol and last < 0.9 * first

    def near(self, X: np.ndarray, t: int) -> bool:
        """Some window ending at ``t`` recurs at ten times the watch's
        tolerance (the classifier's)."""
        rtol, self.rtol = self.rtol, 10 * self.rtol
        try:
            return self.settled(X, t) is not None
        finally:
            self.rtol = rtol

    def stationary(self, X: np.ndarray, t: int) -> bool:
        W = self.W_est
        if t < 2 * W:
            return False
        return same_attractor(X[t - 2 * W:t - W], X[t - W:t], floor=self.floor, cloud=True)


def _align(n: int, cycle0: int, c: int) -> int:
    """``n`` rounded up so that the samples fall on the section's phase."""
    return int(n) + (-(int(cycle0) + int(n))) % int(c)


def _auto_next(t: int, B: int, Z: int, nsp: int) -> int:
    """Where the next block of ``transient="auto"`` ends (base periods): the next multiple of ``B``, or
    sooner the watch's targets ``max - samples`` and ``max``."""
    return min([(t // B + 1) * B] + [q for q in (max(Z - nsp, 0), Z) if q > t])


def _auto_check(watch: _Watch, H: np.ndarray, t: int, Z: int, nsp: int, cycle0: int, c: int):
    """The watch's decision after a block ending at ``t`` (``H`` the ``t`` period-end states so far):
    ``(ntr, final, rec)`` when the transient ends there (settled at ``rec``, or ``max`` reached, or a
    stationary non-periodic motion sampled provisionally: ``final`` False), else None (go on)."""
    rec = watch.settled(H, t)
    if rec is not None:
        return _align(rec[0], cycle0, c), True, rec
    if t >= Z:
        return _align(Z, cycle0, c), True, None
    if t >= Z - nsp and watch.stationary(H, t):
        return _align(t, cycle0, c), False, None
    return None


def _auto_run(pm, xs, p, cycle0: int, c: int, nsp: int, st: _Settings, watch: _Watch):
    """``transient="auto"``: returns ``(ntr, H, final, rec)`` with ``H`` the
    period-end states integrated so far (``ntr`` may be below ``len(H)``)
    and ``rec`` the watch's ``(start, lag, tol)`` when the motion recurs
    (else None); raises :class:`_Diverged`."""
    Z = st.transient.max
    nx = xs.size
    B = max(int(getattr(pm, "block_periods", 64)), 1)
    H = np.empty((0, nx))
    t, x = 0, xs
    while True:
        nxt = _auto_next(t, B, Z, nsp)
        X = np.asarray(pm.advance(x, p, nxt - t, cycle0=cycle0 + t), dtype=float).reshape(-1, nx)
        bad = _first_bad(X)
        if bad is not None:
            raise _Diverged(t + bad + 1)
        H = np.vstack([H, X])
        t, x = nxt, X[-1]
        got = _auto_check(watch, H, t, Z, nsp, cycle0, c)
        if got is not None:
            ntr, final, rec = got
            return ntr, H, final, rec


class _Transient(NamedTuple):
    """A point's transient computed outside :func:`_compute_point` (the lanes of a batch kernel,
    :func:`batch_transients`): the start state ``xs``, and either ``diverged`` (the base period in which
    the lane became non-finite, > 0) or what :func:`_auto_run` returns (``ntr, H, final, rec``; for a
    fixed transient ``H`` holds its ``ntr`` states, ``final`` True, ``rec`` None)."""

    xs: np.ndarray
    ntr: int
    H: np.ndarray
    final: bool
    rec: tuple | None
    diverged: int = 0


def batch_transients(bm, system, P: np.ndarray, XS: np.ndarray, st: _Settings, pm=None) -> list[_Transient]:
    """The transients of cold starts ``XS[i]`` (at base cycle 0) at parameters ``P[i]``, all as lanes of
    the batch kernel ``bm`` (:class:`casgear.dynamics.batch.BatchMap`, one parameter vector per lane), in
    the blocks of the scalar path (``block_periods`` of the period map ``pm``, 64 base periods) with the
    same per-point decisions between blocks (:func:`_auto_check` for ``transient="auto"``, else the fixed
    number of periods rounded up to the section's phase); a lane retires when its transient ends or it
    diverges.  :func:`_compute_point` finishes each point from its record (``pre=``) with the scalar map.
    Where the scalar path would then integrate the samples plainly in one go (no exponents, a final start
    that is not a recurrence: a fixed transient, or ``max`` reached), the lane integrates them too and
    ``H`` holds them (``_sample`` takes the samples already in ``H``).  The watch reads every base period
    (:meth:`BatchMap.advance_periods`), so an excitation period of several base cycles (a chipped tooth)
    is as the scalar path: blocks of ``block_periods`` (whole excitation periods), samples on the
    section's phase."""
    L, nx = XS.shape
    c = int(system.period_cycles) if st.section == "fault" else 1
    auto = isinstance(st.transient, AutoTransient)
    nsp = st.samples * c
    B = max(int(getattr(pm, "block_periods", 64)), 1)
    if auto:
        Z = st.transient.max
        cl = dict(st.classify)
        watches = [_Watch(system, st, cl) for _ in range(L)]
    else:
        Z = _align(st.transient, 0, c)
    out: list[_Transient | None] = [None] * L
    Hs: list[list[np.ndarray]] = [[] for _ in range(L)]
    # samples in the kernel as well where the scalar path would integrate them plainly in one go: no
    # exponents (no tangent) and a final start (not a provisional one, whose samples the watch checks)
    # that is not a recurrence (those are refined by the monodromy, or sampled by _sample)
    plain = st.lyapunov == 0
    goal: dict[int, _Transient] = {}  # lanes whose transient ended, integrating their samples
    live = np.arange(L)
    X = np.asarray(XS, dtype=float).copy()
    t = 0

    def finish(i, rec: _Transient) -> bool:
        """Record lane ``i``'s transient; True if it goes on integrating its samples."""
        if plain and rec.final and rec.rec is None and not rec.diverged and len(rec.H) < rec.ntr + nsp:
            goal[i] = rec
            return True
        out[i] = rec
        return False

    while live.size:
        if stop_requested():
            raise KeyboardInterrupt
        ends = [goal[i].ntr + nsp for i in live if i in goal]
        if len(ends) == live.size:  # only samples left: in blocks (the stop check), no watch
            nxt = min((t // B + 1) * B, max(ends))
        else:
            nxt = _auto_next(t, B, Z, nsp) if auto else min((t // B + 1) * B, Z)
        if nxt <= t:  # a fixed transient of 0 periods
            for i in live:
                finish(i, _Transient(XS[i], 0, np.empty((0, nx)), True, None))
            live = np.asarray([i for i in live if i in goal], dtype=int)
            continue
        Y = bm.advance_periods(X[live], P[live], nxt - t, np.full(live.size, t))
        keep = []
        for q, i in enumerate(live):
            Yi = Y[q]
            bad = _first_bad(Yi)
            if bad is not None:
                goal.pop(i, None)
                out[i] = _Transient(XS[i], 0, np.empty((0, nx)), True, None, t + bad + 1)
                continue
            Hs[i].append(Yi)
            X[i] = Yi[-1]
            if i in goal:
                if nxt >= goal[i].ntr + nsp:
                    g = goal.pop(i)
                    out[i] = g._replace(H=np.vstack(Hs[i]))
                    continue
            elif auto:
                H = np.vstack(Hs[i]) if len(Hs[i]) > 1 else Hs[i][0]
                Hs[i] = [H]
                got = _auto_check(watches[i], H, nxt, Z, nsp, 0, c)
                if got is not None and not finish(i, _Transient(XS[i], got[0], H, got[1], got[2])):
                    continue
            elif nxt >= Z:
                if not finish(i, _Transient(XS[i], Z, np.vstack(Hs[i]), True, None)):
                    continue
            keep.append(i)
        live = np.asarray(keep, dtype=int)
        t = nxt
    return out


def _compute_point(pm, system, p: np.ndarray, x0: np.ndarray | None, cycle0: int, st: _Settings,
                   pre: _Transient | None = None) -> Attractor:
    """Transient, samples (and tangent) at one point; never raises.  ``pre``: the transient already
    computed from the cold start ``pre.xs`` (:func:`batch_transients`, cycle 0): the point goes on from
    there (samples, orbit refinement, classification) by the scalar map."""
    nx = system.nx
    c = system.period_cycles if st.section == "fault" else 1
    pc = max(int(system.period_cycles), 1)
    cycle0 = int(cycle0) % pc
    cl = dict(st.classify)
    empty = np.empty((0, nx))
    xs = None
    auto = isinstance(st.transient, AutoTransient)
    try:
        if pre is not None:
            xs = np.asarray(pre.xs, dtype=float)
        elif x0 is None:
            xs = static_state(system, p) if st.x0 is None else np.asarray(st.x0, dtype=float)
        else:
            xs = np.asarray(x0, dtype=float).ravel()
        if not np.all(np.isfinite(xs)):
            raise FloatingPointError("non-finite initial state")
        nsp = st.samples * c
        T = system.base_period(p)
        k = st.lyapunov
        try:
            if pre is not None:
                if pre.diverged:
                    raise _Diverged(pre.diverged)
                watch = _Watch(system, st, cl) if auto else None
                ntr, H, final, rec = pre.ntr, pre.H, pre.final, pre.rec
            elif auto:
                watch = _Watch(system, st, cl)
                ntr, H, final, rec = _auto_run(pm, xs, p, cycle0, c, nsp, st, watch)
            else:
                ntr = _align(st.transient, cycle0, c)
                H, final, watch, rec = np.empty((0, nx)), True, None, None
            while True:
                if rec is not None:  # auto found a recurring orbit: refine it, its exponents from its multipliers
                    got = _orbit_samples(pm, H, xs, p, cycle0, ntr, rec, nsp, k, T)
                    if got is not None:
                        break
                    final = True  # not confirmed: integrate the samples from there
                got = _sample(pm, xs, p, cycle0, ntr, nsp, k, T, H, final, watch, st, c, refine=rec is None)
                if not isinstance(got, _Recurs):
                    break
                ntr, H, rec = got  # the watch found the orbit during the samples: refine it there
            S_all, exps, ntr = got
        except _Diverged as dv:
            first = dv.period
            tau_d = (cycle0 + first) * T
            motion = Motion("diverged", section=st.section)
            return Attractor(p, empty, np.empty(0), np.empty(0, int), {}, motion, np.full(k, np.nan),
                             np.full(nx, np.nan), int(cycle0 + first), Status(
                                 "diverged", f"non-finite state (or beyond {DIVERGED_ABS:.0e}) in base period {first} "
                                             f"(tau = {tau_d:.6g})"),
                             st.section, tuple(system.states), xs, 0, first, float(tau_d))
        rows = np.arange(c - 1, nsp, c)
        S = S_all[rows]
        cyc = cycle0 + ntr + rows + 1
        x_final = S_all[-1]
        cycle_final = cycle0 + ntr + nsp
        tau = cyc * T
        motion = classify_motion(S, lle=(exps[0] if len(exps) else None), section=st.section, **cl)
        outputs = system.output(tau, S, p) if (st.outputs and len(S)) else {}
        return Attractor(p, S, tau, cyc.astype(int), outputs, motion, np.asarray(exps, dtype=float),
                         np.asarray(x_final, dtype=float), int(cycle_final), Status(), st.section,
                         tuple(system.states), xs, int(ntr))
    except Exception as exc:  # a sweep records the failure and goes on
        if stop_requested():  # a stop signal that came out of a C call as another exception
            raise KeyboardInterrupt from exc
        msg = f"{type(exc).__name__}: {exc}".replace("\n", " ")[:500]
        nanx = np.full(nx, np.nan)
        return Attractor(p, empty, np.empty(0), np.empty(0, int), {}, Motion("failed", section=st.section),
                         np.full(st.lyapunov, np.nan), nanx, int(cycle0), Status("failed", msg), st.section,
                         tuple(system.states), xs)


def _orbit_samples(pm, H, xs, p, cycle0: int, ntr: int, rec, nsp: int, k: int, T: float):
    """The samples of a motion that ``transient="auto"`` found recurring at
    lag ``n`` (``rec = (start, n, tol)``): one Newton step on ``P^n(x) = x``
    from the state at the sampling start, with the exact tangent of the
    period map (its monodromy ``M``); the ``nsp`` samples are the refined
    orbit's ``n`` period-end states, repeated, and the ``k`` exponents are
    its Floquet exponents ``log |mu_i| / (n T)`` (``mu`` the eigenvalues of
    ``M``, largest modulus first), which Benettin's loop over the samples
    would only approach.  Returns ``(states, exponents, ntr)``, or None when
    the step does not confirm the orbit (the residual after it above the
    watch's tolerance or above the one before it, ``M - I`` singular, the
    orbit not attracting, no tangent map): the caller then integrates the
    samples as the fixed protocol does."""
    _, n, tol = rec
    mono = getattr(pm, "monodromy", None)
    nx = xs.size
    if mono is None or (k == 0 and n * (nx + 2) >= nsp):  # plain samples are cheaper than the monodromy
        return None
    x = xs if ntr == 0 else H[ntr - 1]
    xe, M = mono(x, p, n_periods=n, cycle0=cycle0 + ntr)
    if not (np.all(np.isfinite(xe)) and np.all(np.isfinite(M))):
        return None
    r0 = float(np.max(np.abs(xe - x)))
    try:
        xr = x + np.linalg.solve(M - np.eye(nx), x - xe)
    except np.linalg.LinAlgError:
        return None
    X = np.asarray(pm.advance(xr, p, n, cycle0=cycle0 + ntr), dtype=float).reshape(-1, nx)
    if _first_bad(X) is not None:
        return None
    r1 = float(np.max(np.abs(X[-1] - xr)))
    mu = np.linalg.eigvals(M)
    if not (r1 <= tol and r1 <= max(r0, 1e-12 * max(float(np.max(np.abs(xr))), 1.0))) or np.max(np.abs(mu)) >= 1:
        return None
    with np.errstate(divide="ignore"):
        le = np.sort(np.log(np.abs(mu)))[::-1] / (n * T)
    S = np.tile(X, (-(-nsp // n), 1))[:nsp]
    return S, np.asarray(le[:k], dtype=float), ntr


class _Recurs(NamedTuple):
    """What :func:`_sample` returns when the watch finds the motion recurring
    during a provisional sampling (with ``refine``): the new start, the
    states so far and the watch's ``(start, lag, tol)``."""

    ntr: int
    H: np.ndarray
    rec: tuple


def _sample(pm, xs, p, cycle0: int, ntr: int, nsp: int, k: int, T: float, H: np.ndarray, final: bool, watch,
            st, c, refine: bool = False):
    """The ``nsp`` sampled base periods after ``ntr``: their period-end
    states and (``k`` > 0) the exponents of ``k`` tangent directions
    (Benettin's loop over the samples).  ``H`` holds the states already
    integrated from the start; a provisional start (``final`` False,
    transient "auto") is watched up to the auto maximum and moved to where
    the motion settles.  Returns ``(states, exponents, ntr)``, or with
    ``refine`` and a move a :class:`_Recurs` (the caller refines the
    orbit found, :func:`_orbit_samples`); raises :class:`_Diverged`."""
    nx = xs.size
    Z = st.transient.max if watch is not None else 0
    B = max(int(getattr(pm, "block_periods", 64)), 1)
    Q0 = _initial_tangent(nx, k, 0) if k else None
    while True:
        if len(H) < ntr:  # the rest of the transient (all of it for the fixed protocol)
            t0 = len(H)
            Xt = np.asarray(pm.advance(H[-1] if t0 else xs, p, ntr - t0, cycle0=cycle0 + t0),
                            dtype=float).reshape(-1, nx)
            bad = _first_bad(Xt)
            if bad is not None:
                raise _Diverged(t0 + bad + 1)
            H = np.vstack([H, Xt]) if t0 else Xt
        x = xs if ntr == 0 else H[ntr - 1]
        if k == 0:
            have = H[ntr:ntr + nsp]
            pieces, logs = [have], []
            done = len(have)
        else:
            pieces, logs, done = [], [], 0
        Q = Q0
        moved = False
        while done < nsp:
            # watch in blocks while a provisional start can still move (t <= Z), else in one go
            t_abs = ntr + done
            step = nsp - done
            if not final and t_abs < Z:
                step = min(step, (t_abs // B + 1) * B - t_abs)
            xc = x if done == 0 else pieces[-1][-1]
            if k == 0:
                X = np.asarray(pm.advance(xc, p, step, cycle0=cycle0 + t_abs), dtype=float).reshape(-1, nx)
                bad = _first_bad(X)
                if bad is not None:
                    raise _Diverged(t_abs + bad + 1)
            else:
                X, lr, Q, n_ok = pm.tangent_run(xc, Q, p, step, cycle0=(cycle0 + t_abs) % max(int(pm.period_cycles), 1))
                if n_ok < step:
                    raise _Diverged(t_abs + n_ok + 1)
                bad = _first_bad(X)
                if bad is not None:
                    raise _Diverged(t_abs + bad + 1)
                logs.append(lr)
            pieces.append(X)
            done += len(X)
            if not final and t_abs < Z:
                if len(H) < ntr + done:
                    H = np.vstack([H[:ntr]] + [q for q in pieces if len(q)])
                rec = watch.settled(H, ntr + done)
                if rec is not None and rec[0] <= Z:
                    ntr, final, moved = _align(rec[0], cycle0, c), True, True
                    if refine:
                        return _Recurs(ntr, H, rec)
                    break
        if moved:
            continue
        if not final and watch.near(H, min(len(H), Z)):
            # recurs at the classifier's tolerance (not yet at the watch's) as the watch ends: settling
            # right at the end, where the fixed protocol's samples begin -- sample as it would
            ntr, final = _align(Z, cycle0, c), True
            continue
        states = np.vstack([q for q in pieces if len(q)])[:nsp]
        exps = np.vstack(logs)[:nsp].sum(axis=0) / (nsp * T) if k else np.empty(0)
        return states, exps, ntr


def attractor(system, p: Any = None, *, x0=None, cycle0: int = 0, transient: int = 500, samples: int = 200,
              integrator=None, section="mesh", lyapunov: bool | int = False, outputs: bool = True,
              classify: Mapping[str, Any] | None = None) -> Attractor:
    """Poincaré samples, motion type and (optionally) Lyapunov exponents at
    one parameter point.

    Parameters
    ----------
    system : casgear.System
    p : None, mapping name -> value, or full vector
        Parameters (default ``system.defaults``).
    x0, cycle0, transient, samples, integrator, section, lyapunov :
        The shared keywords (module docstring); continue a previous run with
        ``x0=a.x_final, cycle0=a.cycle_final``.
    outputs : bool
        Evaluate the system outputs at the samples.
    classify : mapping
        Keywords of :func:`casgear.dynamics.classify_motion`.

    Returns
    -------
    Attractor
        Failures do not raise: see ``status`` and ``message``.

    Examples
    --------
    >>> a = attractor(system, {"omega": 0.5}, lyapunov=True)      # doctest: +SKIP
    >>> a.motion.label, a.lle                                     # doctest: +SKIP
    ('period-1 (mesh)', -0.049)
    """
    pv = system.p_vector(p)
    st, pm = _validate_settings(system, transient=transient, samples=samples, integrator=integrator,
                                section=section, lyapunov=lyapunov, outputs=outputs, keep_samples=None, x0=None,
                                classify=classify)
    cycle0 = check_int("cycle0", cycle0, 0, "base cycles")
    if x0 is not None:
        x0 = initial_state(system, pv, x0)
    return _compute_point(pm, system, pv, x0, cycle0, st)


def fault_period(m: Motion, period_cycles: int) -> tuple[int, str]:
    """The period in excitation (fault) periods, 0 if it is not a whole
    number of them or the system has no fault, and the label saying both."""
    pc = int(period_cycles)
    if m.kind != "periodic" or pc <= 1:
        return 0, m.label
    if m.section == "fault":
        return m.period, m.label
    if m.period % pc == 0:
        return m.period // pc, f"{m.label} = period-{m.period // pc} (fault)"
    return 0, m.label
