"""Multi-level ray sampling for the stereo renderer: Embree casts the primary and shadow
rays of a coarse grid of pixels, and each pixel between reuses its neighbours' answers
when they agree, else gets its own ray.

Primary rays: a pixel between two (or four) cast neighbours that hit the same geometry
at similar depths is intersected, in float64, with exactly the triangles those
neighbours hit; the nearest hit is the pixel's hit (on the terrain, a height field
seen from above, the first one found), its depth that triangle's exact ray parameter,
its normal the triangle's. When none of them is hit (a triangle edge,
a silhouette, the sky) the pixel is cast. What this can miss is an occluder that fits
between the coarsest rays (under 2^LEVELS pixels across) in front of a continuous
surface.

Shadow rays: a pixel whose cast neighbours all face the Sun and agree on being lit (or
shadowed), and whose depth lies within theirs, takes that answer; a disagreement (a
shadow edge) or a depth step gets its own shadow ray. A shadow under 2^LEVELS pixels
across can be missed.

Both are applied level by level: rays are cast every 2^LEVELS pixels, those fill the
pixels half way between (every 2^(LEVELS - 1)), casting where they cannot, and so on
down to every pixel. LEVELS = 2 casts a quarter to a third of the rays; 3 saves another 5 %
of the render time but misses twice as many details. `benchmarks/render_stereo.py`
compares the render time and the images with `ray_reuse=False` (one ray of each kind
per pixel): 0.005 % of the 640 x 480 pixels off in depth by over 1 mm, 0.05 % by over
2 grey levels.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numpy.typing import NDArray

F32 = NDArray[np.float32]
F64 = NDArray[np.float64]
I64 = NDArray[np.int64]

MAX_DEPTH_RATIO = 1.1  # neighbours further apart in depth than this: a silhouette, cast
LEVELS = 2  # rays cast every 2^LEVELS pixels, then filled at every 2^(LEVELS - 1), ... 1


def combined_mesh(meshes: list[tuple[F32, I64]]) -> tuple[F32, I64, int]:
    """The scene's terrain (geometry 0) and obstacles (geometry 1, may be absent) as
    one vertex array and its triangles, and the index of the obstacles' first triangle."""
    v0, f0 = meshes[0]
    v1, f1 = meshes[1] if len(meshes) > 1 else (np.zeros((0, 3), np.float32), np.zeros((0, 3)))
    return (
        np.concatenate([v0, v1]).astype(np.float32),
        np.concatenate([f0, f1 + len(v0)]).astype(np.int64),
        len(f0),
    )


@njit(cache=True)
def _corners(vertices: F32, triangles: I64, prim: int, out: F64, k: int, i: int, j: int) -> None:
    """out[k, i, j, :9] = the triangle's first vertex and its two edges from it
    (float64)."""
    a, b, c = triangles[prim, 0], triangles[prim, 1], triangles[prim, 2]
    for e in range(3):
        out[k, i, j, e] = vertices[a, e]
        out[k, i, j, 3 + e] = vertices[b, e] - out[k, i, j, e]
        out[k, i, j, 6 + e] = vertices[c, e] - out[k, i, j, e]


@njit(cache=True)
def _triangle_t(
    ox: float,
    oy: float,
    oz: float,
    dx: float,
    dy: float,
    dz: float,
    tri: F64,
    k: int,
    i: int,
    j: int,
) -> float:
    """Ray parameter of the ray's hit on the triangle tri[k, i, j] (`_corners`;
    Moller-Trumbore, float64), inf when it misses the triangle or meets it behind the
    origin. (Indices rather than a view: no array is made per test.)"""
    ax, ay, az = tri[k, i, j, 0], tri[k, i, j, 1], tri[k, i, j, 2]
    e1x, e1y, e1z = tri[k, i, j, 3], tri[k, i, j, 4], tri[k, i, j, 5]
    e2x, e2y, e2z = tri[k, i, j, 6], tri[k, i, j, 7], tri[k, i, j, 8]
    px, py, pz = dy * e2z - dz * e2y, dz * e2x - dx * e2z, dx * e2y - dy * e2x
    det = e1x * px + e1y * py + e1z * pz
    if abs(det) < 1e-20:
        return np.inf
    inv = 1.0 / det
    sx, sy, sz = ox - ax, oy - ay, oz - az
    u = (sx * px + sy * py + sz * pz) * inv
    if u < 0.0 or u > 1.0:
        return np.inf
    qx, qy, qz = sy * e1z - sz * e1y, sz * e1x - sx * e1z, sx * e1y - sy * e1x
    v = (dx * qx + dy * qy + dz * qz) * inv
    if v < 0.0 or u + v > 1.0:
        return np.inf
    t = (e2x * qx + e2y * qy + e2z * qz) * inv
    return t if t > 0.0 else np.inf


@njit(cache=True)
def _neighbours(r: int, c: int, hc: int, wc: int) -> tuple[int, int, int, int, bool]:
    """Coarse rows r0, r1 and columns c0, c1 bracketing fine pixel (r, c) (coarse k is
    fine 2k); False when the pixel lies past the last coarse row or column."""
    r0, r1 = r // 2, (r + 1) // 2
    c0, c1 = c // 2, (c + 1) // 2
    return r0, r1, c0, c1, r1 < hc and c1 < wc


@njit(cache=True)
def coarse_rays(rays: F32, out: F32) -> None:
    """The rays of the even rows and columns of rays (C, H, W, 6) into out (C, Hc, Wc, 6)."""
    for k in range(out.shape[0]):
        for i in range(out.shape[1]):
            for j in range(out.shape[2]):
                for q in range(6):
                    out[k, i, j, q] = rays[k, 2 * i, 2 * j, q]


@njit(cache=True)
def fill_primary(
    rays: F32,
    t_c: F32,
    n_c: F32,
    g_c: NDArray[np.uint32],
    p_c: NDArray[np.uint32],
    vertices: F32,
    triangles: I64,
    obstacle_offset: int,
    t: F32,
    normals: F32,
    ids: NDArray[np.uint32],
    prims: NDArray[np.uint32],
    fallback: I64,
) -> int:
    """Hits (t, normals, ids, prims: Embree's per-ray answers, as (C, H, W) images) of
    every pixel of rays (C, H, W, 6) from the coarse casts (t_c, n_c, g_c, p_c:
    (C, Hc, Wc)): the nearest hit among the neighbours' triangles (the first on the
    terrain). `vertices` and `triangles` hold the terrain's then the
    obstacles' (`combined_mesh`), whose triangles start at `obstacle_offset`. Pixels
    needing their own ray are listed by flat index in the first rows of `fallback`;
    returns how many."""
    n_cam, h, w = t.shape
    hc, wc = t_c.shape[1], t_c.shape[2]
    # each coarse hit's triangle, gathered once: fine pixels then read their
    # neighbours' triangles from this grid instead of the scattered mesh arrays
    tri_c = np.empty((n_cam, hc, wc, 9))
    prim_c = np.full((n_cam, hc, wc), -1, dtype=np.int64)
    for k in range(n_cam):
        for i in range(hc):
            for j in range(wc):
                if np.isfinite(t_c[k, i, j]):
                    base = 0 if g_c[k, i, j] == 0 else obstacle_offset
                    prim_c[k, i, j] = base + p_c[k, i, j]
                    _corners(vertices, triangles, prim_c[k, i, j], tri_c, k, i, j)
    rows = np.empty(4, dtype=np.int64)
    cols = np.empty(4, dtype=np.int64)
    m = 0
    for k in range(n_cam):
        for r in range(h):
            for c in range(w):
                if r % 2 == 0 and c % 2 == 0:
                    i, j = r // 2, c // 2
                    t[k, r, c] = t_c[k, i, j]
                    normals[k, r, c, 0] = n_c[k, i, j, 0]
                    normals[k, r, c, 1] = n_c[k, i, j, 1]
                    normals[k, r, c, 2] = n_c[k, i, j, 2]
                    ids[k, r, c] = g_c[k, i, j]
                    prims[k, r, c] = p_c[k, i, j]
                    continue
                r0, r1, c0, c1, ok = _neighbours(r, c, hc, wc)
                rows[0], rows[1], rows[2], rows[3] = r0, r0, r1, r1
                cols[0], cols[1], cols[2], cols[3] = c0, c1, c0, c1
                g = g_c[k, r0, c0] if ok else 0
                if ok:
                    t_lo, t_hi = np.inf, 0.0
                    for q in range(4):
                        tn = t_c[k, rows[q], cols[q]]
                        ok = ok and np.isfinite(tn) and g_c[k, rows[q], cols[q]] == g
                        t_lo, t_hi = min(t_lo, tn), max(t_hi, tn)
                    ok = ok and t_hi <= MAX_DEPTH_RATIO * t_lo
                best, bq = np.inf, -1
                if ok:
                    ox, oy, oz = rays[k, r, c, 0], rays[k, r, c, 1], rays[k, r, c, 2]
                    dx, dy, dz = rays[k, r, c, 3], rays[k, r, c, 4], rays[k, r, c, 5]
                    # the neighbours' triangles, each once; on the terrain (a height
                    # field seen from above, at depths within MAX_DEPTH_RATIO) the first
                    # hit is the hit, on obstacles the nearest
                    for q in range(4):
                        prim = prim_c[k, rows[q], cols[q]]
                        repeated = bq >= 0 and g == 0
                        for e in range(q):
                            repeated = repeated or prim_c[k, rows[e], cols[e]] == prim
                        if not repeated:
                            tt = _triangle_t(ox, oy, oz, dx, dy, dz, tri_c, k, rows[q], cols[q])
                            if tt < best:
                                best, bq = tt, q
                if bq < 0:
                    fallback[m] = (k * h + r) * w + c
                    m += 1
                    continue
                i, j = rows[bq], cols[bq]
                t[k, r, c] = best
                normals[k, r, c, 0] = n_c[k, i, j, 0]
                normals[k, r, c, 1] = n_c[k, i, j, 1]
                normals[k, r, c, 2] = n_c[k, i, j, 2]
                ids[k, r, c] = g
                prims[k, r, c] = p_c[k, i, j]
    return m


@njit(cache=True)
def gather_rays(rays: F32, index: I64, n: int, out: F32) -> None:
    """Rows index[:n] of rays (N, 6) into the first rows of out."""
    for q in range(n):
        for e in range(6):
            out[q, e] = rays[index[q], e]


@njit(cache=True)
def fill_shadows(
    cos_sun: NDArray[np.float64],
    lit_c: NDArray[np.int8],
    t: F32,
    fallback: I64,
) -> int:
    """Shadows of the non-coarse pixels of cos_sun (C, H, W), in place (0 where shadowed),
    from lit_c (C, Hc, Wc: 1 lit, 0 shadowed, -1 not facing the Sun): a pixel facing the
    Sun whose neighbours agree, and whose depth (t, (C, H, W)) lies within their depths'
    span widened by `MAX_DEPTH_RATIO`, takes their answer; the others are listed in
    `fallback` (flat indices); returns how many."""
    n_cam, h, w = cos_sun.shape
    hc, wc = lit_c.shape[1], lit_c.shape[2]
    m = 0
    for k in range(n_cam):
        for r in range(h):
            for c in range(w):
                if (r % 2 == 0 and c % 2 == 0) or cos_sun[k, r, c] <= 0.0:
                    continue
                r0, r1, c0, c1, ok = _neighbours(r, c, hc, wc)
                if ok:
                    first = lit_c[k, r0, c0]
                    t_lo, t_hi = np.inf, 0.0
                    for i in (r0, r1):
                        for j in (c0, c1):
                            ok = ok and lit_c[k, i, j] == first
                            t_lo, t_hi = (
                                min(t_lo, t[k, 2 * i, 2 * j]),
                                max(t_hi, t[k, 2 * i, 2 * j]),
                            )
                    tp = t[k, r, c]
                    ok = ok and first >= 0 and MAX_DEPTH_RATIO * tp >= t_lo
                    ok = ok and tp <= MAX_DEPTH_RATIO * t_hi
                if not ok:
                    fallback[m] = (k * h + r) * w + c
                    m += 1
                elif first == 0:
                    cos_sun[k, r, c] = 0.0
    return m
