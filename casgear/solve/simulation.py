"""One integration verb (:func:`simulate`), its :class:`Solution`, the static
state at rest and Poincaré sections.

Sections
--------
* stroboscopic at the base (mesh) period: ``section="mesh"``, one sample at
  every ``tau = c T(p)``;
* stroboscopic at the excitation (fault) period: ``section="fault"``, one
  sample at every ``tau = c T(p)`` with ``c`` a multiple of
  ``period_cycles`` -- a fixed phase of the fault excitation, whatever
  ``cycle0`` the run started at;
* a hyperplane ``x[index] = value`` crossed in a direction,
  :func:`hyperplane_section`, with crossing times refined by cubic Hermite
  interpolation of the dense output (values and the right-hand side ``f``).
"""
from __future__ import annotations

import time
import warnings
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from casgear.errors import HasStatus, InputError, StaticStateError, Status
from casgear.model.system import System
from casgear.solve.settings import CVODES, RK4, Section, check_int

__all__ = ["Solution", "simulate", "static_state", "solver_for", "initial_state", "hyperplane_section",
           "uniform_dense"]


@dataclass(frozen=True)
class Solution(HasStatus):
    """Result of :func:`simulate`.

    Attributes
    ----------
    tau_samples : ndarray (n,)
        Times of the Poincaré samples.
    samples : ndarray (n, nx)
    cycles : ndarray (n,) of int
        Base cycle of each stroboscopic sample (``tau = cycle * T``, counted
        from ``tau = 0``, absolute whatever ``cycle0`` was); for a hyperplane
        section the base cycle the crossing falls in.
    tau, X : ndarray (m,), (m, nx) or None
        Dense output of the kept part (its start included) if requested:
        every RK4 step, or the same grid for CVODES.
    x_final : ndarray (nx,)
        State at the end (NaN after a divergence).
    cycle_final : int
        Base cycle at the end: ``simulate(..., x0=sol.x_final,
        cycle0=sol.cycle_final, transient=0)`` continues seamlessly.
    status : casgear.errors.Status
        ``ok``, ``diverged`` (non-finite state) or ``failed`` (solver
        error, no static state), with its message.
    integrator : RK4 or CVODES
        The settings of what ran (``compiled=False`` after a fallback).
    section : Section
    p : ndarray
        Parameter vector used.
    params, states : tuple of str
    system : str
        The system's name.
    period : float
        Base period ``T(p)``.
    period_cycles : int
        Base periods per excitation period.
    x0 : ndarray
        Initial state at ``tau = cycle0 * T``.
    cycle0, transient : int
        Start cycle; base periods discarded (already rounded up to the
        section's phase).
    seconds : float
        Wall time of the integration.
    extra : dict
        ``library`` (compiled RK4: the shared library), ``excitation``
        (CVODES: its excitation mode).
    """

    tau_samples: np.ndarray
    samples: np.ndarray
    cycles: np.ndarray
    tau: np.ndarray | None
    X: np.ndarray | None
    x_final: np.ndarray
    cycle_final: int
    status: Status
    integrator: Any
    section: Section
    p: np.ndarray
    params: tuple[str, ...]
    states: tuple[str, ...]
    system: str
    period: float
    period_cycles: int
    x0: np.ndarray
    cycle0: int
    transient: int
    seconds: float = 0.0
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def method(self) -> str:
        """``"compiled"``, ``"rk4"`` or ``"cvodes"``: what ran."""
        return self.integrator.method

    @property
    def steps_per_period(self) -> int:
        """RK4 steps per base period (CVODES: points of dense output)."""
        return int(self.integrator.steps_per_period)

    def frame(self, system: System | None = None):
        """The Poincaré samples as a pandas DataFrame: columns ``tau``,
        ``cycle``, one per state and, given the ``system`` that ran, one per
        output (the schema of every result's ``frame()``)."""
        import pandas as pd

        df = pd.DataFrame(self.samples, columns=list(self.states))
        df.insert(0, "cycle", self.cycles.astype(np.int64))
        df.insert(0, "tau", self.tau_samples)
        if system is not None and len(df):
            for k, v in system.output(self.tau_samples, self.samples, self.p).items():
                df[k] = v
        return df

    def dense_frame(self):
        """The dense output as a DataFrame (``tau`` and one column per state), or None."""
        if self.X is None:
            return None
        import pandas as pd

        df = pd.DataFrame(self.X, columns=list(self.states))
        df.insert(0, "tau", self.tau)
        return df


# --- static state -----------------------------------------------------------

def mean_excitation(system: System) -> np.ndarray:
    """Mean of every excitation signal over one excitation period (``(ns,)``)."""
    if system.excitation is None:
        return np.zeros(0)

    def make():
        _, vals = system.excitation.table()
        return vals[:, :-1].mean(axis=1)  # the endpoint repeats phase 0

    return system.cached("mean_excitation", make).copy()


_N_TAU = 64  # times of one base period the static residual is averaged over


def _mean_rhs(system: System, p: np.ndarray) -> ca.Function:
    """``(x, taus) -> (r, J)``: the rhs at the mean excitation, averaged over
    ``taus`` (one base period; removes explicit-time forcing such as
    ``cos(tau)``).  Built once per System (cached on it)."""

    def make():
        x = ca.MX.sym("x", system.nx)
        taus = ca.MX.sym("taus", 1, _N_TAU)
        pp = ca.MX.sym("p", system.n_params)
        sm = ca.DM(mean_excitation(system))
        F = system.rhs.map(_N_TAU)
        r = ca.sum2(F(taus, x, pp, sm)) / _N_TAU
        return ca.Function("mean_rhs", [x, taus, pp], [r, ca.jacobian(r, x)])

    return system.cached("mean_rhs", make)


def static_state(system: System, p=None, *, x_guess=None, tol: float = 1e-11, max_iter: int = 50) -> np.ndarray:
    """Static deflection at rest: ``rhs = 0`` at the mean excitation.

    Parameters
    ----------
    system : System
    p : None, mapping or vector
        Parameters (:meth:`System.p_vector`).
    x_guess : array, optional
        Newton's start.  Default: ``system.static_guess(p, s_mean)`` when
        the model provides that closed form (the planetary builder does:
        every mesh on its drive flank), else zeros.
    tol : float
        Convergence on ``max |r| <= tol * (1 + max |x|)``.
    max_iter : int

    Returns
    -------
    ndarray (nx,)

    Raises
    ------
    casgear.errors.StaticStateError
        No solution found (a :class:`~casgear.errors.ConvergenceError`).

    Notes
    -----
    The residual is ``r(x) = mean_j rhs(tau_j, x, p, s_mean)`` over 64 times
    ``tau_j`` of one base period, ``s_mean`` the mean of each excitation
    signal over the excitation period.  For a mechanical system ``x = (q, v)``
    the first block of ``r = 0`` forces ``v = 0`` (zero velocities) and the
    second is static equilibrium at the mean stiffness.  A start that
    already meets the test is returned unchanged (the model's closed form
    usually does: no Newton step, no Jacobian).  Otherwise Newton's method
    (with step halving) runs; when it stalls -- e.g. inside a backlash dead
    zone, where the stiffness, hence the Jacobian, vanishes -- the damped
    dynamics ``x' = r(x)`` are relaxed with CVODES and Newton polishes the
    result.
    """
    p = system.p_vector(p)
    fr = _mean_rhs(system, p)
    T = system.base_period(p)
    taus = T * np.arange(_N_TAU)[None, :] / _N_TAU
    x = None if x_guess is None else np.asarray(x_guess, dtype=float).ravel().copy()
    closed = system.static_guess
    if x is None and closed is not None:
        try:
            x = np.asarray(closed(p, mean_excitation(system)), dtype=float).ravel()
        except Exception:  # noqa: BLE001 - only a starting guess
            x = None
        if x is not None and (x.size != system.nx or not np.all(np.isfinite(x))):
            x = None
    if x is None:
        x = np.zeros(system.nx)
    elif x.size != system.nx:
        raise InputError(f"x_guess: {x.size} values given, system {system.name!r} has {system.nx} states")

    def resid(x):
        return np.asarray(fr(x, taus, p)[0]).ravel()

    def newton(x):
        for _ in range(max_iter):
            r, J = (np.asarray(v) for v in fr(x, taus, p))
            r = r.ravel()
            nr = np.max(np.abs(r))
            if not np.isfinite(nr):
                return x, False
            if nr <= tol * (1 + np.max(np.abs(x))):
                return x, True
            try:
                dx = np.linalg.solve(J, -r)
            except np.linalg.LinAlgError:
                return x, False
            if not np.all(np.isfinite(dx)) or np.linalg.cond(J) > 1e14:
                return x, False
            lam = 1.0
            while lam > 1e-6:  # step halving on max|r|
                xn = x + lam * dx
                rn = np.max(np.abs(resid(xn)))
                if np.isfinite(rn) and rn < nr:
                    break
                lam /= 2
            x = xn
        return x, bool(np.max(np.abs(resid(x))) <= tol * (1 + np.max(np.abs(x))) * 10)

    x1, ok = newton(x)
    if ok:
        return x1
    # relaxation: integrate the averaged (autonomous) dynamics towards rest
    xs = ca.MX.sym("x", system.nx)
    xr = fr(xs, taus, p)[0]
    try:
        I = ca.integrator("relax", "cvodes", {"x": xs, "ode": xr}, 0.0, 50 * T,
                          {"abstol": 1e-10, "reltol": 1e-8, "max_num_steps": 100000})
        xr_ = x.copy()
        for _ in range(40):
            xr_ = np.asarray(I(x0=xr_)["xf"]).ravel()
            x1, ok = newton(xr_)
            if ok:
                return x1
    except RuntimeError as exc:
        raise StaticStateError(f"system {system.name!r}: no static state (Newton stalled, relaxation failed: "
                               f"{str(exc).splitlines()[0][:120]})") from None
    raise StaticStateError(f"system {system.name!r}: no static state found (Newton from x_guess and from the "
                           f"relaxed state did not converge; give x0 explicitly)")


# --- simulate ---------------------------------------------------------------

def solver_for(system: System, integrator: Any = None):
    """The built map (:class:`PeriodMap` or :class:`CvodesMap`) for a verb's
    ``integrator`` keyword (:func:`casgear.solve.settings.as_integrator`).

    Settings are built into a map once per System and settings (cached on
    the System); a built map is checked to belong to ``system``.
    """
    from casgear.solve.settings import as_integrator

    integ = as_integrator(integrator)
    if not isinstance(integ, (RK4, CVODES)):  # a built map
        ms = integ.system
        if ms is not system and (ms.name != system.name or ms.nx != system.nx or ms.code_hash() != system.code_hash()):
            raise InputError(f"integrator: a map built for system {ms.name!r}, not for {system.name!r}")
        return integ
    return system.cached(("solver", integ), lambda: integ.build(system))


def initial_state(system: System, p: np.ndarray, x0=None) -> np.ndarray:
    """``x0`` checked (``nx`` finite values), or the static state."""
    if x0 is None:
        return static_state(system, p)
    x = np.asarray(x0, dtype=float).ravel()
    if x.size != system.nx:
        raise InputError(f"x0: {x.size} values given, system {system.name!r} has {system.nx} states "
                         f"({', '.join(system.states)})")
    if not np.all(np.isfinite(x)):
        raise InputError(f"x0 = {x.tolist()}: must be finite")
    return x


def section_transient(transient: int, cycle0: int, every: int) -> int:
    """``transient`` rounded up so that the first sample after it falls on
    the section's phase (``cycle0 + transient + every`` a multiple of ``every``)."""
    return int(transient) + (-(int(cycle0) + int(transient))) % int(every)


def simulate(system: System, p=None, *, x0=None, cycle0: int = 0, transient: int = 500, samples: int = 200,
             integrator=None, section="mesh", dense: bool = False, show_progress: bool = False) -> Solution:
    """Integrate a system and sample it on a Poincaré section.

    Parameters
    ----------
    system : System
    p : None, mapping or vector
        Parameters (:meth:`System.p_vector`).
    x0 : array (nx,), optional
        State at ``tau = cycle0 * T(p)``; default the static deflection at
        rest (:func:`static_state`).
    cycle0 : int
        Base cycle of ``x0`` (continue a run with ``x0=sol.x_final,
        cycle0=sol.cycle_final, transient=0``).
    transient : int
        Base periods discarded first (rounded up so that the samples fall on
        the section's phase).
    samples : int
        Poincaré samples kept: ``samples`` section periods are integrated
        after the transient (for a hyperplane section: ``samples`` base
        periods, and the crossings found in them).
    integrator : RK4, CVODES, str or a built map, optional
        Default ``RK4()`` (compiled, 256 steps per base period).
    section : Section or {"mesh", "fault"}
        ``"mesh"`` a sample every base period, ``"fault"`` every
        ``period_cycles`` base periods (at ``tau`` a multiple of the
        excitation period); a hyperplane ``Section("hyperplane", state=...,
        value=..., direction=...)`` uses the dense output.
    dense : bool
        Keep every step of the kept part (``Solution.tau``, ``Solution.X``).
    show_progress : bool
        A progress bar over the integrated periods.

    Returns
    -------
    Solution
        ``status`` ``diverged`` (non-finite state) or ``failed`` (solver
        error, no static state) with a message; never raises for those.

    Raises
    ------
    casgear.errors.InputError
        Bad arguments.
    """
    from casgear.solve.settings import as_section, check_int

    if not isinstance(system, System):
        raise InputError(f"system: got {type(system).__name__}, must be a casgear System")
    p = system.p_vector(p)
    cycle0 = check_int("cycle0", cycle0, 0, "base cycles")
    transient = check_int("transient", transient, 0, "base periods")
    samples = check_int("samples", samples, 1, "section periods")
    sec = as_section(section)
    solver = solver_for(system, integrator)
    T = system.base_period(p)
    pc = system.period_cycles
    nx = system.nx
    t_start = time.perf_counter()

    status = Status()
    try:
        x0v = initial_state(system, p, x0)
    except StaticStateError as exc:
        x0v = np.full(nx, np.nan)
        status = Status("failed", str(exc))
    every = sec.every(system) if sec.stroboscopic else 1
    ntr = section_transient(transient, cycle0, every)
    nkeep = samples * every
    total = ntr + nkeep
    want_dense = dense or not sec.stroboscopic
    used = solver.settings
    S = used.steps_per_period

    rows = np.full((total, nx), np.nan)
    tau_d = X_d = None
    if status.ok:
        # the RK4 map's dense record gives the kept periods' end states itself (below): without a progress
        # bar, only the transient is advanced first (the kept periods were integrated twice)
        once = want_dense and used.kind == "rk4" and not show_progress
        rows, status = _advance(solver, x0v, p, ntr if once else total, cycle0, show_progress, system.label)
        if once:
            rows = np.vstack([rows, np.full((nkeep, nx), np.nan)])
        if want_dense and status.ok:
            xs = x0v if ntr == 0 else rows[ntr - 1]
            if used.kind == "cvodes":
                tau_d, X_d = solver.dense(xs, p, nkeep, cycle0=cycle0 + ntr, points_per_period=used.dense_points)
            else:
                tau_d, X_d = solver.dense(xs, p, nkeep, cycle0=cycle0 + ntr)
            if used.kind == "rk4":
                rows[ntr:] = X_d[S::S]  # the samples are the dense grid's period ends
        bad = ~np.all(np.isfinite(rows), axis=1)
        if status.ok and bad.any():
            j = int(np.argmax(bad))
            c = cycle0 + j + 1
            status = Status("diverged", f"state non-finite (NaN or overflow) in base period {j + 1} of {total} "
                                        f"(by tau = {c * T:.6g}, cycle {c}); try more steps_per_period or check "
                                        f"the parameters")

    cyc = cycle0 + ntr + 1 + np.arange(nkeep)
    kept = rows[ntr:]
    if sec.stroboscopic:
        if every > 1:
            sel = cyc % every == 0
            cyc, kept = cyc[sel], kept[sel]
        tau_s = cyc * T
    else:
        ok_rows = np.all(np.isfinite(X_d), axis=1) if X_d is not None else np.zeros(0, bool)
        if X_d is not None and ok_rows.any():
            n_ok = int(np.argmin(ok_rows)) if not ok_rows.all() else len(ok_rows)
            tau_s, kept = hyperplane_section(tau_d[:n_ok], X_d[:n_ok], sec.state, sec.value, sec.direction, system=system, p=p)
        else:
            tau_s, kept = np.zeros(0), np.zeros((0, nx))
        cyc = np.floor(tau_s / T + 1e-12).astype(int)
    extra = {}
    if getattr(solver, "library_path", None) is not None:
        extra["library"] = str(solver.library_path)
    if used.kind == "cvodes":
        extra["excitation"] = solver.excitation_mode
    return Solution(
        tau_samples=np.asarray(tau_s, dtype=float), samples=kept, cycles=np.asarray(cyc, dtype=np.int64),
        tau=tau_d if dense else None, X=X_d if dense else None,
        x_final=rows[-1].copy(), cycle_final=cycle0 + total, status=status, integrator=used, section=sec, p=p,
        params=system.params, states=system.states, system=system.name, period=T, period_cycles=pc, x0=x0v,
        cycle0=cycle0, transient=ntr, seconds=time.perf_counter() - t_start, extra=extra)


def _advance(solver, x0, p, total: int, cycle0: int, show_progress: bool, name: str):
    """Period-end states of ``total`` base periods, in chunks with a progress
    bar when asked; ``(rows, Status)`` (CVODES failures become a status)."""
    nx = x0.size
    rows = np.full((total, nx), np.nan)
    chunk = total if not show_progress else max(1, min(total, max(64, total // 100)))
    from contextlib import nullcontext

    bar = nullcontext()
    if show_progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=total, unit="period", desc=f"simulate {name}", leave=False)
    with bar as b:
        x, j = x0, 0
        while j < total:
            k = min(chunk, total - j)
            if hasattr(solver, "run"):  # CVODES reports failures
                X, code, msg = solver.run(x, p, k, cycle0=cycle0 + j)
                if code != "ok":
                    rows[j:j + k] = X
                    return rows, Status(code, msg)
            else:
                X = solver.advance(x, p, k, cycle0=cycle0 + j)
            rows[j:j + k] = X
            j += k
            if b is not None and show_progress:
                b.update(k)
            x = X[-1]
            if not np.all(np.isfinite(x)):
                break
    return rows, Status()


# --- hyperplane section -----------------------------------------------------

def _hermite(s, y0, y1, m0, m1):
    s2, s3 = s * s, s * s * s
    return ((2 * s3 - 3 * s2 + 1) * y0 + (s3 - 2 * s2 + s) * m0 + (-2 * s3 + 3 * s2) * y1 + (s3 - s2) * m1)


def one_sided_slopes(system: System, p: np.ndarray, tau: np.ndarray, X: np.ndarray):
    """``f`` at every row of a dense output with the excitation's right limit
    (``F_right``, the slope at the start of the interval after the node) and
    its left limit (``F_left``, at the end of the interval before), each
    ``ONE_SIDED_EPS`` cycles off the node.  They differ only at an
    excitation jump (an aligned-grid node); elsewhere by ~1e-12 relative.

    The offset grows with the phase where ``tau / T`` itself rounds by more:
    ``max(ONE_SIDED_EPS, 8 eps |phi|)`` (from ~560 cycles on; at 16384 cycles
    and beyond a fixed 1e-12 rounded back onto the node, and both slopes of a
    jump came from one side: an O(h) error at every jump, 4.6e-5 relative in
    ``uniform_dense``, review of 2026-12-24)."""
    from casgear.solve.rk4 import ONE_SIDED_EPS

    T = float(system.period(p))
    phi = tau / T
    n = tau.size
    Fm = system.cached(("one_sided_rhs", n), lambda: system.rhs.map(n))
    P = np.repeat(np.asarray(p, dtype=float)[:, None], n, 1)
    Xt = np.asarray(X, dtype=float).T
    off = np.maximum(ONE_SIDED_EPS, 8 * np.finfo(float).eps * np.abs(phi))

    def slopes(shift):
        s = system.excitation.sample(phi + shift) if system.excitation is not None else np.zeros((0, n))
        with np.errstate(all="ignore"):
            return np.asarray(Fm(tau[None, :], Xt, P, s)).T

    return slopes(off), slopes(-off)


def uniform_dense(system: System, p, tau, X, steps_per_period: int) -> tuple[np.ndarray, np.ndarray]:
    """A dense output resampled on the uniform grid ``tau_j = (c0 + j / S) T(p)``.

    For a dense output whose points are not equally spaced (the jump-aligned
    RK4 grid, the default; CVODES' output): ``c0 = tau[0] / T`` must be a
    whole base cycle, the record is cut to whole ``1 / S`` steps of phase.

    Parameters
    ----------
    system : System
    p : array
        Parameter vector of the run.
    tau, X : array (m,), (m, nx)
        Increasing times and states (NaN rows: the result is NaN from the
        first interval that touches one).
    steps_per_period : int
        ``S``, points per base period of the result (``>= 4``).

    Returns
    -------
    tau_u, X_u : ndarray (n,), (n, nx)
        ``n = floor((tau[-1] - tau[0]) S / T + 1e-9) + 1`` points, start included.

    Notes
    -----
    On each interval ``[tau_i, tau_i+1]`` every state is the cubic Hermite
    interpolant of the values and of ``f`` at both ends, error ``O(h^4)``:
    the order of RK4 itself.  The excitation in ``f`` is the one-sided limit
    from inside the interval (``ONE_SIDED_EPS`` cycles in, more where the phase itself
    rounds by more: :func:`one_sided_slopes`): a TVMS jump on
    an aligned-grid node changes ``f``, and the value from the wrong side
    would cost an ``O(h)`` error in that interval.  An interval containing a
    contact change (a kink of ``f`` inside a step) is interpolated to
    ``O(h^3)`` only.
    """
    pv = system.p_vector(p)
    tau = np.asarray(tau, dtype=float).ravel()
    X = np.atleast_2d(np.asarray(X, dtype=float))
    if X.shape[0] != tau.size or tau.size < 2:
        raise InputError(f"X: {X.shape[0]} rows for {tau.size} times; a dense output needs >= 2 matching rows")
    S = check_int("steps_per_period", steps_per_period, 4, "points per base period")
    T = float(system.period(pv))
    c0 = tau[0] / T
    if abs(c0 - round(c0)) > 1e-9:
        raise InputError(f"tau[0] = {tau[0]!r}: the record must start on a whole base cycle (tau / T = {c0!r})")
    c0 = round(c0)
    n = int(np.floor((tau[-1] / T - c0) * S + 1e-9)) + 1
    t = (c0 + np.arange(n) / S) * T
    n_nodes = tau.size
    F_right, F_left = one_sided_slopes(system, pv, tau, X)
    i = np.clip(np.searchsorted(tau, t, side="right") - 1, 0, n_nodes - 2)
    h = (tau[i + 1] - tau[i])[:, None]
    s = ((t - tau[i]) / (tau[i + 1] - tau[i]))[:, None]
    with np.errstate(all="ignore"):  # a diverged record: huge or non-finite rows stay so
        Xu = _hermite(s, X[i], X[i + 1], h * F_right[i], h * F_left[i + 1])
    return t, Xu


def hyperplane_section(tau, X, index, value: float = 0.0, direction: int = +1, *, dX=None,
                       system: System | None = None, p=None) -> tuple[np.ndarray, np.ndarray]:
    """Crossings of the hyperplane ``X[:, index] = value`` with refined times.

    Parameters
    ----------
    tau : array (m,)
        Increasing times of a dense output.
    X : array (m, nx)
    index : int or str
        State index (or name, with ``system``).
    value : float
    direction : {+1, -1, 0}
        Crossings with ``X[:, index]`` increasing, decreasing, or both.
    dX : array (m, nx), optional
        ``dX/dtau`` at the samples.  Default: ``system``'s right-hand side
        (give ``system`` and ``p``), else ``numpy.gradient`` (second order
        only; a warning says so).
    system : System, optional
    p : array, optional

    Returns
    -------
    tau_c : ndarray (k,)
    X_c : ndarray (k, nx)
        Crossing times and states; ``X_c[:, index] == value`` to rounding.

    Notes
    -----
    On each bracketing interval ``[tau_i, tau_i+1]`` every component is the
    cubic Hermite interpolant of the values and derivatives at both ends
    (error O(h^4), the order of RK4 itself); the crossing time is the root of
    the ``index`` component's cubic in the interval.
    """
    tau = np.asarray(tau, dtype=float).ravel()
    X = np.atleast_2d(np.asarray(X, dtype=float))
    if X.shape[0] != tau.size:
        raise InputError(f"X: {X.shape[0]} rows, tau has {tau.size} points; they must match")
    if isinstance(index, str):
        if system is None:
            raise InputError(f"index = {index!r}: a state name needs system=")
        try:
            index = system.state_index(index)
        except KeyError as exc:
            raise InputError(str(exc).strip('"')) from None
    if not (0 <= int(index) < X.shape[1]):
        raise InputError(f"index = {index!r}: must be a state index 0..{X.shape[1] - 1}")
    index = int(index)
    if direction not in (-1, 0, 1):
        raise InputError(f"direction = {direction!r}: must be +1, -1 or 0")
    g = X[:, index] - value
    a, b = g[:-1], g[1:]
    up = (a < 0) & (b >= 0)
    down = (a > 0) & (b <= 0)
    hit = up if direction == 1 else down if direction == -1 else (up | down)
    idx = np.flatnonzero(hit & np.isfinite(a) & np.isfinite(b))
    if idx.size == 0:
        return np.zeros(0), np.zeros((0, X.shape[1]))
    if dX is None:
        if system is not None:
            # one-sided slopes: on the jump-aligned grid a TVMS jump is a node, and the slope from the
            # wrong side of it would cost the crossing time O(h) in the interval beside it
            dX, dX_left = one_sided_slopes(system, system.p_vector(p), tau, X)
        else:
            warnings.warn("hyperplane_section: no dX or system given; derivatives from numpy.gradient "
                          "(second-order accurate crossings)", RuntimeWarning, stacklevel=2)
            dX = dX_left = np.gradient(X, tau, axis=0)
    else:
        dX_left = dX
    dX, dX_left = np.asarray(dX, dtype=float), np.asarray(dX_left, dtype=float)
    tc = np.empty(idx.size)
    Xc = np.empty((idx.size, X.shape[1]))
    for n, i in enumerate(idx):
        h = tau[i + 1] - tau[i]
        y0, y1 = X[i], X[i + 1]
        m0, m1 = h * dX[i], h * dX_left[i + 1]
        # cubic in s for the index component: c3 s^3 + c2 s^2 + c1 s + c0
        Y0, Y1, M0, M1 = y0[index] - value, y1[index] - value, m0[index], m1[index]
        c3 = 2 * Y0 + M0 - 2 * Y1 + M1
        c2 = -3 * Y0 - 2 * M0 + 3 * Y1 - M1
        c1, c0 = M0, Y0
        s_lin = Y0 / (Y0 - Y1) if Y0 != Y1 else 0.5
        roots = np.roots([c3, c2, c1, c0]) if abs(c3) + abs(c2) > 0 else np.array([s_lin])
        real = roots[np.abs(roots.imag) < 1e-9].real
        real = real[(real >= -1e-12) & (real <= 1 + 1e-12)]
        s = real[np.argmin(np.abs(real - s_lin))] if real.size else s_lin
        s = float(np.clip(s, 0.0, 1.0))
        tc[n] = tau[i] + s * h
        Xc[n] = _hermite(s, y0, y1, m0, m1)
    return tc, Xc
