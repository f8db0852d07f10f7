"""Time integration of a :class:`casgear.model.system.System`.

* :class:`RK4`, :class:`CVODES`, :class:`Section` -- frozen settings that
  every analysis verb accepts alike (``integrator=``, ``section=``).
* :func:`period_map` -- the fixed-step RK4 base-period map ``P(x0, p)`` as a
  CasADi graph, interpreted or generated as C, compiled and cached on disk;
  with its exact tangent map (``advance_tangent``, ``monodromy``) for
  Lyapunov exponents, shooting and Floquet multipliers.
* :class:`CvodesMap` -- adaptive SUNDIALS CVODES with the same interface, for
  accuracy checks.
* :func:`simulate` -- the one integration verb: transient, Poincaré samples
  at the mesh or fault period (or a hyperplane), optional dense output, a
  :class:`Solution` whose ``status`` records divergence instead of raising.
* :func:`static_state`, :func:`hyperplane_section`.

Contract: ``docs/solve-api.md``; method notes: ``docs/solvers.md``.
"""
from casgear.errors import CompileError, StaticStateError
from casgear.solve.compiled import cache_dir
from casgear.solve.cvodes import CvodesMap
from casgear.solve.poincare import Solution, hyperplane_section, simulate, solver_for, static_state
from casgear.solve.rk4 import PeriodMap, excitation_samples, period_map
from casgear.solve.settings import CVODES, RK4, Section

__all__ = [
    "RK4",
    "CVODES",
    "Section",
    "period_map",
    "PeriodMap",
    "CvodesMap",
    "simulate",
    "solver_for",
    "Solution",
    "static_state",
    "StaticStateError",
    "hyperplane_section",
    "excitation_samples",
    "CompileError",
    "cache_dir",
]
