"""Terrain as a triangle mesh: for Foxglove's 3-D view (TriangleListPrimitive) and for mesh files.

Vertices sit at cell centres in the world frame (x east, y north, z = height, metres): vertex
(r, c) is at ``((c + 0.5) * cell, (r + 0.5) * cell, height[r, c])``, so the mesh is the
piecewise-planar surface through the samples that ``Terrain.height_at`` interpolates. Every grid
quad gives two triangles wound counter-clockwise seen from above, so face normals point up (+z).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from models.errors import InputError, checked_suffix
from models.terrain import Terrain

MESH_SUFFIXES = (".ply", ".stl", ".obj")


def _check_stride(stride: int) -> int:
    if not isinstance(stride, (int, np.integer)) or isinstance(stride, bool) or stride < 1:
        raise InputError(f"expected an integer >= 1, got {stride!r}", field="stride")
    return int(stride)


def _kept(n: int, stride: int) -> np.ndarray:
    """Pick indices 0, stride, 2*stride, ... and the last one, so the mesh spans the whole tile."""
    idx = np.arange(0, n, stride)
    return idx if idx[-1] == n - 1 else np.append(idx, n - 1)


def mesh_arrays(terrain: Terrain, *, stride: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Compute (vertices (N, 3) metres, faces (M, 3) int64) on every ``stride``-th cell centre.

    The last row and column are always kept. Vertex index = i * n_cols_kept + j for kept row i and
    kept column j.
    """
    stride = _check_stride(stride)
    rows, cols = terrain.shape
    ri, ci = _kept(rows, stride), _kept(cols, stride)
    cell = terrain.cell_size
    xx, yy = np.meshgrid((ci + 0.5) * cell, (ri + 0.5) * cell)
    zz = terrain.height[np.ix_(ri, ci)]
    vertices = np.column_stack([xx.ravel(), yy.ravel(), zz.ravel()])
    nr, nc = ri.size, ci.size
    v00 = (np.arange(nr - 1)[:, None] * nc + np.arange(nc - 1)[None, :]).ravel()
    v01, v10 = v00 + 1, v00 + nc  # east and north neighbours
    v11 = v10 + 1
    faces = np.concatenate([np.column_stack([v00, v01, v11]), np.column_stack([v00, v11, v10])]).astype(
        np.int64
    )
    return vertices, faces


def terrain_mesh(terrain: Terrain, *, stride: int = 1):
    """Build the terrain surface as a ``trimesh.Trimesh`` (world frame, metres, upward normals)."""
    import trimesh

    vertices, faces = mesh_arrays(terrain, stride=stride)
    return trimesh.Trimesh(vertices=vertices, faces=faces, process=False)


def height_colors(z: np.ndarray, *, alpha: float = 1.0) -> np.ndarray:
    """Map heights to RGBA in [0, 1] on a green-brown-white ramp (low to high), (N, 4) float32."""
    z = np.asarray(z, dtype=np.float64)
    span = float(z.max() - z.min()) if z.size else 0.0
    t = (z - z.min()) / span if span > 0 else np.zeros_like(z)
    stops = np.array([[0.18, 0.42, 0.20], [0.55, 0.45, 0.30], [0.95, 0.95, 0.95]])
    pos = np.array([0.0, 0.6, 1.0])
    rgb = np.column_stack([np.interp(t, pos, stops[:, k]) for k in range(3)])
    return np.column_stack([rgb, np.full(t.shape, alpha)]).astype(np.float32)


def triangle_list(
    terrain: Terrain, *, stride: int = 1, colors: bool = True
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Return (points (N, 3), indices (3M,) uint32, colors (N, 4) | None) for Foxglove.

    A TriangleListPrimitive reads ``indices`` in triples (0-1-2, 3-4-5, ...) into ``points``;
    ``colors`` are per point. Choose ``stride`` for big tiles (256 x 256 cells = 130 k triangles).
    """
    vertices, faces = mesh_arrays(terrain, stride=stride)
    cols = height_colors(vertices[:, 2]) if colors else None
    return vertices, faces.astype(np.uint32).ravel(), cols


def triangle_soup(terrain: Terrain, *, stride: int = 1) -> np.ndarray:
    """Return the unindexed triangle list, (3M, 3) metres: each consecutive triple is one face."""
    vertices, faces = mesh_arrays(terrain, stride=stride)
    return vertices[faces.ravel()]


def export(terrain: Terrain, path: str | Path, *, stride: int = 1) -> Path:
    """Write the terrain mesh to ``path`` (.ply, .stl or .obj by suffix); return the path."""
    p = Path(path)
    suffix = checked_suffix(p, MESH_SUFFIXES, "mesh", InputError)
    mesh = terrain_mesh(terrain, stride=stride)
    try:
        p.parent.mkdir(parents=True, exist_ok=True)
        mesh.export(p, file_type=suffix[1:])
    except OSError as exc:
        raise InputError(f"cannot write the mesh: {exc}", path=str(p)) from exc
    return p
