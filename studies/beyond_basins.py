"""Beyond the paper: which motion a start reaches -- basin fractions along
Omega with their confidence intervals and the basin picture at Omega = 0.5
(healthy default model, b = 2).  The computation is
:mod:`casgear.report.basins`.

Run alone: ``python studies/beyond_basins.py [--quick] --out DIR``.
"""
from __future__ import annotations

from casgear.report import Study
from casgear.report.basins import NAME, TITLE, compute

STUDY = Study(NAME, TITLE, compute)

if __name__ == "__main__":
    raise SystemExit(STUDY.main())
