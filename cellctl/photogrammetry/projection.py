"""Camera projection models for the bundle adjustment, with analytic Jacobians.

Two models share one interface (:class:`ProjectionModel`):

* :class:`BalModel` — the "Bundle Adjustment in the Large" camera: per camera 9 parameters
  (angle-axis rad, translation, f px, k1, k2); ``P = R X + t``, ``p = -P.xy / P.z``,
  ``uv = f (1 + k1 |p|^2 + k2 |p|^4) p`` (px, origin at the image centre).
* :class:`BrownModel` — the OpenCV / Brown camera of the cell: per camera 6 parameters
  (angle-axis rad, translation mm), shared intrinsics ``fx fy cx cy k1 k2 p1 p2 k3`` (px and
  OpenCV's dimensionless distortion); ``x = P.xy / P.z`` then radial + tangential distortion.
  Same result as ``cv2.projectPoints`` with ``K`` and ``dist = (k1, k2, p1, p2, k3)``.

``jacobians`` returns, per observation, the predicted image point (N, 2) px and the derivatives
with respect to the camera parameters (N, 2, nc), the point (N, 2, 3) and the shared
intrinsics (N, 2, ni).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cellctl.photogrammetry.rotation import rotation_jacobian_factors, rotation_matrices

INTRINSIC_NAMES = ("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3")


def _camera_runs(cam_idx: np.ndarray) -> list[tuple[int, int, int]] | None:
    """(camera, start, end) of each run when ``cam_idx`` is sorted, else None."""
    if len(cam_idx) == 0 or np.any(cam_idx[1:] < cam_idx[:-1]):
        return None
    starts = np.flatnonzero(np.r_[True, cam_idx[1:] != cam_idx[:-1]])
    ends = np.r_[starts[1:], len(cam_idx)]
    return list(zip(cam_idx[starts].tolist(), starts.tolist(), ends.tolist()))


def _per_camera(rows: np.ndarray, mats: np.ndarray, runs: list[tuple[int, int, int]]) -> np.ndarray:
    """``rows[i] @ mats[camera of i]`` for rows (N, k, 3) grouped in camera runs: one GEMM a camera."""
    out = np.empty(rows.shape[:-1] + (mats.shape[2],))
    k = rows.shape[1] if rows.ndim == 3 else 1
    flat = rows.reshape(-1, 3)
    oflat = out.reshape(-1, mats.shape[2])
    for c, lo, hi in runs:
        np.matmul(flat[k * lo:k * hi], mats[c], out=oflat[k * lo:k * hi])
    return out


def _transform(cams: np.ndarray, cam_idx: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Camera-frame points ``R X + t`` (N, 3) for observations of cameras ``cam_idx``."""
    rmat = rotation_matrices(cams[:, :3])
    runs = _camera_runs(cam_idx)
    if runs is not None:
        return _per_camera(x, np.swapaxes(rmat, 1, 2), runs) + cams[cam_idx, 3:6]
    return np.einsum("nij,nj->ni", rmat[cam_idx], x) + cams[cam_idx, 3:6]


def _cross_rows(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``q x v`` for q (N, 3) and each row of v (N, 2, 3)."""
    qx, qy, qz = q[:, None, 0], q[:, None, 1], q[:, None, 2]
    vx, vy, vz = v[:, :, 0], v[:, :, 1], v[:, :, 2]
    return np.stack([qy * vz - qz * vy, qz * vx - qx * vz, qx * vy - qy * vx], -1)


class _Frames:
    """Camera-frame points of the observations and what the chain rule needs of their cameras."""

    def __init__(self, cams: np.ndarray, cam_idx: np.ndarray, x: np.ndarray) -> None:
        self.rmat = rotation_matrices(cams[:, :3])
        self.fac = rotation_jacobian_factors(cams[:, :3], self.rmat)   # dP/dw = -[R X]x C
        self.runs = _camera_runs(cam_idx)
        self.cam_idx = cam_idx
        if self.runs is not None:
            self.rx = _per_camera(x, np.swapaxes(self.rmat, 1, 2), self.runs)
        else:
            self.rx = np.einsum("nij,nj->ni", self.rmat[cam_idx], x)
        self.p = self.rx + cams[cam_idx, 3:6]

    def times(self, rows: np.ndarray, mats: np.ndarray) -> np.ndarray:
        """``rows[i] @ mats[camera of i]`` for rows (N, 2, 3)."""
        if self.runs is not None:
            return _per_camera(rows, mats, self.runs)
        return rows @ mats[self.cam_idx]

    def chain(self, duv_dp: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(duv/dw, duv/dX) from duv/dP (N,2,3): ``duv/dw = duv/dP (-[RX]x) C``, ``duv/dX = duv/dP R``."""
        # v^T (-[q]x) = (q x v)^T for each row v of duv/dP
        return self.times(_cross_rows(self.rx, duv_dp), self.fac), self.times(duv_dp, self.rmat)


@dataclass(frozen=True)
class BalModel:
    """BAL camera: [w (3) rad, t (3), f px, k1, k2]; no shared intrinsics."""

    n_cam_params: int = 9
    n_intrinsics: int = 0

    def project(self, cams: np.ndarray, intr: np.ndarray, cam_idx: np.ndarray, x: np.ndarray) -> np.ndarray:
        """Image points (N, 2) px of points ``x`` (N, 3) seen by cameras ``cam_idx``."""
        p = _transform(cams, cam_idx, x)
        q = -p[:, :2] / p[:, 2:3]
        c = cams[cam_idx]
        r2 = np.einsum("ij,ij->i", q, q)
        d = 1.0 + r2 * (c[:, 7] + c[:, 8] * r2)
        return q * (c[:, 6] * d)[:, None]

    def jacobians(self, cams: np.ndarray, intr: np.ndarray, cam_idx: np.ndarray,
                  x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(uv (N,2), J_cam (N,2,9), J_point (N,2,3), J_intr (N,2,0))."""
        n = len(cam_idx)
        fr = _Frames(cams, cam_idx, x)
        p = fr.p
        iz = 1.0 / p[:, 2]
        q = -p[:, :2] * iz[:, None]
        c = cams[cam_idx]
        f, k1, k2 = c[:, 6], c[:, 7], c[:, 8]
        r2 = np.einsum("ij,ij->i", q, q)
        d = 1.0 + r2 * (k1 + k2 * r2)
        uv = q * (f * d)[:, None]
        # duv/dq = f d I + g q q^T with g = f (2 k1 + 4 k2 r2); dq/dP = -[I | q] / z
        g = f * (2.0 * k1 + 4.0 * k2 * r2)
        q0, q1 = q[:, 0], q[:, 1]
        a_ = -iz * g
        fdz = iz * f * d
        h = -iz * (f * d + g * r2)
        duv_dp = np.empty((n, 2, 3))
        off = a_ * q0 * q1
        duv_dp[:, 0, 0] = a_ * q0 * q0 - fdz
        duv_dp[:, 0, 1] = off
        duv_dp[:, 1, 0] = off
        duv_dp[:, 1, 1] = a_ * q1 * q1 - fdz
        duv_dp[:, 0, 2] = h * q0
        duv_dp[:, 1, 2] = h * q1
        jc = np.empty((n, 2, 9))
        jc[:, :, 0:3], jx = fr.chain(duv_dp)
        jc[:, :, 3:6] = duv_dp
        jc[:, :, 6] = q * d[:, None]
        jc[:, :, 7] = q * (f * r2)[:, None]
        jc[:, :, 8] = jc[:, :, 7] * r2[:, None]
        return uv, jc, jx, np.zeros((n, 2, 0))


@dataclass(frozen=True)
class BrownModel:
    """OpenCV camera: per camera [w (3) rad, t (3) mm]; shared ``fx fy cx cy k1 k2 p1 p2 k3``."""

    n_cam_params: int = 6
    n_intrinsics: int = 9

    @staticmethod
    def _distort(xy: np.ndarray, k: np.ndarray) -> tuple[np.ndarray, ...]:
        x, y = xy[:, 0], xy[:, 1]
        k1, k2, p1, p2, k3 = k[4], k[5], k[6], k[7], k[8]
        r2 = x * x + y * y
        radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
        xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x)
        yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y
        return x, y, r2, radial, xd, yd

    def project(self, cams: np.ndarray, intr: np.ndarray, cam_idx: np.ndarray, x: np.ndarray) -> np.ndarray:
        """Image points (N, 2) px of points ``x`` (N, 3) mm seen by cameras ``cam_idx``."""
        p = _transform(cams, cam_idx, x)
        _, _, _, _, xd, yd = self._distort(p[:, :2] / p[:, 2:3], intr)
        return np.stack([intr[0] * xd + intr[2], intr[1] * yd + intr[3]], -1)

    def jacobians(self, cams: np.ndarray, intr: np.ndarray, cam_idx: np.ndarray,
                  x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(uv (N,2), J_cam (N,2,6), J_point (N,2,3), J_intr (N,2,9))."""
        n = len(cam_idx)
        fr = _Frames(cams, cam_idx, x)
        p = fr.p
        iz = 1.0 / p[:, 2]
        xy = p[:, :2] * iz[:, None]
        fx, fy = intr[0], intr[1]
        k1, k2, p1, p2, k3 = intr[4], intr[5], intr[6], intr[7], intr[8]
        xs, ys, r2, radial, xd, yd = self._distort(xy, intr)
        dr = k1 + r2 * (2.0 * k2 + 3.0 * k3 * r2)
        dd = np.empty((n, 2, 2))  # d(xd, yd)/d(x, y)
        dd[:, 0, 0] = radial + 2.0 * xs * xs * dr + 2.0 * p1 * ys + 6.0 * p2 * xs
        dd[:, 0, 1] = 2.0 * xs * ys * dr + 2.0 * p1 * xs + 2.0 * p2 * ys
        dd[:, 1, 0] = dd[:, 0, 1]
        dd[:, 1, 1] = radial + 2.0 * ys * ys * dr + 6.0 * p1 * ys + 2.0 * p2 * xs
        dd[:, 0, :] *= fx
        dd[:, 1, :] *= fy
        dxy_dp = np.zeros((n, 2, 3))
        dxy_dp[:, 0, 0] = iz
        dxy_dp[:, 1, 1] = iz
        dxy_dp[:, :, 2] = -xy * iz[:, None]
        duv_dp = dd @ dxy_dp
        jc = np.empty((n, 2, 6))
        jc[:, :, 0:3], jx = fr.chain(duv_dp)
        jc[:, :, 3:6] = duv_dp
        ji = np.zeros((n, 2, 9))
        ji[:, 0, 0] = xd
        ji[:, 1, 1] = yd
        ji[:, 0, 2] = 1.0
        ji[:, 1, 3] = 1.0
        r4 = r2 * r2
        for col, rk in ((4, r2), (5, r4), (8, r4 * r2)):
            ji[:, 0, col] = fx * xs * rk
            ji[:, 1, col] = fy * ys * rk
        ji[:, 0, 6] = fx * 2.0 * xs * ys
        ji[:, 1, 6] = fy * (r2 + 2.0 * ys * ys)
        ji[:, 0, 7] = fx * (r2 + 2.0 * xs * xs)
        ji[:, 1, 7] = fy * 2.0 * xs * ys
        uv = np.stack([fx * xd + intr[2], fy * yd + intr[3]], -1)
        return uv, jc, jx, ji


ProjectionModel = BalModel | BrownModel
