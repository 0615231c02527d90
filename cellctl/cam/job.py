"""The CAM pipeline: DXF file -> drawing -> contours -> parts -> compensated cuts -> ordered G-code.

:func:`plan_job` reads one file and returns a :class:`CamResult` in memory (G-code
text, pieces for the preview, statistics); nothing is written here — the command
writes the artefacts atomically at the edge. Lengths mm, feeds mm/min, times s.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from cellctl.cam import PLACEMENTS
from cellctl.cam.chaining import chain
from cellctl.cam.contours import Repairs, build_contours, merge_overlapping, nest
from cellctl.cam.dxf_import import Drawing, load_drawing
from cellctl.cam.kerf import compensate
from cellctl.cam.operations import plan_marks, split_by_operation
from cellctl.cam.ordering import Item, nearest_neighbour, plan_tour, travel_length
from cellctl.cam.post import CutSettings, Program, emit_program, program_stats
from cellctl.cam.segments import Segments, bounds
from cellctl.cam.tolerances import Tolerances
from cellctl.cam.toolpath import Cut, add_leads, add_leads_batch, add_tabs, candidates_many, oriented, rotate_to
from cellctl.errors import ConfigError, EnvelopeError, GeometryError
from cellctl.profile import CUTTER_MODES, MachineProfile, load_profile

log = logging.getLogger("cellctl.cam")


@dataclass(frozen=True)
class CamOptions:
    """Operator choices; ``None`` takes the machine profile's value. Lengths mm, feeds mm/min, s."""

    kerf: float | None = None
    mode: str | None = None
    feed: float | None = None
    units: str | None = None
    layers: tuple[str, ...] | None = None
    lead: str = "arc"               # arc | line | none
    lead_length: float = 2.0        # arc radius or line length
    tabs: int = 0                   # per outer contour
    tab_width: float = 3.0
    tab_height: float = 0.5         # router: material left under a tab
    post: str = "grbl"
    cut_open: bool = False          # cut open chains as they are (no compensation, no leads)
    place: str = "as-is"            # as-is | lower-left | center (of the work envelope)
    margin: float = 5.0             # lower-left placement: distance from the envelope corner
    optimise: bool = True           # False: file order, first vertex (for comparisons)
    layer_ops: tuple[tuple[str, str], ...] = ()  # (layer, cut|mark|ignore); other layers are cut
    layout: str | None = None       # paper-space layout to cut (default: model space, else the first layout)
    tol: Tolerances = field(default_factory=Tolerances)


@dataclass
class CamResult:
    program: Program
    cuts: list[Cut]
    drawing: Drawing
    stats: dict[str, Any]
    warnings: list[str]

    @property
    def gcode(self) -> str:
        return self.program.text()


def _settings(prof: MachineProfile, opt: CamOptions) -> CutSettings:
    c = prof.cutter
    mode = opt.mode or c.mode
    if mode not in CUTTER_MODES:
        raise ConfigError(f"unknown cutter mode '{mode}' (use {', '.join(CUTTER_MODES)})")
    return CutSettings(mode=mode, feed=opt.feed or c.feed, plunge_feed=c.plunge_feed, cut_z=c.cut_z,
                       pass_depth=c.pass_depth, safe_z=prof.safe_z, power=c.spindle, pierce_delay=c.pierce_delay,
                       tab_height=opt.tab_height)


def _placement(seg: Segments, points: np.ndarray, prof: MachineProfile, opt: CamOptions) -> tuple[float, float]:
    if opt.place not in PLACEMENTS:
        raise ConfigError(f"unknown placement '{opt.place}' (use {', '.join(PLACEMENTS)})")
    if opt.place == "as-is" or (len(seg) == 0 and len(points) == 0):
        return (0.0, 0.0)
    x0, y0, x1, y1 = bounds(seg) if len(seg) else (np.inf, np.inf, -np.inf, -np.inf)
    if len(points):
        x0, y0 = min(x0, points[:, 0].min()), min(y0, points[:, 1].min())
        x1, y1 = max(x1, points[:, 0].max()), max(y1, points[:, 1].max())
    env = prof.work_envelope()
    if opt.place == "lower-left":
        return (env.x[0] + opt.margin - x0, env.y[0] + opt.margin - y0)
    return (0.5 * (env.x[0] + env.x[1]) - 0.5 * (x0 + x1), 0.5 * (env.y[0] + env.y[1]) - 0.5 * (y0 + y1))


def plan_job(path: str, prof: MachineProfile | None = None, opt: CamOptions | None = None) -> CamResult:
    """Read ``path`` and plan the whole job (raises DxfError/GeometryError/EnvelopeError/ConfigError)."""
    prof = prof or load_profile(None)
    opt = opt or CamOptions()
    st = _settings(prof, opt)
    kerf = prof.cutter.kerf if opt.kerf is None else opt.kerf
    if kerf < 0:
        raise ConfigError(f"kerf must be >= 0 mm, got {kerf}")
    if opt.lead not in ("arc", "line", "none"):
        raise ConfigError(f"unknown lead '{opt.lead}' (use arc, line or none)")
    tol = opt.tol
    drw = load_drawing(path, tol, opt.units, opt.layers, opt.layout, prof.default_units or None)
    warnings: list[str] = list(drw.notes)
    warnings += [f"repair: {r}" for r in drw.repairs]
    shift = _placement(drw.segments, drw.points, prof, opt)
    seg = drw.segments.transformed(1.0, shift)
    pts = drw.points + np.asarray(shift) if len(drw.points) else drw.points
    seg, mark_seg, pts, pt_src = split_by_operation(seg, pts, drw.point_src, drw.sources, opt.layer_ops)
    marks, mark_end = plan_marks(mark_seg, tol)
    chains, crep = chain(seg, tol)
    open_chains = [c for c in chains if not c.closed]
    for c in open_chains[:20]:
        s, e = c.seg.start[0], c.seg.end[-1]
        warnings.append(f"open contour from ({s[0]:.3f}, {s[1]:.3f}) to ({e[0]:.3f}, {e[1]:.3f}) mm, "
                        f"{len(c.seg)} segments, starting at {drw.sources[int(c.seg.src[0])].describe()}"
                        + (": cut as is" if opt.cut_open else ": not cut"))
    if len(open_chains) > 20:
        warnings.append(f"... and {len(open_chains) - 20} more open contours")
    fixed = Repairs()
    contours = build_contours(chains, drw.sources, tol.chord, str(path), fixed, tol.arc_fit)
    contours = merge_overlapping(contours, drw.sources, tol.chord, tol.arc_fit, fixed, tol.duplicate)
    warnings += [f"repaired: {note}" for note in fixed.notes]
    if not contours and not (opt.cut_open and open_chains) and len(pts) == 0 and not marks and not fixed.as_drawn:
        if len(seg) == 0 and not open_chains:
            what = ", ".join(f"{n} {k}" for k, n in drw.ignored.most_common(4)) or "nothing"
            raise GeometryError(f"{path}: empty drawing: no cuttable entities on the selected layers "
                                f"(found {what})")
        if not open_chains:  # closed chains that enclose no area (there and back), nothing else
            c = next(ch for ch in chains if ch.closed)
            s = c.seg.start[0]
            raise GeometryError(f"{path}: nothing to cut: every closed chain encloses no area; the first starts at "
                                f"({s[0]:.3f}, {s[1]:.3f}) mm at {drw.sources[int(c.seg.src[0])].describe()}")
        c = open_chains[0]
        s = c.seg.end[-1]
        raise GeometryError(f"{path}: no closed contour: {len(open_chains)} open chain(s); the first ends open at "
                            f"({s[0]:.3f}, {s[1]:.3f}) mm at {drw.sources[int(c.seg.src[-1])].describe()} "
                            f"(gap tolerance {tol.gap} mm; use --gap or --cut-open)")
    parts = nest(contours, tol.duplicate + 2 * tol.chord)
    offsets = compensate(contours, kerf, tol.chord, tol.arc_fit, drw.sources)
    # cut items: one per offset path; precedence: every contour before the contour around it
    cuts: list[Cut] = []
    owner_contour: list[int] = []
    vanished = []
    for off in offsets:
        c = contours[off.contour]
        if off.status != "ok":
            warnings.append(off.message)
        if off.status == "vanished":
            vanished.append(off.message)
        for p, reg in zip(off.paths, off.regions or [None] * len(off.paths)):
            cuts.append(Cut(c.role, c.part, oriented(p, c.role), src=int(p.src[0]), region=reg))
            owner_contour.append(off.contour)
    as_drawn = [c.seg for c in open_chains] if opt.cut_open else []
    for seg_open in as_drawn + fixed.as_drawn:
        cuts.append(Cut("open", -1, seg_open, src=int(seg_open.src[0])))
        owner_contour.append(-1)
    first_cut_of: dict[int, int] = {}
    for k, oc in enumerate(owner_contour):
        first_cut_of.setdefault(oc, k)
    items = []
    with_vertices = opt.lead == "none"  # a tangent lead wants the middle of a segment, not a corner
    closed_cands = iter(candidates_many([c.path for c in cuts if c.role != "open"], with_vertices))
    for k, cut in enumerate(cuts):
        oc = owner_contour[k]
        after = -1
        if oc >= 0 and contours[oc].parent >= 0:
            after = _nearest_alive(contours, contours[oc].parent, first_cut_of)
        if cut.role == "open":
            items.append(Item(np.array([cut.path.start[0], cut.path.end[-1]]), False, -1))
        else:
            items.append(Item(next(closed_cands), True, after))
    start = np.asarray(mark_end, dtype=float)
    if opt.optimise:
        tour = plan_tour(items, mark_end, budget_s=min(1.0, 0.2 + 5e-5 * len(items)))
        # the comparison tours are for the report, skipped on huge jobs (many contours or entry points)
        small = len(items) <= 5000 and sum(len(it.cands) for it in items) <= 50_000
        nn_fixed = nearest_neighbour(items, start, fixed_start=True) if small else None
        nn_free = nearest_neighbour(items, start) if small else None
    else:
        tour = None
    file_order = travel_length(items, _file_order(items), [0] * len(items), start)
    wenv = prof.work_envelope()
    limits = (wenv.x[0], wenv.y[0], wenv.x[1], wenv.y[1])
    ordered: list[Cut] = []
    seq = tour.order if tour else _file_order(items)
    pending: list[tuple[Cut, Segments, int, int]] = []
    for i in seq:
        cut = cuts[i]
        if cut.role == "open":
            if tour and tour.choice[i] == 1:
                cut.path = cut.path.reversed()
        else:
            choice = tour.choice[i] if tour else 0
            base = cut.path
            cut.path = rotate_to(base, choice if with_vertices else choice + len(base))
            pending.append((cut, base, i, choice))
        ordered.append(cut)
    # leads for every closed cut in one vectorised pass; the few that do not fit try harder one by one
    ok = add_leads_batch([p[0] for p in pending], opt.lead, opt.lead_length, limits)
    for (cut, base, i, choice), good in zip(pending, ok):
        if not good:
            cut.path = base
            _start_with_lead(cut, items[i].cands, choice, with_vertices, opt, tol.chord, limits)
        add_tabs(cut, opt.tabs, opt.tab_width)
    warnings += [f"{drw.sources[c.src].describe()}: {c.note}" for c in ordered if c.note]
    points = [(float(x), float(y), int(s)) for (x, y), s in zip(pts, pt_src)]
    try:
        prog = emit_program(marks + ordered, points, prof, st, opt.post, drw.sources, str(path), str(path))
    except EnvelopeError as err:
        raise EnvelopeError(f"{err}; {_size_hint(drw, prof, opt)}") from err
    stats: dict[str, Any] = dict(program_stats(prog))
    allcut = Segments.concat([c.path for c in ordered])
    stats.update({
        "file": str(path),
        "units": drw.units, "units_from": drw.units_from, "scale_to_mm": drw.scale, "units_note": drw.units_note,
        "space": drw.space,
        "mode": st.mode, "post": opt.post, "kerf_mm": kerf, "placement_shift_mm": list(shift),
        "pierces": prog.pierces,
        "estimated_time_s": None,
        "bounds_mm": list(bounds(allcut)) if len(allcut) else None,
        "parts": len(parts), "holes": sum(len(p.holes) for p in parts),
        "contours": len(contours), "open_contours": len(open_chains), "points": len(points),
        "cuts": len(ordered), "marks": len(marks), "gcode_lines": len(prog.lines),
        "duplicates_removed": crep.exact_duplicates, "overlap_groups": crep.overlaps,
        "overlap_length_mm": crep.overlap_length, "endpoints_snapped": crep.snapped,
        "vanished": vanished, "repairs": drw.repairs, "geometry_repairs": fixed.notes,
        "ignored_entities": dict(drw.ignored), "layers": drw.layers,
        "travel_file_order_mm": file_order,
        "travel_nearest_fixed_mm": nn_fixed.travel if opt.optimise and nn_fixed else None,
        "travel_nearest_free_mm": nn_free.travel if opt.optimise and nn_free else None,
        "travel_tour_mm": tour.travel if tour else file_order,
        "tolerances_mm": {"gap": tol.gap, "chord": tol.chord, "arc_fit": tol.arc_fit, "duplicate": tol.duplicate},
        "warnings": warnings,
        "repair_summary": repair_summary(drw.repairs, fixed),
    })
    return CamResult(prog, ordered, drw, stats, warnings)


def _size_hint(drw: Drawing, prof: MachineProfile, opt: CamOptions) -> str:
    """Where the unit came from, the drawing's size, and whether it would fit read in mm."""
    if len(drw.segments) == 0 and len(drw.points) == 0:
        return drw.units_note
    x0, y0, x1, y1 = bounds(drw.segments) if len(drw.segments) else (np.inf, np.inf, -np.inf, -np.inf)
    if len(drw.points):
        x0, y0 = min(x0, drw.points[:, 0].min()), min(y0, drw.points[:, 1].min())
        x1, y1 = max(x1, drw.points[:, 0].max()), max(y1, drw.points[:, 1].max())
    w, h = x1 - x0, y1 - y0
    env = prof.work_envelope()
    room_w = env.x[1] - env.x[0] - (opt.margin if opt.place == "lower-left" else 0.0)
    room_h = env.y[1] - env.y[0] - (opt.margin if opt.place == "lower-left" else 0.0)
    text = f"{drw.units_note}; the drawing is {w:.1f} x {h:.1f} mm"
    if drw.units != "mm" and w / drw.scale <= room_w and h / drw.scale <= room_h:
        text += (f"; read in mm it would be {w / drw.scale:.1f} x {h / drw.scale:.1f} mm and fit the "
                 f"{env.x[1] - env.x[0]:.0f} x {env.y[1] - env.y[0]:.0f} mm table: if it was drawn in mm, "
                 "pass --units mm" + ("" if opt.place != "as-is" else " (and --place lower-left)"))
    return text


def repair_summary(read: list[str], fixed: Repairs) -> str:
    """One line for the operator on everything mended instead of refused ('' when nothing was)."""
    parts = []
    recovered = [r for r in read if r.startswith("read with ezdxf.recover")]
    if recovered:
        fixes = sum(r.startswith(("fixed:", "error:")) for r in read)
        parts.append(f"damaged file read by ezdxf.recover ({fixes} fixes)")
    parts += [r for r in read if not r.startswith(("read with ezdxf.recover", "fixed:", "error:"))]
    if fixed.notes:
        parts.append(fixed.notes[0] + (f"; {len(fixed.notes) - 1} more geometry repair(s)" if len(fixed.notes) > 1
                                       else ""))
    return "repaired: " + "; ".join(parts) if parts else ""


def _start_with_lead(cut: Cut, cands: np.ndarray, choice: int, with_vertices: bool, opt: CamOptions,
                     chord: float, limits: tuple[float, float, float, float]) -> None:
    """Start the closed cut at candidate ``choice``; if no lead fits there (part or envelope in the way),
    try up to 8 other candidates nearest to it before piercing on the contour."""
    base = cut.path
    n = len(base)
    order = [choice]
    if opt.lead != "none" and len(cands) > 1:
        near = np.argsort(np.hypot(*(cands - cands[choice]).T))
        order += [int(k) for k in near[1:9]]
    for k in order:
        cut.path = rotate_to(base, k if with_vertices else k + n)
        cut.note = ""
        add_leads(cut, opt.lead, opt.lead_length, chord, limits)
        if len(cut.lead_in) or opt.lead == "none":
            return
    cut.path = rotate_to(base, choice if with_vertices else choice + n)
    cut.note = "no room for a lead on the waste side: pierced on the contour"


def _nearest_alive(contours: list, parent: int, first_cut_of: dict[int, int]) -> int:
    """The cut item of ``parent`` or, if it vanished under the kerf, of the next contour around it."""
    p = parent
    while p >= 0:
        if p in first_cut_of:
            return first_cut_of[p]
        p = contours[p].parent
    return -1


def _file_order(items: list[Item]) -> list[int]:
    """Items in drawing order, except that every item still comes before the one it must precede."""
    order: list[int] = []
    placed = [False] * len(items)
    children: dict[int, list[int]] = {}
    for i, it in enumerate(items):
        if it.after >= 0:
            children.setdefault(it.after, []).append(i)

    def place(i: int) -> None:
        if placed[i]:
            return
        for ch in children.get(i, []):
            place(ch)
        placed[i] = True
        order.append(i)

    for i in range(len(items)):
        place(i)
    return order


__all__ = ["CamOptions", "CamResult", "plan_job", "PLACEMENTS"]
