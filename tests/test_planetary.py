"""The planetary model: modes (Lin & Parker), statics, an independent hand-written
formulation, the energy balance along a trajectory, and bad input.

Constant or cosine stiffness (AnalyticTVMS) is an exact test input: the linear
model with constant stiffness is known in closed form."""
import math
import pickle

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from casgear.model.planetary import (AnalyticTVMS, PlanetaryExcitation, build_planetary, linear_model,
                                     planetary_geometry, planetary_model)
from casgear.errors import InputError
from casgear.spec import load_model

TEETH = {3: (18, 18, 54), 4: (18, 18, 54), 5: (21, 19, 59)}
K_SP, K_RP = 4.1e8, 5.3e8


def spec_for(n, extra=None):
    zs, zp, zr = TEETH[n]
    over = {"planets.count": n, "gears.teeth_sun": zs, "gears.teeth_planet": zp, "gears.teeth_ring": zr}
    over.update(extra or {})
    return load_model("paper-health", over)


def tvms_for(n, amp=0.0, ksp=K_SP, krp=K_RP):
    rng = np.random.default_rng(n)
    return AnalyticTVMS(n, ksp, krp, amp_sun_planet=amp, amp_ring_planet=0.5 * amp,
                        phase_sun_planet=rng.random(n), phase_ring_planet=rng.random(n), k_ref=4.0e8)


@pytest.mark.parametrize("n", [3, 4, 5])
def test_planet_modes_lin_parker(n):
    spec = spec_for(n)
    lm = linear_model(spec, tvms=tvms_for(n))
    f, V, U = lm.modes()
    geo = lm.geometry
    m_p = geo.I_p / geo.r_bp ** 2
    f_planet = math.sqrt((K_SP + K_RP) / m_p) / (2 * math.pi)
    assert len(f) == n + 1
    assert f.min() > 100.0  # no rigid mode left
    planet = np.isclose(f, f_planet, rtol=1e-9)
    assert planet.sum() == n - 1
    rest = np.sort(f[~planet])
    assert len(rest) == 2
    assert np.all(np.abs(np.diff(rest)) / rest[1:] > 1e-3)
    assert np.all(np.abs(rest - f_planet) / f_planet > 1e-3)
    # planet modes: sun and carrier at rest, planet deflections sum to zero
    for k in np.where(planet)[0]:
        u = U[:, k]
        assert abs(u[0]) < 1e-9 and abs(u[-1]) < 1e-9
        assert abs(u[1:-1].sum()) < 1e-9


@pytest.mark.parametrize("n", [3, 5])
def test_dimensionless_jacobian_has_the_same_frequencies(n):
    spec = spec_for(n)
    tv = tvms_for(n)
    model = planetary_model(spec, "none", tvms=tv)
    sysm = model.system
    p = sysm.p(zeta_sp=0.0, zeta_rp=0.0, ste=0.0)
    J = np.array(sysm.jacobian()(0.0, np.zeros(sysm.nx), p, sysm.excitation_at(0.0, p)[:, 0]))
    w = np.sort(np.abs(np.linalg.eigvals(J).imag))[::2]
    f_dimless = w * model.scales["f_n"]
    f_si, _, _ = linear_model(spec, tvms=tv).modes()
    assert np.allclose(np.sort(f_dimless), np.sort(f_si), rtol=1e-10)


@pytest.mark.parametrize("n", [3, 4, 5])
@pytest.mark.parametrize("law", ["none", "exact"])
def test_static_equilibrium_every_mesh_carries_ts_over_n_rbs(n, law):
    spec = spec_for(n)
    sysm = build_planetary(spec, law, tvms=tvms_for(n))
    geo = planetary_geometry(spec)
    F_expect = geo.T_s / (n * geo.r_bs)
    p = sysm.p(ste=0.0)
    s = sysm.excitation_at(0.0, p)[:, 0]
    x0 = np.array(sysm.static_guess(p, s)).ravel()
    assert np.abs(sysm.f(0.0, x0, p)).max() < 1e-12 * max(1.0, np.abs(x0).max())
    y = sysm.output([0.0], x0[None, :], p)
    for mesh in sysm.meta["mesh_names"]:
        assert y[f"force_{mesh}_N"][0] == pytest.approx(F_expect, rel=1e-9)
        assert y[f"contact_{mesh}"][0] == 1
    # static deflections: F / k (+ b with backlash)
    b = p[sysm.param_index("backlash")] if law == "exact" else 0.0
    scale = sysm.meta["scales"]
    assert y["dte_sp1_m"][0] == pytest.approx(F_expect / K_SP + b * scale["b_c"], rel=1e-9)
    assert y["dte_rp1_m"][0] == pytest.approx(F_expect / K_RP + b * scale["b_c"], rel=1e-9)


def _hand_absolute(spec, tv, p_named, tau, u, ud, law):
    """Independent formulation: absolute line-of-action coordinates with the rigid
    mode kept, free-body equations written by hand in SI, then made
    dimensionless.  Returns u'' (dimensionless)."""
    geo = planetary_geometry(spec)
    n = geo.n_planets
    k_ref = tv.k_ref
    ms, mp = geo.I_s / geo.r_bs ** 2, geo.I_p / geo.r_bp ** 2
    me = ms * mp / (ms + mp)
    mc = geo.I_c / geo.r_c ** 2 + n * geo.m_p
    bc = spec.get("dynamics.length_scale")
    wn = math.sqrt(k_ref / me)
    Om, b = p_named["omega"], p_named["backlash"]
    phi = tau * Om / (2 * math.pi)
    csp, crp = math.cos(geo.alpha_sp), math.cos(geo.alpha_rp)
    # SI quantities
    U, Ud = np.asarray(u) * bc, np.asarray(ud) * bc * wn
    us, up, uc = U[0], U[1:-1], U[-1]
    vs, vp, vc = Ud[0], Ud[1:-1], Ud[-1]
    esp_a = p_named["ste"] * bc * spec.get("mesh.ste_amplitude_sun_planet") / max(
        spec.get("mesh.ste_amplitude_sun_planet"), spec.get("mesh.ste_amplitude_ring_planet"))
    erp_a = p_named["ste"] * bc * spec.get("mesh.ste_amplitude_ring_planet") / max(
        spec.get("mesh.ste_amplitude_sun_planet"), spec.get("mesh.ste_amplitude_ring_planet"))
    ph0 = spec.get("mesh.ste_phase")
    wm = Om * wn

    def dz(d, bb):
        if law == "none":
            return d
        return d - bb if d > bb else (d + bb if d < -bb else 0.0)

    Fs_ = np.zeros(n)
    Fr_ = np.zeros(n)
    for i in range(n):
        a = 2 * math.pi * (phi + tv.phase_sun_planet[i]) + ph0
        e, ed = esp_a * math.sin(a), esp_a * wm * math.cos(a)
        d = us - up[i] - csp * uc - e
        dd = vs - vp[i] - csp * vc - ed
        k = tv.k_sun_planet(i, phi)
        c = 2 * p_named["zeta_sp"] * math.sqrt(p_named["k_mean_sp"] * k_ref * me)
        Fs_[i] = k * dz(d, b * bc) + c * dd
        a = 2 * math.pi * (phi + tv.phase_ring_planet[i]) + ph0
        e, ed = erp_a * math.sin(a), erp_a * wm * math.cos(a)
        d = up[i] - crp * uc - e
        dd = vp[i] - crp * vc - ed
        k = tv.k_ring_planet(i, phi)
        c = 2 * p_named["zeta_rp"] * math.sqrt(p_named["k_mean_rp"] * k_ref * mp)
        Fr_[i] = k * dz(d, b * bc) + c * dd
    Ts, Tc = p_named["load"] * geo.T_s, p_named["load"] * geo.T_c
    a_s = (-Fs_.sum() + Ts / geo.r_bs) / ms
    a_p = (Fs_ - Fr_) / mp
    a_c = (csp * Fs_.sum() + crp * Fr_.sum() - Tc / geo.r_c) / mc
    acc = np.r_[a_s, a_p, a_c]
    return acc / (bc * wn ** 2)


@pytest.mark.parametrize("n", [1, 2])
@pytest.mark.parametrize("law", ["exact", "none"])
def test_equations_equal_hand_written_absolute_formulation(n, law):
    spec = load_model("paper-health", {"planets.count": n, "mesh.ste_amplitude_ring_planet_um": 1.3})
    tv = AnalyticTVMS(n, K_SP, K_RP, amp_sun_planet=0.3, amp_ring_planet=0.2,
                      phase_sun_planet=[0.1, 0.45][:n], phase_ring_planet=[0.7, 0.2][:n], k_ref=3.9e8)
    sysm = build_planetary(spec, law, tvms=tv)
    geo = planetary_geometry(spec)
    csp, crp = math.cos(geo.alpha_sp), math.cos(geo.alpha_rp)
    C = np.zeros((n + 1, n + 2))
    C[0, 0], C[0, -1] = 1, -(csp + crp)
    for i in range(n):
        C[1 + i, 1 + i], C[1 + i, -1] = 1, -crp
    rng = np.random.default_rng(11 + n)
    for trial in range(25):
        named = {"omega": 0.3 + 2 * rng.random(), "backlash": 2 * rng.random(), "zeta_sp": 0.1 * rng.random(),
                 "zeta_rp": 0.1 * rng.random(), "ste": 0.5 * rng.random(), "load": 2 * rng.random(),
                 "k_mean_sp": 0.8 + 0.4 * rng.random(), "k_mean_rp": 0.8 + 0.4 * rng.random()}
        p = sysm.p(named)
        u = rng.normal(size=n + 2) * 3 + rng.normal() * 50 * np.r_[csp + crp, [crp] * n, 1]  # any rigid offset
        ud = rng.normal(size=n + 2)
        tau = 100 * rng.random()
        x = np.r_[C @ u, C @ ud]
        got = sysm.f(tau, x, p)
        want_acc = C @ _hand_absolute(spec, tv, named, tau, u, ud, law)
        assert np.allclose(got[: n + 1], C @ ud, rtol=1e-14, atol=1e-14)
        assert np.allclose(got[n + 1:], want_acc, rtol=1e-9, atol=1e-9 * np.abs(want_acc).max()), trial


@pytest.mark.parametrize("law, ste, zeta", [("exact", 0.3, 0.05), ("none", 0.0, 0.0), ("smooth", 0.2, 0.1)])
@pytest.mark.slow
def test_energy_balance_along_trajectory(law, ste, zeta):
    """d(T + V)/dtau = P_loads + P_error - P_dissipated with constant stiffness,
    integrated along a solve_ivp trajectory through contact changes."""
    spec = load_model("paper-health")
    sysm = build_planetary(spec, law, tvms=AnalyticTVMS(3, K_SP, K_RP, k_ref=4e8), smooth_width=0.3)
    p = sysm.p(omega=1.3, backlash=1.0, ste=ste, zeta_sp=zeta, zeta_rp=zeta, load=0.5)
    en = sysm.energy
    s0 = sysm.excitation_at(0.0, p)[:, 0]
    x0 = np.array(sysm.static_guess(p, s0)).ravel()
    x0[: 4] += np.array([2.0, -1.5, 0.5, 1.0])  # start away from equilibrium: meshes separate and hit back flanks
    nx = sysm.nx

    def powers(tau, x):
        s = sysm.excitation_at(tau, p)[:, 0]
        T, V, Pl, Pe, Pd = (float(v) for v in en(tau, x, p, s))
        return T, V, Pl + Pe - Pd

    def rhs(tau, y):
        x = y[:nx]
        return np.r_[sysm.f(tau, x, p), powers(tau, x)[2]]

    tend = 6 * float(sysm.period(p))
    sol = solve_ivp(rhs, (0, tend), np.r_[x0, 0.0], method="DOP853", rtol=1e-11, atol=1e-11, dense_output=True)
    assert sol.success
    T0, V0, _ = powers(0.0, x0)
    contacts = set()
    for tau in np.linspace(0, tend, 40):
        y = sol.sol(tau)
        T, V, _ = powers(tau, y[:nx])
        assert (T + V) - (T0 + V0) == pytest.approx(y[nx], abs=1e-7 * (T0 + V0 + 1))
        out = sysm.output([tau], y[None, :nx], p)
        contacts |= {int(out[f"contact_{m}"][0]) for m in sysm.meta["mesh_names"]}
    if law == "exact":
        assert {1, 0} <= contacts  # the trajectory really crossed the dead zone
    assert np.abs(sol.y[nx]).max() > 1e-2 * (T0 + V0)  # power did flow: the balance is not trivially 0 = 0


def test_excitation_signals_and_phasing():
    n = 3
    tv = AnalyticTVMS(n, K_SP, K_RP, amp_sun_planet=0.2, phase_sun_planet=[0, 0.25, 0.5],
                      phase_ring_planet=[0.1, 0.2, 0.3], k_ref=4e8)
    spec = load_model("paper-health", {"mesh.ste_phase_deg": 30.0})
    sysm = build_planetary(spec, tvms=tv)
    exc = sysm.excitation
    assert exc.names[:2] == ("k_sp1", "k_sp2") and exc.n == 6 * n
    phi = np.linspace(0, 2, 9)
    S = exc.sample(phi)
    assert np.allclose(S[1], tv.k_sun_planet(1, phi) / 4e8)
    assert np.allclose(S[2 * n + 1], np.sin(2 * np.pi * (phi + 0.25) + np.pi / 6))
    assert np.allclose(S[5 * n + 2], np.cos(2 * np.pi * (phi + 0.3) + np.pi / 6))
    assert np.allclose(exc.sample(phi + 1), S)
    # the System survives pickling (sweeps ship it to worker processes)
    s2 = pickle.loads(pickle.dumps(sysm))
    x = np.linspace(-1, 1, sysm.nx)
    assert np.array_equal(s2.f(0.7, x, s2.defaults), sysm.f(0.7, x, sysm.defaults))
    assert s2.code_hash() == sysm.code_hash()


def test_parameters_change_without_rebuilding():
    spec = load_model("paper-health")
    s1 = build_planetary(spec, tvms=AnalyticTVMS(3, K_SP, K_RP, k_ref=4e8))
    s2 = build_planetary(spec, tvms=AnalyticTVMS(3, 0.9 * K_SP, K_RP, amp_sun_planet=0.3, k_ref=4e8))
    # a different stiffness (e.g. a fault) changes data and defaults, not code
    assert s1.code_hash() == s2.code_hash()
    assert s1.params == ("omega", "backlash", "zeta_sp", "zeta_rp", "ste", "load", "k_mean_sp", "k_mean_rp")
    assert s2.defaults[s2.param_index("k_mean_sp")] == pytest.approx(0.9 * K_SP / 4e8)
    assert s1.defaults[s1.param_index("omega")] == 1.0 and s1.defaults[s1.param_index("backlash")] == 2.0
    assert s1.defaults[s1.param_index("ste")] == pytest.approx(0.2)
    assert float(s1.period(s1.p(omega=2.0))) == pytest.approx(math.pi)


def test_smooth_law_close_to_exact_and_backlash_free_variant():
    spec = load_model("paper-health")
    tv = AnalyticTVMS(3, K_SP, K_RP, amp_sun_planet=0.2, k_ref=4e8)
    ex = build_planetary(spec, "exact", tvms=tv)
    sm = build_planetary(spec, "smooth", tvms=tv, smooth_width=1e-3)
    no = build_planetary(spec, "none", tvms=tv)
    assert sm.meta["smooth_width"] == 1e-3
    rng = np.random.default_rng(5)
    for _ in range(10):
        x = rng.normal(size=8) * 4
        a, b = ex.f(0.3, x, ex.defaults), sm.f(0.3, x, sm.defaults)
        assert np.allclose(a, b, atol=2e-3)
        # b = 0: the dead zone is the linear law
        assert np.allclose(ex.f(0.3, x, ex.p(backlash=0.0)), no.f(0.3, x, no.defaults), rtol=1e-13, atol=1e-13)


@pytest.mark.parametrize("call, words", [
    (lambda: build_planetary(load_model("paper-health"), "soft", tvms=tvms_for(3)), ["backlash", "'soft'"]),
    (lambda: build_planetary(load_model("paper-health"), "smooth", smooth_width=0.0, tvms=tvms_for(3)),
     ["smooth_width", "> 0"]),
    (lambda: AnalyticTVMS(3, 0.0, 1e8), ["mean_sun_planet", "0.0", "> 0"]),
    (lambda: AnalyticTVMS(3, 1e8, 1e8, amp_ring_planet=1.2), ["amp_ring_planet", "< 1"]),
    (lambda: build_planetary(load_model("paper-health"), tvms=tvms_for(4)), ["n_planets", "planets.count = 3"]),
    (lambda: load_model("paper-health", {"bodies.sun_inertia_kg_m2": -1e-4}), ["bodies.sun_inertia_kg_m2", "> 0"]),
    (lambda: load_model("paper-health", {"dynamics.backlash": -1}), ["dynamics.backlash", ">= 0"]),
    (lambda: build_planetary(load_model("paper-health"), tvms=tvms_for(3)).p(backlash=-0.5),
     ["parameter backlash", "-0.5", "[0, 10000]"]),
    (lambda: build_planetary(load_model("paper-health"), tvms=tvms_for(3)).p(zeta_sp=-0.1), ["zeta_sp", "-0.1"]),
    (lambda: build_planetary(load_model("paper-health"), tvms=tvms_for(3)).p(omega=0.0), ["omega", "0"]),
])
def test_bad_parameters_rejected(call, words):
    with pytest.raises(InputError) as err:
        call()
    msg = str(err.value)
    assert "\n" not in msg
    for w in words:
        assert w in msg, (w, msg)


def test_zero_stiffness_table_rejected():
    class Dead(AnalyticTVMS):
        def k_ring_planet(self, i, phi):
            return 0.0 * np.asarray(phi)
    with pytest.raises(InputError, match="ring_planet of planet 1.*not all zero"):
        build_planetary(load_model("paper-health"), tvms=Dead(3, 1e8, 1e8))


def test_with_pem_stiffness_fault_changes_data_not_code():
    import warnings
    warnings.simplefilter("ignore")
    h = planetary_model(load_model("paper-health"))
    f = planetary_model(load_model("paper-fault"))
    sh, sf = h.system, f.system
    assert sh.code_hash() == sf.code_hash()  # a fault is data: same graph, same compiled code
    assert sh.period_cycles == 1 and sf.period_cycles == 18
    assert h.scales["k_ref"] == f.scales["k_ref"] == pytest.approx(h.tvms.mean_sun_planet)
    assert sf.defaults[sf.param_index("k_mean_sp")] < 1.0 == sh.defaults[sh.param_index("k_mean_sp")]
    phi = np.linspace(0, 18, 18 * 64, endpoint=False)
    kh, kf = sh.excitation.sample(phi), sf.excitation.sample(phi)
    n = 3
    assert np.all(kf[:n] <= kh[:n] + 1e-12) and (kf[:n] < kh[:n] - 1e-3).any()  # the chip lowers k_sp only
    assert np.allclose(kf[n:2 * n], kh[n:2 * n])
    # mean-stiffness statics: every mesh carries T_s/(N r_bs)
    geo = f.geometry
    p = sf.p(ste=0.0)
    s = f.mean_excitation()
    x0 = np.array(sf.static_guess(p, s)).ravel()
    y = sf.outputs(0.0, x0, p, s).full().ravel()
    forces = y[[sf.output_names.index(f"force_{m}_N") for m in sf.meta["mesh_names"]]]
    assert np.allclose(forces, geo.T_s / (3 * geo.r_bs), rtol=1e-9)


@pytest.mark.parametrize("over", [{}, {"gears.shift_sun": 0.3, "gears.shift_planet": 0.1, "gears.shift_ring": 0.5}])
def test_kinematics_agree_with_the_geometry_layer(over):
    from casgear.gears.geometry import planetary_set
    spec = load_model("paper-health", over)
    ps, g = planetary_set(spec), planetary_geometry(spec)
    assert g.r_c == pytest.approx(ps.a, rel=1e-12)
    assert g.alpha_sp == pytest.approx(ps.sun_planet.alpha_w, rel=1e-12)
    assert g.alpha_rp == pytest.approx(ps.ring_planet.alpha_w, rel=1e-12)
    # rigid rotation: theta_s / theta_c = 1 + z_r / z_s
    R = np.r_[math.cos(g.alpha_sp) + math.cos(g.alpha_rp), math.cos(g.alpha_rp), 1.0]
    assert (R[0] / g.r_bs) / (R[2] / g.r_c) == pytest.approx(1 + g.z_r / g.z_s, rel=1e-12)


def test_ste_phasing_mesh_versus_common():
    """'mesh': each STE has its own mesh's stiffness phase (ring-planet half a
    cycle from sun-planet for 18/18/54); 'common': every STE in phase."""
    import numpy as np
    from casgear.spec import load_model
    from casgear.model import build_planetary
    from casgear.gears import planetary_tvms
    spec = load_model("paper-health")
    tvms = planetary_tvms(spec, warn=False)
    phi = np.linspace(0, 1, 7)
    n = tvms.n_planets
    for phasing in ("mesh", "common"):
        sys_ = build_planetary(spec.with_overrides({"mesh.ste_phasing": phasing}), tvms=tvms)
        S = sys_.excitation.sample(phi)
        sin_sp, sin_rp = S[2 * n], S[4 * n]
        if phasing == "common":
            np.testing.assert_allclose(sin_rp, np.sin(2 * np.pi * phi), atol=1e-12)
            np.testing.assert_allclose(sin_sp, sin_rp, atol=1e-12)
        else:
            g = tvms.phase_ring_planet[0]
            np.testing.assert_allclose(sin_rp, np.sin(2 * np.pi * (phi + g)), atol=1e-12)
            assert abs((g - tvms.phase_sun_planet[0]) % 1 - 0.5) < 1e-12
            np.testing.assert_allclose(sin_sp, -sin_rp, atol=1e-12)
