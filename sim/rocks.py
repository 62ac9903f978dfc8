"""Rocks of the physics world: seeded convex bodies scattered on a DEM.

The paper's Devon Island terrain is "compacted soil with rocks under 20 cm
everywhere, and sparse boulders" (section 3.1). Rock diameters follow the shape
of the Golombek-Rapp cumulative fractional area model used for Mars and
Earth rock fields (Golombek & Rapp 1997, JGR 102(E2); Golombek et al. 2003):
the fraction of ground covered by rocks of diameter >= D is F(D) = k exp(-q D)
with q = 1.79 + 0.152 / k, so the number density of diameter D is
n(D) = -dF/dD / (pi D^2 / 4), proportional to exp(-q D) / D^2. A rock's height
is about half its diameter (the same papers' height-diameter ratio, 0.5).

Two populations share that law: small rocks (diameter up to 0.38 m, so height
under 20 cm) and a `boulder_fraction` of boulders (0.6 m to 2 m across, 0.3 m
to 1 m tall). The count is `density_per_m2` when given; otherwise it follows
from the rock abundance k: the area fraction covered by small rocks,
F(D_min) - F(D_max), divided by their mean footprint pi E[D^2] / 4 (k = 0.05,
*assumed*: moderately rocky, between the Viking 1 site's ~7 % and a benign plain,
gives ~2.4 rocks of 6 cm and up per m^2, covering ~3 % of the ground).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import ConvexHull, cKDTree
from sunsync.datasets.terrain import Dem

FloatArray = NDArray[np.float64]

HEIGHT_PER_DIAMETER = 0.5  # Golombek et al. 2003: rock height about half its diameter
EMBED_FRACTION = 0.15  # part of the rock's height buried below the ground (assumed)
SMALL_DIAMETER_M = (0.06, 0.38)  # height <= 0.19 m: "rocks under 20 cm everywhere"
BOULDER_DIAMETER_M = (0.6, 2.0)  # sparse boulders, 0.3 m to 1 m tall (assumed)
HULL_POINTS = 20  # points sampled per rock form before the convex hull
FORM_COUNT = 32  # rock forms in the library
FORM_SEED = 20010719  # the library is fixed (the rocks' placement is seeded per world)
DIAMETER_STEP_M = 0.01  # diameters are whole centimetres, so shapes repeat


@dataclass(frozen=True, eq=False)
class Rocks:
    """Rocks in `map`: base centre on the ground, height above the local
    ground, horizontal bounding radius, and convex hull vertices (map frame)."""

    centres_m: FloatArray  # (N, 3) base centre on the ground
    heights_m: FloatArray  # (N,) top above the local ground
    radii_m: FloatArray  # (N,) horizontal bounding radius about the centre
    hulls_m: tuple[FloatArray, ...]  # per rock (K, 3) convex hull vertices
    form_index: NDArray[np.intp]  # (N,) which of `rock_forms()` each rock is
    diameters_m: FloatArray  # (N,) the form's scale (whole centimetres)
    yaws_rad: FloatArray  # (N,) the form's turn about z
    _tree: cKDTree = field(init=False, repr=False)

    def __post_init__(self) -> None:
        centres = np.asarray(self.centres_m, dtype=np.float64).reshape(-1, 3)
        n = len(centres)
        if not (len(self.heights_m) == len(self.radii_m) == len(self.hulls_m) == n):
            raise ValueError(
                f"Rocks: {n} centres but {len(self.heights_m)} heights, "
                f"{len(self.radii_m)} radii, {len(self.hulls_m)} hulls; they must match"
            )
        object.__setattr__(self, "centres_m", centres)
        object.__setattr__(self, "heights_m", np.asarray(self.heights_m, dtype=np.float64))
        object.__setattr__(self, "radii_m", np.asarray(self.radii_m, dtype=np.float64))
        object.__setattr__(self, "form_index", np.asarray(self.form_index, dtype=np.intp))
        object.__setattr__(self, "diameters_m", np.asarray(self.diameters_m, dtype=np.float64))
        object.__setattr__(self, "yaws_rad", np.asarray(self.yaws_rad, dtype=np.float64))
        object.__setattr__(self, "_tree", cKDTree(centres[:, :2] if n else np.zeros((0, 2))))

    def __len__(self) -> int:
        return len(self.centres_m)

    def triangles(self, i: int) -> NDArray[np.intp]:
        """(M, 3) vertex indices into `hulls_m[i]` of its hull's faces, wound
        counter-clockwise seen from outside (outward normals)."""
        return hull_faces(self.hulls_m[i])

    def mesh(self) -> tuple[FloatArray, NDArray[np.intp]]:
        """All hulls as one mesh: stacked vertices (sum K, 3) in map and outward
        triangles indexing them, rock by rock in order. A rock's hull is its form
        under a scale of positive factors, a turn and a shift (`scatter_rocks`), an
        affine map that keeps the hull's faces and their winding, so the faces are
        computed once per form and offset per rock (12.5k rocks: ~20 ms, not ~2.6 s)."""
        if len(self) == 0:
            return np.zeros((0, 3)), np.zeros((0, 3), dtype=np.intp)
        faces_of = {
            int(f): hull_faces(self.hulls_m[int(np.argmax(self.form_index == f))])
            for f in np.unique(self.form_index)
        }
        counts = np.array([len(h) for h in self.hulls_m])
        offsets = np.concatenate([[0], np.cumsum(counts)[:-1]])
        per_rock = [faces_of[int(f)] for f in self.form_index]
        n_faces = np.array([len(f) for f in per_rock])
        triangles = np.concatenate(per_rock) + np.repeat(offsets, n_faces)[:, None]
        return np.concatenate(self.hulls_m), triangles

    def within(self, xy_m: ArrayLike, radius_m: float) -> NDArray[np.intp]:
        """Sorted indices of the rocks whose bounding disc meets the disc of
        `radius_m` about `xy_m`."""
        if len(self) == 0:
            return np.zeros(0, dtype=np.intp)
        xy = np.asarray(xy_m, dtype=np.float64).reshape(2)
        reach = float(radius_m) + float(self.radii_m.max())
        near = np.asarray(self._tree.query_ball_point(xy, reach), dtype=np.intp)
        gap = np.hypot(*(self.centres_m[near, :2] - xy).T) - self.radii_m[near]
        return np.sort(near[gap <= radius_m])

    def subset(self, index: NDArray[np.intp]) -> Rocks:
        """The rocks at `index`, in that order."""
        return Rocks(
            self.centres_m[index],
            self.heights_m[index],
            self.radii_m[index],
            tuple(self.hulls_m[int(i)] for i in index),
            self.form_index[index],
            self.diameters_m[index],
            self.yaws_rad[index],
        )

    @classmethod
    def concatenate(cls, parts: list[Rocks]) -> Rocks:
        """All rocks of `parts`, in order."""
        if not parts:
            return empty_rocks()
        return cls(
            np.concatenate([p.centres_m for p in parts]).reshape(-1, 3),
            np.concatenate([p.heights_m for p in parts]),
            np.concatenate([p.radii_m for p in parts]),
            tuple(h for p in parts for h in p.hulls_m),
            np.concatenate([p.form_index for p in parts]),
            np.concatenate([p.diameters_m for p in parts]),
            np.concatenate([p.yaws_rad for p in parts]),
        )


def hull_faces(vertices_m: FloatArray) -> NDArray[np.intp]:
    """(M, 3) indices of the convex hull's faces of `vertices_m` (all on the hull),
    wound counter-clockwise seen from outside (outward normals)."""
    faces = np.asarray(ConvexHull(vertices_m).simplices, dtype=np.intp)
    a, b, c = (vertices_m[faces[:, k]] for k in range(3))
    normal = np.cross(b - a, c - a)
    inward = np.einsum("ij,ij->i", normal, a - vertices_m.mean(axis=0)) < 0.0
    faces[inward] = faces[inward][:, ::-1]
    return faces


def empty_rocks() -> Rocks:
    z = np.zeros(0)
    return Rocks(np.zeros((0, 3)), z, z, (), np.zeros(0, dtype=np.intp), z, z)


def sample_diameters_m(
    rng: np.random.Generator,
    n: int,
    span_m: tuple[float, float],
    rock_abundance_k: float = 0.05,
) -> FloatArray:
    """`n` diameters in `span_m` with density proportional to exp(-q D) / D^2,
    q = 1.79 + 0.152 / k (Golombek-Rapp), by inverse transform on a fine grid."""
    q = 1.79 + 0.152 / rock_abundance_k
    d = np.linspace(span_m[0], span_m[1], 2048)
    pdf = np.exp(-q * d) / d**2
    cdf = np.concatenate([[0.0], np.cumsum(0.5 * (pdf[1:] + pdf[:-1]) * np.diff(d))])
    return np.asarray(np.interp(rng.random(n), cdf / cdf[-1], d), dtype=np.float64)


def golombek_density_per_m2(span_m: tuple[float, float], rock_abundance_k: float) -> float:
    """Number of rocks per m^2 with diameters in `span_m` under the Golombek-Rapp
    model of abundance k: covered fraction over mean footprint."""
    q = 1.79 + 0.152 / rock_abundance_k
    d = np.linspace(span_m[0], span_m[1], 4096)
    n = np.exp(-q * d) / d**2
    mean_d2 = np.trapezoid(n * d**2, d) / np.trapezoid(n, d)
    covered = rock_abundance_k * (np.exp(-q * span_m[0]) - np.exp(-q * span_m[1]))
    return float(covered / (np.pi / 4 * mean_d2))


def rock_forms(n_forms: int = FORM_COUNT) -> tuple[FloatArray, ...]:
    """The library of rock forms: convex hull vertices of unit rocks (diameter 1
    along x, height 1, base at the origin, EMBED_FRACTION buried below it), each
    a squashed, jittered ellipsoid. Every rock is one form scaled to its size and
    turned to its yaw, so the physics world shares one collision shape per
    (form, size) instead of one per rock. A pure function of FORM_SEED."""
    rng = np.random.default_rng(FORM_SEED)
    forms = []
    for _ in range(n_forms):  # a few dozen forms, once per world
        u = rng.normal(size=(HULL_POINTS, 3))
        u /= np.linalg.norm(u, axis=1, keepdims=True)
        u *= rng.uniform(0.8, 1.0, size=(HULL_POINTS, 1))
        aspect = rng.uniform(0.7, 1.0)  # horizontal elongation (assumed)
        p = u * np.array([0.5, 0.5 * aspect, 1.0])
        p[:, 2] = (p[:, 2] - p[:, 2].min()) / np.ptp(p[:, 2]) * (1.0 + EMBED_FRACTION)
        p[:, 2] -= EMBED_FRACTION
        forms.append(np.asarray(p[ConvexHull(p).vertices], dtype=np.float64))
    return tuple(forms)


def form_vertices_m(form: FloatArray, diameter_m: float) -> FloatArray:
    """A form scaled to a rock of `diameter_m` (height HEIGHT_PER_DIAMETER x it),
    in the rock's own frame (base centre at the origin, no yaw)."""
    return np.asarray(form * np.array([diameter_m, diameter_m, HEIGHT_PER_DIAMETER * diameter_m]))


def scatter_rocks(
    dem: Dem,
    rng: np.random.Generator,
    density_per_m2: float | None = None,
    *,
    boulder_fraction: float = 0.002,
    rock_abundance_k: float = 0.05,
    keep_clear_xy_m: tuple[float, float] | None = None,
    keep_clear_radius_m: float = 0.0,
) -> Rocks:
    """Scatter a Poisson number of rocks (mean `density_per_m2` x area; None:
    the Golombek density of abundance `rock_abundance_k`) uniformly over the
    DEM's valid cells; `boulder_fraction` of them are boulders. Rocks whose
    footprint meets the disc `keep_clear_radius_m` about `keep_clear_xy_m` (for
    example the rover's start) are left out.
    """
    if density_per_m2 is None:
        density_per_m2 = golombek_density_per_m2(SMALL_DIAMETER_M, rock_abundance_k)
    if not (np.isfinite(density_per_m2) and density_per_m2 >= 0.0):
        raise ValueError(f"scatter_rocks density_per_m2={density_per_m2!r} must be >= 0")
    if not 0.0 <= boulder_fraction <= 1.0:
        raise ValueError(f"scatter_rocks boulder_fraction={boulder_fraction!r} not in [0, 1]")
    xmin, xmax, ymin, ymax = dem.extent_xy_m
    n = int(rng.poisson(density_per_m2 * (xmax - xmin) * (ymax - ymin)))
    xy = np.column_stack([rng.uniform(xmin, xmax, n), rng.uniform(ymin, ymax, n)])
    boulder = rng.random(n) < boulder_fraction
    diameter = np.where(
        boulder,
        sample_diameters_m(rng, n, BOULDER_DIAMETER_M, rock_abundance_k),
        sample_diameters_m(rng, n, SMALL_DIAMETER_M, rock_abundance_k),
    )
    ground = dem.elevation_at(xy[:, 0], xy[:, 1])
    keep = np.isfinite(ground)
    if keep_clear_xy_m is not None:
        gap = np.hypot(xy[:, 0] - keep_clear_xy_m[0], xy[:, 1] - keep_clear_xy_m[1])
        keep &= gap > keep_clear_radius_m + 0.5 * diameter
    xy, diameter, ground = xy[keep], diameter[keep], ground[keep]
    diameter = np.maximum(np.round(diameter / DIAMETER_STEP_M), 1.0) * DIAMETER_STEP_M
    forms = rock_forms()
    form = rng.integers(0, len(forms), len(xy)).astype(np.intp)
    yaw = rng.uniform(0.0, 2.0 * np.pi, len(xy))
    centres = np.column_stack([xy, ground]).reshape(-1, 3)
    hulls = tuple(
        form_vertices_m(forms[f], float(d)) @ _rot_z(float(a)).T + c
        for f, d, a, c in zip(form, diameter, yaw, centres, strict=True)
    )
    radii = np.array(
        [np.hypot(*(h[:, :2] - c[:2]).T).max() for h, c in zip(hulls, centres, strict=True)]
    )
    return Rocks(
        centres, HEIGHT_PER_DIAMETER * diameter, radii.reshape(-1), hulls, form, diameter, yaw
    )


def _rot_z(yaw_rad: float) -> FloatArray:
    c, s = np.cos(yaw_rad), np.sin(yaw_rad)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
