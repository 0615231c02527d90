"""The per-blob dot measurement as it was before it was batched (cellctl 2026-12, detect.py ``_measure``):
a straightforward reference the batched :func:`cellctl.photogrammetry.dot_measure.measure_blobs` must
reproduce on the same images (one blob at a time, plain numpy / OpenCV on each blob's own window)."""

from __future__ import annotations

import cv2
import numpy as np

from cellctl.photogrammetry.detect import Blob, DotParams, noise_sigma, segment_blobs


def _plane_background(patch: np.ndarray, ring: np.ndarray, noise: float) -> np.ndarray:
    """Robust plane a + b x + c y through ``patch`` at the ``ring`` pixels, evaluated everywhere.

    Starts from the ring's median and keeps only ring pixels within 4 noise sigmas (``noise``, grey
    levels) of the current model, so a neighbouring edge or another surface in part of the ring does
    not tilt the plane.
    """
    ry, rx = np.nonzero(ring)
    vals = patch[ry, rx]
    coef = np.array([float(np.median(vals)), 0.0, 0.0])
    design = np.stack([np.ones(len(vals)), rx, ry], axis=1).astype(float)
    res = vals - coef[0]
    for _ in range(3):
        sel = np.abs(res) < max(4.0 * noise, 1.5)
        if sel.sum() < 12:
            break
        a = design[sel]
        try:
            coef = np.linalg.solve(a.T @ a, a.T @ vals[sel])   # 3x3 normal equations
        except np.linalg.LinAlgError:                         # ring pixels in one line: no plane
            coef = np.linalg.lstsq(a, vals[sel], rcond=None)[0]
        res = vals - design @ coef
    h, w = patch.shape
    return coef[0] + coef[1] * np.arange(w)[None, :] + coef[2] * np.arange(h)[:, None]


def reference_blobs(gray: np.ndarray, mask: np.ndarray | None = None, params: DotParams = DotParams()) -> list[Blob]:
    """Every blob measured one at a time (no size-outlier pass), in label order."""
    img, opened, n, labels, stats, allowed = segment_blobs(gray, mask, params)   # the same blobs as find_blobs
    h, w = img.shape
    noise = noise_sigma(img)
    blobs: list[Blob] = []
    for i in range(1, n):
        x0, y0, bw, bh, area = (int(v) for v in stats[i])
        if area < params.min_area or area > 20 * params.max_area:
            continue
        pad = max(10, (max(bw, bh) + 1) // 2)
        xa, ya, xb, yb = x0 - pad, y0 - pad, x0 + bw + pad, y0 + bh + pad
        if xa < 0 or ya < 0 or xb > w or yb > h:
            continue  # cut by the image border: its centroid would be biased
        comp = labels[ya:yb, xa:xb] == i
        if allowed is not None and not allowed[ya:yb, xa:xb][comp].all():
            continue
        blob = _measure(img[ya:yb, xa:xb].astype(np.float64), comp, labels[ya:yb, xa:xb], noise, params,
                        opened[ya:yb, xa:xb].astype(np.float64))
        if blob is not None:
            blobs.append(Blob(blob.x + xa, blob.y + ya, blob.area, blob.contrast, blob.elongation, blob.fill,
                              blob.accepted, blob.reason))
    return blobs


def _measure(patch: np.ndarray, comp: np.ndarray, labels: np.ndarray, noise: float, params: DotParams,
             rough_bg: np.ndarray | None = None) -> Blob | None:
    """Centroid and shape of the blob ``comp`` in ``patch`` (coordinates relative to the patch).

    The spot is the half-maximum region around the brightest pixel of ``comp`` (above the rough
    top-hat background ``rough_bg``); its local background is fitted on a thin ring just outside the
    spot's full extent, so another surface nearby (a wall, a plate strip) rarely enters it.
    """
    inside = np.where(comp, patch, -np.inf)
    py, px = np.unravel_index(int(np.argmax(inside)), patch.shape)
    base = float(rough_bg[py, px]) if rough_bg is not None else float(np.median(patch[~comp])) if (~comp).any() else 0.0
    level = float(patch[py, px])
    if level <= base:
        return None
    _, lab0 = cv2.connectedComponents((patch > base + 0.5 * (level - base)).astype(np.uint8), connectivity=8)
    spot0 = lab0 == lab0[py, px]
    if spot0[0, :].any() or spot0[-1, :].any() or spot0[:, 0].any() or spot0[:, -1].any():
        # the bright region runs out of the window: part of a larger bright area, not an isolated spot
        return Blob(px, py, float(spot0.sum()), level - base, 1.0, 0.0, False, "not isolated")
    r_half = float(np.sqrt(spot0.sum() / np.pi))
    grow = int(np.ceil(0.6 * r_half + 2.5))
    core = cv2.dilate(spot0.astype(np.uint8), cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * grow + 1,) * 2)).astype(bool)
    outer = cv2.dilate(core.astype(np.uint8), cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (9, 9))).astype(bool)
    ring = outer & ~cv2.dilate(core.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
    others = (labels > 0) & ~comp
    ring &= ~cv2.dilate(others.astype(np.uint8), np.ones((5, 5), np.uint8)).astype(bool)
    if ring.sum() < 12:
        return None
    bg = _plane_background(patch, ring, noise)
    sig = patch - bg
    peak = float(sig[py, px])
    if peak <= 0:
        return None
    # the weighting support comes from the background-subtracted spot itself (symmetric for a
    # symmetric spot), not from the top-hat, which can reach towards a nearby darker surface
    # (only the part connected to the peak: a brighter surface beside the dot - a lit wall - is not the dot)
    _, lit = cv2.connectedComponents((core & (sig > 0.12 * peak)).astype(np.uint8), connectivity=8)
    spot = cv2.dilate((lit == lit[py, px]).astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
    wgt = np.where(spot & core, np.clip(sig, 0.0, None), 0.0)
    total = wgt.sum()
    yy, xx = np.mgrid[0:patch.shape[0], 0:patch.shape[1]]
    cx = float((wgt * xx).sum() / total)
    cy = float((wgt * yy).sum() / total)
    # shape from the half-maximum region around the peak
    _, half_lab = cv2.connectedComponents((sig > 0.5 * peak).astype(np.uint8), connectivity=8)
    half = half_lab == half_lab[py, px]
    if (half & ~core).any():
        return Blob(cx, cy, float(half.sum()), peak, 1.0, 0.0, False, "not isolated")
    ys, xs = np.nonzero(half)
    area = float(len(xs))
    if len(xs) < 3:
        return Blob(cx, cy, area, peak, 1.0, 0.0, False, "too small")
    cov = np.cov(np.stack([xs, ys]).astype(float)) + np.eye(2) / 12.0
    ev = np.linalg.eigvalsh(cov)
    elong = float(np.sqrt(ev[1] / max(ev[0], 1e-9)))
    fill = float(area / (4.0 * np.pi * np.sqrt(max(ev[0] * ev[1], 1e-12))))
    surround = float(np.median(bg[half])) / max(float(patch[py, px]), 1e-9)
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
    return Blob(cx, cy, area, peak, elong, fill, reason == "", reason)
