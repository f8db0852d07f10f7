r"""Forced Duffing oscillator: period-1 resonance branch and its folds.

Equation
--------
``x'' + delta x' + alpha x + beta x^3 = gamma cos(omega tau)``, states
``(x, v)``, parameters by name ``delta, alpha, beta, gamma, omega`` (the
names of casgear's example), orbit starting at ``tau = 0``, period
``T = 2 pi / omega``.

Method: harmonic balance (Galerkin), spectrally accurate
---------------------------------------------------------
``x = a0 + sum_{n=1}^H (a_n cos(n omega tau) + b_n sin(n omega tau))``.  The
residual is projected onto the same ``2H + 1`` Fourier modes with an
``N = 4H + 4`` point rule, which is exact (alias-free) for the cubic term,
so the only error is the truncation at ``H`` harmonics; it decays
geometrically (the orbit is analytic).  Newton with the analytic Jacobian.

Folds (saddle-node, multiplier +1) are solved with the bordered system in
the unknowns ``(c, phi, omega)``:

``R(c, omega) = 0,  J(c, omega) phi = 0,  l^T phi = 1``

(``J = dR/dc``), by Newton with its exact Jacobian (second derivatives are
analytic for the cubic); quadratic convergence.  The fold frequencies
converge geometrically in ``H``: for the default case the change from
``H = 15`` to ``H = 31`` is below 1e-15 (see :data:`CASE` and the README).

Multipliers of branch points are computed by shooting: DOP853 at
``rtol = 1e-13, atol = 1e-15`` on the state plus the variational equations
from the harmonic-balance state at ``tau = 0``; accuracy ~1e-10 (checked by
Liouville ``det M = exp(-delta T)`` and by the multiplier +1 at the folds).
numpy/scipy only.
"""
from __future__ import annotations

import math

import numpy as np
from scipy.integrate import solve_ivp

from ._common import sort_multipliers

__all__ = ["PARAM_NAMES", "rhs", "HB", "hb_orbit", "hb_fold", "monodromy_dop853", "shooting_fold", "sort_multipliers",
           "CASE"]

PARAM_NAMES = ("delta", "alpha", "beta", "gamma", "omega")


def _get(p, kw, need_omega=True):
    d = dict(p or {})
    d.update(kw)
    names = PARAM_NAMES if need_omega else PARAM_NAMES[:4]
    missing = [n for n in names if n not in d]
    if missing:
        raise KeyError(f"missing parameters {missing}; need {names} by name")
    return {n: float(d[n]) for n in names}




def rhs(tau, y, p=None, **kw):
    """``(v, gamma cos(omega tau) - delta v - alpha x - beta x^3)``."""
    q = _get(p, kw)
    return np.array([y[1], q["gamma"] * math.cos(q["omega"] * tau) - q["delta"] * y[1]
                     - q["alpha"] * y[0] - q["beta"] * y[0] ** 3])


class HB:
    """Harmonic-balance discretisation with ``H`` harmonics (all, not only odd ones)."""

    def __init__(self, H):
        self.H = H
        self.n = 2 * H + 1
        N = 4 * H + 4
        self.N = N
        th = 2 * np.pi * np.arange(N) / N
        E = np.ones((N, self.n))
        P = np.full((self.n, N), 1.0 / N)
        D = np.zeros((self.n, self.n))
        for k in range(1, H + 1):
            E[:, 2 * k - 1] = np.cos(k * th)
            E[:, 2 * k] = np.sin(k * th)
            P[2 * k - 1] = 2.0 / N * np.cos(k * th)
            P[2 * k] = 2.0 / N * np.sin(k * th)
            D[2 * k - 1, 2 * k] = k      # d/dth (a cos + b sin) = k b cos - k a sin
            D[2 * k, 2 * k - 1] = -k
        self.E, self.P, self.D, self.D2 = E, P, D, D @ D
        self.f = np.zeros(self.n)
        self.f[1] = 1.0                  # cos(omega tau)

    def residual(self, c, om, q):
        x = self.E @ c
        L = om * om * self.D2 + q["delta"] * om * self.D + q["alpha"] * np.eye(self.n)
        return L @ c + q["beta"] * (self.P @ x ** 3) - q["gamma"] * self.f

    def jac(self, c, om, q):
        x = self.E @ c
        L = om * om * self.D2 + q["delta"] * om * self.D + q["alpha"] * np.eye(self.n)
        return L + 3 * q["beta"] * (self.P * (x * x)) @ self.E

    def d_omega(self, c, om, q):
        return (2 * om * self.D2 + q["delta"] * self.D) @ c

    def state0(self, c, om):
        """``(x, v)`` at tau = 0."""
        k = np.arange(1, self.H + 1)
        return np.array([c[0] + c[1::2].sum(), om * (k * c[2::2]).sum()])

    def embed(self, c_small):
        """Coefficients of a smaller HB padded with zeros to this size."""
        c = np.zeros(self.n)
        c[:len(c_small)] = c_small
        return c

    def solve(self, c, om, q, tol=1e-14, maxit=50):
        c = np.array(c, float)
        for _ in range(maxit):
            R = self.residual(c, om, q)
            dc = np.linalg.solve(self.jac(c, om, q), -R)
            c = c + dc
            if np.max(np.abs(dc)) < tol * max(1.0, np.max(np.abs(c))):
                break
        return c


def _guess_linear(q, om, H):
    """First-harmonic guess from the linearised oscillator."""
    hb = HB(H)
    X = q["gamma"] / complex(q["alpha"] - om * om, q["delta"] * om)
    c = np.zeros(hb.n)
    c[1], c[2] = X.real, -X.imag
    return c


def hb_orbit(p=None, H=25, c_guess=None, x_guess=None, **kw):
    """Period-1 orbit at ``omega = p['omega']`` by harmonic balance.

    Start from ``c_guess`` (coefficients, any size <= 2H+1), else from a
    one-harmonic amplitude ``x_guess = (a1, b1)``, else from the linear
    response.  Returns dict ``x0`` (state at tau = 0), ``coeffs``,
    ``residual`` (max |R|), ``H``."""
    q = _get(p, kw)
    hb = HB(H)
    om = q["omega"]
    if c_guess is not None:
        c = hb.embed(np.asarray(c_guess, float))
    elif x_guess is not None:
        c = np.zeros(hb.n)
        c[1], c[2] = x_guess
    else:
        c = _guess_linear(q, om, H)
    c = hb.solve(c, om, q)
    return {"x0": hb.state0(c, om), "coeffs": c, "residual": float(np.max(np.abs(hb.residual(c, om, q)))),
            "H": H, "omega": om}


def hb_fold(p=None, omega_guess=None, c_guess=None, H=25, tol=1e-15, maxit=40, **kw):
    r"""Fold (saddle-node) of the period-1 branch by harmonic balance.

    Newton on ``R(c, om) = 0, J(c, om) phi = 0, l^T phi = 1`` with the exact
    Jacobian; ``l`` is the initial null vector estimate (smallest right
    singular vector of ``J`` at the guess).  Returns dict ``omega``,
    ``x0`` (state at tau = 0), ``coeffs``, ``residual``, ``H``, ``steps``."""
    q = _get(p, kw, need_omega=False)
    hb = HB(H)
    n = hb.n
    om = float(omega_guess)
    c = hb.solve(hb.embed(np.asarray(c_guess, float)), om, q)
    phi = np.linalg.svd(hb.jac(c, om, q))[2][-1]
    l_vec = phi.copy()
    steps = 0
    for it in range(maxit):
        steps += 1
        x = hb.E @ c
        y = hb.E @ phi
        J = hb.jac(c, om, q)
        F = np.r_[hb.residual(c, om, q), J @ phi, l_vec @ phi - 1.0]
        A = np.zeros((2 * n + 1, 2 * n + 1))
        A[:n, :n] = J
        A[:n, 2 * n] = hb.d_omega(c, om, q)
        A[n:2 * n, :n] = 6 * q["beta"] * (hb.P * (x * y)) @ hb.E
        A[n:2 * n, n:2 * n] = J
        A[n:2 * n, 2 * n] = (2 * om * hb.D2 + q["delta"] * hb.D) @ phi
        A[2 * n, n:2 * n] = l_vec
        dz = np.linalg.solve(A, -F)
        c, phi, om = c + dz[:n], phi + dz[n:2 * n], om + dz[2 * n]
        if np.max(np.abs(dz)) < tol * 10 and it > 1:
            break
    res = float(np.max(np.abs(hb.residual(c, om, q))))
    return {"omega": om, "x0": hb.state0(c, om), "coeffs": c, "residual": res, "H": H, "steps": steps}


def monodromy_dop853(x0, p=None, rtol=1e-13, atol=1e-15, **kw):
    """End state and monodromy over one period from ``x0`` at tau = 0
    (DOP853 on the state and the variational equations).  Returns
    ``(x_T, M, multipliers)``."""
    q = _get(p, kw)
    d, a, b, g, w = (q[n] for n in PARAM_NAMES)

    def f(t, y):
        x, v = y[0], y[1]
        X = y[2:].reshape(2, 2)
        A = np.array([[0.0, 1.0], [-a - 3 * b * x * x, -d]])
        return np.r_[v, g * math.cos(w * t) - d * v - a * x - b * x ** 3, (A @ X).ravel()]

    y0 = np.r_[np.asarray(x0, float), np.eye(2).ravel()]
    s = solve_ivp(f, (0.0, 2 * math.pi / w), y0, method="DOP853", rtol=rtol, atol=atol)
    M = s.y[2:, -1].reshape(2, 2)
    return s.y[:2, -1], M, sort_multipliers(np.linalg.eigvals(M))


def shooting_fold(p=None, x_guess=None, omega_guess=None, fd=1e-6, tol=1e-11, maxit=12, **kw):
    r"""Fold by shooting (independent of harmonic balance; for cross-checks).

    Newton on ``P(x0; omega) - x0 = 0, det(M - I) = 0`` in ``(x, v, omega)``
    with DOP853 (rtol 1e-13) maps; exact ``M - I`` block, central finite
    differences (step ``fd``) for the omega column and the gradient of
    ``det(M - I)``.  Accuracy ~1e-9 in omega (limited by the integrator).
    Returns dict ``omega, x0, multipliers, residual``."""
    q = _get(p, kw, need_omega=False)
    z = np.r_[np.asarray(x_guess, float), float(omega_guess)]

    def G(zz):
        xT, M, _ = monodromy_dop853(zz[:2], dict(q, omega=zz[2]))
        return np.r_[xT - zz[:2], np.linalg.det(M - np.eye(2))], M

    for _ in range(maxit):
        F, M = G(z)
        J = np.zeros((3, 3))
        J[:2, :2] = M - np.eye(2)
        for j in range(3):
            e = np.zeros(3)
            e[j] = fd
            d = (G(z + e)[0] - G(z - e)[0]) / (2 * fd)
            if j == 2:
                J[:, 2] = d
            else:
                J[2, j] = d[2]
        dz = np.linalg.solve(J, -F)
        z = z + dz
        if np.max(np.abs(dz)) < tol:
            break
    F, M = G(z)
    return {"omega": float(z[2]), "x0": z[:2], "multipliers": sort_multipliers(np.linalg.eigvals(M)),
            "residual": float(np.max(np.abs(F)))}


CASE: dict = {
    "description": "hardening Duffing (alpha = 1, beta = 1) with delta = 0.2, gamma = 0.5: the period-1 "
                   "resonance curve bends to the right with two folds; between them three period-1 orbits "
                   "coexist (large stable, middle saddle, small stable).",
    "params": {"delta": 0.2, "alpha": 1.0, "beta": 1.0, "gamma": 0.5},
    # folds by harmonic balance, H = 25 (unchanged to the last digit from H = 11 up to H = 31)
    "folds": [
        {"name": "lower (small-amplitude branch ends: jump up when omega decreases)", "omega": 1.4230561001645887,
         "x0": [-0.65127204271395, 0.4319627023537923], "multipliers": [1.0, 0.41351761],
         "guess": {"omega": 1.4233, "a1b1": [-0.6358, 0.2726]}},
        {"name": "upper (large-amplitude branch ends: jump down when omega increases)", "omega": 1.6576704518580696,
         "x0": [-0.13585564059502037, 2.271439315319269], "multipliers": [1.0, 0.46856797],
         "guess": {"omega": 1.6576, "a1b1": [0.1716, 1.4783]}},
    ],
    # branch points (H = 25; multipliers by DOP853 rtol 1e-13 on the variational equations, ~1e-10),
    # sorted by first-harmonic amplitude at each omega
    "branch": [{'omega': 0.8,
                'x0': [0.6803481990207567, 0.14484420104630852],
                'first_harmonic_amplitude': 0.6801373322150102,
                'multipliers': [(-0.38239117263254874-0.24830740513215557j), (-0.38239117263254874+0.24830740513215557j)],
                'stable': True},
               {'omega': 1.2,
                'x0': [0.905591106931124, 0.7425817544195183],
                'first_harmonic_amplitude': 1.0501080763142867,
                'multipliers': [(-0.06389478938254878-0.5889289117271884j), (-0.06389478938254878+0.5889289117271884j)],
                'stable': True},
               {'omega': 1.5,
                'x0': [0.7290945605004269, 1.7440023884164284],
                'first_harmonic_amplitude': 1.3716407213510053,
                'multipliers': [(0.394784313568351-0.5261414565335124j), (0.394784313568351+0.5261414565335124j)],
                'stable': True},
               {'omega': 1.5,
                'x0': [-0.8115387312543261, 1.1328965437723801],
                'first_harmonic_amplitude': 1.0872964635866134,
                'multipliers': [(1.7003840877170635+0j), (0.25445985389321857+0j)],
                'stable': False},
               {'omega': 1.5,
                'x0': [-0.42144708606824366, 0.17469194421211676],
                'first_harmonic_amplitude': 0.435893321958803,
                'multipliers': [(0.024359457017382263-0.6573325668005945j), (0.024359457017382263+0.6573325668005945j)],
                'stable': True},
               {'omega': 2.0,
                'x0': [-0.1648858219972947, 0.04435102396890274],
                'first_harmonic_amplitude': 0.16633522350469154,
                'multipliers': [(-0.7295184738344689-0.03592892185032731j), (-0.7295184738344689+0.03592892185032731j)],
                'stable': True}],
}
