"""``report.html`` of an evaluation run: one self-contained file (inline SVG and base64 PNG, no network).

Sections: the run's settings; the comparison of every method's mean row (same views) with run times; the
paper's Table I rows beside ours for the YCB objects with a counterpart (:mod:`training.report_paper`); bar
charts per column and object; the failure breakdown; every method's table; per object a strip of the first
views with each method's returned grasp drawn (the paper's Fig. 6).
"""

from __future__ import annotations

from collections.abc import Sequence
from html import escape
from pathlib import Path
from typing import TYPE_CHECKING, Any

from training.evaluate.core import FAILURES, mean_row
from training.evaluate.outputs import COLUMNS, COMPARISON_COLUMNS, comparison_records, table_rows
from training.report_paper import OUR_COLUMN, PAPER_COLUMNS, PAPER_TABLE_I, counterparts, paper_mean
from training.report_svg import bar_chart, color, draw_grasps

if TYPE_CHECKING:
    from training.evaluate.run import EvaluationRun

CHARTS = (("valid_pct", "valid"), ("force_closure_pct", "force closure"),
          ("avg_force_closure_pct", "average force closure (over collision-free copies)"),
          ("strict_avg_force_closure_pct", "average force closure (copies in collision fail)"),
          ("quality", "quality"), ("avpp_pct", "AVPP necessary"))

STYLE = """body{font-family:sans-serif;margin:20px;color:#222}table{border-collapse:collapse;margin:8px 0}
td,th{border:1px solid #ccc;padding:2px 6px;text-align:right;font-size:12px}th{background:#f2f2f2}
td:first-child,th:first-child{text-align:left}.strip{display:flex;flex-wrap:wrap;gap:8px}
figure{margin:0;font-size:11px}h2{margin-top:28px}.key span{margin-right:12px}"""


def html_table(records: list[dict], columns: Sequence[str]) -> str:
    """An HTML table of ``records`` (dicts) over ``columns``."""
    def cell(k: str, v: Any) -> str:
        if isinstance(v, float):
            return f"{v:.3f}" if k.lower() in ("quality", "seconds_per_grasp") else f"{v:.1f}"
        return escape(str(v))

    head = "".join(f"<th>{escape(c)}</th>" for c in columns)
    body = "".join("<tr>" + "".join(f"<td>{cell(c, r.get(c, ''))}</td>" for c in columns) + "</tr>"
                   for r in records)
    return f"<table><tr>{head}</tr>{body}</table>"


def settings_section(run: EvaluationRun) -> str:
    c = run.config
    methods = ", ".join(f"{escape(m)} ({escape(run.model_ids.get(m, m))})" for m in run.methods)
    return (f"<p>Hand <b>{escape(run.hand)}</b>; {len(run.objects)} objects x {c.samples_per_object} views "
            f"(seed {c.seed}, renderer {escape(c.renderer)}); {c.robust_n} displaced copies per grasp "
            f"(10 mm / 5 degrees); {run.workers} worker(s); wall {run.wall_seconds:.1f} s, rendering "
            f"{run.render_seconds:.1f} s. Methods: {methods}. Every method is judged on the same depth "
            "images and the same displaced-copy noise.</p>")


def paper_section(run: EvaluationRun) -> str:
    """Per object with a counterpart: the paper's row(s), then each method's row, in the paper's columns;
    last the paper's mean over its 19 objects beside each method's mean over ours."""
    cols = ("object", "row") + PAPER_COLUMNS[1:]

    def ours(label: str, name: str, row: Any) -> dict:
        d = row.to_dict()
        return {"object": name, "row": label, **{c: d[k] for c, k in OUR_COLUMN.items()}}

    def paper(name: str, label: str, values: Sequence[float]) -> dict:
        return {"object": name, "row": label, **dict(zip(PAPER_COLUMNS[1:], map(float, values), strict=True))}

    records = []
    for i, res in enumerate(run.objects):
        names = counterparts(res.name)
        records += [paper(res.name, f"paper: {p}", PAPER_TABLE_I[p]) for p in names]
        if names:
            records += [ours(m, res.name, run.rows[m][i]) for m in run.methods]
    records.append(paper("mean", f"paper: {len(PAPER_TABLE_I)} objects", paper_mean()))
    records += [ours(m, f"mean ({len(run.objects)} objects)", mean_row(run.rows[m])) for m in run.methods]
    note = ("<p>The paper's Table I (Schmidt et al. 2018, 256 grasps per object, 300 displaced copies, their "
            "own object models and hand) for our objects of the same kind. Ours: "
            + ", ".join(f"{c} = {k}" for c, k in OUR_COLUMN.items()) + ".</p>")
    if not any(r["row"].startswith("paper: ") and r["object"] != "mean" for r in records):
        note += "<p>None of the evaluated objects has a counterpart in the paper's table.</p>"
    return note + html_table(records, cols)


def charts_section(run: EvaluationRun) -> str:
    groups = [r.name for r in run.objects] + ["mean"]
    out = []
    for key, title in CHARTS + tuple((f, f"failure: {f}") for f in FAILURES if f != "error"):
        series = {m: [getattr(r, key) for r in run.rows[m]] + [getattr(mean_row(run.rows[m]), key)]
                  for m in run.methods}
        is_q = key == "quality"
        out.append(bar_chart(title, groups, series, vmax=None if is_q else 100.0, unit="" if is_q else "%"))
    return "\n".join(f"<div>{svg}</div>" for svg in out)


def strips_section(run: EvaluationRun) -> str:
    """Per object, the kept views with every method's returned grasp (colour key above)."""
    from shared.geometry.camera import CameraIntrinsics
    from shared.hands import load_hand

    hand, camera = load_hand(run.hand), CameraIntrinsics()
    key = "".join(f'<span style="color:{color(i)}">&#9632; {escape(m)}</span>'
                  for i, m in enumerate(run.methods))
    out = [f'<p class="key">{key} (jaws: pad centres of the open hand joined; line: approach; dot: GCP)</p>']
    for res in run.objects:
        figs = []
        for j, (depth, _T) in enumerate(res.views):
            grasps = [(color(i), res.outcomes[m][j].T_cam_gcp) for i, m in enumerate(run.methods)]
            caption = ", ".join(f"{escape(m)}: {escape(res.outcomes[m][j].failure)}" for m in run.methods)
            png = draw_grasps(depth, grasps, hand, camera)
            figs.append(f'<figure><img src="data:image/png;base64,{png}" width="200">'
                        f"<figcaption>view {j}: {caption}</figcaption></figure>")
        if figs:
            out.append(f"<h3>{escape(res.name)}</h3><div class=\"strip\">{''.join(figs)}</div>")
    return "\n".join(out)


def render_report(run: EvaluationRun) -> str:
    """The report's HTML text."""
    tables = "".join(f"<h3>{escape(m)}</h3>" + html_table(table_rows(run.rows[m]), COLUMNS)
                     for m in run.methods)
    parts = [
        "<!DOCTYPE html><html><head><meta charset=\"utf-8\"><title>depthgrasp Table I</title>",
        f"<style>{STYLE}</style></head><body><h1>Table I: grasps on unseen objects</h1>",
        settings_section(run),
        "<h2>Comparison (mean rows, same views)</h2>",
        html_table(comparison_records(run), COMPARISON_COLUMNS),
        "<h2>Beside the paper's Table I</h2>", paper_section(run),
        "<h2>Per object and column</h2>", charts_section(run),
        "<h2>Tables</h2>", tables,
        "<h2>Views and returned grasps (the paper's Fig. 6)</h2>", strips_section(run),
        "</body></html>",
    ]
    return "\n".join(parts)


def write_report(run: EvaluationRun, path: Path) -> Path:
    """Write :func:`render_report` of ``run`` to ``path``; returns it."""
    path = Path(path)
    path.write_text(render_report(run), encoding="utf-8")
    return path
