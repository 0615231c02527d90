"""cam: place the pattern on the sheet and plan the G-code for the job's machine.

The pattern's cut (layer CUT) is moved so its lower-left corner sits ``margin`` + half the kerf + the
lead's reach (an arc lead's chord, sqrt(2) times its radius) in from the sheet's front-left corner (turned 90 degrees when only that fits and ``rotate`` allows);
a pattern larger than the sheet, or a sheet that leaves the machine's travel, is refused with
the sizes. The planned program's every move is then checked against the sheet.
"""

from __future__ import annotations

import json

import numpy as np

from cellctl.cell.manifest import sha256_file
from cellctl.errors import ConfigError, GeometryError
from cellctl.fsio import atomic_write_bytes, atomic_write_text


def sheet_rect(p: dict, profile) -> tuple[float, float, float, float]:  # type: ignore[no-untyped-def]
    """(x0, y0, x1, y1) of the sheet in work coordinates, mm."""
    env = profile.work_envelope()
    x0, y0 = p["sheet_origin_x"], p["sheet_origin_y"]
    w = p["sheet_width"] or env.x[1] - x0
    h = p["sheet_height"] or env.y[1] - y0
    return (x0, y0, x0 + w, y0 + h)


#: largest distance (mm) of the chords that stand for an arc in :func:`program_moves`
ARC_CHORD_MM = 0.002


def program_moves(text: str) -> list[np.ndarray]:
    """Polylines (work XYZ, mm) of the program's feed moves, one per run of consecutive cuts; arcs
    as chords within :data:`ARC_CHORD_MM` of the circle (an arc reaches past its end points)."""
    from cellctl.gcode import Interpreter, clean_line
    from cellctl.gcode.arcs import arc_points

    interp = Interpreter(position=(0.0, 0.0, 0.0))
    runs: list[list] = []
    cur: list = []
    for number, raw in enumerate(text.splitlines(), 1):
        line = clean_line(raw)
        if not line:
            continue
        for b in interp.execute(line, number):
            if b.kind in ("line", "arc"):
                if not cur:
                    cur.append(b.start)
                cur.extend(arc_points(b, ARC_CHORD_MM, strict=True) if b.kind == "arc" else [b.end])
            elif b.kind == "rapid" and cur:
                runs.append(cur)
                cur = []
    if cur:
        runs.append(cur)
    return [np.asarray(r, float) for r in runs]


def _place(src, dst, rotate: bool, shift: tuple[float, float]) -> None:  # type: ignore[no-untyped-def]
    import ezdxf
    from ezdxf.math import Matrix44

    doc = ezdxf.readfile(src)
    m = (Matrix44.z_rotate(np.pi / 2) if rotate else Matrix44()) @ Matrix44.translate(shift[0], shift[1], 0)
    for e in doc.modelspace():
        e.transform(m)
    doc.saveas(dst)


def run(ctx) -> dict:  # type: ignore[no-untyped-def]
    import ezdxf
    from ezdxf import bbox

    from cellctl.cam.job import CamOptions, plan_job
    from cellctl.cam.toolpath import lead_reach
    from cellctl.cam.preview import render_png, render_svg
    from cellctl.cam.estimate import estimate_seconds
    from cellctl.profile import load_profile

    p, job = ctx.params, ctx.job
    prof = load_profile(job.root / "machine.toml")
    src = job.artefact("flatten", "pattern")
    msp = ezdxf.readfile(src).modelspace()
    # placed by what is cut (layer CUT): the registration marks straddle the outline and are not cut
    ext = bbox.extents(msp.query('*[layer=="CUT"]') or msp)
    if not ext.has_data:
        raise GeometryError(f"{src}: the pattern is empty")
    (bx0, by0, _), (bx1, by1, _) = ext.extmin, ext.extmax
    bw, bh = bx1 - bx0, by1 - by0
    clear = p["margin"] + p["kerf"] / 2 + lead_reach(p["lead"], p["lead_length"])
    x0, y0, x1, y1 = sheet_rect(p, prof)
    sw, sh = x1 - x0, y1 - y0
    env = prof.work_envelope()
    if x0 < env.x[0] - 1e-6 or y0 < env.y[0] - 1e-6 or x1 > env.x[1] + 1e-6 or y1 > env.y[1] + 1e-6:
        raise ConfigError(f"the sheet {sw:.1f} x {sh:.1f} mm at ({x0:g}, {y0:g}) reaches beyond the machine's travel "
                          f"(work X {env.x[0]:g}..{env.x[1]:g}, Y {env.y[0]:g}..{env.y[1]:g} mm)")
    fits = bw + 2 * clear <= sw and bh + 2 * clear <= sh
    turned = not fits and p["rotate"] and bh + 2 * clear <= sw and bw + 2 * clear <= sh
    if not (fits or turned):
        raise GeometryError(f"the pattern {bw:.1f} x {bh:.1f} mm (+ {clear:.1f} mm clearance each side: margin, half "
                            f"kerf, lead) does not fit the sheet {sw:.1f} x {sh:.1f} mm"
                            f"{' even turned 90 degrees' if p['rotate'] else ''} (material.sheet_width/height)")
    # after an optional 90-degree turn about the origin the box's lower-left corner is (-by1, bx0)
    llx, lly = (-by1, bx0) if turned else (bx0, by0)
    shift = (x0 + clear - llx, y0 + clear - lly)  # applied after the turn
    _place(src, ctx.output("placed"), turned, shift)
    opt = CamOptions(kerf=p["kerf"], feed=p["feed"] or None, layers=("CUT",), lead=p["lead"],
                     lead_length=p["lead_length"], tabs=p["tabs"], place="as-is")
    result = plan_job(str(ctx.output("placed")), prof, opt)
    text = result.gcode
    ctx.progress(0.6, "planned; checking the moves against the sheet")
    pts = np.vstack(program_moves(text) or [np.zeros((0, 3))])
    if len(pts):
        lo, hi = pts[:, :2].min(0), pts[:, :2].max(0)
        if lo[0] < x0 - 1e-6 or lo[1] < y0 - 1e-6 or hi[0] > x1 + 1e-6 or hi[1] > y1 + 1e-6:
            raise GeometryError(f"the planned cut spans X {lo[0]:.2f}..{hi[0]:.2f}, Y {lo[1]:.2f}..{hi[1]:.2f} mm, "
                                f"beyond the sheet X {x0:g}..{x1:g}, Y {y0:g}..{y1:g} mm")
    svg = render_svg(result.program, "pattern on the sheet")
    png = render_png(result.program)
    stats = dict(result.stats)
    est = estimate_seconds(text, prof)
    atomic_write_text(ctx.output("program"), text)
    atomic_write_text(ctx.output("preview"), svg)
    atomic_write_bytes(ctx.output("picture"), png)
    placement = {"sheet": [x0, y0, x1, y1], "pattern_mm": [round(bw, 3), round(bh, 3)], "turned_90": bool(turned),
                 "shift_mm": [round(shift[0], 4), round(shift[1], 4)], "clearance_mm": clear}
    stats.update(estimated_time_s=est, placement=placement, kerf_mm=p["kerf"])
    atomic_write_text(ctx.output("report"), json.dumps(stats, indent=1, default=float) + "\n")
    return {"parts": stats.get("parts"), "cuts": stats.get("cuts"), "cut_length_mm": round(stats["cut_length_mm"], 1),
            "estimated_time_s": None if est is None else round(est, 1), "turned_90": bool(turned),
            "kerf_mm": p["kerf"], "program_sha256": sha256_file(ctx.output("program"))}
