"""Files of an evaluation run (:class:`training.evaluate.run.EvaluationRun`) under one folder ``DIR``.

* ``DIR/<method>/table.csv`` and ``table.md``: one row per object, last row ``mean`` (:data:`COLUMNS`);
  ``DIR/table.csv`` and ``table.md``: the same rows of every method with a first column ``method``;
* ``DIR/comparison.csv`` and ``comparison.md``: the mean row of every method (same views), with run times;
* ``DIR/grasps.parquet`` (pyarrow installed) else ``DIR/grasps.npz``: every evaluated grasp;
* ``DIR/results.json``: config, rows and times; ``DIR/report.html``: :func:`training.report.write_report`.
"""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path
from typing import Any

import numpy as np

from training.evaluate.core import FAILURES, ObjectRow, mean_row

COLUMNS = ("object", "samples", "valid_pct", "force_closure_pct", "avg_force_closure_pct",
           "strict_avg_force_closure_pct", "quality", "avpp_pct", "collision", "no_contact", "one_side",
           "not_fc", "error")
COMPARISON_COLUMNS = ("method",) + COLUMNS[1:] + ("seconds", "seconds_per_grasp")


def row_values(row: ObjectRow) -> dict:
    """``{column: value}`` of :data:`COLUMNS` for one row (``object`` is the object's name)."""
    d = row.to_dict()
    d["object"] = row.name
    return {c: d[c] for c in COLUMNS}


def table_rows(rows: list[ObjectRow]) -> list[dict]:
    """The table's rows: every object, then ``mean``."""
    return [row_values(r) for r in rows] + ([row_values(mean_row(rows))] if rows else [])


def to_csv(records: list[dict], columns) -> str:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(columns), lineterminator="\n")
    w.writeheader()
    w.writerows(records)
    return buf.getvalue()


def to_markdown(records: list[dict], columns) -> str:
    """A GitHub markdown table; floats with one decimal (quality three)."""
    def cell(k, v) -> str:
        if isinstance(v, float):
            return f"{v:.3f}" if k in ("quality", "seconds_per_grasp") else f"{v:.1f}"
        return str(v)

    lines = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    lines += ["| " + " | ".join(cell(k, r[k]) for k in columns) + " |" for r in records]
    return "\n".join(lines) + "\n"


def comparison_records(run) -> list[dict]:
    """One record per method: its mean row, run time (s) and time per evaluated grasp (s)."""
    out = []
    for m in run.methods:
        rec = row_values(mean_row(run.rows[m]))
        rec.pop("object")
        n = max(1, rec["samples"])
        out.append({"method": m, **rec, "seconds": run.seconds[m],
                    "seconds_per_grasp": round(run.seconds[m] / n, 3)})
    return out


def write_tables(run, out: Path) -> dict[str, Path]:
    """``out/<method>/table.{csv,md}``, ``out/table.{csv,md}`` (all methods) and ``out/comparison.{csv,md}``;
    returns the paths."""
    paths = {}
    for m in run.methods:
        d = out / m
        d.mkdir(parents=True, exist_ok=True)
        recs = table_rows(run.rows[m])
        (d / "table.csv").write_text(to_csv(recs, COLUMNS))
        (d / "table.md").write_text(f"# {m} ({run.model_ids.get(m, m)}), hand {run.hand}\n\n"
                                    + to_markdown(recs, COLUMNS))
        paths[m] = d / "table.csv"
    combined = [{"method": m, **r} for m in run.methods for r in table_rows(run.rows[m])]
    (out / "table.csv").write_text(to_csv(combined, ("method",) + COLUMNS))
    (out / "table.md").write_text(to_markdown(combined, ("method",) + COLUMNS))
    paths["table"] = out / "table.csv"
    comp = comparison_records(run)
    (out / "comparison.csv").write_text(to_csv(comp, COMPARISON_COLUMNS))
    c = run.config
    (out / "comparison.md").write_text(
        f"# Same views for every method: {len(run.objects)} objects x {c.samples_per_object} views, "
        f"robust n {c.robust_n}, seed {c.seed}, hand {run.hand}, {run.workers} worker(s), "
        f"wall {run.wall_seconds:.1f} s (rendering {run.render_seconds:.1f} s)\n\n"
        "`seconds`: the method's inference, AVPP and judging (displaced copies included), summed over "
        "workers; rendering is shared and not counted.\n\n"
        + to_markdown(comp, COMPARISON_COLUMNS))
    paths["comparison"] = out / "comparison.csv"
    return paths


def grasp_columns(run) -> dict[str, np.ndarray]:
    """Every evaluated grasp as columns: object, view, method, outcome fields, poses flattened to (n, 16)."""
    outs = [o for r in run.objects for m in run.methods for o in r.outcomes[m]]
    scalar = ("object_id", "view", "method", "valid", "force_closure", "robust_fc", "robust_fc_strict",
              "robust_valid", "quality", "avpp_applied", "avpp_shift_m", "failure", "fingers_touching",
              "seconds", "error")
    cols = {k: np.asarray([getattr(o, k) for o in outs]) for k in scalar}
    for k in ("T_cam_obj", "T_cam_gcp", "T_cam_gcp_network"):
        poses = [np.asarray(getattr(o, k), dtype=float).reshape(16) for o in outs]
        cols[k] = np.asarray(poses).reshape(-1, 16)
    return cols


def write_grasps(run, out: Path) -> Path:
    """``out/grasps.parquet`` when pyarrow is installed, else ``out/grasps.npz`` (same columns)."""
    cols = grasp_columns(run)
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        path = out / "grasps.npz"
        arrays: dict[str, Any] = {k: v.astype(str) if v.dtype.kind in "OU" else v for k, v in cols.items()}
        np.savez_compressed(path, **arrays)
        return path
    table = pa.table({k: list(v) if v.ndim > 1 else v for k, v in cols.items()})
    path = out / "grasps.parquet"
    pq.write_table(table, path)
    return path


def write_results(run, out: Path) -> Path:
    """``out/results.json``: the config, the rows (with ``mean``) per method and the times."""
    c = run.config
    data = {
        "hand": run.hand,
        "config": {"samples_per_object": c.samples_per_object, "robust_n": c.robust_n, "seed": c.seed,
                   "renderer": c.renderer, "pose": c.pose.model_dump(mode="json")},
        "workers": run.workers,
        "wall_seconds": run.wall_seconds,
        "render_seconds": run.render_seconds,
        "failures": list(FAILURES),
        "methods": {m: {"model": run.model_ids.get(m, m), "seconds": run.seconds[m],
                        "rows": [r.to_dict() for r in run.rows[m]],
                        "mean": mean_row(run.rows[m]).to_dict()} for m in run.methods},
    }
    path = out / "results.json"
    path.write_text(json.dumps(data, indent=1))
    return path


def write_outputs(run, out: Path, report: bool = True) -> dict[str, Path]:
    """All files of ``run`` under ``out`` (created); returns ``{name: path}``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = write_tables(run, out)
    paths["grasps"] = write_grasps(run, out)
    paths["results"] = write_results(run, out)
    if report:
        from training.report import write_report

        paths["report"] = write_report(run, out / "report.html")
    return paths
