"""Reading meshes and point clouds, writing meshes: the file edge of the flatten stage.

Inputs: a triangle mesh (PLY/OBJ/STL/OFF, anything trimesh reads), a point cloud ``points.ply``
(vertices ``x y z`` in mm, extra per-point properties ignored) or a reconstruction ``MODEL/`` folder
holding ``points.ply``. Outputs go through :func:`cellctl.fsio.atomic_write`.
"""

from __future__ import annotations

import io
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import trimesh

from cellctl.errors import GeometryError
from cellctl.fsio import atomic_write_bytes, atomic_write_text

MESH_SUFFIXES = (".ply", ".obj", ".stl", ".off", ".glb", ".gltf")


@dataclass(frozen=True)
class Loaded:
    """What a path held: ``vertices`` (n, 3) mm and ``faces`` (F, 3), or ``faces is None`` for points."""

    path: Path
    vertices: np.ndarray
    faces: np.ndarray | None

    @property
    def is_points(self) -> bool:
        return self.faces is None


def load_geometry(path: str | Path) -> Loaded:
    """Load a mesh, a point cloud, or ``MODEL/points.ply`` from a reconstruction folder."""
    p = Path(path)
    if p.is_dir():
        cand = p / "points.ply"
        if not cand.is_file():
            raise GeometryError(f"{p}: folder has no points.ply (expected a reconstruction MODEL/ folder)")
        p = cand
    if not p.is_file():
        raise GeometryError(f"{p}: no such file")
    if p.suffix.lower() not in MESH_SUFFIXES:
        raise GeometryError(f"{p}: unsupported file type {p.suffix!r} (use one of {', '.join(MESH_SUFFIXES)})")
    try:
        geom = trimesh.load(str(p), process=False, force=None)
    except Exception as err:  # trimesh raises many types for bad files
        raise GeometryError(f"{p}: cannot read geometry ({type(err).__name__}: {err})") from err
    if isinstance(geom, trimesh.Scene):
        meshes = [g for g in geom.geometry.values() if isinstance(g, trimesh.Trimesh)]
        if len(meshes) != 1:
            raise GeometryError(f"{p}: holds {len(meshes)} meshes; expected exactly one")
        geom = meshes[0]
    if isinstance(geom, trimesh.Trimesh) and p.suffix.lower() == ".stl":
        geom.merge_vertices()          # STL stores every triangle's corners apart: weld them
    verts = getattr(geom, "vertices", None)
    if verts is None or len(verts) == 0:
        raise GeometryError(f"{p}: no vertices")
    v = np.asarray(verts, dtype=float)
    bad = ~np.isfinite(v).all(axis=1)
    if bad.any():
        raise GeometryError(f"{p}: {int(bad.sum())} vertex/vertices with non-finite coordinates, first "
                            f"vertex {int(np.flatnonzero(bad)[0])}")
    if isinstance(geom, trimesh.Trimesh) and len(geom.faces):
        return Loaded(p, v, np.asarray(geom.faces, dtype=np.int64))
    return Loaded(p, v, None)


def mesh_bytes(vertices: np.ndarray, faces: np.ndarray, file_type: str) -> bytes:
    """Encode a triangle mesh as ``ply``, ``obj`` or ``stl`` bytes (vertex order kept)."""
    mesh = trimesh.Trimesh(vertices=np.asarray(vertices, dtype=float), faces=np.asarray(faces), process=False)
    data = mesh.export(file_type=file_type)
    return data.encode() if isinstance(data, str) else bytes(data)


def write_mesh(path: str | Path, vertices: np.ndarray, faces: np.ndarray) -> None:
    """Write a mesh atomically; the format follows the suffix (.ply, .obj, .stl)."""
    p = Path(path)
    kind = p.suffix.lower().lstrip(".")
    if kind not in ("ply", "obj", "stl"):
        raise GeometryError(f"{p}: mesh output must be .ply, .obj or .stl")
    atomic_write_bytes(p, mesh_bytes(vertices, faces, kind))


def write_flat_obj(path: str | Path, flat: np.ndarray, faces: np.ndarray) -> None:
    """Write the planar layout (n, 2) mm as an OBJ with z = 0, same vertex order and faces."""
    buf = io.StringIO()
    buf.write("# cellctl flatten: flat mesh, mm, z = 0, vertex order as the input mesh\n")
    np.savetxt(buf, np.column_stack([flat, np.zeros(len(flat))]), fmt="v %.9f %.9f %.1f")
    np.savetxt(buf, np.asarray(faces) + 1, fmt="f %d %d %d")
    atomic_write_text(path, buf.getvalue())
