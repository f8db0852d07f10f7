"""Model-file validation: every kind of bad input gives one clear line."""
import math
import subprocess
import sys

import pytest

from casgear.errors import InputError
from casgear.spec import SCHEMA, load_model, schema_markdown


def test_bundled_models_load():
    h = load_model("paper-health")
    f = load_model("models/paper-fault.toml")
    assert not h.has_fault and f.has_fault
    assert h.get("gears.module") == pytest.approx(3e-3)
    assert h.get("material.youngs_modulus") == pytest.approx(206e9)
    assert f.get("fault.depth") == pytest.approx(1.5e-3)
    assert h.model_hash() != f.model_hash()


def test_override_changes_value_and_hash():
    h = load_model("paper-health")
    h2 = h.with_overrides(["gears.module_mm=2.5"])
    assert h2.get("gears.module") == pytest.approx(2.5e-3)
    assert h2.model_hash() != h.model_hash()
    assert load_model("paper-health", {"planets.count": 4}).raw["planets"]["count"] == 4


BAD = [
    ("gears.module_mm=-3", ["gears.module_mm", "-3", "mm", "> 0"]),
    ("gears.teeth_ring=50", ["teeth_ring", "50", "54"]),
    ("planets.count=5", ["planets.count", "5", "cannot be assembled"]),
    ("fault.depth_mm=9", ["fault.depth_mm", "9", "mm", "deeper than the whole tooth"]),
    ("gears.modul_mm=3", ["unknown key", "did you mean 'module_mm'"]),
    ("gears.teeth_sun=18.5", ["gears.teeth_sun", "wrong type", "integer"]),
    ('gears.face_width_mm="wide"', ["gears.face_width_mm", "wrong type", "number"]),
    ("material.poisson_ratio=0.5", ["poisson_ratio", "< 0.5"]),
    ("fault.type=chip", ["fault.type", "did you mean 'tip_chip'"]),
    ("fault.length_mm=25", ["fault.length_mm", "face width"]),
    ("fault.tooth=18", ["fault.tooth", "0..17"]),
    ("gears.pressure_angle_deg=50", ["pressure_angle_deg", "deg", "<= 35"]),
    ("material.youngs_modulus_GPa=0", ["youngs_modulus_GPa", "GPa", "> 0"]),
    ("mesh.ring_foundation=rigid", ["ring_foundation", "'none'"]),
    ('fault.width_mm="half"', ["fault.width_mm", "full"]),
    ("gearz.module_mm=3", ["unknown section", "did you mean 'gears'"]),
    ("bodies.sun_inertia_kg_m2=-1e-4", ["sun_inertia_kg_m2", "kg m^2", "> 0"]),
]


@pytest.mark.parametrize("override,needles", BAD)
def test_bad_values_give_one_clear_line(override, needles):
    with pytest.raises(InputError) as ei:
        load_model("paper-fault", [override])
    msg = str(ei.value)
    assert "\n" not in msg
    for n in needles:
        assert n in msg, (n, msg)


def test_bad_file(tmp_path):
    p = tmp_path / "m.toml"
    p.write_text("[gears]\nmodule_mm = 3\nteeth_sun = \n")
    with pytest.raises(InputError, match="not valid TOML"):
        load_model(p)
    with pytest.raises(InputError, match="not found"):
        load_model(tmp_path / "nothere.toml")


def test_every_field_default_is_valid_and_documented():
    load_model({})  # all defaults
    md = schema_markdown()
    for sec, fields in SCHEMA.items():
        for key in fields:
            assert f"`{key}`" in md


def test_cli_version_and_help():
    out = subprocess.run([sys.executable, "-m", "casgear.cli.main", "--version"], capture_output=True, text=True)
    assert out.returncode == 0 and out.stdout.startswith("casgear ")
    out = subprocess.run([sys.executable, "-m", "casgear.cli.main", "--help"], capture_output=True, text=True)
    assert out.returncode == 0 and "usage: casgear" in out.stdout


def test_si_values_under_si_names_and_get_semantics():
    from casgear.spec import SI_KEYS, SpecError

    h = load_model("paper-health")
    assert h.values["gears"]["module"] == pytest.approx(3e-3) and h.raw["gears"]["module_mm"] == 3.0
    assert h.get("gears.pressure_angle") == pytest.approx(math.radians(20.0))
    assert h.get("gears.face_width") == pytest.approx(0.02)
    assert h.get("gears.teeth_sun") == 18 and h.get("dynamics.omega") == h.raw["dynamics"]["omega"]
    with pytest.raises(SpecError, match=r"the SI value is gears\.module"):
        h.get("gears.module_mm")  # a file key must not be read in another unit than it names
    with pytest.raises(SpecError, match="unknown key"):
        h.get("gears.modul")
    units = ("_mm", "_um", "_deg", "_GPa", "_kg", "_kg_m2", "_kg_per_m3", "_N_m")
    for sec, keys in SI_KEYS.items():
        assert set(h.values[sec]) == set(keys.values())
        assert not [k for k in keys.values() if k.endswith(units)], sec


def test_model_hash_is_that_of_the_file_values():
    # the hash covers the file-unit values (raw), so the SI renaming left it unchanged
    assert load_model("paper-fault").model_hash() == "8e6f5bd31cb84f03"
