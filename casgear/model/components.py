"""Acausal building blocks of a lumped torsional model: bodies, couplings, loads.

This layer knows no gears.  A *body* carries one line-of-action coordinate
``u = r theta`` (``r`` the radius that maps its rotation ``theta`` to a
displacement), a *coupling* is a spring-damper acting on a deflection that is
a linear form of body coordinates, a *load* is a torque on a body, a
*ground* is a body that does not move.  :mod:`casgear.model.lagrange` turns a
set of them into ``M q'' = forcing`` by Lagrange's method.

Units are whatever the caller uses consistently: SI (kg m^2, m, N/m, N s/m,
N m) or the dimensionless units of DESIGN.md (masses over ``m_e``, lengths
over ``b_c``, stiffness over ``k_ref``, time ``tau = w_n t``).  Stiffness,
backlash, transmission error and damping may be CasADi expressions (of
symbolic parameters and excitation signals); inertias and the coefficients of
the deflection map must be numbers, so the mass matrix is constant and the
rigid modes are found numerically.

Conventions
-----------
* Deflection ``d = sum_j a_j u_j - e(t)``; a positive ``d`` beyond the
  backlash presses the *drive* flank, a negative one the *back* flank.
* Coupling force ``F = k(t) f(d) + c d'`` with the dead zone ``f`` of
  half-width ``b``; the force on body ``j`` is ``-a_j F``.
* Potential ``V = k(t) W(d)`` with ``W' = f`` (``W = f^2/2`` for the exact
  dead zone), Rayleigh function ``D = c d'^2 / 2``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Mapping

import casadi as ca

from casgear.errors import InputError

__all__ = [
    "Body",
    "Ground",
    "Coupling",
    "Mesh",
    "Load",
    "BACKLASH_LAWS",
    "dead_zone",
    "dead_zone_potential",
    "contact_state",
]

#: Force laws of a coupling: ``"none"`` linear spring (no backlash), ``"exact"``
#: dead zone by ``if_else``, ``"smooth"`` C-infinity dead zone of stated width,
#: ``"drive"`` drive flank always in contact (``f = d - b``; used for statics);
#: ``"exact_if_else"`` the exact law written with nested ``if_else`` (reference);
#: ``"mode"`` one smooth branch of the exact law, chosen by the coupling's
#: ``mode`` (+1 drive flank, 0 separated, -1 back flank; the orbit layer's
#: multi-segment collocation, see :class:`casgear.model.system.Switching`).
BACKLASH_LAWS = ("none", "exact", "exact_if_else", "smooth", "drive", "mode")


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _check_number(what: str, value: Any, *, unit: str, positive: bool = False, nonneg: bool = False) -> None:
    """Validate a numeric (non-symbolic) argument; symbolic ones pass."""
    if not _is_number(value):
        return
    if not math.isfinite(value):
        raise InputError(f"{what} = {value!r} ({unit}): must be finite")
    if positive and not value > 0:
        raise InputError(f"{what} = {value!r} ({unit}): must be > 0")
    if nonneg and value < 0:
        raise InputError(f"{what} = {value!r} ({unit}): must be >= 0")


@dataclass(frozen=True)
class Body:
    """A rigid body with one rotational coordinate, expressed along a line of
    action as ``u = radius * theta``.

    Parameters
    ----------
    name : str
    inertia : float
        Polar moment of inertia ``I`` (kg m^2, or dimensionless), > 0.
    radius : float
        Radius ``r`` mapping the rotation to the coordinate ``u = r theta``
        (m, or 1 for a coordinate that already is a displacement), > 0.
    carried_mass : float
        Mass that moves with ``u`` as a point mass at radius ``r`` (kg), >= 0;
        e.g. the planets orbiting with the carrier.

    Notes
    -----
    Kinetic energy ``T = m u'^2 / 2`` with the line-of-action mass
    ``m = I / r^2 + carried_mass``.
    """

    name: str
    inertia: float
    radius: float = 1.0
    carried_mass: float = 0.0

    def __post_init__(self):
        for what, v in (("inertia", self.inertia), ("radius", self.radius), ("carried_mass", self.carried_mass)):
            if not _is_number(v):
                raise InputError(f"body {self.name!r}: {what} = {v!r}: must be a number (masses are constant)")
        _check_number(f"body {self.name!r}: inertia", self.inertia, unit="kg m^2", positive=True)
        _check_number(f"body {self.name!r}: radius", self.radius, unit="m", positive=True)
        _check_number(f"body {self.name!r}: carried_mass", self.carried_mass, unit="kg", nonneg=True)

    @property
    def mass(self) -> float:
        """Line-of-action mass ``I / r^2 + carried_mass``."""
        return self.inertia / self.radius ** 2 + self.carried_mass


@dataclass(frozen=True)
class Ground:
    """A body that does not move (e.g. the fixed ring gear).  Terms of a
    coupling on a ground contribute nothing to the deflection."""

    name: str


@dataclass(frozen=True)
class Coupling:
    """A spring-damper with optional backlash between bodies.

    Parameters
    ----------
    name : str
    terms : mapping of body name -> float
        Coefficients ``a_j`` of the deflection ``d = sum a_j u_j - e``.
        Names of :class:`Ground` bodies are allowed (their ``u`` is 0).
    stiffness : float or CasADi expression
        ``k(t)`` (N/m or dimensionless); a number must be > 0.  Time
        dependence enters through excitation signals in the expression.
    law : {"none", "exact", "smooth", "drive"}
        Backlash law, see :func:`dead_zone`.
    backlash : float or CasADi expression
        Half-width ``b`` of the dead zone (m or dimensionless), >= 0.
    smooth_width : float
        Width ``eps`` of the smoothed corners for ``law="smooth"`` (> 0).
    error, error_rate : float or CasADi expression
        Transmission error ``e(t)`` and its time derivative ``e'(t)``.
    damping : float or CasADi expression
        Viscous coefficient ``c`` on the deflection rate (N s/m), >= 0.
    mode : float or CasADi expression, optional
        For ``law="mode"`` only: the branch of the dead zone, +1 (drive
        flank, ``f = d - b``), 0 (separated, ``f = 0``) or -1 (back flank,
        ``f = d + b``); usually a symbol that a solver sets per segment.
    """

    name: str
    terms: Mapping[str, float]
    stiffness: Any
    law: str = "none"
    backlash: Any = 0.0
    smooth_width: float = 0.0
    error: Any = 0.0
    error_rate: Any = 0.0
    damping: Any = 0.0
    mode: Any = None

    def __post_init__(self):
        if not self.terms:
            raise InputError(f"coupling {self.name!r}: terms is empty; give at least one body coefficient")
        for b, a in self.terms.items():
            if not _is_number(a) or not math.isfinite(a):
                raise InputError(f"coupling {self.name!r}: coefficient of body {b!r} = {a!r}: must be a finite number")
        if self.law not in BACKLASH_LAWS:
            raise InputError(f"coupling {self.name!r}: law = {self.law!r}: must be one of "
                            + ", ".join(repr(x) for x in BACKLASH_LAWS))
        _check_number(f"coupling {self.name!r}: stiffness", self.stiffness, unit="N/m", positive=True)
        _check_number(f"coupling {self.name!r}: backlash", self.backlash, unit="m", nonneg=True)
        _check_number(f"coupling {self.name!r}: damping", self.damping, unit="N s/m", nonneg=True)
        if self.law == "smooth":
            if not _is_number(self.smooth_width) or not self.smooth_width > 0:
                raise InputError(f"coupling {self.name!r}: smooth_width = {self.smooth_width!r} (m): "
                                "must be a number > 0 for law 'smooth'")
        if self.law == "mode":
            if self.mode is None:
                raise InputError(f"coupling {self.name!r}: law 'mode' needs mode= (+1, 0, -1 or a symbol)")
            if _is_number(self.mode) and self.mode not in (-1, 0, 1):
                raise InputError(f"coupling {self.name!r}: mode = {self.mode!r}: must be +1, 0 or -1")

    def force_law(self, d):
        """``f(d)``, the elastic deflection beyond the backlash."""
        return dead_zone(d, self.backlash, self.law, self.smooth_width, mode=self.mode)

    def potential_law(self, d):
        """``W(d) = int_0^d f``, so that ``V = k W(d)``."""
        return dead_zone_potential(d, self.backlash, self.law, self.smooth_width, mode=self.mode)


#: A gear mesh is a coupling; the alias names the intent.
Mesh = Coupling


@dataclass(frozen=True)
class Load:
    """An external torque on a body.

    Parameters
    ----------
    name : str
    body : str
        Name of the (non-grounded) body it acts on.
    torque : float or CasADi expression
        Torque (N m) in the positive sense of the body's coordinate; the
        generalized force on ``u`` is ``multiplier * torque / radius``.
    multiplier : float or CasADi expression
        A common factor (e.g. a symbolic load parameter); loads that share
        the same multiplier expression are combined into one term of the
        generated code.
    """

    name: str
    body: str
    torque: Any
    multiplier: Any = 1.0

    def __post_init__(self):
        if _is_number(self.torque) and not math.isfinite(self.torque):
            raise InputError(f"load {self.name!r}: torque = {self.torque!r} (N m): must be finite")


def dead_zone(d, b, law: str = "exact", width: float = 0.0, *, mode=None):
    """Backlash force law ``f(d)``.

    Parameters
    ----------
    d : CasADi expression or float
        Deflection.
    b : CasADi expression or float
        Half-width of the dead zone (same unit as ``d``).
    law : {"none", "exact", "smooth", "drive"}
        ``"none"``: ``f = d`` (no backlash).  ``"exact"``: ``d - b`` for
        ``d > b``, 0 for ``|d| <= b``, ``d + b`` for ``d < -b``, written as
        ``max(d - b, 0) + min(d + b, 0)`` (identical values, branch-free
        code); ``"exact_if_else"`` is the same law with nested ``if_else``.  ``"smooth"``: ``d + (sqrt((d-b)^2 + eps^2) -
        sqrt((d+b)^2 + eps^2)) / 2``: odd, C-infinity, within ``eps/2`` of
        the exact law (the largest error, at the corners ``d = +-b``); away
        from them the error falls off as ``eps^2 b / (2 (d^2 - b^2))``.
        ``"drive"``: ``f = d - b`` (drive flank in
        permanent contact; the static solution).  ``"mode"``: the branch
        ``mode`` of the exact law, ``m^2 d - m b`` (``d - b``, ``0``,
        ``d + b`` for ``m = +1, 0, -1``): smooth in ``d``, and equal to
        ``"exact"`` bit for bit wherever ``m = contact_state(d, b)``.
    width : float
        ``eps`` for ``"smooth"``.
    mode : CasADi expression or number
        ``m`` for ``"mode"``.
    """
    if law == "none":
        return d
    if law == "drive":
        return d - b
    if law == "exact":
        # max(d - b, 0) + min(d + b, 0) equals the if_else form
        # if_else(d > b, d - b, if_else(d < -b, d + b, 0)) exactly (one of the two
        # terms is an exact 0 for b >= 0) and compiles to two branch-free
        # min/max instructions; the tests compare both forms bit for bit.
        return ca.fmax(d - b, 0) + ca.fmin(d + b, 0)
    if law == "exact_if_else":
        return ca.if_else(d > b, d - b, ca.if_else(d < -b, d + b, 0))
    if law == "mode":
        if mode is None:
            raise InputError("backlash law 'mode': give mode= (+1 drive, 0 separated, -1 back flank)")
        # branch-free; for m = +-1 the arithmetic is the exact law's (m*m*d = d,
        # d - m*b = d -+ b exactly in IEEE), for m = 0 it is a (signed) zero
        return mode * mode * d - mode * b
    if law == "smooth":
        e2 = width * width
        return d + 0.5 * (ca.sqrt((d - b) ** 2 + e2) - ca.sqrt((d + b) ** 2 + e2))
    raise InputError(f"backlash law {law!r}: must be one of " + ", ".join(repr(x) for x in BACKLASH_LAWS))


def _G(x, eps):
    # G' = sqrt(x^2 + eps^2); G odd
    r = ca.sqrt(x * x + eps * eps)
    return 0.5 * (x * r + eps * eps * ca.asinh(x / eps))


def dead_zone_potential(d, b, law: str = "exact", width: float = 0.0, *, mode=None):
    """``W(d) = int_0^d f(s) ds`` for the laws of :func:`dead_zone`, so that
    ``V = k W(d)`` has ``dV/dd = k f(d)`` exactly (W is C^1 for every law;
    for ``"mode"`` the branch's own integral, ``W = m^2 d^2 / 2 - m b d``)."""
    if law == "none":
        return 0.5 * d * d
    if law == "drive":
        return 0.5 * d * d - b * d
    if law in ("exact", "exact_if_else"):
        f = dead_zone(d, b, law)
        return 0.5 * f * f
    if law == "mode":
        if mode is None:
            raise InputError("backlash law 'mode': give mode= (+1 drive, 0 separated, -1 back flank)")
        return 0.5 * mode * mode * d * d - mode * b * d
    if law == "smooth":
        return 0.5 * d * d + 0.5 * (_G(d - b, width) - _G(d + b, width) + 2 * _G(b, width))
    raise InputError(f"backlash law {law!r}: must be one of " + ", ".join(repr(x) for x in BACKLASH_LAWS))


def contact_state(d, b, law: str = "exact"):
    """+1 drive flank (``d > b``), -1 back flank (``d < -b``), 0 separated.
    Without backlash (``law="none"``) the sign of ``d`` (0 only at ``d = 0``)."""
    if law == "none":
        return ca.sign(d)
    return ca.if_else(d > b, 1, ca.if_else(d < -b, -1, 0))
