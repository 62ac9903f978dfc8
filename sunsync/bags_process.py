"""`sunsync bags process`: fuse the trajectory of every bag in a batch, on Dask.

Each bag is one task. A task reads the streams the topic map names
(`bag_sensors`), fuses them (`sunsync.localization`'s `fuse`, batch), writes
the bag's outputs (`bag_outputs`) and, when a ground-truth topic is mapped,
compares the fused trajectory with it as `sunsync eval traj` does. A task
never raises: a corrupt or truncated bag, a missing mapped topic or too little
data to fuse is that bag's `status: "failed"` with the reason, and the others
go on. Tasks run on a dask.distributed `LocalCluster` (worker processes, one
thread each: GTSAM and the bag decoder hold the GIL) or on an existing
scheduler; for the latter, the workers need sunsync installed and the bags and
DIR at the same paths.

`DIR/summary.json` is `{"bags": [...], ...}` with one entry per bag, in input
order: `path`, `status` ("ok" | "failed"), `reason` (null when ok),
`trajectory` (the TUM file), `final_position_m` ([x, y, z] relative to the first
fused position, in the fused world frame), `metrics` (APE/RPE statistics
against the ground truth, or null), and extra fields: `output_dir`,
`frame_id` (the fused world frame's name), `origin_enu_m` (that frame's origin in
the GNSS ENU frame, or null without GNSS), `odometry_bag`, `poses`, `duration_s`,
`messages` (per sensor), `skipped` (true when a previous run's outputs were
reused), `wall_s`, and `metrics_note` when the comparison itself failed (too
few associated poses, say: the bag is still ok, its metrics null).
"""

from __future__ import annotations

import logging
import os
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager, suppress
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Final

from sunsync.bag_outputs import (
    SUMMARY,
    TRAJECTORY,
    clear_outputs,
    code_version,
    completed_entry,
    manifest_key,
    write_manifest,
    write_odometry_bag,
)
from sunsync.bag_sensors import read_bag_sensors
from sunsync.datasets.errors import BagFormatError, SunsyncError, TopicMapError
from sunsync.outputs import write_json_atomic
from sunsync.topic_map import TopicMap, parse_topic_map

if TYPE_CHECKING:
    from distributed import Client

_BAG_SUFFIXES: Final = (".bag", ".mcap", ".db3")
_METRIC_KEYS: Final = ("align", "pairs", "ape", "rpe", "ape_rot_deg", "rpe_rot_deg")
Progress = Callable[[int, int, dict[str, Any]], None]


@dataclass(frozen=True)
class BagJob:
    """One bag to process: where it is, its topic map (or why it has none), where
    its outputs go, and the manifest key its outputs must carry to be reused."""

    bag: str
    output_dir: str
    topic_map: TopicMap | TopicMapError
    key: dict[str, Any]


# --- discovery -----------------------------------------------------------------------


def _is_bag(p: Path) -> bool:
    return (p.is_file() and p.suffix in _BAG_SUFFIXES) or (p / "metadata.yaml").is_file()


def _bags_under(folder: Path) -> Iterator[Path]:
    for p in sorted(folder.iterdir()):
        if p.name.startswith("."):
            continue
        if _is_bag(p):
            yield p
        elif p.is_dir():
            yield from _bags_under(p)


def discover_bags(inputs: Sequence[str | os.PathLike[str]]) -> list[Path]:
    """The bags named by `inputs`: a bag (a ROS 1 .bag, a ROS 2 folder, an .mcap
    or .db3 file) as itself, a folder that is not a bag as every bag under it.
    Each bag once, in input order; a name that is neither raises SunsyncError."""
    found: list[Path] = []
    for item in map(Path, inputs):
        if not item.exists():
            msg = f"{item} does not exist; pass bags (.bag, .mcap, .db3, ROS 2 folders) or folders"
            raise SunsyncError(msg)
        if item.is_dir() and not _is_bag(item):
            under = list(_bags_under(item))
            if not under:
                raise SunsyncError(
                    f"folder {item} holds no bags (.bag, .mcap, .db3, ROS 2 folders)"
                )
            found += under
        else:
            found.append(item)  # a file with another suffix fails as that bag, with the reason
    unique = {p.resolve(): p for p in reversed(found)}  # the first spelling of each
    return [unique[r] for r in dict.fromkeys(p.resolve() for p in found)]


def output_names(bags: Sequence[Path]) -> list[str]:
    """A folder name per bag: the bag's stem, with -2, -3... for repeats."""
    seen: dict[str, int] = {}
    names = []
    for bag in bags:
        stem = bag.name if bag.is_dir() else bag.stem
        seen[stem] = seen.get(stem, 0) + 1
        names.append(stem if seen[stem] == 1 else f"{stem}-{seen[stem]}")
    return names


# --- one bag (runs on a worker) ----------------------------------------------------


def _failure(bag: str, folder: Path, reason: str, wall_s: float | None) -> dict[str, Any]:
    return {
        "path": bag,
        "status": "failed",
        "reason": reason,
        "trajectory": None,
        "final_position_m": None,
        "metrics": None,
        "output_dir": str(folder),
        "skipped": False,
        "wall_s": wall_s,
    }


def _metrics(bag: str, tum: Path, topic_map: TopicMap) -> tuple[dict[str, Any] | None, str | None]:
    """APE/RPE of the fused trajectory against the mapped ground truth, exactly as
    `sunsync eval traj bag:BAG:/topic TUM --align A --max-diff S` reports them."""
    gt = topic_map.ground_truth
    if gt is None:
        return None, None
    from sunsync.eval_traj import eval_traj

    try:
        result = eval_traj(f"bag:{bag}:{gt.topic}", str(tum), gt.align, max_diff_s=gt.max_diff_s)
    except SunsyncError as exc:
        return None, f"no metrics against {gt.topic}: {exc}"
    return {"reference": gt.topic, **{k: result[k] for k in _METRIC_KEYS}}, None


def process_bag(job: BagJob) -> dict[str, Any]:
    """Fuse one bag and write its outputs; the bag's summary entry. Never raises:
    any failure is the entry's reason."""
    t0 = time.perf_counter()
    folder = Path(job.output_dir)
    try:
        # imported here: an import that fails is this bag's failure, and the CLI starts fast
        from sunsync.localization.fusion import FusionConfig
        from sunsync.localization.metrics import Trajectory
        from sunsync.localization.sensor_set import fuse
        from sunsync.localization.trajectory_io import write_tum

        folder.mkdir(parents=True, exist_ok=True)
        clear_outputs(folder)
        if isinstance(job.topic_map, TopicMapError):
            raise job.topic_map
        topic_map = job.topic_map
        streams = read_bag_sensors(job.bag, topic_map)
        fused = fuse(streams.sensors, FusionConfig())
        traj = Trajectory(fused.t_ns, fused.position_m, fused.quat_wxyz)
        write_tum(folder / TRAJECTORY, traj)
        odometry_bag = write_odometry_bag(folder, fused.records())
        metrics, metrics_note = _metrics(job.bag, folder / TRAJECTORY, topic_map)
    except Exception as exc:  # a library failure or a bug, too, is only this bag's
        reason = str(exc) if isinstance(exc, SunsyncError) else f"{type(exc).__name__}: {exc}"
        failure = _failure(job.bag, folder, reason, time.perf_counter() - t0)
        with suppress(OSError):  # an unwritable folder: the overall summary still says why
            write_json_atomic(folder / SUMMARY, failure)
        return failure
    entry: dict[str, Any] = {
        "path": job.bag,
        "status": "ok",
        "reason": None,
        "trajectory": str(folder / TRAJECTORY),
        "final_position_m": list(fused.final_position_m),
        "frame_id": fused.frame_id,
        # where the world origin lies in the GNSS ENU frame (topic map's enu_origin, else
        # the first fix); None without GNSS
        "origin_enu_m": None if fused.origin_enu_m is None else list(fused.origin_enu_m),
        "metrics": metrics,
        "output_dir": str(folder),
        "odometry_bag": str(odometry_bag),
        "poses": len(fused.t_ns),
        "duration_s": float(fused.t_ns[-1] - fused.t_ns[0]) / 1e9,
        "messages": dict(streams.counts),
        "skipped": False,
        "wall_s": time.perf_counter() - t0,
    }
    if metrics_note is not None:
        entry["metrics_note"] = metrics_note
    write_json_atomic(folder / SUMMARY, entry)
    write_manifest(folder, job.key)
    return entry


# --- the batch -----------------------------------------------------------------------


@contextmanager
def dask_client(workers: int | None = None, scheduler: str | None = None) -> Iterator[Client]:
    """A client of a new LocalCluster (`workers` processes, one thread each) or of
    the scheduler at `scheduler` (tcp://HOST:PORT); SunsyncError when it cannot
    be reached."""
    from distributed import Client, LocalCluster

    if scheduler is not None:
        try:
            client = Client(scheduler, timeout="10s")
        except (OSError, TimeoutError, ValueError) as exc:
            msg = f"cannot connect to the Dask scheduler {scheduler} ({exc}); is it running?"
            raise SunsyncError(msg) from None
        with client:
            yield client
        return
    n = (os.cpu_count() or 1) if workers is None else workers
    if n < 1:
        raise SunsyncError(f"--workers {n}: give at least 1 worker")
    with (
        LocalCluster(
            n_workers=n,
            threads_per_worker=1,
            processes=True,
            dashboard_address="127.0.0.1:0",  # its HTTP server on a free port: no clash with others
            silence_logs=logging.CRITICAL,  # a failed bag is reported in its entry
        ) as cluster,
        Client(cluster) as client,
    ):
        yield client


def topic_maps_for(bags: Sequence[Path], topics: Path) -> list[TopicMap | TopicMapError]:
    """Each bag's topic map: the file `topics` for all (an invalid one raises), or,
    when `topics` is a folder, its `<bag name>.toml` for each bag (an absent or
    invalid one is that bag's failure)."""
    if not topics.is_dir():
        return [parse_topic_map(topics)] * len(bags)
    maps: list[TopicMap | TopicMapError] = []
    for bag in bags:
        try:
            maps.append(parse_topic_map(topics / f"{bag.name if bag.is_dir() else bag.stem}.toml"))
        except TopicMapError as exc:
            maps.append(exc)
    return maps


def make_jobs(
    bags: Sequence[Path], out: Path, topic_maps: Sequence[TopicMap | TopicMapError]
) -> list[BagJob]:
    """One job per bag, its outputs in `out/<name>` (`output_names`)."""
    jobs = []
    code = code_version()
    for bag, name, tm in zip(bags, output_names(bags), topic_maps, strict=True):
        try:
            key = manifest_key(bag, tm.sha256 if isinstance(tm, TopicMap) else "", code)
        except (BagFormatError, OSError):
            key = {"bag": str(bag), "unreadable": True}  # fails in its task, with the reason
        jobs.append(BagJob(str(bag), str(out / name), tm, key))
    return jobs


def run_jobs(
    client: Client, jobs: Sequence[BagJob], on_done: Progress | None = None
) -> list[dict[str, Any]]:
    """Run `jobs` on `client`; entries in job order. A task that dies (a killed
    worker) is its bag's failure."""
    from distributed import as_completed

    futures = {
        client.submit(process_bag, job, key=f"bag-{i}-{Path(job.bag).name}", pure=False): i
        for i, job in enumerate(jobs)
    }
    entries: list[dict[str, Any] | None] = [None] * len(jobs)
    for done, future in enumerate(as_completed(futures), start=1):
        i = futures[future]
        try:
            entry = future.result()
        except Exception as exc:
            reason = f"the Dask task died ({type(exc).__name__}: {exc})"
            entry = _failure(jobs[i].bag, Path(jobs[i].output_dir), reason, None)
        entries[i] = entry
        if on_done is not None:
            on_done(done, len(jobs), entry)
    return [e for e in entries if e is not None]


def process_bags(
    inputs: Sequence[str | os.PathLike[str]],
    topics: str | os.PathLike[str],
    out: str | os.PathLike[str],
    workers: int | None = None,
    scheduler: str | None = None,
    on_done: Progress | None = None,
) -> dict[str, Any]:
    """Process every bag of `inputs` with the topic map `topics` (a file for all,
    or a folder of `<bag name>.toml`, `topic_maps_for`) into `out`; the overall
    summary (also written to out/summary.json). Bags whose outputs are
    complete and unchanged are not processed again (`bag_outputs`)."""
    if workers is not None and scheduler is not None:
        raise SunsyncError("give --workers (a new LocalCluster) or --scheduler, not both")
    if workers is not None and workers < 1:
        raise SunsyncError(f"--workers {workers}: give at least 1 worker")
    t0 = time.perf_counter()
    out_dir = Path(out)
    bags = discover_bags(inputs)
    jobs = make_jobs(bags, out_dir, topic_maps_for(bags, Path(topics)))
    entries: list[dict[str, Any] | None] = [None] * len(jobs)
    todo: list[int] = []
    for i, job in enumerate(jobs):
        reused = completed_entry(Path(job.output_dir), job.key)
        if reused is None:
            todo.append(i)
            continue
        entry = entries[i] = {**reused, "skipped": True}
        if on_done is not None:
            on_done(i + 1 - len(todo), len(jobs), entry)
    engine = None
    if todo:
        n = (
            None
            if scheduler
            else min((os.cpu_count() or 1) if workers is None else workers, len(todo))
        )
        with dask_client(n, scheduler) as client:
            engine = scheduler or f"LocalCluster, {len(client.scheduler_info()['workers'])} workers"
            offset = len(jobs) - len(todo)

            def progress(done: int, total: int, entry: dict[str, Any]) -> None:
                if on_done is not None:
                    on_done(offset + done, len(jobs), entry)

            for i, entry in zip(
                todo, run_jobs(client, [jobs[i] for i in todo], progress), strict=True
            ):
                entries[i] = entry
    done = [e for e in entries if e is not None]
    summary = {
        "bags": done,
        "topics": str(topics),
        "ok": sum(e["status"] == "ok" for e in done),
        "failed": sum(e["status"] == "failed" for e in done),
        "skipped": sum(bool(e.get("skipped")) for e in done),
        "engine": engine,
        "wall_s": time.perf_counter() - t0,
    }
    write_json_atomic(out_dir / "summary.json", summary)
    return summary


# --- text ------------------------------------------------------------------------------


def _final(entry: dict[str, Any]) -> str:
    final = entry.get("final_position_m")
    return "" if final is None else "(" + ", ".join(f"{v:.3f}" for v in final) + ")"


def _ape(entry: dict[str, Any]) -> str:
    metrics = entry.get("metrics")
    return "" if not metrics else f"{metrics['ape']['rmse']:.4f}"


def format_summary(summary: dict[str, Any], summary_path: Path) -> str:
    """A table across bags: status, poses, final position, APE RMSE, and the reasons."""
    rows = [
        (
            Path(e["path"]).name,
            e["status"] + (" (reused)" if e.get("skipped") else ""),
            str(e.get("poses", "")),
            _final(e),
            _ape(e),
        )
        for e in summary["bags"]
    ]
    head = ("bag", "status", "poses", "final position (m)", "APE RMSE (m)")
    widths = [max(len(r[c]) for r in [head, *rows]) for c in range(len(head))]
    lines = [
        "  ".join(v.ljust(w) for v, w in zip(r, widths, strict=True)).rstrip()
        for r in [head, *rows]
    ]
    lines.insert(1, "  ".join("-" * w for w in widths))
    reasons = [f"{Path(e['path']).name}: {e['reason']}" for e in summary["bags"] if e["reason"]]
    if reasons:
        lines += ["", "failed:", *(f"  {r}" for r in reasons)]
    lines += [
        "",
        f"{summary['ok']} ok, {summary['failed']} failed, {summary['skipped']} reused "
        f"in {summary['wall_s']:.1f} s; summary: {summary_path}",
    ]
    return "\n".join(lines)


def process_bags_command(
    inputs: Sequence[Path],
    topics: Path,
    out: Path,
    workers: int | None,
    scheduler: str | None,
    json_out: bool,
) -> tuple[str, bool]:
    """Run the batch with a progress bar of bags done (on stderr with --json); the
    text to print (table or JSON) and whether every bag succeeded."""
    import json
    import sys

    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn

    console = Console(file=sys.stderr) if json_out else None
    with Progress(
        TextColumn("[bold]bags[/bold]"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("{task.fields[last]}"),
        transient=True,
        console=console,
    ) as bar:
        task = bar.add_task("bags", total=None, last="starting")

        def on_done(done: int, total: int, entry: dict[str, Any]) -> None:
            bar.update(
                task,
                completed=done,
                total=total,
                last=f"{Path(entry['path']).name} {entry['status']}",
            )

        summary = process_bags(inputs, topics, out, workers, scheduler, on_done)
    text = (
        json.dumps(summary, indent=2) if json_out else format_summary(summary, out / "summary.json")
    )
    return text, summary["failed"] == 0
