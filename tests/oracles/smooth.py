r"""Closed-form (or independently computed) oracles for smooth example systems.

* Forced linear oscillator ``x'' + 2 zeta w0 x' + w0^2 x = F cos(omega tau)``
  (parameters ``zeta, w0, F, omega``): periodic orbit, monodromy and
  multipliers in closed form.
* Stuart-Landau ``z' = (lam + i w) z - (1 + i beta) |z|^2 z`` with states
  ``(x, y) = (Re z, Im z)`` (parameters ``lam > 0, w, beta``): limit cycle
  radius ``sqrt(lam)``, period ``2 pi / |w - beta lam|``, monodromy and
  multipliers ``1, exp(-2 lam T)`` in closed form.
* van der Pol ``x'' - mu (1 - x^2) x' + x = 0`` (parameter ``mu``):
  period, start state and nontrivial multiplier at ``mu = 1`` computed here
  with an independent arbitrary-precision Taylor-series integrator (mpmath),
  stored to 16+ digits.

Conventions: parameters by NAME (dict or keywords); states ``(x, v)`` with
``v = dx/dtau`` (``(x, y)`` for Stuart-Landau); forced orbits start at
``tau = 0`` and repeat after ``k`` forcing periods; autonomous orbits start
at the documented phase condition.  Floquet multipliers are sorted by modulus
descending, ties by argument ascending.  numpy/scipy/mpmath only.
"""
from __future__ import annotations

import cmath
import math

import numpy as np

from ._common import sort_multipliers

__all__ = [
    "linear_orbit", "linear_monodromy", "linear_rhs",
    "stuart_landau_rhs", "stuart_landau_orbit",
    "van_der_pol_rhs", "VAN_DER_POL_MU1", "van_der_pol_taylor_orbit", "van_der_pol_period", "sort_multipliers",
]


def van_der_pol_period(mu: float, x0, T: float) -> float:
    """The period of van der Pol's cycle at any ``mu``, independently of
    casgear: scipy's DOP853 at rtol = atol = 1e-13 from a point ``x0`` of the
    cycle (an orbit's start: on the attracting cycle to ~1e-10, which moves the
    return time by as little), the time between the last two upward zero
    crossings of ``x`` (the integrator's event root finding) over ``2.5 T``
    (``T`` a guess of the period)."""
    from scipy.integrate import solve_ivp

    def up(t, y):
        return y[0]

    up.direction = 1
    sol = solve_ivp(lambda t, y: [y[1], mu * (1 - y[0] ** 2) * y[1] - y[0]], (0.0, 2.5 * T), list(x0),
                    method="DOP853", rtol=1e-13, atol=1e-13, events=up)
    te = sol.t_events[0]
    return float(te[-1] - te[-2])




def _get(p, kw, names):
    d = dict(p or {})
    d.update(kw)
    missing = [n for n in names if n not in d]
    if missing:
        raise KeyError(f"missing parameters {missing}; need {names} by name")
    return [float(d[n]) for n in names]


# ---------------------------------------------------------------------------------------
# forced linear oscillator
# ---------------------------------------------------------------------------------------
def linear_rhs(tau, y, p=None, **kw):
    """``(v, F cos(omega tau) - 2 zeta w0 v - w0^2 x)``."""
    z, w0, F, om = _get(p, kw, ("zeta", "w0", "F", "omega"))
    return np.array([y[1], F * math.cos(om * tau) - 2 * z * w0 * y[1] - w0 * w0 * y[0]])


def linear_monodromy(p=None, k=1, **kw):
    r"""Exact ``exp(A k T)``, ``A = [[0, 1], [-w0^2, -2 zeta w0]]``, ``T = 2 pi / omega``.

    Closed form ``exp(A t) = e^{-s t} [cosh(b t) I + sinh(b t)/b (A + s I)]``
    with ``s = zeta w0``, ``b = w0 sqrt(zeta^2 - 1)`` (complex for
    ``zeta < 1``; the limit ``sinh(bt)/b -> t`` is used at ``zeta = 1``).
    Returns ``(M, multipliers)``; the multipliers are ``exp(lambda k T)``,
    ``lambda = -s +- b``."""
    z, w0, F, om = _get(p, kw, ("zeta", "w0", "F", "omega"))
    t = k * 2 * math.pi / om
    s = z * w0
    b = w0 * cmath.sqrt(z * z - 1)
    ch = cmath.cosh(b * t)
    sh = cmath.sinh(b * t) / b if abs(b) > 0 else t
    A = np.array([[0.0, 1.0], [-w0 * w0, -2 * z * w0]])
    M = math.exp(-s * t) * (ch * np.eye(2) + sh * (A + s * np.eye(2)))
    M = np.real_if_close(M, tol=1e6).real if np.iscomplexobj(M) else M
    mu = np.array([cmath.exp((-s + b) * t), cmath.exp((-s - b) * t)])
    return np.asarray(M, float), sort_multipliers(mu)


def linear_orbit(p=None, k=1, **kw):
    r"""Periodic orbit of the forced linear oscillator (unique for ``zeta > 0``).

    ``x(tau) = Re[X e^{i omega tau}]``, ``X = F / (w0^2 - omega^2 + 2 i zeta w0 omega)``;
    returns dict ``x0 = (Re X, -omega Im X)`` (state at tau = 0), ``amplitude |X|``,
    ``phase`` (``x = |X| cos(omega tau - phase)``), ``T``, ``monodromy``, ``multipliers``
    (for ``k`` forcing periods)."""
    z, w0, F, om = _get(p, kw, ("zeta", "w0", "F", "omega"))
    X = F / complex(w0 * w0 - om * om, 2 * z * w0 * om)
    M, mu = linear_monodromy({"zeta": z, "w0": w0, "F": F, "omega": om}, k=k)
    return {"x0": np.array([X.real, -om * X.imag]), "amplitude": abs(X), "phase": -cmath.phase(X),
            "T": 2 * math.pi / om, "monodromy": M, "multipliers": mu}


# ---------------------------------------------------------------------------------------
# Stuart-Landau
# ---------------------------------------------------------------------------------------
def stuart_landau_rhs(tau, y, p=None, **kw):
    """Real form of ``z' = (lam + i w) z - (1 + i beta) |z|^2 z``, ``z = x + i y``."""
    lam, w, beta = _get(p, kw, ("lam", "w", "beta"))
    z = complex(y[0], y[1])
    dz = (lam + 1j * w) * z - (1 + 1j * beta) * abs(z) ** 2 * z
    return np.array([dz.real, dz.imag])


def stuart_landau_orbit(p=None, **kw):
    r"""Limit cycle of Stuart-Landau in closed form.

    In polar form ``r' = lam r - r^3``, ``theta' = w - beta r^2``: the cycle
    is ``r = sqrt(lam)``, angular velocity ``Om = w - beta lam``, period
    ``T = 2 pi / |Om|``.  Phase condition: start at ``y = 0, x > 0``, i.e.
    ``x0 = (sqrt(lam), 0)``.  Linearising, ``dr(T) = e^{-2 lam T} dr0`` and
    ``d theta(T) = d theta0 - 2 beta sqrt(lam) dr0 (1 - e^{-2 lam T}) / (2 lam)``,
    so with ``e = exp(-2 lam T)`` and ``dx = dr``, ``dy = sqrt(lam) dtheta`` the
    monodromy at ``x0`` is ``M = [[e, 0], [-beta (1 - e), 1]]`` (the
    formula holds for either sign of ``Om``).  Multipliers ``1, e``.
    """
    lam, w, beta = _get(p, kw, ("lam", "w", "beta"))
    if lam <= 0:
        raise ValueError("lam must be positive for a limit cycle")
    Om = w - beta * lam
    if Om == 0:
        raise ValueError("w - beta lam = 0: a circle of equilibria, no periodic orbit")
    T = 2 * math.pi / abs(Om)
    e = math.exp(-2 * lam * T)
    M = np.array([[e, 0.0], [-beta * (1 - e), 1.0]])
    return {"x0": np.array([math.sqrt(lam), 0.0]), "radius": math.sqrt(lam), "T": T,
            "angular_velocity": Om, "monodromy": M, "multipliers": sort_multipliers([1.0, e])}


# ---------------------------------------------------------------------------------------
# van der Pol
# ---------------------------------------------------------------------------------------
def van_der_pol_rhs(tau, y, p=None, **kw):
    """``(v, mu (1 - x^2) v - x)``."""
    (mu,) = _get(p, kw, ("mu",))
    return np.array([y[1], mu * (1 - y[0] ** 2) * y[1] - y[0]])


#: van der Pol limit cycle at mu = 1, computed by :func:`van_der_pol_taylor_orbit`
#: (mpmath, 40 digits, Taylor order 40; see README for the convergence check).
#: Phase condition: start where v = 0 and x > 0 (the maximum of x).
#: ``T`` period; ``x0`` start state; ``mu2`` nontrivial Floquet multiplier
#: ``exp(int_0^T mu (1 - x^2) dtau)``; ``trace_integral`` that integral.
VAN_DER_POL_MU1 = {
    "mu": 1.0,
    "T": 6.663286859323130189699682030482,
    "x0": (2.008619860874843136509640188363, 0.0),
    "trace_integral": -7.058932808798959179022184303002,
    "mu2": 8.596950636038051861197075087823e-4,
    # Floquet multipliers sorted by modulus descending: the trivial 1 and exp(trace_integral)
    "multipliers": (1.0, 8.596950636038051861197075087823e-4),
}
"""van der Pol limit cycle at ``mu = 1`` (phase condition ``v = 0, x > 0``).

Computed by :func:`van_der_pol_taylor_orbit` at 20/30/40 digits with Taylor
orders 20/30/40 (step 0.1): the three runs agree to all digits printed by
the lower precision (T to 20, 30 digits), so the 31 digits stored are
correct to the last digit or so.  Matches the literature value
``T = 6.663286859323130``.
"""


def van_der_pol_taylor_orbit(mu=1.0, dps=30, order=30, h=None, x_guess=2.0086, T_guess=6.6633):
    r"""Independent high-precision van der Pol limit cycle (mpmath Taylor series).

    Method: a fixed-step Taylor-series integrator of order ``order`` in
    ``mpmath`` at ``dps`` digits for the state and the trace integral
    ``I(tau) = int mu (1 - x^2)``.  Taylor coefficients by the exact
    recurrences ``x_{n+1} = v_n/(n+1)``,
    ``v_{n+1} = (mu (v_n - (x^2 v)_n) - x_n)/(n+1)`` (Cauchy products).
    Shooting: unknowns ``(x0, T)`` with the phase condition ``v(0) = 0``;
    equations ``x(T) = x0, v(T) = 0``, solved by Newton with the exact
    variational equations integrated alongside (also by Taylor series).

    Returns dict ``T, x0, trace_integral, mu2`` as mpmath numbers.
    """
    import mpmath as mp

    with mp.workdps(dps):
        mu = mp.mpf(mu)

        def taylor(y, hstep):
            """One Taylor step for (x, v, I, X1, V1, X2, V2): state, trace integral,
            and the two columns of the variational matrix."""
            x = [y[0]]
            v = [y[1]]
            I_ = [y[2]]
            cols = [([y[3]], [y[4]]), ([y[5]], [y[6]])]
            xx = []    # coefficients of x^2
            xxv = []   # of x^2 v
            xv = []    # of x v
            for n in range(order):
                xx.append(mp.fsum(x[j] * x[n - j] for j in range(n + 1)))
                xxv.append(mp.fsum(xx[j] * v[n - j] for j in range(n + 1)))
                xv.append(mp.fsum(x[j] * v[n - j] for j in range(n + 1)))
                xn1 = v[n] / (n + 1)
                vn1 = (mu * (v[n] - xxv[n]) - x[n]) / (n + 1)
                In1 = mu * ((1 if n == 0 else 0) - xx[n]) / (n + 1)
                for (X, V) in cols:
                    # X' = V, V' = mu (1 - x^2) V - 2 mu x v X - X
                    xxV = mp.fsum(xx[j] * V[n - j] for j in range(n + 1))
                    xvX = mp.fsum(xv[j] * X[n - j] for j in range(n + 1))
                    X.append(V[n] / (n + 1))
                    V.append((mu * (V[n] - xxV) - 2 * mu * xvX - X[n]) / (n + 1))
                x.append(xn1)
                v.append(vn1)
                I_.append(In1)
            series = [x, v, I_, cols[0][0], cols[0][1], cols[1][0], cols[1][1]]
            # Horner by hand: mpmath's polyval changed its coefficient order convention (1.4 deprecates
            # descending order without asc=, which older versions do not accept)
            return [_horner(s, hstep) for s in series]

        def shoot(x0, T):
            n = int(mp.ceil(T / (h if h is not None else mp.mpf("0.1"))))
            hs = T / n
            y = [x0, mp.mpf(0), mp.mpf(0), mp.mpf(1), mp.mpf(0), mp.mpf(0), mp.mpf(1)]
            for _ in range(n):
                y = taylor(y, hs)
            return y

        x0, T = mp.mpf(x_guess), mp.mpf(T_guess)
        for _ in range(12):
            y = shoot(x0, T)
            F = mp.matrix([y[0] - x0, y[1]])
            xT, vT = y[0], y[1]
            fT = [vT, mu * (1 - xT ** 2) * vT - xT]   # vector field at the end
            J = mp.matrix([[y[3] - 1, fT[0]], [y[4], fT[1]]])
            d = mp.lu_solve(J, -F)
            x0 += d[0]
            T += d[1]
            if max(abs(d[0]), abs(d[1])) < mp.mpf(10) ** (-dps + 5):
                break
        y = shoot(x0, T)
        return {"T": T, "x0": x0, "trace_integral": y[2], "mu2": mp.exp(y[2]),
                "residual": max(abs(y[0] - x0), abs(y[1]))}


def _horner(coeffs, t):
    """``sum_k coeffs[k] t^k`` (ascending coefficients) in the current mpmath precision."""
    import mpmath as mp

    acc = mp.mpf(0)
    for c in reversed(coeffs):
        acc = acc * t + c
    return acc
