"""Every command on a family of gear sets, through the real command line (issues 23 and 19).

What the user is told must come from the model at hand: the chipped gear and its tooth count, the
planet count, the model's name, Omega also in Hz and rpm; the numbers the help promises are the numbers
produced.  Sizes are bounded by the memory they would need and contradictory options refused, both
before any work (nothing written); a figure is never half-written.
"""
from __future__ import annotations

import json
import math

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import pandas as pd  # noqa: E402
import pytest  # noqa: E402

from casgear.cli.main import main  # noqa: E402
from test_gearsets import FAMILY, NEWGEAR  # noqa: E402

FAST = ["--steps-per-period", "32", "--method", "rk4"]


def _sets(over):
    return [a for k, v in over.items() for a in ("--set", f"{k}={v}")]


def _run(*argv):
    return main([str(a) for a in argv])


@pytest.mark.parametrize("name", [pytest.param(n, marks=() if n == "4-sequential-planet-chip" else pytest.mark.slow)
                                  for n in FAMILY])
def test_every_command_runs_on_each_set(name, tmp_path, capsys):
    model, over = FAMILY[name]
    from test_gearsets import family_spec

    spec = family_spec(name)
    n = spec.raw["planets"]["count"]
    P = spec.fault_period_cycles
    gear = spec.raw["fault"]["gear"] if spec.has_fault else None
    sym = {"sun": "z_s", "planet": "z_p", None: None}[gear]

    assert _run("stiffness", model, *_sets(over), "--out", tmp_path / "st") == 0
    text = capsys.readouterr().out
    assert (tmp_path / "st" / "stiffness.png").stat().st_size > 0
    zs = spec.raw["gears"]["teeth_sun"]
    assert ("in phase" if zs % n == 0 else "sequential") + f" (z_s/N = " in text
    if gear:
        assert f"period {sym} = {P} mesh cycles" in text

    samples = 3
    figures = name == "4-sequential-planet-chip"  # drawing every set's five figures costs the suite ~15 s
    assert _run("simulate", model, *_sets(over), "--omega", 0.7, "--transient", 4, "--samples", samples,
                "--section", "fault", *FAST, *([] if figures else ["--no-figures"]),
                "--out", tmp_path / "sim") == 0
    text = capsys.readouterr().out
    run = json.loads((tmp_path / "sim" / "run.json").read_text())["runs"][0]
    assert run["status"] == "ok"
    poi = pd.read_csv(tmp_path / "sim" / f"{spec.name}.poincare.csv")
    assert len(poi) == samples and set(poi["cycle"] % P) == {0}  # fault-section samples, every P mesh periods
    assert "Hz mesh" in text and "rpm input" in text
    if gear:
        assert f"every {P} T, chipped" in text and f"{sym} = {P} mesh periods" in text
    for png in ("time_history", "phase_portrait", "poincare_map", "spectrum", "overview") if figures else ():
        assert (tmp_path / "sim" / f"{png}.png").stat().st_size > 0

    section = "fault" if gear else "mesh"
    assert _run("sweep", model, *_sets(over), "--param", "omega", "--range", 0.6, 0.8, "--points", 2,
                "--transient", 2, "--samples", 2, "--workers", 1, "--quiet", "--section", section, *FAST,
                "--out", tmp_path / "sw") == 0
    text = capsys.readouterr().out
    assert f"Poincaré section: {section} (mesh: every mesh period T; fault:" in text
    if gear:
        assert f"fault: every {P} T (chipped" in text and f"{sym} = {P} mesh periods" in text
    assert "Hz mesh" in text and "rpm input" in text
    assert (tmp_path / "sw" / "bifurcation.png").stat().st_size > 0
    # the diagram names the model (not its CasADi function) and carries Hz and rpm axes over Omega
    from casgear.dynamics import load_sweep
    from casgear.plots import plot_bifurcation

    fig = plot_bifurcation(load_sweep(tmp_path / "sw"))
    assert spec.name in [t.get_text() for a in fig.axes for t in a.texts]
    labels = [c.get_xlabel() for a in fig.axes for c in a.child_axes]
    zr = spec.raw["gears"]["teeth_ring"]
    assert "mesh frequency [Hz]" in labels and f"input (carrier) speed [rpm], z_r = {zr}" in labels
    plt.close(fig)

    assert _run("model", model, *_sets(over)) == 0
    text = capsys.readouterr().out
    assert f"{n} planets, " + ("in phase" if zs % n == 0 else "sequential") + " (z_s/N = " in text
    assert (f"fault period {sym} = {P} mesh periods)" if gear else "(healthy: the excitation repeats every mesh "
            "period)") in text

    assert _run("modes", model, *_sets(over)) == 0
    text = capsys.readouterr().out
    assert f"{spec.name}: linear model ({n} planets" in text
    if n > 1:
        assert f"multiplicity N - 1 = {n - 1}" in text and "m_p = I_p/r_bp^2" in text


def test_default_fault_samples_are_what_the_help_promises(tmp_path, capsys):
    """Issue 23: the help promised 20 fault periods; the 25-period planet chip gave 14."""
    with pytest.raises(SystemExit):
        main(["simulate", "--help"])
    helptext = " ".join(capsys.readouterr().out.split())
    assert "z_s = 18" not in helptext and "18" not in helptext
    assert "max(20, 360/P) fault periods" in helptext
    assert _run("simulate", NEWGEAR, "--omega", 0.7, "--transient", 0, "--section", "fault", "--no-figures",
                # 32 steps: the default jump-aligned grid needs >= 17 per mesh period here (newgear-A's
                # TVMS jumps cut a mesh cycle into 17 pieces); the sample count does not depend on it
                "--steps-per-period", "32", "--method", "rk4", "--out", tmp_path / "r") == 0
    poi = pd.read_csv(tmp_path / "r" / "newgear-A.poincare.csv")
    assert len(poi) == max(20, math.ceil(360 / 25)) == 20
    assert "20 fault samples" in capsys.readouterr().out


def test_help_texts_name_no_shipped_tooth_count(capsys):
    for cmd in ("simulate", "sweep", "stiffness", "modes", "orbit", "continue", "basins", "diagnose"):
        with pytest.raises(SystemExit):
            main([cmd, "--help"])
        text = " ".join(capsys.readouterr().out.split())
        assert "z_s = 18" not in text and "18/18/54" not in text and "1 or z_s" not in text, cmd
        if cmd in ("orbit", "continue"):
            assert "the chipped gear's tooth count" in text, cmd


def test_orbit_advice_changes_with_what_was_tried():
    """Issue 23 item 4: the advice names what was tried and never suggests it again."""
    from casgear.cli.options import orbit_advice, strip_generic_advice

    a = orbit_advice(method="shooting", seed="simulate", transient=500, periods=25, omega=0.5, period_cycles=25)
    assert a.startswith("tried: shooting from a simulated guess (500 transient mesh periods), a period-25 orbit")
    assert "--method multiple-shooting" in a and "--method collocation" in a and "--method shooting" not in a
    assert "--transient 2000" in a and "--seed static" in a and "0.475" in a and "0.525" in a
    b = orbit_advice(method="multiple-shooting", seed="static", transient=500, periods=25, period_cycles=25)
    assert "--method multiple-shooting" not in b and "--method shooting" in b and "--method collocation" in b
    assert "--seed static" not in b and "--seed simulate" in b and "--transient" not in b
    c = orbit_advice(method="collocation", seed="runs/sw:3", transient=500, periods=25, period_cycles=25,
                     simulated_period=50)
    assert "the sweep point runs/sw:3" in c and "--seed SWEEP_DIR:ROW" not in c
    assert "repeats after 50 mesh periods: --periods 50" in c
    d = orbit_advice(method="shooting", seed="simulate", transient=500, periods=1, simulated_period=3,
                     period_cycles=25)
    assert "--periods 75" in d                       # a multiple of the excitation period
    e = orbit_advice(method="shooting", seed="simulate", transient=500, periods=25, simulated_period=0,
                     period_cycles=25)
    assert "does not repeat" in e
    assert strip_generic_advice("Newton diverged; try another x0 or multiple shooting") == "Newton diverged"


def test_sweep_title_names_its_poincare_section():
    from casgear.cli.sweep import sweep_title
    from casgear.model.planetary import build_planetary
    from test_gearsets import family_spec

    specs = [family_spec("4-sequential-planet-chip")]
    systems = [build_planetary(specs[0])]
    t = sweep_title(specs, systems, ["omega"], {"backlash": 2.0}, "fault", None)
    assert t == ("newgear-A: omega sweep (backlash = 2)\n"
                 "Poincaré fault section: every z_p = 25 T (chipped planet 1 tooth)")
    assert sweep_title(specs, systems, ["omega"], {}, "mesh", "up").endswith(
        ", up sweep\nPoincaré mesh section: every mesh period T")


def test_labels_follow_the_chipped_gear():
    """The spectrum legend's Omega_f = Omega / z_p on a planet chip (it said z_s), the model's name
    (not the CasADi function's) in titles, Hz and rpm axes from casgear.model.speeds."""
    from casgear.model.planetary import build_planetary
    from casgear.model.speeds import fault_period, operating_speeds, speed_meta
    from casgear.plots.base import model_label, speed_axes
    from casgear.plots.response import fault_symbol
    from test_gearsets import family_spec

    sysA = build_planetary(family_spec("4-sequential-planet-chip"))
    assert fault_symbol(sysA) == "z_p" and fault_period(sysA).cycles == 25
    assert fault_period(sysA).text() == "chipped planet 1 tooth: fault period z_p = 25 mesh periods"
    assert model_label(sysA) == sysA.label == "newgear-A" != sysA.name
    lo, hi = operating_speeds(sysA, [0.2, 2.0]).mesh_hz, operating_speeds(sysA, [0.2, 2.0]).carrier_rpm
    assert hi[0] == pytest.approx(60 * lo[0] / 71, rel=1e-14)  # z_r = 71 ring teeth pass per carrier turn
    # the secondary axes map Omega exactly; what a sweep keeps of the System draws the same axes
    for source in (sysA, speed_meta(sysA)):
        fig, ax = plt.subplots()
        ax.set_xlim(0.2, 2.0)
        hz, rpm = speed_axes(ax, source)
        fig.canvas.draw()
        assert hz.get_xlim() == pytest.approx(tuple(lo), rel=1e-12)
        assert rpm.get_xlim() == pytest.approx(tuple(hi), rel=1e-12)
        assert "z_r = 71" in rpm.get_xlabel()
        plt.close(fig)
    fig, ax = plt.subplots()
    assert speed_axes(ax, None) == [] and speed_axes(ax, {"something": 1}) == []
    plt.close(fig)


# ---------------------------------------------------------------------------------------------
# issue 19, items 4, 6, 7, 12 for simulate and sweep: sizes, contradictions, before any work
# ---------------------------------------------------------------------------------------------

@pytest.mark.parametrize("argv,words", [
    (["sweep", "paper-health", "--param", "omega", "--range", "0.1", "2", "--points", "1000000"],
     ["--points = 1000000", "would need", "GB of memory", "at most"]),
    (["sweep", "paper-health", "--param", "omega", "--range", "0.1", "2", "--transient", "1000000000"],
     ["--transient = 1000000000", "would need", "memory", "at most"]),
    (["simulate", "paper-health", "--transient", "1000000000"],
     ["--transient = 1000000000 (mesh periods)", "would need", "GB of memory"]),
    (["simulate", "paper-fault", "--samples", "100000000", "--section", "fault"],
     ["--samples = 100000000 (section periods)", "would need", "18 mesh periods per fault-section sample"]),
    (["simulate", "paper-health", "--rtol", "1e-8"], ["--rtol", "--method cvodes only"]),
    (["simulate", "paper-health", "--method", "rk4", "--atol", "1e-9"], ["--atol", "--method cvodes only"]),
    (["simulate", "paper-health", "--no-figures", "--window", "flattop"], ["--window flattop", "--no-figures"]),
    (["simulate", "paper-health", "--no-figures", "--plot-periods", "5"], ["--plot-periods 5", "--no-figures"]),
    (["sweep", "paper-health", "--param", "omega", "--range", "0.1", "2", "--points2", "5"],
     ["--points2 5", "--param2"]),
    (["sweep", "paper-health", "--param", "omega", "--range", "0.1", "2", "--variable", "z", "--no-figures"],
     ["--variable z", "--no-figures"]),
])
def test_sizes_and_contradictions_refused_before_any_work(argv, words, tmp_path, capsys):
    out = tmp_path / "out"
    assert main(argv + ["--out", str(out)]) == 2
    err = capsys.readouterr().err
    line = err.strip().splitlines()[-1]
    assert line.startswith("casgear: error: ")
    for w in words:
        assert w in line, (w, line)
    assert not out.exists()


def test_speeds_printed_as_an_engineer_writes_them(tmp_path, capsys):
    """Omega = 1 on the default set: w_n / 2 pi = 9659.8 Hz mesh, 60 f_m / z_r = 10733 rpm input."""
    from casgear.cli.options import speed_number

    assert [speed_number(v) for v in (10733.1, 466.66, 0.5, 1.0e6)] == ["10733", "466.7", "0.5", "1000000"]
    assert _run("simulate", "paper-health", "--transient", 2, "--samples", 2, "--no-figures", *FAST,
                "--out", tmp_path / "o") == 0
    assert "Omega = 1 (9660 Hz mesh, 10733 rpm input)" in capsys.readouterr().out


def test_size_bound_is_the_memory_budget(monkeypatch):
    """check_size refuses exactly what would not fit, and its 'at most' fits."""
    from casgear.cli.options import check_size, memory_budget
    from casgear.errors import InputError

    monkeypatch.setenv("CASGEAR_MAX_MEMORY_MB", "1")
    assert memory_budget() == 10 ** 6
    check_size("--x", 999, unit="u", bytes_each=1000, what="w", fixed=1000)  # 1,000,000 B: fits
    with pytest.raises(InputError, match=r"--x = 1000 \(u\): would need 1\.001 MB of memory for w, more than the 1 MB allowed "
                       r"\(CASGEAR_MAX_MEMORY_MB\); at most 999 fits"):
        check_size("--x", 1000, unit="u", bytes_each=1000, what="w", fixed=1000)
    monkeypatch.setenv("CASGEAR_MAX_MEMORY_MB", "lots")
    with pytest.raises(InputError, match="CASGEAR_MAX_MEMORY_MB = 'lots'"):
        memory_budget()


def test_a_figure_that_fails_to_draw_leaves_no_file(tmp_path):
    """Issue 19 item 12: save_figure renders into memory first; a drawing that fails (as a kill
    would) leaves neither the file nor a temporary one, and the previous figure stays."""
    from casgear.plots import save_figure

    class Broken(matplotlib.artist.Artist):
        def draw(self, renderer):
            raise RuntimeError("drawing failed")

    target = tmp_path / "fig.png"
    fig, ax = plt.subplots()
    ax.plot([0, 1], [0, 1])
    save_figure(fig, target)
    before = target.read_bytes()
    fig, ax = plt.subplots()
    ax.add_artist(Broken())
    with pytest.raises(RuntimeError, match="drawing failed"):
        save_figure(fig, target)
    assert target.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fig.png"]


def test_a_warning_is_said_once_per_process_with_its_fix(tmp_path):
    """Two models, each building its stiffness: one Sainsot line, naming what changes theta_f (nothing
    but the tooth count) and the bore radii that would bring h_fi inside."""
    import subprocess
    import sys

    r = subprocess.run([sys.executable, "-m", "casgear.cli.main", "simulate", "paper-health", "paper-fault",
                        "--transient", "2", "--samples", "2", "--no-figures", *FAST, "--out", str(tmp_path / "o"),
                        "--set", "gears.bore_radius_sun_mm=18"],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    said = [x for x in r.stderr.splitlines() if "Sainsot" in x]
    assert len(said) == 1, r.stderr
    assert "no bore radius changes it" in said[0] and "inside for 26 <= z <= 301" in said[0]
    # the sun's h_fi = r_f / r_bore = 23.25 / 18 = 1.29 is below 1.4: bores of r_f / 7 .. r_f / 1.4 fit
    assert "h_fi = r_f/r_bore = 1.29 (sun, z = 18)" in said[0]
    assert "gears.bore_radius_sun_mm = 3.32..16.6 mm brings it inside" in said[0]


def test_orbit_names_the_model_and_its_fault_period(tmp_path, capsys):
    """Issue 23 items 3, 6: `orbit` prints the model's own name and the period its chip sets."""
    assert main(["orbit", "paper-fault", "--omega", "0.5", "--backlash", "2", "--transient", "50", "--no-figures",
                 "--no-accuracy", "--out", str(tmp_path / "o")]) == 0
    text = capsys.readouterr().out
    assert text.startswith("paper-fault: omega = 0.5") and "planetary_paper" not in text
    assert "the excitation repeats after 18 mesh periods (chipped sun tooth: fault period z_s = 18" in text


def test_continue_on_the_symmetric_default_set_groups_planet_modes_and_states_coverage(tmp_path, capsys):
    """Issue 23 items 1, 2 on the shipped 3-planet in-phase set: the permutation symmetry of identical
    in-phase planets makes every planet-mode multiplier exactly double, so a planet-mode period doubling is
    one point of multiplicity N - 1 = 2 whose critical eigenvectors have sun and carrier at rest (share 1);
    folds pass |mu - 1|; the branch from 0.5 turns back at its upper fold before 0.7 and the command says
    so (exit 1, the covered interval ends at that fold)."""
    out = tmp_path / "c"
    rc = main(["continue", "paper-health", "--param", "omega", "--range", "0.45", "0.7", "--start", "0.5",
               "--backlash", "2", "--transient", "200", "--quiet", "--no-figures", "--out", str(out)])
    cap = capsys.readouterr()
    s = json.loads((out / "continuation.json").read_text())
    groups = s["branches"][0]["special_groups"]
    planet = [g for g in groups if g["planet_mode"] is not None and g["planet_mode"] > 0.99]
    assert planet, groups
    for g in planet:
        assert g["multiplicity"] == 2 and g["expected"] == 2
    assert "= N - 1 = 2 for 3 identical planets" in cap.out
    folds = [g for g in groups if g["kind"] == "fold"]
    assert folds and all(g["fold"]["smooth"] for g in folds)
    cov = s["coverage"]
    top = max(g["value"] for g in folds)
    assert rc == 1 and cov["uncovered"] == [[cov["covered"][1], 0.7]] and cov["covered"][1] == top < 0.7
    err = [ln for ln in cap.err.splitlines() if ln.startswith("casgear: error:")]
    assert len(err) == 1 and f"turns back at the fold at omega = {top:.6g}" in err[0] and "--start" in err[0]
