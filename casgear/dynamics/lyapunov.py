"""Lyapunov exponents from the tangent map of the discrete period map.

Benettin's algorithm on the base-period map ``P`` (one excitation base
period of fixed-step RK4): the tangent vectors ``Q`` are advanced with
``dP/dx0 @ Q`` (:meth:`PeriodMap.advance_tangent`, the exact derivative of
the discrete RK4 map, computed by forward AD in the same compiled code as
the state) and re-orthonormalised by a QR decomposition after every base
period.  The exponents are

``lambda_i = sum_j log |R_j[i, i]| / (n T)``

per unit dimensionless time ``tau`` (``T`` the base period in ``tau``, ``n``
the number of periods).  With ``k = 1`` tangent vector only the largest
exponent (LLE) is computed; ``k = nx`` gives the full spectrum, whose sum is
the mean divergence (trace of the Jacobian) along the orbit.

For an autonomous system (Lorenz) the base period is just the sampling
interval of the map; for a forced one it is the forcing period.  A forced
system has one more (zero) exponent in continuous time (the time
direction); the map's spectrum does not contain it.

References
----------
G. Benettin, L. Galgani, A. Giorgilli, J.-M. Strelcyn (1980), Lyapunov
characteristic exponents for smooth dynamical systems, Meccanica 15, 9-30.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from casgear.errors import HasStatus, InputError, Status
from casgear.solve.settings import check_int

__all__ = ["LyapunovResult", "benettin", "lyapunov", "lyapunov_spectrum"]


@dataclass(frozen=True)
class LyapunovResult(HasStatus):
    """Outcome of :func:`benettin`.

    Attributes
    ----------
    exponents : ndarray (k,)
        Lyapunov exponents per unit dimensionless time, largest first.
    history : ndarray (n_periods, k)
        Running estimate after each renormalisation (convergence check).
    samples : ndarray (n_samples, nx)
        States at the section (every ``sample_every`` base periods).
    tau_samples : ndarray (n_samples,)
        Their times, ``(cycle0 + j) T``.
    x_final : ndarray (nx,)
    cycle_final : int
        Base cycle at the end (``cycle0 + periods``).
    time : float
        Averaging time (``periods * T``).
    status : casgear.errors.Status
        ``ok`` or ``diverged`` (non-finite state or tangent), with its message.
    """

    exponents: np.ndarray
    history: np.ndarray
    samples: np.ndarray
    tau_samples: np.ndarray
    x_final: np.ndarray
    cycle_final: int
    time: float
    status: Status = Status()

    @property
    def lle(self) -> float:
        return float(self.exponents[0])


def _initial_tangent(nx: int, k: int, seed: int) -> np.ndarray:
    # A fixed random frame: a coordinate vector may lie in an invariant
    # subspace (symmetric systems) and miss the largest exponent.
    rng = np.random.default_rng(seed)
    Q, _ = np.linalg.qr(rng.standard_normal((nx, k)))
    return Q


def benettin(pm, x0, p, n_periods: int, *, k: int = 1, cycle0: int = 0, sample_every: int = 1,
             Q0: np.ndarray | None = None, seed: int = 0) -> LyapunovResult:
    """Benettin's algorithm with QR renormalisation every base period.

    Parameters
    ----------
    pm : casgear.solve.PeriodMap
        The period map (``pm.system`` is the system).
    x0 : array (nx,)
        State at the start (after any transient).
    p : array (n_params,)
    n_periods : int
        Number of base periods averaged over.
    k : int
        Number of tangent vectors: 1 for the LLE, ``nx`` for the spectrum.
    cycle0 : int
        Base cycle of ``x0`` (excitation phase); reduced modulo
        ``system.period_cycles`` (the rhs is periodic in it).
    sample_every : int
        Keep the state every this many base periods (``period_cycles`` for
        the fault section).
    Q0 : array (nx, k), optional
        Initial tangent frame (default: a fixed random orthonormal frame).
    seed : int
        Seed of the default frame.

    Returns
    -------
    LyapunovResult
        A non-finite state or tangent stops the run with status
        "diverged"; the exponents are then NaN.
    """
    system = pm.system
    nx = system.nx
    if not (1 <= k <= nx):
        raise InputError(f"k = {k!r} (tangent vectors): must be 1..{nx} for the system {system.name!r}")
    periods = check_int("n_periods", n_periods, 1, "base periods")
    if sample_every < 1:
        raise InputError(f"sample_every = {sample_every!r} (base periods): must be >= 1")
    p = system.p_vector(p)
    T = system.base_period(p)
    pc = max(int(system.period_cycles), 1)
    c0 = int(cycle0) % pc
    x = np.asarray(x0, dtype=float).ravel().copy()
    Q = _initial_tangent(nx, k, seed) if Q0 is None else np.asarray(Q0, dtype=float).reshape(nx, k)
    # the loop itself (one compiled call per period, QR after each) is the map's
    X, logR, Q, n_done = pm.tangent_run(x, Q, p, periods, cycle0=c0)
    status = Status()
    if n_done < periods:
        status = Status("diverged", f"non-finite state or tangent in base period {n_done + 1} "
                                    f"(tau = {(cycle0 + n_done + 1) * T:.6g})")
    history = np.cumsum(logR, axis=0) / (np.arange(1, n_done + 1)[:, None] * T)
    sel = np.arange(sample_every - 1, n_done, sample_every)
    samples = X[sel]
    taus = (cycle0 + sel + 1) * T
    x_final = X[n_done - 1].copy() if n_done == periods else np.full(nx, np.nan)
    exps = logR.sum(axis=0) / (periods * T) if status.ok else np.full(k, np.nan)
    return LyapunovResult(
        exponents=exps, history=history, samples=np.asarray(samples).reshape(-1, nx),
        tau_samples=np.asarray(taus, dtype=float), x_final=x_final, cycle_final=int(cycle0) + n_done,
        time=periods * T, status=status)


def lyapunov_spectrum(system, p: Any = None, *, x0=None, cycle0: int = 0, transient: int = 500,
                      samples: int = 200, integrator=None, section="mesh", k: int | None = None,
                      seed: int = 0, full_output: bool = False):
    """Lyapunov spectrum (``k`` largest exponents) per unit dimensionless time.

    Parameters
    ----------
    system : casgear.System
    p : None, mapping of name -> value, or full vector
        Parameters (:meth:`casgear.System.p_vector`).
    x0 : array, optional
        Initial state; default ``static_state(system, p)``, which suits
        forced systems; give one for autonomous systems (the static state of
        Lorenz is an unstable equilibrium).
    cycle0 : int
        Base cycle at which ``x0`` is given.
    transient : int
        Base periods discarded first (rounded up to the section's phase).
    samples : int
        Section periods averaged over (``samples * period_cycles`` base
        periods for the fault section); the states at the section are kept
        in the full output.
    integrator : RK4, optional
        The period map's settings (the exponents are those of the discrete
        RK4 map, by its exact tangent).
    section : {"mesh", "fault"}
    k : int, optional
        Number of exponents (default: all ``nx``).
    seed : int
        Seed of the initial tangent frame.
    full_output : bool
        Return the :class:`LyapunovResult` instead of the exponents.

    Returns
    -------
    ndarray (k,) or LyapunovResult
    """
    from casgear.solve.simulation import initial_state, section_transient, solver_for
    from casgear.solve.settings import as_integrator, as_section

    p = system.p_vector(p)
    cycle0 = check_int("cycle0", cycle0, 0, "base cycles")
    transient = check_int("transient", transient, 0, "base periods")
    samples = check_int("samples", samples, 1, "section periods")
    every = as_section(section, stroboscopic=True).every(system)
    k = system.nx if k is None else check_int("k", k, 1, "exponents", hi=system.nx)
    integ = as_integrator(integrator)
    if getattr(integ, "kind", None) == "cvodes" or getattr(getattr(integ, "settings", None), "kind", None) == "cvodes":
        raise InputError("integrator: Lyapunov exponents need the tangent of the RK4 map; give RK4(...)")
    pm = solver_for(system, integ)
    x = initial_state(system, p, x0)
    ntr = section_transient(transient, cycle0, every)
    if ntr:
        x = np.asarray(pm.advance(x, p, ntr, cycle0=cycle0))[-1]
    res = benettin(pm, x, p, samples * every, k=k, cycle0=cycle0 + ntr, sample_every=every, seed=seed)
    return res if full_output else res.exponents


def lyapunov(system, p: Any = None, *, x0=None, cycle0: int = 0, transient: int = 500, samples: int = 200,
             integrator=None, section="mesh", seed: int = 0, full_output: bool = False):
    """Largest Lyapunov exponent per unit dimensionless time.

    The keywords of :func:`lyapunov_spectrum` (with ``k = 1``).  Returns NaN
    if the orbit diverged (or the :class:`LyapunovResult` with
    ``full_output=True``).

    Examples
    --------
    >>> lle = lyapunov(system, {"omega": 1.0}, transient=500, samples=2000)  # doctest: +SKIP
    """
    out = lyapunov_spectrum(system, p, x0=x0, cycle0=cycle0, transient=transient, samples=samples,
                            integrator=integrator, section=section, k=1, seed=seed, full_output=full_output)
    return out if full_output else float(out[0])
