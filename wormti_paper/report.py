"""The paper report: its figures 4-11 drawn from the study stores, each claim's verdict, report.md / .html."""

from __future__ import annotations

import base64
import html
import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from wormti.analysis import steady_summary
from wormti.io.results import Results

from . import claims as cl
from .studies import STUDIES


def _png_b64(path: Path) -> str:
    return base64.b64encode(path.read_bytes()).decode()


def reproduce_report(stores: Mapping[str, Any], outdir: str | Path, notes: Mapping[str, Any] | None = None
                     ) -> dict[str, Any]:
    """Figures 4-11, report.md and report.html (images embedded as base64) in `outdir`.

    `stores`: study name -> Results (sweep studies) or (tables, attrs, runs) (the optimisation).
    `notes`: shown at the top (mode, overrides, timings). Returns {"figures", "claims", "report_md", ...}.
    """
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    sections = []
    all_claims: list[cl.Claim] = []
    for study in STUDIES:
        if study not in stores:
            continue
        res = stores[study]
        figs = STUDIES[study].figures(res, outdir)
        try:
            claims = STUDIES[study].verdicts(res)
        except cl.AnalysisError as exc:
            claims = [cl.Claim(study, "", cl.UNTESTED, str(exc))]
        steady = steady_summary(res) if isinstance(res, Results) else (
            steady_summary(res[2]) if res[2] is not None else None)
        all_claims += claims
        sections.append((study, figs, claims, steady))
    md = _markdown(sections, notes or {})
    (outdir / "report.md").write_text(md)
    (outdir / "report.html").write_text(_html(sections, notes or {}, outdir))
    (outdir / "claims.json").write_text(cl.claims_json(all_claims))
    counts = {v: sum(c.verdict == v for c in all_claims) for v in (cl.AGREES, cl.PARTLY, cl.DISAGREES, cl.UNTESTED)}
    return {"output": str(outdir), "report_md": str(outdir / "report.md"), "report_html": str(outdir / "report.html"),
            "figures": [f for _, figs, _, _ in sections for f, _ in figs], "verdicts": counts,
            "claims": [{"figure": c.figure, "verdict": c.verdict, "finding": c.finding} for c in all_claims]}


def _steady_text(steady) -> str:
    if not steady:
        return ""
    return (f"WOB steady (running mean within 5 % of its final-window mean before the last 20 % of the record) in "
            f"{steady['steady']} of {steady['instances']} instances over {steady['duration_s']:g} s"
            + (f"; the latest settled at {steady['latest_settling_s']:.2f} s" if steady["steady"] else "") + ".")


def _markdown(sections, notes) -> str:
    lines = ["# wormti against the paper", "",
             "Wang, Ni, Wang, *A new drilling method — earthworm-like vibration drilling*, PLoS ONE 13(4): "
             "e0194582 (2018). Each figure below is wormti's version of the paper's figure; the quotes are the "
             "paper's own sentences (its figures are not available, only its text).", ""]
    for k, v in notes.items():
        lines.append(f"- **{k}**: {v}")
    lines += ["", "| figure | verdict | finding |", "|---|---|---|"]
    for _, _, claims, _ in sections:
        for c in claims:
            lines.append(f"| {c.figure} | **{c.verdict}** | {c.finding} |")
    lines.append("")
    for study, figs, claims, steady in sections:
        lines += [f"## {study}", ""]
        for name, cap in figs:
            lines += [f"![{cap}]({name})", "", f"*{cap}*", ""]
        if steady:
            lines += [_steady_text(steady), ""]
        for c in claims:
            lines += [f"> {c.quote}", ">", f"> — the paper ({c.figure})", "",
                      f"**wormti {c.verdict}**: {c.finding}.", "", "<details><summary>numbers</summary>", "",
                      "```json", json.dumps(c.numbers, indent=1, default=cl._jsonable), "```", "", "</details>", ""]
    return "\n".join(lines)


VERDICT_COLOURS = {cl.AGREES: "#1a7f37", cl.PARTLY: "#9a6700", cl.DISAGREES: "#cf222e", cl.UNTESTED: "#57606a"}


def _html(sections, notes, outdir: Path) -> str:
    e = html.escape
    parts = ["<!DOCTYPE html><html><head><meta charset='utf-8'><title>wormti against the paper</title>",
             "<style>body{font-family:sans-serif;max-width:1100px;margin:auto;padding:1em;line-height:1.4}"
             "img{max-width:100%;border:1px solid #ddd}blockquote{border-left:4px solid #ccc;margin:0;padding:0 1em;"
             "color:#444}table{border-collapse:collapse}td,th{border:1px solid #ccc;padding:4px 8px;"
             "vertical-align:top}pre{background:#f6f8fa;padding:8px;overflow:auto;font-size:12px}</style></head><body>",
             "<h1>wormti against the paper</h1>",
             "<p>Wang, Ni, Wang, <i>A new drilling method — earthworm-like vibration drilling</i>, PLoS ONE 13(4): "
             "e0194582 (2018). The quotes are the paper's own sentences.</p><ul>"]
    parts += [f"<li><b>{e(str(k))}</b>: {e(str(v))}</li>" for k, v in notes.items()]
    parts.append("</ul><table><tr><th>figure</th><th>verdict</th><th>finding</th></tr>")
    for _, _, claims, _ in sections:
        for c in claims:
            parts.append(f"<tr><td>{e(c.figure)}</td><td style='color:{VERDICT_COLOURS.get(c.verdict, '#000')}'>"
                         f"<b>{e(c.verdict)}</b></td><td>{e(c.finding)}</td></tr>")
    parts.append("</table>")
    for study, figs, claims, steady in sections:
        parts.append(f"<h2>{e(study)}</h2>")
        for name, cap in figs:
            parts.append(f"<figure><img alt='{e(cap)}' src='data:image/png;base64,{_png_b64(outdir / name)}'>"
                         f"<figcaption>{e(cap)}</figcaption></figure>")
        if steady:
            parts.append(f"<p>{e(_steady_text(steady))}</p>")
        for c in claims:
            parts.append(f"<blockquote>{e(c.quote)}<br>— the paper ({e(c.figure)})</blockquote>"
                         f"<p><b style='color:{VERDICT_COLOURS.get(c.verdict, '#000')}'>wormti {e(c.verdict)}</b>: "
                         f"{e(c.finding)}.</p><details><summary>numbers</summary><pre>"
                         f"{e(json.dumps(c.numbers, indent=1, default=cl._jsonable))}</pre></details>")
    parts.append("</body></html>")
    return "\n".join(parts)
