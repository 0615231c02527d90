"""JOB/report.html: one self-contained page (images inline as data: URIs) with the job's stage
table and timings, Table 1 (reconstruction accuracy) and Table 2 (distortion per iteration) in the
seed paper's forms, the image residuals per view, the point cloud and mesh, the distortion map,
the pattern with its cut order, and the executed path drawn over the planned one."""

from __future__ import annotations

import base64
import html
import json
import logging
from pathlib import Path
from typing import Any

import numpy as np

from cellctl.fsio import atomic_write_text

log = logging.getLogger(__name__)

#: section ids, in page order (the report test checks each one)
SECTIONS = ("stages", "table1", "table2", "residuals", "model", "distortion", "pattern", "executed", "timings")


def _img(data: bytes, alt: str) -> str:
    return f'<img alt="{html.escape(alt)}" src="data:image/png;base64,{base64.b64encode(data).decode()}">'


def _json(path: Path) -> Any:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def _f(v: Any, nd: int = 4) -> str:
    if isinstance(v, float):
        return f"{v:.{nd}f}"
    if v is None:
        return "-"
    return html.escape(str(v))


def _table(head: list[str], rows: list[list[Any]], nd: int = 4) -> str:
    th = "".join(f"<th>{html.escape(h)}</th>" for h in head)
    body = "".join("<tr>" + "".join(f"<td>{_f(c, nd)}</td>" for c in r) + "</tr>" for r in rows)
    return f"<table><thead><tr>{th}</tr></thead><tbody>{body}</tbody></table>"


def _missing(what: str) -> str:
    return f'<p class="missing">{html.escape(what)}</p>'


def executed_paths(job) -> tuple[list[np.ndarray], str]:  # type: ignore[no-untyped-def]
    """Executed feed moves in work XY mm: the simulator's executed-block log when the cut stage
    kept one, else the positions the controller reported; and a label saying which."""
    exe = job.root / "cut" / "executed.jsonl"
    if exe.is_file():
        runs: list[list] = []
        cur: list = []
        for line in exe.read_text().splitlines():
            if not line.strip():
                continue
            r = json.loads(line)
            if r.get("mode") in ("G1", "G2", "G3"):
                if not cur:
                    cur.append(np.asarray(r["wstart"], float))
                cur.append(np.asarray(r["wend"], float))
            elif cur:
                runs.append(cur)
                cur = []
        if cur:
            runs.append(cur)
        return [np.asarray(r) for r in runs], "the simulator's executed-block log"
    pos = job.root / "cut" / "positions.jsonl"
    if pos.is_file():
        pts = [json.loads(x)["wpos"] for x in pos.read_text().splitlines() if x.strip()]
        return ([np.asarray(pts, float)] if pts else []), "the positions the controller reported"
    return [], ""


def build(job) -> str:  # type: ignore[no-untyped-def]
    from cellctl.cell.pictures import path_picture, residual_plot

    states = job.status()
    doc = job.doc()
    parts: dict[str, str] = {}
    rows = [[s.name, s.state, s.duration_s, s.error if s.state == "failed" else
             ", ".join(f"{k} {_f(v, 4)}" for k, v in s.figures.items() if k != "program_sha256")] for s in states]
    parts["stages"] = _table(["stage", "state", "duration (s)", "key figures / error"], rows, 2)

    rec = _json(job.artefact("reconstruct", "report"))
    if rec:
        t1 = rec["table1"]
        html1 = _table(["", *t1["columns"]], [["Average", *t1["Average"]], ["Maximum", *t1["Maximum"]]])
        html1 += f"<p class=note>{html.escape(t1.get('note', ''))}</p>"
        if "table1_truth" in rec:
            tt = rec["table1_truth"]
            html1 += "<h3>Against the ground truth</h3>" + _table(
                ["", *tt["columns"]], [[k, *tt[k]] for k in ("Average", "95 %", "Maximum")])
        parts["table1"] = html1
        parts["residuals"] = _img(residual_plot(rec.get("per_view", [])), "image residuals per view") + _table(
            ["view", "dots", "RMS (px)", "max (px)", "targets"],
            [[v["frame"], v["dots"], v["rms_px"], v["max_px"], v["targets"]] for v in rec.get("per_view", [])])
    fl = _json(job.artefact("flatten", "report"))
    if fl:
        parts["table2"] = _table(["Iteration", "Distance mean (%)", "Distance max (%)", "Angle mean (%)",
                                  "Angle max (%)", "Total (%)"],
                                 [[r["iteration"], r["dist_mean"], r["dist_max"], r["angle_mean"], r["angle_max"],
                                   r["total"]] for r in fl["iterations"]])
    for key, (stage, name, alt) in {"model": ("model", "picture", "point cloud and mesh"),
                                    "distortion": ("flatten", "map", "distortion map"),
                                    "pattern": ("cam", "picture", "pattern with cut order")}.items():
        p = job.artefact(stage, name)
        if p.is_file():
            parts[key] = _img(p.read_bytes(), alt)
    program = job.artefact("cam", "program")
    executed, label = executed_paths(job)
    if program.is_file() and executed:
        from cellctl.cell.steps.cam import program_moves

        cam = _json(job.artefact("cam", "report")) or {}
        sheet = tuple(cam.get("placement", {}).get("sheet", (0, 0, 1, 1)))
        parts["executed"] = _img(path_picture(program_moves(program.read_text()), executed, sheet,  # type: ignore[arg-type]
                                              f"planned path (blue, wide) and executed path (red): {label}; work XY mm"),
                                 "executed path over the planned path")
        planned = np.vstack(program_moves(program.read_text()))
        done = np.vstack(executed)
        from scipy.spatial import cKDTree

        dev = float(cKDTree(planned).query(done)[0].max())
        parts["executed"] += (f"<p>executed: {html.escape(label)}; {len(done)} points; the farthest lies "
                              f"{dev:.4f} mm from the planned path's vertices</p>")
        cut = _json(job.root / "cut" / "stream.json") or {}
        if cut:
            parts["executed"] += f"<p>lines {cut.get('lines_acked')} of {cut.get('lines_total')} acknowledged</p>"
    tot = sum(s.duration_s or 0.0 for s in states)
    parts["timings"] = _table(["stage", "duration (s)", "share (%)"],
                              [[s.name, s.duration_s, (s.duration_s or 0.0) / tot * 100 if tot else None]
                               for s in states] + [["total", tot, 100.0 if tot else None]], 2)
    titles = {"stages": "Stages", "table1": "Table 1 — reconstruction accuracy",
              "table2": "Table 2 — distortion per iteration", "residuals": "Image residuals per view",
              "model": "Point cloud and mesh", "distortion": "Distortion map", "pattern": "Pattern and cut order",
              "executed": "Executed path over the planned path", "timings": "Timings per stage"}
    body = "".join(f'<section id="{k}"><h2>{titles[k]}</h2>{parts.get(k) or _missing("not produced yet: run the job")}'
                   f"</section>" for k in SECTIONS)
    src = doc.get("source", {})
    head = (f"<h1>cellctl job {html.escape(job.root.name)}</h1><p>source: {html.escape(json.dumps(src))}<br>"
            f"machine: {html.escape(doc.get('machine', {}).get('name', ''))}<br>"
            f"material: {html.escape(json.dumps(doc.get('material', {})))}</p>")
    style = ("body{font-family:sans-serif;margin:2em;max-width:1000px}table{border-collapse:collapse;margin:.5em 0}"
             "td,th{border:1px solid #bbb;padding:2px 8px;text-align:right}th{background:#eee}"
             "img{max-width:100%;border:1px solid #ddd}.missing{color:#a00}.note{font-size:80%;color:#555}")
    return (f"<!DOCTYPE html><html><head><meta charset=utf-8><title>cellctl job {html.escape(job.root.name)}</title>"
            f"<style>{style}</style></head><body>{head}{body}</body></html>\n")


def write_report(job) -> Path:  # type: ignore[no-untyped-def]
    """Write JOB/report.html atomically; returns its path."""
    out = job.root / "report.html"
    atomic_write_text(out, build(job))
    return out
