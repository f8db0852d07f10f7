"""The orbit verb, :func:`find_orbit`, and its seeds.

::

    from casgear.orbits import find_orbit
    orbit = find_orbit(system, {"omega": 0.5, "backlash": 2.0})            # seeded by a transient
    orbit = find_orbit(system, p, periods=18, **seed_from_solution(sol))    # from a simulation
    orbit = find_orbit(system, **seed_from_sweep(res, row=12))              # from a sweep point
    orbit.x0, orbit.multipliers, orbit.stable, orbit.status
"""
from __future__ import annotations

import math
from typing import Any

import casadi as ca
import numpy as np

from casgear.errors import InputError, StaticStateError, Status
from casgear.model.system import System
from casgear.orbits.orbit import Collocation, PeriodicOrbit, as_method
from casgear.solve.poincare import hyperplane_section, initial_state, simulate, solver_for, static_state
from casgear.solve.settings import RK4, as_integrator, check_float, check_int

__all__ = ["find_orbit", "is_autonomous", "seed_from_solution", "seed_from_sweep", "seed_from_static"]


def is_autonomous(system: System) -> bool:
    """True when the right-hand side depends neither on ``tau`` nor on an
    excitation: no excitation signals (``n_exc == 0``) and ``rhs`` does not
    depend on its ``tau`` input (CasADi's structural ``depends_on``)."""
    if system.n_exc:
        return False

    def make():
        tau = ca.MX.sym("tau")
        x, p, s = ca.MX.sym("x", system.nx), ca.MX.sym("p", system.n_params), ca.MX.sym("s", 0)
        return not bool(ca.depends_on(system.rhs(tau, x, p, s), tau))

    return system.cached("orbits_is_autonomous", make)


def find_orbit(system: System, p: Any = None, *, periods: int = 1, x0=None, cycle0: int = 0, method="shooting",
               integrator=None, transient: int = 500, autonomous: bool | None = None,
               period_guess: float | None = None, show_progress: bool = False,
               estimate_accuracy: bool = True) -> PeriodicOrbit:
    """A periodic orbit of ``system`` at one parameter point, with its Floquet
    multipliers.

    Parameters
    ----------
    system : casgear.System
    p : None, mapping name -> value, or full vector
        Parameters (:meth:`System.p_vector`), as for :func:`casgear.solve.simulate`.
    periods : int
        ``k >= 1``: the orbit repeats after ``k`` base periods (forced
        systems; a multiple of ``system.period_cycles``, since the
        excitation repeats only after that many).  Autonomous: must be 1.
    x0 : array (nx,), optional
        Guess of the state at ``tau = cycle0 T(p)`` (autonomous: a point
        near the orbit).  Default: simulate ``transient`` base periods from
        the static state (:func:`casgear.solve.static_state`) and take the
        end (a stable orbit's attractor is then an excellent guess; for an
        unstable one give a point of the chaotic set, e.g. a sweep sample).
        Autonomous systems start from the static state pushed off by
        ``1e-3 (1 + max|x_s|)`` in every state (an equilibrium is a fixed
        point of the flow too).
    cycle0 : int
        Base cycle of ``x0``, the excitation phase where the orbit starts.
    method : {"shooting", "multiple-shooting", "collocation"} or settings
        A name (default settings) or a :class:`Shooting`,
        :class:`MultipleShooting`, :class:`Collocation` object.
    integrator : RK4, str or a built PeriodMap, optional
        The RK4 map (default ``RK4()``: compiled, 256 steps per base
        period): the very map sweeps iterate, so shooting finds their fixed
        point.  Autonomous: ``steps_per_period`` counts steps per orbit
        period.  Collocation: the map of the seeding simulation.
    transient : int
        Base periods of the seeding simulation (``x0=None``), rounded up to
        a multiple of ``period_cycles``.
    autonomous : bool, optional
        ``None``: decided by :func:`is_autonomous` (no excitation and no
        explicit ``tau`` in the right-hand side).  Autonomous orbits have an
        unknown period and a phase condition (:mod:`casgear.orbits.shooting`).
    period_guess : float, optional
        Autonomous orbits: guess of the period (``tau``).  Default: the time
        between the last two upward crossings of the first state's mean in
        a simulation of ``200`` base periods after the transient.
    show_progress : bool
        A progress bar over the Newton iterations.
    estimate_accuracy : bool
        Shooting methods: solve again with twice the RK4 steps and report
        the difference as ``orbit.accuracy`` (costs about one more solve).

    Returns
    -------
    PeriodicOrbit
        ``status`` ``not-converged`` (Newton stopped), ``diverged`` or
        ``failed`` (no static state to seed from) instead of raising.

    Raises
    ------
    InputError
        Bad arguments (naming the key, value, unit and what is allowed).
    """
    if not isinstance(system, System):
        raise InputError(f"system: got {type(system).__name__}, must be a casgear System")
    pv = system.p_vector(p)
    k = check_int("periods", periods, 1, "base periods")
    cycle0 = check_int("cycle0", cycle0, 0, "base cycles")
    transient = check_int("transient", transient, 0, "base periods")
    st = as_method(method)
    if autonomous is None:
        aut = is_autonomous(system)
    elif isinstance(autonomous, (bool, np.bool_)):
        aut = bool(autonomous)
    else:
        raise InputError(f"autonomous = {autonomous!r}: must be None (decide from the system), True or False")
    if aut and not is_autonomous(system):
        raise InputError(f"autonomous = True: system {system.name!r} is forced (it has an excitation or an explicit "
                         f"tau in its right-hand side); use autonomous=None or False")
    pc = system.period_cycles
    if not aut and k % pc:
        raise InputError(f"periods = {k} (base periods): the excitation of {system.name!r} repeats after {pc} base "
                         f"periods, so an orbit's periods must be a multiple of {pc}")
    if aut and k != 1:
        raise InputError(f"periods = {k}: an autonomous orbit has one unknown period (give periods=1 and "
                         f"period_guess=)")
    if period_guess is not None:
        period_guess = check_float("period_guess", period_guess, "tau", lo=0, lo_open=True)
        if not aut:
            raise InputError("period_guess: only for autonomous orbits (a forced orbit's period is periods * T(p))")
    integ = as_integrator(integrator)
    if isinstance(st, Collocation):
        return _collocation(system, pv, k, x0, cycle0, st, integ, transient, aut, period_guess, show_progress)
    kind = getattr(integ, "kind", None) or getattr(getattr(integ, "settings", None), "kind", None)
    if kind != "rk4":
        raise InputError(f"integrator = {integ!r}: shooting iterates the RK4 period map; give RK4(...), "
                         f"'compiled', 'rk4' or a PeriodMap (CVODES is for accuracy checks with simulate)")
    if aut:
        return _autonomous(system, pv, x0, st, integ, transient, period_guess, show_progress, estimate_accuracy)
    from casgear.orbits.shooting import shoot

    pm = solver_for(system, integ)
    if x0 is None:
        x_seed, status = _seed_by_transient(system, pv, pm, cycle0, transient)
        if not status.ok:
            return _failed(system, pv, k, cycle0, st, pm.settings, status)
    else:
        x_seed = initial_state(system, pv, x0)
    return shoot(system, pv, pm, periods=k, x0=x_seed, cycle0=cycle0, settings=st,
                 estimate_accuracy=estimate_accuracy, show_progress=show_progress)


def _seed_by_transient(system, p, pm, cycle0: int, transient: int) -> tuple[np.ndarray, Status]:
    """The state after ``transient`` base periods (rounded up to whole
    excitation periods, so it sits at the phase of ``cycle0``) from the
    static state."""
    pc = system.period_cycles
    n = int(math.ceil(transient / pc)) * pc
    try:
        xs = static_state(system, p)
    except StaticStateError as exc:
        return np.full(system.nx, np.nan), Status("failed", f"no static state to seed from ({exc}); give x0")
    if n == 0:
        return xs, Status()
    sol = simulate(system, p, x0=xs, cycle0=cycle0, transient=n - 1, samples=1, integrator=pm)
    if not sol.ok:
        return sol.x_final, Status(sol.status.code, f"seeding transient: {sol.message}")
    return sol.x_final, Status()


def _failed(system, p, k, cycle0, st, integ, status) -> PeriodicOrbit:
    nx = system.nx
    return PeriodicOrbit(system=system, p=p, x0=np.full(nx, np.nan), periods=k, cycle0=cycle0,
                         period=k * system.base_period(p), autonomous=False, method=st.name, settings=st,
                         integrator=integ, status=status, residual=float("nan"), iterations=0,
                         monodromy=np.full((nx, nx), np.nan), multipliers=np.full(nx, np.nan, dtype=complex),
                         points=np.full((k, nx), np.nan))


def _autonomous(system, p, x0, st, integ, transient, period_guess, show_progress, estimate_accuracy):
    from casgear.orbits.shooting import shoot_autonomous

    if isinstance(integ, (RK4,)):
        rk = integ
    else:
        rk = integ.settings  # a built map of the original system: its settings
    if x0 is None or period_guess is None:
        try:
            xs = initial_state(system, p, x0) if x0 is not None else static_state(system, p)
        except StaticStateError:
            xs = np.zeros(system.nx)
        if x0 is None:
            xs = xs + 1e-3 * (1 + float(np.max(np.abs(xs))))
        sol = simulate(system, p, x0=xs, transient=transient, samples=200, integrator=rk, dense=True)
        if not sol.ok:
            raise InputError(f"x0/period_guess: the seeding simulation of {system.name!r} {sol.status.code} "
                             f"({sol.message}); give x0 and period_guess")
        xi = sol.X[:, 0]
        tc, Xc = hyperplane_section(sol.tau, sol.X, 0, float(np.mean(xi)), +1, system=system, p=p)
        if tc.size < 2:
            raise InputError(f"period_guess: no oscillation found in a simulation of {system.name!r} "
                             f"({tc.size} upward crossings of the first state's mean in 200 base periods); "
                             f"give x0 (a point of the orbit) and period_guess")
        if period_guess is None:
            period_guess = float(tc[-1] - tc[-2])
        if x0 is None:
            x0 = Xc[-1]
    x0 = initial_state(system, p, x0)
    return shoot_autonomous(system, p, rk, x0=x0, period_guess=period_guess, settings=st,
                            estimate_accuracy=estimate_accuracy, show_progress=show_progress)


def _collocation(system, p, k, x0, cycle0, st, integ, transient, aut, period_guess, show_progress):
    from casgear.orbits.collocation import solve_collocation

    if x0 is None and not aut:  # the same seed as shooting: a transient from the static state
        kind = getattr(integ, "kind", None) or getattr(getattr(integ, "settings", None), "kind", None)
        pm = solver_for(system, integ if kind == "rk4" else None)
        x0, status = _seed_by_transient(system, p, pm, cycle0, transient)
        if not status.ok:
            return _failed(system, p, k, cycle0, st, pm.settings, status)
    return solve_collocation(system, p, periods=k, x0=x0, cycle0=cycle0, settings=st, integrator=integ,
                             autonomous=aut, period_guess=period_guess)


# --------------------------------------------------------------------------
# seeds
# --------------------------------------------------------------------------
def seed_from_solution(sol) -> dict[str, Any]:
    """Keywords of :func:`find_orbit` from a :class:`casgear.solve.Solution`:
    ``p``, ``x0 = sol.x_final``, ``cycle0 = sol.cycle_final`` and the
    ``integrator`` that ran (so shooting iterates the same map).

    Raises
    ------
    InputError
        The solution did not finish (``status`` not ok).
    """
    if not getattr(sol, "ok", False):
        raise InputError(f"sol: status {getattr(sol, 'status', None)!s} ({getattr(sol, 'message', '')}); "
                         f"a failed run cannot seed an orbit")
    out = {"p": np.asarray(sol.p, float).copy(), "x0": np.asarray(sol.x_final, float).copy(),
           "cycle0": int(sol.cycle_final)}
    if getattr(sol.integrator, "kind", None) == "rk4":
        out["integrator"] = sol.integrator
    return out


def seed_from_sweep(result, row: int, *, model: str | None = None) -> dict[str, Any]:
    """Keywords of :func:`find_orbit` from a stored sweep point.

    Parameters
    ----------
    result : casgear.dynamics.SweepResult
        E.g. ``load_sweep(DIR)``.
    row : int
        Row of ``result.points`` (after ``select`` if several models).
    model : str, optional
        Keep only this model's rows first.

    Returns
    -------
    dict
        ``p`` (the sweep's base vector with this point's swept values),
        ``x0`` (its ``xf_<state>`` columns), ``cycle0`` (``cycle_final``),
        ``periods`` (the detected period in base periods: ``period`` times
        ``period_cycles`` for the fault section; 1 when no period was
        detected, rounded up to the excitation period) and ``integrator``
        (the sweep's RK4 settings).

    Raises
    ------
    InputError
        A row out of range, a point that did not finish, missing columns.
    """
    P = result.points if model is None else result.points[result.points["model"] == model]
    n = len(P)
    row = check_int("row", row, 0, "row of points", hi=max(n - 1, 0))
    if n == 0:
        raise InputError("row: the sweep has no points" + (f" of model {model!r}" if model else ""))
    r = P.iloc[row]
    meta = result.meta if "sweep" in result.meta else result.meta.get("runs", {}).get(str(r["model"]), {})
    sw = meta.get("sweep", {})
    if "base_p" not in sw:
        raise InputError("result: its metadata has no sweep.base_p (not a casgear sweep?)")
    p = np.asarray(sw["base_p"], dtype=float).copy()
    params = list(meta.get("params", []))
    for name in sw.get("params", []):
        p[params.index(name)] = float(r[name])
    states = list(meta.get("states", []))
    cols = [f"xf_{s}" for s in states]
    missing = [c for c in cols if c not in P.columns]
    if missing or not states:
        raise InputError(f"result: points table lacks the final-state columns {missing or 'xf_<state>'}")
    if str(r.get("status", "ok")) != "ok":
        raise InputError(f"row = {row}: that point's status is {r['status']!r} ({r.get('message', '')}); "
                         f"it cannot seed an orbit")
    x0 = r[cols].to_numpy(dtype=float)
    pc = int(meta.get("period_cycles", 1))
    per = int(r.get("period", 0) or 0)
    section = str(r.get("section", sw.get("section", "mesh")))
    k = per * (pc if section == "fault" else 1) if per > 0 else 1
    k = int(math.ceil(k / pc)) * pc
    out = {"p": p, "x0": x0, "cycle0": int(r["cycle_final"]), "periods": k}
    solver = meta.get("solver", {})
    if solver.get("integrator") == "RK4":
        fields = {f: solver[f] for f in ("steps_per_period", "grid", "compiled", "block_periods") if f in solver}
        out["integrator"] = RK4(**fields)
    return out


def seed_from_static(system: System, p: Any = None, *, cycle0: int = 0) -> dict[str, Any]:
    """Keywords of :func:`find_orbit` from the static state (a good guess at
    low speed, where the response is quasi-static): ``p``, ``x0``, ``cycle0``."""
    pv = system.p_vector(p)
    return {"p": pv, "x0": static_state(system, pv), "cycle0": check_int("cycle0", cycle0, 0, "base cycles")}
