"""The report's pictures, drawn with Pillow: the point cloud and mesh, the executed path over the
planned one, the image residuals per view. Plain PNG bytes; coordinates mm or px as labelled."""

from __future__ import annotations

import io
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw

from cellctl.fsio import atomic_write_bytes

W, H, PAD = 900, 560, 40


def _png(img: Image.Image) -> bytes:
    buf = io.BytesIO()
    img.save(buf, "PNG", optimize=True)
    return buf.getvalue()


def _fit(xy: np.ndarray, w: int = W, h: int = H, pad: int = PAD):  # type: ignore[no-untyped-def]
    lo, hi = xy.min(0), xy.max(0)
    s = min((w - 2 * pad) / max(hi[0] - lo[0], 1e-9), (h - 2 * pad) / max(hi[1] - lo[1], 1e-9))

    def f(p: np.ndarray) -> np.ndarray:
        q = (np.asarray(p, float) - lo) * s
        return np.column_stack([pad + q[:, 0], h - pad - q[:, 1]])

    return f


def model_picture(points_ply: Path, mesh_ply: Path, out: Path) -> None:
    """An oblique view (30 degrees azimuth, 35 elevation) of the smoothed mesh (grey edges) and the
    measured points (red)."""
    import trimesh

    from cellctl.photogrammetry.report import read_ply_points

    pts, _ = read_ply_points(points_ply)
    mesh = trimesh.load(mesh_ply, process=False)
    az, el = np.radians(30.0), np.radians(35.0)
    rot = np.array([[np.cos(az), -np.sin(az), 0], [np.sin(az) * np.sin(el), np.cos(az) * np.sin(el), np.cos(el)]])
    v2, p2 = np.asarray(mesh.vertices) @ rot.T, pts @ rot.T
    f = _fit(np.vstack([v2, p2]))
    img = Image.new("RGB", (W, H), "white")
    d = ImageDraw.Draw(img)
    vv = f(v2)
    for a, b in np.asarray(mesh.edges_unique):
        d.line([tuple(vv[a]), tuple(vv[b])], fill=(160, 160, 170), width=1)
    for x, y in f(p2):
        d.ellipse([x - 2.5, y - 2.5, x + 2.5, y + 2.5], fill=(200, 30, 30))
    d.text((10, 10), f"{len(pts)} measured points (red), mesh {len(mesh.vertices)} vertices / {len(mesh.faces)} "
           "triangles (grey); base-plate frame, oblique view", fill="black")
    atomic_write_bytes(out, _png(img))


def path_picture(planned: Sequence[np.ndarray], executed: Sequence[np.ndarray], sheet: tuple[float, float, float, float],
                 title: str) -> bytes:
    """Planned polylines (blue, width 3) under executed ones (red, width 1), work XY mm, with the
    sheet rectangle (x0, y0, x1, y1)."""
    allp = [np.asarray(p)[:, :2] for p in [*planned, *executed] if len(p)]
    corners = np.array([[sheet[0], sheet[1]], [sheet[2], sheet[3]]])
    f = _fit(np.vstack([*allp, corners]) if allp else corners)
    img = Image.new("RGB", (W, H), "white")
    d = ImageDraw.Draw(img)
    c = f(corners)
    d.rectangle([c[0, 0], c[1, 1], c[1, 0], c[0, 1]], outline=(120, 120, 120))
    for poly, colour, width in [*((p, (60, 110, 220), 4) for p in planned), *((p, (220, 30, 30), 1) for p in executed)]:
        if len(poly) > 1:
            d.line([tuple(q) for q in f(np.asarray(poly)[:, :2])], fill=colour, width=width)
    d.text((10, 10), title, fill="black")
    return _png(img)


def residual_plot(per_view: list[dict]) -> bytes:
    """Bars per view: RMS (blue) and max (light) image residual, px."""
    img = Image.new("RGB", (W, H), "white")
    d = ImageDraw.Draw(img)
    rows = [v for v in per_view if v.get("rms_px") is not None]
    top = max([v["max_px"] for v in rows] + [1e-6])
    n = max(len(rows), 1)
    bw = (W - 2 * PAD) / n
    d.line([(PAD, H - PAD), (W - PAD, H - PAD)], fill="black")
    d.line([(PAD, PAD), (PAD, H - PAD)], fill="black")
    for i, v in enumerate(rows):
        x0 = PAD + i * bw + 2
        for val, colour, frac in ((v["max_px"], (170, 200, 240), 0.9), (v["rms_px"], (40, 90, 200), 0.5)):
            y = H - PAD - (H - 2 * PAD) * val / top
            d.rectangle([x0, y, x0 + max(1.0, bw * frac - 2), H - PAD], fill=colour)
        if n <= 40:
            d.text((x0, H - PAD + 4), str(i), fill="black")
    d.text((10, 10), f"image residual per view (px): RMS dark, max light; top of the axis {top:.3f} px", fill="black")
    return _png(img)
