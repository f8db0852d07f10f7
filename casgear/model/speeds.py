"""Operating speeds of a planetary model: Omega -> mesh frequency (Hz) -> input speed (rpm).

One place for the conversion every figure over Omega, every diagnostic
spectrum and every table in physical units needs.  It reads only what the
model layer records in ``System.meta`` (``scales["f_n"]`` and
``gear_set``, :func:`casgear.model.planetary.build_planetary`), so any
analysis layer can use it without knowing gears.

Kinematics (ring fixed, carrier in, sun out; DESIGN.md)
-------------------------------------------------------
* mesh frequency ``f_m = Omega f_n`` with ``f_n = w_n / (2 pi)`` the model's
  natural-frequency scale (``Omega = w_m / w_n``);
* carrier (input): ``f_c = f_m / z_r`` -- with the ring fixed, one carrier
  revolution passes the ``z_r`` ring teeth through every planet's ring mesh;
* sun (output): ``f_s = f_c (1 + z_r / z_s)`` (the ratio ``1 + z_r/z_s = 4``
  of the default 18/18/54 set); relative to the carrier the sun turns at
  ``f_s - f_c = f_m / z_s``, so one sun tooth meets a given planet every
  ``z_s`` mesh cycles;
* planet-pass frequency ``N f_c``: a planet passes a point of the ring.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from casgear.errors import InputError

__all__ = ["Speeds", "operating_speeds", "omega_for", "gear_set"]


def gear_set(system) -> Mapping[str, Any]:
    """``system.meta["gear_set"]`` and the scales, checked.

    Raises
    ------
    InputError
        A system that is not a planetary model built by
        :func:`casgear.model.build_planetary` (no gear-set metadata).
    """
    meta = getattr(system, "meta", None)
    gs = meta.get("gear_set") if isinstance(meta, Mapping) else None
    scales = meta.get("scales") if isinstance(meta, Mapping) else None
    if not isinstance(gs, Mapping) or not isinstance(scales, Mapping) or "f_n" not in scales:
        name = getattr(system, "name", type(system).__name__)
        raise InputError(f"system {name!r}: has no gear-set metadata (meta['gear_set'], meta['scales']['f_n']); "
                         f"operating speeds need a planetary model built by casgear.model.build_planetary")
    return gs


@dataclass(frozen=True)
class Speeds:
    """The operating speeds of one or several Omega values (arrays of one shape).

    Attributes
    ----------
    omega : ndarray
        Dimensionless mesh frequency ``Omega = w_m / w_n``.
    mesh_hz : ndarray
        Mesh frequency ``f_m`` (Hz).
    carrier_hz, carrier_rpm : ndarray
        Input (carrier) rotation frequency (Hz, rpm).
    sun_hz, sun_rpm : ndarray
        Output (sun) rotation frequency (Hz, rpm).
    planet_pass_hz : ndarray
        ``N f_c`` (Hz): a planet passes a fixed point of the ring.
    sun_tooth_hz : ndarray
        ``f_m / z_s`` (Hz): one sun tooth (a chipped one) meets a given
        planet; it meets one of the ``N`` planets ``N`` times as often.
    """

    omega: np.ndarray
    mesh_hz: np.ndarray
    carrier_hz: np.ndarray
    carrier_rpm: np.ndarray
    sun_hz: np.ndarray
    sun_rpm: np.ndarray
    planet_pass_hz: np.ndarray
    sun_tooth_hz: np.ndarray

    def as_dict(self) -> dict[str, Any]:
        """Plain floats (scalar input) or lists."""
        out = {}
        for k in self.__dataclass_fields__:
            v = np.asarray(getattr(self, k))
            out[k] = float(v) if v.ndim == 0 else v.tolist()
        return out


def operating_speeds(system, omega) -> Speeds:
    """Mesh frequency (Hz) and rotation speeds of a planetary model at ``Omega``.

    Parameters
    ----------
    system : casgear.System
        A planetary model (:func:`casgear.model.build_planetary`).
    omega : float or array_like
        Dimensionless mesh frequency(ies), > 0 and finite.

    Returns
    -------
    Speeds
        Arrays of the shape of ``omega`` (0-d for a scalar).

    Raises
    ------
    InputError
        A system without gear-set metadata, an Omega that is not a finite
        number > 0.

    Examples
    --------
    >>> s = operating_speeds(system, 1.0)          # doctest: +SKIP
    >>> float(s.mesh_hz), float(s.carrier_rpm)     # default model: w_n/2pi = 9660 Hz
    (9659.8..., 10733.1...)
    """
    gs = gear_set(system)
    try:
        om = np.asarray(omega, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"omega = {omega!r} (-): must be a number or an array of numbers > 0") from None
    if om.size and not (np.all(np.isfinite(om)) and np.all(om > 0)):
        bad = om[~(np.isfinite(om) & (om > 0))].ravel()[0]
        raise InputError(f"omega = {bad!r} (-): the dimensionless mesh frequency must be a finite number > 0")
    f_n = float(system.meta["scales"]["f_n"])
    zs, zr, n = int(gs["teeth_sun"]), int(gs["teeth_ring"]), int(gs["n_planets"])
    fm = om * f_n
    fc = fm / zr
    fs = fc * (1.0 + zr / zs)
    return Speeds(omega=om, mesh_hz=fm, carrier_hz=fc, carrier_rpm=60.0 * fc, sun_hz=fs, sun_rpm=60.0 * fs,
                  planet_pass_hz=n * fc, sun_tooth_hz=fm / zs)


def omega_for(system, *, mesh_hz=None, carrier_rpm=None) -> np.ndarray:
    """The inverse of :func:`operating_speeds`: Omega for a mesh frequency
    (Hz) or an input (carrier) speed (rpm); give exactly one.

    Raises
    ------
    InputError
        Neither or both given, or values that are not finite numbers > 0.
    """
    gs = gear_set(system)
    if (mesh_hz is None) == (carrier_rpm is None):
        raise InputError("omega_for: give exactly one of mesh_hz (Hz) or carrier_rpm (rpm)")
    key, unit, val = ("mesh_hz", "Hz", mesh_hz) if mesh_hz is not None else ("carrier_rpm", "rpm", carrier_rpm)
    try:
        v = np.asarray(val, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{key} = {val!r} ({unit}): must be a number > 0") from None
    if not (np.all(np.isfinite(v)) and np.all(v > 0)):
        raise InputError(f"{key} = {val!r} ({unit}): must be a finite number > 0")
    f_n = float(system.meta["scales"]["f_n"])
    fm = v if key == "mesh_hz" else v / 60.0 * int(gs["teeth_ring"])
    out = fm / f_n
    return out if out.ndim else np.asarray(float(out))

