"""Outputs of a reconstruction: ``points.ply`` and ``report.json`` in the form of the seed's Table 1.

Table 1 of the seed paper gives, for the model's vertices, the position error at 95 %
confidence in X, Y, Z (mm) — average and maximum over the vertices — and the RMS and maximum
image residual (px) — average and maximum over the images. Here:

* ``vertex_error_95`` comes from the adjustment's covariance: ``1.96 sigma`` per axis;
* ``rms_residual_px`` is per image ``sqrt(mean |r|^2)`` (|r| the 2-D residual length) over its
  dot observations, averaged / maximised over the images; ``max_residual_px`` likewise with the
  largest |r| of each image;
* where a ``truth.json`` exists, ``truth`` compares each reconstructed point with its nearest
  true dot (within ``match_tolerance_mm``): counts of matched, unmatched (reconstructed, no true
  dot near) and missing (true dots seen in two or more views, not reconstructed), and the true
  error per axis (mean |e|, 95th percentile |e|, max |e|) and in 3-D (mean, RMS, max), mm;
* ``residuals`` lists every observation's image residual length |r| (px, to 1e-4 px): ``dots``
  the dot observations (in the adjustment's order, ``dot_views`` their view index into
  ``per_view``), ``targets`` the coded-target centre observations — for a residual histogram.
"""

from __future__ import annotations

import json
import os

import numpy as np
from scipy.spatial import cKDTree

from cellctl.fsio import atomic_write_text
from cellctl.photogrammetry.projection import INTRINSIC_NAMES
from cellctl.photogrammetry.reconstruct import Model

Z95 = 1.959964  # two-sided 95 % quantile of the normal distribution


def write_ply(path: str | os.PathLike[str], points: np.ndarray, sigma: np.ndarray, n_views: np.ndarray) -> None:
    """ASCII PLY of the points (mm, base-plate frame) with ``sx sy sz`` (1 sigma, mm) and ``n_views``."""
    lines = [
        "ply", "format ascii 1.0",
        "comment cellctl reconstruct: base-plate frame, mm; sx sy sz = one standard deviation, mm",
        f"element vertex {len(points)}",
        "property double x", "property double y", "property double z",
        "property double sx", "property double sy", "property double sz",
        "property int n_views", "end_header",
    ]
    for p, s, n in zip(points.tolist(), sigma.tolist(), np.asarray(n_views).tolist()):
        lines.append(f"{p[0]:.6f} {p[1]:.6f} {p[2]:.6f} {s[0]:.6f} {s[1]:.6f} {s[2]:.6f} {int(n)}")
    atomic_write_text(path, "\n".join(lines) + "\n")


def read_ply_points(path: str | os.PathLike[str]) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Points (N, 3) and the other vertex properties of an ASCII PLY written by :func:`write_ply`."""
    with open(path, encoding="utf-8") as fh:
        text = fh.read().splitlines()
    end = text.index("end_header")
    names = [ln.split()[-1] for ln in text[:end] if ln.startswith("property")]
    data = np.array([ln.split() for ln in text[end + 1:] if ln.strip()], dtype=float).reshape(-1, len(names))
    cols = {n: data[:, i] for i, n in enumerate(names)}
    return np.column_stack([cols["x"], cols["y"], cols["z"]]), cols


def _per_view(model: Model) -> list[dict]:
    out = []
    for i, p in enumerate(model.poses):
        r = model.residuals[model.obs_view == i]
        c = model.control_residuals[model.control_view == i]
        n = np.linalg.norm(r, axis=1)
        out.append({"frame": p.name, "dots": int(len(r)),
                    "rms_px": float(np.sqrt(np.mean(n * n))) if len(n) else None,
                    "max_px": float(n.max()) if len(n) else None,
                    "targets": int(len(c)),
                    "target_rms_px": float(np.sqrt(np.mean(np.sum(c * c, axis=1)))) if len(c) else None,
                    "pnp_rms_px": p.rms_px})
    return out


def truth_comparison(points: np.ndarray, truth: dict, tol_mm: float = 3.0) -> dict:
    """Compare reconstructed points (N, 3) mm with ``truth['dots']`` by nearest neighbour."""
    dots = np.asarray(truth.get("dots", []), float).reshape(-1, 3)
    seen = np.zeros(len(dots), int)
    for v in truth.get("views", []):
        ids = np.asarray(v.get("dots", {}).get("ids", []), int)
        seen[ids[(ids >= 0) & (ids < len(dots))]] += 1
    out: dict = {"match_tolerance_mm": tol_mm, "dots_total": int(len(dots)),
                 "dots_seen_in_2_or_more_views": int((seen >= 2).sum())}
    if len(dots) == 0 or len(points) == 0:
        out.update({"matched": 0, "unmatched_reconstructed": int(len(points)),
                    "missing": int((seen >= 2).sum())})
        return out
    d, idx = cKDTree(dots).query(points)
    ok = d <= tol_mm
    # one reconstructed point per true dot: duplicates beyond the nearest count as unmatched
    order = np.argsort(d)
    taken = np.zeros(len(dots), bool)
    matched = np.zeros(len(points), bool)
    for k in order[ok[order]].tolist():
        if not taken[idx[k]]:
            taken[idx[k]] = True
            matched[k] = True
    e = points[matched] - dots[idx[matched]]
    n3 = np.linalg.norm(e, axis=1)
    out.update({"matched": int(matched.sum()), "unmatched_reconstructed": int((~matched).sum()),
                "missing": int(((seen >= 2) & ~taken).sum())})
    if len(e):
        out["error_mm"] = {
            "mean_3d": float(n3.mean()), "rms_3d": float(np.sqrt(np.mean(n3 * n3))), "max_3d": float(n3.max()),
            **{ax: {"mean_abs": float(np.abs(e[:, k]).mean()), "p95_abs": float(np.percentile(np.abs(e[:, k]), 95)),
                    "max_abs": float(np.abs(e[:, k]).max())} for k, ax in enumerate("xyz")},
        }
    return out


def residual_lengths(model: Model, decimals: int = 4) -> dict:
    """Every observation's image residual length |r| (px), compact: rounded to ``decimals``."""
    def lengths(r: np.ndarray) -> list[float]:
        return np.round(np.linalg.norm(r, axis=1), decimals).tolist() if len(r) else []

    return {"unit": "px", "dots": lengths(model.residuals), "dot_views": np.asarray(model.obs_view).astype(int).tolist(),
            "targets": lengths(model.control_residuals)}


def build_report(model: Model, truth: dict | None = None, frames_total: int | None = None) -> dict:
    """The ``report.json`` document of a reconstruction."""
    per_view = _per_view(model)
    e95 = Z95 * model.sigma
    rms_v = [v["rms_px"] for v in per_view if v["rms_px"] is not None]
    max_v = [v["max_px"] for v in per_view if v["max_px"] is not None]
    n_all = np.linalg.norm(model.residuals, axis=1)
    table = {
        "columns": ["X (mm)", "Y (mm)", "Z (mm)", "RMS residual (pixel)", "Residual max (pixel)"],
        "Average": [float(e95[:, 0].mean()), float(e95[:, 1].mean()), float(e95[:, 2].mean()),
                    float(np.mean(rms_v)), float(np.mean(max_v))],
        "Maximum": [float(e95[:, 0].max()), float(e95[:, 1].max()), float(e95[:, 2].max()),
                    float(np.max(rms_v)), float(np.max(max_v))],
        "note": "X/Y/Z: vertex position error at 95 % confidence (1.96 sigma from the adjustment), "
                "average and maximum over the vertices; residuals: per image, average and maximum over the images",
    }
    rep: dict = {
        "units": {"length": "mm", "image": "px"},
        "frame": "base plate: origin at plate centre, z = 0 on the plate, z up",
        "table1": table,
        "points": int(len(model.points)),
        "rms_px": float(np.sqrt(np.mean(n_all * n_all))) if len(n_all) else None,
        "max_px": float(n_all.max()) if len(n_all) else None,
        "observations": int(len(model.residuals)),
        "target_observations": int(len(model.control_residuals)),
        "target_rms_px": float(np.sqrt(np.mean(np.sum(model.control_residuals ** 2, axis=1))))
        if len(model.control_residuals) else None,
        "views_used": len(model.poses),
        "frames_total": frames_total,
        "excluded_frames": model.excluded,
        "intrinsics": dict(zip(INTRINSIC_NAMES, model.intrinsics.tolist())),
        "per_view": per_view,
        "residuals": residual_lengths(model),
        "stats": model.stats,
    }
    if truth is not None:
        rep["truth"] = truth_comparison(model.points, truth)
        err = rep["truth"].get("error_mm")
        if err:
            rep["table1_truth"] = {
                "columns": ["X (mm)", "Y (mm)", "Z (mm)"],
                "Average": [err[a]["mean_abs"] for a in "xyz"],
                "95 %": [err[a]["p95_abs"] for a in "xyz"],
                "Maximum": [err[a]["max_abs"] for a in "xyz"],
                "note": "true error |reconstructed - truth| per axis over the matched points",
            }
    return rep


def write_report(path: str | os.PathLike[str], report: dict) -> None:
    """``report.json``, atomically; the per-observation ``residuals`` on one line (compact), last."""
    body = {k: v for k, v in report.items() if k != "residuals"}
    text = json.dumps(body, indent=1)
    if "residuals" in report:
        text = f'{text[:-2]},\n "residuals": {json.dumps(report["residuals"], separators=(",", ":"))}\n}}'
    atomic_write_text(path, text + "\n")
