"""One parameter point: its attractor, motion type and Lyapunov exponents.

:func:`attractor` is the per-point analysis of every sweep, usable on its
own (DynamicalSystems.jl style: one function per analysis, the shared
keywords of :mod:`casgear.solve.settings`).

Shared keywords
---------------
transient : int
    Base periods discarded at each point (rounded up so that samples fall
    on the section's phase: a multiple of ``period_cycles`` for the fault
    section).
samples : int
    Poincaré samples kept per point, in *section* periods (``samples *
    period_cycles`` base periods for the fault section).
integrator : RK4, optional
    The period map's settings (default ``RK4()``: 256 steps per base
    period, compiled); see :mod:`casgear.solve.settings`.
section : {"mesh", "fault"}
    ``mesh``: a sample every base period; ``fault``: every excitation period
    (``period_cycles`` base periods, 18 for a chipped 18-tooth sun).  Motion
    periods count in this section.
x0 : array, optional
    Initial state of every cold start; default ``static_state(system, p)``.
lyapunov : bool or int
    ``True``: the largest Lyapunov exponent over the sampled periods;
    an integer ``k``: the ``k`` largest exponents (``system.nx``: the whole
    spectrum, by QR).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np
import pandas as pd

from casgear.dynamics.classify import Motion, classify_motion
from casgear.dynamics.lyapunov import benettin
from casgear.errors import HasStatus, InputError, Status
from casgear.solve.poincare import initial_state, solver_for, static_state
from casgear.solve.settings import RK4, as_integrator, as_section, check_int

__all__ = ["Attractor", "attractor", "fault_period"]


@dataclass(frozen=True)
class _Settings:
    transient: int = 500
    samples: int = 200
    integrator: RK4 = RK4()
    section: str = "mesh"
    lyapunov: int = 0
    outputs: bool = True
    keep_samples: int | None = None
    x0: tuple[float, ...] | None = None
    classify: tuple[tuple[str, Any], ...] = ()

    def as_dict(self) -> dict[str, Any]:
        d = {k: getattr(self, k) for k in self.__dataclass_fields__ if k != "integrator"}
        d["classify"] = dict(self.classify)
        d["x0"] = None if self.x0 is None else list(self.x0)
        return d


def _validate_settings(system, *, transient, samples, integrator, section, lyapunov, outputs, keep_samples, x0,
                       classify) -> tuple[_Settings, Any]:
    """Validated settings and the built period map (a map given as
    ``integrator`` is used as is)."""
    transient = check_int("transient", transient, 0, "base periods")
    samples = check_int("samples", samples, 1, "section periods")
    sec = as_section(section, stroboscopic=True).kind
    if lyapunov is True:
        k = 1
    elif lyapunov is False or lyapunov is None:
        k = 0
    else:
        k = check_int("lyapunov", lyapunov, 0, "exponents")
        if k > system.nx:
            raise InputError(f"lyapunov = {k} (exponents): the system {system.name!r} has {system.nx} states, "
                             f"must be True/False or 1..{system.nx}")
    integ = as_integrator(integrator)
    if getattr(integ, "kind", None) == "cvodes" or getattr(getattr(integ, "settings", None), "kind", None) == "cvodes":
        raise InputError("integrator: sweeps and attractors iterate the RK4 period map; give RK4(...) "
                         "(CVODES is for accuracy checks with simulate)")
    pm = solver_for(system, integ)
    if keep_samples is not None:
        keep_samples = check_int("keep_samples", keep_samples, 0, "samples")
    if x0 is not None:
        x0 = np.asarray(x0, dtype=float).ravel()
        if x0.size != system.nx or not np.all(np.isfinite(x0)):
            raise InputError(f"x0: {x0.size} values, must be {system.nx} finite values "
                             f"({', '.join(system.states)})")
        x0 = tuple(float(v) for v in x0)
    cl = dict(classify or {})
    allowed = {"rtol", "max_period", "lle_tol", "floor", "scale", "divergence_threshold"}
    bad = set(cl) - allowed
    if bad:
        raise InputError(f"classify: unknown keys {sorted(bad)}; allowed: {', '.join(sorted(allowed))}")
    st = _Settings(transient, samples, pm.settings, sec, k, bool(outputs), keep_samples, x0,
                   tuple(sorted(cl.items())))
    return st, pm


@dataclass(frozen=True)
class Attractor(HasStatus):
    """The attractor reached at one parameter point.

    Attributes
    ----------
    p : ndarray
        Parameter vector.
    samples : ndarray (n, nx)
        Poincaré samples (section states after the transient).
    tau_samples : ndarray (n,)
    cycles : ndarray (n,) of int
        Base cycle of each sample (``tau_samples = cycles * T``), counted
        from ``tau = 0`` of this point's run, which starts at base cycle
        ``cycle0 mod period_cycles``.
    outputs : dict of name -> ndarray (n,)
        System outputs at the samples (e.g. the dynamic transmission errors).
    motion : Motion
    exponents : ndarray
        Lyapunov exponents per unit time (empty if not computed).
    x_final : ndarray (nx,)
    cycle_final : int
        Base cycle at the end (continue with ``x0=x_final, cycle0=cycle_final``).
    status : casgear.errors.Status
        ``ok``, ``diverged`` or ``failed`` with its message; ``.ok``.
    section : str
    states : tuple of str
    x0 : ndarray or None
        The start state of the run.
    """

    p: np.ndarray
    samples: np.ndarray
    tau_samples: np.ndarray
    cycles: np.ndarray
    outputs: dict
    motion: Motion
    exponents: np.ndarray
    x_final: np.ndarray
    cycle_final: int
    status: Status
    section: str
    states: tuple[str, ...] = ()
    x0: np.ndarray | None = None

    @property
    def lle(self) -> float:
        return float(self.exponents[0]) if len(self.exponents) else float("nan")

    def frame(self) -> pd.DataFrame:
        """Samples as a DataFrame: ``tau``, ``cycle``, states, outputs (the
        schema of every result's ``frame()``)."""
        df = pd.DataFrame(self.samples, columns=list(self.states) or None)
        df.insert(0, "cycle", self.cycles)
        df.insert(0, "tau", self.tau_samples)
        for k, v in self.outputs.items():
            df[k] = v
        return df


def _compute_point(pm, system, p: np.ndarray, x0: np.ndarray | None, cycle0: int, st: _Settings) -> Attractor:
    """Transient, samples (and tangent) at one point; never raises."""
    nx = system.nx
    c = system.period_cycles if st.section == "fault" else 1
    pc = max(int(system.period_cycles), 1)
    cycle0 = int(cycle0) % pc
    cl = dict(st.classify)
    empty = np.empty((0, nx))
    xs = None
    try:
        if x0 is None:
            xs = static_state(system, p) if st.x0 is None else np.asarray(st.x0, dtype=float)
        else:
            xs = np.asarray(x0, dtype=float).ravel()
        if not np.all(np.isfinite(xs)):
            raise FloatingPointError("non-finite initial state")
        # round the transient up so that the samples fall on the section's phase
        ntr = st.transient + (-(cycle0 + st.transient)) % c
        nsp = st.samples * c
        T = system.base_period(p)
        if st.lyapunov == 0:
            X = np.asarray(pm.advance(xs, p, ntr + nsp, cycle0=cycle0), dtype=float).reshape(-1, nx)
            bad = ~np.all(np.isfinite(X), axis=1)
            rows = np.arange(ntr + c - 1, ntr + nsp, c)
            S = X[rows]
            cyc = cycle0 + rows + 1
            x_final = X[-1]
            status, message, exps = "ok", "", np.empty(0)
            if bad.any():
                first = int(np.argmax(bad))
                status = "diverged"
                message = f"non-finite state in base period {first + 1} (tau = {(cycle0 + first + 1) * T:.6g})"
                keep = np.all(np.isfinite(S), axis=1)
                S, cyc = S[keep], cyc[keep]
        else:
            if ntr:
                Xt = np.asarray(pm.advance(xs, p, ntr, cycle0=cycle0), dtype=float).reshape(-1, nx)
                xt = Xt[-1]
            else:
                xt = xs
            if not np.all(np.isfinite(xt)):
                bad = ~np.all(np.isfinite(Xt), axis=1)
                first = int(np.argmax(bad))
                status = "diverged"
                message = f"non-finite state in base period {first + 1} (tau = {(cycle0 + first + 1) * T:.6g})"
                S, cyc, x_final, exps = empty, np.empty(0, int), xt, np.full(st.lyapunov, np.nan)
            else:
                br = benettin(pm, xt, p, nsp, k=st.lyapunov, cycle0=cycle0 + ntr, sample_every=c)
                S = br.samples
                cyc = cycle0 + ntr + c * np.arange(1, len(S) + 1)
                x_final, exps, status, message = br.x_final, br.exponents, br.status, br.message
        cycle_final = cycle0 + ntr + nsp
        tau = cyc * T
        if status == "ok":
            motion = classify_motion(S, lle=(exps[0] if len(exps) else None), section=st.section, **cl)
        else:
            motion = Motion("diverged", section=st.section, lle=float(exps[0]) if len(exps) else float("nan"))
        outputs = system.output(tau, S, p) if (st.outputs and len(S)) else {}
        return Attractor(p, S, tau, cyc.astype(int), outputs, motion, np.asarray(exps, dtype=float),
                         np.asarray(x_final, dtype=float), int(cycle_final), Status(str(status), message), st.section,
                         tuple(system.states), xs)
    except Exception as exc:  # a sweep records the failure and goes on
        msg = f"{type(exc).__name__}: {exc}".replace("\n", " ")[:500]
        nanx = np.full(nx, np.nan)
        return Attractor(p, empty, np.empty(0), np.empty(0, int), {}, Motion("failed", section=st.section),
                         np.full(st.lyapunov, np.nan), nanx, int(cycle0), Status("failed", msg), st.section,
                         tuple(system.states), xs)


def attractor(system, p: Any = None, *, x0=None, cycle0: int = 0, transient: int = 500, samples: int = 200,
              integrator=None, section="mesh", lyapunov: bool | int = False, outputs: bool = True,
              classify: Mapping[str, Any] | None = None) -> Attractor:
    """Poincaré samples, motion type and (optionally) Lyapunov exponents at
    one parameter point.

    Parameters
    ----------
    system : casgear.System
    p : None, mapping name -> value, or full vector
        Parameters (default ``system.defaults``).
    x0, cycle0, transient, samples, integrator, section, lyapunov :
        The shared keywords (module docstring); continue a previous run with
        ``x0=a.x_final, cycle0=a.cycle_final``.
    outputs : bool
        Evaluate the system outputs at the samples.
    classify : mapping
        Keywords of :func:`casgear.dynamics.classify_motion`.

    Returns
    -------
    Attractor
        Failures do not raise: see ``status`` and ``message``.

    Examples
    --------
    >>> a = attractor(system, {"omega": 0.5}, lyapunov=True)      # doctest: +SKIP
    >>> a.motion.label, a.lle                                     # doctest: +SKIP
    ('period-1 (mesh)', -0.049)
    """
    pv = system.p_vector(p)
    st, pm = _validate_settings(system, transient=transient, samples=samples, integrator=integrator,
                                section=section, lyapunov=lyapunov, outputs=outputs, keep_samples=None, x0=None,
                                classify=classify)
    cycle0 = check_int("cycle0", cycle0, 0, "base cycles")
    if x0 is not None:
        x0 = initial_state(system, pv, x0)
    return _compute_point(pm, system, pv, x0, cycle0, st)


def fault_period(m: Motion, period_cycles: int) -> tuple[int, str]:
    """The period in excitation (fault) periods, 0 if it is not a whole
    number of them or the system has no fault, and the label saying both."""
    pc = int(period_cycles)
    if m.kind != "periodic" or pc <= 1:
        return 0, m.label
    if m.section == "fault":
        return m.period, m.label
    if m.period % pc == 0:
        return m.period // pc, f"{m.label} = period-{m.period // pc} (fault)"
    return 0, m.label
