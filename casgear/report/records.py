"""What a study hands to the report: figures, claims, tables; saved as JSON
(``OUT/studies/<name>.json``) so a resumed run keeps finished studies."""
from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Mapping

from casgear.io import jsonable as _jsonable
from casgear.io import write_json

__all__ = ["Figure", "Claim", "StudyResult", "save_study", "load_study"]


@dataclass
class Figure:
    """One figure of the report: ``file`` relative to ``OUT`` (``figures/x.png``)."""

    file: str
    caption: str
    paper: str = ""  # the paper's figure number(s), e.g. "6"

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


@dataclass
class Claim:
    """One row of the claims table.

    ``agree`` is "yes", "partly", "no" or "n/a" (nothing to compare: the
    paper's claim concerns its own lost parameters only).
    """

    paper: str      # the paper's claim, in its words (shortened)
    ours: str       # what we measured
    agree: str      # yes | partly | no | n/a
    where: str = ""  # paper figure / section
    note: str = ""  # why the verdict
    continuation: str = ""  # the bifurcation values from continuation next to a brute-force interval
    fitted: str = ""  # the same claim on the fitted model (models/paper-fitted.toml), "" if not run
    fitted_agree: str = ""  # its verdict

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


@dataclass
class StudyResult:
    """What one study hands to the report."""

    name: str
    title: str
    figures: list[Figure] = field(default_factory=list)
    claims: list[Claim] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    wall_s: float = float("nan")
    sweeps: dict[str, dict[str, Any]] = field(default_factory=dict)  # name -> {wall_s, points, dir}
    mode: str = ""
    tables: dict[str, list[dict[str, Any]]] = field(default_factory=dict)
    beyond: list[dict[str, Any]] = field(default_factory=list)  # "beyond the paper" records (report.branches)
    #: claims of other studies evaluated on the fitted model: {study name: [{where, paper, ours, agree}]}
    fitted_claims: dict[str, list[dict[str, Any]]] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        d = asdict(self)
        return _jsonable(d)

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> "StudyResult":
        d = dict(d)
        d["figures"] = [Figure(**f) for f in d.get("figures", [])]
        d["claims"] = [Claim(**c) for c in d.get("claims", [])]
        return cls(**d)


def save_study(out: str | Path, res: StudyResult) -> Path:
    return write_json(Path(out) / "studies" / f"{res.name}.json", res.as_dict())


def load_study(out: str | Path, name: str) -> StudyResult | None:
    p = Path(out) / "studies" / f"{name}.json"
    if not p.exists():
        return None
    try:
        return StudyResult.from_dict(json.loads(p.read_text()))
    except (ValueError, TypeError, KeyError):
        return None
