"""``OUT/index.html``, ``OUT/reproduce.json`` and ``OUT/claims.md``."""
from __future__ import annotations

import html
import json
import math
from pathlib import Path
from typing import Any, Mapping, Sequence

from casgear.io import jsonable as _jsonable
from casgear.io import write_json, write_text
from casgear.report.records import StudyResult

__all__ = ["write_index", "claims_markdown"]


_AGREE_COLORS = {"yes": "#d9f2d9", "partly": "#fff2cc", "no": "#f8d7da", "n/a": "#eeeeee"}

_CSS = """
body { font-family: system-ui, -apple-system, Segoe UI, sans-serif; max-width: 1250px; margin: 2em auto;
       padding: 0 1em; color: #222; line-height: 1.45; }
h1 { font-size: 1.6em; } h2 { border-bottom: 1px solid #ccc; padding-bottom: .2em; margin-top: 2em; }
table { border-collapse: collapse; margin: 1em 0; font-size: .92em; }
th, td { border: 1px solid #ccc; padding: .35em .6em; vertical-align: top; text-align: left; }
th { background: #f3f3f3; }
figure { margin: 1.5em 0; } figure img { max-width: 100%; border: 1px solid #ddd; }
figcaption { font-size: .93em; color: #333; margin-top: .4em; }
.small { font-size: .85em; color: #555; } code { background: #f5f5f5; padding: 0 .2em; }
.note { background: #f7f7fb; border-left: 4px solid #88a; padding: .5em 1em; }
.incomplete { background: #fff3cd; border-left: 4px solid #c90; padding: .5em 1em; }
"""


def _esc(s: Any) -> str:
    return html.escape(str(s))


def write_index(out: str | Path, studies: Sequence[StudyResult], meta: Mapping[str, Any]) -> Path:
    """Write ``out/index.html``, ``out/reproduce.json`` and ``out/claims.md``.

    Parameters
    ----------
    out : path
    studies : the finished studies, in paper order
    meta : run metadata (versions, revision, model hashes, solver settings,
        mode, wall times); shown in a table.

    Returns
    -------
    Path of index.html
    """
    out = Path(out)
    claims = [(s, c) for s in studies for c in s.claims]
    fitted = _fitted_column(studies, claims)
    pending = list(meta.get("pending_studies") or [])
    counts = {k: sum(1 for _, c in claims if c.agree == k) for k in ("yes", "partly", "no", "n/a")}
    h = ["<!DOCTYPE html>", "<html lang='en'><head><meta charset='utf-8'><link rel='icon' href='data:,'>",
         "<title>casgear reproduce: nonlinear dynamics of a planetary gear set with a chipped sun tooth</title>",
         f"<style>{_CSS}</style></head><body>",
         "<h1>casgear reproduce: the paper's figure set, health vs fault</h1>",
         *([f"<p class='incomplete' id='incomplete'><b>Incomplete run</b>: {len(studies)} of "
            f"{len(studies) + len(pending)} studies finished; not yet run: {_esc(', '.join(pending))}. "
            f"Rerun the same command with <code>--resume</code> to finish it (finished studies are kept).</p>"]
           if pending else []),
         "<p class='note'>Model: DESIGN.md's default planetary set (18/18/54 teeth, 3 planets, m = 3 mm, "
         "100 N m on the carrier, tip chip 1.5 mm deep on sun tooth 0), <b>not</b> the paper's own tables, "
         "which did not survive. The paper's intervals are quoted for comparison; our intervals are measured "
         "on our model and are expected to differ in position. Dimensionless: Ω = ω<sub>m</sub>/ω<sub>n</sub>, "
         "b = backlash/b<sub>c</sub> (b<sub>c</sub> = 10 µm); the diagram variable is the sun-planet dynamic "
         "transmission error of planet 1 over b<sub>c</sub>. Every period-n says the Poincaré section it counts "
         "in: <i>(mesh)</i> one sample per mesh period T, <i>(fault)</i> one per fault period 18 T.</p>",
         f"<p>Mode <b>{_esc(meta.get('mode', '?'))}</b>; wall time of the studies "
         f"<b>{_fmt_s(meta.get('wall_s_all_studies', meta.get('wall_s')))}</b> (this session "
         f"{_fmt_s(meta.get('wall_s'))}); {len(studies)} studies, "
         f"{sum(len(s.figures) for s in studies)} figures, {len(claims)} claims "
         f"({counts['yes']} agree, {counts['partly']} partly, {counts['no']} disagree, {counts['n/a']} n/a).</p>",
         "<h2 id='contents'>Contents</h2><ul>"]
    h.append("<li><a href='#claims'>Claims table: paper vs our result</a></li>")
    if any(s.beyond for s in studies):
        h.append("<li><a href='#beyond'>Beyond the paper: what bounds each motion (continuation)</a></li>")
    for s in studies:
        h.append(f"<li><a href='#{_esc(s.name)}'>{_esc(s.title)}</a> ({len(s.figures)} figures, "
                 f"{_fmt_s(s.wall_s)})</li>")
    h.append("<li><a href='#meta'>Run metadata</a></li></ul>")

    h.append("<h2 id='claims'>Claims table: paper's claim | our result</h2>")
    h.append("<table><tr><th>#</th><th>paper (figure)</th><th>paper's claim</th><th>our result</th>"
             "<th>agree?</th>" + ("<th>fitted model (models/paper-fitted.toml)</th><th>agree? (fitted)</th>"
                                  if fitted else "") + "</tr>")
    for k, (s, c) in enumerate(claims, 1):
        col = _AGREE_COLORS.get(c.agree, "#fff")
        note = f"<br><span class='small'>{_esc(c.note)}</span>" if c.note else ""
        note += _continuation_html(c)
        fc = ""
        if fitted:
            fo, fa = fitted[k - 1]
            fc = (f"<td>{_esc(fo)}</td><td style='background:{_AGREE_COLORS.get(fa, '#fff')}'><b>{_esc(fa)}</b></td>"
                  if fo else "<td class='small'>not run on the fitted model</td><td></td>")
        h.append(f"<tr><td>{k}</td><td>{_esc(c.where)}</td><td>{_esc(c.paper)}</td><td>{_esc(c.ours)}{note}</td>"
                 f"<td style='background:{col}'><b>{_esc(c.agree)}</b></td>{fc}</tr>")
    h.append("</table>")
    h += _beyond_html(studies)

    for s in studies:
        h.append(f"<h2 id='{_esc(s.name)}'>{_esc(s.title)}</h2>")
        h.append(f"<p class='small'>study <code>studies/{_esc(s.name)}.py</code>, wall time {_fmt_s(s.wall_s)}"
                 + (", sweeps (points, compute time when run): " +
                    ", ".join(f"<code>{_esc(n)}</code> {v.get('points')} pts {_fmt_s(v.get('compute_s', v.get('wall_s')))}"
                              for n, v in s.sweeps.items())
                    if s.sweeps else "") + "</p>")
        for n in s.notes:
            h.append(f"<p>{_esc(n)}</p>")
        for f in s.figures:
            tag = f"Fig. {_esc(f.paper)} (paper) &mdash; " if f.paper else ""
            h.append(f"<figure id='{_esc(Path(f.file).stem)}'><a href='{_esc(f.file)}'><img src='{_esc(f.file)}' "
                     f"alt='{_esc(Path(f.file).stem)}' loading='lazy'></a>"
                     f"<figcaption><b>{tag}<code>{_esc(f.file)}</code></b>: {_esc(f.caption)}</figcaption></figure>")
        for tname, rows in (s.tables or {}).items():
            if not rows:
                continue
            cols = list(rows[0])
            h.append(f"<p><b>{_esc(tname)}</b></p><table><tr>" + "".join(f"<th>{_esc(c)}</th>" for c in cols) + "</tr>")
            for r in rows:
                h.append("<tr>" + "".join(f"<td>{_esc(_fmt_cell(r.get(c)))}</td>" for c in cols) + "</tr>")
            h.append("</table>")

    h.append("<h2 id='meta'>Run metadata</h2><table>")
    for k, v in meta.items():
        if isinstance(v, (dict, list)):
            v = json.dumps(v, indent=None, default=str)
        h.append(f"<tr><th>{_esc(k)}</th><td><code>{_esc(v)}</code></td></tr>")
    h.append("</table>")
    h.append("<p class='small'>Sweep tables: <code>casgear.dynamics.load_sweep(OUT/sweeps/NAME)</code>.</p>")
    h.append("</body></html>")
    path = write_text(out / "index.html", "\n".join(h) + "\n")
    doc = {"meta": _jsonable(dict(meta)), "studies": [s.as_dict() for s in studies]}
    write_json(out / "reproduce.json", doc)
    write_text(out / "claims.md", claims_markdown(studies, pending=pending))
    return path


def claims_markdown(studies: Sequence[StudyResult], *, pending: Sequence[str] = ()) -> str:
    """The claims table as Markdown (``OUT/claims.md``, docs/reproduce.md); with the
    fitted model's column when a study evaluated claims on it.  ``pending``: the
    studies of an unfinished run that have not run yet (an "incomplete" line first)."""
    def cell(s: str) -> str:
        return str(s).replace("|", "/").replace("\n", " ")

    claims = [(s, c) for s in studies for c in s.claims]
    fitted = _fitted_column(studies, claims)
    head = "| # | paper (figure) | paper's claim | our result | agree? |"
    if fitted:
        head += " fitted model | agree? (fitted) |"
    lines = [head, "| " + " | ".join(["---"] * (head.count("|") - 1)) + " |"]
    if pending:
        lines = [f"**Incomplete run**: {len(studies)} of {len(studies) + len(pending)} studies finished; not yet "
                 f"run: {', '.join(pending)} (rerun with --resume).", ""] + lines
    for k, (s, c) in enumerate(claims, 1):
        ours = cell(c.ours) + (f" *({cell(c.note)})*" if c.note else "")
        ours += f" [{cell(c.continuation)}]" if getattr(c, "continuation", "") else ""
        row = f"| {k} | {cell(c.where)} | {cell(c.paper)} | {ours} | **{c.agree}** |"
        if fitted:
            fo, fa = fitted[k - 1]
            row += f" {cell(fo) or '(not run)'} | {'**' + fa + '**' if fa else ''} |"
        lines.append(row)
    return "\n".join(lines) + "\n"


def _fitted_column(studies: Sequence[StudyResult], claims) -> list[tuple[str, str]] | None:
    """(result, verdict) on the fitted model for every claim, or None when no study ran the fitted
    model: a claim's own ``fitted`` fields, else the row of the same study, place and claim in some
    study's ``fitted_claims``."""
    lookup = {}
    for s in studies:
        for name, rows in (getattr(s, "fitted_claims", None) or {}).items():
            for r in rows:
                lookup[(name, r.get("where", ""), r.get("paper", ""))] = (r.get("ours", ""), r.get("agree", ""))
    col = []
    for s, c in claims:
        if getattr(c, "fitted", ""):
            col.append((c.fitted, c.fitted_agree))
        else:
            col.append(lookup.get((s.name, c.where, c.paper), ("", "")))
    return col if any(fo for fo, _ in col) else None


def _continuation_html(c) -> str:
    """The continuation's bifurcation values under a claim's brute-force result."""
    txt = getattr(c, "continuation", "")
    return f"<br><span class='small'><b>continuation:</b> {_esc(txt)}</span>" if txt else ""


#: Columns of the "beyond the paper" tables, per kind of record.
_BEYOND_COLUMNS = {
    "periodic interval": ("figure", "motion", "brute force", "begins", "ends", "branch"),
    "grazing": ("figure", "text"),
    "period-doubling cascade": ("figure", "text", "interval", "ratio"),
}
_BEYOND_TITLES = {
    "periodic interval": "Every periodic interval of the brute-force diagrams (health), bounded by what ends it",
    "grazing": "Grazing onsets: where a mesh first loses contact (drive flank) or first touches its back flank",
    "period-doubling cascade": "The period-doubling cascade into chaos (branch switching) and the ratios of its "
                               "successive intervals (Feigenbaum's 4.669 in the limit)",
}


def _beyond_html(studies: Sequence[StudyResult]) -> list[str]:
    """Section "beyond the paper": the records of :mod:`casgear.report.branches`."""
    recs = [r for s in studies for r in (getattr(s, "beyond", None) or [])]
    if not recs:
        return []
    h = ["<h2 id='beyond'>Beyond the paper: what bounds each motion (continuation)</h2>",
         "<p>The paper reads its intervals off the brute-force diagrams. Here each periodic interval of our "
         "diagrams is followed by pseudo-arclength continuation of the periodic orbit the sweep sits on "
         "(<code>casgear.orbits.continuation</code>), and the bifurcation that bounds its stable stretch is "
         "located: a fold (a multiplier through +1), a period doubling (through -1), a Neimark-Sacker point (a "
         "complex pair), a branch point; the brute-force interval ends within one grid step of it when the sweep "
         "follows that orbit. Grazings are where an extremum of a mesh deflection (from the orbit's true "
         "extrema, not from samples) reaches the dead-zone edge. Values in the diagrams' dimensionless "
         "parameter; periods in mesh periods.</p>"]
    for r in recs:
        if r.get("item") == "method":
            h.append(f"<p class='small'>Fig. {_esc(r.get('figure'))}: continuation in <code>{_esc(r.get('param'))}"
                     f"</code> over {_esc(_fmt_range(r.get('range')))} by <b>{_esc(r.get('method'))}</b> "
                     f"({_esc(r.get('mode'))} mode), {_esc(r.get('branches'))} branches, {_esc(r.get('orbits'))} "
                     f"orbits, {_fmt_s(r.get('seconds'))} ({_fmt_s(r.get('cpu_s'))} CPU)"
                     + (f"; not continued: {_esc(r.get('errors'))}" if r.get("errors") else "") + ".</p>")
    for item, cols in _BEYOND_COLUMNS.items():
        rows = [r for r in recs if r.get("item") == item]
        if not rows:
            continue
        h.append(f"<p><b>{_esc(_BEYOND_TITLES[item])}</b></p><table><tr>"
                 + "".join(f"<th>{_esc(c)}</th>" for c in cols) + "</tr>")
        for r in rows:
            h.append("<tr>" + "".join(f"<td>{_esc(_fmt_cell(r.get(c)))}</td>" for c in cols) + "</tr>")
        h.append("</table>")
    return h


def _fmt_range(v: Any) -> str:
    try:
        return f"{float(v[0]):.4g}..{float(v[1]):.4g}"
    except (TypeError, ValueError, IndexError):
        return str(v)


def _fmt_cell(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.4g}" if math.isfinite(v) else "-"
    return "" if v is None else str(v)


def _fmt_s(v: Any) -> str:
    try:
        v = float(v)
    except (TypeError, ValueError):
        return "?"
    if not math.isfinite(v):
        return "?"
    return f"{v:.0f} s" if v < 120 else f"{v / 60:.1f} min"
