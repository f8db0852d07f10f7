"""Fixtures shared by several test modules."""
from __future__ import annotations

import pytest


@pytest.fixture(scope="session")
def smoke_report(tmp_path_factory):
    """``casgear reproduce --smoke`` once per session: its output directory."""
    from casgear.cli.main import main

    out = tmp_path_factory.mktemp("reproduce")
    rc = main(["reproduce", "--smoke", "--quiet", "--out", str(out)])
    assert rc == 0
    return out


@pytest.fixture
def interrupt_steps(monkeypatch):
    """``interrupt_steps(n)``: the continuation engine's ``n``-th step raises
    KeyboardInterrupt (a Ctrl-C in the middle of a branch); ``interrupt_steps(None)``
    restores the real step (before a resumed run)."""
    import casgear.orbits.engine as E

    real = E.Engine.step_from

    def arm(n):
        if n is None:
            monkeypatch.setattr(E.Engine, "step_from", real)
            return
        calls = {"n": 0}

        def interrupted(self, *a, **kw):
            calls["n"] += 1
            if calls["n"] == n:
                raise KeyboardInterrupt
            return real(self, *a, **kw)

        monkeypatch.setattr(E.Engine, "step_from", interrupted)

    return arm


def pytest_collection_modifyitems(config, items):
    """Keep each test module on one xdist worker (its module-scoped fixtures are built once), except the
    modules marked ``xdist_group("smoke_report")``, which share one worker (and the one smoke run)."""
    for item in items:
        if item.get_closest_marker("xdist_group") is None:
            item.add_marker(pytest.mark.xdist_group(item.module.__name__))
