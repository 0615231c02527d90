"""Initial development of an isoparametric grid (Azariadis & Aspragathos, seed paper section 2.2).

One family of isoparametric curves (the u-curves, rows of constant ``j``) is mapped to the plane
isometrically with geodesic-curvature preservation: every chord keeps its 3D length (mm), and the
angle between two successive chords at a node equals the angle between their projections onto
the surface's tangent plane there. The curves are laid strip by strip outwards from a reference
curve (the middle one); each new curve, rigid in its own developed shape, is placed where the
strip's cross chords put it (their 3D lengths and their tangent-plane angles to the previous curve).
Developable surfaces come out without distortion up to the chord/tangent-plane approximation.
"""

from __future__ import annotations

import numpy as np

from cellctl.flatten.grid import IsoGrid


def _project(vec: np.ndarray, normal: np.ndarray) -> np.ndarray:
    return vec - np.einsum("ij,ij->i", vec, normal)[:, None] * normal


def _signed_angle_about(a: np.ndarray, b: np.ndarray, normal: np.ndarray) -> np.ndarray:
    """Signed angles (rad) from ``a`` to ``b`` about ``normal`` (all (k, 3))."""
    return np.arctan2(np.einsum("ij,ij->i", np.cross(a, b), normal), np.einsum("ij,ij->i", a, b))


def _rot(v: np.ndarray, ang: np.ndarray) -> np.ndarray:
    c, s = np.cos(ang), np.sin(ang)
    return np.stack([c * v[..., 0] - s * v[..., 1], s * v[..., 0] + c * v[..., 1]], -1)


def develop_curve(points: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """Planar development (m, 2) mm of a surface curve ``points`` (m, 3) mm with unit ``normals``.

    Chord lengths are kept; the turning angle at each interior point is the signed angle between
    the tangent-plane projections of the backward and forward chords. Starts at the origin along +x.
    """
    p = np.asarray(points, dtype=float)
    chords = np.linalg.norm(np.diff(p, axis=0), axis=1)
    m = len(p)
    heading = np.zeros(m - 1)
    if m > 2:
        back = _project(p[:-2] - p[1:-1], normals[1:-1])
        fwd = _project(p[2:] - p[1:-1], normals[1:-1])
        psi = _signed_angle_about(fwd, back, normals[1:-1])       # pi for a straight continuation
        heading[1:] = np.cumsum(np.pi - psi)
    steps = chords[:, None] * np.stack([np.cos(heading), np.sin(heading)], 1)
    return np.vstack([np.zeros((1, 2)), np.cumsum(steps, axis=0)])


def _rigid_fit(src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """``src`` (m, 2) moved by the proper rigid motion that best fits it to ``dst`` (least squares)."""
    cs, cd = src.mean(0), dst.mean(0)
    h = (src - cs).T @ (dst - cd)
    u, _, vt = np.linalg.svd(h)
    d = np.sign(np.linalg.det(vt.T @ u.T)) or 1.0
    r = vt.T @ np.diag([1.0, d]) @ u.T
    return (src - cs) @ r.T + cd


def _place_curve(prev_flat: np.ndarray, prev_p: np.ndarray, prev_n: np.ndarray,
                 new_p: np.ndarray, new_n: np.ndarray) -> np.ndarray:
    """Lay the next curve beside ``prev_flat``: its own development, rigidly fitted to the targets
    given by the cross chords (3D lengths, tangent-plane angle from the previous curve's chord)."""
    shape = develop_curve(new_p, new_n)
    fwd3 = np.empty_like(prev_p)
    fwd3[:-1] = prev_p[1:] - prev_p[:-1]
    fwd3[-1] = prev_p[-1] - prev_p[-2]
    fwd2 = np.empty_like(prev_flat)
    fwd2[:-1] = prev_flat[1:] - prev_flat[:-1]
    fwd2[-1] = prev_flat[-1] - prev_flat[-2]
    fwd2 /= np.linalg.norm(fwd2, axis=1, keepdims=True)
    cross3 = new_p - prev_p
    alpha = _signed_angle_about(_project(fwd3, prev_n), _project(cross3, prev_n), prev_n)
    target = prev_flat + np.linalg.norm(cross3, axis=1)[:, None] * _rot(fwd2, alpha)
    return _rigid_fit(shape, target)


def develop_grid(grid: IsoGrid, normals: np.ndarray | None = None, reference: int | None = None) -> np.ndarray:
    """Initial planar layout (n_u * n_v, 2) mm of ``grid``, vertex order as :attr:`IsoGrid.vertices`.

    u maps to +x and v to the left of it (+y), so the grid's faces are counter-clockwise.
    """
    nu, nv = grid.shape
    nrm = grid.normals() if normals is None else np.asarray(normals, dtype=float)
    j0 = nv // 2 if reference is None else int(reference)
    flat = np.zeros((nu, nv, 2))
    flat[:, j0] = develop_curve(grid.nodes[:, j0], nrm[:, j0])
    for step in (1, -1):
        j = j0 + step
        while 0 <= j < nv:
            flat[:, j] = _place_curve(flat[:, j - step], grid.nodes[:, j - step], nrm[:, j - step],
                                      grid.nodes[:, j], nrm[:, j])
            j += step
    return flat.reshape(-1, 2)
