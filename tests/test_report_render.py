"""casgear reproduce draws its figures in the persistent worker pool (while
the next sweep runs): the files are those that drawing in the parent gives,
and the quick mode's sweeps use the adaptive transient, the full mode's the
paper's fixed 500 periods."""
from dataclasses import replace

import numpy as np
import pytest

from casgear.dynamics import AutoTransient
from casgear.report import StudyContext
from casgear.report.modes import MODES


def _figure():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(2, 1, figsize=(4, 3), constrained_layout=True)
    x = np.linspace(0, 6, 400)
    ax[0].plot(x, np.sin(x))
    ax[1].scatter(x[::7], np.cos(x[::7]), s=2)
    ax[0].set_title("render test")
    return fig


@pytest.mark.slow  # starts the worker pool (two processes importing casgear and matplotlib)
def test_figures_drawn_by_the_pool_equal_those_drawn_here(tmp_path):
    mode = replace(MODES["smoke"], workers=2)
    here = StudyContext(tmp_path / "here", mode, workers=1, show_progress=False)
    there = StudyContext(tmp_path / "there", mode, workers=2, show_progress=False)
    rec_here = here.save(_figure(), "f", "caption")
    rec_there = there.save(_figure(), "f", "caption")
    assert len(there._renders) == 1 and not here._renders  # given to the pool, not drawn here
    there.finish_figures()
    assert not there._renders
    a = (tmp_path / "here" / rec_here.file).read_bytes()
    b = (tmp_path / "there" / rec_there.file).read_bytes()
    assert b[:8] == b"\x89PNG\r\n\x1a\n" and len(b) > 2000
    import matplotlib.image as mpimg

    np.testing.assert_array_equal(mpimg.imread(tmp_path / "here" / rec_here.file),
                                  mpimg.imread(tmp_path / "there" / rec_there.file))
    assert len(a) > 2000


def test_quick_mode_uses_auto_transients_and_the_full_mode_the_papers_protocol():
    full, quick = MODES["full"], MODES["quick"]
    assert full.transient_setting() == 500 and "paper's protocol" in full.transient_text()
    t = quick.transient_setting()
    assert isinstance(t, AutoTransient) and t.max == quick.transient
    assert "adaptive" in quick.transient_text() and "not the paper's" in quick.transient_text()


@pytest.mark.slow
def test_an_unwritable_figure_is_reported(tmp_path):
    from casgear.errors import SolverError

    mode = replace(MODES["smoke"], workers=2)
    ctx = StudyContext(tmp_path / "r", mode, workers=2, show_progress=False)
    (ctx.out / "a-file").write_text("x")
    ctx.fig_dir = ctx.out / "a-file" / "figures"  # under a file: cannot be created
    ctx.save(_figure(), "g", "caption")
    with pytest.raises(SolverError, match="figures not written: g.png"):
        ctx.finish_figures()


def test_background_runs_beside_this_thread_and_reraises(tmp_path):
    import threading

    ctx = StudyContext(tmp_path / "r", MODES["smoke"], workers=1, show_progress=False)
    main = threading.get_ident()
    assert ctx.background(threading.get_ident).result() != main
    with pytest.raises(ZeroDivisionError):
        ctx.background(lambda: 1 / 0).result()
    ctx.prepare()  # one worker: nothing given to a pool
    assert ctx._builds == {}


@pytest.mark.slow  # starts the worker pool
def test_prepare_builds_the_period_maps_in_the_pool(tmp_path):
    import os

    mode = replace(MODES["smoke"], workers=2)
    ctx = StudyContext(tmp_path / "r", mode, workers=2, show_progress=False)
    ctx.prepare()
    tasks = dict(ctx._builds)
    assert set(tasks) == {"health", "fault"}
    pm = ctx.period_map("health")  # waits for its build, then finds the library in the cache
    assert "health" not in ctx._builds and "fault" in ctx._builds
    assert tasks["health"].done() and tasks["health"].worker != os.getpid()
    assert pm.method == "compiled" and pm.library_path.exists()
    ctx.prepare()  # idempotent: nothing submitted twice
    assert set(ctx._builds) == {"fault"} and ctx._builds["fault"] is tasks["fault"]
