"""What a branch table records of an orbit, for any method: the extrema of the
dead-zone deflections (or of the states) and the outputs at the Poincaré points.
"""
from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np

from casgear.orbits.nodes import node_functions
from casgear.orbits.switching import DeadZones

__all__ = ["parabola_extremum", "deflection_extrema", "poincare_outputs", "output_functions"]


def parabola_extremum(t: np.ndarray, v: np.ndarray, i: int, sign: float) -> float:
    """Vertex value of the parabola through samples ``i-1, i, i+1`` (cyclic)
    of ``sign * v`` (a minimum of ``sign*v``), never beyond the sample."""
    n = v.size
    a, b, c = v[(i - 1) % n], v[i], v[(i + 1) % n]
    den = a - 2 * b + c
    if sign * den <= 0:
        return float(b)
    return float(b - 0.125 * (c - a) ** 2 / den)


def output_functions(system):
    """Compiled ``(tau, x, p, s) -> outputs`` (or the states), built once per system."""
    def make():
        tau, x = ca.SX.sym("tau"), ca.SX.sym("x", system.nx)
        p, s = ca.SX.sym("p", system.n_params), ca.SX.sym("s", system.n_exc)
        y = system.outputs(tau, x, p, s) if system.outputs is not None else x
        return {"out": ca.Function("prof_out", [tau, x, p, s], [ca.densify(y)])}

    return node_functions(system, "profile_outputs", make, label=f"{system.name} (orbit outputs)")


def phase_samples(system, phases: np.ndarray) -> np.ndarray:
    """Excitation at phases (cycles), cached: the RK4 grid's phases do not
    depend on the parameters (the excitation depends on the phase only)."""
    phases = np.asarray(phases, dtype=float)
    key = ("orbits_phase_samples", phases.size, float(phases[0]), float(phases[-1]), float(np.sum(phases)))
    return system.cached(key, lambda: system.excitation.sample(phases))


def deflection_extrema(system, p, tau: np.ndarray, X: np.ndarray, *, period: float | None = None) -> dict[str, Any]:
    """``{"extrema": {name: (min, max)}}`` of every dead-zone deflection (or
    state, without dead zones) over samples of a periodic orbit (``tau`` not
    repeating the start), parabola-refined.  ``period``: the base period the
    excitation's phase is counted in (default ``system.base_period(p)``)."""
    dz = DeadZones.of(system)
    if dz is None:
        names = list(system.states)
        D = np.asarray(X, dtype=float).T
    else:
        if system.excitation is None:
            S = np.zeros((0, tau.size))
        else:
            T = float(system.base_period(p)) if period is None else float(period)
            S = phase_samples(system, np.round(tau / T, 12))
        D = dz.deflections(tau, X, p, S)
        names = list(dz.names)
    out = {}
    for i, nm in enumerate(names):
        d = D[i]
        imin, imax = int(np.argmin(d)), int(np.argmax(d))
        out[nm] = (parabola_extremum(tau, d, imin, 1.0), parabola_extremum(tau, d, imax, -1.0))
    return {"extrema": out}


def poincare_outputs(system, p, points, cycle0: int, T: float) -> dict[str, np.ndarray]:
    """States and outputs at the orbit's Poincaré points (one per base period;
    the excitation there is cached: its phases are whole cycles)."""
    pts = np.asarray(points, dtype=float)
    cyc = cycle0 + np.arange(len(pts))
    vals: dict[str, np.ndarray] = {"cycle": cyc}
    for i, s in enumerate(system.states):
        vals[s] = pts[:, i]
    if system.outputs is not None and len(pts):
        tau = cyc * T
        n = len(pts)
        S = (np.zeros((0, n)) if system.excitation is None else
             phase_samples(system, np.asarray(cyc % system.period_cycles, dtype=float)))
        Y = output_functions(system).mapped("out", n)(tau[None, :], pts.T, p, S)[0].reshape(-1, n)
        for i, k in enumerate(system.output_names):
            vals[k] = Y[i].copy()
    return vals
