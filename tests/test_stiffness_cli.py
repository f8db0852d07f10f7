"""``casgear stiffness``: files, summary, JSON, and one clear line for every
kind of bad model file (spec-level and geometric)."""
import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from casgear.cli.main import main

MODELS = Path(__file__).resolve().parent.parent / "models"


def run(argv, capsys):
    code = main(argv)
    out = capsys.readouterr()
    return code, out.out, out.err


@pytest.mark.slow
def test_fault_model_files_and_summary(tmp_path, capsys):
    code, out, err = run(["stiffness", "paper-fault", "--out", str(tmp_path)], capsys)
    assert code == 0
    df = pd.read_csv(tmp_path / "stiffness.csv")
    assert len(df) == 2 * 3 * 18 * 256
    assert list(df.columns[:5]) == ["mesh", "planet", "mesh_cycle", "k_N_per_m", "n_pairs"]
    assert {c for c in df.columns if c.startswith("c_")} >= {"c_hertz_m_per_N", "c_bending_mate_m_per_N",
                                                             "c_foundation_planet_m_per_N"}
    assert set(df.mesh) == {"sun_planet", "ring_planet"} and df.mesh_cycle.max() == pytest.approx(18 - 1 / 256)
    sp1 = df[(df.mesh == "sun_planet") & (df.planet == 1)]
    assert sp1.k_N_per_m.min() < 2.7e8 and sp1.k_N_per_m.max() > 4.6e8
    png = (tmp_path / "stiffness.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 50_000
    assert not list(tmp_path.glob("*.tmp*"))  # atomic writes leave nothing behind
    assert "contact ratio 1.5298" in out and "contact ratio 1.7553" in out
    assert re.search(r"largest reduction 4\d\.\d\d %", out)
    assert "PEM mean / ISO = 1.2" in out
    # the Sainsot extrapolation is reported as one warning line per gear
    assert all(line.startswith("casgear: warning:") for line in err.strip().splitlines())


def test_json_summary(capsys):
    code, out, err = run(["stiffness", "paper-fault", "--json", "--no-files", "--set", "fault.depth_mm=1.0"], capsys)
    assert code == 0
    s = json.loads(out)
    for key in ("sun_planet.contact_ratio", "sun_planet.mean_N_per_m", "sun_planet.min_N_per_m",
                "sun_planet.max_N_per_m", "ring_planet.contact_ratio", "ring_planet.mean_N_per_m",
                "fault.max_reduction_percent", "iso6336.ratio_sun_planet", "k_ref_N_per_m",
                "phase.sun_planet", "phase.ring_planet"):
        assert key in s, key
    assert s["fault.depth_mm"] == 1.0 and s["fault.period_cycles"] == 18
    assert 0.75 <= s["iso6336.ratio_sun_planet"] <= 1.35
    assert s["sun_planet.min_N_per_m"] < s["sun_planet.mean_N_per_m"] < s["sun_planet.max_N_per_m"]
    code, out, _ = run(["stiffness", "paper-health", "--json", "--no-files"], capsys)
    h = json.loads(out)
    assert h["fault.max_reduction_percent"] == 0.0 and h["fault.period_cycles"] == 1
    assert h["sun_planet.mean_N_per_m"] == pytest.approx(s["k_ref_N_per_m"], rel=1e-14)


def _bad_file(tmp_path, replace: dict[str, str], append: str = "") -> Path:
    text = (MODELS / "paper-fault.toml").read_text()
    for old, new in replace.items():
        assert old in text, old
        text = text.replace(old, new)
    p = tmp_path / "bad.toml"
    p.write_text(text + append)
    return p


BAD_FILES = [
    ({"module_mm = 3.0": "module_mm = -3.0"}, ["gears.module_mm = -3.0", "(mm)", "> 0"]),
    ({"teeth_ring = 54": "teeth_ring = 50"}, ["gears.teeth_ring = 50", "54"]),
    ({"count = 3": "count = 5"}, ["planets.count = 5", "cannot be assembled"]),
    ({"count = 3": "count = 6"}, ["planets.count = 6", "collide"]),
    ({"teeth_sun = 18": "teeth_sun = 12", "teeth_ring = 54": "teeth_ring = 48"}, ["gears.teeth_sun = 12", "undercut"]),
    ({"addendum_coeff = 1.0": "addendum_coeff = 0.5"}, ["contact ratio", "< 1"]),
    ({"depth_mm = 1.5": "depth_mm = 9.0"}, ["fault.depth_mm = 9.0", "deeper than the whole tooth"]),
    ({"module_mm = 3.0": "modul_mm = 3.0"}, ["unknown key gears.modul_mm", "did you mean 'module_mm'"]),
    ({"teeth_sun = 18": 'teeth_sun = "18"'}, ["gears.teeth_sun", "wrong type"]),
    ({"shift_sun = 0.0": "shift_sun = 0.3"}, ["gears.shift_ring", "not coaxial"]),
    ({"tip_radius_coeff = 0.38": "tip_radius_coeff = 0.6"}, ["gears.tip_radius_coeff = 0.6", "does not fit"]),
    ({'width_mm = "full"': "width_mm = 5.0"}, ["fault.width_mm", "tip land"]),
    ({"bore_radius_sun_mm = 10.0": "bore_radius_sun_mm = 30.0"}, ["bore_radius_sun_mm", "root circle"]),
    ({"[numerics]": "[numerics\n"}, ["not valid TOML"]),
    ({'gear = "sun"': 'gear = "planet"\nplanet = 4'}, ["fault.planet = 4", "1..3"]),
]


@pytest.mark.parametrize("replace,needles", BAD_FILES, ids=[n[0] for _, n in BAD_FILES])
def test_bad_model_files_one_line(tmp_path, capsys, replace, needles):
    p = _bad_file(tmp_path, replace)
    code, out, err = run(["stiffness", str(p), "--out", str(tmp_path / "o")], capsys)
    assert code == 2
    assert out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("casgear: error: "), err
    for n in needles:
        assert n in lines[0], (n, lines[0])
    assert not (tmp_path / "o").exists()


def test_console_command_no_traceback(tmp_path):
    p = _bad_file(tmp_path, {"count = 3": "count = 6"})
    r = subprocess.run([sys.executable, "-m", "casgear.cli.main", "stiffness", str(p)], capture_output=True, text=True)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert r.stderr.count("\n") == 1 and "planets.count = 6" in r.stderr
    r = subprocess.run([sys.executable, "-m", "casgear.cli.main", "stiffness", "--help"], capture_output=True, text=True)
    assert r.returncode == 0 and "--json" in r.stdout and "--set" in r.stdout


def test_set_overrides_reach_the_stiffness(capsys):
    _, out, _ = run(["stiffness", "paper-health", "--json", "--no-files"], capsys)
    _, out2, _ = run(["stiffness", "paper-health", "--json", "--no-files", "--set", "gears.face_width_mm=10"], capsys)
    a, b = json.loads(out), json.loads(out2)
    assert b["sun_planet.mean_N_per_m"] == pytest.approx(a["sun_planet.mean_N_per_m"] / 2, rel=1e-12)


def test_models_readme_has_the_current_schema():
    from casgear.spec import schema_markdown

    text = (MODELS / "README.md").read_text()
    assert schema_markdown().strip() in text, "regenerate models/README.md: python -m casgear.spec --markdown"
