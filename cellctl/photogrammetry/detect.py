"""Target detection: ArUco coded targets by id, and projected dots with sub-pixel centroids.

All image coordinates are px with OpenCV's convention (the centre of the top-left pixel is
(0, 0)).  Dots are bright blobs on a darker, smoothly varying background: they are segmented on
a white top-hat, filtered by size, shape and contrast, and located by the intensity-weighted
centroid of the background-subtracted image (the local background is a least-squares plane
fitted to a ring around the blob), which is unbiased for a symmetric spot on a linear background.
Spots that are not centrally symmetric (cut by a printed line or a nearer surface) are rejected.
All blobs of a frame are measured together (:mod:`cellctl.photogrammetry.dot_measure`).
"""

from __future__ import annotations

import typing
import logging

import cv2
import numpy as np

from cellctl.errors import CaptureError
from cellctl.photogrammetry.dot_measure import Blob, DotParams, measure_blobs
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


def noise_sigma(img: np.ndarray) -> float:
    """Robust estimate of the pixel noise, grey levels (MAD of horizontal neighbour differences)."""
    sub = img[::3].astype(np.float32)
    diff = np.abs(sub[:, 1:] - sub[:, :-1])
    return float(1.4826 * np.median(diff) / np.sqrt(2.0))


def segment_blobs(gray: np.ndarray, mask: np.ndarray | None, params: DotParams
                  ) -> tuple[np.ndarray, np.ndarray, int, np.ndarray, np.ndarray, np.ndarray | None]:
    """The bright blobs of a frame: (float image, background (the grey opening), label count, labels,
    connected-component stats, allowed-pixel mask or None); the top-hat over the opening, thresholded."""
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
    return img, opened, n, labels, stats, allowed


def find_blobs(gray: np.ndarray, mask: np.ndarray | None = None, params: DotParams = DotParams()) -> list[Blob]:
    """Every bright blob with its measurements and whether it passes ``params`` as a dot."""
    img, opened, n, labels, stats, allowed = segment_blobs(gray, mask, params)
    h, w = img.shape
    x0, y0, bw, bh, area = (stats[1:, c].astype(np.int64) for c in range(5))
    pad = np.maximum(10, (np.maximum(bw, bh) + 1) // 2)
    xa, ya, xb, yb = x0 - pad, y0 - pad, x0 + bw + pad, y0 + bh + pad
    # too small or large, or cut by the image border (its centroid would be biased)
    keep = (area >= params.min_area) & (area <= 20 * params.max_area) & (xa >= 0) & (ya >= 0) & (xb <= w) & (yb <= h)
    if allowed is not None:  # every pixel of the blob must lie where dots are searched for
        keep &= np.bincount(labels[~allowed], minlength=n)[1:] == 0
    ids = np.nonzero(keep)[0] + 1
    windows = np.stack([xa, ya, xb - xa, yb - ya], axis=1)[keep]
    measured = measure_blobs(img, opened, labels, ids, windows, noise_sigma(img), params)
    blobs = [b for b in measured if b is not None]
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
            b = Blob(b.x, b.y, b.area, b.contrast, b.elongation, b.fill, False, "size unlike the other dots", b.skew)
        out.append(b)
    return out


def detect_dots(gray: np.ndarray, mask: np.ndarray | None = None, params: DotParams = DotParams()) -> np.ndarray:
    """Sub-pixel centroids (N, 2) px of the projected dots in ``gray`` (only where ``mask`` is non-zero)."""
    pts = [(b.x, b.y) for b in find_blobs(gray, mask, params) if b.accepted]
    return np.asarray(pts, dtype=np.float64).reshape(-1, 2)
