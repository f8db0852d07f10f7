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
``s(phi)`` enters the ODE in one of these ways (``excitation=``):

* ``"compiled"``: the excitation's symbolic form
  (:meth:`~casgear.model.system.Excitation.function`, e.g. the Chebyshev
  series of the PEM TVMS) inlined with the right-hand side into one SX
  function, generated as C with its Jacobian (CVODES' Newton iteration) and
  its forward derivative (CasADi's event machinery), compiled with the
  content-hash cache of :mod:`casgear.solve.compiled` and loaded with
  ``casadi.external``.  No Python in the loop.
* ``"symbolic"``: the same SX function interpreted by CasADi (no compiler).
* ``"exact"``: ``excitation.sample`` through a CasADi ``Callback`` (one
  Python call per evaluation, ~50-300 us).
* ``"table"``: a linear ``interpolant`` over ``excitation.table()`` (or a
  :class:`~casgear.model.system.TableExcitation`'s own samples).
* ``"auto"`` (default): ``"compiled"`` when the excitation has a symbolic
  form (or there is no excitation) and a C compiler works; otherwise, with a
  ``RuntimeWarning`` if the compiler failed, what ``"auto"`` always did: the
  interpolant for a ``TableExcitation``, the callback for anything else.

Restarts at breakpoints
-----------------------
With ``"compiled"``/``"symbolic"`` and an excitation that publishes
breakpoints (:meth:`~casgear.model.system.Excitation.breakpoints`: the TVMS
jumps at contact changes), CVODES never steps across one: the output grid
of each integrator call is the union of the requested output times and the
breakpoints (converted to phase offsets ``t = b - phi0``), and the
integrator's piecewise-constant control ``u`` holds the phase of the middle
of the current breakpoint interval.  CasADi stops CVODES where ``u``
changes (``CVodeSetStopTime``) and, because the DAE declares a zero-crossing
output (a constant that never crosses, when no ``events`` are given),
re-initialises it there (``CVodeReInit``; CasADi 3.8 only re-initialises on
a control change when the DAE has events).  ``u`` selects the smooth piece
of the excitation (``Excitation.function(select=True)``), so both ends of an
interval see the one-sided limits of their own piece.

Multistep method: ``multistep="auto"`` is Adams-Moulton with functional
iteration for ``"compiled"``/``"symbolic"`` (the gear model is not stiff:
on the default fault model at rtol 1e-10 it is 2.5x faster than BDF and 10x
closer to a tight reference) and BDF with Newton for ``"exact"``/``"table"``
(as before).  BDF's Newton iteration uses the compiled Jacobian.

Dead-zone events: CasADi's experimental event support (a ``zero`` output
``g = d^2 - b^2`` per mesh, :func:`dae_function` ``events=``) was tried at
the contact changes ``d = +-b`` and is not used: with CasADi 3.8.2 it fails
on the default fault model (``CV_ILL_INPUT`` when its event iteration
reaches back beyond CVODES' last step) and locates events only to ~1e-3
cycles when it runs (docs/solvers.md; ``bench_integrators.py --cvodes``).
"""
from __future__ import annotations

import contextlib
import hashlib
import io
import warnings
from pathlib import Path

import numpy as np
import casadi as ca

from casgear.model.system import System, TableExcitation
from casgear.errors import CompileError, InputError

__all__ = ["CvodesMap", "excitation_interpolant", "ExactExcitation", "EXCITATION_MODES", "dae_function",
           "MERGE_TOL"]

#: Values of ``CvodesMap(excitation=...)``.
EXCITATION_MODES = ("auto", "compiled", "symbolic", "exact", "table")

#: Breakpoints closer than this (cycles) to an output time, to the start of a
#: call or to each other are merged (CasADi does not integrate intervals
#: shorter than 1e-9 at all).
MERGE_TOL = 1e-9

#: Name of the compiled DAE function (``cg_`` prefix: :func:`casgear.solve.compiled.load_library`).
DAE_NAME = "cvodes_dae"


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


def dae_function(system: System, *, select: bool, events: ca.Function | None = None,
                 name: str = "cg_" + DAE_NAME) -> ca.Function:
    """The CVODES right-hand side with the excitation inlined, as one SX function.

    ``(t, x, z, p, u) -> (ode, alg, quad, zero)`` in CasADi's DAE layout:
    ``t`` the phase offset (cycles) from ``phi0 = p[-1]``, ``p = [params;
    phi0]``, ``u = [at]`` (only with ``select``) the phase that selects the
    excitation's smooth piece, ``z``, ``alg``, ``quad`` empty::

        ode = T(p) rhs((phi0 + t) T(p), x, p, s(phi0 + t; at))

    ``zero`` is ``[g; -g]`` of ``events`` (CasADi detects a crossing from
    positive to negative only), else a constant 1 with ``select`` (a
    zero-crossing output that never crosses: it makes CasADi re-initialise
    CVODES at every change of ``u``), else empty.

    Raises
    ------
    ValueError
        The excitation has no symbolic form.
    """
    nx, npar, ns = system.nx, system.n_params, system.n_exc
    t, x, z = ca.SX.sym("t"), ca.SX.sym("x", nx), ca.SX.sym("z", 0)
    pz = ca.SX.sym("p", npar + 1)
    pp, phi0 = pz[:npar], pz[npar]
    u = ca.SX.sym("u", 1 if select else 0)
    phi = phi0 + t
    if ns:
        F = system.excitation.function(select=select)
        if F is None:
            raise ValueError(f"system {system.name!r}: the excitation has no symbolic form (no evaluate.casadi)")
        s = F(phi, u[0]) if select else F(phi)
    else:
        s = ca.SX(0, 1)
    rhs = system.rhs if system.rhs.is_a("SXFunction") else system.rhs.expand()
    per = system.period if system.period.is_a("SXFunction") else system.period.expand()
    T = per(pp)
    tau = phi * T
    ode = T * rhs(tau, x, pp, s)
    if events is not None:
        g = events(tau, x, pp, s)
        zero = ca.vertcat(g, -g)
    elif select:
        zero = ca.SX(1)
    else:
        zero = ca.SX(0, 1)
    return ca.Function(name, [t, x, z, pz, u], [ode, ca.SX(0, 1), ca.SX(0, 1), zero],
                       ["t", "x", "z", "p", "u"], ["ode", "alg", "quad", "zero"], {"cse": True})


def _fingerprint(system: System, select: bool, events: ca.Function | None) -> str:
    """Everything the generated source depends on (keys the cache index only;
    the library itself is named by the hash of its source)."""
    from casgear.solve import compiled

    h = hashlib.sha256(b"cvodes-dae\0")
    fns = [system.rhs, system.period]
    if system.excitation is not None:
        fns.append(system.excitation.function(select=select))
    if events is not None:
        fns.append(events)
    for fn in fns:
        ser = fn.serialize()
        h.update(ser.encode() if isinstance(ser, str) else bytes(ser))
    h.update(repr((system.nx, system.n_params, system.n_exc, select, events is not None,
                   ca.__version__, compiled.generator_digest(__file__))).encode())
    return h.hexdigest()


def _quiet(fn, *args, **kw):
    """Call ``fn`` with CasADi's one-line "Event support is experimental"
    warning swallowed (it is printed through Python's streams); anything
    else CasADi prints is passed on."""
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf), contextlib.redirect_stderr(buf):
        out = fn(*args, **kw)
    rest = "".join(ln for ln in buf.getvalue().splitlines(True) if "Event support is experimental" not in ln)
    if rest:
        import sys
        sys.stderr.write(rest)
    return out


class CvodesMap:
    """CVODES stroboscopic map with the interface of :class:`~casgear.solve.rk4.PeriodMap`
    (``advance``, ``dense``), plus :meth:`run` that reports failures.

    Parameters
    ----------
    system : System
    rtol, atol : float
        CVODES relative and absolute tolerances (defaults 1e-10, 1e-12).
    excitation : {"auto", "compiled", "symbolic", "exact", "table"}
        How ``s(phi)`` is evaluated (module docstring).
    table_points_per_cycle : int, optional
        Resolution of the ``"table"`` interpolant (default: the excitation's own).
    max_num_steps : int
        CVODES steps allowed per output interval.
    chunk : int
        Output points per integrator call (integrators are cached by their grid).
    restart : bool
        With ``"compiled"``/``"symbolic"``: stop and re-initialise CVODES at
        every breakpoint of the excitation (module docstring).  ``False``
        steps across them (for comparison; the excitation is then evaluated
        without piece selection).
    multistep : {"auto", "bdf", "adams"}
        CVODES' linear multistep method: BDF with Newton iteration (the
        compiled Jacobian with ``"compiled"``), or Adams-Moulton with
        functional iteration (no Jacobian).  ``"auto"``: Adams for
        ``"compiled"``/``"symbolic"``, BDF for ``"exact"``/``"table"``
        (module docstring).
    cache_dir, compiler, flags : optional
        As for :func:`casgear.solve.period_map` (``"compiled"`` only).

    Attributes
    ----------
    excitation_mode : str
        What runs: ``"compiled"``, ``"symbolic"``, ``"exact"``, ``"table"``
        or ``"none"`` (no excitation, right-hand side interpreted).
    library_path : pathlib.Path or None
        The compiled library (``"compiled"``).
    restarts : bool
        Whether CVODES is restarted at the excitation's breakpoints.
    multistep : {"bdf", "adams"}
        The linear multistep method used.
    stats : dict
        Work counted over every :meth:`run`: ``calls``, ``rhs_evaluations``,
        ``jacobian_evaluations``, ``restarts``.
    """

    method = "cvodes"

    def __init__(self, system: System, *, rtol: float = 1e-10, atol: float = 1e-12,
                 excitation: str = "auto", table_points_per_cycle: int | None = None,
                 max_num_steps: int = 200000, chunk: int = 200, restart: bool = True,
                 multistep: str = "auto",
                 cache_dir: str | Path | None = None, compiler: str | None = None,
                 flags: tuple[str, ...] | None = None):
        if excitation not in EXCITATION_MODES:
            raise InputError(f"excitation = {excitation!r}: must be one of {', '.join(map(repr, EXCITATION_MODES))}")
        if multistep not in ("auto", "bdf", "adams"):
            raise InputError(f"multistep = {multistep!r}: must be 'auto', 'bdf' or 'adams'")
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
        self.library_path = None
        self._callback = None
        exc = system.excitation
        symbolic_ok = exc is None or exc.function() is not None
        if excitation in ("compiled", "symbolic") and not symbolic_ok:
            raise InputError(f"excitation = {excitation!r}: the excitation of {system.name!r} has no symbolic form "
                            f"(evaluate.casadi); use 'exact' or 'table'")
        bps = exc.breakpoints() if exc is not None else None
        self._breakpoints = bps if (bps is not None and bps.size) else None
        self.restarts = bool(restart) and self._breakpoints is not None
        mode = excitation
        if mode == "auto":
            mode = "compiled" if symbolic_ok else None
        if mode == "compiled":
            try:
                self._dae = self._compiled_dae(cache_dir, compiler, flags)
                self.excitation_mode = "compiled"
            except CompileError as err:  # as rk4 does: warn, run the paths that need no compiler
                table = isinstance(getattr(exc, "evaluate", None), TableExcitation)
                warnings.warn(f"casgear: cannot compile the CVODES right-hand side of {system.name!r} ({err}); "
                              f"falling back to the {'interpolated' if table else 'callback'} excitation "
                              f"(same equations, much slower)", RuntimeWarning, stacklevel=2)
                mode, self.restarts = None, False
        elif mode == "symbolic":
            self._dae = self._symbolic_dae()
            self.excitation_mode = "symbolic"
        if mode is None:  # the paths that existed before the compiled one
            mode = "table" if isinstance(getattr(exc, "evaluate", None), TableExcitation) else "exact"
        if mode in ("exact", "table"):
            self.restarts = False
            self._dae = self._classic_dae(mode, table_points_per_cycle)
        if multistep == "auto":
            multistep = "bdf" if mode in ("exact", "table") else "adams"
        self.multistep = multistep
        if exc is None:
            self.excitation_mode = "none"
        self._integrators: dict[tuple, ca.Function] = {}
        #: Work counted over every :meth:`run` so far: integrator calls, right-hand side and
        #: Jacobian evaluations, restarts at breakpoints (reset by assigning zeros).
        self.stats = {"calls": 0, "rhs_evaluations": 0, "jacobian_evaluations": 0, "restarts": 0}

    # --- the DAE ------------------------------------------------------------
    def _classic_dae(self, mode: str, table_points_per_cycle):
        """MX DAE with the callback or the interpolant (no restarts)."""
        system = self.system
        nx, npar = system.nx, system.n_params
        x, pp, phi0, t = ca.MX.sym("x", nx), ca.MX.sym("p", npar), ca.MX.sym("phi0"), ca.MX.sym("t")
        T = system.period(pp)
        phi = phi0 + t
        pc = float(self.period_cycles)
        if system.excitation is None:
            s = ca.MX(0, 1)
            self.excitation_mode = "none"
        elif mode == "exact":
            self._callback = ExactExcitation(system)
            s = self._callback(phi)
            self.excitation_mode = "exact"
        else:
            interp = excitation_interpolant(system, table_points_per_cycle)
            s = interp(phi - pc * ca.floor(phi / pc))
            self.excitation_mode = "table"
        ode = T * system.rhs(phi * T, x, pp, s)
        return {"x": x, "p": ca.vertcat(pp, phi0), "t": t, "ode": ode}

    def _symbolic_dae(self):
        return dae_function(self.system, select=self.restarts)

    def _compiled_dae(self, cache_dir, compiler, flags):
        from casgear.solve import compiled
        opts = dict(cache_dir=cache_dir, compiler=compiler, flags=flags)
        names = [DAE_NAME]
        fp = _fingerprint(self.system, self.restarts, None)
        path = compiled.index_lookup(fp, **opts)
        if path is not None:  # fast hit: no SX graph, no code generation
            try:
                fn = compiled.load_library(path, names)[DAE_NAME]
                self.library_path = path
                return fn
            except compiled.CompileError:
                pass
        f = dae_function(self.system, select=self.restarts)
        # the Jacobian for CVODES' Newton iteration and the forward derivative for CasADi's
        # event machinery, found by casadi.external under CasADi's names jac_<f>, fwd1_<f>
        fns = [f, f.jacobian(), f.forward(1)]
        path = compiled.build_library(fns, label=f"{self.system.name} (CVODES rhs)", **opts)
        fn = compiled.load_library(path, names)[DAE_NAME]
        compiled.index_store(fp, path, **opts)
        self.library_path = path
        return fn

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
                    "disable_internal_warnings": True, "linear_multistep_method": self.multistep}
            if self.multistep == "adams":
                opts["nonlinear_solver_iteration"] = "functional"
            if isinstance(self._dae, ca.Function) and self._dae.numel_out(3):
                opts["max_events"] = 10 ** 9  # counted per call, not per interval
            self._integrators[key] = _quiet(ca.integrator, "cvodes_map", "cvodes", self._dae, 0.0, np.array(grid),
                                            opts)
            if len(self._integrators) > 40:
                self._integrators.pop(next(iter(self._integrators)))
        return self._integrators[key]

    # --- the grid of one call ------------------------------------------------
    def _call_grid(self, phi0: float, outs: np.ndarray):
        """Grid (phase offsets) of one integrator call from ``phi0`` with output
        offsets ``outs``: the outputs merged with the breakpoints in between;
        the selector phase of every grid interval; the output mask."""
        if not self.restarts:
            return outs, None, np.ones(outs.size, bool)
        P = self.period_cycles
        end = float(outs[-1])
        b = self._breakpoints
        k0 = int(np.floor(phi0 / P)) - 1
        k1 = int(np.floor((phi0 + end) / P)) + 1
        tb = (b[None, :] + P * np.arange(k0, k1 + 1)[:, None]).ravel() - phi0
        tb = np.sort(tb[(tb > MERGE_TOL) & (tb < end - MERGE_TOL)])
        if tb.size:  # snap breakpoints onto nearby outputs, merge close neighbours
            i = np.clip(np.searchsorted(outs, tb), 1, outs.size - 1) if outs.size > 1 else np.zeros(tb.size, int)
            near = np.where(np.abs(outs[i] - tb) <= np.abs(outs[i - 1] - tb), outs[i], outs[i - 1])
            tb = np.unique(np.where(np.abs(near - tb) <= MERGE_TOL, near, tb))
            if tb.size > 1:
                tb = tb[np.concatenate([[True], np.diff(tb) > MERGE_TOL])]
            tb = tb[tb < end - MERGE_TOL]
        grid = np.union1d(outs, tb)
        is_out = np.isin(grid, outs)
        # breakpoint intervals: between consecutive breakpoints (and the call's ends)
        edges = np.concatenate([[0.0], tb, [end]])
        lo = np.concatenate([[0.0], grid[:-1]])
        j = np.searchsorted(edges, 0.5 * (lo + grid), side="right") - 1
        sel = phi0 + 0.5 * (edges[j] + edges[j + 1])
        return grid, sel, is_out

    # --- the verbs ------------------------------------------------------------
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
        P = self.period_cycles
        # whole base periods per call; whole excitation periods when there are breakpoints,
        # so that every call of a run from a whole cycle sees the same grid (one integrator)
        per_call = max(1, self.chunk // m)
        if self.restarts and per_call >= P:
            per_call = (per_call // P) * P
        step = per_call * m
        while j < n_out:
            k = min(step, n_out - j)
            outs = np.arange(1, k + 1) / m
            phi0 = cycle0 + j / m
            grid, sel, is_out = self._call_grid(phi0, outs)
            F = self._integrator(tuple(grid.tolist()))
            args = {"x0": x, "p": np.concatenate([p, [phi0]])}
            if sel is not None:
                args["u"] = sel[None, :]
            try:
                xf = np.asarray(F(**args)["xf"]).reshape(nx, grid.size).T[is_out]
                st = F.stats()
                self.stats["calls"] += 1
                self.stats["rhs_evaluations"] += int(st.get("n_call_daeF", 0))
                self.stats["jacobian_evaluations"] += int(st.get("n_call_jacF", 0))
                self.stats["restarts"] += int(np.count_nonzero(np.diff(sel))) if sel is not None else 0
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
