"""Compensated contours to cuts: direction, start point, leads, tabs (all lengths mm).

Outer contours are cut clockwise and holes counter-clockwise, so the part is
always on the right of the tool and the waste on the left; leads and lead-outs
sit on the waste side and are shortened (or dropped, with a note) where they
would touch the part.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import shapely

from cellctl.cam.segments import (Segments, flatten, lengths, point_at, sample, split_bulge, tangent_at_end,
                                  tangent_at_start)


@dataclass
class Cut:
    """One contour to cut, starting at its entry point, in cutting direction."""

    role: str                       # outer | hole | open | mark
    part: int
    path: Segments
    lead_in: Segments = field(default_factory=Segments.empty)
    lead_out: Segments = field(default_factory=Segments.empty)
    tabs: list[tuple[float, float]] = field(default_factory=list)  # (from, to) arc length along path, mm
    src: int = 0
    note: str = ""
    region: shapely.Polygon | None = None  # the area inside the path (part for outer, hole for hole)


def oriented(seg: Segments, role: str) -> Segments:
    """Cutting direction for a counter-clockwise contour: outer clockwise, hole counter-clockwise."""
    return seg.reversed() if role == "outer" else seg


def candidates(seg: Segments, vertices: bool = True) -> np.ndarray:
    """Entry candidates (mm): every vertex (when ``vertices``), then every segment midpoint.

    Candidate k < n is vertex k, k >= n the midpoint of segment k - n (see :func:`rotate_to`); without
    vertices the indices are shifted by n — midpoints suit a tangent lead, corners do not.
    """
    mids = _mid_vec(seg)
    return np.vstack([seg.start, mids]) if vertices else mids


def candidates_many(paths: list[Segments], vertices: bool = True) -> list[np.ndarray]:
    """:func:`candidates` of many paths in one vectorised pass."""
    if not paths:
        return []
    allseg = Segments.concat(paths)
    mids = _mid_vec(allseg)
    cuts = np.cumsum([len(p) for p in paths])[:-1]
    if vertices:
        return [np.vstack([s, m]) for s, m in zip(np.split(allseg.start, cuts), np.split(mids, cuts))]
    return np.split(mids, cuts)


def _mid_vec(seg: Segments) -> np.ndarray:
    chord = seg.end - seg.start
    mid = 0.5 * (seg.start + seg.end)
    n = np.stack([chord[:, 1], -chord[:, 0]], axis=1)
    nl = np.maximum(np.hypot(*n.T), 1e-300)
    sag = np.hypot(*chord.T) / 2 * seg.bulge  # sagitta = (d/2) * bulge, towards the right of the chord for b>0
    return mid + n / nl[:, None] * sag[:, None]


def rotate_to(seg: Segments, cand: int) -> Segments:
    """The closed path starting at candidate ``cand`` (vertex k, or midpoint of segment k - n)."""
    n = len(seg)
    if cand < n:
        return seg.take((np.arange(n) + cand) % n)
    k = cand - n
    (sx, sy), (ex, ey), bk = seg.start[k].tolist(), seg.end[k].tolist(), float(seg.bulge[k])
    # the arc's midpoint: the chord's midpoint moved by the sagitta (d/2 * bulge) to the chord's right
    m = np.array([0.5 * (sx + ex) + 0.5 * bk * (ey - sy), 0.5 * (sy + ey) - 0.5 * bk * (ex - sx)])
    b1, b2 = split_bulge(float(seg.bulge[k]), 0.5)
    rest = (np.arange(1, n) + k) % n  # segments after k, wrapping round to the one before it
    start = np.vstack([m[None], seg.start[rest], seg.start[k:k + 1]])
    end = np.vstack([seg.end[k:k + 1], seg.end[rest], m[None]])
    bulge = np.concatenate([[b2], seg.bulge[rest], [b1]])
    src = np.concatenate([seg.src[k:k + 1], seg.src[rest], seg.src[k:k + 1]])
    return Segments(start, end, bulge, src)


def lead_reach(kind: str, size: float) -> float:
    """Farthest a lead of ``kind`` ("arc", "line", "none") and ``size`` mm strays from its contour point, mm:
    a quarter-circle arc lead of radius ``size`` starts ``size`` * sqrt(2) away (its chord), a line lead ``size``."""
    return {"arc": size * float(np.sqrt(2.0)), "line": size}.get(kind, 0.0)


def _lead_geometry(p: np.ndarray, t: np.ndarray, kind: str, size: float) -> tuple[Segments, Segments]:
    n = np.array([-t[1], t[0]])  # left of travel: the waste side
    if kind == "arc":
        s = p + size * n - size * t
        e = p + size * n + size * t
        b = float(np.tan(np.pi / 8))
        return (Segments(np.array([s]), np.array([p]), np.array([b]), np.zeros(1, dtype=np.int64)),
                Segments(np.array([p]), np.array([e]), np.array([b]), np.zeros(1, dtype=np.int64)))
    s = p + size * (n - t) / np.sqrt(2)
    e = p + size * (n + t) / np.sqrt(2)
    return (Segments(np.array([s]), np.array([p]), np.zeros(1), np.zeros(1, dtype=np.int64)),
            Segments(np.array([p]), np.array([e]), np.zeros(1), np.zeros(1, dtype=np.int64)))


def add_leads(cut: Cut, kind: str, size: float, chord: float,
              limits: tuple[float, float, float, float] | None = None) -> None:
    """Lead-in/out on the waste side; shortened up to three times where it would touch the part.

    A lead is accepted when every sample of it (chords within ``chord`` mm, its end on the contour
    excluded) lies in the waste: outside the outline of an outer contour, inside a hole — and, given
    ``limits`` (xmin, ymin, xmax, ymax) mm, inside the machine's work envelope.
    """
    if kind == "none" or size <= 0 or cut.role in ("open", "mark"):
        return
    path = cut.path
    p = path.start[0]
    t = tangent_at_start(path.start[0], path.end[0], float(path.bulge[0]))
    te = tangent_at_end(path.start[-1], path.end[-1], float(path.bulge[-1]))
    region = cut.region
    if region is None:
        ring = flatten(path, chord)
        if len(ring) < 4:
            return
        region = shapely.Polygon(ring)
    shapely.prepare(region)
    for k in range(4):
        sz = size / (2**k)
        lin, _ = _lead_geometry(p, t, kind, sz)
        _, lout = _lead_geometry(p, te, kind, sz)
        samples = np.vstack([_samples(lin, chord)[:-1], _samples(lout, chord)[1:]])
        if limits is not None and not (np.all(samples >= np.array(limits[:2]))
                                       and np.all(samples <= np.array(limits[2:]))):
            continue
        inside = shapely.contains_xy(region, samples[:, 0], samples[:, 1])
        wrong = inside if cut.role == "outer" else ~inside
        if wrong.any():  # the region is a chord polygon: a sample within 2 chords of its edge is on the edge
            pts = shapely.points(samples[wrong])
            wrong_far = shapely.distance(region.exterior, pts) > 2 * chord
            ok = not bool(np.any(wrong_far))
        else:
            ok = True
        if ok:
            cut.lead_in, cut.lead_out = lin, lout
            if k:
                cut.note = f"lead shortened to {sz:.3f} mm to stay in the waste"
            return
    cut.note = "no room for a lead on the waste side: pierced on the contour"


def _rot(v: np.ndarray, ang: np.ndarray) -> np.ndarray:
    ca, sa = np.cos(ang), np.sin(ang)
    return np.stack([v[:, 0] * ca - v[:, 1] * sa, v[:, 0] * sa + v[:, 1] * ca], axis=1)


def add_leads_batch(cuts: list[Cut], kind: str, size: float,
                    limits: tuple[float, float, float, float] | None) -> np.ndarray:
    """Full-size leads at the current start of every closed cut at once (one point-in-polygon call).

    Returns which cuts got their leads; the others are left untouched for :func:`add_leads` (with its
    edge tolerance, shorter leads and other start points). Lengths mm.
    """
    m = len(cuts)
    ok = np.zeros(m, dtype=bool)
    if m == 0:
        return ok
    if kind == "none" or size <= 0:
        return np.ones(m, dtype=bool)
    usable = np.array([c.region is not None and c.role in ("outer", "hole") for c in cuts])
    s0 = np.array([c.path.start[0] for c in cuts])
    e0 = np.array([c.path.end[0] for c in cuts])
    b0 = np.array([c.path.bulge[0] for c in cuts])
    s1 = np.array([c.path.start[-1] for c in cuts])
    e1 = np.array([c.path.end[-1] for c in cuts])
    b1 = np.array([c.path.bulge[-1] for c in cuts])

    def unit(v: np.ndarray) -> np.ndarray:
        return v / np.maximum(np.hypot(v[:, 0], v[:, 1]), 1e-300)[:, None]

    t = _rot(unit(e0 - s0), -2.0 * np.arctan(b0))
    te = _rot(unit(e1 - s1), 2.0 * np.arctan(b1))
    n_in = np.stack([-t[:, 1], t[:, 0]], axis=1)
    n_out = np.stack([-te[:, 1], te[:, 0]], axis=1)
    p = s0
    f = np.linspace(0.0, 1.0, 17)
    if kind == "arc":
        a_in, a_out = p + size * (n_in - t), p + size * (n_out + te)
        bul = float(np.tan(np.pi / 8))
        c_in, c_out = p + size * n_in, p + size * n_out
        ang = (np.pi / 2) * f[:-1]  # lead-in: from its start towards p (p excluded)
        v_in = (a_in - c_in)
        pts_in = c_in[:, None, :] + np.stack([np.cos(ang)[None] * v_in[:, :1] - np.sin(ang)[None] * v_in[:, 1:],
                                              np.sin(ang)[None] * v_in[:, :1] + np.cos(ang)[None] * v_in[:, 1:]],
                                             axis=2)
        ang = (np.pi / 2) * f[1:]   # lead-out: from p (excluded) to its end
        v_out = (p - c_out)
        pts_out = c_out[:, None, :] + np.stack([np.cos(ang)[None] * v_out[:, :1] - np.sin(ang)[None] * v_out[:, 1:],
                                                np.sin(ang)[None] * v_out[:, :1] + np.cos(ang)[None] * v_out[:, 1:]],
                                               axis=2)
    else:
        a_in = p + size * (n_in - t) / np.sqrt(2)
        a_out = p + size * (n_out + te) / np.sqrt(2)
        bul = 0.0
        pts_in = a_in[:, None, :] + (p - a_in)[:, None, :] * f[:-1][None, :, None]
        pts_out = p[:, None, :] + (a_out - p)[:, None, :] * f[1:][None, :, None]
    samples = np.concatenate([pts_in, pts_out], axis=1)  # (m, 32, 2)
    k = samples.shape[1]
    good = usable.copy()
    if limits is not None:
        lo, hi = np.array(limits[:2]), np.array(limits[2:])
        good &= np.all((samples >= lo) & (samples <= hi), axis=(1, 2))
    sel = np.nonzero(good)[0]
    if len(sel):
        regions = np.array([cuts[i].region for i in sel], dtype=object)
        xy = samples[sel].reshape(-1, 2)
        inside = shapely.contains_xy(np.repeat(regions, k), xy[:, 0], xy[:, 1]).reshape(len(sel), k)
        outer = np.array([cuts[i].role == "outer" for i in sel])
        good[sel] = np.where(outer, ~inside.any(axis=1), inside.all(axis=1))
    zero = np.zeros(1, dtype=np.int64)
    for i in np.nonzero(good)[0].tolist():
        c = cuts[i]
        c.lead_in = Segments(a_in[i:i + 1].copy(), p[i:i + 1].copy(), np.array([bul]), zero)
        c.lead_out = Segments(p[i:i + 1].copy(), a_out[i:i + 1].copy(), np.array([bul]), zero)
    return good


def _samples(lead: Segments, chord: float) -> np.ndarray:
    """17 points (mm) evenly along a one-segment lead, both ends included."""
    return sample(lead.start[0], lead.end[0], float(lead.bulge[0]), 16)


def add_tabs(cut: Cut, count: int, width: float) -> None:
    """``count`` tabs of ``width`` mm evenly along an outer contour, away from its start."""
    if count <= 0 or width <= 0 or cut.role != "outer":
        return
    total = float(lengths(cut.path).sum())
    if count * width > 0.5 * total:
        cut.note = f"tabs skipped: {count} x {width:.3f} mm is more than half of the {total:.3f} mm contour"
        return
    cut.tabs = [(total * (k + 0.5) / count - width / 2, total * (k + 0.5) / count + width / 2) for k in range(count)]


def split_at_lengths(seg: Segments, marks: list[float]) -> list[Segments]:
    """Pieces of a path cut at the given arc lengths (mm, increasing, inside the path)."""
    seg_len = lengths(seg)
    cum = np.concatenate([[0.0], np.cumsum(seg_len)])
    pieces: list[Segments] = []
    cur_s, cur_e, cur_b, cur_src = [], [], [], []
    mi = 0
    for k in range(len(seg)):
        s, e, b = seg.start[k], seg.end[k], float(seg.bulge[k])
        a0, a1 = cum[k], cum[k + 1]
        while mi < len(marks) and a0 < marks[mi] < a1 - 1e-9:
            f = (marks[mi] - a0) / (a1 - a0)
            m = point_at(s, e, b, f)
            b1, b2 = split_bulge(b, f)
            cur_s.append(s), cur_e.append(m), cur_b.append(b1), cur_src.append(seg.src[k])
            pieces.append(Segments(np.array(cur_s), np.array(cur_e), np.array(cur_b), np.array(cur_src)))
            cur_s, cur_e, cur_b, cur_src = [], [], [], []
            s, b, a0 = m, b2, marks[mi]
            mi += 1
        cur_s.append(s), cur_e.append(e), cur_b.append(b), cur_src.append(seg.src[k])
        while mi < len(marks) and abs(marks[mi] - a1) <= 1e-9:
            pieces.append(Segments(np.array(cur_s), np.array(cur_e), np.array(cur_b), np.array(cur_src)))
            cur_s, cur_e, cur_b, cur_src = [], [], [], []
            mi += 1
    if cur_s:
        pieces.append(Segments(np.array(cur_s), np.array(cur_e), np.array(cur_b), np.array(cur_src)))
    return pieces


__all__ = ["Cut", "oriented", "candidates", "candidates_many", "rotate_to", "add_leads", "add_tabs", "split_at_lengths"]
