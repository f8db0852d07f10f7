"""A signal (state or output) of a System along a trajectory, and its rate.

What a phase portrait draws: ``y(tau)`` and ``dy/dtau``.  The rate comes
from the chain rule through the model's own equations, not from finite
differences of the samples, so it is exact at every sample (a Poincaré
point too, where no neighbours are at hand)::

    dy/dtau = dy/dx f(tau, x, p, s) + dy/dtau|_explicit + dy/ds ds/dtau

Works for any :class:`casgear.System` (the gearbox's ``dte_sp1``, a Duffing
oscillator's ``x``).
"""
from __future__ import annotations

from typing import Mapping

import numpy as np

from casgear.errors import InputError

__all__ = ["signal", "signal_rate", "check_signal"]


def check_signal(system, name: str) -> None:
    """Raise :class:`InputError` unless ``name`` is a state or output of ``system``."""
    if name in system.states or name in system.output_names:
        return
    outs = ", ".join(system.output_names[:12]) + (", ..." if len(system.output_names) > 12 else "")
    raise InputError(f"signal {name!r}: not an output or state of {system.name!r}; outputs: {outs or 'none'}; "
                     f"states: {', '.join(system.states)}")


def signal(system, name: str, tau: np.ndarray, X: np.ndarray, p: np.ndarray,
           outputs: Mapping[str, np.ndarray] | None = None) -> np.ndarray:
    """Values of the state or output ``name`` along ``X`` (n, nx) at ``tau`` (n,).

    ``outputs``: the outputs already evaluated at these points (saves
    evaluating them again).
    """
    check_signal(system, name)
    if name in system.states:
        return np.asarray(X, dtype=float)[:, system.states.index(name)]
    return np.asarray((outputs if outputs is not None else system.output(tau, X, p))[name])


def _rate_function(system, name: str):
    """``(tau, x, p, s, ds/dtau) -> dy/dtau`` of one signal (CasADi), cached on the System."""

    def make():
        import casadi as ca

        nx, npar, ns = system.nx, system.n_params, system.n_exc
        t, x, pp, ss, ds = (ca.MX.sym(n, k) for n, k in (("t", 1), ("x", nx), ("p", npar), ("s", ns),
                                                          ("ds", ns)))
        if name in system.states:
            expr = system.rhs(t, x, pp, ss)[system.states.index(name)]
        else:
            y = system.outputs(t, x, pp, ss)[system.output_names.index(name)]
            expr = ca.jtimes(y, x, system.rhs(t, x, pp, ss)) + ca.jacobian(y, t)
            if ns:
                expr = expr + ca.jtimes(y, ss, ds)
        return ca.Function("rate", [t, x, pp, ss, ds], [expr])

    return system.cached(("signal_rate", name), make)


def signal_rate(system, name: str, tau: np.ndarray, X: np.ndarray, p: np.ndarray) -> np.ndarray:
    """``dy/dtau`` of the state or output ``name`` along a trajectory.

    Parameters
    ----------
    system : casgear.System
    name : str
        A state or output name.
    tau : array (n,)
    X : array (n, nx)
        States at ``tau``.
    p : array (n_params,)

    Returns
    -------
    ndarray (n,)

    Notes
    -----
    The chain rule with CasADi Jacobians; the excitation's phase derivative
    ``ds/dtau`` by a central difference of ``excitation.sample`` (step 1e-6
    cycles), exact enough: the outputs depend on the smooth STE rows only.
    """
    check_signal(system, name)
    tau = np.atleast_1d(np.asarray(tau, dtype=float))
    if tau.size == 0:
        return np.zeros(0)
    p = np.asarray(p, dtype=float)
    S = system.excitation_at(tau, p)
    if system.n_exc:
        T = system.base_period(p)
        h = 1e-6
        phi = tau / T
        dS = (system.excitation.sample(phi + h) - system.excitation.sample(phi - h)) / (2 * h * T)
    else:
        dS = np.zeros((0, tau.size))
    F = _rate_function(system, name).map(tau.size)
    out = F(tau[None, :], np.asarray(X, dtype=float).T, np.repeat(p[:, None], tau.size, 1), S, dS)
    return np.asarray(out).ravel()
