"""A fast path for plain drawings: LINE, ARC, CIRCLE, LWPOLYLINE and POINT read straight from the
group codes into arrays (file units, WCS XY), without building ezdxf entity objects.

Most of the time of a big plain drawing goes into ezdxf's loader making an object of every tag and
every entity. Here the text is split once, the group codes parsed by numpy, and each coordinate code
gathered for all entities of a type at once. Anything this path does not fully understand — a binary
file, an R12 or older file (optional handles), a structural fault, duplicate handles, any other entity type in the ENTITIES section (INSERT, SPLINE, TEXT ...), paper-space entities,
an extrusion other than +Z, a missing coordinate — answers ``None`` and the caller reads the file
with ezdxf as before, so the fast path never changes what is cut, only how soon.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field

import numpy as np

from cellctl.cam.segments import Segments, Source, point_at, split_bulge

FAST_TYPES = (b"LINE", b"ARC", b"CIRCLE", b"LWPOLYLINE", b"POINT")
#: cut geometry only ezdxf reads (blocks, splines, old polylines and their sub-entities)
NEEDS_EZDXF = (b"INSERT", b"SPLINE", b"ELLIPSE", b"POLYLINE", b"VERTEX", b"SEQEND", b"ATTRIB")
_FLAT = 1e-9


@dataclass
class FastDrawing:
    """What the fast path read: header values, layer names, segments and points in file units."""

    header: dict[str, object]
    layer_names: list[str]
    segments: Segments
    sources: list[Source]
    points: np.ndarray
    point_src: np.ndarray
    notes: list[str] = field(default_factory=list)
    layers: list[str] = field(default_factory=list)       # layers that hold cut geometry
    entity_layers: set[str] = field(default_factory=set)  # every layer an entity is on
    ignored: Counter = field(default_factory=Counter)     # entity types that are not cut


class _Header:
    """The little of an ezdxf document's ``header`` that :func:`drawing_units` asks for."""

    def __init__(self, values: dict[str, object]) -> None:
        self.header = values
        self.dxfversion = str(values.get("$ACADVER", ""))


def read_fast(data: bytes, wanted: set[str] | None = None) -> FastDrawing | None:
    """Parse a text DXF; ``None`` when it holds anything but the plain entity types (see module doc)."""
    if data.startswith(b"AutoCAD Binary DXF"):
        return None
    if data.startswith(b"\xef\xbb\xbf"):
        data = data[3:]
    lines = data.replace(b"\r", b"").split(b"\n")
    n = len(lines) // 2
    try:
        codes = np.array(lines[0:2 * n:2]).astype(np.int64)
    except ValueError:
        return None
    vals = lines[1:2 * n:2]
    zero = np.flatnonzero(codes == 0)
    zvals = [vals[i].strip() for i in zero.tolist()]
    sections: dict[bytes, tuple[int, int]] = {}
    start = -1
    for k, v in zip(zero.tolist(), zvals):
        if start < 0:  # outside a section only SECTION and the final EOF: else a damaged file for ezdxf
            if v == b"SECTION" and k + 1 < n and codes[k + 1] == 2:
                start = k
                name = vals[k + 1].strip()
            elif v != b"EOF":
                return None
        elif v == b"ENDSEC":
            sections[name] = (start + 2, k)
            start = -1
        elif v == b"SECTION":
            return None
    if start >= 0 or not zvals or zvals[-1] != b"EOF" or b"ENTITIES" not in sections:
        return None
    header = _read_header(codes, vals, sections.get(b"HEADER"))
    if str(header.get("$ACADVER", "")) < "AC1015":  # R12 and older: handles optional, ezdxf renumbers
        return None
    enc = "utf-8" if str(header.get("$ACADVER", "AC1009")) >= "AC1021" else "cp1252"
    layer_names = _read_layers(codes, vals, sections.get(b"TABLES"), enc)
    s0, s1 = sections[b"ENTITIES"]
    ent = zero[(zero >= s0) & (zero < s1)]
    types = [vals[i].strip() for i in ent.tolist()]
    if not types or any(t in NEEDS_EZDXF for t in types):
        return None
    handles = [vals[i].strip().upper() for i in np.flatnonzero((codes == 5) | (codes == 105)).tolist()]
    if len(set(handles)) != len(handles):  # duplicate handles: ezdxf renames them and says so
        return None
    return _Entities(codes, vals, ent, types, s1, enc, wanted).build(header, layer_names)


def _read_header(codes: np.ndarray, vals: list[bytes], rng: tuple[int, int] | None) -> dict[str, object]:
    out: dict[str, object] = {}
    if rng is None:
        return out
    idx = np.flatnonzero(codes[rng[0]:rng[1]] == 9) + rng[0]
    for k in idx.tolist():
        name = vals[k].strip().decode("ascii", "replace")
        if name in ("$INSUNITS", "$MEASUREMENT") and k + 1 < rng[1]:
            try:
                out[name] = int(float(vals[k + 1]))
            except ValueError:
                pass
        elif name in ("$ACADVER", "$DWGCODEPAGE") and k + 1 < rng[1]:
            out[name] = vals[k + 1].strip().decode("ascii", "replace")
    return out


def _read_layers(codes: np.ndarray, vals: list[bytes], rng: tuple[int, int] | None, enc: str) -> list[str]:
    if rng is None:
        return []
    names = []
    zero = np.flatnonzero(codes[rng[0]:rng[1]] == 0) + rng[0]
    stops = np.append(zero[1:], rng[1])
    for k, stop in zip(zero.tolist(), stops.tolist()):
        if vals[k].strip() != b"LAYER":
            continue
        two = np.flatnonzero(codes[k:stop] == 2)
        if len(two):
            names.append(vals[k + int(two[0])].strip().decode(enc, "replace"))
    return names


class _Entities:
    """Gathers per-entity values of the ENTITIES section by group code, vectorised."""

    def __init__(self, codes: np.ndarray, vals: list[bytes], ent: np.ndarray, types: list[bytes], stop: int,
                 enc: str, wanted: set[str] | None) -> None:
        self.codes, self.vals, self.enc, self.wanted = codes, vals, enc, wanted
        self.ent = ent
        lo, hi = int(ent[0]), stop
        self.lo = lo
        self.c = codes[lo:hi]
        self.owner = np.searchsorted(ent, np.arange(lo, hi), side="right") - 1  # entity of each tag
        self.types = np.array(types)
        self.m = len(ent)

    def positions(self, code: int) -> np.ndarray:
        return np.flatnonzero(self.c == code)

    def floats(self, pos: np.ndarray) -> np.ndarray:
        vals, lo = self.vals, self.lo
        return np.array([vals[lo + p] for p in pos.tolist()]).astype(np.float64) if len(pos) else np.zeros(0)

    def per_entity(self, code: int, default: float) -> tuple[np.ndarray, np.ndarray]:
        """(value of the last tag ``code`` of each entity or ``default``, whether it was present)."""
        pos = self.positions(code)
        out = np.full(self.m, default, dtype=float)
        have = np.zeros(self.m, dtype=bool)
        if len(pos):
            out[self.owner[pos]] = self.floats(pos)
            have[self.owner[pos]] = True
        return out, have

    def _has(self, code: int) -> np.ndarray:
        have = np.zeros(self.m, dtype=bool)
        have[self.owner[self.positions(code)]] = True
        return have

    def strings(self, code: int, default: str) -> list[str]:
        out = [default] * self.m
        vals, lo, enc = self.vals, self.lo, self.enc
        pos = self.positions(code)
        for p, o in zip(pos.tolist(), self.owner[pos].tolist()):
            out[o] = vals[lo + p].strip().decode(enc, "replace")
        return out

    def build(self, header: dict[str, object], layer_names: list[str]) -> FastDrawing | None:
        # paper-space entities, or an extrusion that is not +Z: ezdxf's OCS handling is needed
        space, _ = self.per_entity(67, 0.0)
        ex, _ = self.per_entity(210, 0.0)
        ey, _ = self.per_entity(220, 0.0)
        ez, _ = self.per_entity(230, 1.0)
        if np.any(space != 0) or np.any(np.abs(ex) > 1e-12) or np.any(np.abs(ey) > 1e-12) or np.any(ez <= 0):
            return None
        has_handle = self._has(5)
        if not has_handle.all():  # ezdxf gives handles to a file without them: let it
            return None
        handles = self.strings(5, "0")
        layers = self.strings(8, "0")
        keep = np.ones(self.m, dtype=bool)
        if self.wanted is not None:
            keep = np.array([lay.lower() in self.wanted for lay in layers], dtype=bool)
        x, hx = self.per_entity(10, np.nan)
        y, hy = self.per_entity(20, np.nan)
        t = self.types
        line, arc, circ, poly, point = (t == b"LINE"), (t == b"ARC"), (t == b"CIRCLE"), (t == b"LWPOLYLINE"), \
            (t == b"POINT")
        simple = line | arc | circ | point
        other = ~(simple | poly)
        if not np.all(hx[simple] & hy[simple]):
            return None
        x1, hx1 = self.per_entity(11, np.nan)
        y1, hy1 = self.per_entity(21, np.nan)
        r, hr = self.per_entity(40, np.nan)
        a0, _ = self.per_entity(50, 0.0)
        a1, _ = self.per_entity(51, 360.0)
        if not np.all(hx1[line] & hy1[line]) or not np.all(hr[arc | circ]):
            return None
        # each entity's pieces as (entity, order within it, start, end, bulge)
        ent_l, sub_l, s_l, e_l, b_l = [], [], [], [], []
        notes: list[str] = []
        sel = np.flatnonzero(line & keep)
        ent_l.append(sel)
        sub_l.append(np.zeros(len(sel)))
        s_l.append(np.column_stack([x[sel], y[sel]]))
        e_l.append(np.column_stack([x1[sel], y1[sel]]))
        b_l.append(np.zeros(len(sel)))
        for k in np.flatnonzero(circ & keep & (r <= 0)).tolist():
            notes.append(f"{Source(handles[k], 'CIRCLE', layers[k]).describe()}: zero radius, skipped")
        arcs = np.flatnonzero(((arc | circ) & keep) & ~(circ & (r <= 0)))
        if len(arcs):
            is_c = circ[arcs]
            st = np.where(is_c, 0.0, a0[arcs])
            span = np.where(is_c, 360.0, (a1[arcs] - a0[arcs]) % 360.0)
            span = np.where(span == 0, 360.0, span)
            ang = np.radians(np.stack([st, st + span / 2, st + span], axis=1))
            cx, cy, rr = x[arcs], y[arcs], r[arcs]
            vx = cx[:, None] + rr[:, None] * np.cos(ang)
            vy = cy[:, None] + rr[:, None] * np.sin(ang)
            half = np.tan(np.radians(span / 2) / 4.0)
            for h in (0, 1):
                ent_l.append(arcs)
                sub_l.append(np.full(len(arcs), float(h)))
                s_l.append(np.column_stack([vx[:, h], vy[:, h]]))
                e_l.append(np.column_stack([vx[:, h + 1], vy[:, h + 1]]))
                b_l.append(half)
        polys = np.flatnonzero(poly & keep)
        if len(polys):
            got = self._polylines(polys, handles, layers, notes)
            if got is None:
                return None
            for part, lst in zip(got, (ent_l, sub_l, s_l, e_l, b_l)):
                lst.append(part)
        ents = np.concatenate(ent_l)
        s, e, b = np.concatenate(s_l), np.concatenate(e_l), np.concatenate(b_l)
        order = np.lexsort((np.concatenate(sub_l), ents))
        ents, s, e, b = ents[order], s[order], e[order], b[order]
        live = ~((np.abs(s[:, 0] - e[:, 0]) < _FLAT) & (np.abs(s[:, 1] - e[:, 1]) < _FLAT))
        ents, s, e, b = ents[live], s[live], e[live], b[live]
        # sources in entity order, one per entity that made a segment or a point
        pts_ent = np.flatnonzero(point & keep)
        used = np.unique(np.concatenate([ents, pts_ent, np.flatnonzero(poly & keep)]))
        names = {b"LINE": "LINE", b"ARC": "ARC", b"CIRCLE": "CIRCLE", b"LWPOLYLINE": "LWPOLYLINE", b"POINT": "POINT"}
        sources = [Source(handles[k], names[bytes(t[k])], layers[k]) for k in used.tolist()]
        index = np.full(self.m, -1, dtype=np.int64)
        index[used] = np.arange(len(used))
        seg = Segments(s, e, b, index[ents])
        seg = _split_large_bulges(seg)
        pts = np.column_stack([x[pts_ent], y[pts_ent]]) if len(pts_ent) else np.zeros((0, 2))
        cut_layers = sorted({sources[i].layer for i in np.unique(seg.src).tolist()} |
                            {layers[k] for k in pts_ent.tolist()})
        ignored = Counter(bytes(k).decode("ascii", "replace") for k in t[other & keep])
        return FastDrawing(header, layer_names, seg, sources, pts, index[pts_ent], notes, cut_layers, set(layers),
                           ignored)

    def _polylines(self, polys: np.ndarray, handles: list[str], layers: list[str], notes: list[str]
                   ) -> tuple[np.ndarray, ...] | None:
        """LWPOLYLINE vertices (10/20) with the bulge (42) of the vertex before it; closed flag 70 bit 1."""
        is_poly = np.zeros(self.m, dtype=bool)
        is_poly[polys] = True
        flags, _ = self.per_entity(70, 0.0)
        p10, p20, p42 = self.positions(10), self.positions(20), self.positions(42)
        p10, p20 = p10[is_poly[self.owner[p10]]], p20[is_poly[self.owner[p20]]]
        p42 = p42[is_poly[self.owner[p42]]]
        if len(p10) != len(p20) or not np.array_equal(self.owner[p10], self.owner[p20]):
            return None
        vx, vy = self.floats(p10), self.floats(p20)
        vown = self.owner[p10]
        bul = np.zeros(len(p10))
        if len(p42):  # the bulge belongs to the last vertex before it in the same entity
            k = np.searchsorted(p10, p42, side="right") - 1
            ok = (k >= 0) & (self.owner[p10[np.maximum(k, 0)]] == self.owner[p42])
            if not ok.all():
                return None
            bul[k] = self.floats(p42)
        counts = np.bincount(vown, minlength=self.m)[polys]
        for k in polys[counts < 2].tolist():
            notes.append(f"{Source(handles[k], 'LWPOLYLINE', layers[k]).describe()}: {int(np.sum(vown == k))} vertex "
                         "polyline, nothing to cut, skipped")
        first = np.searchsorted(vown, polys)
        last = first + counts - 1
        nxt = np.arange(1, len(p10) + 1)
        same = np.zeros(len(p10), dtype=bool)
        same[:-1] = vown[1:] == vown[:-1]
        seg_i = np.flatnonzero(same)                      # vertex i -> i + 1 of the same polyline
        closed = (flags[polys].astype(np.int64) & 1).astype(bool) & (counts >= 2)
        ci = last[closed]                                  # closing edge: last vertex -> first
        sx = np.concatenate([vx[seg_i], vx[ci]])
        sy = np.concatenate([vy[seg_i], vy[ci]])
        ex_ = np.concatenate([vx[nxt[seg_i]], vx[first[closed]]])
        ey_ = np.concatenate([vy[nxt[seg_i]], vy[first[closed]]])
        bb = np.concatenate([bul[seg_i], bul[ci]])
        own = np.concatenate([vown[seg_i], vown[ci]])
        sub = np.concatenate([seg_i - np.searchsorted(vown, vown[seg_i]), counts[closed] - 1]).astype(float)
        return own, sub, np.column_stack([sx, sy]), np.column_stack([ex_, ey_]), bb


def _split_large_bulges(seg: Segments) -> Segments:
    """Arcs of more than 180 deg (|bulge| > 1) in two halves, as the ezdxf path does."""
    big = np.flatnonzero(np.abs(seg.bulge) > 1.0 + 1e-12)
    if len(big) == 0:
        return seg
    keep = np.ones(len(seg), dtype=bool)
    keep[big] = False
    out_s, out_e, out_b, out_src = [], [], [], []
    for k in big.tolist():
        b1, b2 = split_bulge(float(seg.bulge[k]), 0.5)
        m = point_at(seg.start[k], seg.end[k], float(seg.bulge[k]), 0.5)
        out_s += [seg.start[k], m]
        out_e += [m, seg.end[k]]
        out_b += [b1, b2]
        out_src += [seg.src[k], seg.src[k]]
    # keep the drawing order: each split arc's halves where the arc was
    pos = np.concatenate([np.flatnonzero(keep), np.repeat(big, 2)]).astype(float)
    pos[int(keep.sum()):] += np.tile([0.0, 0.5], len(big))
    o = np.argsort(pos, kind="stable")
    st = np.vstack([seg.start[keep], np.array(out_s)])[o]
    en = np.vstack([seg.end[keep], np.array(out_e)])[o]
    bl = np.concatenate([seg.bulge[keep], np.array(out_b)])[o]
    sr = np.concatenate([seg.src[keep], np.array(out_src, dtype=np.int64)])[o]
    return Segments(st, en, bl, sr)


__all__ = ["FastDrawing", "read_fast", "FAST_TYPES"]
