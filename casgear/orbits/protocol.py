"""The method protocol: what a discretisation of periodic orbits provides.

One protocol serves every client: :func:`~casgear.orbits.find_orbit` (Newton at
a fixed parameter), :func:`~casgear.orbits.continuation` (pseudo-arclength),
branch switching and the two-parameter curves.  The clients (the Newton of
:mod:`casgear.orbits.newton`, the engine of :mod:`casgear.orbits.engine`) are
written once against it and never ask which method they hold.
docs/orbits.md, "Adding a method", walks through an implementation.

Vocabulary
----------
* ``w``: the method's unknowns (shooting: the start state; multiple shooting:
  the segment starts; collocation: interval states and event times; the
  period too for an autonomous orbit).
* ``lam``: the continuation parameter's value (``None`` when there is none:
  ``index is None``).
* ``ctx``: the method's context of a point, opaque to the clients (the
  collocation problem of one contact signature and mesh; None for shooting).
* ``x0``: the orbit's start state, the only part of ``w`` the arclength
  metric sees (so a change of the collocation layout does not move it).
* The *condensed* system: the method eliminates everything but ``z = (x0,
  [T])`` (``T`` the period of an autonomous orbit) and ``lam``:
  ``A dz + b dlam = -q``, with ``A = M - I`` (forced) or ``[[M - I, dx/dT],
  [phase row, 0]]`` (autonomous), ``M`` the monodromy.  Bordered by the
  arclength row ``cx . dx0 + cl dlam = -N`` it gives the corrector step and,
  homogeneous, the tangent.

Registering
-----------
:func:`register` maps a settings class to the method that implements it;
:func:`method_for` builds the method of a settings object.  The shipped ones:
``Shooting``, ``MultipleShooting`` (:mod:`casgear.orbits.shooting`) and
``Collocation`` (:mod:`casgear.orbits.collocation`).
"""
from __future__ import annotations

import importlib
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from casgear.errors import ConvergenceError, InputError

__all__ = ["OrbitMethod", "Linearisation", "CondensedLinearisation", "GrazingTest", "register", "method_for",
           "registered", "bordered_solve", "bordered_sign"]


# ---------------------------------------------------------------------------
# dense bordered systems
# ---------------------------------------------------------------------------
def _bordered(A: np.ndarray, b: np.ndarray, cz: np.ndarray, cl: float) -> np.ndarray:
    n = A.shape[0]
    K = np.empty((n + 1, n + 1))
    K[:n, :n] = A
    K[:n, n] = b
    K[n, :n] = cz
    K[n, n] = cl
    return K


def bordered_solve(A, b, cz, cl, rhs_top, rhs_bot) -> tuple[np.ndarray, float]:
    """Solve ``[[A, b], [cz, cl]] [z; l] = [rhs_top; rhs_bot]`` (dense)."""
    sol = np.linalg.solve(_bordered(A, b, cz, cl), np.concatenate([rhs_top, [rhs_bot]]))
    if not np.isfinite(sol).all():
        raise ConvergenceError("bordered Newton matrix singular (non-finite step)")
    return sol[:-1], float(sol[-1])


def bordered_sign(A, b, cz, cl) -> float:
    """Sign of ``det [[A, b], [cz, cl]]`` (the branch-point test)."""
    return float(np.linalg.slogdet(_bordered(A, b, cz, cl))[0])


# ---------------------------------------------------------------------------
# linearisations
# ---------------------------------------------------------------------------
class Linearisation(ABC):
    """A method's residual and its linearisation at one ``(w, lam)``.

    Attributes
    ----------
    F : ndarray
        The residual vector (an orbit where it vanishes).
    res : float
        ``max|F|``.
    xscale : float
        ``1 + max|x|`` over the unknown states (the relative convergence test
        ``res <= tol * xscale``).
    x0 : ndarray (nx,)
        The start state.
    Px : ndarray (nx, nx)
        The monodromy of the discretised orbit.
    Pl : ndarray (nx,)
        ``d x_end / d lam`` (zeros without a parameter).
    ctx :
        The method's context the linearisation was taken in (at ``lam``:
        the context a converged point keeps).
    """

    F: np.ndarray
    res: float
    xscale: float
    x0: np.ndarray
    Px: np.ndarray
    Pl: np.ndarray
    ctx: Any = None

    @abstractmethod
    def step(self) -> np.ndarray:
        """The Newton step ``dw`` at fixed parameter (``F_w dw = -F``)."""

    @abstractmethod
    def solve(self, cx: np.ndarray, cl: float, N: float, F: np.ndarray | None = None) -> tuple[np.ndarray, float]:
        """The bordered step: ``F_w dw + F_lam dl = -F, cx . dx0 + cl dl = -N``; ``(dw, dl)``.

        ``F`` replaces the residual (a chord iteration's)."""

    @abstractmethod
    def null(self, cx: np.ndarray, cl: float) -> tuple[np.ndarray, np.ndarray, float]:
        """The tangent: ``F_w dw + F_lam dl = 0, cx . dx0 + cl dl = 1``; ``(dw, dx0, dl)``."""

    @abstractmethod
    def kernel(self) -> tuple[np.ndarray, np.ndarray, float]:
        """A unit null vector of ``[F_w, F_lam]`` as ``(dw, dx0, dl)`` (by SVD of
        the condensed matrix: for a start where the reference row is
        orthogonal to the tangent)."""

    @abstractmethod
    def direction(self, dx0: np.ndarray, dl: float) -> np.ndarray:
        """The full ``dw`` of a homogeneous direction given by its start-state
        part ``dx0`` and parameter part ``dl`` (branch switching)."""

    @abstractmethod
    def factors(self) -> list[np.ndarray]:
        """Segment Jacobians whose ordered product is the monodromy."""

    @abstractmethod
    def bordered_sign(self, cx: np.ndarray, cl: float) -> float:
        """Sign of the determinant of the bordered matrix (branch points)."""

    def multipliers(self) -> np.ndarray:
        """Floquet multipliers, sorted (:func:`casgear.orbits.floquet.multipliers`)."""
        from casgear.orbits import floquet

        return floquet.multipliers(self.factors())

    def matrix(self, cx: np.ndarray, cl: float) -> np.ndarray | None:
        """The dense bordered matrix in the full unknowns ``(w, lam)`` for a
        quasi-Newton corrector; None when the method does not offer one."""
        return None


class CondensedLinearisation(Linearisation):
    """A linearisation given by its condensed system (protocol docstring):
    ``A`` ``(nz, nz)``, ``b`` ``(nz,)``, ``q`` ``(nz,)`` and the
    back-substitution ``back(z, dl, residual)`` from the condensed unknowns
    to ``dw``.  ``z[:nx]`` is ``dx0``."""

    A: np.ndarray
    b: np.ndarray
    q: np.ndarray
    nx: int

    @abstractmethod
    def back(self, z: np.ndarray, dl: float, residual: bool) -> np.ndarray:
        """``dw`` of the condensed solution ``(z, dl)``; ``residual``: the
        inhomogeneous part (the residual's) included."""

    def _cz(self, cx):
        cz = np.zeros(self.A.shape[0])
        cz[:self.nx] = cx
        return cz

    def condensed_rhs(self, F: np.ndarray | None) -> np.ndarray:
        """``q`` of another residual ``F`` (only where ``w`` is ``z``: chord iterations)."""
        if F is None:
            return self.q
        raise ConvergenceError("this linearisation cannot condense another residual")

    def step(self) -> np.ndarray:
        try:
            z = np.linalg.solve(self.A, -self.q)
        except np.linalg.LinAlgError as exc:
            raise ConvergenceError(f"singular Newton matrix ({exc}): a multiplier 1 (fold, branch point) or "
                                   f"a bad guess") from None
        if not np.isfinite(z).all():
            raise ConvergenceError("singular Newton matrix (non-finite step)")
        return self.back(z, 0.0, True)

    def solve(self, cx, cl, N, F=None):
        z, dl = bordered_solve(self.A, self.b, self._cz(cx), cl, -self.condensed_rhs(F), -N)
        return self.back(z, dl, True), dl

    def null(self, cx, cl):
        z, dl = bordered_solve(self.A, self.b, self._cz(cx), cl, np.zeros(self.A.shape[0]), 1.0)
        return self.back(z, dl, False), z[:self.nx], dl

    def kernel(self):
        K = np.hstack([self.A, self.b[:, None]])
        v = np.linalg.svd(K)[2][-1]
        z, dl = v[:-1], float(v[-1])
        return self.back(z, dl, False), z[:self.nx], dl

    def direction(self, dx0, dl):
        z = np.zeros(self.A.shape[0])
        z[:self.nx] = dx0
        if self.A.shape[0] > self.nx:
            # the remaining condensed unknowns (the period) from the extra rows
            # (the phase condition), least squares in the rest
            rest = self.A[:, self.nx:]
            rhs = -(self.A[:, :self.nx] @ dx0 + self.b * dl)
            z[self.nx:] = np.linalg.lstsq(rest, rhs, rcond=None)[0]
        return self.back(z, dl, False)

    def bordered_sign(self, cx, cl):
        return bordered_sign(self.A, self.b, self._cz(cx), cl)


# ---------------------------------------------------------------------------
# grazing tests
# ---------------------------------------------------------------------------
@dataclass
class GrazingTest:
    """A grazing between two points of a branch, as a method detects it.

    ``psi(pt)``: the test function at a corrected point (the depth of the
    excursion beyond the dead-zone edge, or the signed distance of an
    extremum to it), None where it is not defined (one-sided tests: the
    excursion does not exist there).  Two-sided tests change sign across the
    grazing and are localised by Illinois; one-sided ones are defined on the
    side ``side`` only (the excursion's) and are localised by secant steps
    from that side, the first a Newton step on the excursion's duration
    (``duration(pt)``, ``duration_rate(pt)``: its derivative along the point's
    unit tangent, which vanishes like a square root at the grazing).
    """

    psi: Callable[[Any], float | None]
    two_sided: bool
    mesh: str
    meshes: tuple[str, ...]
    flank: str
    event: str
    side: Any = None                     # the point where a one-sided test is defined
    duration: Callable[[Any], float] | None = None
    duration_rate: Callable[[Any], float] | None = None
    test: str = ""
    key: Any = None                      # (vars, level): one point per excursion
    exists_at: Any = None                # the end point where the event exists (two-sided tests)
    extra: dict = field(default_factory=dict)


# ---------------------------------------------------------------------------
# the method
# ---------------------------------------------------------------------------
class OrbitMethod(ABC):
    """A discretisation of the periodic orbits of one problem.

    A method object is bound to the *problem*: the system, the base
    parameter vector ``p``, the index of the continuation parameter (or
    None), the number of base periods ``periods`` (forced) and the start
    cycle ``cycle0``, ``autonomous`` (the period an unknown), and the
    method's frozen settings.

    Attributes
    ----------
    name : str
        The method's name (``orbit.method``).
    nx : int
        The length of ``x0``, the start vector the arclength metric sees: the
        states (the two-parameter curves' method counts its second parameter
        too, :mod:`casgear.orbits.codim2`).
    supports_chord : bool
        :meth:`Linearisation.matrix` and a cheap :meth:`residual` make the
        quasi-Newton (Broyden) corrector worth it.
    short_step : float
        Line-search fractions below this count towards a stagnation of
        :func:`~casgear.orbits.newton.newton` (collocation: 0.25, a contact
        signature that does not fit shows as repeatedly short steps); 0: only
        steps cut to the floor count.
    near_step_default : float
        The continuation's ``near_step`` when the settings leave it None
        (a relative parameter step cap near the unit circle; 0: none).
    leap_kinks : bool
        Where the corrector fails down to ``ds_min``, the engine tries one
        longer step (30, 300, 3000, 30000 ``ds_min``, at most ``ds_max``)
        before it stops: a piecewise-smooth map (the RK4 map across a contact
        change passing a stage) may have no solution next to its kink; the
        gap is recorded (``leaps``).  Default False (a branch stops there).
    """

    name: str = "?"
    supports_chord: bool = False
    short_step: float = 0.0
    near_step_default: float = 0.0
    leap_kinks: bool = False

    def __init__(self, system, p, *, index: int | None, periods: int, cycle0: int, settings,
                 autonomous: bool = False):
        self.system = system
        self.p_base = np.asarray(p, dtype=float).copy()
        self.index = None if index is None else int(index)
        self.periods = int(periods)
        self.cycle0 = int(cycle0)
        self.settings = settings
        self.autonomous = bool(autonomous)
        self.nx = system.nx

    def metric(self, theta: float):
        """``(A, B)`` of the arclength metric ``A . (x1 * x2) + B l1 l2`` on
        ``(x0, lam)``: ``A = theta / nx`` (a number, or one weight per entry of
        ``x0``), ``B = 1 - theta`` (docs/continuation.md).  The two-parameter
        curves weight their second parameter as the first."""
        return theta / self.nx, 1.0 - theta

    def tested(self, mu: np.ndarray) -> np.ndarray:
        """The multipliers the engine's crossing tests and step control see
        (:attr:`casgear.orbits.engine.Point.mut`): a forced orbit's all; an
        autonomous orbit's without its trivial one (the one nearest 1, the
        flow's direction).  A curve of bifurcations returns none (its
        critical multiplier is on the unit circle by construction)."""
        if not self.autonomous or mu.size == 0 or not np.isfinite(mu).all():
            return mu
        return np.delete(mu, int(np.argmin(np.abs(mu - 1.0))))

    def short_step_for(self, ctx) -> float:
        """:attr:`short_step` for a context (collocation: only where it has events)."""
        return self.short_step

    #: The attribute holding the integrator a method was made with (passed on by :meth:`like`).
    integrator_attr: str = "integrator"

    def like(self, **change) -> "OrbitMethod":
        """A method of the same kind and problem with some constructor arguments changed (``p``,
        ``periods``, ``settings``, ``integrator``, ...): the doubled orbit, a refined discretisation."""
        kw = dict(index=self.index, periods=self.periods, cycle0=self.cycle0, settings=self.settings,
                  autonomous=self.autonomous, integrator=getattr(self, self.integrator_attr))
        kw.update(change)
        p = kw.pop("p", self.p_base)
        return type(self)(self.system, p, **kw)

    # --- parameters -------------------------------------------------------------
    @property
    def param(self) -> str | None:
        return None if self.index is None else self.system.params[self.index]

    def p_at(self, lam) -> np.ndarray:
        """The full parameter vector at ``lam`` (``p`` itself without a parameter)."""
        p = self.p_base.copy()
        if self.index is not None and lam is not None:
            p[self.index] = lam
        return p

    def check_lam(self, lam) -> None:
        """ConvergenceError when ``lam`` leaves the parameter's allowed range
        (a corrector iterate with a negative damping, say)."""
        if self.index is None or lam is None:
            return
        lo, hi = self.system.param_bounds.get(self.param, (-np.inf, np.inf))
        if not (np.isfinite(lam) and lo <= lam <= hi):
            raise ConvergenceError(f"{self.param} = {lam!r} left its allowed range [{lo}, {hi}]")

    # --- the problem's unknowns ------------------------------------------------
    @abstractmethod
    def initial(self, x0: np.ndarray, *, period_guess: float | None = None, lam=None) -> tuple[Any, np.ndarray]:
        """``(ctx, w)`` from a state near the orbit at its start (and a period
        guess for an autonomous orbit): the start of :func:`find_orbit`'s Newton."""

    @abstractmethod
    def start(self, orbit) -> tuple[Any, np.ndarray]:
        """``(ctx, w)`` of a converged orbit of this method (a continuation's start)."""

    @abstractmethod
    def x0(self, ctx, w) -> np.ndarray:
        """The start state in ``w``."""

    @abstractmethod
    def linearize(self, ctx, w, lam) -> Linearisation:
        """The residual and its linearisation (raises ConvergenceError when the
        point cannot be evaluated: a diverged map, a collapsed segment)."""

    @abstractmethod
    def residual(self, ctx, w, lam) -> tuple[np.ndarray, float]:
        """``(F, xscale)`` without the linearisation (line search, chord)."""

    def max_step(self, ctx, w, dw) -> float:
        """The largest fraction of ``dw`` that keeps ``w`` admissible (collocation:
        every segment's duration positive); 1 when any step is."""
        return 1.0

    def predict(self, ctx, w, lam, tw, tl, sigma: float, *, force: bool = False):
        """The predictor ``(ctx, w, lam)`` at ``sigma`` along the tangent
        ``(tw, tl)``; ``force``: the method's fallback (collocation: the
        signature detected anew on the predicted orbit), None when it has none."""
        if force:
            return None
        return ctx, w + sigma * tw, lam + sigma * tl

    def grown(self, accuracy: float, target: float) -> "OrbitMethod | None":
        """A method of more resolution, expected to bring the accuracy estimate
        ``accuracy`` to ``target`` (the settings' accuracy target), or None
        when the method has no such setting or reached its limit."""
        return None

    def accept(self, ctx, w, lam, lin) -> tuple[bool, Any, np.ndarray]:
        """``(ok, ctx, w)`` of a converged point: ok False with a new context and
        unknowns when the point does not fit its context (collocation: a
        deflection left its segment's branch, the mesh no longer fits)."""
        return True, ctx, w

    def repair(self, ctx, w, lam, lin):
        """``(ctx, w)`` to retry a Newton that stagnated or collapsed (a new
        contact signature), or None."""
        return None

    def key(self, ctx) -> Any:
        """A key of the context's contact structure (events per dead zone and
        level); two points with different keys have a grazing between them."""
        return None

    def contact_changes(self, key_a, key_b) -> int:
        """How many contact excursions of one variable and level appear or
        vanish between two points' keys (:meth:`key`).  The grazing tests localise
        one per variable and level, so the engine shortens a step where this
        exceeds 1.  Default: 0 (no contact structure)."""
        return 0

    def transported(self, ctx_from, dw: np.ndarray, ctx_to) -> np.ndarray | None:
        """A direction ``dw`` of ``ctx_from``'s unknowns (a tangent) in the
        layout of ``ctx_to``'s (another mesh of the same signature), so that
        two points' tangents can be differenced: the continuation's
        second-order predictor.  None: not comparable (the predictor stays
        first order).  Default: None."""
        return None

    # --- results ------------------------------------------------------------------
    @abstractmethod
    def orbit(self, ctx, w, lam, lin: Linearisation, *, mu=None, iterations: int = 0, status=None,
              history=(), full: bool = False):
        """The :class:`~casgear.orbits.PeriodicOrbit` of a point; ``full``: with
        the checks that cost a dense pass (Liouville) and the contact
        statistics, as :func:`find_orbit` reports them."""

    @abstractmethod
    def profile(self, ctx, w, lam, lin: Linearisation) -> dict[str, Any]:
        """What a branch table records: ``{"extrema": {name: (min, max)}`` (the
        dead-zone deflections, or the states), ``"poincare": {column: values}}``
        (outputs at the Poincaré points)."""

    def grazing_tests(self, a, b) -> list[GrazingTest]:
        """The grazings between two accepted points ``a`` and ``b`` (``_Pt``)."""
        return []

    # --- more problems ------------------------------------------------------------
    @abstractmethod
    def doubled(self, ctx, w, lam) -> tuple["OrbitMethod", Any, np.ndarray]:
        """The method of the doubled period (``2 periods``) and the point
        ``(ctx, w)`` of this orbit run twice (period-doubling switching)."""

    @abstractmethod
    def refined(self) -> "OrbitMethod":
        """The same method at twice the resolution (accuracy estimates)."""

    def transfer(self, orbit) -> tuple[Any, np.ndarray]:
        """``(ctx, w)`` of an orbit of a coarser or finer version of this method
        (default :meth:`initial` from its start state)."""
        return self.initial(orbit.x0, period_guess=orbit.period if self.autonomous else None)

    # --- checkpoints ----------------------------------------------------------------
    def ctx_state(self, ctx) -> Any:
        """A JSON description of ``ctx`` (checkpoints)."""
        return None

    def ctx_from_state(self, state, lam):
        """The context back from :meth:`ctx_state`."""
        return None

    def describe(self) -> dict[str, Any]:
        """The method's definition (checkpoints, metadata)."""
        return {"method": self.name, "settings": self.settings.as_dict(), "periods": self.periods,
                "cycle0": self.cycle0, "autonomous": self.autonomous}


# ---------------------------------------------------------------------------
# the registry
# ---------------------------------------------------------------------------
_REGISTRY: dict[type, str | Callable[..., OrbitMethod]] = {}


def register(settings_type: type, method: str | Callable[..., OrbitMethod]) -> None:
    """Register the method of a settings class.

    Parameters
    ----------
    settings_type : type
        A frozen settings class with ``name`` and ``as_dict()``.
    method : OrbitMethod subclass, a factory, or ``"module:Name"``
        Called as ``method(system, p, index=, periods=, cycle0=, settings=,
        autonomous=, integrator=)``; a string is imported on first use (so
        registering costs nothing at import).
    """
    _REGISTRY[settings_type] = method


def registered() -> dict[type, Any]:
    """The registered settings classes and their methods."""
    return dict(_REGISTRY)


def method_for(settings, system, p, *, index=None, periods=1, cycle0=0, autonomous=False,
               integrator=None) -> OrbitMethod:
    """The method object of a settings object for one problem."""
    for typ, m in _REGISTRY.items():
        if isinstance(settings, typ):
            if isinstance(m, str):
                mod, _, name = m.partition(":")
                m = getattr(importlib.import_module(mod), name)
                _REGISTRY[typ] = m
            return m(system, p, index=index, periods=periods, cycle0=cycle0, settings=settings,
                     autonomous=autonomous, integrator=integrator)
    raise InputError(f"method: {type(settings).__name__} has no registered orbit method "
                     f"(casgear.orbits.protocol.register)")
