"""The orbit layer's one view of a system's switching surfaces (an adapter).

Every use of :attr:`casgear.model.system.System.switching` in the orbit layer
goes through :class:`DeadZones`: the dead zones ``d_i = +-b_i``, their names,
their smooth branches ``m_i in {+1, 0, -1}`` and the deflections along a
trajectory.  The model layer's object offers more (general switching
surfaces); the orbit layer reads only this dead-zone view, so moving the
collocation to general surfaces is a change in this module alone.

The contract read from the model (``System.switching``):

* ``names``, ``n``;
* ``deflection(tau, x, p, s) -> d[n]`` and ``half_width(p) -> b[n]`` (CasADi);
* ``rhs_mode(tau, x, p, s, m[n]) -> xdot``: the vector field with dead zone
  ``i`` on branch ``m_i`` (+1 drive flank ``d > b``, 0 separated, -1 back
  flank ``d < -b``);
* ``Switching.contact(d, b)``: the branch codes of deflections.
"""
from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np

__all__ = ["DeadZones", "MODE_NAMES"]

#: Branch codes and the names the results use.
MODE_NAMES = {1: "drive", 0: "separated", -1: "back"}


class DeadZones:
    """The dead zones of a system (build with :meth:`of`)."""

    def __init__(self, system):
        self.system = system
        self._sw = system.switching
        self.names: tuple[str, ...] = tuple(str(v) for v in self._sw.names)
        self.n = len(self.names)
        #: (p's bytes, index, b, db/dp[index]) of the last :meth:`half_widths` call
        self._hw_last: tuple | None = None

    @classmethod
    def of(cls, system) -> "DeadZones | None":
        """The adapter of ``system`` (cached on it), or None without switching surfaces."""
        if getattr(system, "switching", None) is None:
            return None
        return system.cached("orbits_dead_zones", lambda: cls(system))

    # --- numbers ---------------------------------------------------------------
    def _hw_fns(self):
        """``hw(p, e) -> (b, db/dp e)`` through buffers (a DM call costs ~50x more:
        collocation asks at every Newton iterate)."""
        from casgear.orbits.nodes import node_functions

        def make():
            P = ca.SX.sym("p", self.system.n_params)
            E = ca.SX.sym("e", self.system.n_params)
            b = self._sw.half_width(P)
            return {"hw": ca.Function("dz_hw", [P, E], [ca.densify(b), ca.densify(ca.jtimes(b, P, E))])}

        return node_functions(self.system, "dead_zone_half_widths", make, compiled=False)

    def half_width(self, p) -> np.ndarray:
        """``b[n]`` at the parameter vector ``p`` (numeric)."""
        p = np.asarray(p, dtype=float)
        last = self._hw_last                             # one tuple, read once
        if last is not None and last[0] == p.tobytes():
            return last[2].copy()
        return self._hw_fns().mapped("hw", 1)(p, np.zeros_like(p))[0].ravel()

    def half_widths(self, p, index: int) -> tuple[np.ndarray, np.ndarray]:
        """``(b, d b / d p[index])`` in one call, kept for the next
        :meth:`half_width` and :meth:`half_width_rate` at the same ``p``
        (collocation asks for both at every Newton iterate)."""
        p = np.asarray(p, dtype=float)
        key = p.tobytes()
        last = self._hw_last
        if last is None or last[0] != key or last[1] != index:
            e = np.zeros(self.system.n_params)
            e[index] = 1.0
            b, db = self._hw_fns().mapped("hw", 1)(p, e)
            last = self._hw_last = (key, int(index), b.ravel(), db.ravel())
        return last[2].copy(), last[3].copy()

    def contact(self, d: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Branch codes (+1, 0, -1) of deflections ``d`` (shape ``(n, ...)``)."""
        d = np.asarray(d, dtype=float)
        b = np.asarray(b, dtype=float).reshape((-1,) + (1,) * (d.ndim - 1))
        return np.where(d > b, 1, np.where(d < -b, -1, 0)).astype(int)

    def rhs_mode_at(self, tau: float, x: np.ndarray, p: np.ndarray, s: np.ndarray, m: np.ndarray) -> np.ndarray:
        """The vector field on branch ``m`` at one point (numeric)."""
        return np.asarray(self._sw.rhs_mode(tau, x, p, s, m), dtype=float).ravel()

    # --- symbols (building node functions) ------------------------------------
    def deflection_sym(self, tau, x, p, s):
        return self._sw.deflection(tau, x, p, s)

    def half_width_sym(self, p):
        return self._sw.half_width(p)

    def rhs_mode_sym(self, tau, x, p, s, m):
        return self._sw.rhs_mode(tau, x, p, s, m)

    def half_width_rate(self, p: np.ndarray, index: int) -> np.ndarray:
        """``d b / d p[index]`` (numeric)."""
        p = np.asarray(p, dtype=float)
        last = self._hw_last
        if last is not None and last[0] == p.tobytes() and last[1] == index:
            return last[3].copy()
        e = np.zeros(self.system.n_params)
        e[index] = 1.0
        return self._hw_fns().mapped("hw", 1)(p, e)[1].ravel()

    # --- along a trajectory ---------------------------------------------------
    def _defl_fns(self, compiled: bool):
        from casgear.orbits.nodes import node_functions

        sysm = self.system

        def make():
            tau, x = ca.SX.sym("tau"), ca.SX.sym("x", sysm.nx)
            p, s = ca.SX.sym("p", sysm.n_params), ca.SX.sym("s", sysm.n_exc)
            return {"defl": ca.Function("dz_defl", [tau, x, p, s], [ca.densify(self.deflection_sym(tau, x, p, s))])}

        return node_functions(sysm, "dead_zone_deflections", make, compiled=compiled,
                              label=f"{sysm.name} (dead-zone deflections)")

    def deflections(self, tau: np.ndarray, X: np.ndarray, p: np.ndarray, S: np.ndarray,
                    compiled: bool = True) -> np.ndarray:
        """``d`` of every dead zone at the rows of ``X``: ``(n, len(tau))``.

        ``S`` is the excitation at ``tau`` (``(n_exc, len(tau))``)."""
        tau = np.atleast_1d(np.asarray(tau, dtype=float))
        N = tau.size
        D = self._defl_fns(compiled).mapped("defl", N)(tau[None, :], np.asarray(X, dtype=float).T,
                                                      np.asarray(p, dtype=float), S)[0]
        return np.asarray(D).reshape(self.n, N)

    def describe(self) -> dict[str, Any]:
        return {"names": list(self.names), "n": self.n}
