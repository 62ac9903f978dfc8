"""`sunsync nav course`: seeded obstacle courses driven by the closed loop (paper
section 3.4, issue 7's "Obstacle courses and injection").

A course starts at the scenario's mission start and runs `length_m` east (the map's
+x) to its goal. Boulders cover `density_fraction` of a corridor `corridor_width_m`
wide around the straight line (`sunsync.course_rocks`: `CLEAR_RADIUS_M` clear about
start and goal), on top of the world's own small rocks. By default the corridor is
as wide as the navigator's grid (`ClosedLoopConfig.map_margin_m` each side of the
line), so that the density is that of all the ground the rover can drive through
(section 3.4); a narrower corridor left a free lane along its edges, which the rover
took, 11 m off the line. Seed i is course i: its ground detail,
small rocks, boulders and sensor noise all follow from it. Each seed runs on its own
and records its outcome (an exception is recorded as that seed's error, and the
others go on):

- reached: the rover stopped with its fused pose within the goal radius and its true
  position within that radius plus 0.5 m (`sunsync.closed_loop`);
- collisions: the world's count (issue 4's rule);
- heading error: mean |heading - bearing to the goal| over driving time (Fig. 25);
- mission and driving time; compute per navigation cycle, stereo excluded;
- truth_path_m: the shortest way from start to goal around the true boulders grown by
  the rover's half-width and clearance (`course_rocks.truth_way`): the course's, and
  the world's own rocks taller than the 20 cm a wheel may touch (`world_boulders`;
  some 4-8 over a course's grid, which the rover must go round too), and draws: how
  many layouts were drawn to get one that leaves such a way. A layout that closes the
  grid's width is no course: no rover of that width could drive it, while the paper's
  rover drove its 30 % terrain; so a course is drawn again until its boulders leave a
  way, and the fraction of layouts that did is reported;
- truth_heading_error_deg: the heading error of that way pulled taut
  (`TruthWay.heading_error_deg`), the reference the navigator's is read against: what
  a rover that knew every boulder shows by taking the shortest way round them.

A seed succeeds when the goal is reached with zero collisions.
"""

from __future__ import annotations

import math
import statistics
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from sunsync.closed_loop import ClosedLoopConfig, half_width_m, run_closed_loop
from sunsync.closed_loop_result import ClosedLoopResult
from sunsync.course_rocks import (
    COVERAGE_CELL_M,
    corridor_ground,
    course_rocks,
    covered_fraction,
    truth_way,
)
from sunsync.datasets.errors import SunsyncError
from sunsync.datasets.scenarios import Scenario, load_scenario, load_terrain
from sunsync.datasets.terrain import Dem
from sunsync.outputs import write_json_atomic
from sunsync.sim.physics_world import ROCK_COLLISION_HEIGHT_M, START_CLEAR_RADIUS_M
from sunsync.sim.rocks import Rocks
from sunsync.sim.tiles import world_rocks

# around start and goal: room to turn on a 2.5 m arc with the body's 1.3 m overhang and
# the 1.05 m grown half-width (assumed; at 3 m and 6 m the rover met a boulder field
# within its first few metres, with no room to turn)
CLEAR_RADIUS_M = 8.0
# layouts drawn per course before giving up (at 30 % about one in five leaves a way)
MAX_DRAWS = 100


@dataclass(frozen=True)
class CourseSpec:
    density_fraction: float
    length_m: float = 100.0
    corridor_width_m: float | None = None  # None: the navigator grid's width
    scenario: str = "devon-2001"
    config: ClosedLoopConfig = field(default_factory=ClosedLoopConfig)

    @property
    def width_m(self) -> float:
        if self.corridor_width_m is not None:
            return self.corridor_width_m
        return 2.0 * self.config.map_margin_m

    def __post_init__(self) -> None:
        if not 0.0 <= self.density_fraction < 1.0:
            raise SunsyncError(
                f"--density-fraction {self.density_fraction} must be in [0, 1) "
                "(the fraction of the corridor covered by impassable rocks; the paper: 0.069-0.30)"
            )
        if not self.length_m >= 4 * CLEAR_RADIUS_M:
            raise SunsyncError(
                f"--length-m {self.length_m} must be at least {4 * CLEAR_RADIUS_M} m "
                f"(start and goal keep {CLEAR_RADIUS_M:g} m clear)"
            )


@dataclass(frozen=True, eq=False)
class Course:
    seed: int
    start_xy_m: tuple[float, float]
    goal_xy_m: tuple[float, float]
    rocks: Rocks
    covered_fraction: float
    truth_path_m: float  # `course_rocks.truth_way`'s length over the navigator's grid
    truth_heading_error_deg: float  # that way's, pulled taut (`TruthWay.heading_error_deg`)
    draws: int  # layouts drawn until one left a way


def world_boulders(
    dem: Dem,
    spec: CourseSpec,
    seed: int,
    start_xy_m: tuple[float, float],
    origin_xy_m: tuple[float, float],
    size_m: tuple[float, float],
) -> Rocks:
    """The world's own rocks over a rectangle that a wheel may not touch (taller than
    `ROCK_COLLISION_HEIGHT_M`), as the physics world of course `seed`, started at
    `start_xy_m`, loads them."""
    tiles = spec.config.tiles
    rocks = world_rocks(dem, tiles, seed, origin_xy_m, size_m, start_xy_m, START_CLEAR_RADIUS_M)
    return rocks.subset(np.flatnonzero(rocks.heights_m > ROCK_COLLISION_HEIGHT_M))


def make_course(scenario: Scenario, spec: CourseSpec, seed: int) -> Course:
    """Course `seed`: start, goal and the boulders of its corridor, drawn again (a new
    layout from the same seed) until the boulders leave a way for the rover's width
    (`truth_way`, round the world's own boulders too), at most `MAX_DRAWS` times."""
    sx, sy = scenario.mission.start_xy_m
    start = (float(sx), float(sy))
    goal = (float(sx + spec.length_m), float(sy))
    origin = (start[0], start[1] - spec.width_m / 2)
    size = (spec.length_m, spec.width_m)
    dem = load_terrain(scenario).dem
    ground = corridor_ground(dem, spec.config.tiles, seed, origin, size)
    margin = spec.config.map_margin_m
    grid_origin = (start[0] - margin, start[1] - margin)
    grid_size = (spec.length_m + 2 * margin, 2 * margin)
    grow = half_width_m(scenario) + spec.config.clearance_m
    own = world_boulders(dem, spec, seed, start, grid_origin, grid_size)
    for draw in range(1, MAX_DRAWS + 1):
        rng = np.random.default_rng([seed, 8, round(spec.density_fraction * 1e6), draw])
        clear = np.array([start, goal])
        rocks = course_rocks(ground, spec.density_fraction, rng, clear, CLEAR_RADIUS_M)
        way = truth_way(
            Rocks.concatenate([rocks, own]),
            start,
            goal,
            grid_origin,
            grid_size,
            grow,
            goal_radius_m=spec.config.goal_radius_m,
        )
        if way is not None:
            covered = covered_fraction(rocks, origin, size, COVERAGE_CELL_M)
            heading = way.heading_error_deg(goal, spec.config.goal_radius_m)
            return Course(seed, start, goal, rocks, covered, way.length_m, heading, draw)
    raise SunsyncError(
        f"course {seed} at --density-fraction {spec.density_fraction}: none of {MAX_DRAWS} "
        f"boulder layouts leaves a way {2 * grow:.2f} m wide across the "
        f"{2 * margin:g} m-wide grid; ask for a lower density"
    )


def run_course(
    spec: CourseSpec, seed: int, progress: Callable[[float], None] | None = None
) -> dict[str, Any]:
    """One seed's outcome as a summary row (its error instead, if it failed)."""
    t0 = time.perf_counter()
    row: dict[str, Any] = {"seed": seed}
    try:
        scenario = load_scenario(spec.scenario)
        course = make_course(scenario, spec, seed)
        row["boulders"] = len(course.rocks)
        row["covered_fraction"] = course.covered_fraction
        row["truth_path_m"] = course.truth_path_m
        row["truth_heading_error_deg"] = course.truth_heading_error_deg
        row["draws"] = course.draws
        result = run_closed_loop(
            scenario,
            seed,
            course.start_xy_m,
            0.0,
            course.goal_xy_m,
            spec.config,
            course.rocks,
            progress=progress,
        )
    except Exception as exc:  # one seed's failure must not lose the others
        row["error"] = f"{type(exc).__name__}: {exc}"
        row["success"] = False
        row["wall_s"] = time.perf_counter() - t0
        return row
    row.update(outcome(result))
    row["wall_s"] = time.perf_counter() - t0
    return row


def outcome(result: ClosedLoopResult) -> dict[str, Any]:
    out = result.summary()
    out["success"] = bool(result.reached and result.collisions == 0)
    hist, edges = np.histogram(result.heading_errors_deg, bins=18, range=(0.0, 180.0))
    out["heading_error_hist_deg"] = {"edges": edges.tolist(), "counts": hist.tolist()}
    return out


def aggregate(spec: CourseSpec, rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Success rate, collisions, heading error (weighted by driving time) and compute."""
    ok = [r for r in rows if "error" not in r]
    drawn = [r for r in rows if "draws" in r]
    driving = sum(r["driving_s"] for r in ok)
    heading = (
        sum(r["heading_error_deg"] * r["driving_s"] for r in ok) / driving if driving else None
    )
    way = sum(r["truth_path_m"] for r in ok)
    truth_heading = (
        sum(r["truth_heading_error_deg"] * r["truth_path_m"] for r in ok) / way if way else None
    )
    compute = [r["cycle_compute_ms_median"] for r in ok if r["cycle_compute_ms_median"]]
    rtf = [r["realtime_factor"] for r in ok]
    return {
        "scenario": spec.scenario,
        "density_fraction": spec.density_fraction,
        "length_m": spec.length_m,
        "corridor_width_m": spec.width_m,
        "goal_radius_m": spec.config.goal_radius_m,
        "stereo_size_px": list(spec.config.stereo_size_px),
        "seeds": len(rows),
        "errors": len(rows) - len(ok),
        "success_rate": sum(bool(r["success"]) for r in rows) / len(rows) if rows else None,
        "reached_rate": sum(bool(r.get("reached")) for r in rows) / len(rows) if rows else None,
        "collisions": sum(r["collisions"] for r in ok),
        # of the layouts drawn, the fraction whose boulders left a way (make_course)
        "passable_fraction": len(drawn) / sum(r["draws"] for r in drawn) if drawn else None,
        "heading_error_deg": heading,
        # the shortest ways' own (weighted by their length): what the courses allow
        "truth_heading_error_deg": truth_heading,
        "covered_fraction_mean": statistics.fmean(r["covered_fraction"] for r in ok)
        if ok
        else None,
        "cycle_compute_ms_median": statistics.median(compute) if compute else None,
        "realtime_factor_median": statistics.median(rtf) if rtf else None,
        "runs": rows,
    }


def nav_course(
    spec: CourseSpec,
    seeds: int,
    out: Path | None,
    on_seed: Callable[[int, dict[str, Any]], None] | None = None,
    progress: Callable[[int, float], None] | None = None,
) -> dict[str, Any]:
    """Seeds 0..seeds-1, one after the other; `out/summary.json` when `out` is given
    (rewritten after each seed, so that an interrupted run keeps what it has)."""
    if seeds < 1:
        raise SunsyncError(f"--seeds {seeds} must be at least 1")
    load_scenario(spec.scenario)  # an unknown scenario is the caller's error, not a seed's
    rows: list[dict[str, Any]] = []
    summary: dict[str, Any] = {}
    for seed in range(seeds):
        step = (lambda f, s=seed: progress(s, f)) if progress is not None else None
        rows.append(run_course(spec, seed, step))
        summary = aggregate(spec, rows)
        if out is not None:
            write_json_atomic(out / "summary.json", summary)
        if on_seed is not None:
            on_seed(seed, rows[-1])
    return summary


def format_rows(summary: dict[str, Any]) -> list[list[str]]:
    """Table rows: seed, outcome, collisions, heading error, times, compute."""

    def f(v: Any, fmt: str) -> str:
        return "-" if v is None or (isinstance(v, float) and math.isnan(v)) else format(v, fmt)

    out = []
    for r in summary["runs"]:
        if "error" in r:
            out.append([str(r["seed"]), "error", "-", "-", "-", "-", r["error"][:60]])
            continue
        out.append(
            [
                str(r["seed"]),
                "reached" if r["reached"] else f"missed by {r['final_distance_m']:.1f} m",
                str(r["collisions"]),
                f(r["heading_error_deg"], ".1f"),
                f(r["mission_s"], ".0f"),
                f(r["cycle_compute_ms_median"], ".1f"),
                f(r["covered_fraction"], ".3f"),
            ]
        )
    return out
