"""Obstacle courses for the closed loop (paper section 3.4): impassable rocks covering
a given fraction of a corridor from start to goal, added to the physics world.

Section 3.4 measures obstacle density as "the area the robot drove through [that]
was impassable": 6.9 % on average, up to 30 %. Here the obstacles are `sim.rocks`
boulders (0.6 m to 2 m across, 0.3 m to 1 m tall: taller than the 20 cm the rover
surmounts, section 2.1, so any wheel contact is a collision) gathered in boulder
fields: discs of `FIELD_RADIUS_M` at uniform random centres (a Poisson cluster
process), each filled with boulders to about `FIELD_FILL` of its area. Section 2.9
describes the terrain as "impassable gullies interspersed at low density" with
"boulders sparsely distributed", and Fig. 24's detected hazards are circles metres
across; the same coverage scattered as single boulders (one per ~6 m^2 at 6.9 %)
leaves gaps under the 1.8 m rover's width everywhere, a field that section 3.1's
simulation ("one obstacle per 10 m^2") and the paper's courses were not. Fields are
added one at a time, the last only in part (its boulders from its centre out), until
the realised boulder coverage (`covered_fraction`, on a fine raster) reaches the asked
fraction, so the figure is measured, not expected. Start and
goal keep a clear disc so that the rover is not dropped onto a rock and the goal can
be reached.

The world's tiles scatter their own small rocks (under 20 cm, `sim.tiles`); the
course rocks join each tile's set (`add_course_rocks`), so that they are bodies,
collide, cast shadows and are rendered like the others.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from sunsync.closed_loop_result import heading_errors_rad
from sunsync.datasets.terrain import Dem
from sunsync.navigation.grid_dijkstra import dijkstra_to_goal
from sunsync.sim.ground import refine_ground
from sunsync.sim.physics_world import PhysicsWorld
from sunsync.sim.rocks import BOULDER_DIAMETER_M, Rocks, sample_diameters_m, scatter_rocks
from sunsync.sim.tiles import TileSpec

FloatArray = NDArray[np.float64]
MEAN_SAMPLE = 20000  # diameters drawn to estimate the mean footprint (fixed seed)
FIELD_RADIUS_M = (2.5, 6.0)  # boulder-field radii, uniform (assumed: Fig. 24's hazard circles)
FIELD_FILL = 0.8  # fraction of a field's area its boulders cover, in expectation (assumed)
COVERAGE_CELL_M = 0.1  # raster on which the realised coverage is measured


def mean_footprint_m2(span_m: tuple[float, float] = BOULDER_DIAMETER_M) -> float:
    """E[pi D^2 / 4] of `sim.rocks`' diameter law over `span_m` (by a fixed sample)."""
    d = sample_diameters_m(np.random.default_rng(0), MEAN_SAMPLE, span_m)
    return float(np.mean(np.pi * d**2 / 4.0))


def corridor_ground(
    dem: Dem,
    spec: TileSpec,
    seed: int,
    origin_xy_m: tuple[float, float],
    size_m: tuple[float, float],
) -> Dem:
    """The physics world's true ground over a rectangle: the same pure function of
    position and seed that its tiles are cut from (`sim.ground`)."""
    c = spec.cell_size_m
    shape = (round(size_m[1] / c) + 1, round(size_m[0] / c) + 1)
    return refine_ground(dem, origin_xy_m, shape, c, seed, spec.detail)


def course_rocks(
    ground: Dem,
    density_fraction: float,
    rng: np.random.Generator,
    clear_xy_m: FloatArray,
    clear_radius_m: float,
) -> Rocks:
    """Boulder fields over `ground`'s extent until their boulders cover at least
    `density_fraction` of it, none whose footprint meets a disc of `clear_radius_m`
    about any of `clear_xy_m`."""
    if not 0.0 <= density_fraction < 1.0:
        raise ValueError(f"density_fraction={density_fraction} must be in [0, 1)")
    xmin, xmax, ymin, ymax = ground.extent_xy_m
    origin, size = (xmin, ymin), (xmax - xmin, ymax - ymin)
    per_m2 = -math.log1p(-FIELD_FILL) / mean_footprint_m2()
    pool = scatter_rocks(ground, rng, per_m2, boulder_fraction=1.0)
    keep = np.ones(len(pool), dtype=np.bool_)
    for xy in np.asarray(clear_xy_m, dtype=np.float64).reshape(-1, 2):
        gap = np.hypot(*(pool.centres_m[:, :2] - xy).T)
        keep &= gap > clear_radius_m + pool.radii_m
    pool = pool.subset(np.flatnonzero(keep))
    if density_fraction == 0.0 or len(pool) == 0:
        return pool.subset(np.zeros(0, dtype=np.intp))
    # enough fields to cover the corridor several times over; the search takes a prefix.
    # Centres fall up to a field radius outside the corridor too, so that its edges are
    # as thick with boulders as its middle (else the rover drove along an edge)
    mean_area = math.pi * float(np.mean(np.square(FIELD_RADIUS_M)))
    reach = FIELD_RADIUS_M[1]
    n_fields = max(int(8 * (size[0] + 2 * reach) * (size[1] + 2 * reach) / mean_area), 1)
    centres = np.column_stack(
        [
            rng.uniform(xmin - reach, xmax + reach, n_fields),
            rng.uniform(ymin - reach, ymax + reach, n_fields),
        ]
    )
    radii = rng.uniform(*FIELD_RADIUS_M, n_fields)
    # the first field each pool boulder falls in (n_fields where none)
    inside = (
        np.hypot(
            pool.centres_m[:, None, 0] - centres[None, :, 0],
            pool.centres_m[:, None, 1] - centres[None, :, 1],
        )
        <= radii[None, :]
    )
    first = np.where(inside.any(axis=1), inside.argmax(axis=1), n_fields)

    # boulders in order of their field, and within a field outward from its centre: a
    # prefix is whole fields plus the inner part of one, so the asked fraction is met
    # to about one boulder rather than one field
    field = np.minimum(first, n_fields - 1)
    out_m = np.hypot(*(pool.centres_m[:, :2] - centres[field]).T)
    order = np.lexsort((out_m, first))
    order = order[first[order] < n_fields]

    def prefix(k: int) -> Rocks:
        return pool.subset(np.sort(order[:k]))

    lo, hi = 0, len(order)  # the fewest boulders whose cover reaches the fraction
    while lo < hi:
        mid = (lo + hi) // 2
        if covered_fraction(prefix(mid), origin, size, COVERAGE_CELL_M) >= density_fraction:
            hi = mid
        else:
            lo = mid + 1
    return prefix(lo)


def covered_fraction(
    rocks: Rocks, origin_xy_m: tuple[float, float], size_m: tuple[float, float], cell_m: float
) -> float:
    """Fraction of the rectangle under at least one rock's bounding disc (raster)."""
    return float(covered_raster(rocks, origin_xy_m, size_m, cell_m).mean())


def covered_raster(
    rocks: Rocks,
    origin_xy_m: tuple[float, float],
    size_m: tuple[float, float],
    cell_m: float,
    grow_m: float = 0.0,
) -> NDArray[np.bool_]:
    """Cells (rows along y) whose centre lies within a rock's bounding disc grown by
    `grow_m`."""
    nx, ny = max(round(size_m[0] / cell_m), 1), max(round(size_m[1] / cell_m), 1)
    covered = np.zeros((ny, nx), dtype=np.bool_)
    if len(rocks) == 0:
        return covered
    radii = rocks.radii_m + grow_m
    k = math.ceil(float(radii.max()) / cell_m) + 1
    offs = np.arange(-k, k + 1)
    dr, dc = (a.ravel() for a in np.meshgrid(offs, offs, indexing="ij"))
    c = np.floor((rocks.centres_m[:, 0] - origin_xy_m[0]) / cell_m).astype(np.int64)
    r = np.floor((rocks.centres_m[:, 1] - origin_xy_m[1]) / cell_m).astype(np.int64)
    rr, cc = r[:, None] + dr, c[:, None] + dc
    cx = origin_xy_m[0] + (cc + 0.5) * cell_m - rocks.centres_m[:, 0:1]
    cy = origin_xy_m[1] + (rr + 0.5) * cell_m - rocks.centres_m[:, 1:2]
    hit = (np.hypot(cx, cy) <= radii[:, None]) & (rr >= 0) & (rr < ny)
    hit &= (cc >= 0) & (cc < nx)
    covered[rr[hit], cc[hit]] = True
    return covered


@dataclass(frozen=True, eq=False)
class TruthWay:
    """The shortest way from start to goal round a course's rocks, known in full and
    grown by the rover's half-width and clearance (turning radius ignored)."""

    length_m: float  # the 8-connected least-cost path's length
    taut_xy_m: FloatArray  # (K, 2): that path pulled taut, from start to goal

    def heading_error_deg(
        self, goal_xy_m: tuple[float, float], stop_radius_m: float, step_m: float = 0.05
    ) -> float:
        """Mean |heading - bearing to the goal| along the taut way (every `step_m`, so
        weighted by length: a rover's time at constant speed), until within
        `stop_radius_m` of the goal (where a navigated rover stops). The reference
        against which a navigator's heading error on the course is read (section 3.4,
        Fig. 25): not a bound, since a way that points at the goal longer and turns
        harder later could score lower, but what even a rover that knew every boulder
        shows by taking the shortest way round them."""
        a, b = self.taut_xy_m[:-1], self.taut_xy_m[1:]
        seg = b - a
        lengths = np.hypot(seg[:, 0], seg[:, 1])
        n = np.maximum(np.ceil(lengths / step_m).astype(np.int64), 1)
        k = np.repeat(np.arange(len(seg)), n)
        frac = (np.arange(int(n.sum())) - np.repeat(np.cumsum(n) - n, n) + 0.5) / n[k]
        p = a[k] + frac[:, None] * seg[k]
        keep = np.hypot(*(np.asarray(goal_xy_m) - p).T) > stop_radius_m
        heading = np.arctan2(seg[k, 1], seg[k, 0])
        err = heading_errors_rad(np.column_stack([p, heading])[keep], goal_xy_m)
        return float(np.degrees(err.mean())) if err.size else 0.0


def truth_way(
    rocks: Rocks,
    start_xy_m: tuple[float, float],
    goal_xy_m: tuple[float, float],
    origin_xy_m: tuple[float, float],
    size_m: tuple[float, float],
    grow_m: float,
    cell_m: float = 0.2,
    goal_radius_m: float = 0.0,
) -> TruthWay | None:
    """The shortest 8-connected path from start to goal around the rocks grown by
    `grow_m` (the rover's half-width and clearance), knowing them all: whether the
    course can be driven at all by a rover of that width, how long the way is, and the
    way pulled taut (each vertex joined to the farthest later one in line of sight on
    the raster, so that it is not held to the grid's eight directions); None when the
    rocks close it. Nothing within `goal_radius_m` of the goal is a wall, as for the
    navigator (`CourseGrid.local_map`), which stops on entering that disc."""
    blocked = covered_raster(rocks, origin_xy_m, size_m, cell_m, grow_m)
    rows, cols = np.indices(blocked.shape)
    x = origin_xy_m[0] + (cols + 0.5) * cell_m - goal_xy_m[0]
    y = origin_xy_m[1] + (rows + 0.5) * cell_m - goal_xy_m[1]
    blocked &= np.hypot(x, y) > goal_radius_m
    cost = np.where(blocked, np.inf, 1.0)

    def cell(xy: tuple[float, float]) -> tuple[int, int]:
        c = math.floor((xy[0] - origin_xy_m[0]) / cell_m)
        r = math.floor((xy[1] - origin_xy_m[1]) / cell_m)
        return min(max(r, 0), cost.shape[0] - 1), min(max(c, 0), cost.shape[1] - 1)

    start, goal = cell(start_xy_m), cell(goal_xy_m)
    dist = dijkstra_to_goal(cost, goal, cell_m, stop_at=start)
    if not math.isfinite(dist[start]):
        return None
    cells = _descend(dist, cost, start, goal, cell_m)
    centres = np.asarray(origin_xy_m) + (cells[:, ::-1] + 0.5) * cell_m
    path = np.vstack([start_xy_m, centres[1:-1], goal_xy_m])
    return TruthWay(float(dist[start]), _taut(path, blocked, origin_xy_m, cell_m))


def _descend(
    dist: FloatArray,
    cost: FloatArray,
    start: tuple[int, int],
    goal: tuple[int, int],
    cell_m: float,
) -> NDArray[np.int64]:
    """The cells (row, col) of a least-cost path from start down Dijkstra's field to
    the goal, moving as the search may (no corner cutting past an impassable cell)."""
    rows, cols = dist.shape
    path = [start]
    r, c = start
    while (r, c) != goal:
        best, step = math.inf, (r, c)
        for dr in (-1, 0, 1):
            for dc in (-1, 0, 1):
                rr, cc = r + dr, c + dc
                if (dr, dc) == (0, 0) or not (0 <= rr < rows and 0 <= cc < cols):
                    continue
                if dr and dc and (math.isinf(cost[rr, c]) or math.isinf(cost[r, cc])):
                    continue
                d = dist[rr, cc] + cell_m * math.hypot(dr, dc)
                if d < best:
                    best, step = d, (rr, cc)
        r, c = step
        path.append(step)
    return np.array(path, dtype=np.int64)


def _taut(
    path_xy_m: FloatArray,
    blocked: NDArray[np.bool_],
    origin_xy_m: tuple[float, float],
    cell_m: float,
) -> FloatArray:
    """The path's vertices joined each to the farthest later vertex it sees (a segment
    whose points every quarter cell fall on no blocked cell)."""
    rows, cols = blocked.shape

    def clear(a: FloatArray, b: FloatArray) -> bool:
        n = max(math.ceil(float(np.hypot(*(b - a))) / (0.25 * cell_m)), 1)
        p = a + np.linspace(0.0, 1.0, n + 1)[:, None] * (b - a)
        c = np.clip(np.floor((p[:, 0] - origin_xy_m[0]) / cell_m).astype(np.int64), 0, cols - 1)
        r = np.clip(np.floor((p[:, 1] - origin_xy_m[1]) / cell_m).astype(np.int64), 0, rows - 1)
        return not bool(blocked[r, c].any())

    out, i = [path_xy_m[0]], 0
    while i < len(path_xy_m) - 1:
        j = i + 1
        while j + 1 < len(path_xy_m) and clear(path_xy_m[i], path_xy_m[j + 1]):
            j += 1
        out.append(path_xy_m[j])
        i = j
    return np.array(out)


def add_course_rocks(world: PhysicsWorld, rocks: Rocks) -> None:
    """Make `rocks` part of the world: each loaded tile takes those whose centres fall
    in it, tiles loaded later do too, and the active rock bodies are refreshed.

    `sim.tiles.TileManager` has no hook for extra rocks, so this wraps its tile loader
    on this one instance (a tile dropped and loaded again gets its course rocks back)."""
    tiles = world.tiles
    size = tiles.spec.cells_per_tile * tiles.spec.cell_size_m
    keys = np.floor(rocks.centres_m[:, :2] / size).astype(np.int64)

    def join(key: tuple[int, int]) -> None:
        mine = np.flatnonzero((keys[:, 0] == key[0]) & (keys[:, 1] == key[1]))
        tile = tiles.tiles[key]
        joined = Rocks.concatenate([tile.rocks, rocks.subset(mine)])
        tiles.tiles[key] = dataclasses.replace(tile, rocks=joined)

    load = tiles._load

    def load_with_course(key: tuple[int, int]) -> None:
        load(key)
        join(key)

    tiles._load = load_with_course  # type: ignore[method-assign]
    for key in sorted(tiles.tiles):
        join(key)
    s = world.state()
    tiles._activate_rocks(float(s.position_m[0]), float(s.position_m[1]))
