"""Lagrange's equations of an assembly of bodies, couplings and loads, by CasADi AD.

The assembly (:class:`Assembly`) holds the acausal components of
:mod:`casgear.model.components`.  :func:`derive` builds, in CasADi SX,

* the kinetic energy ``T = sum m_j u_j'^2 / 2``,
* the potential ``V = sum k_c W(d_c)`` and the Rayleigh function
  ``D = sum c_c d_c'^2 / 2`` of the couplings,
* the virtual power of the loads ``P = sum (torque / r) u'``,

in generalized coordinates ``[q; w]`` (``q`` relative coordinates, ``w`` the
rigid-body coordinates), and from them, by automatic differentiation
(``hessian``, ``gradient``, ``jacobian``),

``mass_matrix = d2T/dQ'dQ'``,
``forcing = dP/dQ' - dV/dQ - dD/dQ' - (d/dQ(dT/dQ') Q' - dT/dQ)``

(sympy's ``LagrangesMethod`` words).

Removing the rigid modes
------------------------
The rigid modes are the null space ``R`` of the deflection map ``A``
(``d = A u - e``): moving along ``R`` deflects no coupling.  The body
coordinates are written ``u = S q + R w`` with ``q = C u`` the chosen relative
coordinates (``C R = 0``) and ``w = L u`` (``L = pinv(R)``, ``L R = I``).  The
``w`` are *cyclic*: ``V`` and ``D`` do not depend on ``w`` (``A R = 0``) and
``T`` depends only on velocities.  The ``w`` rows of Lagrange's equations
``M_wq q'' + M_ww w'' = Q_w`` give ``w'' = M_ww^-1 (Q_w - M_wq q'')``;
substituted into the ``q`` rows,

``(M_qq - M_qw M_ww^-1 M_wq) q'' = F_q - M_qw M_ww^-1 Q_w``.

The reduced mass matrix (the Schur complement) is constant, symmetric and
positive definite; ``Q_w`` is zero when the loads are in balance (e.g. a
gear train loaded in its gear ratio).  The reduced system has no zero
eigenvalue.  Energy of the reduced system: ``T = q'^T M_red q' / 2`` is the
kinetic energy with zero momentum ``p_w = M_wq q' + M_ww w'`` of the rigid
motion (with ``Q_w = 0``, ``p_w`` is a constant of motion; any other constant
adds a uniform rotation that does not interact with the meshes).

Two equivalent ways to form the coupling forces are offered
(``forces=``): ``"potential"`` differentiates ``V`` and ``D`` by AD
(``if_else`` differentiated piecewise); ``"constitutive"`` (the default,
cheaper code) uses ``dV/dd = k f(d)`` and ``dD/dd' = c d'`` of each coupling
with the kinematic Jacobians ``dd/dq`` by AD.  The tests check they agree.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

import casadi as ca
import numpy as np

from casgear.model.components import Body, Coupling, Ground, Load
from casgear.errors import InputError

__all__ = ["Assembly", "Equations", "derive", "null_space", "switching_hints", "DEAD_ZONE_LAWS"]

#: Backlash laws whose dead zone switches (non-smooth): their couplings are hinted to the detector.
DEAD_ZONE_LAWS = ("exact", "exact_if_else")


def null_space(A: np.ndarray, rtol: float = 1e-10) -> np.ndarray:
    """Orthonormal basis (columns) of the null space of ``A`` by SVD."""
    A = np.atleast_2d(np.asarray(A, dtype=float))
    n = A.shape[1]
    if A.shape[0] == 0:
        return np.eye(n)
    _, sv, vt = np.linalg.svd(A)
    tol = rtol * max(1.0, sv[0] if sv.size else 0.0)
    rank = int(np.sum(sv > tol))
    return vt[rank:].T.copy()


class Assembly:
    """Bodies, grounds, couplings and loads, validated together.

    Parameters
    ----------
    bodies : sequence of Body
        The moving bodies; their order is the order of the body coordinates.
    couplings : sequence of Coupling
    loads : sequence of Load
    grounds : sequence of Ground
    """

    def __init__(self, bodies: Sequence[Body], couplings: Sequence[Coupling],
                 loads: Sequence[Load] = (), grounds: Sequence[Ground] = ()):
        self.bodies = tuple(bodies)
        self.couplings = tuple(couplings)
        self.loads = tuple(loads)
        self.grounds = tuple(grounds)
        if not self.bodies:
            raise InputError("assembly: no bodies; give at least one Body")
        names = [b.name for b in self.bodies] + [g.name for g in self.grounds]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise InputError(f"assembly: body names {dup} used twice; names must be unique")
        cnames = [c.name for c in self.couplings]
        dup = sorted({n for n in cnames if cnames.count(n) > 1})
        if dup:
            raise InputError(f"assembly: coupling names {dup} used twice; names must be unique")
        free = {b.name for b in self.bodies}
        ground = {g.name for g in self.grounds}
        for c in self.couplings:
            for b in c.terms:
                if b not in free and b not in ground:
                    raise InputError(f"coupling {c.name!r}: unknown body {b!r}; bodies are: " + ", ".join(names))
            if all(b in ground or c.terms[b] == 0 for b in c.terms):
                raise InputError(f"coupling {c.name!r}: connects no moving body")
        for ld in self.loads:
            if ld.body not in free:
                raise InputError(f"load {ld.name!r}: body {ld.body!r} is not a moving body; moving bodies are: "
                                + ", ".join(sorted(free)))

    @property
    def body_names(self) -> tuple[str, ...]:
        return tuple(b.name for b in self.bodies)

    @property
    def masses(self) -> np.ndarray:
        """Line-of-action masses ``I / r^2 + carried_mass`` of the bodies."""
        return np.array([b.mass for b in self.bodies])

    def deflection_matrix(self) -> np.ndarray:
        """``A`` (n_couplings x n_bodies): ``d = A u - e``."""
        idx = {n: i for i, n in enumerate(self.body_names)}
        A = np.zeros((len(self.couplings), len(self.bodies)))
        for j, c in enumerate(self.couplings):
            for b, a in c.terms.items():
                if b in idx:
                    A[j, idx[b]] += float(a)
        return A

    def rigid_modes(self) -> np.ndarray:
        """Null space of the deflection map (columns, orthonormal)."""
        return null_space(self.deflection_matrix())


@dataclass
class Equations:
    """Lagrange's equations of an :class:`Assembly`, reduced by the rigid modes.

    Attributes
    ----------
    coordinates : tuple of str
        Names of the reduced generalized coordinates ``q``.
    q, qd : casadi.SX
        Their symbols and the symbols of their rates.
    w, wd : casadi.SX
        Symbols of the eliminated rigid coordinates (empty if none).
    mass_matrix_full : ndarray
        ``d2T/dQ'^2`` in ``Q = [q; w]`` (constant).
    forcing_full : casadi.SX
        Forcing in ``Q = [q; w]``.
    mass_matrix : ndarray
        Reduced (Schur-complement) mass matrix, constant.
    inverse_mass : ndarray
        Its inverse (the rhs applies it as a constant matrix).
    forcing : casadi.SX
        Reduced forcing ``F_q - M_qw M_ww^-1 Q_w``.
    C, S, R, L : ndarray
        ``q = C u``, ``w = L u``, ``u = S q + R w``.
    deflections, deflection_rates, forces : list of casadi.SX
        ``d_c``, ``d_c'`` and ``F_c = k f(d) + c d'`` of each coupling in
        terms of ``q``, ``qd`` (and whatever symbols the components use).
    T, V, D : casadi.SX
        Reduced kinetic energy ``q'^T M q' / 2``, potential, Rayleigh function.
    power_loads : casadi.SX
        Power of the loads in the reduced motion, ``Q_red(loads) . q'``.
    power_error : casadi.SX
        Power fed in by the transmission errors, ``-sum F_c e_c'``.
    power_dissipated : casadi.SX
        ``sum c d'^2 = 2 D``.
    body_velocities : casadi.SX
        ``u'`` of the bodies with zero rigid momentum.
    """

    coordinates: tuple[str, ...]
    q: Any
    qd: Any
    w: Any
    wd: Any
    mass_matrix_full: np.ndarray
    forcing_full: Any
    mass_matrix: np.ndarray
    inverse_mass: np.ndarray
    forcing: Any
    C: np.ndarray
    S: np.ndarray
    R: np.ndarray
    L: np.ndarray
    deflections: list
    deflection_rates: list
    forces: list
    T: Any
    V: Any
    D: Any
    power_loads: Any
    power_error: Any
    power_dissipated: Any
    body_velocities: Any
    body_names: tuple[str, ...] = ()
    coupling_names: tuple[str, ...] = ()
    force_map: np.ndarray | None = None
    load_map: np.ndarray | None = None
    load_multipliers: list = field(default_factory=list)
    meta: dict = field(default_factory=dict)

    @property
    def n_dof(self) -> int:
        return len(self.coordinates)

    def accelerations(self) -> Any:
        """``q'' = M_red^-1 forcing`` with ``M_red^-1`` a constant matrix.

        With constitutive forces the product is pre-multiplied numerically,
        ``q'' = B_F F + B_L m`` (``F`` the coupling forces, ``m`` the load
        multipliers), which skips zero and unit coefficients."""
        if self.force_map is None:
            return ca.mtimes(ca.DM(self.inverse_mass), self.forcing)
        Fv = ca.vertcat(*self.forces) if self.forces else ca.SX(0, 1)
        Mv = ca.vertcat(*self.load_multipliers) if self.load_multipliers else ca.SX(0, 1)
        out = []
        for i in range(self.n_dof):
            e = _lin(self.force_map[i], Fv, ca.SX(0))
            e = _lin(self.load_map[i], Mv, e) if self.load_multipliers else e
            out.append(e)
        return ca.vertcat(*out)

    def first_order(self) -> tuple[Any, Any]:
        """``(x, x')`` with ``x = [q; q']``."""
        return ca.vertcat(self.q, self.qd), ca.vertcat(self.qd, self.accelerations())

    def linearize(self, subs: Sequence[tuple[Any, Any]] = ()) -> tuple[np.ndarray, np.ndarray]:
        """Stiffness and damping matrices ``K = -dF/dq``, ``C = -dF/dq'`` at
        ``q = q' = 0`` (exact when the couplings are linear).  Every other
        symbol in the forcing must be substituted by ``subs``, a sequence of
        ``(symbol, value)`` pairs."""
        K = -ca.jacobian(self.forcing, self.q)
        Cd = -ca.jacobian(self.forcing, self.qd)
        z = ca.DM.zeros(self.n_dof)
        syms = [self.q, self.qd]
        vals = [z, z]
        for sym, v in subs:
            syms.append(sym)
            vals.append(ca.DM(v))
        out = []
        for expr in (K, Cd):
            e = ca.substitute([expr], syms, vals)[0]
            if not e.is_constant():
                raise InputError("linearize: the forcing depends on symbols that were not substituted: "
                                + ", ".join(str(v) for v in ca.symvar(e)))
            out.append(np.array(ca.evalf(e)))
        return out[0], out[1]


def _clean(B: np.ndarray, rtol: float = 1e-13) -> np.ndarray:
    """Round entries that are zero up to round-off to exact zeros."""
    B = np.array(B, dtype=float)
    B[np.abs(B) < rtol * max(1.0, np.abs(B).max(initial=0.0))] = 0.0
    return B


def _lin(coeffs, vec, start):
    """``start + sum c_i vec_i`` skipping zeros, with +-1 as add/subtract."""
    e = start
    for i, c in enumerate(np.asarray(coeffs, dtype=float).ravel()):
        if c == 0.0:
            continue
        v = vec[i]
        if c == 1.0:
            e = v if (isinstance(e, ca.SX) and e.is_zero()) else e + v
        elif c == -1.0:
            e = -v if (isinstance(e, ca.SX) and e.is_zero()) else e - v
        else:
            e = c * v if (isinstance(e, ca.SX) and e.is_zero()) else e + c * v
    return e


def _as_sx(v):
    return v if isinstance(v, (ca.SX, ca.MX)) else ca.SX(v)


def derive(assembly: Assembly, *, relative: tuple[Sequence[str], np.ndarray] | None = None,
           rigid: np.ndarray | None = None, forces: str = "constitutive", rtol: float = 1e-10) -> Equations:
    """Derive the reduced equations of motion ``M q'' = forcing``.

    Parameters
    ----------
    assembly : Assembly
    relative : (names, C), optional
        The relative coordinates ``q = C u`` (C shape ``(n - r, n)``, body
        order of the assembly, ``C R = 0``).  Default: a maximal set of
        independent coupling deflections (named after the couplings), or the
        body coordinates themselves when there is no rigid mode.
    rigid : ndarray (n, r), optional
        Rigid modes (columns).  Default: the null space of the deflection map.
        Given modes must not deflect any coupling.
    forces : {"constitutive", "potential"}
        How the coupling forces enter (see the module notes; same result).
    rtol : float
        Relative tolerance of the rank decisions.

    Returns
    -------
    Equations

    Raises
    ------
    InputError
        Inconsistent coordinates, rigid modes that deflect a coupling,
        masses that are not constant.
    """
    if forces not in ("constitutive", "potential"):
        raise InputError(f"derive: forces = {forces!r}: must be 'constitutive' or 'potential'")
    A = assembly.deflection_matrix()
    n = A.shape[1]
    R = assembly.rigid_modes() if rigid is None else np.atleast_2d(np.asarray(rigid, dtype=float))
    if R.shape[0] != n and R.size:
        raise InputError(f"derive: rigid has shape {R.shape}, expected ({n}, r)")
    R = R.reshape(n, -1)
    r = R.shape[1]
    scale = max(1.0, np.abs(A).max(initial=0.0))
    if r and np.abs(A @ R).max() > 1e-9 * scale * max(1.0, np.abs(R).max()):
        raise InputError("derive: a given rigid mode deflects a coupling (A R != 0); rigid modes must be "
                        "motions that strain nothing")
    if r and np.linalg.matrix_rank(R, tol=rtol * max(1.0, np.abs(R).max())) < r:
        raise InputError("derive: the given rigid modes are linearly dependent")
    nq = n - r
    if relative is None:
        if r == 0:
            names, C = assembly.body_names, np.eye(n)
        else:
            rows, names_l = [], []
            for j, c in enumerate(assembly.couplings):
                trial = np.array(rows + [A[j]])
                if np.linalg.matrix_rank(trial, tol=rtol * scale) == len(rows) + 1:
                    rows.append(A[j])
                    names_l.append(c.name)
                if len(rows) == nq:
                    break
            names, C = tuple(names_l), np.array(rows).reshape(len(rows), n)
    else:
        names, C = tuple(relative[0]), np.atleast_2d(np.asarray(relative[1], dtype=float))
    if C.shape != (nq, n):
        raise InputError(f"derive: relative coordinates have shape {C.shape}, need ({nq}, {n}) "
                        f"({n} bodies, {r} rigid modes)")
    if len(names) != nq:
        raise InputError(f"derive: {len(names)} names for {nq} relative coordinates")
    if r and np.abs(C @ R).max() > 1e-9 * max(1.0, np.abs(C).max()) * max(1.0, np.abs(R).max()):
        raise InputError("derive: the relative coordinates change along a rigid mode (C R != 0)")
    L = np.linalg.pinv(R) if r else np.zeros((0, n))
    Tmat = np.vstack([C, L])
    if np.linalg.matrix_rank(Tmat, tol=rtol) < n:
        raise InputError("derive: relative and rigid coordinates do not span the body coordinates")
    P = np.linalg.inv(Tmat)
    P[np.abs(P) < 1e-14 * np.abs(P).max()] = 0.0  # exact zeros keep the expressions sparse
    S, R = P[:, :nq], P[:, nq:]
    # deflections in q: A u = (A S) q + (A R) w with A R = 0 (checked above)
    AS = A @ S
    AS[np.abs(AS) < 1e-13 * max(1.0, np.abs(AS).max(initial=0.0))] = 0.0
    near = np.abs(AS - np.round(AS)) < 1e-12
    AS[near] = np.round(AS[near])  # exact +-1 become add/subtract in the code

    q = ca.SX.sym("q", nq)
    qd = ca.SX.sym("qd", nq)
    w = ca.SX.sym("w", r)
    wd = ca.SX.sym("wd", r)
    Q = ca.vertcat(q, w)
    Qd = ca.vertcat(qd, wd)
    u = ca.mtimes(ca.DM(S), q) + ca.mtimes(ca.DM(R), w)
    ud = ca.mtimes(ca.DM(S), qd) + ca.mtimes(ca.DM(R), wd)
    m = assembly.masses
    T = 0.5 * ca.sum1(ca.DM(m) * ud * ud)

    idx = {b: i for i, b in enumerate(assembly.body_names)}
    defl, rates, Fs, Vs, Ds, Pe = [], [], [], [], [], []
    for j, c in enumerate(assembly.couplings):
        d = -_as_sx(c.error)
        dd = -_as_sx(c.error_rate)
        d = _lin(AS[j], q, d)
        dd = _lin(AS[j], qd, dd)
        k = _as_sx(c.stiffness)
        cc = _as_sx(c.damping)
        F = k * c.force_law(d) + cc * dd
        defl.append(d)
        rates.append(dd)
        Fs.append(F)
        Vs.append(k * c.potential_law(d))
        Ds.append(0.5 * cc * dd * dd)
        Pe.append(-F * _as_sx(c.error_rate))
    V = ca.sum1(ca.vertcat(*Vs)) if Vs else ca.SX(0)
    D = ca.sum1(ca.vertcat(*Ds)) if Ds else ca.SX(0)
    Pl = ca.SX(0)
    for ld in assembly.loads:
        b = assembly.bodies[idx[ld.body]]
        Pl = Pl + _as_sx(ld.multiplier) * _as_sx(ld.torque) / b.radius * ud[idx[ld.body]]

    # --- Lagrange by AD ---------------------------------------------------
    M_sx = ca.hessian(T, Qd)[0]
    if ca.depends_on(M_sx, ca.vertcat(Q, Qd)) or not M_sx.is_constant():
        raise InputError("derive: the mass matrix is not constant; give numeric inertias and radii")
    M = np.array(ca.evalf(M_sx))
    dTdQd = ca.gradient(T, Qd)
    gyro = ca.mtimes(ca.jacobian(dTdQd, Q), Qd) - ca.gradient(T, Q)
    Q_loads = ca.gradient(Pl, Qd)
    if forces == "potential":
        F_el = -ca.gradient(V, Q) - ca.gradient(D, Qd)
    else:
        F_el = ca.SX.zeros(nq + r)
        for d, F in zip(defl, Fs):
            F_el = F_el - F * ca.gradient(d, Q)
    forcing_full = Q_loads + F_el - gyro

    # --- eliminate the cyclic coordinates ----------------------------------
    if r:
        Fq, Fw = forcing_full[:nq], forcing_full[nq:]
        # by construction d and d' contain no w, w': this check guards the derivation
        if ca.depends_on(forcing_full, ca.vertcat(w, wd)):
            raise InputError("derive: the rigid coordinates are not cyclic (forcing depends on w or w')")
        Mqq, Mqw, Mww = M[:nq, :nq], M[:nq, nq:], M[nq:, nq:]
        G = Mqw @ np.linalg.inv(Mww)
        M_red = Mqq - G @ Mqw.T
        forcing = Fq - ca.mtimes(ca.DM(G), Fw)
        Ql_red = Q_loads[:nq] - ca.mtimes(ca.DM(G), Q_loads[nq:])
        wd_zero_momentum = -np.linalg.solve(Mww, Mqw.T)  # w' = this @ q' for p_w = 0
        ud_red = ca.substitute(ud, wd, ca.mtimes(ca.DM(wd_zero_momentum), qd))
        zero = ca.SX.zeros(r)
        defl = [ca.substitute(x, w, zero) for x in defl]
        rates = [ca.substitute(x, wd, zero) for x in rates]
        Fs = [ca.substitute(ca.substitute(x, w, zero), wd, zero) for x in Fs]
        V = ca.substitute(V, w, zero)
        D = ca.substitute(D, wd, zero)
        Pe = [ca.substitute(ca.substitute(x, w, zero), wd, zero) for x in Pe]
    else:
        M_red, forcing, Ql_red, ud_red = M, forcing_full, Q_loads, ud
    M_red = 0.5 * (M_red + M_red.T)
    ev = np.linalg.eigvalsh(M_red)
    if ev.min() <= 1e-12 * ev.max():
        raise InputError("derive: the reduced mass matrix is singular; every moving body needs a mass > 0")
    Minv = np.linalg.inv(M_red)
    Minv = 0.5 * (Minv + Minv.T)
    # Factored accelerations for cheap code: q'' = B_F F + B_L m with numeric
    # B_F = M_red^-1 (generalized force of a unit coupling force, reduced) and
    # B_L the same for each group of loads sharing a multiplier m.
    force_map = load_map = None
    load_mult: list = []
    if forces == "constitutive" and ca.SX(gyro).is_zero():
        Jd = ca.jacobian(ca.vertcat(*defl), Q) if defl else ca.SX(0, nq + r)
        if Jd.is_constant():
            Jd = np.array(ca.evalf(Jd)).reshape(len(defl), nq + r)
            GF = -Jd.T
            cols, ok = [], True
            for ld in assembly.loads:
                b = assembly.bodies[idx[ld.body]]
                vec = ca.jacobian(_as_sx(ld.torque) / b.radius * ud[idx[ld.body]], Qd)
                if not vec.is_constant():
                    ok = False
                    break
                vec = np.array(ca.evalf(vec)).ravel()
                mult = _as_sx(ld.multiplier)
                for g, (mg, vg) in enumerate(load_mult):
                    if ca.is_equal(mg, mult, 8):
                        load_mult[g] = (mg, vg + vec)
                        break
                else:
                    load_mult.append((mult, vec))
            if ok:
                GL = np.array([v for _, v in load_mult]).T.reshape(nq + r, len(load_mult))
                if r:
                    GF = GF[:nq] - G @ GF[nq:]
                    GL = GL[:nq] - G @ GL[nq:]
                force_map, load_map = _clean(Minv @ GF), _clean(Minv @ GL)
                load_mult = [m_ for m_, _ in load_mult]
    T_red = 0.5 * ca.dot(qd, ca.mtimes(ca.DM(M_red), qd))
    P_l = ca.dot(Ql_red, qd)
    P_e = ca.sum1(ca.vertcat(*Pe)) if Pe else ca.SX(0)
    P_d = 2 * D
    return Equations(
        coordinates=tuple(names), q=q, qd=qd, w=w, wd=wd,
        mass_matrix_full=M, forcing_full=forcing_full,
        mass_matrix=M_red, inverse_mass=Minv, forcing=forcing,
        C=C, S=S, R=R, L=L,
        deflections=defl, deflection_rates=rates, forces=Fs,
        T=T_red, V=V, D=D, power_loads=P_l, power_error=P_e, power_dissipated=P_d,
        body_velocities=ud_red, body_names=assembly.body_names,
        force_map=force_map, load_map=load_map, load_multipliers=list(load_mult) if force_map is not None else [],
        coupling_names=tuple(c.name for c in assembly.couplings),
        meta={"forces": forces, "n_rigid": r},
    )


def switching_hints(assembly: Assembly, equations: Equations, *, tau, p, s, name: str = "model"):
    """Names for the dead zones of an assembly's rhs (a hint for the detector).

    The switching surfaces themselves are found in the rhs's CasADi graph
    (:func:`casgear.model.switching.detect`); this only tells the detector
    which deflection is which coupling, so that a gearbox's dead zones are
    named after its meshes (``sp1``, ...).  Every coupling with an exact dead
    zone (:data:`DEAD_ZONE_LAWS`) is hinted with its deflection
    ``equations.deflections[j]``.

    Parameters
    ----------
    assembly : Assembly
    equations : Equations
        ``derive(assembly, ...)``: the equations the rhs was built from.
    tau, p, s : CasADi SX symbols
        The rhs's inputs (time, parameters, excitation); the state is
        ``[q; q']`` of ``equations``.
    name : str
        Prefix of the CasADi function name.

    Returns
    -------
    casgear.model.switching.SwitchingHints or None
        None when no coupling has an exact dead zone.

    Raises
    ------
    InputError
        A backlash that depends on anything but the parameters ``p``.
    """
    from casgear.model.switching import SwitchingHints

    idx = [j for j, c in enumerate(assembly.couplings) if c.law in DEAD_ZONE_LAWS]
    if not idx:
        return None
    x, _ = equations.first_order()
    b = ca.vertcat(*[_as_sx(assembly.couplings[j].backlash) for j in idx])
    if ca.depends_on(b, ca.vertcat(tau, x, s)):
        raise InputError("switching_hints: a backlash depends on time, state or excitation; it must be a "
                         "function of the parameters only")
    args, argn = [tau, x, p, s], ["tau", "x", "p", "s"]
    return SwitchingHints(
        names=tuple(assembly.couplings[j].name for j in idx),
        deflection=ca.Function(f"{name}_deflection_hint", args,
                               [ca.vertcat(*[equations.deflections[j] for j in idx])], argn, ["d"]))
