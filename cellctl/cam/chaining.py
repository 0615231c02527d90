"""Segments to contours: snap endpoints within the gap tolerance, drop duplicates, walk chains.

All lengths mm. Exact duplicates (same end nodes, same arc) and overlapping
collinear lines are cut once — a plasma that cuts a line twice ruins the part.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from cellctl.cam.segments import Segments, arc_geometry, tangent_at_end, tangent_at_start
from cellctl.cam.tolerances import Tolerances


@dataclass
class Chain:
    """A head-to-tail run of segments; ``closed`` when it ends where it starts."""

    seg: Segments
    closed: bool


@dataclass
class ChainReport:
    exact_duplicates: int = 0
    overlaps: int = 0           # groups of collinear lines that overlapped and were cut into single pieces
    overlap_length: float = 0.0  # length (mm) that would have been cut twice
    snapped: int = 0            # endpoints moved onto a shared node (gap tolerance)
    branch_nodes: int = 0       # nodes where more than two segment ends meet
    notes: list[str] = field(default_factory=list)


def snap_nodes(seg: Segments, gap: float) -> tuple[np.ndarray, np.ndarray]:
    """Node id of each start and end (N,), (N,), and the node coordinates (K, 2) mm."""
    n = len(seg)
    pts = np.vstack([seg.start, seg.end])
    tree = cKDTree(pts)
    pairs = tree.query_pairs(gap, output_type="ndarray")
    graph = coo_matrix((np.ones(len(pairs), dtype=np.int8), (pairs[:, 0], pairs[:, 1])), shape=(2 * n, 2 * n))
    k, label = connected_components(graph, directed=False)
    counts = np.bincount(label, minlength=k).astype(float)
    xy = np.stack([np.bincount(label, pts[:, 0], k), np.bincount(label, pts[:, 1], k)], axis=1) / counts[:, None]
    return label[:n], label[n:], xy


def _remove_exact(seg: Segments, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Indices of segments to keep after dropping exact duplicates (either direction)."""
    flip = a > b
    lo, hi = np.where(flip, b, a), np.where(flip, a, b)
    bul = np.round(np.where(flip, -seg.bulge, seg.bulge), 6)
    keys = np.stack([lo.astype(float), hi.astype(float), bul], axis=1)
    _, first = np.unique(keys, axis=0, return_index=True)
    keep = np.zeros(len(seg), dtype=bool)
    keep[first] = True
    keep &= a != b  # a segment from a node to itself is a zero-length line or a gap-sized sliver
    return np.nonzero(keep)[0]


def _trim_overlaps(seg: Segments, node_xy: np.ndarray, a: np.ndarray, b: np.ndarray, tol: float
                   ) -> tuple[Segments, np.ndarray, np.ndarray, int, float]:
    """Cut collinear overlapping lines into pieces between nodes and keep each piece once."""
    lines = np.nonzero(seg.bulge == 0)[0]
    if len(lines) < 2:
        return seg, a, b, 0, 0.0
    p, q = node_xy[a[lines]], node_xy[b[lines]]
    d = q - p
    theta = np.arctan2(d[:, 1], d[:, 0]) % np.pi
    u = np.stack([np.cos(theta), np.sin(theta)], axis=1)
    rho = p[:, 0] * (-u[:, 1]) + p[:, 1] * u[:, 0]
    key = np.stack([np.round(theta / 1e-7), np.round(rho / max(tol, 1e-9))], axis=1)
    _, inv, counts = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    inv = inv.ravel()
    multi = np.nonzero(counts[inv] > 1)[0]
    if len(multi) == 0:
        return seg, a, b, 0, 0.0
    drop: list[int] = []
    new_s, new_e, new_a, new_b, new_src = [], [], [], [], []
    trimmed = 0
    removed = 0.0
    order = multi[np.argsort(inv[multi], kind="stable")]
    groups = np.split(order, np.nonzero(np.diff(inv[order]))[0] + 1)
    for g in groups:
        uu = u[g[0]]
        ta = p[g] @ uu
        tb = q[g] @ uu
        lo, hi = np.minimum(ta, tb), np.maximum(ta, tb)
        srt = np.argsort(lo)
        if not np.any(lo[srt][1:] < np.maximum.accumulate(hi[srt])[:-1] - tol):
            continue  # collinear but disjoint (or just touching)
        idx = lines[g]
        nodes = np.unique(np.concatenate([a[idx], b[idx]]))
        tn = node_xy[nodes] @ uu
        o = np.argsort(tn)
        nodes, tn = nodes[o], tn[o]
        used_len = 0.0
        for k in range(len(nodes) - 1):
            mid = 0.5 * (tn[k] + tn[k + 1])
            cover = np.nonzero((lo < mid) & (hi > mid))[0]
            if len(cover) == 0:
                continue
            owner = idx[cover[0]]
            new_a.append(nodes[k])
            new_b.append(nodes[k + 1])
            new_s.append(node_xy[nodes[k]])
            new_e.append(node_xy[nodes[k + 1]])
            new_src.append(seg.src[owner])
            used_len += tn[k + 1] - tn[k]
        trimmed += 1
        removed += float(np.sum(hi - lo)) - used_len
        drop.extend(idx.tolist())
    if not drop:
        return seg, a, b, 0, 0.0
    keep = np.ones(len(seg), dtype=bool)
    keep[drop] = False
    kept = np.nonzero(keep)[0]
    extra = Segments(np.array(new_s).reshape(-1, 2), np.array(new_e).reshape(-1, 2), np.zeros(len(new_s)),
                     np.array(new_src, dtype=np.int64))
    out = Segments.concat([seg.take(kept), extra])
    return out, np.concatenate([a[kept], np.array(new_a, dtype=a.dtype)]), \
        np.concatenate([b[kept], np.array(new_b, dtype=b.dtype)]), trimmed, removed


def _trim_arc_overlaps(seg: Segments, node_xy: np.ndarray, a: np.ndarray, b: np.ndarray, tol: float
                       ) -> tuple[Segments, np.ndarray, np.ndarray, int, float]:
    """Arcs on one circle that overlap: cut into pieces between their end nodes, each piece kept once."""
    arcs = np.nonzero(seg.bulge != 0)[0]
    if len(arcs) < 2:
        return seg, a, b, 0, 0.0
    c, r = arc_geometry(node_xy[a[arcs]], node_xy[b[arcs]], seg.bulge[arcs])
    key = np.stack([np.round(c[:, 0] / tol), np.round(c[:, 1] / tol), np.round(r / tol)], axis=1)
    _, inv, counts = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    inv = inv.ravel()
    multi = np.nonzero(counts[inv] > 1)[0]
    if len(multi) == 0:
        return seg, a, b, 0, 0.0
    # vectorised filter: sorted by start angle, arcs on a circle overlap exactly when one ends after
    # the next one (cyclically) starts
    two_pi = 2 * np.pi
    m_idx = arcs[multi]
    ccw_m = seg.bulge[m_idx] > 0
    s_node = np.where(ccw_m, a[m_idx], b[m_idx])
    a0 = np.arctan2(node_xy[s_node, 1] - c[multi, 1], node_xy[s_node, 0] - c[multi, 0]) % two_pi
    sp = np.abs(4 * np.arctan(seg.bulge[m_idx]))
    o = np.lexsort((a0, inv[multi]))
    grp, a0s, ends = inv[multi][o], a0[o], a0[o] + sp[o]
    first = np.ones(len(o), dtype=bool)
    first[1:] = grp[1:] != grp[:-1]
    last = np.roll(first, -1)
    nxt = np.roll(a0s, -1)
    first_start = a0s[np.maximum.accumulate(np.where(first, np.arange(len(o)), 0))]
    nxt = np.where(last, first_start + two_pi, nxt)
    over = ends > nxt + tol / np.maximum(r[multi][o], tol)
    hot = np.unique(grp[over])
    multi = multi[np.isin(inv[multi], hot)]
    if len(multi) == 0:
        return seg, a, b, 0, 0.0
    order = multi[np.argsort(inv[multi], kind="stable")]
    groups = np.split(order, np.nonzero(np.diff(inv[order]))[0] + 1)
    drop: list[int] = []
    new = []  # (node from, node to, bulge, src)
    groups_trimmed, removed = 0, 0.0
    for g in groups:
        idx = arcs[g]
        cc, rr = c[g[0]], float(r[g[0]])
        ccw = seg.bulge[idx] > 0
        n0 = np.where(ccw, a[idx], b[idx])  # every arc as a counter-clockwise interval
        n1 = np.where(ccw, b[idx], a[idx])
        ang0 = np.arctan2(node_xy[n0, 1] - cc[1], node_xy[n0, 0] - cc[0]) % two_pi
        span = np.abs(4 * np.arctan(seg.bulge[idx]))
        nodes = np.unique(np.concatenate([n0, n1]))
        nang = np.arctan2(node_xy[nodes, 1] - cc[1], node_xy[nodes, 0] - cc[0]) % two_pi
        o = np.argsort(nang)
        nodes, nang = nodes[o], nang[o]
        nxt = np.roll(np.arange(len(nodes)), -1)
        piece = (nang[nxt] - nang) % two_pi
        piece[piece == 0] = two_pi
        mid = (nang + piece / 2) % two_pi
        cover = ((mid[:, None] - ang0[None, :]) % two_pi) < span[None, :]   # (pieces, arcs)
        times = cover.sum(axis=1)
        if times.max() <= 1:
            continue
        groups_trimmed += 1
        removed += float(np.sum(np.maximum(times - 1, 0) * piece) * rr)
        for k in np.nonzero(times > 0)[0].tolist():
            owner = idx[int(np.argmax(cover[k]))]
            new.append((nodes[k], nodes[nxt[k]], float(np.tan(piece[k] / 4)), seg.src[owner]))
        drop.extend(idx.tolist())
    if not drop:
        return seg, a, b, 0, 0.0
    keep = np.ones(len(seg), dtype=bool)
    keep[drop] = False
    kept = np.nonzero(keep)[0]
    na = np.array([t[0] for t in new], dtype=a.dtype)
    nb = np.array([t[1] for t in new], dtype=b.dtype)
    extra = Segments(node_xy[na].reshape(-1, 2), node_xy[nb].reshape(-1, 2), np.array([t[2] for t in new]),
                     np.array([t[3] for t in new], dtype=np.int64))
    return (Segments.concat([seg.take(kept), extra]), np.concatenate([a[kept], na]),
            np.concatenate([b[kept], nb]), groups_trimmed, removed)


def _pick(cands: list[int], heading: np.ndarray, seg: Segments, ends: np.ndarray) -> int:
    """At a branch node take the continuation that turns least (cands are end ids 2*i+side)."""
    best, best_dot = cands[0], -2.0
    for c in cands:
        i, side = divmod(c, 2)
        t = tangent_at_start(seg.start[i], seg.end[i], seg.bulge[i]) if side == 0 else \
            -tangent_at_end(seg.start[i], seg.end[i], seg.bulge[i])
        dot = float(np.dot(t, heading))
        if dot > best_dot:
            best, best_dot = c, dot
    return best


def chain(seg: Segments, tol: Tolerances) -> tuple[list[Chain], ChainReport]:
    """Contours from loose segments (mm); duplicates removed, endpoints snapped within ``tol.gap``."""
    rep = ChainReport()
    if len(seg) == 0:
        return [], rep
    a, b, node_xy = snap_nodes(seg, tol.gap)
    moved = np.hypot(*(node_xy[a] - seg.start).T) > 1e-12
    rep.snapped = int(moved.sum() + (np.hypot(*(node_xy[b] - seg.end).T) > 1e-12).sum())
    keep = _remove_exact(seg, a, b)
    rep.exact_duplicates = int(len(seg) - len(keep) - np.count_nonzero(a == b))
    seg, a, b = seg.take(keep), a[keep], b[keep]
    seg, a, b, rep.overlaps, rep.overlap_length = _trim_overlaps(seg, node_xy, a, b, tol.duplicate)
    seg, a, b, n_arc, len_arc = _trim_arc_overlaps(seg, node_xy, a, b, max(tol.duplicate, tol.gap))
    rep.overlaps += n_arc
    rep.overlap_length += len_arc
    # snap geometry onto the nodes so chains close exactly
    seg = Segments(node_xy[a], node_xy[b], seg.bulge, seg.src)
    n = len(seg)
    ends = np.concatenate([a, b])  # end id e: segment e % n, side e // n ... use 2*i+side below
    end_node = np.empty(2 * n, dtype=np.int64)
    end_node[0::2] = a
    end_node[1::2] = b
    order = np.argsort(end_node, kind="stable")
    sorted_nodes = end_node[order]
    starts = np.searchsorted(sorted_nodes, np.arange(len(node_xy)))
    stops = np.searchsorted(sorted_nodes, np.arange(len(node_xy)), side="right")
    degree = stops - starts
    rep.branch_nodes = int(np.count_nonzero(degree > 2))
    used = np.zeros(n, dtype=bool)
    chains: list[Chain] = []
    incident = order.tolist()
    st, sp = starts.tolist(), stops.tolist()
    end_node_l = end_node.tolist()
    del ends

    def walk(first_end: int) -> Chain:
        idx: list[int] = []
        fwd: list[bool] = []
        e = first_end
        start_node = end_node_l[e]
        while True:
            i, side = divmod(e, 2)
            used[i] = True
            idx.append(i)
            fwd.append(side == 0)
            other = e ^ 1
            node = end_node_l[other]
            if node == start_node:
                return _build(seg, idx, fwd, True)
            cands = [c for c in incident[st[node]:sp[node]] if not used[c // 2]]
            if not cands:
                return _build(seg, idx, fwd, False)
            if len(cands) == 1:
                e = cands[0]
            else:
                ii = other // 2
                heading = tangent_at_end(seg.start[ii], seg.end[ii], seg.bulge[ii]) if other % 2 == 1 else \
                    -tangent_at_start(seg.start[ii], seg.end[ii], seg.bulge[ii])
                e = _pick(cands, heading, seg, end_node)

    # open chains first: start at nodes of odd degree
    for node in np.nonzero(degree % 2 == 1)[0].tolist():
        for c in incident[st[node]:sp[node]]:
            if not used[c // 2]:
                chains.append(walk(c))
    for i in range(n):
        if not used[i]:
            chains.append(walk(2 * i))
    return chains, rep


def _build(seg: Segments, idx: list[int], fwd: list[bool], closed: bool) -> Chain:
    ii = np.array(idx, dtype=np.int64)
    f = np.array(fwd, dtype=bool)
    s = np.where(f[:, None], seg.start[ii], seg.end[ii])
    e = np.where(f[:, None], seg.end[ii], seg.start[ii])
    bl = np.where(f, seg.bulge[ii], -seg.bulge[ii])
    return Chain(Segments(s, e, bl, seg.src[ii]), closed)


__all__ = ["Chain", "ChainReport", "chain", "snap_nodes"]
