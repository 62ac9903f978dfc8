"""The mission runner: wires the world to the robot stack for one mission and
writes the bag, the report and `summary.json`.

Kinematic fidelity, the fast path (issue 8: "no navigation cycle and no
rendering"): the plan is followed with the rover kinematics, while on board the
mission executive (with TEMPEST replanning), the health monitor, sliding autonomy
and the operator run on the records the world produces, with the injection
timeline's delays and faults applied; GTSAM fusion runs in batch afterwards.
Collisions are null: the kinematic world has no contact model.

Physics fidelity is dispatched to `sunsync.physics_mission`: the same plan and
robot processes, each leg driven by the navigation cycle in the pybullet world.
"""

from __future__ import annotations

import enum
import gc
import resource
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

import numpy as np
from numpy.typing import NDArray

from sunsync.datasets.bags import BagWriter, Storage
from sunsync.datasets.bags.profiles import PROFILES
from sunsync.datasets.errors import SunsyncError
from sunsync.datasets.injection import Timeline
from sunsync.datasets.scenarios import Scenario, load_scenario
from sunsync.datasets.sunlight import Ephemeris
from sunsync.datasets.sunlight.table import SunTable
from sunsync.localization.fusion import GnssTrack, OdometryTrack, fuse_tracks
from sunsync.localization.metrics import ate_rmse_m
from sunsync.mission_data import MissionData
from sunsync.onboard import Onboard, bounded_replanner, drive
from sunsync.outputs import iso_utc, write_json_atomic
from sunsync.plan_npz import read_plan_npz
from sunsync.plan_run import planning_context, tempest_config
from sunsync.planning.baseline import plan_baseline
from sunsync.planning.tempest import plan_tempest
from sunsync.sim.kinematic import KinematicWorld

CHUNK_S = 60.0  # mission time advanced per world step while all is well
TIME_LIMIT_S = 172_800.0  # a mission not home this long after its planned start is stopped


class Fidelity(enum.Enum):
    KINEMATIC = "kinematic"
    PHYSICS = "physics"  # the pybullet world, the navigation cycle in the loop


class Planner(enum.Enum):
    TEMPEST = "tempest"
    BASELINE = "baseline"  # TEMPEST's comparator: nominal speed, no waiting


@dataclass(frozen=True)
class MissionOutputs:
    summary: dict[str, Any]
    summary_path: Path


def peak_rss_bytes() -> int:
    """This process's peak resident set plus that of its largest ended child (the
    stereo worker at physics fidelity, joined when the world closes): an upper bound on
    the run's peak memory. Both are the process's peaks so far (Linux reports KiB)."""
    own = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    child = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    return int(own + child) * 1024


def run_mission(
    scenario_name: str | Scenario,
    out_dir: Path,
    fidelity: Fidelity = Fidelity.KINEMATIC,
    seed: int | None = None,
    on_progress: Callable[[float, float], None] | None = None,
    planner: Planner = Planner.TEMPEST,
    cache_dir: Path | None = None,
    timeline: Timeline | None = None,
    operator_channel: Path | None = None,
    profile: str = "mission",
    max_legs: int | None = None,
    duration_h: float | None = None,
    plan_file: Path | None = None,
    rerun: bool = False,
    stereo_size_px: tuple[int, int] | None = None,
) -> MissionOutputs:
    """Plan, drive, fuse, report. `on_progress(done_s, total_s)` follows mission time.
    `timeline` injects delays and faults and scripts the operator; `operator_channel`
    is a live JSON-lines command file or pipe (navigation.operator). `profile` names
    the bag's recording profile. At physics fidelity (`sunsync.physics_mission`) a
    slice can be run: at most `max_legs` driven legs, or `duration_h` of mission time.
    `plan_file` runs a plan saved by `sunsync plan` (plan.npz) instead of planning; its
    own planner decides whether the executive may replan (TEMPEST's may). `rerun` also
    writes the bag as a rerun recording, DIR/mission.rrd (`sunsync view`'s).
    `stereo_size_px` is the physics fidelity's camera resolution (default:
    `sunsync.physics_mission.MISSION_STEREO_PX`, 320 x 240)."""
    if profile not in PROFILES:
        raise SunsyncError(f"unknown recording profile {profile!r}; choose from {sorted(PROFILES)}")
    wall0 = time.perf_counter()
    stages: dict[str, float] = {}
    mark = [time.perf_counter()]

    def lap(name: str) -> None:
        now = time.perf_counter()
        stages[name] = stages.get(name, 0.0) + now - mark[0]
        mark[0] = now

    scenario = (
        scenario_name if isinstance(scenario_name, Scenario) else load_scenario(scenario_name)
    )
    seed = scenario.seed if seed is None else seed
    out_dir.mkdir(parents=True, exist_ok=True)
    bag_path = out_dir / "mission_bag"
    if bag_path.exists():
        raise SunsyncError(f"{bag_path} exists; choose a new --out directory or remove it")

    def finish(summary: dict[str, Any]) -> MissionOutputs:
        """The bag's size, the rerun recording when asked, the timings; summary.json."""
        summary["bag_bytes"] = sum(p.stat().st_size for p in bag_path.rglob("*") if p.is_file())
        summary["rerun"] = None
        if rerun:
            from sunsync.view import view_bag  # deferred: rerun is slow to import

            summary["rerun"] = view_bag(bag_path, out_dir / "mission.rrd", spawn=False)["rrd"]
            lap("rerun")
        summary["stage_wall_s"] = {k: round(v, 3) for k, v in stages.items()}
        summary["wall_s"] = round(time.perf_counter() - wall0, 2)
        summary["peak_rss_bytes"] = peak_rss_bytes()
        summary_path = out_dir / "summary.json"
        write_json_atomic(summary_path, summary)
        return MissionOutputs(summary, summary_path)

    ctx = planning_context(scenario, cache_dir)
    dem = ctx.dem
    lap("terrain_sun_lighting")
    replanner = None
    if plan_file is not None:
        plan = read_plan_npz(plan_file, scenario.name)
        if plan.planner == Planner.TEMPEST.value:
            replanner = bounded_replanner(ctx, plan, tempest_config(scenario), None)
    elif planner is Planner.TEMPEST:
        config = tempest_config(scenario)
        result = plan_tempest(scenario, dem, ctx.sun, ctx.lighting, config)
        plan = result.plan
        replanner = bounded_replanner(ctx, plan, config, result)
    else:
        plan = plan_baseline(scenario, dem, ctx.sun, lighting=ctx.lighting)
    lap("plan")
    timeline = timeline or Timeline()
    until_ns = plan.start_ns + int(TIME_LIMIT_S * 1e9)
    if fidelity is Fidelity.PHYSICS:
        from sunsync.physics_mission import Limits, PhysicsInputs, run_physics_mission

        inputs = PhysicsInputs(
            scenario, ctx, plan, replanner, timeline, operator_channel, seed, until_ns,
            PROFILES[profile], stereo_size_px,
        )  # fmt: skip
        limits = Limits(max_legs, None if duration_h is None else duration_h * 3600.0)
        data, run, report_path = run_physics_mission(
            inputs, out_dir, bag_path, limits, on_progress, lap
        )
        summary = _summary(data, fidelity, seed, bag_path, report_path)
        summary.update(run.summary())
        return finish(summary)
    world_sun = SunTable.build(Ephemeris(), scenario.site, plan.start_ns, until_ns)
    world = KinematicWorld(
        scenario,
        dem,
        plan.xy_m,
        plan.speed_mps,
        plan.t_ns,
        plan.yaw_rad,
        world_sun,
        np.random.default_rng(seed),
        ctx.lighting,
        timeline,
    )
    onboard = Onboard(scenario, plan, replanner, ctx.frame, timeline, operator_channel)
    streams = _FusionStreams()
    expected_s = (plan.end_ns - plan.start_ns) / 1e9
    with (
        _records_gc(),
        BagWriter(bag_path, Storage.MCAP, PROFILES[profile], background=True) as bag,
    ):
        bag.write("/plan", plan.path_record())
        bag.write("/plan/waypoints", plan.waypoints_record())
        bag.write("/autonomy/mode", onboard.autonomy.changes[0].record())
        lap("world")
        for chunk, out in drive(world, onboard, until_ns, CHUNK_S):
            lap("world")
            bag.driving = chunk.driving
            records = (*chunk.records, *out.records)
            for topic, record in records:
                bag.write(topic, record)
            streams.add(records)
            if on_progress is not None:
                done_s = (chunk.t_end_ns - plan.start_ns) / 1e9
                on_progress(min(done_s, expected_s), expected_s)
            lap("bag_write")
        # the recorded sensor streams, as written (ground truth only scores the result)
        fused = fuse_tracks(
            GnssTrack.concat(streams.gnss), OdometryTrack.concat(streams.odom), ctx.frame
        )
        lap("fusion")
        bag.driving = True  # keyframes are already sparse while parked (one per heartbeat)
        for record in fused.records():
            bag.write("/localization/odometry", record)
    lap("bag_write")

    ate = ate_rmse_m(fused.t_ns, fused.position_m, *streams.truth_track())

    from sunsync.report import write_report  # deferred: matplotlib is slow to import

    data = MissionData.of(scenario, dem, ctx.lighting, world.truth, fused, ate, onboard, timeline)
    report_path = write_report(out_dir, data)
    lap("report")
    summary = _summary(data, fidelity, seed, bag_path, report_path)
    summary["reached_final_goal"] = world.done
    summary["localization_keyframes"] = len(fused.t_ns)
    stages["world"] -= onboard.process_s  # the loop's time, less the robot's own
    stages["onboard"] = onboard.process_s
    return finish(summary)


# Young-generation threshold while the loop runs: above one chunk's allocations (60 s of
# records, some 2 000 records of ~10 objects each), so that most records are written and
# freed before a young collection ever looks at them (CPython's default is 700).
_LOOP_GC_THRESHOLD: Final = 100_000


@contextmanager
def _records_gc() -> Iterator[None]:
    """The cyclic garbage collector tuned for the mission loop, and restored after it.

    The loop makes a few million short-lived, acyclic records (frozen dataclasses of
    tuples and floats), freed by reference counting as soon as they are written. At
    CPython's defaults each chunk's records outlived two young collections and so counted
    towards a full one, and the full ones came every ~15 chunks and each walked the whole
    heap (modules, numba, the typestore, the plan's tables: about a million objects): 47
    of them, 8.5 s of a devon-2001 mission's wall, and 3 s more in young collections (on
    the shared 2-core machine, so roughly). Here the
    heap alive before the loop is set aside (`gc.freeze`: still reference counted; only
    cycles in it wait for `gc.unfreeze`) and young collections come less often:
    measured, 0.7 s of collection in all."""
    thresholds = gc.get_threshold()
    mine = gc.get_freeze_count() == 0  # a caller's own freeze is left as it was
    if mine:
        gc.freeze()
    gc.set_threshold(_LOOP_GC_THRESHOLD, *thresholds[1:])
    try:
        yield
    finally:
        gc.set_threshold(*thresholds)
        if mine:
            gc.unfreeze()


class _FusionStreams:
    """What batch fusion and its score need of the records, kept as arrays chunk by chunk:
    a day of records held as objects (some 400 000 odometry and fix records, millions of
    tuples) made every full garbage collection walk them all again (see `_records_gc`)."""

    def __init__(self) -> None:
        self.gnss: list[GnssTrack] = []
        self.odom: list[OdometryTrack] = []
        self.truth: list[tuple[NDArray[np.int64], NDArray[np.float64]]] = []

    def add(self, records: Sequence[tuple[str, object]]) -> None:
        gnss = [r for t, r in records if t == "/gnss/fix"]
        odom = [r for t, r in records if t == "/wheel_odom"]
        truth = [r for t, r in records if t == "/ground_truth/odometry"]
        if gnss:
            self.gnss.append(GnssTrack.of(gnss))  # type: ignore[arg-type]
        if odom:
            self.odom.append(OdometryTrack.of(odom))  # type: ignore[arg-type]
        if truth:
            t = np.array([o.t_ns for o in truth], dtype=np.int64)  # type: ignore[attr-defined]
            xyz = np.array([o.position_m for o in truth], dtype=np.float64)  # type: ignore[attr-defined]
            self.truth.append((t, xyz.reshape(-1, 3)))

    def truth_track(self) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
        """Stamps and true base_link positions in map, (N,) and (N, 3)."""
        if not self.truth:
            return np.zeros(0, dtype=np.int64), np.zeros((0, 3))
        return np.concatenate([t for t, _ in self.truth]), np.concatenate(
            [x for _, x in self.truth]
        )


def _summary(
    data: MissionData, fidelity: Fidelity, seed: int, bag_path: Path, report_path: Path
) -> dict[str, Any]:
    """summary.json's fields from the mission's data (README: the `mission run` table);
    the runner adds the loop's own (`reached_final_goal`, `bag_bytes`, timings)."""
    from sunsync.mission_metrics import figures_summary, plan_means_w, truth_weights_s

    truth, plan = data.truth, data.plan
    t = truth.array("t_ns")
    xyz = np.concatenate(truth.xyz_m)
    energy = truth.array("energy_wh")
    driving = truth.array("speed_mps") > 0
    solar, load = truth.array("solar_w"), truth.array("load_w")
    battery = data.scenario.rover.battery
    plan_solar_w, plan_load_w = plan_means_w(plan)
    return {
        "scenario": data.scenario.name,
        "fidelity": fidelity.value,
        "seed": seed,
        "planner": plan.planner,
        "start_utc": iso_utc(int(t[0])),
        "end_utc": iso_utc(int(t[-1])),
        "distance_m": round(float(np.sum(np.hypot(*np.diff(xyz[:, :2], axis=0).T))), 2),
        "duration_s": round((int(t[-1]) - plan.start_ns) / 1e9, 1),
        "driving_s": round(float(truth_weights_s(truth)[driving].sum()), 1),
        "wall_s": None,  # filled in last
        "battery_start_wh": round(float(battery.capacity_wh), 2),
        "battery_end_wh": round(float(energy[-1]), 2),
        "battery_min_wh": round(float(energy.min()), 2),
        "reserve_wh": battery.reserve_wh,
        "mean_solar_w": round(float(solar.mean()), 2),
        "mean_load_w": round(float(load.mean()), 2),
        "plan": {
            "distance_m": round(plan.distance_m, 2),
            "start_utc": iso_utc(plan.start_ns),
            "end_utc": iso_utc(plan.end_ns),
            "predicted_battery_min_wh": round(float(plan.energy_wh.min()), 2),
            "predicted_battery_end_wh": round(float(plan.energy_wh[-1]), 2),
            "predicted_mean_solar_w": round(plan_solar_w, 2),
            "predicted_mean_load_w": round(plan_load_w, 2),
            "meets_reserve": plan.meets_reserve,
        },
        "collisions": data.collisions,  # None at kinematic fidelity: no contact model
        "ate_rmse_m": round(data.ate_m, 4),
        **data.onboard_summary,  # autonomy_fraction, replans, faults, mode_changes, ...
        **figures_summary(data),
        "bag": str(bag_path),
        "report": str(report_path),
    }
