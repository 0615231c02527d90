"""Analytic surface patches sampled on isoparametric grids (ground truth for tests and benchmarks).

All lengths mm, angles rad. Each returns an :class:`~cellctl.flatten.grid.IsoGrid` whose u-curves
run along the first index.
"""

from __future__ import annotations

import numpy as np

from cellctl.flatten.grid import IsoGrid


def sphere_patch(radius: float, width: float, height: float, n_u: int, n_v: int) -> IsoGrid:
    """Longitude (u) x latitude (v) patch of a sphere, ``width`` x ``height`` rad centred on the equator."""
    lon = np.linspace(-width / 2, width / 2, n_u)
    lat = np.linspace(-height / 2, height / 2, n_v)
    lo, la = np.meshgrid(lon, lat, indexing="ij")
    return IsoGrid(radius * np.stack([np.cos(la) * np.sin(lo), np.sin(la), np.cos(la) * np.cos(lo)], -1))


def cylinder_patch(radius: float, angle: float, length: float, n_u: int, n_v: int) -> IsoGrid:
    """Cylinder patch: u around the axis over ``angle`` rad, v along the axis over ``length`` mm."""
    phi = np.linspace(-angle / 2, angle / 2, n_u)
    z = np.linspace(0.0, length, n_v)
    ph, zz = np.meshgrid(phi, z, indexing="ij")
    return IsoGrid(np.stack([radius * np.sin(ph), zz, radius * np.cos(ph)], -1))


def cone_patch(half_angle: float, s_min: float, s_max: float, angle: float, n_u: int, n_v: int) -> IsoGrid:
    """Cone patch with apex at the origin: u around the axis over ``angle`` rad, v along the
    generators over slant distances ``s_min..s_max`` mm; ``half_angle`` rad between axis and generator."""
    phi = np.linspace(-angle / 2, angle / 2, n_u)
    s = np.linspace(s_min, s_max, n_v)
    ph, ss = np.meshgrid(phi, s, indexing="ij")
    r = ss * np.sin(half_angle)
    return IsoGrid(np.stack([r * np.sin(ph), -ss * np.cos(half_angle), r * np.cos(ph)], -1))


def cone_sector(half_angle: float, s_min: float, s_max: float, angle: float, n_u: int, n_v: int) -> np.ndarray:
    """The analytic development (n_u * n_v, 2) mm of :func:`cone_patch`'s nodes: the sector of radius
    ``s`` and opening ``angle * sin(half_angle)``."""
    psi = np.linspace(-angle / 2, angle / 2, n_u) * np.sin(half_angle)
    s = np.linspace(s_min, s_max, n_v)
    ps, ss = np.meshgrid(psi, s, indexing="ij")
    return np.stack([ss * np.sin(ps), ss * np.cos(ps)], -1).reshape(-1, 2)


def saddle_patch(size: float, scale: float, n_u: int, n_v: int) -> IsoGrid:
    """z = (x^2 - y^2) / (4 * scale) over a ``size`` x ``size`` mm square (scale in mm, e.g. 1000 for
    the 1 m saddle z = (x^2 - y^2)/4 in metres)."""
    x = np.linspace(-size / 2, size / 2, n_u)
    y = np.linspace(-size / 2, size / 2, n_v)
    xx, yy = np.meshgrid(x, y, indexing="ij")
    return IsoGrid(np.stack([xx, yy, (xx ** 2 - yy ** 2) / (4 * scale)], -1))


def spherical_cap(radius: float, apex_angle: float, rings: int) -> tuple[np.ndarray, np.ndarray]:
    """Triangle mesh (vertices (n, 3) mm, faces (F, 3) counter-clockwise seen from outside) of a
    spherical cap of ``radius`` mm whose rim subtends ``apex_angle`` rad at the centre (a 60 deg cap:
    half-angle 30 deg), ``rings`` rings of vertices around the pole, about equal spacing."""
    from scipy.spatial import Delaunay

    pts = [np.zeros(2)]
    for k in range(1, rings + 1):
        m = 6 * k
        t = np.arange(m) * 2 * np.pi / m + (k % 2) * np.pi / m
        pts.append(np.stack([k * np.cos(t), k * np.sin(t)], 1) / rings)
    uv = np.vstack(pts)                                      # unit disc; radius = polar angle / max
    faces = Delaunay(uv).simplices
    theta = np.linalg.norm(uv, axis=1) * apex_angle / 2
    phi = np.arctan2(uv[:, 1], uv[:, 0])
    v = radius * np.stack([np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), np.cos(theta)], 1)
    a, b, c = uv[faces[:, 0]], uv[faces[:, 1]], uv[faces[:, 2]]
    ccw = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0]) > 0
    faces = np.where(ccw[:, None], faces, faces[:, [0, 2, 1]])
    return v, faces.astype(np.int64)
