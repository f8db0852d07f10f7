"""casgear reproduce: the studies in a tiny (--smoke) mode through the CLI.

Checks that index.html lists every figure file that exists, that the claims
table has its rows, that --resume keeps finished studies, and two claim
computations against direct ones: the fault section taken from a mesh-section
sweep equals a direct fault-section integration, and the "fault more
complex" fractions equal a per-point recount from the stored tables.
"""
from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest

from casgear.cli.main import main

#: One xdist worker runs every test of the session's reproduce smoke run (conftest.smoke_report).
pytestmark = pytest.mark.xdist_group("smoke_report")

STUDIES = ["fig04_05_tvms", "fig06_09_omega", "fig10_omega_backlash", "fig11_15_phase_omega",
           "fig16_19_backlash", "fig20_backlash_omega", "fig21_24_phase_backlash", "paper_fit", "beyond_basins",
           "beyond_diagnosis"]


@pytest.fixture(scope="module")
def smoke(smoke_report):
    return smoke_report  # tests/conftest.py: one smoke run shared with the browser test


@pytest.mark.slow
def test_every_figure_in_index(smoke):
    html = (smoke / "index.html").read_text()
    pngs = sorted(p.relative_to(smoke).as_posix() for p in (smoke / "figures").glob("*.png"))
    # Figs 4-5, 6, 7, 8, 9, 10, 2 x (11..15), 16, 17, 18, 19, 20, 2 x (21..24); the continued branches over
    # Figs 6, 9 and 16 (tests/test_reproduce_branches.py); beyond the paper: basin fractions (Omega, b), the
    # fractions on the zoom's and the b sweep's branches and the picture, the ring sensor's signal and spectrum
    # (no detectability map in the smoke mode)
    assert len(pngs) == 1 + 4 + 1 + 10 + 4 + 1 + 8 + 3 + 5 + 2
    for p in pngs:
        assert f"src='{p}'" in html, p
    doc = json.loads((smoke / "reproduce.json").read_text())
    listed = [f["file"] for s in doc["studies"] for f in s["figures"]]
    assert sorted(listed) == pngs
    assert [s["name"] for s in doc["studies"]] == STUDIES
    for n in (4, 6, 7, 8, 9, 10, 11, 15, 16, 19, 20, 21, 24):
        assert re.search(rf"fig{n:02d}_", html), n


@pytest.mark.slow
def test_claims_table_rows(smoke):
    html = (smoke / "index.html").read_text()
    doc = json.loads((smoke / "reproduce.json").read_text())
    claims = [c for s in doc["studies"] for c in s["claims"]]
    table = html.split("<h2 id='claims'>", 1)[1].split("</table>", 1)[0]
    rows = re.findall(r"<tr><td>(\d+)</td>", table)
    assert [int(r) for r in rows] == list(range(1, len(claims) + 1))
    assert all(c["agree"] in ("yes", "partly", "no", "n/a") for c in claims)
    text = " ".join(c["paper"] for c in claims)
    for needle in ("period-1 for Omega in 0..0.69", "between Omega 0.69 and 1.28", "1.28..1.48",
                   "chaotic again above Omega = 1.48", "multiple-period motion", "chaotic motion grows",
                   "enters chaos earlier", "period-1 for b in 0..1.095", "jump in the motion at b = 1.095",
                   "1.095..1.29", "1.29..1.53", "chaos in the b intervals", "more complex nonlinear",
                   "Omega = 0.5, b = 2", "b = 1.2", "amplitude of the chaotic motion increases"):
        assert needle in text, needle
    # every row says what we measured
    assert all(len(c["ours"]) > 10 for c in claims)
    meta = doc["meta"]
    for key in ("casgear_version", "git_revision", "model_health", "model_fault", "solver", "wall_s_per_study"):
        assert key in meta
    assert set(meta["wall_s_per_study"]) == set(STUDIES)


@pytest.mark.slow
def test_fault_section_equals_direct_fault_section(smoke):
    """The fault-section samples of a mesh-section sweep are the states a
    direct fault-section integration (``section="fault"``) visits."""
    from casgear.dynamics import attractor, load_sweep
    from casgear.report import MODES, StudyContext

    ctx = StudyContext(smoke, MODES["smoke"])
    fres = ctx.fault_section(load_sweep(smoke / "sweeps" / "omega_b2-fault"))
    system = ctx.system("fault")
    pc = system.period_cycles
    row = fres.points.iloc[1]
    S = fres.samples[fres.samples["point"] == row["point"]].sort_values("cycle")
    assert len(S) >= 1 and np.all(S["cycle"] % pc == 0)
    m = MODES["smoke"]
    # transient rounded up to whole fault periods: the first fault-section sample of the mesh sweep
    first = int(S["cycle"].iloc[0])
    a = attractor(system, {"omega": float(row["omega"]), "backlash": 2.0}, transient=first - pc,
                  samples=len(S), section="fault", integrator=ctx.period_map("fault"), classify={"rtol": m.rtol})
    assert list(a.cycles) == list(S["cycle"])
    np.testing.assert_allclose(a.samples, S[list(system.states)].to_numpy(), rtol=0, atol=1e-12)
    assert a.motion.label == row["label"]


@pytest.mark.slow
def test_complexity_fractions_recounted(smoke):
    """``complexity_summary`` of the Omega sweep against a per-point recount
    from the stored tables (periods in fault periods: lcm(n, 18)/18)."""
    from casgear.dynamics import load_sweep
    from casgear.report import MODES, StudyContext, compare_motions, complexity_summary

    ctx = StudyContext(smoke, MODES["smoke"])
    h = load_sweep(smoke / "sweeps" / "omega_b2-health")
    f = load_sweep(smoke / "sweeps" / "omega_b2-fault")
    ff = ctx.fault_section(f)
    pc = ctx.system("fault").period_cycles
    cs = complexity_summary(compare_motions(h, f, ff, "omega", pc))

    def rank(kind, n):
        return n if kind == "periodic" else 100 if kind == "quasi-periodic" else 1000 if kind == "chaotic" else None

    more = less = ranked = 0
    H = h.points.sort_values("omega")
    F = ff.points.sort_values("omega")
    for (_, a), (_, b) in zip(H.iterrows(), F.iterrows()):
        assert a["omega"] == b["omega"]
        na = math.lcm(int(a["period"]), pc) // pc if a["motion"] == "periodic" else 0
        ra, rb = rank(a["motion"], na), rank(b["motion"], int(b["period"]))
        if ra is None or rb is None:
            continue
        ranked += 1
        more += rb > ra
        less += rb < ra
    assert cs["ranked"] == ranked
    assert cs["more"] == pytest.approx(more / max(ranked, 1))
    assert cs["less"] == pytest.approx(less / max(ranked, 1))


@pytest.mark.slow
def test_resume_keeps_finished_studies(smoke, capsys):
    study = smoke / "studies" / "fig20_backlash_omega.json"
    before = {p.name: p.stat().st_mtime_ns for p in (smoke / "studies").glob("*.json")}
    study.unlink()  # as if the run had been interrupted in this study
    rc = main(["reproduce", "--smoke", "--quiet", "--resume", "--out", str(smoke)])
    assert rc == 0
    out = capsys.readouterr().out
    assert out.count("finished earlier") == len(STUDIES) - 1
    assert f"[{STUDIES.index('fig20_backlash_omega') + 1}/{len(STUDIES)}] fig20_backlash_omega: Fig 20" in out
    after = {p.name: p.stat().st_mtime_ns for p in (smoke / "studies").glob("*.json")}
    assert set(after) == set(before)
    assert all(after[k] == before[k] for k in before if k != study.name)


@pytest.mark.slow
def test_resume_other_mode_is_an_input_error(smoke, capsys):
    rc = main(["reproduce", "--quick", "--resume", "--only", "fig04_05_tvms", "--out", str(smoke)])
    assert rc == 2
    err = capsys.readouterr().err
    assert "holds a 'smoke' run" in err and err.count("\n") == 1


def test_unknown_study_is_an_input_error(tmp_path, capsys):
    rc = main(["reproduce", "--smoke", "--only", "fig99_nothing", "--out", str(tmp_path)])
    assert rc == 2
    assert "unknown study" in capsys.readouterr().err


def test_study_script_runs_alone(tmp_path):
    """``python studies/NAME.py --out DIR`` (here its ``STUDY.main``)."""
    from casgear.report import Study, discover, load_study_module

    path = dict(discover())["fig04_05_tvms"]
    study = load_study_module("fig04_05_tvms", path).STUDY
    assert isinstance(study, Study) and study.name == "fig04_05_tvms"
    assert study.main(["--smoke", "--quiet", "--out", str(tmp_path)]) == 0
    assert (tmp_path / "figures" / "fig04_05_tvms.png").exists()
    assert "fig04_05_tvms.png" in (tmp_path / "index.html").read_text()


def test_studies_are_data():
    """Every study declares STUDY = Study(name, title, compute) with compute(ctx), no run preamble."""
    import inspect

    from casgear.report import discover, load_study_module

    for name, path in discover():
        study = load_study_module(name, path).STUDY
        assert study.name == name and study.title
        assert list(inspect.signature(study.compute).parameters) == ["ctx"]
        assert "study_context" not in path.read_text()


def test_interrupted_run_is_marked_incomplete(tmp_path, monkeypatch, capsys):
    """An interrupted reproduce leaves index.html and claims.md saying so (which studies did not run),
    and the mark goes when a run finishes."""
    from casgear.report import Study

    real = Study.run

    def run(self, ctx):
        if self.name == "fig06_09_omega":
            raise KeyboardInterrupt
        return real(self, ctx)

    monkeypatch.setattr(Study, "run", run)
    rc = main(["reproduce", "--smoke", "--quiet", "--only", "fig04_05_tvms", "fig06_09_omega", "--out", str(tmp_path)])
    assert rc == 130 and "interrupted" in capsys.readouterr().err
    html = (tmp_path / "index.html").read_text()
    assert "Incomplete run" in html and "1 of 2 studies finished" in html and "fig06_09_omega" in html
    assert (tmp_path / "claims.md").read_text().startswith("**Incomplete run**: 1 of 2")
    assert json.loads((tmp_path / "reproduce.json").read_text())["meta"]["pending_studies"] == ["fig06_09_omega"]
    monkeypatch.setattr(Study, "run", real)
    assert main(["reproduce", "--smoke", "--quiet", "--resume", "--only", "fig04_05_tvms", "--out", str(tmp_path)]) == 0
    assert "Incomplete run" not in (tmp_path / "index.html").read_text()
    assert not (tmp_path / "claims.md").read_text().startswith("**Incomplete")


@pytest.mark.slow
def test_beyond_sections(smoke):
    """The basins and diagnosis sections beyond the paper: their figures, tables and claims rows; the
    healthy ring sensor obeys the in-phase sideband rule (energy off it below 1e-9 of the AC energy)."""
    html = (smoke / "index.html").read_text()
    for stem in ("beyond_basin_fractions", "beyond_basin_fractions_b", "beyond_basins_grid", "beyond_basin_branches",
                 "beyond_basin_branches_b", "beyond_diagnosis_signal", "beyond_diagnosis_spectrum"):
        assert f"src='figures/{stem}.png'" in html, stem
    doc = json.loads((smoke / "reproduce.json").read_text())
    st = {s["name"]: s for s in doc["studies"]}
    bas = st["beyond_basins"]
    rows = bas["tables"]["basin fractions along Omega (b = 2)"]
    assert {r["omega"] for r in rows} == {0.46, 0.5}
    for r in rows:
        lo, hi = (float(v) for v in r["ci95"].strip("[]").split(","))
        assert lo <= r["fraction"] <= hi
    assert bas["claims"] and "Figs 6, 9" in bas["claims"][0]["where"]
    # the b sweep at Omega = 1.6 (Fig 16's jump): fractions per value summing to 1, its own claims row
    rows_b = bas["tables"]["basin fractions along b (Omega = 1.6)"]
    assert {r["backlash"] for r in rows_b} == {0.12, 0.135}
    for b in (0.12, 0.135):
        assert sum(r["fraction"] for r in rows_b if r["backlash"] == b) == pytest.approx(1.0, abs=1e-9)
    assert any("Fig 16" in c["where"] for c in bas["claims"])
    dia = st["beyond_diagnosis"]
    ind = next(v for k, v in dia["tables"].items() if k.startswith("condition indicators"))
    assert len(ind) == 10 and all(r["detected"] == (abs(r["change"]) >= 0.1) for r in ind)
    text = dia["claims"][0]["ours"]
    healthy_off = float(re.search(r"holds when healthy \(energy off it ([0-9.e+-]+) of", text).group(1))
    assert healthy_off < 1e-9


def test_wilson_interval_against_the_quadratic():
    """Wilson's interval: the p with (f - p)^2 = z^2 p (1 - p) / n, solved here as a quadratic."""
    from casgear.report.basins import Z95, wilson

    for f, n in ((0.0, 120), (1.0, 120), (0.25, 120), (0.74, 200), (0.5, 16)):
        a = 1 + Z95 ** 2 / n
        roots = np.sort(np.roots([a, -(2 * f + Z95 ** 2 / n), f * f]).real)
        lo, hi = wilson(f, n)
        assert lo == pytest.approx(max(0.0, roots[0]), abs=1e-12) and hi == pytest.approx(min(1.0, roots[1]),
                                                                                          abs=1e-12)
        assert lo <= f <= hi
    assert wilson(1.0, 120)[0] < 1.0 and wilson(0.0, 120)[1] > 0.0     # no collapse at the ends


def test_detected_up_to_stops_at_a_false_alarm_or_an_unknown():
    # the report's "detected at every depth, no false alarm, for Omega <=": every depth detected and the
    # false alarm known to be absent, from the lowest Omega on (closed form on a hand-built table)
    import pandas as pd

    from casgear.report.diagnosis import _all_detected_up_to

    def table(rows):
        t = pd.DataFrame(rows, columns=["omega", "detected", "false_alarm"])
        t["false_alarm"] = t["false_alarm"].astype("boolean")
        return t

    both = [(0.3, True, False), (0.3, True, False), (0.4, True, False), (0.4, True, False)]
    assert _all_detected_up_to(table(both + [(0.5, True, True), (0.5, True, True)])) == "0.4"
    assert _all_detected_up_to(table(both + [(0.5, True, pd.NA), (0.5, True, pd.NA)])) == "0.4"
    assert _all_detected_up_to(table(both + [(0.5, False, False), (0.5, True, False)])) == "0.4"
    assert _all_detected_up_to(table(both + [(0.5, True, False), (0.5, True, False)])) == "0.5"
    assert _all_detected_up_to(table([(0.3, True, True), (0.4, True, False)])) == "-"
