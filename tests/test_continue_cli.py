"""``casgear continue``: files, printed special points, interrupt and --resume,
bad input (one line, exit 2, nothing written)."""
from __future__ import annotations

import json

import numpy as np
import pytest

from casgear.cli.main import main
from casgear.io import read_table

#: a short stretch of the healthy period-1 branch at b = 2 around the ring-planet
#: meshes' first contact loss (a grazing near Omega = 0.421)
RUN = ["continue", "paper-health", "--param", "omega", "--range", "0.40", "0.44", "--start", "0.41", "--backlash",
       "2", "--transient", "200", "--quiet"]


def test_continue_writes_tables_figure_and_prints_special_points(tmp_path, capsys):
    out = tmp_path / "c"
    rc = main([*RUN, "--out", str(out)])
    text = capsys.readouterr().out
    assert rc == 0
    assert "grazing at omega = 0.421" in text and "contact-loss on rp1,rp2,rp3" in text
    assert "fold of the period-1 orbit at omega = 0.43" in text
    df, meta = read_table(out / "P1.parquet")
    assert {"omega", "stable", "mu_max_abs", "dte_sp1_min", "dte_rp1_min", "special"} <= set(df.columns)
    assert df["omega"].min() == pytest.approx(0.40) and df["omega"].max() == pytest.approx(0.44)
    assert meta["continuation"]["param"] == "omega" and meta["continuation"]["method"] == "shooting"
    sp, _ = read_table(out / "special_points.parquet")
    assert {"grazing", "fold"} <= set(sp["kind"])
    s = json.loads((out / "continuation.json").read_text())
    assert s["branches"][0]["label"] == "P1" and s["branches"][0]["status"] == "ok"
    assert s["provenance"]["model"].startswith("planetary")
    png = (out / "branches.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 20000
    pc, _ = read_table(out / "P1_poincare.parquet")
    assert set(pc["point_type"]) == {"regular", "special"}


def test_interrupted_run_resumes_to_the_same_tables(tmp_path, capsys, monkeypatch):
    import casgear.orbits.branches as B

    ref = tmp_path / "ref"
    assert main([*RUN, "--no-figures", "--out", str(ref)]) == 0
    want, _ = read_table(ref / "P1.parquet")
    out = tmp_path / "r"
    calls = {"n": 0}
    real = B.Engine.step_from

    def interrupted(self, *a, **kw):
        calls["n"] += 1
        if calls["n"] == 30:
            raise KeyboardInterrupt
        return real(self, *a, **kw)

    monkeypatch.setattr(B.Engine, "step_from", interrupted)
    assert main([*RUN, "--no-figures", "--out", str(out)]) == 130
    assert "resume" in capsys.readouterr().err
    assert (out / "checkpoints" / "P1.npz").exists()
    assert not (out / "P1.parquet").exists()       # nothing half-written
    monkeypatch.setattr(B.Engine, "step_from", real)
    assert main([*RUN, "--no-figures", "--resume", "--out", str(out)]) == 0
    got, _ = read_table(out / "P1.parquet")
    assert len(got) == len(want)
    np.testing.assert_allclose(got["omega"], want["omega"], rtol=0, atol=1e-12)
    assert list(got["special"]) == list(want["special"])


@pytest.mark.parametrize("argv,match", [
    (["--range", "0.7", "0.5"], "--range"),
    (["--range", "0.5", "nan"], "--range"),
    (["--ds", "-1"], "--ds"),
    (["--switch-pd", "-1"], "--switch-pd"),
    (["--detect", "folds"], "--detect"),
    (["--two-param", "backlash", "3", "1"], "--two-param"),
    (["--seed", "nowhere:3"], "not a directory"),
    (["--steps-per-period", "2"], "--steps-per-period"),
])
def test_bad_input_one_line_exit_2_nothing_written(tmp_path, capsys, argv, match):
    out = tmp_path / "o"
    base = ["continue", "paper-health", "--param", "omega", "--range", "0.4", "0.5"]
    # later options override the base's (argparse keeps the last)
    rc = main([*base, *argv, "--out", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2
    assert len(err) == 1 and err[0].startswith("casgear: error:") and match in err[0], err
    assert not out.exists()


@pytest.mark.parametrize("argv,match", [
    (["--param", "omegaa"], "--param 'omegaa'"),
    (["--start", "0.9"], "--start"),
    (["--two-param", "omega", "0", "1"], "must differ"),
])
def test_bad_model_input_exit_2(tmp_path, capsys, argv, match):
    out = tmp_path / "o"
    rc = main(["continue", "paper-health", "--param", "omega", "--range", "0.4", "0.5", *argv, "--out", str(out)])
    err = [ln for ln in capsys.readouterr().err.strip().splitlines() if not ln.startswith("casgear: warning:")]
    assert rc == 2 and len(err) == 1 and err[0].startswith("casgear: error:") and match in err[0], err
    assert not out.exists()
