"""Beyond the paper: can the chip be detected? -- what a sensor on the fixed
ring sees of the chipped sun tooth (time-synchronous average, order spectrum),
the condition indicators healthy vs faulty and the detectability map over
chip depth and Omega (default fault model, b = 2).  The computation is
:mod:`casgear.report.diagnosis`.

Run alone: ``python studies/beyond_diagnosis.py [--quick] --out DIR``.
"""
from __future__ import annotations

from casgear.report import Study
from casgear.report.diagnosis import NAME, TITLE, compute

STUDY = Study(NAME, TITLE, compute)

if __name__ == "__main__":
    raise SystemExit(STUDY.main())
