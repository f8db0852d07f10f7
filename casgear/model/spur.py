"""The single-degree-of-freedom spur gear pair with backlash, TVMS and STE.

``x'' + 2 zeta x' + k(tau) f(x) = F_m + F_e Omega^2 cos(Omega tau)``

(Kahraman & Singh's dimensionless form): ``x`` the dynamic transmission
error over a length scale, ``f`` the backlash dead zone of half-width
``b``, ``k(tau)`` the mesh stiffness over its mean as a periodic function of
the mesh phase ``phi = tau Omega / (2 pi)``, ``F_m`` the mean load and
``F_e Omega^2 cos(Omega tau)`` the STE excitation.  Built through the same
acausal layer as the planetary set: one body of unit mass, one mesh, two loads.
"""
from __future__ import annotations

import math
from typing import Any, Callable

import casadi as ca
import numpy as np

from casgear.model.components import Body, Coupling, Load, contact_state
from casgear.model.lagrange import Assembly, derive, switching_hints
from casgear.model.system import Excitation, System
from casgear.errors import InputError

__all__ = ["CosineStiffness", "SpurExcitation", "build_spur_pair", "SPUR_PARAMS"]

#: Parameters of the spur-pair System (all dimensionless).
SPUR_PARAMS = ("omega", "zeta", "backlash", "F_m", "F_e")


class CosineStiffness:
    """Picklable ``k(phi) = mean + amplitude cos(2 pi harmonic phi)``."""

    def __init__(self, mean: float = 1.0, amplitude: float = 0.2, harmonic: int = 1):
        if not mean > 0 or not 0 <= abs(amplitude) < mean:
            raise InputError(f"CosineStiffness mean = {mean!r}, amplitude = {amplitude!r} (-): need mean > 0 and "
                            "|amplitude| < mean so the stiffness stays > 0")
        self.mean, self.amplitude, self.harmonic = float(mean), float(amplitude), int(harmonic)

    def __call__(self, phi):
        return self.mean + self.amplitude * np.cos(2 * np.pi * self.harmonic * np.asarray(phi, dtype=float))


class SpurExcitation:
    """Picklable evaluate: rows ``k(phi)`` and ``cos(2 pi phi)``."""

    def __init__(self, stiffness: float | Callable[[np.ndarray], np.ndarray]):
        self.stiffness = stiffness

    def __call__(self, phi):
        phi = np.atleast_1d(np.asarray(phi, dtype=float))
        if callable(self.stiffness):
            k = np.broadcast_to(np.asarray(self.stiffness(phi), dtype=float), phi.shape)
        else:
            k = np.full(phi.shape, float(self.stiffness))
        return np.vstack([k, np.cos(2 * np.pi * phi)])


def build_spur_pair(*, stiffness: float | Callable = None, period_cycles: int = 1, backlash: str = "exact",
                    smooth_width: float = 0.05, omega: float = 1.0, zeta: float = 0.05, b: float = 1.0,
                    F_m: float = 0.1, F_e: float = 0.0, name: str = "spur_pair") -> System:
    """The single-DOF spur pair as a System.

    Parameters
    ----------
    stiffness : float or callable, optional
        ``k(phi)`` over the mean (dimensionless), a number (constant) or a
        picklable callable of the mesh phase in cycles, periodic with
        ``period_cycles``.  Default :class:`CosineStiffness` ``(1, 0.2)``.
    period_cycles : int
        Period of ``k`` in mesh cycles.
    backlash : {"exact", "smooth", "none"}
    smooth_width : float
        ``eps`` of the smoothed dead zone (units of ``x``).
    omega, zeta, b, F_m, F_e : float
        Defaults of the symbolic parameters ``omega``, ``zeta``,
        ``backlash``, ``F_m``, ``F_e``.

    Returns
    -------
    System
        States ``x, x_dot``; excitation ``(k, cos_phase)``; outputs
        ``dte`` (= x), ``force`` (``k f(x) + 2 zeta x'``), ``contact``.

    Raises
    ------
    InputError
        Negative damping, backlash or frequency, stiffness that is not > 0.
    """
    if backlash not in ("exact", "smooth", "none"):
        raise InputError(f"backlash = {backlash!r}: must be 'exact', 'smooth' or 'none'")
    for what, v, cond, allowed in (("omega", omega, omega > 0, "> 0"), ("zeta", zeta, zeta >= 0, ">= 0"),
                                   ("b", b, b >= 0, ">= 0"), ("smooth_width", smooth_width, smooth_width > 0, "> 0")):
        if not (math.isfinite(v) and cond):
            raise InputError(f"build_spur_pair {what} = {v!r} (-): must be {allowed}")
    if not (isinstance(period_cycles, int) and period_cycles >= 1):
        raise InputError(f"build_spur_pair period_cycles = {period_cycles!r}: must be an integer >= 1")
    stiffness = CosineStiffness() if stiffness is None else stiffness
    exc_fn = SpurExcitation(stiffness)
    kk = exc_fn(np.linspace(0, period_cycles, 256 * period_cycles, endpoint=False))[0]
    if not np.all(np.isfinite(kk)) or kk.min() <= 0:
        raise InputError(f"build_spur_pair stiffness: values in [{kk.min():g}, {kk.max():g}] (-); must be > 0")

    p = ca.SX.sym("p", len(SPUR_PARAMS))
    P = {k: p[i] for i, k in enumerate(SPUR_PARAMS)}
    s = ca.SX.sym("s", 2)
    tau = ca.SX.sym("tau")
    asm = Assembly(
        [Body("x", 1.0)],
        [Coupling("mesh", {"x": 1.0}, stiffness=s[0], law=backlash, backlash=P["backlash"],
                  smooth_width=float(smooth_width) if backlash == "smooth" else 0.0, damping=2 * P["zeta"])],
        [Load("mean", "x", 1.0, multiplier=P["F_m"]),
         Load("ste", "x", 1.0, multiplier=P["F_e"] * P["omega"] ** 2 * s[1])])
    eq = derive(asm)
    x, xdot = eq.first_order()
    args, argn = [tau, x, p, s], ["tau", "x", "p", "s"]
    rhs = ca.Function(f"{name}_rhs", args, [ca.cse(xdot)], argn, ["xdot"])
    period = ca.Function(f"{name}_period", [p], [2 * ca.pi / P["omega"]], ["p"], ["T"])
    d = eq.deflections[0]
    outs = ca.vertcat(d, eq.forces[0], contact_state(d, P["backlash"], "none" if backlash == "none" else "exact"))
    outputs = ca.Function(f"{name}_out", args, [outs], argn, ["y"])
    energy = ca.Function(f"{name}_energy", args, [eq.T, eq.V, eq.power_loads, eq.power_error, eq.power_dissipated],
                         argn, ["T", "V", "P_loads", "P_error", "P_dissipated"])
    return System(
        name=name, states=("x", "x_dot"), params=SPUR_PARAMS,
        defaults=np.array([omega, zeta, b, F_m, F_e], dtype=float),
        rhs=rhs, period=period,
        excitation=Excitation(names=("k", "cos_phase"), period_cycles=period_cycles, evaluate=exc_fn),
        outputs=outputs, output_names=("dte", "force", "contact"),
        output_units={"dte": "-", "force": "-", "contact": "+1 drive flank, 0 separated, -1 back flank"},
        meta={"kind": "spur_pair", "backlash_law": backlash,
              "smooth_width": float(smooth_width) if backlash == "smooth" else None,
              "equation": "x'' + 2 zeta x' + k(tau) f(x) = F_m + F_e Omega^2 cos(Omega tau)"},
        param_bounds={"omega": (1e-9, np.inf), "zeta": (0.0, np.inf), "backlash": (0.0, np.inf)},
        energy=energy,
        switching_hints=switching_hints(asm, eq, tau=tau, p=p, s=s, name=name),
    )
