"""A family of gear sets (issue 23): what the tooth counts decide, checked against theory.

Seven sets: 3 planets in phase (the shipped 18/18/54) and sequentially phased (20/19/58), 4 planets in
phase (20/20/60) and sequentially phased (the user's 21/25/71, chipped planet), 5 planets (22/18/58,
sequential), 2 planets (18/18/54), a sun chip and a planet chip.  Oracles:

* mesh phases ``gamma_k = (-k z_s / N) mod 1`` (Parker & Lin 2004), in exact rational arithmetic;
  ``N / gcd(z_s, N)`` distinct phases, so the summed sun-planet stiffness repeats every
  ``gcd(z_s, N) / N`` of a mesh cycle (the harmonics the phasing cancels);
* planet modes (Lin & Parker 1999): multiplicity ``N - 1`` at ``sqrt((k_sp + k_rp) / m_p) / 2 pi``,
  ``m_p = I_p / r_bp^2`` (sun and carrier at rest: only the planets' spin moves), ``r_bp`` from the
  module, the tooth count and the pressure angle;
* the fault period: the chipped gear's tooth count of mesh cycles, and no shorter period.
"""
from __future__ import annotations

import math
import re
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest

from casgear.errors import SpecError
from casgear.gears import planetary_set
from casgear.spec import load_model, mesh_phasing, nearest_tooth_sets

NEWGEAR = str(Path(__file__).resolve().parents[1] / "models" / "examples" / "newgear-A.toml")


def _teeth(zs, zp, n):
    return {"gears.teeth_sun": zs, "gears.teeth_planet": zp, "gears.teeth_ring": zs + 2 * zp, "planets.count": n}


#: name -> (model, overrides); every set assembles, fits and meshes (geometry checks pass)
FAMILY = {
    "3-in-phase-sun-chip": ("paper-fault", {}),
    "3-sequential-planet-chip": ("paper-fault", {**_teeth(20, 19, 3), "fault.gear": "planet", "fault.planet": 2}),
    "4-in-phase": ("paper-health", _teeth(20, 20, 4)),
    "4-sequential-planet-chip": (NEWGEAR, {}),
    "5-sequential-sun-chip": ("paper-fault", _teeth(22, 18, 5)),
    "2-planets": ("paper-health", {"planets.count": 2}),
}


def family_spec(name, **extra):
    model, over = FAMILY[name]
    return load_model(model, {**over, **extra})


@pytest.mark.parametrize("name", list(FAMILY))
def test_mesh_phases_are_k_zs_over_n(name):
    spec = family_spec(name)
    zs, n = spec.raw["gears"]["teeth_sun"], spec.raw["planets"]["count"]
    exact = [Fraction(-k * zs, n) % 1 for k in range(n)]
    ps = planetary_set(spec)
    np.testing.assert_allclose(ps.phase_sun_planet, [float(f) for f in exact], rtol=0, atol=1e-15)
    kind, phases = mesh_phasing(zs, n)
    assert kind == ("in phase" if zs % n == 0 else "sequential")
    assert len(set(exact)) == n // math.gcd(zs, n)
    # ring-planet phases between planets follow z_r k / N = -z_s k / N (mod 1): one offset for all
    d = np.mod(ps.phase_ring_planet - ps.phase_sun_planet - (ps.phase_ring_planet[0] - ps.phase_sun_planet[0]), 1.0)
    assert np.max(np.minimum(d, 1 - d)) < 1e-12


@pytest.mark.parametrize("name", ["3-sequential-planet-chip", "4-sequential-planet-chip", "5-sequential-sun-chip",
                                  "4-in-phase"])
def test_summed_stiffness_repeats_every_gcd_over_n_cycles(name):
    """Sequential phasing spreads the N meshes over N / gcd(z_s, N) phases: the summed sun-planet
    stiffness (what loads the sun) repeats gcd / N of a cycle later; in phase it does not."""
    from casgear.gears import planetary_tvms

    spec = family_spec(name, **{"fault.type": "none"})
    zs, n = spec.raw["gears"]["teeth_sun"], spec.raw["planets"]["count"]
    tv = planetary_tvms(spec)
    phi = np.linspace(0.0, 1.0, 997, endpoint=False) + 0.0013  # off the contact-change phases
    total = sum(tv.k_sun_planet(i, phi) for i in range(n))
    shift = math.gcd(zs, n) / n
    again = sum(tv.k_sun_planet(i, phi + shift) for i in range(n))
    spread = np.ptp(total)
    if shift < 1:
        np.testing.assert_allclose(again, total, rtol=0, atol=1e-9 * np.max(total))
    # a quarter of that shift is not a period (the stiffness jumps at contact changes)
    other = sum(tv.k_sun_planet(i, phi + shift / 4) for i in range(n))
    assert np.max(np.abs(other - total)) > 0.05 * spread


def _r_b(spec, z):
    g = spec.raw["gears"]
    return g["module_mm"] * 1e-3 * z / 2 * math.cos(math.radians(g["pressure_angle_deg"]))


@pytest.mark.parametrize("name", list(FAMILY))
def test_planet_modes_multiplicity_and_frequency(name, capsys):
    import json

    from casgear.cli.main import main

    model, over = FAMILY[name]
    argv = ["modes", model, "--json"] + [a for k, v in over.items() for a in ("--set", f"{k}={v}")]
    assert main(argv) == 0
    out = json.loads(capsys.readouterr().out)
    spec = family_spec(name)
    n = spec.raw["planets"]["count"]
    zp = spec.raw["gears"]["teeth_planet"]
    m_p = spec.raw["bodies"]["planet_inertia_kg_m2"] / _r_b(spec, zp) ** 2
    k = out["mean_stiffness_N_per_m"]
    f_formula = math.sqrt((k["sun_planet"] + k["ring_planet"]) / m_p) / (2 * math.pi)
    f = np.array(out["frequencies_hz"])
    kinds = out["mode_types"]
    planet = f[[t == "planet" for t in kinds]]
    assert len(f) == n + 1 and kinds.count("rotational") == 2
    assert len(planet) == n - 1
    np.testing.assert_allclose(planet, f_formula, rtol=1e-9)
    assert all(out["multiplicity"][i] == n - 1 for i, t in enumerate(kinds) if t == "planet")
    assert out["planet_mode_formula_hz"] == pytest.approx(f_formula, rel=1e-12)
    assert out["planet_mode_mass_kg"] == pytest.approx(m_p, rel=1e-12)


@pytest.mark.parametrize("name,gear", [("3-in-phase-sun-chip", "sun"), ("3-sequential-planet-chip", "planet"),
                                       ("4-sequential-planet-chip", "planet"), ("5-sequential-sun-chip", "sun")])
def test_fault_period_is_the_chipped_gears_tooth_count(name, gear):
    """A chipped tooth meets its mate once per revolution of its gear relative to the carrier: the
    stiffness of the chipped planet's (or any planet's, for a sun tooth) mesh repeats after z of
    that gear's teeth, and after no proper divisor of it."""
    from casgear.gears import planetary_tvms

    spec = family_spec(name)
    z = spec.raw["gears"]["teeth_sun" if gear == "sun" else "teeth_planet"]
    assert spec.fault_period_cycles == z
    tv = planetary_tvms(spec)
    assert tv.period_cycles == z
    i = spec.raw["fault"]["planet"] - 1 if gear == "planet" else 0
    phi = np.linspace(0.0, z, 64 * z, endpoint=False) + 0.0017
    k = tv.k_sun_planet(i, phi)
    np.testing.assert_allclose(tv.k_sun_planet(i, phi + z), k, rtol=0, atol=1e-6 * k.max())
    for q in {p for p in range(2, z + 1) if z % p == 0 and all(p % r for r in range(2, p))}:  # primes of z
        assert np.max(np.abs(tv.k_sun_planet(i, phi + z // q) - k)) > 0.05 * k.max()
    assert np.max(np.abs(tv.k_sun_planet(i, phi + 1) - k)) > 0.05 * k.max()


@pytest.mark.parametrize("model,over,n", [(NEWGEAR, {"gears.teeth_planet": 24, "gears.teeth_ring": 69}, 4),
                                           ("paper-health", {"planets.count": 5}, 5)])
def test_assembly_error_lists_the_nearest_valid_sets_and_their_phasing(model, over, n):
    """Issue 23's 21/24/69 with 4 planets ((21 + 69) / 4 is not an integer), and 5 planets on 18/18/54:
    every suggested set assembles, passes the geometric checks (undercut, planets that collide, contact
    ratio: the gears are built) and is labelled with its phasing."""
    with pytest.raises(SpecError) as e:
        load_model(model, over)
    msg = str(e.value)
    assert "docs/gears.md" in msg
    sets = re.findall(r"(\d+)/(\d+)/(\d+) \(ratio [\d.]+, (in phase|sequential) \(z_s/N = ([\d./]+)", msg)
    assert len(sets) >= 3
    for zs, zp, zr, kind, q in sets:
        zs, zp, zr = int(zs), int(zp), int(zr)
        assert zr == zs + 2 * zp and (zs + zr) % n == 0
        assert kind == ("in phase" if zs % n == 0 else "sequential")
        assert float(Fraction(q)) == pytest.approx(zs / n)
        planetary_set(load_model(model, {**over, "gears.teeth_sun": zs, "gears.teeth_planet": zp,
                                         "gears.teeth_ring": zr}))  # a valid gear set

def test_nearest_tooth_sets_nearest_first():
    near = nearest_tooth_sets(21, 24, 4)
    changes = [abs(a - 21) + abs(b - 24) for a, b, _ in near]
    assert changes == sorted(changes) and changes[0] == 1
    assert (21, 25, 71) in near
