"""The paper report: its figures 4-11 drawn from the study stores, each claim's verdict, report.md / .html."""

from __future__ import annotations

import base64
import html
import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from wormti.analysis import display_values, steady_summary, swept_keys
from wormti.io.results import Results

from . import claims as cl
from .studies import STUDIES


def _png_b64(path: Path) -> str:
    return base64.b64encode(path.read_bytes()).decode()


PROTOCOL_TITLES = {"static_limit": "static_limit (the paper's start: impending slack-off)",
                   "sliding": "sliding (drilling ahead at the ROP, WOB_0 at the bit)"}


PROTOCOL_FIGURES = (
    ("protocols_top_force.png", "delta_wob and the mean WOB with the tools off and on against the top force around "
     "each protocol's hook load (BHA-3, 4 MPa, 24 Hz, c = 50 N s/m2; wormti_paper/data/top_force_*.toml)"),
    ("protocols_top_force_well_4200.png", "the same on well_4200 with the paper's starting layout (1740 / 2945 / "
     "3700 m, 4 MPa, 30 Hz, c = 50 N s/m2; wormti_paper/data/top_force_well_4200_*.toml)"),
    ("protocols_frequency_converged.png", "delta_wob against frequency to 300 Hz at h = 5, 2.5 and 1.25 m under both "
     "protocols (BHA-3, 2 MPa, c = 50 N s/m2; wormti_paper/data/frequency_converged.toml)"),
)
"""Figures of the two protocol studies that `wormti reproduce` does not run (their commands and wall times are in
docs/paper-studies.md; scripts/protocol-figures.py draws them from those stores): shown in a last section when they
are in the report's folder."""


def _by_protocol(obj) -> dict[str, Any]:
    """{protocol: store}: a study's stores as `open_study` gives them, or one bare store."""
    from .studies import protocol_of

    if isinstance(obj, Mapping):
        return dict(obj)
    return {protocol_of(obj, "static_limit"): obj}


def reproduce_report(stores: Mapping[str, Any], outdir: str | Path, notes: Mapping[str, Any] | None = None
                     ) -> dict[str, Any]:
    """Figures 4-11, report.md and report.html (images embedded as base64) in `outdir`.

    `stores`: study name -> {protocol: store} (as `open_study` gives, the paper's file first) or one store:
    Results (sweep studies) or (tables, attrs, runs) (the optimisation). The first protocol's figures go in
    `outdir`, the others' in `outdir/PROTOCOL/`; each study gets a table of both protocols side by side.
    `notes`: shown at the top (mode, overrides, timings). Returns {"figures", "claims", "report_md", ...}.
    """
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    sections = []
    all_claims: list[cl.Claim] = []
    for study in STUDIES:
        if study not in stores:
            continue
        parts = []
        for k, (protocol, res) in enumerate(_by_protocol(stores[study]).items()):
            sub = "" if k == 0 else f"{protocol}/"
            (outdir / sub).mkdir(parents=True, exist_ok=True)
            figs = [(sub + name, cap if not sub else f"{cap} ({protocol})")
                    for name, cap in STUDIES[study].figures(res, outdir / sub)]
            try:
                claims = STUDIES[study].verdicts(res)
            except cl.AnalysisError as exc:
                claims = [cl.Claim(study, "", cl.UNTESTED, str(exc))]
            for c in claims:
                c.protocol = protocol
            steady = steady_summary(res) if isinstance(res, Results) else (
                steady_summary(res[2]) if res[2] is not None else None)
            all_claims += claims
            parts.append((protocol, figs, claims, steady, res))
        sections.append((study, parts, side_by_side(parts)))
    extra = [(name, cap) for name, cap in PROTOCOL_FIGURES if (outdir / name).is_file()]
    if extra:
        sections.append(("the two protocols: top-force sensitivity and a grid-converged frequency study",
                         [("drawn from the stores of docs/paper-studies.md's commands, not by this run", extra,
                           [], None, None)], ([], [])))
    md = _markdown(sections, notes or {})
    (outdir / "report.md").write_text(md)
    (outdir / "report.html").write_text(_html(sections, notes or {}, outdir))
    (outdir / "claims.json").write_text(cl.claims_json(all_claims))
    counts = {v: sum(c.verdict == v for c in all_claims) for v in (cl.AGREES, cl.PARTLY, cl.DISAGREES, cl.UNTESTED)}
    return {"output": str(outdir), "report_md": str(outdir / "report.md"), "report_html": str(outdir / "report.html"),
            "figures": [f for _, parts, _ in sections for _, figs, _, _, _ in parts for f, _ in figs],
            "verdicts": counts,
            "claims": [{"figure": c.figure, "protocol": c.protocol, "verdict": c.verdict, "finding": c.finding}
                       for c in all_claims]}


def _label(v) -> str:
    if v is None:
        return "-"
    if isinstance(v, tuple):
        return "/".join(f"{x:g}" for x in v)
    return f"{v:g}" if isinstance(v, float) else str(v)


def _sweep_rows(res: Results) -> dict[tuple, tuple[float, float, float]]:
    """Tools-on instances of a sweep store: (swept-key labels) -> (baseline WOB, WOB, delta_wob) in kN."""
    keys = [k for k in swept_keys(res) if not k.startswith("drilling.initial_")]
    labels = {k: display_values(res, k) for k in keys}
    d = res.data
    rows = {}
    for i in np.flatnonzero(d["is_baseline"] == 0):
        b = int(d["baseline_index"][i])
        rows[tuple(_label(labels[k][i]) for k in keys)] = (
            float(d["wob_mean_n"][b]) * 1e-3, float(d["wob_mean_n"][i]) * 1e-3, float(d["delta_wob_n"][i]) * 1e-3)
    return rows


def _opt_rows(record) -> dict[tuple, tuple]:
    """An optimisation record: (what,) -> (positions, delta_wob kN) for the start, the local search and the
    best layout."""
    s = json.loads(record[1].get("summary", "{}"))

    def pos(x):
        return " / ".join(f"{v:.0f}" for v in x)

    return {("start",): (pos(s.get("start_m", [])), s.get("start_delta_wob_n", np.nan) * 1e-3),
            ("local search",): (pos(s.get("final_m", [])), s.get("final_delta_wob_n", np.nan) * 1e-3),
            ("best of all searches",): (pos(s.get("best_m", [])), s.get("best_delta_wob_n", np.nan) * 1e-3)}


def side_by_side(parts) -> tuple[list[str], list[list[str]]]:
    """One table of a study's protocols next to each other: (header, rows), matched on the swept keys'
    values (an optimisation: start, local search, best)."""
    if not parts:
        return [], []
    if parts[0][4] is None:
        return [], []
    opt = not isinstance(parts[0][4], Results)
    per = [(p, _opt_rows(res) if opt else _sweep_rows(res)) for p, _, _, _, res in parts]
    if opt:
        head = ["layout"] + [f"{p}: {c}" for p, _ in per for c in ("positions (m)", "delta_wob (kN)")]
    else:
        keys = [k for k in swept_keys(parts[0][4]) if not k.startswith("drilling.initial_")]
        head = keys + [f"{p}: {c}" for p, _ in per for c in ("tools off", "WOB", "delta_wob")]
    order = list(dict.fromkeys(k for _, rows in per for k in rows))
    body = []
    for key in order:
        row = list(key)
        for _, rows in per:
            vals = rows.get(key)
            if opt:
                row += [vals[0], f"{vals[1]:.1f}"] if vals else ["-", "-"]
            else:
                row += [f"{x:.1f}" for x in vals] if vals else ["-"] * 3
        body.append(row)
    return head, body


def _steady_text(steady) -> str:
    if not steady:
        return ""
    return (f"WOB steady (running mean within 5 % of its final-window mean before the last 20 % of the record) in "
            f"{steady['steady']} of {steady['instances']} instances over {steady['duration_s']:g} s"
            + (f"; the latest settled at {steady['latest_settling_s']:.2f} s" if steady["steady"] else "") + ".")


def _intro() -> list[str]:
    return ["Each study runs under both starting protocols (engineering.md §11) where its folder has both files: "
            "`static_limit`, the paper's start at impending slack-off, sits on the hang-up boundary, so its "
            "`delta_wob` is the friction the tools release at that boundary plus what they add; `sliding` starts "
            "drilling ahead at the ROP with `drilling.initial_wob_n` at the bit and the top force that holds that "
            "state, so its `delta_wob` is what the tools add at the same surface load. The paper's figures and "
            "verdicts are the static_limit ones; the sliding ones answer the same question for a string that is "
            "already drilling. WOB values are window means in kN."]


def _md_table(head, body) -> list[str]:
    if not head:
        return []
    return ["| " + " | ".join(head) + " |", "|" + "---|" * len(head),
            *("| " + " | ".join(str(x) for x in row) + " |" for row in body), ""]


def _markdown(sections, notes) -> str:
    lines = ["# wormti against the paper", "",
             "Wang, Ni, Wang, *A new drilling method — earthworm-like vibration drilling*, PLoS ONE 13(4): "
             "e0194582 (2018). Each figure below is wormti's version of the paper's figure; the quotes are the "
             "paper's own sentences (its figures are not available, only its text).", "", *_intro(), ""]
    for k, v in notes.items():
        lines.append(f"- **{k}**: {v}")
    lines += ["", "| figure | protocol | verdict | finding |", "|---|---|---|---|"]
    for _, parts, _ in sections:
        for _, _, claims, _, _ in parts:
            for c in claims:
                lines.append(f"| {c.figure} | {c.protocol} | **{c.verdict}** | {c.finding} |")
    lines.append("")
    for study, parts, (head, body) in sections:
        lines += [f"## {study}", ""]
        if len(parts) > 1:
            lines += ["Both protocols side by side (kN):", "", *_md_table(head, body)]
        for protocol, figs, claims, steady, _ in parts:
            lines += [f"### {PROTOCOL_TITLES.get(protocol, protocol)}", ""]
            if len(parts) == 1:
                lines += _md_table(head, body)
            for name, cap in figs:
                lines += [f"![{cap}]({name})", "", f"*{cap}*", ""]
            if steady:
                lines += [_steady_text(steady), ""]
            for c in claims:
                lines += [f"> {c.quote}", ">", f"> — the paper ({c.figure})", "",
                          f"**wormti {c.verdict}** ({c.protocol}): {c.finding}.", "",
                          "<details><summary>numbers</summary>", "",
                          "```json", json.dumps(c.numbers, indent=1, default=cl._jsonable), "```", "", "</details>", ""]
    return "\n".join(lines)


VERDICT_COLOURS = {cl.AGREES: "#1a7f37", cl.PARTLY: "#9a6700", cl.DISAGREES: "#cf222e", cl.UNTESTED: "#57606a"}


def _html_table(head, body) -> str:
    e = html.escape
    if not head:
        return ""
    return ("<table><tr>" + "".join(f"<th>{e(h)}</th>" for h in head) + "</tr>"
            + "".join("<tr>" + "".join(f"<td>{e(str(x))}</td>" for x in row) + "</tr>" for row in body) + "</table>")


def _html(sections, notes, outdir: Path) -> str:
    e = html.escape
    parts_html = ["<!DOCTYPE html><html><head><meta charset='utf-8'><title>wormti against the paper</title>",
                  "<style>body{font-family:sans-serif;max-width:1100px;margin:auto;padding:1em;line-height:1.4}"
                  "img{max-width:100%;border:1px solid #ddd}blockquote{border-left:4px solid #ccc;margin:0;"
                  "padding:0 1em;color:#444}table{border-collapse:collapse;margin:0.5em 0}td,th{border:1px solid "
                  "#ccc;padding:4px 8px;vertical-align:top}pre{background:#f6f8fa;padding:8px;overflow:auto;"
                  "font-size:12px}</style></head><body>",
                  "<h1>wormti against the paper</h1>",
                  "<p>Wang, Ni, Wang, <i>A new drilling method — earthworm-like vibration drilling</i>, PLoS ONE "
                  "13(4): e0194582 (2018). The quotes are the paper's own sentences.</p>",
                  *(f"<p>{e(t)}</p>" for t in _intro()), "<ul>"]
    parts_html += [f"<li><b>{e(str(k))}</b>: {e(str(v))}</li>" for k, v in notes.items()]
    parts_html.append("</ul><table><tr><th>figure</th><th>protocol</th><th>verdict</th><th>finding</th></tr>")
    for _, parts, _ in sections:
        for _, _, claims, _, _ in parts:
            for c in claims:
                parts_html.append(f"<tr><td>{e(c.figure)}</td><td>{e(c.protocol)}</td>"
                                  f"<td style='color:{VERDICT_COLOURS.get(c.verdict, '#000')}'><b>{e(c.verdict)}</b>"
                                  f"</td><td>{e(c.finding)}</td></tr>")
    parts_html.append("</table>")
    for study, parts, (head, body) in sections:
        parts_html.append(f"<h2>{e(study)}</h2>")
        if len(parts) > 1:
            parts_html.append("<p>Both protocols side by side (kN):</p>" + _html_table(head, body))
        for protocol, figs, claims, steady, _ in parts:
            parts_html.append(f"<h3>{e(PROTOCOL_TITLES.get(protocol, protocol))}</h3>")
            if len(parts) == 1:
                parts_html.append(_html_table(head, body))
            for name, cap in figs:
                parts_html.append(f"<figure><img alt='{e(cap)}' src='data:image/png;base64,"
                                  f"{_png_b64(outdir / name)}'><figcaption>{e(cap)}</figcaption></figure>")
            if steady:
                parts_html.append(f"<p>{e(_steady_text(steady))}</p>")
            for c in claims:
                parts_html.append(f"<blockquote>{e(c.quote)}<br>— the paper ({e(c.figure)})</blockquote>"
                                  f"<p><b style='color:{VERDICT_COLOURS.get(c.verdict, '#000')}'>wormti "
                                  f"{e(c.verdict)}</b> ({e(c.protocol)}): {e(c.finding)}.</p><details><summary>"
                                  f"numbers</summary><pre>{e(json.dumps(c.numbers, indent=1, default=cl._jsonable))}"
                                  "</pre></details>")
    parts_html.append("</body></html>")
    return "\n".join(parts_html)
