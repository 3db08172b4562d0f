"""Fast ray casting against MuJoCo heightfield geoms: a two-level grid march compiled with numba.

MuJoCo's ``mj_multiRay`` tests a ray against a heightfield by scanning the cells under the ray's footprint
inside the geom's bounding box, which costs about 7-70k rays/s against one 256 x 256 cell terrain (a VLP-16
at 10 Hz needs 288k rays/s). This module casts the same rays against *the same triangles*: it reads the
heightfields out of the compiled ``MjModel`` (``hfield_data``, ``hfield_size``, the geom pose), so both paths
see one surface, and walks each ray through the vertex lattice with a 2-D DDA (Amanatides & Woo) at two
levels: blocks of ``BLOCK`` x ``BLOCK`` lattice squares carry their maximum height, and a block whose height
the ray clears over its whole span is skipped; inside a block each square is skipped the same way, and the
two triangles of a square are intersected exactly. MuJoCo splits lattice square (i, j) along the diagonal
from vertex (i, j) to (i + 1, j + 1) (checked by a test against ``mj_ray``).

What it does not model: the prism's side walls and base (a ray starting above the surface inside the tile
leaves through the top; only rays from outside or below the tile could hit them).

API:
    ``HfieldSet.from_model(model, geom_ids) -> HfieldSet`` (the terrain geoms; ``World.terrain_geoms()``);
    ``HfieldSet.cast(origin (3,), dirs (n, 3) unit, max_range_m) -> (dist (n,), geom (n,))`` with
    ``dist = inf`` and ``geom = -1`` on a miss. ``BLOCK``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np
from numba import njit

from models.errors import InputError

BLOCK = 8
"""Lattice squares per side of a coarse block (its max height lets a ray skip the block)."""

_EPS_BARY = 1e-9  # barycentric tolerance: shared edges are hit by one of the two triangles


@njit(cache=True, inline="always")
def _tri(ox, oy, oz, dx, dy, dz, ax, ay, az, bx, by, bz, cx, cy, cz):
    """Moller-Trumbore: ray parameter of the hit on triangle abc, or inf."""
    e1x, e1y, e1z = bx - ax, by - ay, bz - az
    e2x, e2y, e2z = cx - ax, cy - ay, cz - az
    px = dy * e2z - dz * e2y
    py = dz * e2x - dx * e2z
    pz = dx * e2y - dy * e2x
    det = e1x * px + e1y * py + e1z * pz
    if abs(det) < 1e-14:
        return math.inf
    inv = 1.0 / det
    tx, ty, tz = ox - ax, oy - ay, oz - az
    u = (tx * px + ty * py + tz * pz) * inv
    if u < -_EPS_BARY or u > 1.0 + _EPS_BARY:
        return math.inf
    qx = ty * e1z - tz * e1y
    qy = tz * e1x - tx * e1z
    qz = tx * e1y - ty * e1x
    v = (dx * qx + dy * qy + dz * qz) * inv
    if v < -_EPS_BARY or u + v > 1.0 + _EPS_BARY:
        return math.inf
    t = (e2x * qx + e2y * qy + e2z * qz) * inv
    return t if t >= 0.0 else math.inf


@njit(cache=True)
def _square(z, ncol, i, j, x0, y0, hx, hy, ox, oy, oz, dx, dy, dz):
    """Nearest hit on the two triangles of lattice square (row i, col j); inf when none."""
    xa = x0 + j * hx
    xb = xa + hx
    ya = y0 + i * hy
    yb = ya + hy
    z00 = z[i * ncol + j]
    z01 = z[i * ncol + j + 1]
    z10 = z[(i + 1) * ncol + j]
    z11 = z[(i + 1) * ncol + j + 1]
    # triangle (i,j), (i,j+1), (i+1,j+1) and triangle (i,j), (i+1,j+1), (i+1,j)
    t1 = _tri(ox, oy, oz, dx, dy, dz, xa, ya, z00, xb, ya, z01, xb, yb, z11)
    t2 = _tri(ox, oy, oz, dx, dy, dz, xa, ya, z00, xb, yb, z11, xa, yb, z10)
    return min(t1, t2)


@njit(cache=True)
def _axis_setup(o, d, lo, h, idx):
    """DDA set-up along one axis: (step, t of the next boundary, t per cell)."""
    if d > 0.0:
        return 1, (lo + (idx + 1) * h - o) / d, h / d
    if d < 0.0:
        return -1, (lo + idx * h - o) / d, -h / d
    return 0, math.inf, math.inf


@njit(cache=True)
def _clamp(v, lo, hi):
    return lo if v < lo else (hi if v > hi else v)


@njit(cache=True)
def _dda_start(o, d, t, lo, h, first, last):
    """DDA entry along one axis just past ray parameter ``t`` (``lo``: axis origin, ``h``: cell, m).

    Returns (cell index clamped to first..last, step, t of the next boundary, t per cell).
    """
    idx = _clamp(math.floor((o + d * (t + 1e-9) - lo) / h), first, last)
    step, t_next, t_cell = _axis_setup(o, d, lo, h, idx)
    return idx, step, t_next, t_cell


@njit(cache=True)
def _advance(i, j, si, sj, ti, tj, di, dj):
    """One DDA step across the nearer cell boundary (a column step only when strictly nearer).

    ``i, j``: the cell; ``si, sj``: steps; ``ti, tj``: t of the next row and column boundary;
    ``di, dj``: t per cell. Returns (i, j, t at the boundary crossed, ti, tj).
    """
    if tj < ti:
        return i, j + sj, tj, ti, tj + dj
    return i + si, j, ti, ti + di, tj


@njit(cache=True)
def _z_low(oz, dz, ta, tb):
    """The lower of the ray's heights (m) at parameters ``ta`` and ``tb``."""
    za = oz + dz * ta
    zb = oz + dz * tb
    return za if za < zb else zb


@njit(cache=True)
def _march_block(z, ncol, r0, r1, c0, c1, x0, y0, hx, hy, ox, oy, oz, dx, dy, dz, ta, tb):
    """Walk the squares of rows r0..r1-1, cols c0..c1-1 from ray parameter ta to tb.

    Returns (t, square index) of the first hit, or (inf, -1). Squares with a NaN corner (no geom) are empty.
    """
    j, sx, tmx, tdx = _dda_start(ox, dx, ta, x0, hx, c0, c1 - 1)
    i, sy, tmy, tdy = _dda_start(oy, dy, ta, y0, hy, r0, r1 - 1)
    t = ta
    while True:
        tn = min(tmx, tmy, tb)
        zlow = _z_low(oz, dz, t, tn)
        zmax = max(
            max(z[i * ncol + j], z[i * ncol + j + 1]),
            max(z[(i + 1) * ncol + j], z[(i + 1) * ncol + j + 1]),
        )
        if zlow <= zmax + 1e-9:
            th = _square(z, ncol, i, j, x0, y0, hx, hy, ox, oy, oz, dx, dy, dz)
            if th < math.inf:
                return th, i * ncol + j
        if tn >= tb:
            return math.inf, -1
        i, j, t, tmy, tmx = _advance(i, j, sy, sx, tmy, tmx, tdy, tdx)
        if not (r0 <= i < r1 and c0 <= j < c1):
            return math.inf, -1


@njit(cache=True)
def _cast_one(z, bmax, nrow, ncol, nbr, nbc, sx_, sy_, zlo, zhi, ox, oy, oz, dx, dy, dz, tmax):
    """First hit (t, square index) of one ray (local frame) on one heightfield; (inf, -1) if none by tmax."""
    # clip to the box [-sx, sx] x [-sy, sy] x [zlo, zhi]
    t0 = 0.0
    t1 = tmax
    for o, d, lo, hi in ((ox, dx, -sx_, sx_), (oy, dy, -sy_, sy_), (oz, dz, zlo, zhi)):
        if d == 0.0:
            if o < lo or o > hi:
                return math.inf, -1
        else:
            ta = (lo - o) / d
            tb = (hi - o) / d
            if ta > tb:
                ta, tb = tb, ta
            t0 = max(t0, ta)
            t1 = min(t1, tb)
            if t0 > t1:
                return math.inf, -1
    hx = 2.0 * sx_ / (ncol - 1)
    hy = 2.0 * sy_ / (nrow - 1)
    bx = hx * BLOCK
    by = hy * BLOCK
    x0 = -sx_
    y0 = -sy_
    bj, stx, tmx, tdx = _dda_start(ox, dx, t0, x0, bx, 0, nbc - 1)
    bi, sty, tmy, tdy = _dda_start(oy, dy, t0, y0, by, 0, nbr - 1)
    t = t0
    while True:
        tn = min(tmx, tmy, t1)
        zlow = _z_low(oz, dz, t, tn)
        if zlow <= bmax[bi * nbc + bj] + 1e-9:
            r0 = bi * BLOCK
            c0 = bj * BLOCK
            r1 = min(r0 + BLOCK, nrow - 1)
            c1 = min(c0 + BLOCK, ncol - 1)
            th, sq = _march_block(z, ncol, r0, r1, c0, c1, x0, y0, hx, hy, ox, oy, oz, dx, dy, dz, t, tn)
            if th < math.inf:
                return th, sq
        if tn >= t1:
            return math.inf, -1
        bi, bj, t, tmy, tmx = _advance(bi, bj, sty, stx, tmy, tmx, tdy, tdx)
        if not (0 <= bi < nbr and 0 <= bj < nbc):
            return math.inf, -1


@njit(cache=True)
def _cast_all(origin, dirs, tmax, zdat, zadr, bdat, badr, odat, dims, box, pos, rot, out_t, out_g):
    """Cast every ray against every heightfield; nearest hit per ray."""
    n = dirs.shape[0]
    for k in range(n):
        out_t[k] = math.inf
        out_g[k] = -1
    for h in range(dims.shape[0]):
        nrow, ncol, nbr, nbc = dims[h, 0], dims[h, 1], dims[h, 2], dims[h, 3]
        z = zdat[zadr[h] : zadr[h] + nrow * ncol]
        bmax = bdat[badr[h] : badr[h] + nbr * nbc]
        owner = odat[zadr[h] : zadr[h] + nrow * ncol]
        # origin in the geom frame: R^T (o - p)
        rx, ry, rz = origin[0] - pos[h, 0], origin[1] - pos[h, 1], origin[2] - pos[h, 2]
        ox = rot[h, 0] * rx + rot[h, 3] * ry + rot[h, 6] * rz
        oy = rot[h, 1] * rx + rot[h, 4] * ry + rot[h, 7] * rz
        oz = rot[h, 2] * rx + rot[h, 5] * ry + rot[h, 8] * rz
        for k in range(n):
            wx, wy, wz = dirs[k, 0], dirs[k, 1], dirs[k, 2]
            dx = rot[h, 0] * wx + rot[h, 3] * wy + rot[h, 6] * wz
            dy = rot[h, 1] * wx + rot[h, 4] * wy + rot[h, 7] * wz
            dz = rot[h, 2] * wx + rot[h, 5] * wy + rot[h, 8] * wz
            lim = min(tmax, out_t[k])
            t, sq = _cast_one(
                z,
                bmax,
                nrow,
                ncol,
                nbr,
                nbc,
                box[h, 0],
                box[h, 1],
                box[h, 2],
                box[h, 3],
                ox,
                oy,
                oz,
                dx,
                dy,
                dz,
                lim,
            )
            if t < out_t[k]:
                out_t[k] = t
                out_g[k] = owner[sq]


@dataclass(frozen=True)
class _Lattice:
    """One vertex lattice in its own frame: heights (nrow, ncol) m (NaN = no surface), square owners."""

    z: np.ndarray
    owner: np.ndarray  # (nrow, ncol) int32 geom id of square (i, j) (last row/col unused)
    half: tuple[float, float]
    pos: np.ndarray  # (3,)
    rot: np.ndarray  # (9,)


def _geom_lattice(model: mujoco.MjModel, g: int, pos: np.ndarray, rot: np.ndarray) -> _Lattice:
    hf = int(model.geom_dataid[g])
    nrow, ncol = int(model.hfield_nrow[hf]), int(model.hfield_ncol[hf])
    adr = int(model.hfield_adr[hf])
    size = model.hfield_size[hf]
    z = model.hfield_data[adr : adr + nrow * ncol].astype(np.float64).reshape(nrow, ncol) * float(size[2])
    owner = np.full((nrow, ncol), g, dtype=np.int32)
    half = (float(size[0]), float(size[1]))
    return _Lattice(z, owner, half, pos.astype(np.float64), rot.astype(np.float64))


def _merge(lats: list[_Lattice]) -> _Lattice | None:
    """One world-frame lattice from axis-aligned tiles on a common vertex grid, or None when they are not."""
    if len(lats) < 2:
        return None
    if any(not np.allclose(la.rot, np.eye(3).ravel(), atol=1e-12) for la in lats):
        return None
    hx = [2 * la.half[0] / (la.z.shape[1] - 1) for la in lats]
    hy = [2 * la.half[1] / (la.z.shape[0] - 1) for la in lats]
    if max(hx) - min(hx) > 1e-9 * max(hx) or max(hy) - min(hy) > 1e-9 * max(hy):
        return None
    hx, hy = hx[0], hy[0]
    x_lo = min(la.pos[0] - la.half[0] for la in lats)
    y_lo = min(la.pos[1] - la.half[1] for la in lats)
    offs = []
    for la in lats:
        fj = (la.pos[0] - la.half[0] - x_lo) / hx
        fi = (la.pos[1] - la.half[1] - y_lo) / hy
        if abs(fj - round(fj)) > 1e-6 or abs(fi - round(fi)) > 1e-6:
            return None
        offs.append((round(fi), round(fj)))
    nrow = max(i + la.z.shape[0] for (i, _), la in zip(offs, lats, strict=True))
    ncol = max(j + la.z.shape[1] for (_, j), la in zip(offs, lats, strict=True))
    z = np.full((nrow, ncol), np.nan)
    owner = np.full((nrow, ncol), -1, dtype=np.int32)
    sq = np.zeros((nrow, ncol), dtype=bool)  # squares already claimed
    for (i, j), la in zip(offs, lats, strict=True):
        r, c = la.z.shape
        zw = la.z + la.pos[2]
        block = z[i : i + r, j : j + c]
        if np.any(np.abs(np.where(np.isnan(block), zw, block) - zw) > 1e-4):
            return None  # overlapping tiles disagree: cast them one by one
        z[i : i + r, j : j + c] = zw
        own = sq[i : i + r - 1, j : j + c - 1]
        if own.any():
            return None  # tiles overlap in area, not just along edges
        sq[i : i + r - 1, j : j + c - 1] = True
        owner[i : i + r - 1, j : j + c - 1] = la.owner[:-1, :-1]
    # a square exists only where a tile covers it: blank the corners of uncovered squares' surface
    zq = z.copy()
    covered_vertex = np.zeros_like(sq)
    covered_vertex[:-1, :-1] |= sq[:-1, :-1]
    covered_vertex[1:, :-1] |= sq[:-1, :-1]
    covered_vertex[:-1, 1:] |= sq[:-1, :-1]
    covered_vertex[1:, 1:] |= sq[:-1, :-1]
    zq[~covered_vertex] = np.nan
    half = (0.5 * (ncol - 1) * hx, 0.5 * (nrow - 1) * hy)
    pos = np.array([x_lo + half[0], y_lo + half[1], 0.0])
    return _Lattice(zq, owner, half, pos, np.eye(3).ravel())


@dataclass
class HfieldSet:
    """The heightfield geoms of a model, flattened for the numba kernel (metres, geom frames).

    Tiles on one axis-aligned vertex grid (models.hfield's ``tile_cells``) are merged into one lattice so a
    ray walks the terrain once instead of clipping against every tile; ``merged`` says whether that held.
    """

    geoms: np.ndarray  # (G,) int32 geom ids cast against
    merged: bool
    dims: np.ndarray  # (H, 4) int64: nrow, ncol, block rows, block cols
    box: np.ndarray  # (H, 4): half sizes x, y and the surface's z range (lattice frame)
    zdat: np.ndarray  # concatenated vertex heights (lattice frame, metres; NaN = no surface)
    zadr: np.ndarray
    bdat: np.ndarray  # concatenated block max heights
    badr: np.ndarray
    odat: np.ndarray  # concatenated square owners (geom ids), addressed like zdat
    pos: np.ndarray  # (H, 3) lattice origin (centre), world
    rot: np.ndarray  # (H, 9) world-from-lattice rotation, row-major

    @classmethod
    def from_model(cls, model: mujoco.MjModel, geom_ids: np.ndarray, data: mujoco.MjData) -> HfieldSet:
        """Read the heightfields of ``geom_ids`` (all hfield geoms) at their poses in ``data``."""
        ids = np.asarray(geom_ids, dtype=np.int32).ravel()
        if ids.size == 0:
            raise InputError("no heightfield geoms to cast against", field="geom_ids")
        lats = []
        for g in ids:
            if int(model.geom_type[g]) != int(mujoco.mjtGeom.mjGEOM_HFIELD):
                name = model.geom(int(g)).name
                raise InputError(f"geom {int(g)} ({name!r}) is not a heightfield", field="geom_ids")
            lats.append(_geom_lattice(model, int(g), data.geom_xpos[g], data.geom_xmat[g]))
        merged = _merge(lats)
        if merged is not None:
            lats = [merged]
        dims, box, zs, bs, os_ = [], [], [], [], []
        for la in lats:
            nrow, ncol = la.z.shape
            nbr = -(-(nrow - 1) // BLOCK)
            nbc = -(-(ncol - 1) // BLOCK)
            bm = np.full((nbr, nbc), -np.inf)
            for bi in range(nbr):
                rs = slice(bi * BLOCK, min(bi * BLOCK + BLOCK, nrow - 1) + 1)
                for bj in range(nbc):
                    cs = slice(bj * BLOCK, min(bj * BLOCK + BLOCK, ncol - 1) + 1)
                    blk = la.z[rs, cs]
                    if np.isfinite(blk).any():
                        bm[bi, bj] = np.nanmax(blk)
            dims.append((nrow, ncol, nbr, nbc))
            box.append((la.half[0], la.half[1], float(np.nanmin(la.z)), float(np.nanmax(la.z))))
            zs.append(la.z.ravel())
            bs.append(bm.ravel())
            os_.append(la.owner.ravel())
        zadr = np.cumsum([0] + [len(z) for z in zs[:-1]]).astype(np.int64)
        badr = np.cumsum([0] + [len(b) for b in bs[:-1]]).astype(np.int64)
        return cls(
            geoms=ids,
            merged=merged is not None,
            dims=np.asarray(dims, dtype=np.int64),
            box=np.asarray(box, dtype=np.float64),
            zdat=np.concatenate(zs),
            zadr=zadr,
            bdat=np.concatenate(bs),
            badr=badr,
            odat=np.concatenate(os_).astype(np.int32),
            pos=np.array([la.pos for la in lats]),
            rot=np.array([la.rot for la in lats]),
        )

    def cast(self, origin: np.ndarray, dirs: np.ndarray, max_range_m: float) -> tuple[np.ndarray, np.ndarray]:
        """Nearest hit distance (metres; inf on a miss) and geom id (-1) of each unit ray from ``origin``."""
        o = np.ascontiguousarray(origin, dtype=np.float64).reshape(3)
        d = np.ascontiguousarray(dirs, dtype=np.float64).reshape(-1, 3)
        out_t = np.empty(d.shape[0])
        out_g = np.empty(d.shape[0], dtype=np.int32)
        _cast_all(
            o,
            d,
            float(max_range_m),
            self.zdat,
            self.zadr,
            self.bdat,
            self.badr,
            self.odat,
            self.dims,
            self.box,
            self.pos,
            self.rot,
            out_t,
            out_g,
        )
        return out_t, out_g
