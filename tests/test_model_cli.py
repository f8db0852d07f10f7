"""``casgear modes`` and ``casgear model``: JSON contents, the Lin-Parker planet
modes through the command line, and one-line errors."""
import json
import math

import numpy as np
import pytest

from casgear.cli.main import main

K_SP, K_RP = 4.2e8, 5.1e8
TEETH = {3: (18, 18, 54), 4: (18, 18, 54), 5: (21, 19, 59)}


def _sets(n):
    zs, zp, zr = TEETH[n]
    return ["--set", f"planets.count={n}", "--set", f"gears.teeth_sun={zs}", "--set", f"gears.teeth_planet={zp}",
            "--set", f"gears.teeth_ring={zr}"]


def _json(capsys, argv):
    assert main(argv) == 0
    return json.loads(capsys.readouterr().out)


@pytest.mark.parametrize("n", [3, 4, 5])
def test_modes_json_planet_modes(capsys, n):
    out = _json(capsys, ["modes", "paper-health", *_sets(n), "--mean-stiffness", str(K_SP), str(K_RP), "--json"])
    f = np.array(out["frequencies_hz"])
    assert len(f) == n + 1 and f.min() > 0
    assert out["mean_stiffness_N_per_m"] == {"sun_planet": K_SP, "ring_planet": K_RP}
    m_p = 1.311e-4 / (0.5 * 3e-3 * TEETH[n][1] * math.cos(math.radians(20))) ** 2
    f_planet = math.sqrt((K_SP + K_RP) / m_p) / (2 * math.pi)
    assert np.sum(np.isclose(f, f_planet, rtol=1e-9)) == n - 1
    assert out["mode_types"].count("planet") == n - 1
    assert len(out["mode_shapes"]) == n + 1 and set(out["mode_shapes"][0]) == {"sun", "carrier"} | {
        f"planet{i + 1}" for i in range(n)}


def test_modes_text(capsys):
    assert main(["modes", "paper-health", "--mean-stiffness", "4e8", "5e8"]) == 0
    text = capsys.readouterr().out
    assert "planet modes (multiplicity N - 1 = 2)" in text and "rotational" in text and "Hz" in text


def test_model_prints_equations_and_parameters(capsys):
    assert main(["model", "paper-health", "--mean-stiffness", "4e8", "5e8"]) == 0
    text = capsys.readouterr().out
    for word in ("M =", "K (mean stiffness", "D (damping", "d_sp1 = z - y1 - e_sp1", "d_rp3 = y3 - e_rp3",
                 "omega", "backlash", "zeta_sp", "ste", "load", "w_n = sqrt(k_ref/m_e)", "static mesh force",
                 "rad/s", "Hz"):
        assert word in text, word


def test_model_json_consistent_with_system(capsys):
    from casgear.model.planetary import AnalyticTVMS, planetary_model
    from casgear.spec import load_model
    d = _json(capsys, ["model", "paper-health", "--mean-stiffness", "4e8", "5e8", "--json", "--backlash", "smooth"])
    m = planetary_model(load_model("paper-health"), "smooth", tvms=AnalyticTVMS(3, 4e8, 5e8))
    assert np.allclose(d["mass_matrix"], m.system.meta["mass_matrix"])
    assert d["smooth_width"] == 0.05 and d["backlash_law"] == "smooth"
    # static mesh force: T_s/(N r_bs) with T_s = 100 * 18/72 N m
    rbs = 0.5 * 3e-3 * 18 * math.cos(math.radians(20))
    assert d["groups"]["static_mesh_force_N"] == pytest.approx(25.0 / (3 * rbs), rel=1e-12)
    assert d["scales"]["w_n_rad_per_s"] == pytest.approx(math.sqrt(4e8 / d["scales"]["m_e_kg"]))
    K = np.array(d["stiffness_matrix_mean"])
    assert np.allclose(K, [[3, -1, -1, -1], [-1, 2.25, 0, 0], [-1, 0, 2.25, 0], [-1, 0, 0, 2.25]])


def test_model_prints_the_switching_surfaces(capsys):
    # issue 18: what the event-located map switches on.  Exact backlash: one dead zone per mesh (3 sun-planet
    # and 3 ring-planet meshes), two continuous surfaces each (drive flank d - b, back flank d + b)
    assert main(["model", "paper-health", "--mean-stiffness", "4e8", "5e8"]) == 0
    text = capsys.readouterr().out
    assert "Switching surfaces" in text
    assert "12 switching surfaces (12 continuous, 0 discontinuous), 6 dead zones: sp1, sp2, sp3, rp1, rp2, rp3" in text
    d = _json(capsys, ["model", "paper-health", "--mean-stiffness", "4e8", "5e8", "--json"])
    surf = d["switching"]["surfaces"]
    assert len(surf) == 12 and all(s["continuous"] for s in surf)
    assert {s["name"] for s in surf} == {f"{m}:{f}" for m in ("sp1", "sp2", "sp3", "rp1", "rp2", "rp3")
                                         for f in ("drive", "back")}
    # the smoothed law has no surface: the event-located map runs as the plain map
    assert main(["model", "paper-health", "--mean-stiffness", "4e8", "5e8", "--backlash", "smooth"]) == 0
    assert "0 switching surfaces" in capsys.readouterr().out


@pytest.mark.parametrize("argv, words", [
    (["modes", "paper-health", "--mean-stiffness", "0", "5e8"], ["--mean-stiffness K_SP", "0", "> 0"]),
    (["modes", "paper-health", "--set", "bodies.sun_inertia_kg_m2=-1", "--mean-stiffness", "1e8", "1e8"],
     ["bodies.sun_inertia_kg_m2", "-1"]),
    (["model", "paper-health", "--backlash", "smooth", "--smooth-width", "0", "--mean-stiffness", "1e8", "1e8"],
     ["smooth_width", "> 0"]),
    (["model", "paper-health", "--set", "dynamics.backlash=-2", "--mean-stiffness", "1e8", "1e8"],
     ["dynamics.backlash", ">= 0"]),
])
def test_bad_input_one_line(capsys, argv, words):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("casgear: error:") and "\n" not in err
    for w in words:
        assert w in err, (w, err)


@pytest.mark.parametrize("n", [3, 4, 5])
def test_modes_with_pem_stiffness(capsys, n):
    import warnings
    warnings.simplefilter("ignore")
    out = _json(capsys, ["modes", "paper-health", *_sets(n), "--json"])
    f = np.array(out["frequencies_hz"])
    ms = out["mean_stiffness_N_per_m"]
    assert 1e8 < ms["sun_planet"] < 2e9 and 1e8 < ms["ring_planet"] < 3e9
    m_p = 1.311e-4 / (0.5 * 3e-3 * TEETH[n][1] * math.cos(math.radians(20))) ** 2
    f_planet = math.sqrt((ms["sun_planet"] + ms["ring_planet"]) / m_p) / (2 * math.pi)
    assert np.sum(np.isclose(f, f_planet, rtol=1e-9)) == n - 1
    rest = np.sort(f[~np.isclose(f, f_planet, rtol=1e-9)])
    assert len(rest) == 2 and rest[0] > 0 and rest[1] > 1.01 * rest[0]
