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
