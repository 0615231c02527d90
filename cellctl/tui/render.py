"""Pictures for the terminal UI, drawn with Pillow from the job's artefacts (pure: data in, image out).

``points_picture``: reconstructed points seen from above, coloured by height (mm).
``toolpath_picture``: a G-code program's moves — rapids thin red, cuts coloured along the cut
order (blue first, orange last) with the order number at each entry; Y up like the machine.
``toolpath_stats``: lengths mm, entries, estimated time s. ``thumbnail``: a frame, scaled.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw, ImageFilter, ImageOps

from cellctl.gcode import Block, arc_points
from cellctl.profile import MachineProfile

BACKGROUND = (16, 18, 24)
RAPID = (214, 40, 40)


def _ramp(t: float) -> tuple[int, int, int]:
    """Blue (t=0) -> cyan -> yellow -> orange (t=1)."""
    stops = [(31, 79, 209), (0, 190, 210), (240, 220, 40), (240, 120, 20)]
    t = min(max(t, 0.0), 1.0) * (len(stops) - 1)
    i = min(int(t), len(stops) - 2)
    f = t - i
    a, b = stops[i], stops[i + 1]
    return tuple(int(round(a[k] + (b[k] - a[k]) * f)) for k in range(3))  # type: ignore[return-value]


def _fit(xy: np.ndarray, size: tuple[int, int], margin: int = 6) -> tuple[float, np.ndarray]:
    lo, hi = xy.min(axis=0), xy.max(axis=0)
    span = np.maximum(hi - lo, 1e-9)
    scale = float(min((size[0] - 2 * margin) / span[0], (size[1] - 2 * margin) / span[1]))
    return scale, lo


def points_picture(xyz: np.ndarray, size: tuple[int, int] = (160, 120)) -> Image.Image:
    """Top view (X right, Y up) of points (N, 3) mm, each a dot coloured by its Z."""
    img = Image.new("RGB", size, BACKGROUND)
    pts = np.asarray(xyz, float).reshape(-1, 3)
    if len(pts) == 0:
        return img
    scale, lo = _fit(pts[:, :2], size)
    z = pts[:, 2]
    zr = max(float(z.max() - z.min()), 1e-9)
    draw = ImageDraw.Draw(img)
    for (x, y, zz) in pts[np.argsort(z)]:
        u = 6 + (x - lo[0]) * scale
        v = size[1] - 6 - (y - lo[1]) * scale
        draw.rectangle((u - 1, v - 1, u + 1, v + 1), fill=_ramp((zz - z.min()) / zr))
    return img


@dataclass(frozen=True)
class ToolpathStats:
    feed_mm: float       # length moved at feed (cuts, leads, plunges), mm
    rapid_mm: float      # length of rapid travel, mm
    entries: int         # cuts entered (feed moves after a rapid)
    estimate_s: float | None   # planner estimate of the run time, s

    def lines(self) -> list[str]:
        est = "—" if self.estimate_s is None else f"{self.estimate_s // 60:.0f} min {self.estimate_s % 60:04.1f} s"
        return [f"feed travel  {self.feed_mm:10.1f} mm", f"rapid travel {self.rapid_mm:10.1f} mm",
                f"cut entries  {self.entries:10d}", f"estimated    {est:>13}"]


def _polyline(b: Block, tol: float) -> list[tuple[float, float, float]]:
    if b.kind == "arc":
        return [b.start, *arc_points(b, tol)]
    return [b.start, b.end]


def _segments(blocks: list[Block], tol: float) -> list[tuple[bool, int, np.ndarray]]:
    """(rapid, cut order, polyline (k, 2) mm) of every move; the order counts entries."""
    out, order, after_rapid = [], 0, True
    for b in blocks:
        if b.kind not in ("rapid", "line", "arc"):
            continue
        rapid = b.kind == "rapid"
        if not rapid and after_rapid:
            order += 1
        after_rapid = rapid
        pts = np.array([(p[0] - b.wco[0], p[1] - b.wco[1]) for p in _polyline(b, tol)], float)
        if len(pts) and np.ptp(pts, axis=0).max() > 0:
            out.append((rapid, order, pts))
    return out


def toolpath_stats(blocks: list[Block], estimate_s: float | None) -> ToolpathStats:
    cut = rapid = 0.0
    entries, after_rapid = 0, True
    for b in blocks:
        if b.kind not in ("rapid", "line", "arc"):
            continue
        pts = np.array(_polyline(b, 0.01))
        length = float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())
        if b.kind == "rapid":
            rapid += length
            after_rapid = True
        else:
            cut += length
            entries += int(after_rapid)
            after_rapid = False
    return ToolpathStats(cut, rapid, entries, estimate_s)


def toolpath_picture(blocks: list[Block], size: tuple[int, int] = (200, 120), tol: float = 0.05) -> Image.Image:
    """The program's moves in work coordinates (Y up), cuts coloured by their order."""
    img = Image.new("RGB", size, BACKGROUND)
    segs = _segments(blocks, tol)
    if not segs:
        return img
    scale, lo = _fit(np.vstack([s[2] for s in segs]), size)
    n = max(s[1] for s in segs) or 1
    draw = ImageDraw.Draw(img)

    def uv(p: np.ndarray) -> list[tuple[float, float]]:
        return [(6 + (x - lo[0]) * scale, size[1] - 6 - (y - lo[1]) * scale) for x, y in p]

    for rapid, order, pts in segs:
        if rapid:
            draw.line(uv(pts), fill=RAPID, width=1)
        else:
            draw.line(uv(pts), fill=_ramp((order - 1) / max(n - 1, 1)), width=2)
    return img


def line_drawing(path: Path, size: tuple[int, int]) -> Image.Image:
    """A line drawing on a light ground (CAM's preview, the model picture) scaled to fit ``size`` px
    with its lines kept: each line is first widened as much as the scaling will narrow it."""
    with Image.open(path) as im:
        im = im.convert("RGB")
        k = int(max(im.width / size[0], im.height / size[1]))
        if k >= 2:
            im = im.filter(ImageFilter.MinFilter(k | 1))   # dark lines grow by k px (odd kernel)
        im.thumbnail(size, Image.Resampling.LANCZOS)
        return im


def thumbnail(path: Path, size: tuple[int, int] = (96, 64)) -> Image.Image:
    """A frame (any Pillow-readable file) scaled to fit ``size`` px, letterboxed."""
    with Image.open(path) as im:
        return ImageOps.pad(im.convert("RGB"), size, color=BACKGROUND)


def profile_blocks(text: str, prof: MachineProfile) -> list[Block]:
    """Blocks of a program as CAM's estimate reads it (from the work origin at safe Z)."""
    from cellctl.cam.estimate import program_blocks

    return program_blocks(text, prof)


__all__ = ["points_picture", "toolpath_picture", "toolpath_stats", "ToolpathStats", "thumbnail", "line_drawing",
           "profile_blocks"]
