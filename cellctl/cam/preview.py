"""Preview of a planned job as SVG text or PNG bytes: cuts, leads, tabs and travels in their own colours,
the cut order numbered at each entry point. Work coordinates mm; the image has Y up like the machine.
"""

from __future__ import annotations

import io

import numpy as np
from PIL import Image, ImageDraw

from cellctl.cam.post import Piece, Program
from cellctl.cam.segments import bounds, flatten, Segments

COLOURS = {"cut": "#1f4fd1", "lead": "#1a9e3a", "tab": "#e08a00", "rapid": "#d62828"}


def _extent(prog: Program) -> tuple[float, float, float, float]:
    segs = [p.seg for p in prog.pieces]
    if not segs:
        return (0.0, 0.0, 1.0, 1.0)
    x0, y0, x1, y1 = bounds(Segments.concat(segs))
    pad = max(x1 - x0, y1 - y0, 1.0) * 0.03
    return (x0 - pad, y0 - pad, x1 + pad, y1 + pad)


def _labels(prog: Program) -> list[tuple[int, float, float]]:
    """(order, x, y) of the end of each rapid leading to a numbered cut."""
    out, seen = [], set()
    for p in prog.pieces:
        if p.kind == "rapid" and p.order not in seen and p.order > 0:
            seen.add(p.order)
            out.append((p.order, float(p.seg.end[-1, 0]), float(p.seg.end[-1, 1])))
    return out


def _polyline(p: Piece, tol: float) -> np.ndarray:
    return flatten(p.seg, tol) if p.kind != "rapid" else np.vstack([p.seg.start, p.seg.end[-1:]])


def render_svg(prog: Program, title: str = "") -> str:
    """An SVG document (viewBox in mm) of the program's pieces."""
    x0, y0, x1, y1 = _extent(prog)
    w, h = x1 - x0, y1 - y0
    stroke = max(w, h) / 800.0
    tol = max(w, h) / 4000.0
    out = [f'<svg xmlns="http://www.w3.org/2000/svg" viewBox="{x0:.3f} {-y1:.3f} {w:.3f} {h:.3f}" '
           f'width="{min(1600, max(200, w * 4)):.0f}" height="{min(1600, max(200, w * 4)) * h / w:.0f}">',
           f"<title>{_esc(title)}</title>", '<g fill="none" stroke-linecap="round" stroke-linejoin="round">']
    for p in prog.pieces:
        pts = _polyline(p, tol)
        d = " ".join(f"{x:.3f},{-y:.3f}" for x, y in pts)
        dash = f' stroke-dasharray="{4 * stroke:.3f} {3 * stroke:.3f}"' if p.kind == "rapid" else ""
        width = stroke * (0.6 if p.kind == "rapid" else 1.2)
        out.append(f'<polyline class="{p.kind}" stroke="{COLOURS[p.kind]}" stroke-width="{width:.4f}"{dash} '
                   f'points="{d}"/>')
    out.append("</g>")
    fs = max(w, h) / 60.0
    for n, x, y in _labels(prog):
        out.append(f'<text x="{x:.3f}" y="{-y:.3f}" font-size="{fs:.3f}" fill="#000">{n}</text>')
    out.append("</svg>")
    return "\n".join(out) + "\n"


def render_png(prog: Program, size: int = 1200) -> bytes:
    """A PNG (``size`` px on the long side) of the program's pieces."""
    x0, y0, x1, y1 = _extent(prog)
    w, h = x1 - x0, y1 - y0
    scale = size / max(w, h)
    img = Image.new("RGB", (max(1, int(w * scale)), max(1, int(h * scale))), "white")
    draw = ImageDraw.Draw(img)
    tol = 0.5 / scale
    for p in prog.pieces:
        pts = _polyline(p, tol)
        xy = [((x - x0) * scale, (y1 - y) * scale) for x, y in pts]
        if len(xy) >= 2:
            draw.line(xy, fill=COLOURS[p.kind], width=1 if p.kind == "rapid" else 2)
    for n, x, y in _labels(prog):
        draw.text(((x - x0) * scale + 2, (y1 - y) * scale + 2), str(n), fill="black")
    buf = io.BytesIO()
    img.save(buf, format="PNG")
    return buf.getvalue()


def _esc(s: str) -> str:
    return s.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")


__all__ = ["render_svg", "render_png", "COLOURS"]
