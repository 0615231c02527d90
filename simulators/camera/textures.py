"""Printed textures of the synthetic cell: the base plate and the calibration boards.

Each texture is a uint8 image plus the affine map from its plane coordinates (mm) to texel
coordinates, ``texel = A @ [x, y, 1]``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from cellctl.photogrammetry.boards import BoardSpec
from cellctl.photogrammetry.plate import BasePlate

PLATE_GREY = 150
LINE_GREY = 30
PAPER_WHITE = 240
INK_BLACK = 25


@dataclass
class Texture:
    """A planar texture: image (H, W) uint8 and A (2, 3) mapping plane mm -> texel px; border grey outside."""

    image: np.ndarray
    A: np.ndarray
    border: float
    _levels: list[np.ndarray] = field(default_factory=list)

    def texel(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        a = self.A.astype(np.float32)
        return a[0, 0] * x + a[0, 1] * y + a[0, 2], a[1, 0] * x + a[1, 1] * y + a[1, 2]

    def levels(self, count: int = 5) -> list[np.ndarray]:
        """Mip levels: the image, then successively ``cv2.pyrDown``-ed (Gaussian-filtered, halved)."""
        if not self._levels:
            self._levels = [self.image.astype(np.float32)]
            for _ in range(count - 1):
                if min(self._levels[-1].shape) < 8:
                    break
                self._levels.append(cv2.pyrDown(self._levels[-1]))
        return self._levels

    def sample(self, tu: np.ndarray, tv: np.ndarray) -> np.ndarray:
        """Grey levels (float32) at texel coordinates (tu, tv), filtered to each pixel's footprint.

        The footprint (texels per pixel) comes from the coordinate derivatives across the image;
        levels of the pyramid are blended linearly in log2(footprint) (trilinear mip-mapping), so
        strongly foreshortened parts of a plane are not aliased.
        """
        h, w = tu.shape
        step = 4 if min(h, w) >= 64 else 1
        su, sv = tu[::step, ::step], tv[::step, ::step]
        du_x, du_y = np.gradient(su, axis=1), np.gradient(su, axis=0)
        dv_x, dv_y = np.gradient(sv, axis=1), np.gradient(sv, axis=0)
        foot = np.maximum(np.hypot(du_x, dv_x), np.hypot(du_y, dv_y)) / np.float32(step)
        levels = self.levels()
        lod_small = np.clip(np.log2(np.maximum(foot, 1.0)), 0, len(levels) - 1).astype(np.float32)
        lod = cv2.resize(lod_small, (w, h), interpolation=cv2.INTER_NEAREST) if step > 1 else lod_small
        out = np.zeros(tu.shape, np.float32)
        for k in range(int(np.ceil(float(lod_small.max()))) + 1 if lod.size else 1):
            wk = 1.0 - np.abs(lod - np.float32(k))
            np.maximum(wk, 0, out=wk)
            rows = np.nonzero(wk.any(axis=1))[0]
            if not len(rows):
                continue
            r0, r1 = int(rows[0]), int(rows[-1]) + 1
            scale = np.float32(2.0**-k)  # cv2.pyrDown keeps the even texels: level-k texel i is texel i*2^k
            samp = cv2.remap(levels[k], tu[r0:r1] * scale, tv[r0:r1] * scale, cv2.INTER_LINEAR,
                             borderMode=cv2.BORDER_CONSTANT, borderValue=float(self.border))
            out[r0:r1] += wk[r0:r1] * samp
        return out


def _dictionary(name: str) -> cv2.aruco.Dictionary:
    return cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, name))


def plate_texture(plate: BasePlate, res: float = 0.2) -> Texture:
    """The plate seen from above at ``res`` mm/texel: grey, dark grid lines, markers on white paper.

    Texel row 0 is the +y edge (the plate's "top"), column 0 the -x edge.
    """
    wmm, hmm = plate.size
    w, h = int(round(wmm / res)), int(round(hmm / res))
    img = np.full((h, w), PLATE_GREY, np.uint8)
    # texel (col, row) of plate (x, y): col = (x + W/2)/res - 0.5, row = (H/2 - y)/res - 0.5
    A = np.array([[1 / res, 0, wmm / 2 / res - 0.5], [0, -1 / res, hmm / 2 / res - 0.5]])
    half_line = plate.grid_line_width / 2
    for gx in np.arange(-wmm / 2, wmm / 2 + 1e-6, plate.grid_pitch):
        c0, c1 = int(round((gx - half_line + wmm / 2) / res)), int(round((gx + half_line + wmm / 2) / res))
        img[:, max(c0, 0):min(c1, w)] = LINE_GREY
    for gy in np.arange(-hmm / 2, hmm / 2 + 1e-6, plate.grid_pitch):
        r0, r1 = int(round((hmm / 2 - gy - half_line) / res)), int(round((hmm / 2 - gy + half_line) / res))
        img[max(r0, 0):min(r1, h), :] = LINE_GREY
    dic = _dictionary(plate.dictionary)
    side = int(round(plate.marker_size / res))
    paper = int(round(plate.marker_size * 1.35 / res))
    for mid, corners in plate.markers.items():
        tl = corners[0]
        col0 = int(round((tl[0] + wmm / 2) / res))
        row0 = int(round((hmm / 2 - tl[1]) / res))
        pm = (paper - side) // 2
        img[row0 - pm:row0 + side + pm, col0 - pm:col0 + side + pm] = PAPER_WHITE
        mk = cv2.aruco.generateImageMarker(dic, int(mid), side, borderBits=1)
        img[row0:row0 + side, col0:col0 + side] = np.where(mk > 127, PAPER_WHITE, INK_BLACK)
    img = cv2.GaussianBlur(img, (0, 0), 0.8)
    return Texture(img, A, 60.0)


def board_texture(spec: BoardSpec, res: float = 0.1) -> Texture:
    """The calibration board at ``res`` mm/texel in OpenCV's board frame (origin top-left, x right, y down).

    The printed area extends one square beyond the pattern as a white margin.
    """
    wmm, hmm = spec.extent_mm()
    margin = spec.square_mm
    w, h = int(round((wmm + 2 * margin) / res)), int(round((hmm + 2 * margin) / res))
    img = np.full((h, w), PAPER_WHITE, np.uint8)
    A = np.array([[1 / res, 0, margin / res - 0.5], [0, 1 / res, margin / res - 0.5]])
    m = int(round(margin / res))
    if spec.pattern == "charuco":
        board = spec.charuco_board()
        pw, ph = int(round(wmm / res)), int(round(hmm / res))
        pat = board.generateImage((pw, ph), marginSize=0, borderBits=1)
        img[m:m + ph, m:m + pw] = np.where(pat > 127, PAPER_WHITE, INK_BLACK)
    elif spec.pattern == "chessboard":
        s = spec.square_mm / res
        for i in range(spec.rows + 1):
            for j in range(spec.cols + 1):
                if (i + j) % 2 == 0:
                    img[m + int(round(i * s)):m + int(round((i + 1) * s)), m + int(round(j * s)):m + int(round((j + 1) * s))] = INK_BLACK
    else:  # circles, acircles: dark discs of diameter marker_mm centred on the object points
        r = spec.marker_mm / 2 / res
        for x, y, _ in spec.object_points():
            cx, cy = (x + margin) / res - 0.5, (y + margin) / res - 0.5
            cv2.circle(img, (int(round(cx * 16)), int(round(cy * 16))), int(round(r * 16)), INK_BLACK, -1,
                       cv2.LINE_AA, shift=4)
    img = cv2.GaussianBlur(img, (0, 0), 0.7)
    return Texture(img, A, 90.0)
