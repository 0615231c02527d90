"""Sub-pixel centroids and shapes of many bright blobs at once (the dot measurement of :mod:`detect`).

Each blob is measured in its own window (its bounding box plus a margin) exactly as one would one
at a time — peak, half-maximum spot, a ring just outside it for a robust local background plane,
the background-subtracted intensity-weighted centroid, the half-maximum region's shape — but all
windows of a similar size are stacked into one tall mosaic (cells separated by empty rows), so the
OpenCV morphology and connected components run once per batch and the per-blob arithmetic runs
as numpy reductions over the stack.  Image coordinates px (centre of the top-left pixel (0, 0)).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np


@dataclass(frozen=True)
class DotParams:
    """Dot acceptance limits.

    min_area, max_area: blob area px^2 at the segmentation threshold; max_elongation: ratio of the
    principal axes; min_fill: area / area of the moment-equivalent ellipse (1 for an ellipse, ~0.5 for
    rings and crosses, 0.83 for triangles), relaxed by 0.5/sqrt(area) for small spots; min_contrast: peak above the local background, grey levels; threshold:
    segmentation level on the top-hat, grey levels (None: half of min_contrast); background_px: width
    of the top-hat structuring element, px (must exceed the largest dot diameter); min_surround: least
    ratio of the local background to the spot's peak level — a projected dot adds light to a lit
    surface (ratio = ambient / (ambient + projector), about 0.6 in the cell), whereas the white bits of a
    printed target sit in black ink (ratio about 0.1); size_spread, size_spread_up: a dot whose half-maximum
    area is below the frame's median dot area / size_spread (foreshortening shrinks dots a lot) or
    above median * size_spread_up (nearness enlarges them little) is rejected.  Shape figures (area px^2,
    elongation, fill) are measured on the half-maximum region of the background-subtracted spot.
    max_skew: largest skewness (third standardised moment) of the centroid's weights along either
    principal axis, relaxed by 0.5/sqrt(area) for small spots — an ellipse, however foreshortened, is centrally symmetric (skew 0; whole dots
    in the synthetic cell: median 0.016, 99 % below 0.09), whereas a dot partly hidden by a nearer
    surface or falling across a printed dark line is cut by an edge (0.24 for a half disc) and its
    centroid is biased towards the part that is lit.
    """

    min_area: float = 6.0
    max_area: float = 2500.0
    max_elongation: float = 4.5
    min_fill: float = 0.88
    min_contrast: float = 20.0
    threshold: float | None = None
    background_px: int = 31
    min_surround: float = 0.3
    size_spread: float = 5.0
    size_spread_up: float = 2.5
    max_skew: float = 0.1


@dataclass(frozen=True)
class Blob:
    """One bright blob: centroid px, area px^2, contrast grey levels, elongation, fill, the verdict, skew."""

    x: float
    y: float
    area: float
    contrast: float
    elongation: float
    fill: float
    accepted: bool
    reason: str = ""
    skew: float = 0.0


#: most window pixels measured in one stack (bounds a batch's memory: ~100 bytes a pixel; 512 dots' windows)
CHUNK_PIXELS = 512 * 32 * 32


def _ellipse(d: int) -> np.ndarray:
    return cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (d, d))


def _mosaic_op(mask: np.ndarray, op) -> np.ndarray:
    """``op`` (uint8 image -> image) applied to every cell of ``mask`` (n, S, S) bool at once.

    The cells are stacked into one tall image with empty rows between them, wider than any
    dilation used here reaches (a cell's half-maximum spot grows by at most 0.34 S + 3.5 px), so
    no cell's result touches another's; results are cut back to the cells."""
    n, s, _ = mask.shape
    gap = int(np.ceil(0.34 * s + 4.5)) + 4
    tall = np.zeros((n, s + gap, s), np.uint8)
    tall[:, :s] = mask
    res = op(tall.reshape(-1, s))
    return res.reshape(n, s + gap, s)[:, :s]


def _dilate(mask: np.ndarray, kernel: np.ndarray) -> np.ndarray:
    """Binary dilation (n, S, S) of every cell of ``mask`` by ``kernel``, each cell cut at its own edges."""
    return _mosaic_op(mask, lambda im: cv2.dilate(im, kernel)).astype(bool)


def _component_at(mask: np.ndarray, flat_peak: np.ndarray) -> np.ndarray:
    """The 8-connected component of ``mask`` (n, S, S) bool holding each cell's pixel ``flat_peak``."""
    n, s, _ = mask.shape
    lab = _mosaic_op(mask, lambda im: cv2.connectedComponents(im, connectivity=8, ltype=cv2.CV_32S)[1])
    lab = lab.reshape(n, s * s)
    at = lab[np.arange(n), flat_peak]
    return ((lab == at[:, None]) & (at[:, None] > 0)).reshape(n, s, s)


class _Sparse:
    """The pixels of a mask (n, S, S) as flat arrays: cell index, column x, row y (px)."""

    def __init__(self, mask: np.ndarray) -> None:
        n, s, _ = mask.shape
        self.n = n
        self.cell, pos = np.nonzero(mask.reshape(n, -1))
        self.pos = pos
        yy, xx = np.divmod(pos, s)
        self.x, self.y = xx.astype(np.float64), yy.astype(np.float64)

    def take(self, arr: np.ndarray) -> np.ndarray:
        """Values of ``arr`` (n, S, S) at the pixels."""
        return arr.reshape(self.n, -1)[self.cell, self.pos]

    def sum(self, weights: np.ndarray | None = None) -> np.ndarray:
        """Per-cell sums (n,) of ``weights`` over the pixels (their count without weights)."""
        return np.bincount(self.cell, weights=weights, minlength=self.n).astype(np.float64)

    def median(self, values: np.ndarray, keep: np.ndarray | None = None) -> np.ndarray:
        """Per-cell median (n,) of ``values`` at the pixels (those in ``keep``); nan for an empty cell."""
        cell = self.cell if keep is None else self.cell[keep]
        v = values if keep is None else values[keep]
        order = np.lexsort((v, cell))
        v = v[order]
        k = np.bincount(cell, minlength=self.n)
        start = np.concatenate([[0], np.cumsum(k)[:-1]])
        lo = np.clip(start + (k - 1) // 2, 0, max(len(v) - 1, 0))
        hi = np.clip(start + k // 2, 0, max(len(v) - 1, 0))
        if not len(v):
            return np.full(self.n, np.nan)
        return np.where(k > 0, 0.5 * (v[lo] + v[hi]), np.nan)


def _plane_backgrounds(patch: np.ndarray, ring: np.ndarray, noise: float) -> np.ndarray:
    """Robust planes a + b x + c y (n, 3) (x column, y row, px) through each cell of ``patch`` at its ``ring`` pixels.

    Starts from the ring's median and keeps only ring pixels within 4 noise sigmas (``noise``, grey
    levels) of the current model (three rounds), so a neighbouring edge or another surface in part
    of the ring does not tilt the plane; a cell with fewer than 12 such pixels keeps its last plane.
    """
    px = _Sparse(ring)
    v = px.take(patch)
    n = px.n
    coef = np.zeros((n, 3))
    coef[:, 0] = px.median(v)
    active = np.ones(n, bool)
    tol = max(4.0 * noise, 1.5)
    for _ in range(3):
        c = coef[px.cell]
        res = v - (c[:, 0] + c[:, 1] * px.x + c[:, 2] * px.y)
        sel = (np.abs(res) < tol).astype(np.float64)
        active &= px.sum(sel) >= 12
        if not active.any():
            break
        sx, sy, sv = sel * px.x, sel * px.y, sel * v
        m = np.stack([px.sum(t) for t in (sel, sx, sy, sx * px.x, sx * px.y, sy * px.y, sv, sv * px.x, sv * px.y)], axis=1)
        idx = np.nonzero(active)[0]
        ata = m[idx][:, [0, 1, 2, 1, 3, 4, 2, 4, 5]].reshape(-1, 3, 3)
        atb = m[idx, 6:9]
        try:
            coef[idx] = np.linalg.solve(ata, atb[..., None])[..., 0]      # 3x3 normal equations
        except np.linalg.LinAlgError:                                     # some ring lies in one line
            for j, k in enumerate(idx):
                try:
                    coef[k] = np.linalg.solve(ata[j], atb[j])
                except np.linalg.LinAlgError:
                    coef[k] = np.linalg.lstsq(ata[j], atb[j], rcond=None)[0]
    return coef


def _cells(arr: np.ndarray, ya: np.ndarray, xa: np.ndarray, s: int) -> np.ndarray:
    """Windows (n, s, s) of ``arr`` with top-left corners (ya, xa) (clipped at the image edge)."""
    h, w = arr.shape
    rows = np.clip(ya[:, None] + np.arange(s)[None], 0, h - 1)
    cols = np.clip(xa[:, None] + np.arange(s)[None], 0, w - 1)
    return arr[rows[:, :, None], cols[:, None, :]]


def measure_blobs(img: np.ndarray, rough_bg: np.ndarray, labels: np.ndarray, ids: np.ndarray, windows: np.ndarray,
                  noise: float, params: DotParams) -> list[Blob | None]:
    """Measure the components ``ids`` of ``labels`` (h, w) int32 in ``img`` (h, w) float32 grey levels.

    ``windows`` (n, 4) int: each blob's window (xa, ya, width, height) px inside the image;
    ``rough_bg``: the top-hat's background (the morphological opening) at every pixel.  Returns per
    blob a :class:`Blob` (image coordinates) or None where no spot can be measured.
    """
    out: list[Blob | None] = [None] * len(ids)
    size = np.maximum(windows[:, 2], windows[:, 3])
    bucket = 16 * np.ceil(size / 16).astype(int)
    for s in np.unique(bucket):
        sel = np.nonzero(bucket == s)[0]
        chunk = max(1, CHUNK_PIXELS // int(s) ** 2)
        for k in range(0, len(sel), chunk):
            part = sel[k:k + chunk]
            for j, blob in zip(part, _measure_cells(img, rough_bg, labels, ids[part], windows[part], int(s), noise, params)):
                out[j] = blob
    return out


def _measure_cells(img: np.ndarray, rough_bg: np.ndarray, labels: np.ndarray, ids: np.ndarray, win: np.ndarray,
                   s: int, noise: float, params: DotParams) -> list[Blob | None]:
    """:func:`measure_blobs` for blobs whose windows fit in ``s`` x ``s`` px."""
    n = len(ids)
    xa, ya, ww, wh = win[:, 0], win[:, 1], win[:, 2], win[:, 3]
    yy, xx = np.mgrid[0:s, 0:s]
    valid = (yy[None] < wh[:, None, None]) & (xx[None] < ww[:, None, None])
    patch = np.where(valid, _cells(img, ya, xa, s).astype(np.float64), 0.0)
    lab = np.where(valid, _cells(labels, ya, xa, s), 0)
    comp = lab == ids[:, None, None]
    rows = np.arange(n)
    flat = np.argmax(np.where(comp, patch, -np.inf).reshape(n, -1), axis=1)
    py, px = np.divmod(flat, s)
    base = _cells(rough_bg, ya, xa, s).reshape(n, -1)[rows, flat].astype(np.float64)
    level = patch.reshape(n, -1)[rows, flat]
    ok = level > base
    # the half-maximum spot around the peak must lie inside its window, else it is part of a larger bright area
    spot0 = _component_at(valid & (patch > (base + 0.5 * (level - base))[:, None, None]) & ok[:, None, None], flat)
    edge = valid & ((yy == 0) | (xx == 0) | (yy == wh[:, None, None] - 1) | (xx == ww[:, None, None] - 1))
    n0 = spot0.reshape(n, -1).sum(axis=1)
    cut = (spot0 & edge).reshape(n, -1).any(axis=1) & ok
    grow = np.ceil(0.6 * np.sqrt(n0 / np.pi) + 2.5).astype(int)
    core = np.zeros_like(spot0)
    live = ok & ~cut
    for g in np.unique(grow[live]):
        idx = np.nonzero(live & (grow == g))[0]
        core[idx] = _dilate(spot0[idx], _ellipse(2 * int(g) + 1))
    core &= valid
    ring = valid & _dilate(core, _ellipse(9)) & ~_dilate(core, np.ones((3, 3), np.uint8))
    ring &= ~_dilate((lab > 0) & ~comp, np.ones((5, 5), np.uint8))   # not next to another blob
    live &= ring.reshape(n, -1).sum(axis=1) >= 12
    coef = np.zeros((n, 3))
    li = np.nonzero(live)[0]
    if len(li):
        coef[li] = _plane_backgrounds(patch[li], ring[li], noise)
    bg = coef[:, 0, None, None] + coef[:, 1, None, None] * xx[None] + coef[:, 2, None, None] * yy[None]
    sig = patch - bg
    peak = sig.reshape(n, -1)[rows, flat]
    live &= peak > 0
    lv = live[:, None, None]
    # the weighting support: the lit part of the background-subtracted spot connected to the peak
    lit = _component_at(lv & core & (sig > 0.12 * peak[:, None, None]), flat)
    sp = _Sparse(_dilate(lit, np.ones((3, 3), np.uint8)) & core)
    wgt = np.clip(sp.take(sig), 0.0, None)
    total = sp.sum(wgt)
    safe = np.where(total > 0, total, 1.0)
    cx, cy = sp.sum(wgt * sp.x) / safe, sp.sum(wgt * sp.y) / safe
    wx, wy = sp.x - cx[sp.cell], sp.y - cy[sp.cell]
    wxx, wyy, wxy = sp.sum(wgt * wx * wx) / safe, sp.sum(wgt * wy * wy) / safe, sp.sum(wgt * wx * wy) / safe
    wev, wvec = np.linalg.eigh(np.stack([wxx, wxy, wxy, wyy], axis=1).reshape(n, 2, 2))
    skew = np.zeros(n)
    for k in range(2):                      # third moment of the weights along each principal axis
        u = wvec[sp.cell, 0, k] * wx + wvec[sp.cell, 1, k] * wy
        u2 = u * u
        m2, m3 = sp.sum(wgt * u2) / safe, sp.sum(wgt * u2 * u) / safe
        skew = np.maximum(skew, np.abs(m3) / np.maximum(m2, 1e-12) ** 1.5)
    # shape from the half-maximum region around the peak
    half = _component_at(lv & valid & (sig > 0.5 * peak[:, None, None]), flat)
    spill = (half & ~core).reshape(n, -1).any(axis=1)
    hp = _Sparse(half)
    area = hp.sum()
    a1 = np.maximum(area, 1.0)
    dx = hp.x - (hp.sum(hp.x) / a1)[hp.cell]
    dy = hp.y - (hp.sum(hp.y) / a1)[hp.cell]
    am1 = np.maximum(area - 1.0, 1.0)
    sxx, syy, sxy = hp.sum(dx * dx) / am1 + 1 / 12.0, hp.sum(dy * dy) / am1 + 1 / 12.0, hp.sum(dx * dy) / am1
    ev = np.linalg.eigvalsh(np.stack([sxx, sxy, sxy, syy], axis=1).reshape(n, 2, 2))
    elong = np.sqrt(ev[:, 1] / np.maximum(ev[:, 0], 1e-9))
    fill = area / (4.0 * np.pi * np.sqrt(np.maximum(ev[:, 0] * ev[:, 1], 1e-12)))
    surround = hp.median(hp.take(bg)) / np.maximum(level, 1e-9)
    out: list[Blob | None] = []
    for i in range(n):
        if not ok[i]:
            out.append(None)
        elif cut[i]:
            out.append(Blob(float(px[i] + xa[i]), float(py[i] + ya[i]), float(n0[i]), float(level[i] - base[i]),
                            1.0, 0.0, False, "not isolated"))
        elif not live[i]:
            out.append(None)
        else:
            x, y = float(cx[i] + xa[i]), float(cy[i] + ya[i])
            if spill[i]:
                out.append(Blob(x, y, float(area[i]), float(peak[i]), 1.0, 0.0, False, "not isolated"))
            elif area[i] < 3:
                out.append(Blob(x, y, float(area[i]), float(peak[i]), 1.0, 0.0, False, "too small"))
            else:
                out.append(_verdict(x, y, float(area[i]), float(peak[i]), float(elong[i]), float(fill[i]),
                                    float(surround[i]), float(skew[i]), params))
    return out


def _verdict(x: float, y: float, area: float, peak: float, elong: float, fill: float, surround: float, skew: float,
             params: DotParams) -> Blob:
    """The blob with its acceptance verdict (first failed test named)."""
    reason = ""
    if peak < params.min_contrast:
        reason = "low contrast"
    elif surround < params.min_surround:
        reason = "dark surround (printed, not projected)"
    elif area < params.min_area / 2 or area > params.max_area:
        reason = "size"
    elif elong > params.max_elongation:
        reason = "elongated"
    elif fill < params.min_fill - 0.5 / np.sqrt(area):  # pixelisation spreads the fill of small spots
        reason = "not a filled ellipse"
    elif skew > params.max_skew + 0.5 / np.sqrt(area):  # small or steeply foreshortened spots are less even
        reason = "not a whole ellipse (partly hidden?)"
    return Blob(x, y, area, peak, elong, fill, reason == "", reason, skew)
