"""Perspective-correct circle-grid control points by rectification (Datta, Kim & Kanade, 2009).

A tilted circle's image centroid is not the image of its centre, and lens distortion bends it
further; a blob detector's centre is also coarse.  Given a calibration, each view is undistorted
and rectified to the board plane (``cv2.remap`` through the model: rectified pixel -> board
point mm -> image px), where every dot is a circle again.  There each centre is re-located (a
darkness-weighted centroid inside a soft circular window, over a plane background fitted on a
ring around the dot, recentred until it settles) and mapped back through the same model to the
ORIGINAL image: the refined control point, px.  Because the rectification and the mapping back
use the same model, a model error moves the rectified dot and the mapping back by the same
amount: to first order the refined point is the true image of the centre whatever the model's
error.  Recalibrating on the refined points and repeating converges in a few rounds.

Units: board mm, image px (OpenCV convention), rectified images ``ppm`` px per mm.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from cellctl.photogrammetry.camera_model import CameraModel


@dataclass(frozen=True)
class RefineParams:
    """px_per_pitch: rectified px between nearest dot centres (at least 1.5x the view's own);
    max_shift: largest accepted move of a centre, in pitches; rounds: centroid recentring passes."""

    px_per_pitch: float = 24.0
    max_shift: float = 0.15
    rounds: int = 4


def nearest_spacing(obj: np.ndarray) -> float:
    """Median nearest-neighbour distance (mm) of the board points (N, 3)."""
    p = np.asarray(obj, float)[:, :2]
    d = np.linalg.norm(p[:, None, :] - p[None, :, :], axis=2)
    np.fill_diagonal(d, np.inf)
    return float(np.median(d.min(axis=1)))


def _image_pitch(img: np.ndarray, obj: np.ndarray) -> float:
    p, q = np.asarray(img, float), np.asarray(obj, float)[:, :2]
    d = np.linalg.norm(q[:, None, :] - q[None, :, :], axis=2)
    np.fill_diagonal(d, np.inf)
    nn = d.argmin(axis=1)
    return float(np.max(np.linalg.norm(p - p[nn], axis=1)))


def rectify(gray: np.ndarray, cam: CameraModel, rvec, tvec, lo: np.ndarray, shape: tuple[int, int],
            ppm: float) -> np.ndarray:
    """The board-plane image (float32, ``shape`` (h, w)): pixel (c, r) shows board point lo + (c, r) / ppm mm."""
    h, w = shape
    cc, rr = np.meshgrid(lo[0] + np.arange(w) / ppm, lo[1] + np.arange(h) / ppm)
    R = cv2.Rodrigues(np.asarray(rvec, float).reshape(3, 1))[0]
    t = np.asarray(tvec, float).ravel()
    cam_pt = [R[i, 0] * cc + R[i, 1] * rr + t[i] for i in range(3)]     # board z = 0
    xn, yn = cam_pt[0] / cam_pt[2], cam_pt[1] / cam_pt[2]
    k1, k2, p1, p2, k3 = cam.dist
    r2 = xn * xn + yn * yn
    radial = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
    xd = xn * radial + 2 * p1 * xn * yn + p2 * (r2 + 2 * xn * xn)
    yd = yn * radial + p1 * (r2 + 2 * yn * yn) + 2 * p2 * xn * yn
    K = cam.K
    mx = (K[0, 0] * xd + K[0, 1] * yd + K[0, 2]).astype(np.float32)
    my = (K[1, 1] * yd + K[1, 2]).astype(np.float32)
    return cv2.remap(gray.astype(np.float32), mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)


def _patches(img: np.ndarray, centres: np.ndarray, half: int) -> tuple[np.ndarray, np.ndarray]:
    """Square patches (N, 2h+1, 2h+1) around the integer-rounded ``centres`` and their top-left corners."""
    base = np.round(centres).astype(int) - half
    pad = np.pad(img, half + 2, mode="edge")
    idx = np.arange(2 * half + 1)
    rows = base[:, 1, None] + half + 2 + idx[None, :]
    cols = base[:, 0, None] + half + 2 + idx[None, :]
    rows = np.clip(rows, 0, pad.shape[0] - 1)
    cols = np.clip(cols, 0, pad.shape[1] - 1)
    return pad[rows[:, :, None], cols[:, None, :]], base


def _dot_radii(rect: np.ndarray, guess: np.ndarray, pitch_px: float) -> np.ndarray:
    """Radius px of the dark blob at each ``guess`` (area of its connected component, locally thresholded)."""
    img = cv2.normalize(rect, None, 0, 255, cv2.NORM_MINMAX).astype(np.uint8)
    block = int(2 * pitch_px) | 1
    dark = cv2.adaptiveThreshold(img, 1, cv2.ADAPTIVE_THRESH_MEAN_C, cv2.THRESH_BINARY_INV, block, 0)
    _, labels, stats, _ = cv2.connectedComponentsWithStats(dark, connectivity=8)
    g = np.clip(np.round(guess).astype(int), 0, [img.shape[1] - 1, img.shape[0] - 1])
    lab = labels[g[:, 1], g[:, 0]]
    area = np.where(lab > 0, stats[lab, cv2.CC_STAT_AREA], 0).astype(float)
    r = np.sqrt(area / np.pi)
    med = float(np.median(r[r > 0])) if np.any(r > 0) else 0.25 * pitch_px
    bad = (r <= 0) | (r > 0.7 * pitch_px)                        # merged with a neighbour or the margin
    r[bad] = med
    return r


def dot_centres(rect: np.ndarray, guess: np.ndarray, pitch_px: float, rounds: int = 4) -> tuple[np.ndarray, np.ndarray]:
    """Centres (N, 2) px of the dark dots of the rectified image near ``guess`` (N, 2), and their radii px.

    Each dot's radius comes from its dark area (its connected component, locally thresholded);
    its window is the radius plus 40 % of the clear gap to the nearest neighbour's ink, the
    background a least-squares plane on the ring out to 80 % of that gap.  The centre is the darkness-weighted
    centroid within the window (soft edge, so the window moves continuously), recentred ``rounds`` times.
    """
    radius = _dot_radii(rect, guess, pitch_px)
    d = np.linalg.norm(guess[:, None, :] - guess[None, :, :], axis=2) - radius[None, :]
    np.fill_diagonal(d, np.inf)
    gap = np.maximum(d.min(axis=1) - radius, 2.0)               # clear paper to the nearest neighbour's ink
    win = radius + 0.4 * gap
    ring = radius + 0.8 * gap
    half = int(np.ceil(ring.max())) + 2
    patch, base = _patches(rect, guess, half)
    yy, xx = np.mgrid[0:2 * half + 1, 0:2 * half + 1].astype(np.float64)
    local = guess - base
    c = local.copy()
    bflat = np.stack([np.ones_like(xx), xx - half, yy - half]).reshape(3, -1)   # plane background terms
    pflat = patch.reshape(len(guess), -1)
    n = len(guess)
    for _ in range(rounds):
        r = np.hypot(xx[None] - c[:, 0, None, None], yy[None] - c[:, 1, None, None])
        m = ((r > win[:, None, None] + 0.5) & (r < ring[:, None, None])).astype(np.float64)
        mf = m.reshape(n, -1)
        ata = (mf[:, None, :] * bflat[None]) @ bflat.T
        atb = (mf * pflat) @ bflat.T
        coef = np.linalg.solve(ata + 1e-9 * np.eye(3), atb[:, :, None])[:, :, 0]
        bg = (coef @ bflat).reshape(patch.shape)
        w = np.clip(win[:, None, None] + 0.5 - r, 0.0, 1.0) * (bg - patch)
        s = w.sum(axis=(1, 2))
        with np.errstate(invalid="ignore", divide="ignore"):
            c = np.stack([np.sum(w * xx, axis=(1, 2)) / s, np.sum(w * yy, axis=(1, 2)) / s], axis=1)
        c[s <= 0] = np.nan
    return c + base, radius


def refine_view(gray: np.ndarray, cam: CameraModel, rvec, tvec, obj: np.ndarray, img: np.ndarray,
                params: RefineParams = RefineParams()) -> tuple[np.ndarray, np.ndarray]:
    """Refined image points (N, 2) px of board points ``obj`` (N, 3) mm in one view, and a mask of the refined ones.

    ``img`` are the current image points (kept where a centre cannot be refined: off the image,
    or moved by more than ``params.max_shift`` pitches).
    """
    pitch_mm = nearest_spacing(obj)
    ppm = max(params.px_per_pitch, 1.5 * _image_pitch(img, obj)) / pitch_mm
    xy = np.asarray(obj, float)[:, :2]
    lo = xy.min(axis=0) - pitch_mm
    size = np.ceil((xy.max(axis=0) + pitch_mm - lo) * ppm).astype(int) + 1
    rect = rectify(gray, cam, rvec, tvec, lo, (int(size[1]), int(size[0])), ppm)
    guess = (xy - lo) * ppm
    found, _ = dot_centres(rect, guess, pitch_mm * ppm, params.rounds)
    shift = np.linalg.norm(found - guess, axis=1)
    ok = np.isfinite(shift) & (shift < params.max_shift * pitch_mm * ppm)
    board = np.c_[lo + found / ppm, np.zeros(len(found))]
    uv = np.asarray(img, float).copy()
    if ok.any():
        uv[ok] = cam.project(board[ok], rvec, tvec)
    h, w = gray.shape[:2]
    inside = (uv[:, 0] >= 0) & (uv[:, 1] >= 0) & (uv[:, 0] <= w - 1) & (uv[:, 1] <= h - 1)
    ok &= inside
    uv[~ok] = np.asarray(img, float)[~ok]
    return uv, ok


def blob_areas(gray: np.ndarray, img: np.ndarray, pitch_px: float) -> np.ndarray:
    """Dark area px^2 of the blob at each image point (N, 2) of a circle grid (locally thresholded)."""
    g = cv2.normalize(np.asarray(gray, np.float32), None, 0, 255, cv2.NORM_MINMAX).astype(np.uint8)
    block = int(max(2 * pitch_px, 3)) | 1
    dark = cv2.adaptiveThreshold(g, 1, cv2.ADAPTIVE_THRESH_MEAN_C, cv2.THRESH_BINARY_INV, block, 0)
    _, labels, stats, _ = cv2.connectedComponentsWithStats(dark, connectivity=8)
    p = np.clip(np.round(img).astype(int), 0, [g.shape[1] - 1, g.shape[0] - 1])
    lab = labels[p[:, 1], p[:, 0]]
    return np.where(lab > 0, stats[lab, cv2.CC_STAT_AREA], 0).astype(float)


def grid_symmetries(rows: int, cols: int) -> list[np.ndarray]:
    """Index permutations of a symmetric rows x cols grid (row-major) that map the lattice onto itself."""
    idx = np.arange(rows * cols).reshape(rows, cols)
    out = [idx, idx[::-1, ::-1], idx[::-1, :], idx[:, ::-1]]
    if rows == cols:
        out += [idx.T, idx.T[::-1, ::-1], idx.T[::-1, :], idx.T[:, ::-1]]
    return [o.ravel() for o in out]


def canonical_labelling(grays: list[np.ndarray], imgs: list[np.ndarray], rows: int, cols: int) -> list[np.ndarray] | None:
    """The views' points of a symmetric circle grid relabelled so that one physical dot has one index in every view.

    Needs one marked dot (larger than the rest, as the ROS-Industrial boards have): each view is
    relabelled by the lattice symmetry that puts it where the first view has it and keeps the
    first view's handedness.  None when no unique marked dot is seen in every view.
    """
    pitch = [float(np.median(np.linalg.norm(np.diff(p.reshape(rows, cols, 2), axis=1), axis=2))) for p in imgs]
    marks = []
    for g, p, s in zip(grays, imgs, pitch):
        area = blob_areas(g, p, s)
        med = float(np.median(area))
        big = np.flatnonzero(area > 2.0 * med)
        if med <= 0 or len(big) != 1:
            return None
        marks.append(int(big[0]))

    def hand(p: np.ndarray) -> float:
        a, b = p[1] - p[0], p[cols] - p[0]
        return float(np.sign(a[0] * b[1] - a[1] * b[0]))

    ref_mark, ref_hand = marks[0], hand(imgs[0])
    out = []
    for p, m in zip(imgs, marks):
        for perm in grid_symmetries(rows, cols):
            q = p[perm]
            if perm[ref_mark] == m and hand(q) == ref_hand:
                out.append(q)
                break
        else:
            return None
    return out
