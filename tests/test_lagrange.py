"""The acausal layer and Lagrange's equations: exact small systems, dead zones,
rigid-mode elimination, and bad input."""
import casadi as ca
import numpy as np
import pytest

from casgear.model.components import Body, Coupling, Ground, Load, dead_zone, dead_zone_potential
from casgear.model.lagrange import Assembly, derive, null_space
from casgear.errors import InputError


def _num(expr, syms, vals):
    return np.array(ca.Function("f", syms, [expr])(*vals)).ravel()


def test_two_masses_reduced_mass_and_forcing():
    m1, m2, k, c = 2.0, 3.0, 5.0, 0.1
    asm = Assembly([Body("a", m1), Body("b", m2)], [Coupling("k", {"a": 1, "b": -1}, stiffness=k, damping=c)],
                   [Load("F", "a", 1.0), Load("G", "b", -1.0)])
    eq = derive(asm)
    assert eq.coordinates == ("k",)
    assert eq.mass_matrix[0, 0] == pytest.approx(m1 * m2 / (m1 + m2), rel=1e-14)
    K, C = eq.linearize()
    assert K[0, 0] == pytest.approx(k) and C[0, 0] == pytest.approx(c)
    # q'' = u_a'' - u_b'' from the free-body equations
    q, qd = 0.3, -0.7
    F = k * q + c * qd
    expect = (1 - F) / m1 - (-1 + F) / m2
    got = _num(eq.accelerations(), [eq.q, eq.qd], [q, qd])[0]
    assert got == pytest.approx(expect, rel=1e-13)


def test_rigid_mode_is_null_space_and_chain_matches_free_body_equations():
    # three bodies, two springs, grounded nothing: one rigid mode (1, 1, 1)/sqrt(3)
    m = np.array([1.0, 2.0, 4.0])
    k = [3.0, 7.0]
    asm = Assembly([Body(f"b{i}", m[i]) for i in range(3)],
                   [Coupling("k1", {"b0": 1, "b1": -1}, stiffness=k[0]),
                    Coupling("k2", {"b1": 1, "b2": -1}, stiffness=k[1])],
                   [Load("in", "b0", 2.0), Load("out", "b2", -2.0)])
    R = asm.rigid_modes()
    assert R.shape == (3, 1)
    assert np.allclose(np.abs(R.ravel()), 1 / np.sqrt(3))
    eq = derive(asm)
    assert eq.n_dof == 2 and eq.coordinates == ("k1", "k2")
    rng = np.random.default_rng(1)
    for _ in range(5):
        u = rng.normal(size=3)
        d1, d2 = u[0] - u[1], u[1] - u[2]
        udd = np.array([2.0 - k[0] * d1, k[0] * d1 - k[1] * d2, k[1] * d2 - 2.0]) / m
        want = np.array([udd[0] - udd[1], udd[1] - udd[2]])
        got = _num(eq.accelerations(), [eq.q, eq.qd], [[d1, d2], [0, 0]])
        assert np.allclose(got, want, rtol=1e-13, atol=1e-13)
    # no zero eigenvalue left
    K, _ = eq.linearize()
    lam = np.linalg.eigvals(np.linalg.solve(eq.mass_matrix, K))
    assert lam.real.min() > 0.1


def test_schur_complement_formula():
    asm = Assembly([Body("a", 1.5), Body("b", 0.5, radius=2.0, carried_mass=0.25)],
                   [Coupling("k", {"a": 1, "b": -0.5}, stiffness=1.0)])
    eq = derive(asm)
    M = eq.mass_matrix_full
    Mr = M[:1, :1] - M[:1, 1:] @ np.linalg.solve(M[1:, 1:], M[1:, :1])
    assert np.allclose(eq.mass_matrix, Mr, rtol=1e-14)
    # independent: reduced mass of q = u_a - 0.5 u_b with masses m_a, m_b
    ma, mb = 1.5, 0.5 / 4 + 0.25
    assert eq.mass_matrix[0, 0] == pytest.approx(1 / (1 / ma + 0.25 / mb), rel=1e-13)


def test_grounded_coupling_has_no_rigid_mode():
    asm = Assembly([Body("a", 2.0)], [Coupling("k", {"a": 1.0, "wall": 1.0}, stiffness=8.0)], grounds=[Ground("wall")])
    eq = derive(asm)
    assert eq.coordinates == ("a",) and eq.R.shape == (1, 0)
    K, _ = eq.linearize()
    assert K[0, 0] == pytest.approx(8.0)


@pytest.mark.parametrize("law", ["exact", "smooth", "none"])
def test_constitutive_forces_equal_potential_derivatives(law):
    p = ca.SX.sym("p", 3)
    s = ca.SX.sym("s", 2)

    def asm():
        return Assembly(
            [Body("a", 1.0), Body("b", 2.0, radius=0.5), Body("c", 0.7, carried_mass=0.3)],
            [Coupling("ab", {"a": 1, "b": -1, "c": -0.9}, stiffness=s[0], law=law, backlash=p[0],
                      smooth_width=0.2, damping=p[1], error=0.3 * s[1], error_rate=p[2] * s[1]),
             Coupling("bc", {"b": 1, "c": -0.8, "g": 1}, stiffness=1 + s[1] ** 2, law=law, backlash=p[0],
                      smooth_width=0.2, damping=2 * p[1])],
            [Load("l", "a", 1.3, multiplier=p[2]), Load("m", "c", -0.4)], grounds=[Ground("g")])
    e1 = derive(asm(), forces="constitutive")
    e2 = derive(asm(), forces="potential")
    rng = np.random.default_rng(7)
    f1 = ca.Function("f1", [e1.q, e1.qd, p, s], [e1.accelerations()])
    f2 = ca.Function("f2", [e2.q, e2.qd, p, s], [e2.accelerations()])
    for _ in range(20):
        args = [rng.normal(size=e1.n_dof) * 2, rng.normal(size=e1.n_dof), [abs(rng.normal()), 0.3, 1.1],
                rng.normal(size=2)]
        assert np.allclose(np.array(f1(*args)), np.array(f2(*args)), rtol=1e-12, atol=1e-12)


def test_dead_zone_forms_identical_and_smooth_law_close():
    d = ca.SX.sym("d")
    b = ca.SX.sym("b")
    f_mm = ca.Function("f", [d, b], [dead_zone(d, b, "exact")])
    f_if = ca.Function("f", [d, b], [dead_zone(d, b, "exact_if_else")])
    rng = np.random.default_rng(3)
    bs = np.r_[0.0, 0.5, 2.0, rng.random(20) * 3]
    for bv in bs:
        ds = np.r_[rng.normal(size=50) * 3, bv, -bv, np.nextafter(bv, 10), np.nextafter(-bv, -10), 0.0]
        a = np.array(f_mm(ds[None, :], bv)).ravel()
        c = np.array(f_if(ds[None, :], bv)).ravel()
        assert np.array_equal(a, c)
        ref = np.where(ds > bv, ds - bv, np.where(ds < -bv, ds + bv, 0.0))
        assert np.array_equal(a, ref)
    eps = 0.1
    f_s = ca.Function("f", [d, b], [dead_zone(d, b, "smooth", eps)])
    ds = np.linspace(-5, 5, 2001)
    err = np.abs(np.array(f_s(ds[None, :], 1.5)).ravel() - np.where(ds > 1.5, ds - 1.5, np.where(ds < -1.5, ds + 1.5, 0)))
    assert err.max() <= eps / 2 + 1e-12
    assert err.max() > 0.4 * eps  # the stated width is what it is, not much less
    far = np.abs(ds) > 3
    assert np.all(err[far] <= eps ** 2 * 1.5 / (2 * (ds[far] ** 2 - 1.5 ** 2)) * 1.01 + 1e-15)


@pytest.mark.parametrize("law", ["exact", "smooth", "none", "drive"])
def test_potential_derivative_is_force_law(law):
    d = ca.SX.sym("d")
    W = dead_zone_potential(d, 0.7, law, 0.15)
    dW = ca.Function("dW", [d], [ca.gradient(W, d)])
    f = ca.Function("f", [d], [dead_zone(d, 0.7, law, 0.15)])
    W0 = ca.Function("W", [d], [W])
    xs = np.linspace(-3, 3, 301)
    assert np.allclose(np.array(dW(xs[None, :])), np.array(f(xs[None, :])), atol=1e-12)
    assert abs(float(W0(0.0))) < 1e-14
    # W = integral of f (trapezoid on a fine grid)
    fine = np.linspace(0, 2.5, 20001)
    fv = np.array(f(fine[None, :])).ravel()
    integral = np.sum(0.5 * (fv[1:] + fv[:-1]) * np.diff(fine))
    assert float(W0(2.5)) == pytest.approx(integral, abs=1e-7)


def test_null_space_of_full_rank_is_empty():
    assert null_space(np.eye(3)).shape == (3, 0)
    assert null_space(np.zeros((0, 2))).shape == (2, 2)


@pytest.mark.parametrize("make, words", [
    (lambda: Body("s", -1.0), ["body 's'", "inertia", "-1.0", "> 0"]),
    (lambda: Body("s", 1.0, radius=0.0), ["radius", "0.0", "> 0"]),
    (lambda: Body("s", 1.0, carried_mass=-2.0), ["carried_mass", ">= 0"]),
    (lambda: Coupling("m", {"a": 1}, stiffness=0.0), ["coupling 'm'", "stiffness", "0.0", "> 0"]),
    (lambda: Coupling("m", {"a": 1}, stiffness=1.0, backlash=-0.1), ["backlash", "-0.1", ">= 0"]),
    (lambda: Coupling("m", {"a": 1}, stiffness=1.0, damping=-1.0), ["damping", ">= 0"]),
    (lambda: Coupling("m", {"a": 1}, stiffness=1.0, law="soft"), ["law", "'soft'", "'exact'"]),
    (lambda: Coupling("m", {"a": 1}, stiffness=1.0, law="smooth"), ["smooth_width", "> 0"]),
    (lambda: Coupling("m", {}, stiffness=1.0), ["terms is empty"]),
    (lambda: Assembly([Body("a", 1.0)], [Coupling("m", {"b": 1}, stiffness=1.0)]), ["unknown body 'b'"]),
    (lambda: Assembly([Body("a", 1.0)], [], [Load("l", "x", 1.0)]), ["load 'l'", "'x'"]),
    (lambda: Assembly([Body("a", 1.0), Body("a", 2.0)], []), ["used twice"]),
    (lambda: derive(Assembly([Body("a", 1.0), Body("b", 1.0)], [Coupling("m", {"a": 1, "b": -1}, stiffness=1.0)]),
                    rigid=np.array([[1.0], [0.0]])), ["rigid mode deflects"]),
])
def test_bad_components_rejected(make, words):
    with pytest.raises(InputError) as err:
        make()
    msg = str(err.value)
    assert "\n" not in msg
    for w in words:
        assert w in msg, (w, msg)
