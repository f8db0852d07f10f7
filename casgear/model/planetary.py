"""The planetary gear set: N equally spaced planets, ring fixed, carrier in, sun out.

Pure torsional model of DESIGN.md ("Dynamic model"), assembled from the
acausal components and derived by :func:`casgear.model.lagrange.derive`.

Coordinates (line of action, DESIGN.md)
---------------------------------------
``u_s = r_bs theta_s``, ``u_p_i = r_bp theta_p_i`` (the planet's absolute
rotation, in the sense a rigid rotation of the train with the ring fixed
increases it: planets counter-rotate to the sun), ``u_c = r_c theta_c``.
With ``c_sp = cos(alpha_sp)``, ``c_rp = cos(alpha_rp)`` the operating
pressure angles (``r_c c_sp = r_bs + r_bp``, ``r_c c_rp = r_br - r_bp``;
both equal ``cos(alpha)`` for unshifted gears) the mesh deflections are

``d_sp_i = u_s - u_p_i - c_sp u_c - e_sp_i``,
``d_rp_i = u_p_i - c_rp u_c - e_rp_i``.

The rigid rotation ``R = (c_sp + c_rp, c_rp, ..., c_rp, 1)`` (sun, planets,
carrier) strains no mesh.  Generalized coordinates (``N + 1``):

``y_i = u_p_i - c_rp u_c``   planet i relative to the carrier along the ring
                             mesh (= ``d_rp_i + e_rp_i``),
``z = u_s - (c_sp + c_rp) u_c``  sun relative to the rigidly rotating train,

so that ``d_sp_i = z - y_i - e_sp_i`` and ``d_rp_i = y_i - e_rp_i``.  The
carrier coordinate is the cyclic one and is eliminated
(:mod:`casgear.model.lagrange`).

Signs: the train turns in the negative sense of ``u``: the input torque acts
on the carrier as ``-T_c`` and the output load on the sun as ``+T_s``, so
that the loaded (drive) flanks have positive deflections ``d > b``, like the
paper's dynamic transmission error.  Nothing else depends on the direction
of rotation (the mesh phase ``phi`` advances with time either way).

Dimensionless form
------------------
``tau = w_n t``, ``w_n = sqrt(k_ref / m_e)``, ``m_e = m_s m_p / (m_s + m_p)``
with ``m_s = I_s / r_bs^2``, ``m_p = I_p / r_bp^2``; lengths over
``b_c``; masses over ``m_e``; stiffness over ``k_ref`` (the healthy mean
sun-planet stiffness); forces over ``k_ref b_c``; ``Omega = w_m / w_n``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

import casadi as ca
import numpy as np

from casgear.model.components import Body, Coupling, Ground, Load, contact_state
from casgear.model.lagrange import Assembly, Equations, derive, switching_hints
from casgear.errors import InputError, SpecError
from casgear.model.system import SNAP, Excitation, System, chebyshev_casadi, wrap_phase
from casgear.spec import ModelSpec

__all__ = [
    "PARAMS",
    "PARAM_BOUNDS",
    "OMEGA_MAX",
    "BACKLASH_MAX",
    "AnalyticTVMS",
    "default_tvms",
    "PlanetaryExcitation",
    "PlanetaryGeometry",
    "PlanetaryModel",
    "LinearModel",
    "planetary_geometry",
    "planetary_model",
    "build_planetary",
    "linear_model",
]

#: Symbolic parameters of the planetary System, with units and meaning.
PARAMS: dict[str, tuple[str, str]] = {
    "omega": ("-", "mesh frequency over the natural frequency, Omega = w_m / w_n"),
    "backlash": ("-", "backlash half-width b = b_real / b_c (every mesh)"),
    "zeta_sp": ("-", "damping ratio of the sun-planet meshes"),
    "zeta_rp": ("-", "damping ratio of the ring-planet meshes"),
    "ste": ("-", "STE amplitude over b_c of the mesh type with the larger amplitude; "
                 "the other type keeps its ratio from the model file"),
    "load": ("-", "torque multiplier, 1 = the model's input torque (T_c and T_s = T_c z_s/(z_s+z_r))"),
    "k_mean_sp": ("-", "mean sun-planet stiffness over k_ref (enters the damping only)"),
    "k_mean_rp": ("-", "mean ring-planet stiffness over k_ref (enters the damping only)"),
}

#: Highest mesh frequency the model accepts, over ``w_n`` (``PARAM_BOUNDS["omega"]``).
#: The lumped torsional model (rigid teeth bodies, the TVMS and STE as the only
#: excitation, no tooth or rim modes) describes a gearbox up to a few times its
#: highest natural frequency: 1.53 ``w_n`` for the default model (``casgear
#: modes``), whose ``w_n`` is 9.66 kHz, so Omega = 100 is a 1 MHz mesh frequency,
#: 65 times the highest mode.  Far above it the response is the static
#: deflection filtered to nothing and the period ``2 pi / Omega`` underflows the
#: RK4 step; it is the same bound as the model file's ``dynamics.omega``.
OMEGA_MAX = 100.0

#: Largest dimensionless backlash (``b / b_c``): the model file's ``dynamics.backlash`` bound.
BACKLASH_MAX = 1e4

#: Allowed parameter ranges (inclusive); ``System.p`` rejects values outside.
PARAM_BOUNDS: dict[str, tuple[float, float]] = {
    "omega": (1e-9, OMEGA_MAX), "backlash": (0.0, BACKLASH_MAX), "zeta_sp": (0.0, np.inf), "zeta_rp": (0.0, np.inf),
    "ste": (0.0, np.inf), "load": (0.0, np.inf), "k_mean_sp": (1e-9, np.inf), "k_mean_rp": (1e-9, np.inf),
}


# ---------------------------------------------------------------------------
# stiffness input
# ---------------------------------------------------------------------------

class AnalyticTVMS:
    """A picklable stand-in for :class:`casgear.gears.stiffness.PlanetaryTVMS`
    with constant or cosine mesh stiffness (same attribute names).

    ``k_sun_planet(i, phi) = mean_sp (1 + amp_sp cos(2 pi (phi + phase_sun_planet[i])))``
    and likewise for the ring; constant stiffness (``amp = 0``) gives the exact
    linear model.

    Parameters
    ----------
    n_planets : int
    mean_sun_planet, mean_ring_planet : float
        Mean stiffness (N/m), > 0.
    amp_sun_planet, amp_ring_planet : float
        Relative cosine amplitude, ``0 <= amp < 1``.
    phase_sun_planet, phase_ring_planet : sequence of float, optional
        Mesh phase of each planet (cycles); default 0.
    k_ref : float, optional
        Reference stiffness (N/m); default ``mean_sun_planet``.
    period_cycles : int
        Declared period in mesh cycles (1 unless testing).
    """

    def __init__(self, n_planets: int, mean_sun_planet: float, mean_ring_planet: float, *,
                 amp_sun_planet: float = 0.0, amp_ring_planet: float = 0.0,
                 phase_sun_planet: Sequence[float] | None = None,
                 phase_ring_planet: Sequence[float] | None = None,
                 k_ref: float | None = None, period_cycles: int = 1):
        for what, v in (("mean_sun_planet", mean_sun_planet), ("mean_ring_planet", mean_ring_planet)):
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise InputError(f"AnalyticTVMS {what} = {v!r} (N/m): must be a number > 0")
        for what, v in (("amp_sun_planet", amp_sun_planet), ("amp_ring_planet", amp_ring_planet)):
            if not 0 <= v < 1:
                raise InputError(f"AnalyticTVMS {what} = {v!r} (-): must be >= 0 and < 1 (stiffness stays > 0)")
        self.n_planets = int(n_planets)
        self.mean_sun_planet = float(mean_sun_planet)
        self.mean_ring_planet = float(mean_ring_planet)
        self.amp_sun_planet = float(amp_sun_planet)
        self.amp_ring_planet = float(amp_ring_planet)
        self.phase_sun_planet = np.zeros(n_planets) if phase_sun_planet is None else np.asarray(phase_sun_planet, float)
        self.phase_ring_planet = np.zeros(n_planets) if phase_ring_planet is None else np.asarray(phase_ring_planet, float)
        self.k_ref = float(mean_sun_planet if k_ref is None else k_ref)
        self.period_cycles = int(period_cycles)

    def k_sun_planet(self, i: int, phi) -> np.ndarray:
        phi = np.asarray(phi, dtype=float)
        return self.mean_sun_planet * (1 + self.amp_sun_planet * np.cos(2 * np.pi * (phi + self.phase_sun_planet[i])))

    def k_ring_planet(self, i: int, phi) -> np.ndarray:
        phi = np.asarray(phi, dtype=float)
        return self.mean_ring_planet * (1 + self.amp_ring_planet * np.cos(2 * np.pi * (phi + self.phase_ring_planet[i])))

    def k_casadi(self, kind: str, i: int, phi, at=None):
        """Mesh ``kind`` of planet ``i`` (N/m) as CasADi SX of the phase
        ``phi`` (cycles): the same cosine, smooth everywhere (``at`` unused)."""
        mean, amp, ph = ((self.mean_sun_planet, self.amp_sun_planet, self.phase_sun_planet[i]) if kind == "sun_planet"
                         else (self.mean_ring_planet, self.amp_ring_planet, self.phase_ring_planet[i]))
        return mean * (1 + amp * ca.cos(2 * np.pi * (phi + float(ph))))


def default_tvms(spec: ModelSpec):
    """The potential-energy-method TVMS of a spec
    (``casgear.gears.stiffness.planetary_tvms``)."""
    try:
        from casgear.gears.stiffness import planetary_tvms
    except ImportError as exc:  # pragma: no cover - only while the stiffness layer is missing
        raise InputError(f"mesh stiffness: casgear.gears.stiffness is not available ({exc}); "
                        "pass tvms=AnalyticTVMS(...)") from None
    return planetary_tvms(spec)


#: What a stiffness provider must offer (PlanetaryTVMS, AnalyticTVMS or alike).
_TVMS_ATTRS = ("n_planets", "k_ref", "mean_sun_planet", "mean_ring_planet", "period_cycles", "k_sun_planet",
               "k_ring_planet", "phase_sun_planet", "phase_ring_planet")


def _check_tvms(tvms, n: int) -> None:
    missing = [a for a in _TVMS_ATTRS if not hasattr(tvms, a)]
    if missing:
        raise InputError(f"tvms = {tvms!r:.60}: not a mesh-stiffness provider (no {', '.join(missing[:3])}); "
                         "pass casgear.gears.planetary_tvms(spec), an AnalyticTVMS(...) or None (the PEM TVMS)")
    if int(tvms.n_planets) != n:
        raise InputError(f"tvms.n_planets = {tvms.n_planets}: the model has planets.count = {n}")
    for what in ("k_ref", "mean_sun_planet", "mean_ring_planet"):
        v = float(getattr(tvms, what))
        if not (math.isfinite(v) and v > 0):
            raise InputError(f"mesh stiffness {what} = {v!r} (N/m): must be > 0")
    if int(tvms.period_cycles) < 1:
        raise InputError(f"mesh stiffness period_cycles = {tvms.period_cycles!r}: must be an integer >= 1")
    phi = np.linspace(0, int(tvms.period_cycles), 64 * int(tvms.period_cycles), endpoint=False)
    for i in range(n):
        for kind, fn in (("sun_planet", tvms.k_sun_planet), ("ring_planet", tvms.k_ring_planet)):
            k = np.asarray(fn(i, phi), dtype=float)
            if not np.all(np.isfinite(k)) or k.min() < 0 or k.max() <= 0:
                raise InputError(f"mesh stiffness {kind} of planet {i + 1}: values in [{k.min():g}, {k.max():g}] N/m; "
                                "must be finite, >= 0 and not all zero")


class PlanetaryExcitation:
    """Picklable ``evaluate(phi)`` of the planetary excitation signals.

    Rows (N planets): ``k_sp1..N``, ``k_rp1..N`` (stiffness over ``k_ref``),
    ``sin_sp1..N``, ``cos_sp1..N``, ``sin_rp1..N``, ``cos_rp1..N`` of the STE
    phase ``theta_j(phi) = 2 pi (phi + gamma_j) + phi_0``, ``gamma_j`` the
    mesh phase of mesh j (cycles, the same as in its stiffness) and
    ``phi_0`` the STE phase of the model file.

    ``ste_phasing = "common"`` sets every ``gamma_j = 0`` for the STE only
    (the literal "phase 0 both meshes" reading); the stiffness keeps its
    mesh phases.  The default ``"mesh"`` lets the STE of each tooth pair
    follow its own mesh, as its stiffness does.  The choice matters: for the
    default 18/18/54 set the ring-planet phase is 0.5 cycle, so with
    ``"mesh"`` the two STEs of a planet push the sun in antiphase and partly
    cancel (docs/model.md, "STE phasing").
    """

    def __init__(self, tvms, ste_phase_rad: float = 0.0, ste_phasing: str = "mesh"):
        if ste_phasing not in ("mesh", "common"):
            raise SpecError(f"mesh.ste_phasing = {ste_phasing!r} (-): must be 'mesh' or 'common'")
        self.tvms = tvms
        self.n = int(tvms.n_planets)
        self.k_ref = float(tvms.k_ref)
        self.ste_phase = float(ste_phase_rad)
        self.ste_phasing = ste_phasing
        self.gamma_sp = np.asarray(tvms.phase_sun_planet, dtype=float).reshape(self.n)
        self.gamma_rp = np.asarray(tvms.phase_ring_planet, dtype=float).reshape(self.n)
        if ste_phasing == "common":
            self.gamma_sp = np.zeros(self.n)
            self.gamma_rp = np.zeros(self.n)

    def names(self) -> tuple[str, ...]:
        r = range(1, self.n + 1)
        return tuple([f"k_sp{i}" for i in r] + [f"k_rp{i}" for i in r] + [f"sin_sp{i}" for i in r]
                     + [f"cos_sp{i}" for i in r] + [f"sin_rp{i}" for i in r] + [f"cos_rp{i}" for i in r])

    def breakpoints(self) -> np.ndarray | None:
        """Jump phases of the stiffness signals (cycles, in ``[0, period_cycles)``):
        ``tvms.jump_phases()`` when the stiffness provider has it (the PEM
        :class:`~casgear.gears.stiffness.PlanetaryTVMS`), else ``None``
        (smooth, e.g. :class:`AnalyticTVMS`).  The STE signals are smooth."""
        fn = getattr(self.tvms, "jump_phases", None)
        return np.asarray(fn(), dtype=float) if callable(fn) else None

    def __call__(self, phi: np.ndarray) -> np.ndarray:
        phi = np.atleast_1d(np.asarray(phi, dtype=float))
        n = self.n
        out = np.empty((6 * n, phi.size))
        for i in range(n):
            out[i] = np.asarray(self.tvms.k_sun_planet(i, phi), dtype=float) / self.k_ref
            out[n + i] = np.asarray(self.tvms.k_ring_planet(i, phi), dtype=float) / self.k_ref
            a = 2 * np.pi * (phi + self.gamma_sp[i]) + self.ste_phase
            out[2 * n + i], out[3 * n + i] = np.sin(a), np.cos(a)
            a = 2 * np.pi * (phi + self.gamma_rp[i]) + self.ste_phase
            out[4 * n + i], out[5 * n + i] = np.sin(a), np.cos(a)
        return out

    def casadi(self, phi, at=None):
        """The signals as CasADi SX ``(6N, 1)`` of the symbolic phase ``phi``
        (cycles; see :meth:`casgear.model.system.Excitation.function`).

        PEM stiffness (:class:`~casgear.gears.stiffness.PlanetaryTVMS`): every
        mesh is the sum of its pairs' curves, each a truncated Chebyshev
        series of the PEM per smooth segment, evaluated by Clenshaw's
        recurrence (:meth:`~casgear.gears.stiffness.PlanetaryTVMS.chebyshev_data`):
        degree ~30, about 120 flops per pair.  A pair ``u = u0 + m`` of mesh
        phase ``gamma`` has ``u0 = phi + gamma - floor(phi + gamma)`` and adds
        its series while ``0 <= u < contact ratio`` (half-open: right-continuous
        at contact changes).  The chipped pair is a distinct curve in its own
        cycles of the fault period: while it is at ``u = (phi - start) mod
        modulus`` inside a piece of its curve, the difference
        ``chipped(u) - healthy(u)`` (one more series) is added.  ``at`` takes
        every floor and comparison (module docstring of ``system``).

        The series agree with the PEM values the splines of ``sample``
        interpolate to ~1e-14 of the pair maximum; ``sample`` itself (cubic
        splines) is off the PEM by up to ~1e-9 of it, so that is the
        difference between the two paths (docs/stiffness.md).

        Raises
        ------
        NotImplementedError
            A stiffness provider with neither ``chebyshev_data()`` nor
            ``k_casadi()``.
        """
        n = self.n
        tv = self.tvms
        P = float(tv.period_cycles)
        A, Phi = wrap_phase(phi, at, P)
        if hasattr(tv, "chebyshev_data"):
            k = [_pem_mesh_casadi(d, A, Phi) for d in tv.chebyshev_data()]
        elif hasattr(tv, "k_casadi"):
            k = [tv.k_casadi(kind, i, Phi, A) for kind in ("sun_planet", "ring_planet") for i in range(n)]
        else:
            raise NotImplementedError(f"{type(tv).__name__} has no symbolic form (chebyshev_data or k_casadi)")
        rows = [kj / self.k_ref for kj in k]
        sins = {"sp": [], "rp": []}
        coss = {"sp": [], "rp": []}
        for i in range(n):
            # the same arithmetic as __call__ (raw phi: the STE is smooth and 1-periodic)
            for key, g in (("sp", self.gamma_sp[i]), ("rp", self.gamma_rp[i])):
                a = (2 * np.pi) * (phi + float(g)) + self.ste_phase
                sins[key].append(ca.sin(a))
                coss[key].append(ca.cos(a))
        return ca.vertcat(*rows, *sins["sp"], *coss["sp"], *sins["rp"], *coss["rp"])


def _pieces_casadi(pieces, u, ua):
    """``sum`` over pieces ``(lo, hi, a, b, c)`` of ``[lo <= ua < hi] * series(u)``."""
    out = ca.SX(0)
    for lo, hi, a, b, c in pieces:
        t = u * (2.0 / (b - a)) - (a + b) / (b - a)
        val = chebyshev_casadi(t, c)
        # SNAP: a selector within rounding below an edge is on it (right-continuous at the
        # float breakpoints whatever their last bit)
        cond = ua < hi - SNAP if lo <= 0.0 else ca.logic_and(ua >= lo - SNAP, ua < hi - SNAP)
        out = out + ca.if_else(cond, val, 0)
    return out


def _pem_mesh_casadi(d: Mapping[str, Any], A, Phi):
    """One mesh of :meth:`PlanetaryTVMS.chebyshev_data` as SX (N/m): ``A`` the
    wrapped selector phase, ``Phi`` the phase the series are evaluated at."""
    phase = d["phase"]
    va = A + phase
    f = ca.floor(va + SNAP)
    u0a = va - f            # in [0, 1): position of the youngest pair (selector)
    u0 = (Phi + phase) - f  # the same, continuous in Phi
    hi = max(p[1] for p in d["pair"])
    k = ca.SX(0)
    for m in range(d["pairs"]):
        if m >= hi:  # u0 + m >= m >= the contact ratio: never in contact
            break
        k = k + _pieces_casadi(d["pair"], u0 + m, u0a + m)
    chip = d["chip"]
    if chip is not None and chip["pieces"]:
        mod = float(chip["modulus"])
        da = A - chip["start"]
        nc = ca.floor((da + SNAP) / mod)
        uca = da - mod * nc
        uc = (Phi - chip["start"]) - mod * nc
        k = k + _pieces_casadi(chip["pieces"], uc, uca)
    return k


# ---------------------------------------------------------------------------
# geometry and body data
# ---------------------------------------------------------------------------

@dataclass(frozen=True)
class PlanetaryGeometry:
    """Radii and masses the dynamic model needs (SI).

    Attributes
    ----------
    n_planets, z_s, z_p, z_r : int
    r_bs, r_bp, r_br : float
        Base radii (m).
    r_c : float
        Carrier radius, the operating centre distance (m).
    alpha_sp, alpha_rp : float
        Operating pressure angles of the two meshes (rad);
        ``r_c cos(alpha_sp) = r_bs + r_bp``, ``r_c cos(alpha_rp) = r_br - r_bp``.
    I_s, I_p, I_c, m_p : float
        Inertias (kg m^2) and the planet mass (kg).
    m_s_eq, m_p_eq : float
        Line-of-action masses ``I_s / r_bs^2``, ``I_p / r_bp^2`` (kg).
    m_c_eq : float
        Carrier line-of-action mass ``I_c / r_c^2 + N m_p`` (kg).
    T_c, T_s : float
        Input torque on the carrier and load on the sun (N m).
    """

    n_planets: int
    z_s: int
    z_p: int
    z_r: int
    r_bs: float
    r_bp: float
    r_br: float
    r_c: float
    alpha_sp: float
    alpha_rp: float
    I_s: float
    I_p: float
    I_c: float
    m_p: float
    T_c: float
    T_s: float

    @property
    def m_s_eq(self) -> float:
        return self.I_s / self.r_bs ** 2

    @property
    def m_p_eq(self) -> float:
        return self.I_p / self.r_bp ** 2

    @property
    def m_c_eq(self) -> float:
        return self.I_c / self.r_c ** 2 + self.n_planets * self.m_p

    @property
    def m_e(self) -> float:
        """Equivalent mass of the sun-planet pair ``m_s m_p / (m_s + m_p)`` (kg)."""
        return self.m_s_eq * self.m_p_eq / (self.m_s_eq + self.m_p_eq)

    @property
    def static_mesh_force(self) -> float:
        """``T_s / (N r_bs)`` (N): the force on every mesh at rest."""
        return self.T_s / (self.n_planets * self.r_bs)


def planetary_geometry(spec: ModelSpec) -> PlanetaryGeometry:
    """Radii, operating pressure angles, masses and torques from a spec.

    Operating pressure angle of the sun-planet pair from the profile shifts
    (``inv a_w = inv a_0 + 2 tan a_0 (x_s + x_p) / (z_s + z_p)``); the carrier
    radius is that pair's centre distance and the ring-planet angle follows
    from it (``cos a_rp = (r_br - r_bp) / r_c``), so the kinematics is exact
    for the shifted set the geometry layer accepts.

    Raises
    ------
    InputError
        Non-positive inertia or an impossible ring-planet centre distance.
    """
    from casgear.gears.geometry import operating_pressure_angle, planetary_set

    g = spec.values["gears"]
    b = spec.values["bodies"]
    ps = planetary_set(spec)  # the gear layer's kinematics and every geometric check
    n = ps.n_planets
    zs, zp, zr = ps.sun.z, ps.planet.z, ps.ring.z
    rbs, rbp, rbr = ps.sun.r_b, ps.planet.r_b, ps.ring.r_b
    rc = ps.a
    # the involute's working angle (exactly alpha0 unshifted); the mesh geometry's
    # acos((r_bs + r_bp) / a) is the same angle to the last bit or so
    a_sp = operating_pressure_angle(ps.sun.alpha0, zs, zp, ps.sun.x + ps.planet.x)
    a_rp = ps.ring_planet.alpha_w
    for key in ("sun_inertia", "planet_inertia", "carrier_inertia"):
        if not b[key] > 0:
            raise InputError(f"bodies.{key}_kg_m2 = {b[key]!r} (kg m^2): must be > 0")
    if b["planet_mass"] < 0:
        raise InputError(f"bodies.planet_mass_kg = {b['planet_mass']!r} (kg): must be >= 0")
    Tc = float(spec.values["load"]["input_torque"])
    if Tc < 0 or not math.isfinite(Tc):
        raise InputError(f"load.input_torque_N_m = {Tc!r} (N m): must be >= 0")
    return PlanetaryGeometry(
        n_planets=n, z_s=zs, z_p=zp, z_r=zr, r_bs=rbs, r_bp=rbp, r_br=rbr, r_c=rc,
        alpha_sp=a_sp, alpha_rp=a_rp,
        I_s=b["sun_inertia"], I_p=b["planet_inertia"], I_c=b["carrier_inertia"],
        m_p=b["planet_mass"], T_c=Tc, T_s=Tc * zs / (zs + zr))


def _assembly(geo: PlanetaryGeometry, *, masses: Mapping[str, float], stiffness_sp, stiffness_rp,
              damping_sp, damping_rp, law: str, backlash, smooth_width: float,
              error_sp, error_rate_sp, error_rp, error_rate_rp, load_sun, load_carrier, load_multiplier=1.0):
    """The planetary set as an acausal assembly (units given by the caller:
    ``masses`` are line-of-action masses, every body has radius 1, so the
    coordinates are the line-of-action displacements and loads are forces)."""
    n = geo.n_planets
    csp, crp = math.cos(geo.alpha_sp), math.cos(geo.alpha_rp)
    bodies = [Body("sun", masses["sun"])] + [Body(f"planet{i + 1}", masses["planet"]) for i in range(n)] \
        + [Body("carrier", masses["carrier"], carried_mass=masses["carrier_carried"])]
    couplings = []
    for i in range(n):
        couplings.append(Coupling(f"sp{i + 1}", {"sun": 1.0, f"planet{i + 1}": -1.0, "carrier": -csp},
                                  stiffness=stiffness_sp[i], law=law, backlash=backlash, smooth_width=smooth_width,
                                  error=error_sp[i], error_rate=error_rate_sp[i], damping=damping_sp))
    for i in range(n):
        # the ring's own coordinate would enter with +1 (u_r = r_br theta_r); it is grounded
        couplings.append(Coupling(f"rp{i + 1}", {f"planet{i + 1}": 1.0, "ring": 1.0, "carrier": -crp},
                                  stiffness=stiffness_rp[i], law=law, backlash=backlash, smooth_width=smooth_width,
                                  error=error_rp[i], error_rate=error_rate_rp[i], damping=damping_rp))
    loads = [Load("output", "sun", load_sun, multiplier=load_multiplier),
             Load("input", "carrier", load_carrier, multiplier=load_multiplier)]
    return Assembly(bodies, couplings, loads, grounds=[Ground("ring")])


def _coordinates(geo: PlanetaryGeometry) -> tuple[tuple[str, ...], np.ndarray, np.ndarray]:
    n = geo.n_planets
    csp, crp = math.cos(geo.alpha_sp), math.cos(geo.alpha_rp)
    C = np.zeros((n + 1, n + 2))
    C[0, 0], C[0, -1] = 1.0, -(csp + crp)          # z
    for i in range(n):
        C[1 + i, 1 + i], C[1 + i, -1] = 1.0, -crp  # y_i
    R = np.array([csp + crp] + [crp] * n + [1.0]).reshape(-1, 1)
    names = ("z",) + tuple(f"y{i + 1}" for i in range(n))
    return names, C, R


# ---------------------------------------------------------------------------
# the model
# ---------------------------------------------------------------------------

@dataclass
class PlanetaryModel:
    """Everything the planetary builder derived (the System plus what produced it).

    Attributes
    ----------
    system : System
    equations : Equations
        Dimensionless reduced equations (symbols of ``p`` and ``s`` inside).
    geometry : PlanetaryGeometry
    scales : dict
        ``w_n`` (rad/s), ``f_n`` (Hz), ``b_c`` (m), ``k_ref`` (N/m), ``m_e``
        (kg), ``F_ref = k_ref b_c`` (N), ``t_ref = 1/w_n`` (s).
    tvms : object
        The stiffness provider.
    """

    system: System
    equations: Equations
    geometry: PlanetaryGeometry
    scales: dict
    tvms: Any
    spec: ModelSpec
    backlash: str
    smooth_width: float
    ste_weights: tuple[float, float]
    dimensionless: dict = field(default_factory=dict)
    symbols: dict = field(default_factory=dict)

    def mean_excitation(self) -> np.ndarray:
        """Excitation vector with every stiffness at its mean and the STE
        signals at zero (the linear model's operating point)."""
        n = self.geometry.n_planets
        s = np.zeros(6 * n)
        s[:n] = float(self.tvms.mean_sun_planet) / self.scales["k_ref"]
        s[n:2 * n] = float(self.tvms.mean_ring_planet) / self.scales["k_ref"]
        return s

    def linear_matrices(self, p: np.ndarray | None = None) -> dict[str, np.ndarray]:
        """Dimensionless ``M``, ``K``, ``D`` (``M q'' + D q' + K q = Q``) at mean
        stiffness without backlash and STE, at parameters ``p`` (default the
        defaults), and the load vector ``Q``."""
        p = self.system.p_vector(p)
        eq = self.equations
        subs = [(self.symbols["p"], p), (self.symbols["s"], self.mean_excitation())]
        if self.backlash != "none":
            raise InputError("linear_matrices: build the model with backlash='none'")
        K, D = eq.linearize(subs)
        F0 = ca.substitute([eq.forcing], [eq.q, eq.qd, self.symbols["p"], self.symbols["s"]],
                           [ca.DM.zeros(eq.n_dof), ca.DM.zeros(eq.n_dof), ca.DM(p), ca.DM(self.mean_excitation())])[0]
        return {"M": eq.mass_matrix, "K": 0.5 * (K + K.T), "D": 0.5 * (D + D.T), "Q": np.array(ca.evalf(F0)).ravel()}


def planetary_model(spec: ModelSpec, backlash: str = "exact", *, smooth_width: float = 0.05,
                    tvms=None, forces: str = "constitutive", name: str | None = None) -> PlanetaryModel:
    """Derive the dimensionless planetary model; see :func:`build_planetary`."""
    if not isinstance(spec, ModelSpec):
        raise InputError(f"spec = {spec!r:.60}: must be a ModelSpec (casgear.load_model('paper-fault') or "
                         "load_model('models/my.toml'))")
    if backlash not in ("exact", "smooth", "none"):
        raise InputError(f"backlash = {backlash!r}: must be 'exact', 'smooth' or 'none'")
    if forces not in ("constitutive", "potential"):
        raise InputError(f"forces = {forces!r}: must be 'constitutive' or 'potential'")
    if name is not None and not isinstance(name, str):
        raise InputError(f"name = {name!r}: must be a string or None")
    if backlash == "smooth" and not (isinstance(smooth_width, (int, float)) and smooth_width > 0):
        raise InputError(f"smooth_width = {smooth_width!r} (-, in units of b_c): must be > 0")
    geo = planetary_geometry(spec)
    n = geo.n_planets
    tvms = default_tvms(spec) if tvms is None else tvms
    _check_tvms(tvms, n)
    k_ref = float(tvms.k_ref)
    b_c = float(spec.get("dynamics.length_scale"))
    m_e = geo.m_e
    w_n = math.sqrt(k_ref / m_e)
    F_ref = k_ref * b_c
    mesh = spec.values["mesh"]
    e_sp, e_rp = mesh["ste_amplitude_sun_planet"], mesh["ste_amplitude_ring_planet"]
    e_max = max(e_sp, e_rp)
    w_sp, w_rp = (e_sp / e_max, e_rp / e_max) if e_max > 0 else (1.0, 1.0)

    # symbols
    pnames = tuple(PARAMS)
    p = ca.SX.sym("p", len(pnames))
    P = {k: p[i] for i, k in enumerate(pnames)}
    exc = PlanetaryExcitation(tvms, mesh["ste_phase"], mesh["ste_phasing"])
    snames = exc.names()
    s = ca.SX.sym("s", len(snames))
    tau = ca.SX.sym("tau")
    k_sp = [s[i] for i in range(n)]
    k_rp = [s[n + i] for i in range(n)]
    sin_sp, cos_sp = [s[2 * n + i] for i in range(n)], [s[3 * n + i] for i in range(n)]
    sin_rp, cos_rp = [s[4 * n + i] for i in range(n)], [s[5 * n + i] for i in range(n)]
    a_sp = P["ste"] * w_sp
    a_rp = P["ste"] * w_rp
    mu_p = geo.m_p_eq / m_e  # ring fixed: the ring-planet pair's equivalent mass is the planet's
    masses = {"sun": geo.m_s_eq / m_e, "planet": geo.m_p_eq / m_e,
              "carrier": geo.I_c / geo.r_c ** 2 / m_e, "carrier_carried": n * geo.m_p / m_e}
    F_s = geo.T_s / geo.r_bs / F_ref
    F_c = geo.T_c / geo.r_c / F_ref

    def make(law):
        return _assembly(
            geo, masses=masses, stiffness_sp=k_sp, stiffness_rp=k_rp,
            damping_sp=2 * P["zeta_sp"] * ca.sqrt(P["k_mean_sp"]),
            damping_rp=2 * P["zeta_rp"] * ca.sqrt(P["k_mean_rp"] * mu_p),
            law=law, backlash=P["backlash"], smooth_width=float(smooth_width) if law == "smooth" else 0.0,
            error_sp=[a_sp * v for v in sin_sp], error_rate_sp=[a_sp * P["omega"] * v for v in cos_sp],
            error_rp=[a_rp * v for v in sin_rp], error_rate_rp=[a_rp * P["omega"] * v for v in cos_rp],
            load_sun=F_s, load_carrier=-F_c, load_multiplier=P["load"])

    qnames, C, R = _coordinates(geo)
    asm = make(backlash)
    eq = derive(asm, relative=(qnames, C), rigid=R, forces=forces)
    x, xdot = eq.first_order()
    states = qnames + tuple(f"{v}_dot" for v in qnames)
    args = [tau, x, p, s]
    argn = ["tau", "x", "p", "s"]
    sysname = _ident(name or f"planetary_{spec.name}_{backlash}")
    # CasADi function names are part of the serialized code: keep the model's
    # name out of them, so models that differ only in data (a fault, a TVMS)
    # share one code hash and one compiled library
    fname = f"planetary{n}_{backlash}"
    xdot = ca.cse(xdot)  # one node per distinct subexpression (cheaper generated code)
    rhs = ca.Function(f"{fname}_rhs", args, [xdot], argn, ["xdot"])
    period = ca.Function(f"{fname}_period", [p], [2 * ca.pi / P["omega"]], ["p"], ["T"])

    # outputs
    law = backlash
    mnames = [f"sp{i + 1}" for i in range(n)] + [f"rp{i + 1}" for i in range(n)]
    d = eq.deflections
    Fm = eq.forces
    outs, onames, units = [], [], {}
    for j, mn in enumerate(mnames):
        outs.append(d[j]); onames.append(f"dte_{mn}"); units[f"dte_{mn}"] = "-"
    for j, mn in enumerate(mnames):
        outs.append(d[j] * b_c); onames.append(f"dte_{mn}_m"); units[f"dte_{mn}_m"] = "m"
    for j, mn in enumerate(mnames):
        outs.append(Fm[j] * F_ref); onames.append(f"force_{mn}_N"); units[f"force_{mn}_N"] = "N"
    for j, mn in enumerate(mnames):
        outs.append(contact_state(d[j], P["backlash"], "none" if law == "none" else "exact"))
        onames.append(f"contact_{mn}"); units[f"contact_{mn}"] = "+1 drive flank, 0 separated, -1 back flank"
    outputs = ca.Function(f"{fname}_out", args, [ca.vertcat(*outs)], argn, ["y"])

    energy = ca.Function(f"{fname}_energy", args,
                         [eq.T, eq.V, eq.power_loads, eq.power_error, eq.power_dissipated], argn,
                         ["T", "V", "P_loads", "P_error", "P_dissipated"])
    # static state: every mesh on its drive flank (exact for the dead zone under a
    # positive load, f = d exactly without backlash), velocities zero
    eq_st = derive(make("none" if backlash == "none" else "drive"), relative=(qnames, C), rigid=R, forces=forces)
    qd0 = ca.DM.zeros(n + 1)
    F0 = ca.substitute(eq_st.forcing, ca.vertcat(eq_st.qd), qd0)
    J = ca.jacobian(F0, eq_st.q)
    F00 = ca.substitute(F0, eq_st.q, ca.DM.zeros(n + 1))
    q_st = ca.solve(J, -F00)
    static = ca.Function(f"{fname}_static", [p, s], [ca.vertcat(q_st, qd0)], ["p", "s"], ["x0"])

    defaults = {
        "omega": spec.get("dynamics.omega"),
        "backlash": spec.get("dynamics.backlash"),
        "zeta_sp": mesh["damping_ratio_sun_planet"],
        "zeta_rp": mesh["damping_ratio_ring_planet"],
        "ste": e_max / b_c,
        "load": 1.0,
        "k_mean_sp": float(tvms.mean_sun_planet) / k_ref,
        "k_mean_rp": float(tvms.mean_ring_planet) / k_ref,
    }
    scales = {"w_n": w_n, "f_n": w_n / (2 * math.pi), "b_c": b_c, "k_ref": k_ref, "m_e": m_e,
              "F_ref": F_ref, "t_ref": 1 / w_n, "E_ref": k_ref * b_c ** 2}
    dimless = {
        "mass_sun": masses["sun"], "mass_planet": masses["planet"],
        "mass_carrier": masses["carrier"] + masses["carrier_carried"],
        "force_sun": F_s, "force_carrier": F_c,
        "static_mesh_force": geo.static_mesh_force / F_ref,
        "ste_weight_sp": w_sp, "ste_weight_rp": w_rp,
        "mu_rp": mu_p,
    }
    excitation = Excitation(names=snames, period_cycles=int(tvms.period_cycles), evaluate=exc,
                            table_points_per_cycle=max(1024, int(spec.get("numerics.points_per_cycle"))))
    meta = {
        "kind": "planetary",
        "model_name": spec.name,
        "model_hash": spec.model_hash(),
        "backlash_law": backlash,
        "smooth_width": float(smooth_width) if backlash == "smooth" else None,
        "scales": scales,
        "dimensionless": dimless,
        "coordinates": {
            "z": "u_s - (cos a_sp + cos a_rp) u_c, over b_c",
            **{f"y{i + 1}": f"u_p{i + 1} - cos a_rp u_c, over b_c" for i in range(n)},
        },
        "mesh_names": tuple(mnames),
        "mass_matrix": eq.mass_matrix.copy(),
        "inverse_mass": eq.inverse_mass.copy(),
        "mass_matrix_SI": eq.mass_matrix * m_e,
        "deflection_matrix": np.array([[float(ca.evalf(ca.jacobian(di, eq.q)[0, k])) for k in range(n + 1)]
                                       for di in d]),
        "transform_S": eq.S.copy(), "rigid_mode": eq.R.copy(), "relative_C": eq.C.copy(),
        "param_units": {k: v[0] for k, v in PARAMS.items()},
        "param_doc": {k: v[1] for k, v in PARAMS.items()},
        "period_cycles": int(tvms.period_cycles),
        "n_planets": n,
        "gear_set": _gear_set_meta(geo, tvms, spec),
    }
    # the surfaces are found in the rhs (System.switching); the meshes' names are a hint
    hints = switching_hints(asm, eq, tau=tau, p=p, s=s, name=fname)
    system = System(name=sysname, states=states, params=pnames, defaults=np.array([defaults[k] for k in pnames]),
                    rhs=rhs, period=period, excitation=excitation, outputs=outputs, output_names=tuple(onames),
                    output_units=units, meta=meta, param_bounds=PARAM_BOUNDS, static_guess=static, energy=energy,
                    switching_hints=hints)
    system.check_params(system.defaults)
    return PlanetaryModel(system=system, equations=eq, geometry=geo, scales=scales, tvms=tvms, spec=spec,
                          backlash=backlash, smooth_width=float(smooth_width), ste_weights=(w_sp, w_rp),
                          dimensionless=dimless, symbols={"p": p, "s": s, "tau": tau})


def _gear_set_meta(geo: PlanetaryGeometry, tvms, spec: ModelSpec) -> dict[str, Any]:
    """What a transducer and a design engineer need to know of the gear set
    (``System.meta["gear_set"]``, read by :mod:`casgear.model.speeds` and
    :mod:`casgear.diagnosis`, which know no gears): tooth counts, where the
    planets sit, the mesh phases, radii, the static mesh force and the fault.

    Planets are numbered in the sense of the carrier's rotation; planet ``i``
    (0-based) sits ``2 pi i / N`` ahead of planet 0 (``planet_angles_rad``).
    ``mesh_phase_*[i]`` (cycles): ``k_j(phi) = K(phi + phase_j)``
    (:mod:`casgear.gears.geometry`).  The ring is fixed, the carrier is the
    input, the sun the output.  SI units; plain floats and tuples (JSON)."""
    n = geo.n_planets
    fault = None
    if spec.has_fault:
        f = spec.values["fault"]
        fault = {"type": str(spec.raw["fault"]["type"]), "gear": str(f["gear"]), "tooth": int(f["tooth"]),
                 "planet": int(f["planet"]), "depth_m": float(f["depth"]), "length_m": float(f["length"])}
    start = getattr(tvms, "chipped_pair_start", None)
    chip_start = (tuple(start(i) for i in range(n)) if callable(start) and fault is not None else None)
    return {
        "teeth_sun": int(geo.z_s), "teeth_planet": int(geo.z_p), "teeth_ring": int(geo.z_r), "n_planets": int(n),
        "fixed": "ring", "input": "carrier", "output": "sun",
        "planet_angles_rad": tuple(2 * math.pi * i / n for i in range(n)),
        "mesh_phase_sun_planet": tuple(float(v) for v in np.asarray(tvms.phase_sun_planet, dtype=float)),
        "mesh_phase_ring_planet": tuple(float(v) for v in np.asarray(tvms.phase_ring_planet, dtype=float)),
        "base_radius_sun_m": float(geo.r_bs), "base_radius_planet_m": float(geo.r_bp),
        "base_radius_ring_m": float(geo.r_br), "carrier_radius_m": float(geo.r_c),
        "pressure_angle_sun_planet_rad": float(geo.alpha_sp), "pressure_angle_ring_planet_rad": float(geo.alpha_rp),
        "input_torque_N_m": float(geo.T_c), "output_torque_N_m": float(geo.T_s),
        "static_mesh_force_N": float(geo.static_mesh_force),
        "fault": fault,
        # phase (cycles, in [0, period_cycles)) at which the chipped tooth starts its contact with each planet
        "chipped_pair_start_sun_planet": chip_start,
    }


def _ident(name: str) -> str:
    out = "".join(ch if ch.isalnum() else "_" for ch in name)
    while "__" in out:
        out = out.replace("__", "_")
    out = out.strip("_") or "model"
    return out if out[:1].isalpha() else "m_" + out


def build_planetary(spec: ModelSpec, backlash: str = "exact", *, smooth_width: float = 0.05,
                    tvms=None, forces: str = "constitutive", name: str | None = None) -> System:
    """The dimensionless planetary System of a model.

    Parameters
    ----------
    spec : ModelSpec
    backlash : {"exact", "smooth", "none"}
        Dead zone by ``if_else``; smoothed dead zone of width ``smooth_width``
        (for Newton-based orbit methods); linear meshes without backlash.
    smooth_width : float
        ``eps`` of the smoothed dead zone, dimensionless (units of ``b_c``);
        the force law is within ``eps/2`` of the exact one.
    tvms : PlanetaryTVMS-like, optional
        Stiffness provider; default ``casgear.gears.stiffness.planetary_tvms(spec)``.
        :class:`AnalyticTVMS` gives constant or cosine stiffness.
    forces : {"constitutive", "potential"}
        See :func:`casgear.model.lagrange.derive`.
    name : str, optional

    Returns
    -------
    System
        States ``z, y1..yN, z_dot, y1_dot..yN_dot`` (over ``b_c``, rates per
        unit ``tau``); parameters :data:`PARAMS`; excitation
        :class:`PlanetaryExcitation`; outputs ``dte_<mesh>`` (-),
        ``dte_<mesh>_m`` (m), ``force_<mesh>_N`` (N), ``contact_<mesh>``;
        ``system.static_guess(p, s)`` the static state with every mesh on its
        drive flank, ``system.energy(tau, x, p, s)`` the energy terms.

    Notes
    -----
    ``M q'' = -sum_j F_j dd_j/dq + Q``, ``F_j = k_j(phi) f(d_j) + c_j d_j'``,
    ``c_sp = 2 zeta_sp sqrt(k_mean_sp)`` and ``c_rp = 2 zeta_rp sqrt(k_mean_rp
    m_p / m_e)`` (dimensionless ``2 zeta sqrt(k_mean m_e_pair)``, ring-planet
    pair mass ``m_p`` with the ring fixed), ``e_j = a_j sin(theta_j)``,
    ``e_j' = a_j Omega cos(theta_j)`` with ``theta_j`` from the excitation.
    """
    return planetary_model(spec, backlash, smooth_width=smooth_width, tvms=tvms, forces=forces, name=name).system


# ---------------------------------------------------------------------------
# the linear model in SI
# ---------------------------------------------------------------------------

@dataclass
class LinearModel:
    """The linear model (mean stiffness, no backlash, no STE) in SI.

    ``M q'' + C q' + K q = Q`` in the reduced coordinates ``q = (z, y1..yN)``
    (m); body coordinates ``u = S q + R w`` with the rigid coordinate
    ``w = -M_ww^-1 M_wq q`` for motions without rigid momentum.

    Attributes
    ----------
    coordinates : tuple of str
    body_names : tuple of str
        ``sun, planet1..N, carrier`` (line-of-action coordinates ``u``).
    M, K, C : ndarray
        Mass (kg), stiffness (N/m), damping (N s/m) matrices.
    Q : ndarray
        Static load vector (N).
    S, R : ndarray
    M_full : ndarray
        Mass matrix in ``[q; w]``.
    k_sun_planet, k_ring_planet : float
        Mean stiffnesses used (N/m).
    """

    coordinates: tuple[str, ...]
    body_names: tuple[str, ...]
    M: np.ndarray
    K: np.ndarray
    C: np.ndarray
    Q: np.ndarray
    S: np.ndarray
    R: np.ndarray
    M_full: np.ndarray
    k_sun_planet: float
    k_ring_planet: float
    geometry: PlanetaryGeometry

    def modes(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Natural frequencies (Hz, ascending) and mode shapes.

        Returns
        -------
        f_hz : ndarray (n,)
        shapes : ndarray (n, n)
            Column k: mode k in the reduced coordinates, mass-normalised.
        body_shapes : ndarray (n + 2, n)
            Column k: mode k in the body coordinates ``u`` (zero rigid
            momentum), scaled to the largest magnitude 1, positive.
        """
        from scipy.linalg import eigh
        lam, V = eigh(self.K, self.M)
        f = np.sqrt(np.clip(lam, 0, None)) / (2 * np.pi)
        nq = len(self.coordinates)
        Mqw, Mww = self.M_full[:nq, nq:], self.M_full[nq:, nq:]
        W = -np.linalg.solve(Mww, Mqw.T) @ V
        U = self.S @ V + self.R @ W
        for k in range(U.shape[1]):
            j = int(np.argmax(np.abs(U[:, k])))
            U[:, k] /= U[j, k]
        return f, V, U

    def static_deflection(self) -> np.ndarray:
        """``q = K^-1 Q`` (m)."""
        return np.linalg.solve(self.K, self.Q)


def linear_model(spec: ModelSpec, *, tvms=None) -> LinearModel:
    """The linear SI model of a spec (mean stiffness, no backlash, no STE), derived
    by the same Lagrange layer with SI values.

    Damping ``c = 2 zeta sqrt(k_mean m_e_pair)`` from the model file.
    """
    geo = planetary_geometry(spec)
    n = geo.n_planets
    tvms = default_tvms(spec) if tvms is None else tvms
    _check_tvms(tvms, n)
    ksp, krp = float(tvms.mean_sun_planet), float(tvms.mean_ring_planet)
    mesh = spec.values["mesh"]
    csp = 2 * mesh["damping_ratio_sun_planet"] * math.sqrt(ksp * geo.m_e)
    crp = 2 * mesh["damping_ratio_ring_planet"] * math.sqrt(krp * geo.m_p_eq)
    masses = {"sun": geo.m_s_eq, "planet": geo.m_p_eq, "carrier": geo.I_c / geo.r_c ** 2,
              "carrier_carried": n * geo.m_p}
    asm = _assembly(geo, masses=masses, stiffness_sp=[ksp] * n, stiffness_rp=[krp] * n,
                    damping_sp=csp, damping_rp=crp, law="none", backlash=0.0, smooth_width=0.0,
                    error_sp=[0.0] * n, error_rate_sp=[0.0] * n, error_rp=[0.0] * n, error_rate_rp=[0.0] * n,
                    load_sun=geo.T_s / geo.r_bs, load_carrier=-geo.T_c / geo.r_c)
    qnames, Cm, R = _coordinates(geo)
    eq = derive(asm, relative=(qnames, Cm), rigid=R)
    K, Cd = eq.linearize()
    Q0 = np.array(ca.evalf(ca.substitute(eq.forcing, ca.vertcat(eq.q, eq.qd), ca.DM.zeros(2 * (n + 1))))).ravel()
    return LinearModel(coordinates=eq.coordinates, body_names=eq.body_names, M=eq.mass_matrix, K=0.5 * (K + K.T),
                       C=0.5 * (Cd + Cd.T), Q=Q0, S=eq.S, R=eq.R, M_full=eq.mass_matrix_full,
                       k_sun_planet=ksp, k_ring_planet=krp, geometry=geo)
