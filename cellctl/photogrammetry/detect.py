"""Target detection: ArUco coded targets by id, and projected dots with sub-pixel centroids.

All image coordinates are px with OpenCV's convention (the centre of the top-left pixel is
(0, 0)).  Dots are bright blobs on a darker, smoothly varying background: they are segmented on
a white top-hat, filtered by size, shape and contrast, and located by the intensity-weighted
centroid of the background-subtracted image (the local background is a least-squares plane
fitted to a ring around the blob), which is unbiased for a symmetric spot on a linear background.
"""

from __future__ import annotations

import typing
import logging
from dataclasses import dataclass

import cv2
import numpy as np

from cellctl.errors import CaptureError
from cellctl.photogrammetry.marker_edges import refine_quad
from cellctl.photogrammetry.plate import BasePlate

if typing.TYPE_CHECKING:
    from cellctl.photogrammetry.camera_model import CameraModel

log = logging.getLogger(__name__)


def as_gray(image: np.ndarray) -> np.ndarray:
    """A single-channel view of ``image`` (BGR/BGRA converted, 16-bit kept)."""
    if image.ndim == 2:
        return image
    if image.ndim == 3 and image.shape[2] in (3, 4):
        code = cv2.COLOR_BGR2GRAY if image.shape[2] == 3 else cv2.COLOR_BGRA2GRAY
        return cv2.cvtColor(image, code)
    raise CaptureError(f"not an image: array of shape {image.shape}")


def _aruco_dictionary(name: str) -> cv2.aruco.Dictionary:
    try:
        return cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, name))
    except AttributeError as err:
        raise CaptureError(f"unknown ArUco dictionary {name!r}") from err


def marker_detector(dictionary: str) -> cv2.aruco.ArucoDetector:
    """An ArUco detector for ``dictionary`` with sub-pixel corner refinement."""
    params = cv2.aruco.DetectorParameters()
    params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
    params.cornerRefinementWinSize = 4
    params.cornerRefinementMaxIterations = 60
    params.cornerRefinementMinAccuracy = 0.005
    return cv2.aruco.ArucoDetector(_aruco_dictionary(dictionary), params)


def _marker_bits(dictionary: str) -> int:
    """Cells across a marker of ``dictionary`` including its one-cell black border."""
    return int(dictionary.split("_")[1].split("X")[0]) + 2


def detect_markers(gray: np.ndarray, plate: BasePlate, refine: bool = True,
                   camera: CameraModel | None = None) -> dict[int, np.ndarray]:
    """Coded targets of ``plate`` found in ``gray``: id -> (4, 2) corners px (ArUco order).

    Corners are refined from the markers' outer edges (:mod:`cellctl.photogrammetry.marker_edges`)
    unless ``refine`` is False; a marker whose edges cannot be measured (partly covered, tiny) is
    then dropped rather than given biased corners; with the ``camera`` known, the edges are fitted in
    the undistorted image (straight there).  Ids not on the plate and ids seen more than once (ambiguous) are dropped.
    """
    img = as_gray(gray)
    if img.dtype != np.uint8:
        img = cv2.normalize(img, None, 0, 255, cv2.NORM_MINMAX).astype(np.uint8)
    corners, ids, _ = marker_detector(plate.dictionary).detectMarkers(img)
    found: dict[int, np.ndarray] = {}
    seen: set[int] = set()
    if ids is None:
        return found
    for quad, mid in zip(corners, ids.ravel()):
        m = int(mid)
        if m not in plate.markers:
            continue
        if m in seen:
            found.pop(m, None)
            log.debug("marker %d seen twice; dropped as ambiguous", m)
            continue
        seen.add(m)
        found[m] = quad.reshape(4, 2).astype(np.float64)
    if refine and found:
        fimg = img.astype(np.float32)
        bits = _marker_bits(plate.dictionary)
        refined = {}
        for m, q in found.items():
            once = refine_quad(fimg, q, bits, camera)
            twice = refine_quad(fimg, once, bits, camera) if once is not None else None
            if twice is None:
                log.debug("marker %d dropped: its edges cannot be measured (occluded, too small)", m)
                continue
            refined[m] = twice
        found = refined
    return found


def require_markers(frame: str, found: dict[int, np.ndarray], minimum: int = 4) -> dict[int, np.ndarray]:
    """``found`` unchanged if it holds at least ``minimum`` markers, else CaptureError naming ``frame``."""
    if len(found) < minimum:
        what = "no coded targets" if not found else f"only {len(found)} coded target(s) ({sorted(found)})"
        raise CaptureError(f"{frame}: {what} of the base plate visible (need {minimum})")
    return found


def markers_mask(shape: tuple[int, ...], markers: dict[int, np.ndarray], grow: float = 1.7) -> np.ndarray:
    """uint8 mask (255 = search here) excluding every marker quad scaled by ``grow`` about its centre.

    Use it as ``detect_dots(gray, mask)`` so the white bits of coded targets are not taken for dots.
    """
    mask = np.full(shape[:2], 255, np.uint8)
    for quad in markers.values():
        c = quad.mean(axis=0)
        poly = np.round((quad - c) * grow + c).astype(np.int32)
        cv2.fillConvexPoly(mask, poly, 0)
    return mask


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


@dataclass(frozen=True)
class Blob:
    """One bright blob: centroid px, area px^2, contrast grey levels, elongation, fill, and the verdict."""

    x: float
    y: float
    area: float
    contrast: float
    elongation: float
    fill: float
    accepted: bool
    reason: str = ""


def noise_sigma(img: np.ndarray) -> float:
    """Robust estimate of the pixel noise, grey levels (MAD of horizontal neighbour differences)."""
    sub = img[::3].astype(np.float32)
    diff = np.abs(sub[:, 1:] - sub[:, :-1])
    return float(1.4826 * np.median(diff) / np.sqrt(2.0))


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


def find_blobs(gray: np.ndarray, mask: np.ndarray | None = None, params: DotParams = DotParams()) -> list[Blob]:
    """Every bright blob with its measurements and whether it passes ``params`` as a dot."""
    raw = as_gray(gray)
    img = raw.astype(np.float32)
    h, w = img.shape
    # segmentation only: 8-bit frames stay 8-bit here (several times faster), others float
    seg = raw if raw.dtype == np.uint8 else img
    smooth = cv2.GaussianBlur(seg, (0, 0), 1.0)
    k = int(params.background_px) | 1
    opened = cv2.morphologyEx(smooth, cv2.MORPH_OPEN, cv2.getStructuringElement(cv2.MORPH_RECT, (k, k)))
    tophat = cv2.subtract(smooth, opened)
    thr = params.threshold if params.threshold is not None else 0.5 * params.min_contrast
    binary = (tophat > thr).astype(np.uint8)
    allowed = None
    if mask is not None:
        allowed = np.asarray(mask).astype(bool)
        if allowed.shape != (h, w):
            raise CaptureError(f"dot mask shape {allowed.shape} does not match image {(h, w)}")
    n, labels, stats, _ = cv2.connectedComponentsWithStats(binary, connectivity=8)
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
    return _reject_odd_sizes(blobs, params)


def _reject_odd_sizes(blobs: list[Blob], params: DotParams) -> list[Blob]:
    """Mark accepted blobs whose area is far from the frame's typical dot area (needs 5 dots to judge)."""
    areas = np.array([b.area for b in blobs if b.accepted])
    if len(areas) < 5:
        return blobs
    med = float(np.median(areas))
    out = []
    for b in blobs:
        if b.accepted and not (med / params.size_spread <= b.area <= med * params.size_spread_up):
            b = Blob(b.x, b.y, b.area, b.contrast, b.elongation, b.fill, False, "size unlike the other dots")
        out.append(b)
    return out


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


def detect_dots(gray: np.ndarray, mask: np.ndarray | None = None, params: DotParams = DotParams()) -> np.ndarray:
    """Sub-pixel centroids (N, 2) px of the projected dots in ``gray`` (only where ``mask`` is non-zero)."""
    pts = [(b.x, b.y) for b in find_blobs(gray, mask, params) if b.accepted]
    return np.asarray(pts, dtype=np.float64).reshape(-1, 2)
