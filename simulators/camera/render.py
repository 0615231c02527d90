"""Rendering one frame of the synthetic cell, and the truth of what it shows.

Image formation (grey levels 0..255): radiance = albedo * (ambient + key * max(n.L, 0)) plus, where
a projected dot falls, albedo * projector * n_z * D(x, y) (the projector shines straight down; D is
a disc of ``DotGrid.radius`` mm with a soft edge of ``DotGrid.edge`` mm, so every dot is a circle
in x, y lifted onto the surface); spurious blobs are added in the image; then vignetting, optical
blur (Gaussian, px), read + shot noise and 8-bit quantisation.  A dot's truth is its 3D centre
(mm, base-plate frame) and the exact projection of that centre through the Brown lens (px).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np
from scipy.special import erfc

from cellctl.photogrammetry.plate import BasePlate
from simulators.camera.raster import Pose, RayMap, plane_hits, rasterise_ids, triangle_planes, world_rays
from simulators.camera.scenes import Surface, make_scene, mesh
from simulators.camera.spurious import draw_spurious
from simulators.camera.textures import Texture, plate_texture

OBJECT_ALBEDO = 0.5


@dataclass(frozen=True)
class Optics:
    """blur_sigma px; read_noise grey levels; shot_gain grey levels of variance per grey level;
    vignetting: fractional fall-off at the image corner."""

    blur_sigma: float = 0.7
    read_noise: float = 1.2
    shot_gain: float = 0.02
    vignetting: float = 0.25


@dataclass(frozen=True)
class Lighting:
    ambient: float = 0.35
    key: float = 0.65
    key_dir: tuple[float, float, float] = (0.28, -0.38, 0.88)
    projector: float = 0.6


@dataclass(frozen=True)
class DotGrid:
    """Projected dots: centres at offset + k*pitch (mm) in x and y within ``footprint``
    (xmin, xmax, ymin, ymax) mm; disc ``radius`` mm; soft edge (Gaussian sigma) ``edge`` mm."""

    pitch: float
    offset: float
    radius: float
    edge: float
    footprint: tuple[float, float, float, float]

    def axes(self) -> tuple[np.ndarray, np.ndarray]:
        x0, x1, y0, y1 = self.footprint
        kx = np.arange(np.ceil((x0 - self.offset) / self.pitch), np.floor((x1 - self.offset) / self.pitch) + 1)
        ky = np.arange(np.ceil((y0 - self.offset) / self.pitch), np.floor((y1 - self.offset) / self.pitch) + 1)
        return self.offset + kx * self.pitch, self.offset + ky * self.pitch

    def centres(self) -> np.ndarray:
        xs, ys = self.axes()
        gx, gy = np.meshgrid(xs, ys)
        return np.stack([gx.ravel(), gy.ravel()], axis=1)

    def intensity(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Projector light 0..1 at plate/surface points (x, y) mm."""
        xs, ys = self.axes()
        kx = np.clip(np.round((x - self.offset) / self.pitch), (xs[0] - self.offset) / self.pitch,
                     (xs[-1] - self.offset) / self.pitch)
        ky = np.clip(np.round((y - self.offset) / self.pitch), (ys[0] - self.offset) / self.pitch,
                     (ys[-1] - self.offset) / self.pitch)
        rho = np.hypot(x - (self.offset + kx * self.pitch), y - (self.offset + ky * self.pitch))
        return (0.5 * erfc((rho - self.radius) / (np.sqrt(2.0) * self.edge))).astype(np.float32)


@dataclass
class SceneModel:
    """Everything static in the cell: plate, its texture, the object's mesh (surface then walls), the dots."""

    plate: BasePlate
    texture: Texture
    surface: Surface
    verts: np.ndarray
    tris: np.ndarray
    n_surface: int
    normals: np.ndarray
    offsets: np.ndarray
    dots: DotGrid
    dot_points: np.ndarray          # (N, 3) mm: the truth
    dot_on: list[str]               # "surface" | "plate" per truth dot
    split_dots: np.ndarray          # (M, 2) mm: dots cut by the object's edge (no single 3D centre)


def _walls(surface: Surface, verts: np.ndarray, nu: int, nv: int) -> tuple[np.ndarray, np.ndarray]:
    """Vertical walls from the surface rim down to the plate, outward normals; returns (verts, tris)."""
    idx = np.arange(nu * nv).reshape(nv, nu)
    loop = np.concatenate([idx[0, :], idx[1:, -1], idx[-1, -2::-1], idx[-2:0:-1, 0]])
    base = verts[loop].copy()
    base[:, 2] = 0.0
    start = len(verts)
    allv = np.concatenate([verts, base])
    tris = []
    m = len(loop)
    for k in range(m):
        a, b = loop[k], loop[(k + 1) % m]
        a0, b0 = start + k, start + (k + 1) % m
        tris += [(a, b, b0), (a, b0, a0)]
    return allv, np.asarray(tris, dtype=np.int64)


def build_scene(name: str, plate: BasePlate, dot_pitch: float = 50.0, dot_radius: float = 2.5,
                dot_edge: float = 0.35, mesh_step: float = 4.0, texture_res: float = 0.2) -> SceneModel:
    """The cell with the named object (``simulators.camera.scenes``) and its projected dot grid."""
    surface = make_scene(name)
    verts, tris = mesh(surface, mesh_step)
    x0, x1, y0, y1 = surface.bbox
    nu = max(4, int(np.ceil((x1 - x0) / mesh_step)) + 1)
    nv = max(4, int(np.ceil((y1 - y0) / mesh_step)) + 1)
    allv, wall_tris = _walls(surface, verts, nu, nv)
    all_tris = np.concatenate([tris, wall_tris])
    normals, offsets = triangle_planes(allv, all_tris)
    # walls face outward, the surface faces up
    cxy = np.array([(x0 + x1) / 2, (y0 + y1) / 2])
    tri_c = allv[all_tris].mean(axis=1)
    wall = np.arange(len(all_tris)) >= len(tris)
    out = np.einsum("ij,ij->i", normals[:, :2], tri_c[:, :2] - cxy) < 0
    flip = (wall & out) | (~wall & (normals[:, 2] < 0))
    normals[flip] *= -1
    offsets[flip] *= -1
    corners = plate.corners_array()
    clear = float(np.abs(corners[:, :2]).max(axis=1).min()) - 0.25 * plate.marker_size - dot_radius if len(corners) else 1e9
    margin = dot_pitch / 2
    fp = (x0 - margin, x1 + margin, y0 - margin, y1 + margin)
    fp = tuple(float(np.clip(v, -clear, clear)) for v in fp)  # type: ignore[assignment]
    dots = DotGrid(dot_pitch, dot_pitch / 2, dot_radius, dot_edge, fp)  # type: ignore[arg-type]
    centres = dots.centres()
    ang = np.linspace(0, 2 * np.pi, 24, endpoint=False)
    reach = dot_radius + 3 * dot_edge
    ring_x = centres[:, :1] + reach * np.cos(ang)
    ring_y = centres[:, 1:] + reach * np.sin(ang)
    ins = surface.inside(ring_x, ring_y)
    on_surface, on_plate = ins.all(axis=1), ~ins.any(axis=1)
    pts, kind = [], []
    for (cx, cy), s, p in zip(centres, on_surface, on_plate):
        if s:
            pts.append((cx, cy, float(surface.f(np.array(cx), np.array(cy)))))
            kind.append("surface")
        elif p:
            pts.append((cx, cy, 0.0))
            kind.append("plate")
    split = centres[~on_surface & ~on_plate]
    return SceneModel(plate, plate_texture(plate, texture_res), surface, allv, all_tris, len(tris), normals, offsets,
                      dots, np.asarray(pts, float).reshape(-1, 3), kind, split)


@dataclass
class Rendered:
    """One frame: image (h, w) uint8, the world point seen at every pixel (h, w, 3) float32 mm,
    what it is (h, w) int8 (0 plate/floor, 1 object surface, 2 object wall) and the spurious blobs drawn."""

    image: np.ndarray
    points: np.ndarray
    what: np.ndarray
    spurious: list[dict] = field(default_factory=list)


def _refine_on_surface(surface: Surface, c: np.ndarray, d: np.ndarray, s: np.ndarray, steps: int = 3) -> np.ndarray:
    """Newton steps along rays c + s d (d (N, 3)) onto the height field z = f(x, y); returns s."""
    for _ in range(steps):
        x, y = c[0] + s * d[:, 0], c[1] + s * d[:, 1]
        g = c[2] + s * d[:, 2] - surface.f(x, y)
        fx, fy = surface.grad(x, y)
        gp = d[:, 2] - fx * d[:, 0] - fy * d[:, 1]
        s = s - g / np.where(np.abs(gp) < 1e-9, 1e-9, gp)
    return s


@dataclass
class Draws:
    """The random part of one frame: spurious blobs (an additive layer (h, w) float32 grey levels or
    None, and their records) and unit pixel noise (h, w) float32."""

    layer: np.ndarray | None
    blobs: list[dict]
    noise: np.ndarray


def random_draws(rng: np.random.Generator, size: tuple[int, int], spurious: int = 0,
                 avoid_uv: np.ndarray | None = None, blob_radius_px: float = 8.0) -> Draws:
    """Everything :func:`render_view` takes from ``rng`` for a (w, h) px frame, in its order (so frames can
    be rendered elsewhere, in parallel, from draws made in sequence)."""
    w, h = size
    layer, blobs = None, []
    if spurious > 0:
        layer = np.zeros((h, w), np.float32)
        blobs = draw_spurious(layer, spurious, rng, avoid_uv, blob_radius_px)
    return Draws(layer, blobs, rng.standard_normal((h, w), dtype=np.float32))


def render_view(scene: SceneModel, rays: RayMap, pose: Pose, rng: np.random.Generator | None,
                lighting: Lighting = Lighting(), optics: Optics = Optics(), spurious: int = 0,
                avoid_uv: np.ndarray | None = None, blob_radius_px: float = 8.0, draws: Draws | None = None) -> Rendered:
    """Render the cell seen from ``pose``; ``spurious`` blobs placed away from ``avoid_uv`` (N, 2) px
    (the random draws from ``rng``, or ``draws`` made beforehand by :func:`random_draws`)."""
    cam = rays.camera
    w, h = cam.image_size
    if draws is None:
        if rng is None:
            raise ValueError("render_view needs rng or draws")
        draws = random_draws(rng, (w, h), spurious, avoid_uv, blob_radius_px)
    centre = pose.centre
    d = world_rays(rays, pose)
    px, py, s = plane_hits(centre, d)
    tu, tv = scene.texture.texel(px, py)
    tu = np.where(s > 0, tu, np.float32(-10))
    ldir = np.asarray(lighting.key_dir, float) / np.linalg.norm(lighting.key_dir)
    # the plate (n = +z): radiance = albedo * (ambient + key * L_z), plus the dots below
    plate_light = np.float32(lighting.ambient + lighting.key * max(ldir[2], 0.0))
    img = scene.texture.sample(tu, tv)  # grey levels = 255 * albedo
    img *= plate_light
    pts = np.zeros((h, w, 3), np.float32)
    pts[..., 0] = px
    pts[..., 1] = py
    what = np.zeros((h, w), np.int8)
    x0, x1, y0, y1 = scene.dots.footprint
    pad = scene.dots.radius * 3
    lit_r, lit_c = np.nonzero((px > x0 - pad) & (px < x1 + pad) & (py > y0 - pad) & (py < y1 + pad) & (s > 0))
    if len(lit_r):
        dots = scene.dots.intensity(px[lit_r, lit_c], py[lit_r, lit_c])
        img[lit_r, lit_c] *= 1 + np.float32(lighting.projector) * dots / plate_light

    ids = rasterise_ids(cam, pose, scene.verts, scene.tris)
    rows, cols = np.nonzero(ids >= 0)
    tri = ids[rows, cols]
    dv = np.stack([d[0][rows, cols], d[1][rows, cols], d[2][rows, cols]], axis=1).astype(np.float64)
    n_t, off_t = scene.normals[tri], scene.offsets[tri]
    denom = np.einsum("ij,ij->i", n_t, dv)
    sv = (off_t - n_t @ centre) / np.where(np.abs(denom) < 1e-12, 1e-12, denom)
    surf = tri < scene.n_surface
    s_plane = sv.copy()
    sv[surf] = _refine_on_surface(scene.surface, centre, dv[surf], sv[surf])
    hit = centre + sv[:, None] * dv
    # at the rim a refined hit may step off the domain: keep the mesh's own hit there
    off = surf & ~(scene.surface.inside(hit[:, 0], hit[:, 1]) & (np.abs(sv - s_plane) < 5.0))
    sv[off] = s_plane[off]
    hit[off] = centre + s_plane[off, None] * dv[off]
    keep = sv > 0
    rows, cols, hit, surf, tri = rows[keep], cols[keep], hit[keep], surf[keep], tri[keep]
    pts[rows, cols] = hit
    what[rows, cols] = np.where(surf, 1, 2)
    # the object: Lambert key light and ambient; the projector (straight down) on the surface only
    nrm = np.where(surf[:, None], scene.surface.normal(hit[:, 0], hit[:, 1]), scene.normals[tri])
    shade = lighting.ambient + lighting.key * np.maximum(nrm @ ldir, 0)
    in_fp = surf & (hit[:, 0] > x0 - pad) & (hit[:, 0] < x1 + pad) & (hit[:, 1] > y0 - pad) & (hit[:, 1] < y1 + pad)
    if in_fp.any():
        shade[in_fp] += lighting.projector * np.maximum(nrm[in_fp, 2], 0) * scene.dots.intensity(hit[in_fp, 0], hit[in_fp, 1])
    img[rows, cols] = (255.0 * OBJECT_ALBEDO) * shade
    if draws.layer is not None:
        img += draws.layer
    if optics.vignetting:
        img *= 1 - np.float32(optics.vignetting) * rays.radius2()
    if optics.blur_sigma > 0:
        img = cv2.GaussianBlur(img, (0, 0), optics.blur_sigma)
    sigma = np.sqrt(optics.read_noise**2 + optics.shot_gain * np.maximum(img, 0))
    img = img + sigma * draws.noise
    image = np.clip(np.round(img), 0, 255).astype(np.uint8)
    return Rendered(image, pts, what, draws.blobs)
