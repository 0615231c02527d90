"""Object surfaces of the synthetic cell: height fields z = f(x, y) over a parametrised domain.

Every surface lies over the central free area of the base plate; lengths mm in the base-plate
frame (z up).  The domain is the image of the unit square under ``xy(u, v)`` so that meshes follow
its boundary exactly.  Developable: ``cylinder``, ``cone``; doubly curved: ``saddle``, ``sphere``
(a spherical cap); ``sculpture``: a seed-like shell, a cylinder on one side (x < 0) blending C1 into
an elliptic dome on the other.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

Array = np.ndarray


@dataclass(frozen=True)
class Surface:
    """A height field. f(x, y) -> z mm; grad(x, y) -> (dz/dx, dz/dy); xy(u, v) -> (x, y) mm on the
    domain for u, v in [0, 1]; inside(x, y) -> bool; bbox (xmin, xmax, ymin, ymax) mm."""

    name: str
    f: Callable[[Array, Array], Array]
    grad: Callable[[Array, Array], tuple[Array, Array]]
    xy: Callable[[Array, Array], tuple[Array, Array]]
    inside: Callable[[Array, Array], Array]
    bbox: tuple[float, float, float, float]
    developable: bool

    def point(self, x: Array, y: Array) -> Array:
        """Surface points (..., 3) mm over (x, y)."""
        return np.stack([x, y, self.f(x, y)], axis=-1)

    def normal(self, x: Array, y: Array) -> Array:
        """Unit upward normals (..., 3)."""
        gx, gy = self.grad(x, y)
        n = np.stack([-gx, -gy, np.ones_like(gx)], axis=-1)
        return n / np.linalg.norm(n, axis=-1, keepdims=True)


def _rect(x0: float, x1: float, y0: float, y1: float):
    def xy(u: Array, v: Array) -> tuple[Array, Array]:
        return x0 + (x1 - x0) * u, y0 + (y1 - y0) * v

    def inside(x: Array, y: Array) -> Array:
        return (x >= x0) & (x <= x1) & (y >= y0) & (y <= y1)

    return xy, inside


def saddle(half: float = 150.0, height: float = 90.0, amp: float = 40.0) -> Surface:
    """Hyperbolic paraboloid z = h + a (x^2 - y^2) / half^2 over a square of side 2*half mm."""
    c = amp / half**2
    xy, inside = _rect(-half, half, -half, half)
    return Surface("saddle", lambda x, y: height + c * (x * x - y * y), lambda x, y: (2 * c * x, -2 * c * y),
                   xy, inside, (-half, half, -half, half), False)


def cylinder(radius: float = 160.0, length: float = 300.0, span: float = 0.8, sink: float = 40.0) -> Surface:
    """Part of a horizontal circular cylinder (axis along x, radius mm) cut to |y| <= span*radius."""
    ym = span * radius
    xy, inside = _rect(-length / 2, length / 2, -ym, ym)

    def f(x: Array, y: Array) -> Array:
        return np.sqrt(np.maximum(radius**2 - y * y, 1e-9)) - sink + 0 * x

    def grad(x: Array, y: Array) -> tuple[Array, Array]:
        return 0 * x, -y / np.sqrt(np.maximum(radius**2 - y * y, 1e-9))

    return Surface("cylinder", f, grad, xy, inside, (-length / 2, length / 2, -ym, ym), True)


def cone(r0: float = 110.0, r1: float = 180.0, length: float = 300.0, span: float = 0.75,
         sink: float = 40.0) -> Surface:
    """Part of a horizontal circular cone, axis along x, radius r0..r1 mm over x = -L/2..L/2, |y| <= span*r(x).

    The axis is tilted so that the top generator stays level: z = r(x) * sqrt(1 - (y/r)^2) - r(x) + rmax - sink.
    """
    s = (r1 - r0) / length

    def r(x: Array) -> Array:
        return r0 + s * (x + length / 2)

    def f(x: Array, y: Array) -> Array:
        rr = r(x)
        return np.sqrt(np.maximum(rr * rr - y * y, 1e-9)) - rr + r1 - sink

    def grad(x: Array, y: Array) -> tuple[Array, Array]:
        rr = r(x)
        q = np.sqrt(np.maximum(rr * rr - y * y, 1e-9))
        return s * rr / q - s, -y / q

    def xy(u: Array, v: Array) -> tuple[Array, Array]:
        x = -length / 2 + length * u
        return x, (2 * v - 1) * span * r(x)

    def inside(x: Array, y: Array) -> Array:
        return (np.abs(x) <= length / 2) & (np.abs(y) <= span * r(x))

    ym = span * r1
    return Surface("cone", f, grad, xy, inside, (-length / 2, length / 2, -ym, ym), True)


def sphere(radius: float = 260.0, rim: float = 160.0, height: float = 100.0) -> Surface:
    """Spherical cap of radius mm over the disc of radius rim mm, apex at ``height`` mm."""
    def f(x: Array, y: Array) -> Array:
        return np.sqrt(np.maximum(radius**2 - x * x - y * y, 1e-9)) - radius + height

    def grad(x: Array, y: Array) -> tuple[Array, Array]:
        q = np.sqrt(np.maximum(radius**2 - x * x - y * y, 1e-9))
        return -x / q, -y / q

    def xy(u: Array, v: Array) -> tuple[Array, Array]:
        # square -> disc (elliptical grid mapping): boundary of the square lands on the rim exactly
        a, b = 2 * u - 1, 2 * v - 1
        return rim * a * np.sqrt(1 - b * b / 2), rim * b * np.sqrt(1 - a * a / 2)

    def inside(x: Array, y: Array) -> Array:
        return x * x + y * y <= rim * rim

    return Surface("sphere", f, grad, xy, inside, (-rim, rim, -rim, rim), False)


def sculpture(length: float = 320.0, width: float = 140.0, height: float = 110.0) -> Surface:
    """Seed-like shell: z = H (1 - (y/W)^2 / 2) g(x) with g = 1 for x < 0 (developable, a parabolic
    cylinder) and g = 1 - (x / (L/2))^2 / 2 for x >= 0 (doubly curved), C1 at x = 0."""
    half = length / 2
    xy, inside = _rect(-half, half, -width, width)

    def g(x: Array) -> tuple[Array, Array]:
        pos = x > 0
        return np.where(pos, 1 - 0.5 * (x / half) ** 2, 1.0), np.where(pos, -x / half**2, 0.0)

    def f(x: Array, y: Array) -> Array:
        gx, _ = g(x)
        return height * (1 - 0.5 * (y / width) ** 2) * gx

    def grad(x: Array, y: Array) -> tuple[Array, Array]:
        gx, dg = g(x)
        hy = 1 - 0.5 * (y / width) ** 2
        return height * hy * dg, height * gx * (-y / width**2)

    return Surface("sculpture", f, grad, xy, inside, (-half, half, -width, width), False)


SCENES: dict[str, Callable[[], Surface]] = {
    "saddle": saddle, "cylinder": cylinder, "cone": cone, "sphere": sphere, "sculpture": sculpture,
}


def make_scene(name: str) -> Surface:
    """The named surface with its default dimensions; ValueError for an unknown name."""
    try:
        return SCENES[name]()
    except KeyError:
        raise ValueError(f"unknown scene {name!r} (choose from {', '.join(SCENES)})") from None


def mesh(surface: Surface, step: float = 4.0) -> tuple[Array, Array]:
    """Vertices (V, 3) mm and triangles (T, 3) of the surface, about ``step`` mm apart."""
    x0, x1, y0, y1 = surface.bbox
    nu = max(4, int(np.ceil((x1 - x0) / step)) + 1)
    nv = max(4, int(np.ceil((y1 - y0) / step)) + 1)
    u, v = np.meshgrid(np.linspace(0, 1, nu), np.linspace(0, 1, nv))
    x, y = surface.xy(u, v)
    verts = surface.point(x, y).reshape(-1, 3)
    idx = np.arange(nu * nv).reshape(nv, nu)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, 1:].ravel(), idx[1:, :-1].ravel()
    tris = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
    return verts, tris
