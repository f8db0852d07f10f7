"""Model files: load, validate, convert units, apply ``--set`` overrides.

A model file is TOML.  Every key that is not SI names its unit
(``module_mm``, ``face_width_mm``, ``youngs_modulus_GPa``); values are
converted to SI exactly once, here, and stored under SI names, the file key
without its unit (``module``, ``face_width``, ``youngs_modulus``: see
:func:`si_key`), so a name never lies about its unit.  The rest of casgear
works in SI (or, after the model layer, in the dimensionless units of
DESIGN.md).

The schema below is the single source of truth: ``models/README.md`` is
generated from it (``python -m casgear.spec --markdown``) and every error
message names the key, the value, the unit and what is allowed.
"""
from __future__ import annotations

import dataclasses
import difflib
import hashlib
import json
import math
import numbers
import os
import re
import tomllib
from dataclasses import dataclass, field
from fractions import Fraction
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

from casgear.errors import SpecError

__all__ = [
    "SpecError",
    "Field",
    "SCHEMA",
    "SI_KEYS",
    "si_key",
    "ModelSpec",
    "load_model",
    "parse_overrides",
    "schema_markdown",
    "mesh_phasing",
    "phasing_text",
    "nearest_tooth_sets",
    "fault_period_text",
]


@dataclass(frozen=True)
class Field:
    """One key of the schema.

    Parameters
    ----------
    kind : {"float", "int", "str", "bool", "float_or_full"}
    unit : str
        Unit of the value as written in the file ("-" if dimensionless).
    default : object
        Default value in file units.
    doc : str
        One-line description.
    si : float
        Factor converting the file value to SI.
    min, max : float, optional
        Bounds in file units; ``min_open`` / ``max_open`` make them strict.
    choices : sequence of str, optional
        Allowed values for ``kind == "str"``.
    pattern : str, optional
        Regular expression a ``kind == "str"`` value must match as a whole
        (``re.fullmatch``); ``pattern_doc`` says it in words.
    """

    kind: str
    unit: str
    default: Any
    doc: str
    si: float = 1.0
    min: float | None = None
    max: float | None = None
    min_open: bool = False
    max_open: bool = False
    choices: Sequence[str] | None = None
    pattern: str | None = None
    pattern_doc: str | None = None

    def allowed(self) -> str:
        if self.choices is not None:
            return "one of " + ", ".join(repr(c) for c in self.choices)
        if self.pattern is not None:
            return self.pattern_doc or f"a string matching {self.pattern}"
        parts = []
        if self.min is not None:
            parts.append(("> " if self.min_open else ">= ") + f"{self.min:g}")
        if self.max is not None:
            parts.append(("< " if self.max_open else "<= ") + f"{self.max:g}")
        what = {"float": "a number", "int": "an integer", "str": "a string",
                "bool": "true or false",
                "float_or_full": "a number or \"full\""}[self.kind]
        return what + (" " + " and ".join(parts) if parts else "")


#: What a model name may be: it names output files (``<name>.timeseries.parquet``,
#: a sweep's ``<name>/`` subdirectory), so it must never be a path (no ``/``, no
#: ``..``, no leading dot) nor empty.  Letters (any script), digits, spaces and
#: ``. _ + - ( )``, starting with a letter or digit, at most 120 characters.
NAME_PATTERN = r"(?!.*\.\.)[^\W_][\w .+()-]{0,119}"
NAME_RULE = ("a name of 1 to 120 letters, digits, spaces and . _ + - ( ), starting with a letter or digit, "
             "without '..' (it names output files, never a path)")

F = Field
#: The schema: section -> key -> Field.  File units; ``si`` converts.
SCHEMA: dict[str, dict[str, Field]] = {
    "meta": {
        "name": F("str", "-", "unnamed", "Model name, used in figure titles, result metadata and output file names "
                  "(`<name>.poincare.csv`), so it can never name a path.", pattern=NAME_PATTERN,
                  pattern_doc=NAME_RULE),
        "description": F("str", "-", "", "Free text: where the values come from."),
    },
    "gears": {
        "module_mm": F("float", "mm", 3.0, "Normal module m.", 1e-3, 0.0, 100.0, min_open=True),
        "pressure_angle_deg": F("float", "deg", 20.0, "Pressure angle alpha0 of the rack.", math.pi / 180, 10.0, 35.0),
        "addendum_coeff": F("float", "-", 1.0, "Addendum coefficient ha*.", 1.0, 0.0, 2.0, min_open=True),
        "clearance_coeff": F("float", "-", 0.25, "Bottom clearance coefficient c*.", 1.0, 0.0, 1.0),
        "tip_radius_coeff": F("float", "-", 0.38, "Cutter (rack) tip radius coefficient rho_a0*.", 1.0, 0.0, 0.6),
        "face_width_mm": F("float", "mm", 20.0, "Face width L of every gear.", 1e-3, 0.0, 2000.0, min_open=True),
        "teeth_sun": F("int", "-", 18, "Number of teeth of the sun z_s.", 1, 6, 1000),
        "teeth_planet": F("int", "-", 18, "Number of teeth of each planet z_p.", 1, 6, 1000),
        "teeth_ring": F("int", "-", 54, "Number of teeth of the ring z_r (must equal z_s + 2 z_p).", 1, 12, 3000),
        "shift_sun": F("float", "-", 0.0, "Profile shift coefficient x of the sun.", 1.0, -1.0, 1.5),
        "shift_planet": F("float", "-", 0.0, "Profile shift coefficient x of the planets.", 1.0, -1.0, 1.5),
        "shift_ring": F("float", "-", 0.0, "Profile shift coefficient x of the ring (positive thins the internal tooth).", 1.0, -1.0, 1.5),
        "bore_radius_sun_mm": F("float", "mm", 10.0, "Bore (shaft) radius of the sun, for the fillet-foundation term.", 1e-3, 0.0, 1e4, min_open=True),
        "bore_radius_planet_mm": F("float", "mm", 10.0, "Bore (pin) radius of the planets, for the fillet-foundation term.", 1e-3, 0.0, 1e4, min_open=True),
    },
    "planets": {
        "count": F("int", "-", 3, "Number of equally spaced planets N.", 1, 1, 32),
    },
    "material": {
        "youngs_modulus_GPa": F("float", "GPa", 206.0, "Young's modulus E.", 1e9, 0.0, 2000.0, min_open=True),
        "poisson_ratio": F("float", "-", 0.3, "Poisson's ratio nu.", 1.0, 0.0, 0.5, max_open=True),
        "density_kg_per_m3": F("float", "kg/m^3", 7850.0, "Density, used when inertias are derived from discs.", 1.0, 0.0, 1e5, min_open=True),
    },
    "bodies": {
        "sun_inertia_kg_m2": F("float", "kg m^2", 1.311e-4, "Polar moment of inertia of the sun I_s.", 1.0, 0.0, 1e6, min_open=True),
        "planet_inertia_kg_m2": F("float", "kg m^2", 1.311e-4, "Polar moment of inertia of each planet I_p.", 1.0, 0.0, 1e6, min_open=True),
        "planet_mass_kg": F("float", "kg", 0.3596, "Mass of each planet m_p (orbits with the carrier).", 1.0, 0.0, 1e6),
        "carrier_inertia_kg_m2": F("float", "kg m^2", 2.0e-3, "Polar moment of inertia of the carrier I_c, without the planets.", 1.0, 0.0, 1e6, min_open=True),
    },
    "load": {
        "input_torque_N_m": F("float", "N m", 100.0, "Input torque T_c on the carrier; the sun carries T_s = T_c z_s/(z_s + z_r).", 1.0, 0.0, 1e7),
    },
    "mesh": {
        "damping_ratio_sun_planet": F("float", "-", 0.05, "Mesh damping ratio zeta of the sun-planet meshes.", 1.0, 0.0, 2.0),
        "damping_ratio_ring_planet": F("float", "-", 0.05, "Mesh damping ratio zeta of the ring-planet meshes.", 1.0, 0.0, 2.0),
        "ste_amplitude_sun_planet_um": F("float", "um", 2.0, "Static transmission error amplitude e_a of the sun-planet meshes.", 1e-6, 0.0, 1e4),
        "ste_amplitude_ring_planet_um": F("float", "um", 2.0, "Static transmission error amplitude e_a of the ring-planet meshes.", 1e-6, 0.0, 1e4),
        "ste_phase_deg": F("float", "deg", 0.0, "Phase phi of the static transmission error (both meshes).", math.pi / 180, -360.0, 360.0),
        "ste_phasing": F("str", "-", "mesh", "Phase of each mesh's static transmission error: 'mesh' (follows that mesh's own stiffness phase, Parker & Lin phasing) or 'common' (every mesh sin(w_m t + phi), no mesh phase).", choices=("mesh", "common")),
        "ring_foundation": F("str", "-", "none", "Fillet-foundation term for the internal ring tooth: 'none' (rigid rim) or 'sainsot' (external formula applied to the ring, an approximation).", choices=("none", "sainsot")),
    },
    "dynamics": {
        "omega": F("float", "-", 1.0, "Default dimensionless mesh frequency Omega = w_m / w_n.", 1.0, 0.0, 100.0, min_open=True),
        "backlash": F("float", "-", 2.0, "Default dimensionless backlash half-width b = b_real / b_c.", 1.0, 0.0, 1e4),
        "length_scale_m": F("float", "m", 1e-5, "Length scale b_c of the dimensionless form.", 1.0, 0.0, 1.0, min_open=True),
    },
    "fault": {
        "type": F("str", "-", "none", "Fault kind.", choices=("none", "tip_chip")),
        "gear": F("str", "-", "sun", "Gear that carries the chipped tooth.", choices=("sun", "planet")),
        "planet": F("int", "-", 1, "Which planet (1..N) carries the chip when gear = 'planet'.", 1, 1, 32),
        "tooth": F("int", "-", 0, "Index of the chipped tooth on its gear (0-based).", 1, 0, 3000),
        "depth_mm": F("float", "mm", 1.5, "Chip depth below the tip circle on the loaded flank at the end face (point A), radial.", 1e-3, 0.0, 1e3),
        "length_mm": F("float", "mm", 20.0, "Chip length along the tip edge of the loaded flank (point B), from the end face.", 1e-3, 0.0, 2000.0),
        "width_mm": F("float_or_full", "mm", "full", "Chip width across the tip land at the end face (point C); \"full\" = the whole tip land.", 1e-3, 0.0, 1e3),
    },
    "numerics": {
        "points_per_cycle": F("int", "-", 256, "Samples of the TVMS per mesh cycle in tables and figures.", 1, 8, 1 << 16),
        "quadrature_points": F("int", "-", 64, "Gauss-Legendre points per integral of the potential energy method.", 1, 4, 4096),
    },
}
del F


#: File-unit suffix of a key, by the unit its Field states.
_UNIT_SUFFIX = {"mm": "_mm", "um": "_um", "m": "_m", "deg": "_deg", "GPa": "_GPa", "kg": "_kg",
                "kg m^2": "_kg_m2", "kg/m^3": "_kg_per_m3", "N m": "_N_m"}


def si_key(key: str, fld: Field) -> str:
    """The SI name of a file key: the key without its unit suffix
    (``module_mm`` -> ``module``, ``pressure_angle_deg`` -> ``pressure_angle``,
    ``sun_inertia_kg_m2`` -> ``sun_inertia``); a key in SI or dimensionless
    already is its own SI name."""
    suffix = _UNIT_SUFFIX.get(fld.unit)
    return key[: -len(suffix)] if suffix and key.endswith(suffix) else key


#: ``SI_KEYS[section][file key] = SI name``.
SI_KEYS: dict[str, dict[str, str]] = {sec: {k: si_key(k, f) for k, f in fields.items()}
                                      for sec, fields in SCHEMA.items()}


@dataclass(frozen=True)
class ModelSpec:
    """A validated model.

    Attributes
    ----------
    raw : mapping section -> file key -> value
        The file-unit values after overrides, under the file's keys
        (``raw['gears']['module_mm'] == 3.0``).  The model hash covers these.
    values : mapping section -> SI name -> value
        The same values in SI under SI names (``values['gears']['module'] ==
        0.003``, ``values['gears']['pressure_angle']`` in radians); see
        :data:`SI_KEYS`.
    source : str
        Where the model came from.
    """

    raw: Mapping[str, Mapping[str, Any]]
    values: Mapping[str, Mapping[str, Any]]
    source: str = "<dict>"

    def get(self, dotted: str) -> Any:
        """The value of ``"section.key"``.

        An SI name (``"gears.module"``) gives the SI value; a file key whose
        name carries no unit (``"gears.teeth_sun"``, ``"dynamics.omega"``)
        is its own SI name.  A unit-suffixed file key (``"gears.module_mm"``)
        is refused with the SI name to use (its file value is
        ``spec.raw["gears"]["module_mm"]``): a key must not be read in
        another unit than the one it names.

        Raises
        ------
        SpecError
            Unknown section or key, or a unit-suffixed file key.
        """
        sec, _, key = dotted.partition(".")
        if sec not in self.values:
            raise SpecError(f"{dotted}: unknown section [{sec}]{_suggest(sec, SCHEMA)}")
        vals = self.values[sec]
        if key in vals:
            return vals[key]
        if key in SI_KEYS[sec]:
            raise SpecError(f"{dotted}: a file key in {SCHEMA[sec][key].unit}; the SI value is "
                            f"{sec}.{SI_KEYS[sec][key]}, the file value spec.raw[{sec!r}][{key!r}]")
        raise SpecError(f"{dotted}: unknown key{_suggest(key, list(vals))}; SI names of [{sec}]: {', '.join(vals)}")

    @property
    def name(self) -> str:
        return self.raw["meta"]["name"]

    @property
    def fault_period_cycles(self) -> int:
        """Mesh cycles per excitation period: 1 healthy, else the chipped
        gear's tooth count (``z_s`` or ``z_p``; :func:`fault_period_text`)."""
        if not self.has_fault:
            return 1
        g = self.raw["gears"]
        return int(g["teeth_sun"] if self.raw["fault"]["gear"] == "sun" else g["teeth_planet"])

    @property
    def has_fault(self) -> bool:
        return self.raw["fault"]["type"] != "none"

    def model_hash(self) -> str:
        """SHA-256 (first 16 hex digits) of the canonical file-unit values."""
        blob = json.dumps(self.raw, sort_keys=True, default=str).encode()
        return hashlib.sha256(blob).hexdigest()[:16]

    def with_overrides(self, overrides: Sequence[str] | Mapping[str, Any]) -> "ModelSpec":
        """A new spec with ``section.key=value`` overrides applied and validated."""
        data = {s: dict(v) for s, v in self.raw.items()}
        _apply_overrides(data, overrides)
        return _build(data, self.source)

    def to_dict(self) -> dict[str, dict[str, Any]]:
        return {s: dict(v) for s, v in self.raw.items()}


def _suggest(name: str, options: Sequence[str]) -> str:
    close = difflib.get_close_matches(name, list(options), n=1, cutoff=0.5)
    return f"; did you mean {close[0]!r}?" if close else ""


def _check_value(sec: str, key: str, value: Any, fld: Field, where: str) -> Any:
    label = f"{where}{sec}.{key} = {value!r} ({fld.unit})"
    kind = fld.kind
    if kind == "float_or_full":
        if isinstance(value, str):
            if value != "full":
                raise SpecError(f"{label}: must be {fld.allowed()}")
            return value
        kind = "float"
    if kind == "bool":
        if not isinstance(value, bool):
            raise SpecError(f"{label}: wrong type {type(value).__name__}, must be {fld.allowed()}")
        return value
    if kind == "str":
        if not isinstance(value, str):
            raise SpecError(f"{label}: wrong type {type(value).__name__}, must be {fld.allowed()}")
        value = str(value)
        if fld.choices is not None and value not in fld.choices:
            raise SpecError(f"{label}: must be {fld.allowed()}{_suggest(value, fld.choices)}")
        if fld.pattern is not None and re.fullmatch(fld.pattern, value) is None:
            raise SpecError(f"{label}: must be {fld.allowed()}")
        return value
    # numbers: Python's and numpy's alike (np.int64(18) is an integer), never a bool
    is_bool = isinstance(value, bool) or type(value).__name__ == "bool_"
    if kind == "int":
        if is_bool or not (isinstance(value, numbers.Integral)
                           or (isinstance(value, numbers.Real) and float(value).is_integer())):
            raise SpecError(f"{label}: wrong type {type(value).__name__}, must be {fld.allowed()}")
        value = int(value)
    elif kind == "float":
        if is_bool or not isinstance(value, numbers.Real):
            raise SpecError(f"{label}: wrong type {type(value).__name__}, must be {fld.allowed()}")
        value = float(value)
        if not math.isfinite(value):
            raise SpecError(f"{label}: must be finite, {fld.allowed()}")
    lo, hi = fld.min, fld.max
    if lo is not None and (value < lo or (fld.min_open and value == lo)):
        raise SpecError(f"{label}: must be {fld.allowed()}")
    if hi is not None and (value > hi or (fld.max_open and value == hi)):
        raise SpecError(f"{label}: must be {fld.allowed()}")
    return value


# --------------------------------------------------------------------------------------
# the gear set's arithmetic: assembly, mesh phasing, the fault period
# --------------------------------------------------------------------------------------

def mesh_phasing(teeth_sun: int, planets: int) -> tuple[str, tuple[float, ...]]:
    """The phasing of the sun-planet meshes of ``planets`` equally spaced
    planets (Parker & Lin 2004).

    Planet ``i`` (0-based, counted in the sense of the carrier's rotation)
    sits at ``psi_i = 2 pi i / N``; a sun tooth passes from one planet to the
    next in ``z_s / N`` mesh cycles, so the mesh of planet ``i`` runs
    ``gamma_i = (-i z_s / N) mod 1`` cycles from the first planet's
    (``casgear.gears.geometry`` uses the same sign).  For an assemblable set
    ``z_r / N = -z_s / N`` (mod 1): the ring-planet meshes have the same
    phases between planets (plus one sun-to-ring offset for all).

    Returns
    -------
    (kind, phases)
        ``kind`` is ``"in phase"`` when ``z_s / N`` is an integer (every
        mesh in the same state: ``z_r / N`` is then an integer too),
        ``"sequential"`` otherwise; ``phases`` the ``gamma_i`` in cycles.
        Sequentially phased sets have ``N / gcd(z_s, N)`` distinct phases
        (``gcd(z_s, N)`` planets share each).
    """
    n = int(planets)
    zs = int(teeth_sun)
    phases = tuple(((-i * zs) % n) / n for i in range(n))
    return ("in phase" if zs % n == 0 else "sequential"), phases


def phasing_text(teeth_sun: int, planets: int) -> str:
    """``"in phase (z_s/N = 5)"`` or ``"sequential (z_s/N = 5.25: phases 0, 3/4, 1/2, 1/4)"``."""
    kind, _ = mesh_phasing(teeth_sun, planets)
    n, zs = int(planets), int(teeth_sun)
    q = zs / n
    qt = f"{q:g}" if q == int(q) or len(f"{q:g}") <= 6 else f"{zs}/{n}"
    if kind == "in phase":
        return f"in phase (z_s/N = {qt})"
    phases = ", ".join(str(Fraction((-i * zs) % n, n)) for i in range(n))
    return f"sequential (z_s/N = {qt}: phases {phases})"


def nearest_tooth_sets(teeth_sun: int, teeth_planet: int, planets: int, *, count: int = 4,
                       max_change: int = 3, fits: Callable[[int, int], bool] | None = None
                       ) -> list[tuple[int, int, int]]:
    """The assemblable tooth sets ``(z_s, z_p, z_r)`` nearest to a given one
    for ``planets`` equally spaced planets.

    Coaxial (``z_r = z_s + 2 z_p``) and assemblable (``(z_s + z_r) / N`` an
    integer) sets with ``z_s`` and ``z_p`` changed by at most ``max_change``
    teeth each, the nearest first: fewest teeth changed, then the smallest
    change of the ratio ``1 + z_r / z_s`` (carrier in, sun out, ring fixed).
    ``fits(z_s, z_p)``, when given, drops the sets it rejects (the model's
    rack: :func:`_rack_fits`).  Arithmetic only: the geometric checks of
    :mod:`casgear.gears.geometry` (contact ratio, interference, the exact
    fillet) come when the gears are built.
    """
    zs0, zp0, n = int(teeth_sun), int(teeth_planet), int(planets)
    ratio0 = 1 + (zs0 + 2 * zp0) / zs0
    cands = []
    for dzs in range(-max_change, max_change + 1):
        for dzp in range(-max_change, max_change + 1):
            zs, zp = zs0 + dzs, zp0 + dzp
            if (dzs, dzp) == (0, 0) or zs < 6 or zp < 6:
                continue
            zr = zs + 2 * zp
            if (zs + zr) % n or (fits is not None and not fits(zs, zp)):
                continue
            cands.append((abs(dzs) + abs(dzp), abs(1 + zr / zs - ratio0), (zs, zp, zr)))
    cands.sort()
    return [c[2] for c in cands[:count]]


def _rack_fits(g: Mapping[str, Any], n: int) -> Callable[[int, int], bool]:
    """``fits(z_s, z_p)`` for :func:`nearest_tooth_sets`: sun and planet not
    undercut by the model's rack, ``z >= 2 (h_s - x) / sin^2 alpha0`` with
    ``h_s = ha* + c* - rho* (1 - sin alpha0)`` (the rounding's lowest point,
    as :mod:`casgear.gears.geometry` checks it), and ``n`` planets whose tip
    circles clear each other on the reference centre distance,
    ``(z_s + z_p) sin(pi / n) > z_p + 2 (ha* + x_p)`` (in modules)."""
    a0 = math.radians(g["pressure_angle_deg"])
    ha, c, rho = g["addendum_coeff"], g["clearance_coeff"], g["tip_radius_coeff"]
    hs = ha + c - rho * (1 - math.sin(a0))
    s2 = math.sin(a0) ** 2

    def fits(zs: int, zp: int) -> bool:
        if zs < 2 * (hs - g["shift_sun"]) / s2 or zp < 2 * (hs - g["shift_planet"]) / s2:
            return False
        return n < 2 or (zs + zp) * math.sin(math.pi / n) > zp + 2 * (ha + g["shift_planet"])

    return fits


def fault_period_text(gear: str | None, teeth: int, planet: int | None = None) -> str:
    """The fault (excitation) period in words: ``"chipped planet 1 tooth:
    fault period z_p = 25 mesh periods"``, ``"healthy: the excitation repeats
    every mesh period"``.

    A chipped tooth meets its mate once per revolution of its gear relative
    to the carrier, and one mesh cycle is one tooth: the period is the
    chipped gear's tooth count of mesh periods (``z_s`` for a sun tooth,
    ``z_p`` for a planet tooth).
    """
    if gear is None:
        return "healthy: the excitation repeats every mesh period"
    who = f"planet {planet}" if gear == "planet" and planet is not None else gear
    sym = {"sun": "z_s", "planet": "z_p"}[gear]
    return f"chipped {who} tooth: fault period {sym} = {int(teeth)} mesh periods"


def _cross_checks(raw: Mapping[str, Mapping[str, Any]], where: str) -> None:
    """Checks that need only arithmetic.  Geometric checks (undercut, contact
    ratio, planets that fit) live in :mod:`casgear.gears.geometry`."""
    g, n = raw["gears"], raw["planets"]["count"]
    zs, zp, zr = g["teeth_sun"], g["teeth_planet"], g["teeth_ring"]
    if zr != zs + 2 * zp:
        raise SpecError(
            f"{where}gears.teeth_ring = {zr} (-): must equal teeth_sun + 2 teeth_planet = {zs + 2 * zp} "
            f"for a coaxial planetary set (teeth_sun = {zs}, teeth_planet = {zp})")
    if (zs + zr) % n:
        near = nearest_tooth_sets(zs, zp, n, fits=_rack_fits(g, n))
        sets = "; ".join(f"{a}/{b}/{c} (ratio {1 + c / a:.4g}, {phasing_text(a, n)})" for a, b, c in near)
        raise SpecError(
            f"{where}planets.count = {n} (-): {n} equally spaced planets cannot be assembled on "
            f"{zs}/{zp}/{zr}, (teeth_sun + teeth_ring)/count = ({zs} + {zr})/{n} must be an integer; counts "
            f"that assemble: " + ", ".join(str(k) for k in range(1, 33) if (zs + zr) % k == 0)
            + (f"; nearest tooth sets z_s/z_p/z_r for {n} planets: {sets}" if sets else "")
            + " (docs/gears.md, 'Assembly and mesh phasing')")
    f = raw["fault"]
    if f["type"] != "none":
        zt = zs if f["gear"] == "sun" else zp
        if f["tooth"] >= zt:
            raise SpecError(f"{where}fault.tooth = {f['tooth']} (-): the {f['gear']} has {zt} teeth, must be 0..{zt - 1}")
        if f["gear"] == "planet" and f["planet"] > n:
            raise SpecError(f"{where}fault.planet = {f['planet']} (-): must be 1..{n} (planets.count = {n})")
        depth_max = (g["addendum_coeff"] + g["clearance_coeff"]) * g["module_mm"]
        if f["depth_mm"] > depth_max:
            raise SpecError(
                f"{where}fault.depth_mm = {f['depth_mm']} (mm): deeper than the whole tooth "
                f"(tooth height (ha* + c*) m = {depth_max:g} mm); must be <= {depth_max:g}")
        if f["length_mm"] > g["face_width_mm"]:
            raise SpecError(
                f"{where}fault.length_mm = {f['length_mm']} (mm): longer than the face width "
                f"gears.face_width_mm = {g['face_width_mm']} mm; must be <= {g['face_width_mm']}")


def _build(data: Mapping[str, Any], source: str) -> ModelSpec:
    where = "" if source == "<dict>" else f"{source}: "
    for sec, body in data.items():
        if sec not in SCHEMA:
            raise SpecError(f"{where}unknown section [{sec}]{_suggest(sec, SCHEMA)}; sections are: " + ", ".join(SCHEMA))
        if not isinstance(body, Mapping):
            raise SpecError(f"{where}{sec} = {body!r}: must be a table [{sec}] of keys")
        for key in body:
            if key not in SCHEMA[sec]:
                raise SpecError(
                    f"{where}unknown key {sec}.{key}{_suggest(key, SCHEMA[sec])}; keys of [{sec}] are: "
                    + ", ".join(SCHEMA[sec]))
    raw: dict[str, dict[str, Any]] = {}
    si: dict[str, dict[str, Any]] = {}
    for sec, fields in SCHEMA.items():
        raw[sec], si[sec] = {}, {}
        body = data.get(sec, {})
        for key, fld in fields.items():
            v = _check_value(sec, key, body.get(key, fld.default), fld, where)
            raw[sec][key] = v
            name = SI_KEYS[sec][key]
            if fld.kind in ("float", "float_or_full") and not isinstance(v, str):
                si[sec][name] = v * fld.si
            else:
                si[sec][name] = v
    _cross_checks(raw, where)
    return ModelSpec(raw=raw, values=si, source=source)


def parse_overrides(items: Sequence[str]) -> dict[str, Any]:
    """Parse ``section.key=value`` strings; values are read as TOML values
    (``3``, ``2.5``, ``"sun"``, ``true``), bare words as strings."""
    out: dict[str, Any] = {}
    for item in items:
        if "=" not in item:
            raise SpecError(f"--set {item!r}: must be section.key=value, e.g. gears.module_mm=2.5")
        lhs, rhs = item.split("=", 1)
        lhs, rhs = lhs.strip(), rhs.strip()
        if lhs.count(".") != 1:
            raise SpecError(f"--set {item!r}: the key must be section.key, e.g. gears.module_mm")
        try:
            val = tomllib.loads(f"v = {rhs}")["v"]
        except tomllib.TOMLDecodeError:
            val = rhs
        out[lhs] = val
    return out


def _apply_overrides(data: dict[str, dict[str, Any]], overrides: Sequence[str] | Mapping[str, Any]) -> None:
    if isinstance(overrides, (str, bytes)):
        raise SpecError(f"overrides = {overrides!r}: must be a list of 'section.key=value' strings or a mapping "
                        "{'section.key': value}")
    if isinstance(overrides, Mapping):
        pairs = overrides.items()
    else:
        try:
            items = list(overrides)
        except TypeError:
            raise SpecError(f"overrides = {overrides!r}: must be a list of 'section.key=value' strings or a "
                            "mapping {'section.key': value}") from None
        bad = [it for it in items if not isinstance(it, str)]
        if bad:
            raise SpecError(f"overrides: {bad[0]!r} is not a 'section.key=value' string")
        pairs = parse_overrides(items).items()
    for dotted, val in pairs:
        if not isinstance(dotted, str) or dotted.count(".") != 1 or not all(dotted.split(".")):
            raise SpecError(f"override key {dotted!r}: must be 'section.key', e.g. 'gears.module_mm'")
        sec, key = dotted.split(".", 1)
        if sec not in SCHEMA:
            raise SpecError(f"--set {dotted}: unknown section [{sec}]{_suggest(sec, SCHEMA)}")
        if key not in SCHEMA[sec]:
            raise SpecError(f"--set {dotted}: unknown key {sec}.{key}{_suggest(key, SCHEMA[sec])}")
        data.setdefault(sec, {})[key] = val


def load_model(source: str | Path | Mapping[str, Any], overrides: Sequence[str] | Mapping[str, Any] = ()) -> ModelSpec:
    """Load and validate a model.

    Parameters
    ----------
    source : path, or a mapping of sections
        A TOML file, the name of a bundled model (``"paper-fault"``) or an
        already parsed mapping.
    overrides : list of "section.key=value" or mapping
        Applied before validation.

    Raises
    ------
    SpecError
        With a one-line message naming the key, value, unit and what is allowed.
    """
    if isinstance(source, Mapping):
        data = {s: dict(v) if isinstance(v, Mapping) else v for s, v in source.items()}
        name = "<dict>"
    else:
        if not isinstance(source, (str, os.PathLike)) or not str(source):
            raise SpecError(f"model = {source!r}: must be a model file path, a bundled model's name "
                            f"({', '.join(bundled_models())}) or a mapping of sections")
        path = Path(source)
        if not path.exists() and not path.suffix:
            bundled = bundled_model_path(str(source))
            if bundled is not None:
                path = bundled
        data = _parse_model_file(path, source)
        name = str(path)
    _apply_overrides(data, overrides)
    return _build(data, name)


def _parse_model_file(path: Path, source) -> dict:
    """The parsed TOML of a model file; every way a file can fail to be one
    is a one-line :class:`SpecError` naming the path."""
    if not path.exists():
        raise SpecError(f"model file {str(source)!r} not found (bundled models: {', '.join(bundled_models())})")
    if path.is_dir():
        raise SpecError(f"model file {str(path)!r} is a directory; give a .toml model file or a bundled model's name")
    try:
        blob = path.read_bytes()
    except PermissionError:
        raise SpecError(f"model file {str(path)!r} cannot be read: permission denied") from None
    except OSError as exc:
        raise SpecError(f"model file {str(path)!r} cannot be read: {exc.strerror or type(exc).__name__}") from None
    try:
        text = blob.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise SpecError(f"model file {str(path)!r} is not a text (UTF-8) file: byte 0x{blob[exc.start]:02x} at "
                        f"offset {exc.start}; a model file is TOML text") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SpecError(f"{path}: not valid TOML: {exc}") from None
    return data


def _models_dir() -> Path:
    # An installed wheel ships the repository's models/ as package data, casgear/models
    # (pyproject.toml maps it); a checkout has them next to casgear/.
    here = Path(__file__).resolve().parent
    pkg = here / "models"
    return pkg if pkg.is_dir() else here.parent / "models"


def bundled_models() -> list[str]:
    return sorted(p.stem for p in _models_dir().glob("*.toml"))


def bundled_model_path(name: str) -> Path | None:
    p = _models_dir() / f"{name}.toml"
    return p if p.exists() else None


def schema_markdown() -> str:
    """The schema as Markdown tables (for ``models/README.md``)."""
    lines = []
    for sec, fields in SCHEMA.items():
        lines += [f"### [{sec}]", "", "| key | unit | default | allowed | meaning |", "| --- | --- | --- | --- | --- |"]
        for key, fld in fields.items():
            lines.append(f"| `{key}` | {fld.unit} | `{json.dumps(fld.default)}` | {fld.allowed()} | {fld.doc} |")
        lines.append("")
    return "\n".join(lines)


if __name__ == "__main__":  # pragma: no cover
    import sys
    if "--markdown" in sys.argv:
        print(schema_markdown())
