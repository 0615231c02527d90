"""Shared fixtures for the flatten tests (ground-truth surfaces and data paths)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import trimesh

DATA = Path(__file__).resolve().parents[1] / "data" / "meshes"


@pytest.fixture
def mesh_dir() -> Path:
    return DATA


def write_points_ply(path: Path, points: np.ndarray) -> Path:
    """A PLY point cloud with an extra per-point property, as the reconstruction writes it."""
    n = len(points)
    header = ("ply\nformat ascii 1.0\n"
              f"element vertex {n}\nproperty float x\nproperty float y\nproperty float z\n"
              "property float precision\nend_header\n")
    body = "\n".join(f"{x:.6f} {y:.6f} {z:.6f} 0.1" for x, y, z in points)
    path.write_text(header + body + "\n")
    return path


def sphere_cap_points(n: int = 1500, half: float = 200.0, radius: float = 1000.0, seed: int = 3) -> np.ndarray:
    """Points (mm) on a sphere cap z = sqrt(R^2 - x^2 - y^2) - R over a square, jittered grid."""
    rng = np.random.default_rng(seed)
    k = int(np.sqrt(n))
    g = np.linspace(-half, half, k)
    xx, yy = np.meshgrid(g, g)
    uv = np.column_stack([xx.ravel(), yy.ravel()]) + rng.uniform(-0.2, 0.2, (k * k, 2)) * (2 * half / k)
    uv = np.clip(uv, -half, half)
    z = np.sqrt(radius ** 2 - (uv ** 2).sum(1)) - radius
    return np.column_stack([uv, z])


@pytest.fixture
def cap_points() -> np.ndarray:
    return sphere_cap_points()


@pytest.fixture
def trimesh_module():
    return trimesh


@pytest.fixture
def write_ply():
    """The :func:`write_points_ply` helper (tests cannot import conftest under importlib mode)."""
    return write_points_ply


@pytest.fixture
def make_cap():
    """The :func:`sphere_cap_points` helper."""
    return sphere_cap_points
