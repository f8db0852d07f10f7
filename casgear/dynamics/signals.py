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

__all__ = ["signal", "signal_rate", "check_signal", "along"]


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
    dS = _phase_rate(system, tau, p)
    F = _rate_function(system, name).map(tau.size)
    out = F(tau[None, :], np.asarray(X, dtype=float).T, np.repeat(p[:, None], tau.size, 1), S, dS)
    return np.asarray(out).ravel()


#: Phase step (cycles) of the central difference ``ds/dtau``.
_H = 1e-6


def _reduced_phase(system, tau: np.ndarray, p: np.ndarray) -> np.ndarray:
    """``tau / T`` reduced modulo the excitation period (exact: ``np.mod`` of
    a float by an integer is)."""
    return np.mod(tau / system.base_period(p), system.period_cycles)


def _phase_rate(system, tau: np.ndarray, p: np.ndarray, phi: np.ndarray | None = None) -> np.ndarray:
    """``ds/dtau`` (ns, n): central difference of ``excitation.sample`` at the
    phase reduced modulo the excitation period, so that ``phi +- h`` keeps
    its digits however long the run (unreduced, the difference lost
    ``ulp(phi) / 2h`` of its value: 1e-9 at 36 cycles, 1e-7 at 2500)."""
    if not system.n_exc:
        return np.zeros((0, np.size(tau)))
    T = system.base_period(p)
    phi = _reduced_phase(system, tau, p) if phi is None else phi
    return (system.excitation.sample(phi + _H) - system.excitation.sample(phi - _H)) / (2 * _H * T)


# --------------------------------------------------------------------------------------
# long trajectories: every output and some rates in one vectorised (compiled) pass
# --------------------------------------------------------------------------------------

#: Points per call of the mapped (compiled) function in :func:`along`.
CHUNK = 8192
#: Trajectories from this many points on are evaluated by compiled code when ``compiled=None``.
COMPILE_FROM = 50_000


def _excitation_along(system, tau: np.ndarray, p: np.ndarray, rate: bool):
    """The excitation along ``tau`` as tables and an index: row ``index[i]``
    of ``s_table`` (rows: points, columns: the ``ns`` signals) and of
    ``ds_table`` are ``s`` and ``ds/dtau`` at ``tau[i]``.

    The values are those of :meth:`System.excitation_at` at the phase reduced
    modulo the excitation period, each distinct reduced phase sampled once (a
    long run on a fixed grid has a few per grid point).  At a breakpoint
    ``sample`` may return either one-sided limit depending on the last digits
    of its argument, so there the unreduced phase is sampled, as
    ``System.output`` does (one more row each).
    """
    n, ns = tau.size, system.n_exc
    if not ns:
        return np.zeros((1, 0)), np.zeros((1, 0)), np.zeros(n, dtype=np.intp)
    T = system.base_period(p)
    phi = tau / T
    r = np.mod(phi, system.period_cycles)
    u, index = np.unique(r, return_inverse=True)
    index = index.reshape(n)
    s_tab = system.excitation.sample(u).T
    ds_tab = _phase_rate(system, None, p, phi=u).T if rate else np.zeros_like(s_tab)
    bp = system.excitation.breakpoints()
    if bp is not None and bp.size:
        pc = system.period_cycles
        edges = np.concatenate([bp - pc, bp, bp + pc])
        j = np.clip(np.searchsorted(edges, r), 1, edges.size - 1)
        dist = np.minimum(np.abs(r - edges[j - 1]), np.abs(edges[j] - r))
        tol = 1e-8 + 8 * np.finfo(float).eps * float(np.max(np.abs(phi)))
        near = np.flatnonzero(dist <= tol)
        if near.size:
            s_tab = np.vstack([s_tab, system.excitation.sample(phi[near]).T])
            ds_tab = np.vstack([ds_tab, ds_tab[index[near]]])
            index[near] = u.size + np.arange(near.size)
    return np.ascontiguousarray(s_tab), np.ascontiguousarray(ds_tab), index


def _along_function(system, rates: tuple[str, ...]):
    """``(tau, x, p, s, ds) -> [outputs; rates]`` (SX), cached on the System."""

    def make():
        import casadi as ca

        t, x, pp, ss, ds = (ca.SX.sym(nm, k) for nm, k in (("t", 1), ("x", system.nx), ("p", system.n_params),
                                                          ("s", system.n_exc), ("ds", system.n_exc)))
        rows = [system.outputs(t, x, pp, ss)] if system.outputs is not None else []
        rows += [_rate_function(system, nm)(t, x, pp, ss, ds) for nm in rates]
        return ca.Function("along", [t, x, pp, ss, ds], [ca.densify(ca.vertcat(*rows))])

    return system.cached(("along", rates), make)


def _along_mapped(system, rates: tuple[str, ...], compiled: bool, cache_dir):
    """The chunk function (``CHUNK`` points, ``p`` not mapped) and whether it is compiled."""

    def interpreted():
        return _along_function(system, rates).map("along_map", "serial", CHUNK, [2], [])

    if not compiled:
        return system.cached(("along_map", rates), interpreted), False

    def build():
        from casgear.errors import CompileError
        from casgear.solve.compiled import build_library, load_library

        fn = _along_function(system, rates).map("cg_along", "serial", CHUNK, [2], [])
        try:
            so = build_library([fn], cache_dir=cache_dir, label=f"{system.name} outputs along a trajectory")
            return load_library(so, ["along"])["along"], True
        except (CompileError, OSError):  # no compiler, unwritable cache: the same values, interpreted
            return interpreted(), False

    return system.cached(("along_compiled", rates, str(cache_dir)), build)


def along(system, tau: np.ndarray, X: np.ndarray, p: np.ndarray, rates=(), *, compiled: bool | None = None,
          cache_dir=None) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """Every output of ``system`` and the rates of the signals ``rates`` along a
    (long) trajectory, in one vectorised pass.

    The values of ``system.output(tau, X, p)`` and ``signal_rate(system, name,
    tau, X, p)`` (tests/test_simulate_fast.py: 1e-12), at a fraction of their
    cost on a dense trajectory of many points: the excitation is sampled
    once per distinct phase (reduced modulo the excitation period; a fixed
    RK4 grid has a few per grid point) and the outputs and the chain-rule
    rates are one CasADi function mapped over chunks of ``CHUNK`` points,
    compiled to C (cached by content hash like the RK4 kernels) when
    ``compiled`` is True, or by default from ``COMPILE_FROM`` points on;
    interpreted (CasADi's SX virtual machine) otherwise or when no compiler
    works.

    Parameters
    ----------
    system : casgear.System
    tau : array (n,)
    X : array (n, nx)
        Finite states at ``tau``.
    p : array (n_params,)
    rates : sequence of str
        States or outputs whose ``d/dtau`` is wanted.
    compiled : bool or None
    cache_dir : path, optional
        Compiled-code cache (``casgear.solve.compiled``).

    Returns
    -------
    outputs : dict name -> ndarray (n,)
        In ``system.output_names`` order.
    rates : dict name -> ndarray (n,)
    """
    rates = tuple(rates)
    for nm in rates:
        check_signal(system, nm)
    tau = np.atleast_1d(np.asarray(tau, dtype=float))
    X = np.asarray(X, dtype=float).reshape(tau.size, system.nx)
    p = np.asarray(p, dtype=float)
    n = tau.size
    names = list(system.output_names if system.outputs is not None else [])
    if n == 0:
        return {k: np.zeros(0) for k in names}, {k: np.zeros(0) for k in rates}
    s_tab, ds_tab, index = _excitation_along(system, tau, p, rate=bool(rates))
    use_c = (n >= COMPILE_FROM) if compiled is None else bool(compiled)
    F, _ = _along_mapped(system, rates, use_c, cache_dir)
    m = len(names) + len(rates)
    # CasADi's buffer interface: the arrays' memory is the function's (column-major: a C-ordered
    # (points, rows) block is a rows x points matrix), no conversion to and from DM per call;
    # the excitation rows of a chunk are gathered from the tables into fixed buffers
    Xc = np.ascontiguousarray(X)
    tb, xb = np.empty((CHUNK, 1)), np.empty((CHUNK, system.nx))
    sb, db = np.empty((CHUNK, s_tab.shape[1])), np.empty((CHUNK, ds_tab.shape[1]))
    yb = np.empty((CHUNK, m))
    Y = np.empty((m, n))
    buf, run = F.buffer()
    pbuf = np.ascontiguousarray(p)
    for i, arr in ((0, tb), (1, xb), (2, pbuf), (3, sb), (4, db)):
        buf.set_arg(i, memoryview(arr))
    buf.set_res(0, memoryview(yb))
    for a in range(0, n, CHUNK):
        b = min(a + CHUNK, n)
        k = b - a
        idx = index[a:b] if k == CHUNK else np.concatenate([index[a:b], np.repeat(index[b - 1], CHUNK - k)])
        tb[:k, 0], xb[:k] = tau[a:b], Xc[a:b]
        if k < CHUNK:  # the last chunk, padded with its last point
            tb[k:, 0], xb[k:] = tau[b - 1], Xc[b - 1]
        np.take(s_tab, idx, axis=0, out=sb)
        np.take(ds_tab, idx, axis=0, out=db)
        run()
        Y[:, a:b] = yb[:k].T
    outs = {k: Y[i] for i, k in enumerate(names)}
    return outs, {k: Y[len(names) + i] for i, k in enumerate(rates)}
