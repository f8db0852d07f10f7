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
from casgear import _lazy_attributes

# name -> module: imported on first use (PEP 562), so importing the package is cheap
__getattr__, __dir__ = _lazy_attributes(__name__, {
    "CompileError": "casgear.errors",
    "StaticStateError": "casgear.errors",
    "cache_dir": "casgear.solve.compiled",
    "CvodesMap": "casgear.solve.cvodes",
    "Solution": "casgear.solve.simulation",
    "hyperplane_section": "casgear.solve.simulation",
    "simulate": "casgear.solve.simulation",
    "solver_for": "casgear.solve.simulation",
    "static_state": "casgear.solve.simulation",
    "PeriodMap": "casgear.solve.rk4",
    "excitation_samples": "casgear.solve.rk4",
    "period_map": "casgear.solve.rk4",
    "CVODES": "casgear.solve.settings",
    "RK4": "casgear.solve.settings",
    "Section": "casgear.solve.settings",
})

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
