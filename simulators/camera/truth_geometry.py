"""Ground truth about the scenes' surfaces for checking models against them: distance of points to
the true surface, the part's true outline, and the exact development (flattening) of the developable
scenes. Independent of cellctl's modelling and flattening code (an oracle). Lengths mm, base-plate
frame (z up).

* ``surface_distance`` - signed distance (mm, + above) of points to the height field z = f(x, y):
  exact for the cylinder (distance to its axis minus the radius), otherwise the vertical offset
  times the normal's z component, refined by a few closest-point Newton steps.
* ``outline`` - the part's rim (the boundary of its domain) as a closed polygon in x, y.
* ``develop`` - for the cylinder and cone, the position in the plane of each surface point on the
  exact isometric development (cylinder: (x, R asin(y / R)); cone: distance from the apex along
  the generator and the developed angle, integrated along the directrix).
"""

from __future__ import annotations

import numpy as np

from simulators.camera.scenes import Surface

CYLINDER = {"radius": 160.0, "sink": 40.0}
CONE = {"r0": 110.0, "r1": 180.0, "length": 300.0, "sink": 40.0}


def surface_distance(surface: Surface, points: np.ndarray, steps: int = 4) -> np.ndarray:
    """Signed distance (n,) mm of ``points`` (n, 3) to the true surface (positive above it)."""
    p = np.asarray(points, float).reshape(-1, 3)
    if surface.name == "cylinder":
        r = np.hypot(p[:, 1], p[:, 2] + CYLINDER["sink"])
        return r - CYLINDER["radius"]
    # closest point on the height field: foot (x, y) such that p - S(x, y) is along the normal
    x, y = p[:, 0].copy(), p[:, 1].copy()
    for _ in range(steps):
        n = surface.normal(x, y)
        d = np.einsum("ij,ij->i", p - surface.point(x, y), n)
        foot = p - d[:, None] * n
        x, y = foot[:, 0], foot[:, 1]
    n = surface.normal(x, y)
    return np.einsum("ij,ij->i", p - surface.point(x, y), n)


def outline(surface: Surface, n: int = 400) -> np.ndarray:
    """The part's rim as a closed polygon (k, 2) mm in x, y (counter-clockwise, not repeated)."""
    t = np.linspace(0.0, 1.0, n // 4, endpoint=False)
    one, zero = np.ones_like(t), np.zeros_like(t)
    u = np.concatenate([t, one, 1 - t, zero])
    v = np.concatenate([zero, t, one, 1 - t])
    x, y = surface.xy(u, v)
    return np.column_stack([x, y])


def _cone_generator(theta: np.ndarray) -> np.ndarray:
    s = (CONE["r1"] - CONE["r0"]) / CONE["length"]
    return np.stack([np.ones_like(theta), s * np.sin(theta), s * (np.cos(theta) - 1.0)], axis=-1)


def develop(surface: Surface, points: np.ndarray) -> np.ndarray:
    """Exact development (n, 2) mm of surface points (n, 3) of the cylinder or cone (their x, y are
    used; z is taken on the true surface)."""
    p = np.asarray(points, float).reshape(-1, 3)
    x, y = p[:, 0], p[:, 1]
    if surface.name == "cylinder":
        rad = CYLINDER["radius"]
        return np.column_stack([x, rad * np.arcsin(np.clip(y / rad, -1, 1))])
    if surface.name != "cone":
        raise ValueError(f"{surface.name} is not developable")
    c = CONE
    s = (c["r1"] - c["r0"]) / c["length"]
    x_apex = -c["length"] / 2 - c["r0"] / s
    r = c["r0"] + s * (x + c["length"] / 2)
    theta = np.arcsin(np.clip(y / r, -1, 1))              # angle about the (oblique) axis, from the top
    # developed angle: the arc length of the generators' directions on the unit sphere
    grid = np.linspace(-np.pi / 2, np.pi / 2, 20001)
    e = _cone_generator(grid)
    e /= np.linalg.norm(e, axis=1, keepdims=True)
    seg = np.linalg.norm(np.diff(e, axis=0), axis=1)
    phi_grid = np.concatenate([[0.0], np.cumsum(seg)])
    phi_grid -= np.interp(0.0, grid, phi_grid)
    phi = np.interp(theta, grid, phi_grid)
    rho = (x - x_apex) * np.linalg.norm(_cone_generator(theta), axis=1)
    return np.column_stack([rho * np.cos(phi), rho * np.sin(phi)])


def rigid_align(a: np.ndarray, b: np.ndarray, mirror: bool = True) -> tuple[np.ndarray, bool]:
    """``a`` (n, 2) moved by the rotation + translation (or, with ``mirror``, the reflection, when that
    fits better: the development's handedness is a convention) that best fits it onto ``b`` in least
    squares; returns (moved a, mirrored)."""
    best = None
    for flip in ((False, True) if mirror else (False,)):
        aa = a * np.array([1.0, -1.0]) if flip else a
        ca, cb = aa.mean(0), b.mean(0)
        u, _, vt = np.linalg.svd((aa - ca).T @ (b - cb))
        d = np.sign(np.linalg.det(u @ vt))
        rot = u @ np.diag([1.0, d]) @ vt
        moved = (aa - ca) @ rot + cb
        err = float(np.sum((moved - b) ** 2))
        if best is None or err < best[0]:
            best = (err, moved, flip)
    assert best is not None
    return best[1], best[2]
