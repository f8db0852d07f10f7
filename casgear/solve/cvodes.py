"""Adaptive integration with SUNDIALS CVODES (``casadi.integrator``), for
accuracy checks of the fixed-step RK4.

Formulation
-----------
CVODES integrates in the forcing phase ``t`` (cycles) rather than in
``tau``::

    dx/dt = T(p) * rhs(tau = (phi0 + t) T(p), x, p, s(phi0 + t))

so the output grid (the period ends ``t = 1, 2, ...``) does not depend on
``p`` and one integrator serves every parameter vector; ``phi0`` (the
start cycle) is an extra parameter.  ``rtol``/``atol`` apply to the states
as usual.

Excitation in continuous time
-----------------------------
``s(phi)`` enters the ODE in one of two ways (``excitation=``):

* ``"auto"`` (default): if ``system.excitation.evaluate`` is a
  :class:`~casgear.model.system.TableExcitation`, a CasADi
  ``interpolant('linear')`` over the table's own samples, built once per
  system with the values baked in (tables are data of the system; a new
  table means a new ``System`` and a new, cheap interpolant -- nothing is
  compiled here).  This reproduces the excitation exactly and fast.  Any
  other excitation is evaluated exactly through a CasADi ``Callback`` that
  calls ``excitation.sample`` (exact, ~50 us per evaluation).
* ``"table"``: the interpolant over ``excitation.table(points_per_cycle)``;
  linear interpolation adds an error ~ ``(1 / points_per_cycle)^2`` on
  smooth signals.

Jumps of a tabulated TVMS are ramps one table interval wide; CVODES
resolves them by shrinking its step (slow near jumps, but adaptive and
error-controlled, which is the point of an accuracy check).
"""
from __future__ import annotations

import numpy as np
import casadi as ca

from casgear.model.system import System, TableExcitation
from casgear.errors import InputError

__all__ = ["CvodesMap", "excitation_interpolant", "ExactExcitation"]


class ExactExcitation(ca.Callback):
    """``s(phi)`` evaluated exactly by ``excitation.sample`` (a CasADi
    Callback: one Python call per evaluation).  ``s`` depends on the phase
    only, so CVODES never needs its derivative with respect to the state."""

    def __init__(self, system: System):
        ca.Callback.__init__(self)
        self._exc = system.excitation
        self._n = system.n_exc
        self.construct(f"{system.name}_exact_exc", {})

    def get_n_in(self):
        return 1

    def get_n_out(self):
        return 1

    def get_sparsity_in(self, i):
        return ca.Sparsity.dense(1, 1)

    def get_sparsity_out(self, i):
        return ca.Sparsity.dense(self._n, 1)

    def eval(self, arg):
        return [ca.DM(self._exc.sample(np.array([float(arg[0])])))]


def excitation_interpolant(system: System, points_per_cycle: int | None = None) -> ca.Function | None:
    """``s(phi)`` over one excitation period as a linear CasADi interpolant
    (``phi`` in ``[0, period_cycles]``), or ``None`` without excitation."""
    exc = system.excitation
    if exc is None:
        return None
    pc = exc.period_cycles
    ev = exc.evaluate
    if isinstance(ev, TableExcitation) and points_per_cycle is None and ev.period_cycles == pc:
        # the table's own samples: the interpolant IS the excitation
        vals = np.hstack([ev.values, ev.values[:, :1]])  # periodic closure
        m = ev.values.shape[1]
        grid = np.arange(m + 1) * (pc / m)
    else:
        grid, vals = exc.table(points_per_cycle)
    return ca.interpolant(f"{system.name}_exc", "linear", [grid], np.asarray(vals, dtype=float).ravel(order="F"))


class CvodesMap:
    """CVODES stroboscopic map with the interface of :class:`~casgear.solve.rk4.PeriodMap`
    (``advance``, ``dense``), plus :meth:`run` that reports failures.

    Parameters
    ----------
    system : System
    rtol, atol : float
        CVODES relative and absolute tolerances (defaults 1e-10, 1e-12).
    excitation : {"auto", "table"}
        How ``s(phi)`` is evaluated (module docstring).
    table_points_per_cycle : int, optional
        Resolution of the ``"table"`` interpolant (default: the excitation's own).
    max_num_steps : int
        CVODES steps allowed per output interval.
    chunk : int
        Output points per integrator call (integrators are cached by length).
    """

    method = "cvodes"

    def __init__(self, system: System, *, rtol: float = 1e-10, atol: float = 1e-12,
                 excitation: str = "auto", table_points_per_cycle: int | None = None,
                 max_num_steps: int = 200000, chunk: int = 200):
        if excitation not in ("auto", "table"):
            raise InputError(f"excitation = {excitation!r}: must be 'auto' or 'table'")
        for name, v in (("rtol", rtol), ("atol", atol)):
            if not (np.isfinite(v) and v > 0):
                raise InputError(f"{name} = {v!r}: must be a positive number")
        self.system = system
        self._excitation_asked = excitation
        self.rtol, self.atol = float(rtol), float(atol)
        self.period_cycles = system.period_cycles
        self.max_num_steps = int(max_num_steps)
        self.chunk = int(chunk)
        self.steps_per_period = None
        nx, npar = system.nx, system.n_params
        x = ca.MX.sym("x", nx)
        pp = ca.MX.sym("p", npar)
        phi0 = ca.MX.sym("phi0")
        t = ca.MX.sym("t")
        T = system.period(pp)
        phi = phi0 + t
        self._callback = None
        exc = system.excitation
        pc = float(self.period_cycles)
        if exc is None:
            s = ca.MX(0, 1)
            self.excitation_mode = "none"
        elif excitation == "auto" and not isinstance(exc.evaluate, TableExcitation):
            self._callback = ExactExcitation(system)
            s = self._callback(phi)
            self.excitation_mode = "exact"
        else:
            interp = excitation_interpolant(system, table_points_per_cycle if excitation == "table" else None)
            s = interp(phi - pc * ca.floor(phi / pc))
            self.excitation_mode = "table"
        ode = T * system.rhs(phi * T, x, pp, s)
        self._dae = {"x": x, "p": ca.vertcat(pp, phi0), "t": t, "ode": ode}
        self._integrators: dict[tuple, ca.Function] = {}

    @property
    def settings(self):
        """The :class:`~casgear.solve.CVODES` settings of this map."""
        from casgear.solve.settings import CVODES

        if getattr(self, "_settings", None) is not None:
            return self._settings
        return CVODES(rtol=self.rtol, atol=self.atol, max_num_steps=self.max_num_steps,
                      excitation=self._excitation_asked)

    def _integrator(self, grid: tuple) -> ca.Function:
        key = grid
        if key not in self._integrators:
            opts = {"abstol": self.atol, "reltol": self.rtol, "max_num_steps": self.max_num_steps,
                    "print_stats": False, "show_eval_warnings": False,
                    "disable_internal_warnings": True}
            self._integrators[key] = ca.integrator("cvodes_map", "cvodes", self._dae, 0.0, np.array(grid), opts)
            if len(self._integrators) > 8:
                self._integrators.pop(next(iter(self._integrators)))
        return self._integrators[key]

    def run(self, x0, p, n_periods: int, *, cycle0: int = 0, points_per_period: int = 1):
        """Integrate ``n_periods`` base periods from cycle ``cycle0``.

        Returns
        -------
        X : ndarray (n_periods * points_per_period, nx)
            States at ``tau = (cycle0 + (j + 1) / points_per_period) T``; NaN
            after a failure.
        status : {"ok", "diverged", "failed"}
        message : str
        """
        nx = self.system.nx
        x0 = np.asarray(x0, dtype=float).ravel()
        p = self.system.p_vector(p)
        if x0.size != nx:
            raise InputError(f"x0: {x0.size} values given, system {self.system.name!r} has {nx} states")
        m = int(points_per_period)
        n_out = int(n_periods) * m
        X = np.full((n_out, nx), np.nan)
        x, j = x0.copy(), 0
        step = max(1, self.chunk // m) * m if m <= self.chunk else m
        while j < n_out:
            k = min(step, n_out - j)
            grid = tuple((np.arange(1, k + 1) / m).tolist())
            F = self._integrator(grid)
            phi0 = cycle0 + j / m
            try:
                xf = np.asarray(F(x0=x, p=np.concatenate([p, [phi0]]))["xf"]).reshape(nx, k).T
            except RuntimeError as exc:
                msg = str(exc).splitlines()
                why = next((ln for ln in msg if "CV_" in ln or "flag" in ln.lower()), msg[0] if msg else "")
                tau = phi0 * float(self.system.period(p))
                return X, self._status_after(x), f"CVODES failed after tau = {tau:.6g} (cycle {phi0:g}): {why.strip()[:200]}"
            bad = ~np.all(np.isfinite(xf), axis=1)
            if bad.any():
                first = int(np.argmax(bad))
                X[j:j + first] = xf[:first]
                return X, "diverged", f"state non-finite at cycle {cycle0 + (j + first + 1) / m:g}"
            X[j:j + k] = xf
            x = xf[-1]
            j += k
        return X, "ok", ""

    @staticmethod
    def _status_after(x) -> str:
        return "diverged" if (not np.all(np.isfinite(x)) or np.max(np.abs(x)) > 1e100) else "failed"

    def advance(self, x0, p=None, n_periods: int = 1, *, cycle0: int = 0) -> np.ndarray:
        """Period-end states ``(n_periods, nx)``, NaN after a failure (like RK4's)."""
        return self.run(x0, p, n_periods, cycle0=cycle0)[0]

    def dense(self, x0, p=None, n_periods: int = 1, *, cycle0: int = 0,
              points_per_period: int = 256) -> tuple[np.ndarray, np.ndarray]:
        """States on the uniform grid of ``points_per_period`` per base period,
        start included: ``(tau (m+1,), X (m+1, nx))``."""
        X, _, _ = self.run(x0, p, n_periods, cycle0=cycle0, points_per_period=points_per_period)
        T = self.system.base_period(self.system.p_vector(p))
        g = np.arange(X.shape[0] + 1)
        tau = (cycle0 + g / points_per_period) * T
        return tau, np.vstack([np.asarray(x0, dtype=float).ravel(), X])
