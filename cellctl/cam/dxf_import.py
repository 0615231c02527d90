"""DXF file to line/arc segments in mm (the only module of the CAM stage that touches ezdxf documents).

Reads text and binary DXF with ``ezdxf.readfile``, falling back to ``ezdxf.recover``
for damaged files (the repairs are reported); takes units from ``$INSUNITS`` /
``$MEASUREMENT`` or an override; expands INSERTs (nested, scaled, rotated,
mirrored, MINSERT arrays) with ezdxf's own ``virtual_entities``; handles OCS
extrusion (0, 0, -1) by mapping through ``entity.ocs()``; keeps LINE/ARC/CIRCLE/
bulges exact and fits SPLINE/ELLIPSE with biarcs within the chord tolerance.
"""

from __future__ import annotations

import contextlib
import logging
import re
from collections import Counter
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import ezdxf
import numpy as np
from ezdxf import recover
from ezdxf.entities import DXFGraphic
from ezdxf.lldxf.const import DXFError as EzDXFError
from ezdxf.math import Vec3

from cellctl.cam.dxf_fast import _Header, read_fast
from cellctl.cam.dxf_units import UNIT_CODES, drawing_units, layout_named, space_units
from cellctl.cam.curves import ellipse_segments, path_segments, polyline_spline_segments, spline_jobs
from cellctl.cam.splinefit import SplineJob, fit_splines
from cellctl.cam.segments import Segments, Source, point_at, split_bulge
from cellctl.cam.tolerances import Tolerances
from cellctl.errors import DxfError

log = logging.getLogger("cellctl.cam")

#: fit the splines of a block once and place them per INSERT (similarity transforms); False: per copy
BLOCK_SPLINE_CACHE = True
CUTTABLE = {"LINE", "ARC", "CIRCLE", "LWPOLYLINE", "POLYLINE", "SPLINE", "ELLIPSE", "POINT", "INSERT"}
_FLAT = 1e-9


@dataclass
class Drawing:
    """What the CAM stage takes from a DXF file: segments and pierce points in mm."""

    path: str
    segments: Segments
    sources: list[Source]
    points: np.ndarray                       # (P, 2) mm, POINT entities (pierce / drill marks)
    point_src: np.ndarray                    # (P,) index into sources
    units: str                               # unit of the file ("mm", "in", ...)
    units_from: str                          # "$INSUNITS", "$MEASUREMENT", "profile" or "--units"
    scale: float                             # file units -> mm
    dxfversion: str = ""
    repairs: list[str] = field(default_factory=list)
    ignored: Counter = field(default_factory=Counter)   # entity types that are not cut
    notes: list[str] = field(default_factory=list)      # degenerate entities skipped, with handles
    layers: list[str] = field(default_factory=list)     # layers that held cut geometry
    units_note: str = ""                                # "units: inches, from $MEASUREMENT = 0; no $INSUNITS"
    space: str = "model space"                          # or "layout 'NAME'" (paper space)


def _check_complete(path: Path) -> list[str]:
    """Reject a truncated file before ezdxf guesses at it; return repairs to report."""
    try:
        size = path.stat().st_size
        with path.open("rb") as fh:
            head = fh.read(22)
            fh.seek(max(0, size - 64))
            tail = fh.read()
    except OSError as err:
        raise DxfError(f"{path}: cannot read: {err.strerror}") from err
    if size == 0:
        raise DxfError(f"{path}: empty file, not a DXF drawing")
    if head.startswith(b"AutoCAD Binary DXF"):
        if not tail.rstrip(b"\0").endswith(b"EOF"):
            raise DxfError(f"{path}: truncated binary DXF: no EOF marker at the end")
        return []
    first = head.lstrip(b"\xef\xbb\xbf").split(b"\n", 1)[0].strip()
    if not first.lstrip(b"-").isdigit():
        raise DxfError(f"{path}: not a DXF file: the first line is not a group code")
    last = [ln.strip() for ln in tail.replace(b"\r", b"").split(b"\n") if ln.strip()]
    if last and last[-1].upper() == b"EOF":
        return []
    if last and last[-1].upper() == b"ENDSEC":
        return ["missing EOF marker after the last section (accepted)"]
    raise DxfError(f"{path}: truncated DXF: the file ends inside a section (no ENDSEC/EOF at the end)")


class _LibraryNotes(logging.Handler):
    """Collects what ezdxf logs (warnings and worse) while it reads, to report them as repairs in one
    place; the records still reach the log file and, with -v, the console."""

    def __init__(self) -> None:
        super().__init__(logging.WARNING)
        self.messages: Counter = Counter()

    def emit(self, record: logging.LogRecord) -> None:
        self.messages[re.sub(r"#[0-9A-Fa-f]+\b", "#...", record.getMessage())] += 1

    def repairs(self) -> list[str]:
        out = []
        for msg, n in self.messages.items():
            if "non-unique entity handle" in msg:
                out.append(f"{n} duplicate handle(s) given new handles by ezdxf")
            else:
                out.append(f"ezdxf: {msg}" + (f" ({n} times)" if n > 1 else ""))
        return out


@contextlib.contextmanager
def _library_notes() -> Iterator[_LibraryNotes]:
    notes = _LibraryNotes()
    lib = logging.getLogger("ezdxf")
    lib.addHandler(notes)
    try:
        yield notes
    finally:
        lib.removeHandler(notes)


def read_document(path: str | Path) -> tuple[ezdxf.document.Drawing, list[str]]:
    """Open a DXF (text or binary); damaged files go through ``ezdxf.recover``. Returns (doc, repairs)."""
    p = Path(path)
    if not p.is_file():
        raise DxfError(f"{p}: no such DXF file")
    repairs = _check_complete(p)
    with _library_notes() as notes:
        try:
            doc = ezdxf.readfile(p)
            return doc, repairs + notes.repairs()
        except (EzDXFError, UnicodeDecodeError, ValueError, KeyError, TypeError, IndexError) as err:
            first = f"{type(err).__name__}: {err}"
        notes.messages.clear()
        try:
            doc, auditor = recover.readfile(p)
        except (EzDXFError, UnicodeDecodeError, ValueError, KeyError, TypeError, IndexError, OSError) as err:
            raise DxfError(f"{p}: not a DXF file or damaged beyond recovery: {type(err).__name__}: {err}") from err
    repairs.append(f"read with ezdxf.recover ({first})")
    repairs.extend(notes.repairs())
    repairs.extend(f"fixed: {fix.message}" for fix in auditor.fixes)
    repairs.extend(f"error: {e.message}" for e in auditor.errors)
    return doc, repairs


class _Collector:
    """Accumulates segments (file units, WCS XY) and their sources while walking entities."""

    def __init__(self, tol: Tolerances, scale: float) -> None:
        self.tol = tol
        self.scale = scale
        self.sources: list[Source] = []
        self.s: list[list[float]] = []
        self.e: list[list[float]] = []
        self.b: list[float] = []
        self.src: list[int] = []
        self.parts: list[Segments] = []
        self.splines: list[SplineJob] = []   # fitted all at once in result()
        # splines of blocks, fitted once per (block, spline, insert scale) in block coordinates and placed
        # by each INSERT's similarity transform: cache key -> index; per index its jobs and local tolerance
        self.block_keys: dict[tuple[str, str, float], int] = {}
        self.block_jobs: list[tuple[list[SplineJob], float]] = []
        self.block_uses: list[tuple[int, np.ndarray, int]] = []  # (index, 2x3 affine, source)
        self.points: list[tuple[float, float]] = []
        self.point_src: list[int] = []
        self.ignored: Counter = Counter()
        self.notes: list[str] = []
        self.layers: set[str] = set()

    def source(self, ent: DXFGraphic, top: DXFGraphic | None, layer: str) -> int:
        if top is None:
            self.sources.append(Source(str(ent.dxf.handle), ent.dxftype(), layer))
        else:
            self.sources.append(Source(str(top.dxf.handle), f"INSERT/{ent.dxftype()}", layer))
        self.layers.add(layer)
        return len(self.sources) - 1

    def add(self, p: Vec3 | tuple, q: Vec3 | tuple, bulge: float, src: int) -> None:
        if abs(p[0] - q[0]) < _FLAT and abs(p[1] - q[1]) < _FLAT:
            return
        if abs(bulge) > 1.0 + 1e-12:  # sweep > 180 deg: split in two so the bulge stays finite
            b1, b2 = split_bulge(bulge, 0.5)
            m = point_at(np.array([p[0], p[1]]), np.array([q[0], q[1]]), bulge, 0.5)
            self.add(p, (m[0], m[1]), b1, src)
            self.add((m[0], m[1]), q, b2, src)
            return
        self.s.append([p[0], p[1]])
        self.e.append([q[0], q[1]])
        self.b.append(bulge)
        self.src.append(src)

    def result(self) -> tuple[Segments, np.ndarray, np.ndarray]:
        own = Segments(np.array(self.s, dtype=float).reshape(-1, 2), np.array(self.e, dtype=float).reshape(-1, 2),
                       np.array(self.b, dtype=float), np.array(self.src, dtype=np.int64))
        fitted = fit_splines(self.splines, self.tol.chord / self.scale)
        seg = Segments.concat([own, *self.parts, fitted, *self._placed_block_splines()]).transformed(self.scale)
        pts = np.array(self.points, dtype=float).reshape(-1, 2) * self.scale
        return seg, pts, np.array(self.point_src, dtype=np.int64)


    def block_spline(self, block: str, sp: DXFGraphic, aff: np.ndarray, src: int) -> None:
        """A SPLINE of ``block`` placed by the similarity ``aff`` (2x3, block -> WCS file units)."""
        scale = float(np.sqrt(abs(np.linalg.det(aff[:, :2]))))
        key = (block, str(sp.dxf.handle), round(scale, 12))
        k = self.block_keys.get(key)
        if k is None:
            try:
                bs = sp.construction_tool()
            except (EzDXFError, ValueError, IndexError, ZeroDivisionError) as err:
                raise DxfError(f"{self.sources[src].describe()}: invalid spline: {err}") from err
            k = self.block_keys[key] = len(self.block_jobs)
            self.block_jobs.append((spline_jobs(bs, k), self.tol.chord / self.scale / scale))
        self.block_uses.append((k, aff, src))

    def _placed_block_splines(self) -> list[Segments]:
        if not self.block_uses:
            return []
        fits: list[Segments | None] = [None] * len(self.block_jobs)
        for tol in sorted({t for _, t in self.block_jobs}):
            ks = [k for k, (_, t) in enumerate(self.block_jobs) if t == tol]
            seg = fit_splines([j for k in ks for j in self.block_jobs[k][0]], tol)
            for k in ks:
                fits[k] = seg.take(np.flatnonzero(seg.src == k))
        out = []
        for k, aff, src in self.block_uses:
            f = fits[k]
            assert f is not None
            a, o = aff[:, :2], aff[:, 2]
            mirror = np.linalg.det(a) < 0
            out.append(Segments(f.start @ a.T + o, f.end @ a.T + o, -f.bulge if mirror else f.bulge.copy(),
                                np.full(len(f), src, dtype=np.int64)))
        return out


def _similarity(insert: DXFGraphic) -> np.ndarray | None:
    """The INSERT's block -> WCS transform as a 2x3 affine when it is a plane similarity (uniform scale,
    rotation, mirror, translation, Z up), else None."""
    m = insert.matrix44()
    ux, uy, uz = (m.transform_direction(Vec3(v)) for v in ((1, 0, 0), (0, 1, 0), (0, 0, 1)))
    o = m.transform(Vec3(0, 0, 0))
    if abs(ux.z) > 1e-9 * ux.magnitude or abs(uy.z) > 1e-9 * uy.magnitude or \
            abs(uz.x) + abs(uz.y) > 1e-9 * uz.magnitude:
        return None
    if abs(ux.magnitude - uy.magnitude) > 1e-9 * ux.magnitude or abs(ux.dot(uy)) > 1e-9 * ux.magnitude ** 2:
        return None
    return np.array([[ux.x, uy.x, o.x], [ux.y, uy.y, o.y]], dtype=float)


def _planar(ent: DXFGraphic) -> tuple[bool, float]:
    """(extrusion parallel to Z, +1 or -1 for the direction arcs turn in WCS)."""
    ex = Vec3(ent.dxf.get("extrusion", (0, 0, 1)))
    if abs(ex.x) < 1e-9 and abs(ex.y) < 1e-9 and abs(ex.z) > 0:
        return True, 1.0 if ex.z > 0 else -1.0
    return False, 1.0


def _add_entity(col: _Collector, ent: DXFGraphic, top: DXFGraphic | None, layer: str) -> None:
    kind = ent.dxftype()
    tol = col.tol.chord / col.scale  # in file units
    if kind == "LINE":
        src = col.source(ent, top, layer)
        col.add(ent.dxf.start, ent.dxf.end, 0.0, src)
    elif kind in ("ARC", "CIRCLE"):
        src = col.source(ent, top, layer)
        planar, turn = _planar(ent)
        if not planar:  # tilted arc: an ellipse in XY, linearised within the chord tolerance
            col.parts.append(path_segments(ent, tol, src))
            return
        if kind == "CIRCLE":
            if ent.dxf.radius <= 0:
                col.notes.append(f"{col.sources[src].describe()}: zero radius, skipped")
                return
            angles = [0.0, 180.0, 360.0]
        else:
            a0 = ent.dxf.start_angle
            span = (ent.dxf.end_angle - a0) % 360.0 or 360.0
            angles = [a0, a0 + span / 2, a0 + span]
        if turn > 0:  # OCS == WCS: the points directly
            cx, cy, _ = ent.dxf.center
            r = ent.dxf.radius
            v = [(cx + r * np.cos(np.radians(a)), cy + r * np.sin(np.radians(a))) for a in angles]
        else:
            v = list(ent.vertices(angles))  # WCS, through the OCS
        half = float(np.tan(np.radians(angles[1] - angles[0]) / 4.0)) * turn
        col.add(v[0], v[1], half, src)
        col.add(v[1], v[2], half, src)
    elif kind == "LWPOLYLINE":
        src = col.source(ent, top, layer)
        _, turn = _planar(ent)
        ocs = ent.ocs()
        elev = ent.dxf.elevation
        raw = list(ent.get_points("xyb"))
        pts = list(ocs.points_to_wcs(Vec3(x, y, elev) for x, y, _ in raw))
        bulges = [b * turn for _, _, b in raw]
        _add_vertices(col, pts, bulges, bool(ent.closed), src)
    elif kind == "POLYLINE":
        src = col.source(ent, top, layer)
        _add_polyline(col, ent, src, tol)
    elif kind == "SPLINE":
        src = col.source(ent, top, layer)
        try:
            bs = ent.construction_tool()
        except (EzDXFError, ValueError, IndexError, ZeroDivisionError) as err:
            raise DxfError(f"{col.sources[src].describe()}: invalid spline: {err}") from err
        col.splines.extend(spline_jobs(bs, src))
    elif kind == "ELLIPSE":
        src = col.source(ent, top, layer)
        col.parts.append(ellipse_segments(ent, tol, src))
    elif kind == "POINT":
        src = col.source(ent, top, layer)
        loc = ent.dxf.location
        col.points.append((loc.x, loc.y))
        col.point_src.append(src)
    else:
        col.ignored[kind] += 1


def _add_vertices(col: _Collector, pts: list[Vec3], bulges: list[float], closed: bool, src: int) -> None:
    n = len(pts)
    if n < 2:
        col.notes.append(f"{col.sources[src].describe()}: {n} vertex polyline, nothing to cut, skipped")
        return
    for i in range(n - 1):
        col.add(pts[i], pts[i + 1], bulges[i], src)
    if closed:
        col.add(pts[-1], pts[0], bulges[-1], src)


def _add_polyline(col: _Collector, ent: DXFGraphic, src: int, tol: float) -> None:
    if ent.is_poly_face_mesh or ent.is_polygon_mesh:
        col.ignored[f"POLYLINE({'polyface' if ent.is_poly_face_mesh else 'mesh'})"] += 1
        col.sources.pop()
        return
    if ent.is_3d_polyline:
        pts = [v.dxf.location for v in ent.vertices if not v.dxf.flags & 16]
        _add_vertices(col, pts, [0.0] * len(pts), bool(ent.is_closed), src)
        return
    _, turn = _planar(ent)
    ocs = ent.ocs()
    elev = ent.dxf.elevation.z if hasattr(ent.dxf.elevation, "z") else float(ent.dxf.elevation)
    verts = list(ent.vertices)
    fit = [v for v in verts if not v.dxf.flags & 16]           # drop spline frame control points
    frame = [v for v in verts if v.dxf.flags & 16]
    if ent.dxf.flags & 4 and frame and not any(v.dxf.flags & 8 for v in fit):
        ctrl = list(ocs.points_to_wcs(Vec3(v.dxf.location.x, v.dxf.location.y, elev) for v in frame))
        col.parts.append(polyline_spline_segments(ctrl, int(ent.dxf.get("smooth_type", 6)),
                                                  bool(ent.is_closed), tol, src))
        return
    pts = list(ocs.points_to_wcs(Vec3(v.dxf.location.x, v.dxf.location.y, elev) for v in fit))
    bulges = [float(v.dxf.get("bulge", 0.0)) * turn for v in fit]
    _add_vertices(col, pts, bulges, bool(ent.is_closed), src)


def _walk(col: _Collector, entities: Iterable[DXFGraphic], top: DXFGraphic | None, parent_layer: str | None,
          layers: set[str] | None, depth: int) -> None:
    for ent in entities:
        layer = ent.dxf.get("layer", "0")
        if parent_layer is not None and layer == "0":
            layer = parent_layer  # block entities on layer 0 take the INSERT's layer
        if ent.dxftype() == "INSERT":
            if depth > 32:
                raise DxfError(f"INSERT #{(top or ent).dxf.handle}: blocks nested deeper than 32 levels")
            try:
                for vi in ent.multi_insert():
                    aff = _similarity(vi) if BLOCK_SPLINE_CACHE else None
                    if aff is None:
                        _walk(col, vi.virtual_entities(), top or ent, layer, layers, depth + 1)
                        continue
                    _walk(col, (v for v in vi.virtual_entities() if v.dxftype() != "SPLINE"), top or ent,
                          layer, layers, depth + 1)
                    for sp in vi.block().query("SPLINE"):  # fitted once per block, placed per INSERT
                        sp_layer = sp.dxf.get("layer", "0")
                        sp_layer = layer if sp_layer == "0" else sp_layer
                        if layers is None or sp_layer.lower() in layers:
                            col.block_spline(vi.dxf.name, sp, aff, col.source(sp, top or ent, sp_layer))
            except (EzDXFError, ValueError, KeyError, ZeroDivisionError) as err:
                raise DxfError(f"INSERT #{(top or ent).dxf.handle} of block '{ent.dxf.name}' on layer "
                               f"'{layer}': cannot expand: {err}") from err
            continue
        if layers is not None and layer.lower() not in layers:
            continue
        _add_entity(col, ent, top, layer)


def load_drawing(path: str | Path, tol: Tolerances | None = None, units: str | None = None,
                 layers: Iterable[str] | None = None, layout: str | None = None,
                 default_units: str | None = None, fast: bool = True) -> Drawing:
    """Read ``path`` into a :class:`Drawing` (segments in mm, work XY = DXF WCS XY).

    A plain drawing (only LINE, ARC, CIRCLE, LWPOLYLINE, POINT in model space) is read by the array
    fast path of :mod:`cellctl.cam.dxf_fast` unless ``fast`` is False; anything else by ezdxf.

    Model space, or the paper-space ``layout`` named (case-insensitive); when model space holds nothing
    to cut, the first layout (tab order) that does. A layout's geometry is in its paper units and, when
    it has one scaled viewport (1:N), drawn at that scale: it is cut N times larger.
    """
    tol = tol or Tolerances()
    wanted = {lay.lower() for lay in layers} if layers else None
    if layout is None and fast:
        drw = _load_fast(Path(path), wanted, units, default_units)
        if drw is not None:
            return drw
    doc, repairs = read_document(path)
    if layout is not None:
        chosen = layout_named(doc, layout, str(path))
        spaces = [chosen] if chosen is not None else [doc.modelspace()]
    else:
        spaces = [doc.modelspace(), *(doc.layouts.get(n) for n in doc.layouts.names_in_taborder()
                                      if n.lower() != "model")]
    if wanted is not None:
        known = {lay.dxf.name.lower() for lay in doc.layers}
        for sp in spaces:
            known |= {e.dxf.get("layer", "0").lower() for e in sp}
        missing = sorted(wanted - known)
        if missing:
            raise DxfError(f"{path}: no layer named {', '.join(repr(m) for m in missing)} "
                           f"(layers: {', '.join(sorted(known))})")
    first: tuple | None = None
    for sp in spaces:
        name, how, scale, note = space_units(doc, sp, str(path), units, default_units)
        col = _Collector(tol, scale)
        try:
            _walk(col, sp, None, None, wanted, 0)
        except DxfError as err:
            raise DxfError(f"{path}: {err}") from err
        found = (name, how, scale, note, col, sp)
        first = first or found
        if col.s or col.parts or col.splines or col.block_uses or col.points or layout is not None:
            break
    else:
        found = first  # nothing anywhere: report model space (its ignored entities)
    assert found is not None
    name, how, scale, note, col, sp = found
    seg, pts, psrc = col.result()
    where = "model space" if sp.is_modelspace else f"layout '{sp.name}'"
    if not sp.is_modelspace and layout is None:
        col.notes.insert(0, f"model space is empty: cut {where} (choose another with --layout)")
    return Drawing(str(path), seg, col.sources, pts, psrc, name, how, scale, doc.dxfversion, repairs,
                   col.ignored, col.notes, sorted(col.layers), note, where)


def _load_fast(path: Path, wanted: set[str] | None, units: str | None, default_units: str | None
               ) -> Drawing | None:
    if not path.is_file():
        raise DxfError(f"{path}: no such DXF file")
    repairs = _check_complete(path)
    try:
        fd = read_fast(path.read_bytes(), wanted)
    except OSError as err:
        raise DxfError(f"{path}: cannot read: {err.strerror}") from err
    if fd is None or (len(fd.segments) == 0 and len(fd.points) == 0 and wanted is None):
        return None
    if wanted is not None:
        known = {n.lower() for n in fd.layer_names} | {n.lower() for n in fd.entity_layers}
        missing = sorted(wanted - known)
        if missing:
            raise DxfError(f"{path}: no layer named {', '.join(repr(m) for m in missing)} "
                           f"(layers: {', '.join(sorted(known))})")
    hdr = _Header(fd.header)
    name, how, scale, note = drawing_units(hdr, str(path), units, default_units)  # type: ignore[arg-type]
    pts = fd.points * scale
    return Drawing(str(path), fd.segments.transformed(scale), fd.sources, pts, fd.point_src, name, how, scale,
                   hdr.dxfversion, repairs, fd.ignored, fd.notes, fd.layers, note, "model space")


def iter_layers(doc: ezdxf.document.Drawing) -> Iterator[str]:
    for lay in doc.layers:
        yield lay.dxf.name


__all__ = ["Drawing", "load_drawing", "read_document", "drawing_units", "UNIT_CODES"]
