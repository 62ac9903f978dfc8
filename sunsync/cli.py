"""The `sunsync` command. Each subcommand parses, calls the library, prints;
known errors become one line on stderr and exit status 1."""

from __future__ import annotations

import functools
import json
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Any, TypeVar

import typer

from sunsync.datasets.errors import SunsyncError

app = typer.Typer(
    help="Sun-synchronous robotic exploration: plan, simulate and drive solar rover circuits.",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    add_completion=False,
)
mission_app = typer.Typer(help="Run missions.", no_args_is_help=True)
scenario_app = typer.Typer(help="List and inspect scenarios.", no_args_is_help=True)
bags_app = typer.Typer(help="Inspect and batch-process ROS 1 and ROS 2 bags.", no_args_is_help=True)
eval_app = typer.Typer(help="Evaluate results against references.", no_args_is_help=True)
app.add_typer(mission_app, name="mission")
app.add_typer(scenario_app, name="scenario")
app.add_typer(bags_app, name="bags")
app.add_typer(eval_app, name="eval")

F = TypeVar("F", bound=Callable[..., Any])
JsonFlag = Annotated[bool, typer.Option("--json", help="Print the result as JSON on stdout.")]


def one_line_errors(fn: F) -> F:
    """Known failures print `error: ...` and exit 1, never a traceback."""

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return fn(*args, **kwargs)
        except SunsyncError as exc:
            typer.echo(f"error: {exc}", err=True)
            raise typer.Exit(1) from None
        except KeyboardInterrupt:
            typer.echo("interrupted", err=True)
            raise typer.Exit(130) from None

    return wrapper  # type: ignore[return-value]


def _print_json(payload: Any) -> None:
    typer.echo(json.dumps(payload, indent=2))


@mission_app.command("run")
@one_line_errors
def mission_run(
    scenario: Annotated[
        str, typer.Option(help="Embedded scenario name or a scenario TOML path.")
    ] = "devon-2001",
    fidelity: Annotated[
        str,
        typer.Option(
            help="World fidelity: 'kinematic' (fast) or 'physics' (pybullet, the navigation "
            "cycle in the loop)."
        ),
    ] = "kinematic",
    planner: Annotated[
        str, typer.Option(help="'tempest', or 'baseline' (its comparator).")
    ] = "tempest",
    seed: Annotated[
        int | None, typer.Option(help="Seed for sensor noise; default: the scenario's.")
    ] = None,
    out: Annotated[
        Path, typer.Option(help="Output directory for the bag, report and summary.json.")
    ] = Path("runs/mission"),
    inject: Annotated[
        Path | None,
        typer.Option(help="Injection timeline TOML: delay, fault, operator tables (README)."),
    ] = None,
    operator_channel: Annotated[
        Path | None,
        typer.Option(help="Live operator commands: a JSON-lines file or named pipe."),
    ] = None,
    record: Annotated[
        str, typer.Option(help="Bag recording profile: mission, full or minimal.")
    ] = "mission",
    max_legs: Annotated[
        int | None,
        typer.Option(help="Physics fidelity: stop after this many driven legs (a slice)."),
    ] = None,
    duration_h: Annotated[
        float | None,
        typer.Option(help="Physics fidelity: stop after this many hours of mission time."),
    ] = None,
    plan: Annotated[
        Path | None,
        typer.Option(help="Run this saved plan (the plan.npz `sunsync plan` writes)."),
    ] = None,
    rerun: Annotated[
        bool, typer.Option(help="Also write DIR/mission.rrd, the bag as a rerun recording.")
    ] = False,
    stereo_px: Annotated[
        str,
        typer.Option(
            help="Physics fidelity: stereo resolution WxH (640x480, the paper's cameras: "
            "about 2.4x slower, cleaner maps)."
        ),
    ] = "320x240",
    json_out: JsonFlag = False,
) -> None:
    """Plan and run a full mission; write DIR/mission_bag, DIR/report.html, DIR/summary.json."""
    from rich.progress import BarColumn, TextColumn, TimeRemainingColumn

    from sunsync.mission import Fidelity, Planner, run_mission

    try:
        fid = Fidelity(fidelity)
        chosen = Planner(planner)
    except ValueError:
        raise SunsyncError(
            f"unknown --fidelity '{fidelity}' or --planner '{planner}'; choose from "
            f"{[f.value for f in Fidelity]} and {[p.value for p in Planner]}"
        ) from None
    with _progress(
        json_out,
        TextColumn("[bold]mission[/bold]"),
        BarColumn(),
        TextColumn("{task.fields[hours]}"),
        TimeRemainingColumn(),
    ) as progress:
        task = progress.add_task("mission", total=1.0, hours="planning")

        def on_progress(done_s: float, total_s: float) -> None:
            progress.update(
                task,
                completed=done_s / max(total_s, 1.0),
                hours=f"{done_s / 3600:.1f} / {total_s / 3600:.1f} h mission time",
            )

        from sunsync.datasets.injection import load_timeline

        timeline = load_timeline(inject) if inject is not None else None
        result = run_mission(
            scenario,
            out,
            fid,
            seed,
            on_progress,
            chosen,
            None,
            timeline,
            operator_channel,
            profile=record,
            max_legs=max_legs,
            duration_h=duration_h,
            plan_file=plan,
            rerun=rerun,
            stereo_size_px=parse_stereo_size(stereo_px),
        )
    s = result.summary
    if json_out:
        _print_json(s)
        return
    typer.echo(
        f"{s['scenario']} ({s['fidelity']}, seed {s['seed']}): "
        f"drove {s['distance_m'] / 1000:.2f} km in {s['duration_s'] / 3600:.2f} h "
        f"of mission time ({s['wall_s']:.0f} s wall)\n"
        f"battery: start {s['battery_start_wh']:.0f} Wh, end {s['battery_end_wh']:.0f} Wh, "
        f"min {s['battery_min_wh']:.0f} Wh (reserve {s['reserve_wh']:.0f} Wh)\n"
        f"localization ATE (unaligned): {s['ate_rmse_m']:.3f} m\n"
        f"bag:     {s['bag']}\nreport:  {s['report']}\nsummary: {result.summary_path}"
    )


@mission_app.command("sweep")
@one_line_errors
def mission_sweep(
    scenario: Annotated[
        str, typer.Option(help="Embedded scenario name or a scenario TOML path.")
    ] = "devon-2001",
    seeds: Annotated[int, typer.Option(help="Seeded variations per delay.")] = 4,
    fidelity: Annotated[str, typer.Option(help="'kinematic' or 'physics'.")] = "kinematic",
    delays_h: Annotated[
        str, typer.Option("--delays-h", help="Injected delays, hours, comma-separated.")
    ] = "0",
    flux_range: Annotated[
        str, typer.Option(help="LOW,HIGH: the world's flux factor is drawn in this range.")
    ] = "1,1",
    vary_start: Annotated[
        bool, typer.Option(help="Draw each start time over the window (else TEMPEST chooses).")
    ] = False,
    faults: Annotated[
        str, typer.Option(help="Fault kinds to draw one from per case, comma-separated.")
    ] = "",
    workers: Annotated[
        int | None, typer.Option(help="Workers of a new Dask LocalCluster (default 1).")
    ] = None,
    scheduler: Annotated[
        str | None, typer.Option(help="Use an existing Dask scheduler, tcp://HOST:PORT.")
    ] = None,
    out: Annotated[Path, typer.Option(help="Output directory: one folder per case.")] = Path(
        "runs/sweep"
    ),
    json_out: JsonFlag = False,
) -> None:
    """Run seeded mission variations (start time, flux, delays, faults) on dask.distributed;
    DIR/summary.json holds every case's outcome. Exit 1 if any case failed."""
    from rich.progress import BarColumn, MofNCompleteColumn, TextColumn

    from sunsync.datasets.scenarios import load_scenario
    from sunsync.sweep import format_sweep, run_sweep, sweep_cases

    def floats(text: str, flag: str) -> list[float]:
        try:
            return [float(v) for v in text.split(",") if v.strip()]
        except ValueError:
            raise SunsyncError(f"{flag} '{text}' is not comma-separated numbers") from None

    lo_hi = floats(flux_range, "--flux-range")
    if len(lo_hi) != 2:
        raise SunsyncError(f"--flux-range '{flux_range}' must be LOW,HIGH")
    cases = sweep_cases(
        load_scenario(scenario),
        seeds,
        floats(delays_h, "--delays-h") or [0.0],
        (lo_hi[0], lo_hi[1]),
        vary_start,
        [f.strip() for f in faults.split(",") if f.strip()],
    )
    with _progress(
        json_out,
        TextColumn("[bold]sweep[/bold]"),
        BarColumn(),
        MofNCompleteColumn(),
    ) as progress:
        task = progress.add_task("sweep", total=len(cases))
        summary = run_sweep(
            scenario,
            cases,
            out,
            fidelity,
            workers,
            scheduler,
            on_done=lambda n, _total: progress.update(task, completed=n),
        )
    typer.echo(json.dumps(summary, indent=2) if json_out else format_sweep(summary))
    if summary["failed"]:
        raise typer.Exit(1)


def _stderr_console() -> Any:
    from rich.console import Console

    return Console(file=sys.stderr)


def _progress(json_out: bool, *columns: Any) -> Any:
    """A transient rich progress bar; with --json it draws on stderr, so that stdout
    stays the JSON alone."""
    from rich.progress import Progress

    return Progress(*columns, transient=True, console=_stderr_console() if json_out else None)


@scenario_app.command("list")
@one_line_errors
def scenario_list(json_out: JsonFlag = False) -> None:
    """List the embedded scenarios."""
    from sunsync.datasets.scenarios import load_scenario, scenario_names

    rows = [{"name": n, "description": load_scenario(n).description} for n in scenario_names()]
    if json_out:
        _print_json(rows)
        return
    width = max(len(r["name"]) for r in rows)
    for r in rows:
        typer.echo(f"{r['name']:<{width}}  {r['description']}")


@scenario_app.command("show")
@one_line_errors
def scenario_show(
    name: Annotated[str, typer.Argument(help="Embedded scenario name or a scenario TOML path.")],
    json_out: JsonFlag = False,
) -> None:
    """Show a scenario's parameters, each with its source or the reason it is assumed."""
    import tomllib

    from sunsync.datasets.scenarios import load_scenario

    sc = load_scenario(name)
    doc = tomllib.loads(Path(sc.source).read_text(encoding="utf-8"))
    params = {
        field: {
            "value": doc[field.split(".")[0]][field.split(".")[1]]["value"],
            "status": p.status,
            "note": p.note,
        }
        for field, p in sc.provenance.items()
    }
    if json_out:
        _print_json(
            {
                "name": sc.name,
                "description": sc.description,
                "source": sc.source,
                "seed": sc.seed,
                "parameters": params,
            }
        )
        return
    typer.echo(f"{sc.name}: {sc.description}\nsource: {sc.source}\nseed: {sc.seed}\n")
    width = max(len(f) for f in params)
    for field, p in params.items():
        value = p["value"]
        shown = f"[{len(value)} points]" if isinstance(value, list) and len(value) > 2 else value
        typer.echo(f"{field:<{width}}  {shown!s:<24} {p['status']:<8} {p['note']}")


@bags_app.command("info")
@one_line_errors
def bags_info(
    bag: Annotated[
        Path, typer.Argument(help="A ROS 2 bag (folder, .mcap or .db3) or a ROS 1 .bag.")
    ],
    json_out: JsonFlag = False,
) -> None:
    """Topics, types, message counts, rates and duration of a bag, like `ros2 bag info`."""
    from sunsync.datasets.bags.info import bag_info, format_bag_info

    info = bag_info(bag)
    if json_out:
        _print_json(info.as_dict())
    else:
        typer.echo(format_bag_info(info))


@bags_app.command("process")
@one_line_errors
def bags_process(
    bags: Annotated[
        list[Path],
        typer.Argument(help="Bags (ROS 1 .bag, ROS 2 folder, .mcap, .db3), or folders of bags."),
    ],
    topics: Annotated[
        Path,
        typer.Option(
            help="Topic map (TOML): which topic carries which sensor; or a folder of "
            "<bag name>.toml, one per bag."
        ),
    ],
    out: Annotated[Path, typer.Option(help="Output directory: one folder per bag.")],
    workers: Annotated[
        int | None,
        typer.Option(help="Worker processes of a new Dask LocalCluster; default: CPUs."),
    ] = None,
    scheduler: Annotated[
        str | None, typer.Option(help="Use an existing Dask scheduler, tcp://HOST:PORT.")
    ] = None,
    json_out: JsonFlag = False,
) -> None:
    """Fuse each bag's trajectory on Dask: per bag DIR/<bag>/ holds trajectory.tum, an
    odometry bag (/localization/odometry), summary.json and metrics against the mapped
    ground truth; DIR/summary.json covers all. Unchanged bags are reused; exit 1 if any fails."""
    from sunsync.bags_process import process_bags_command

    text, all_ok = process_bags_command(bags, topics, out, workers, scheduler, json_out)
    typer.echo(text)
    if not all_ok:
        raise typer.Exit(1)


@eval_app.command("traj")
@one_line_errors
def eval_traj(
    gt: Annotated[str, typer.Argument(help="Reference: a TUM or KITTI file, or bag:PATH:/topic.")],
    est: Annotated[str, typer.Argument(help="Estimate, in the same forms; aligned onto GT.")],
    align: Annotated[str, typer.Option(help="Alignment: none, se3, sim3 or posyaw.")] = "none",
    delta: Annotated[float, typer.Option(help="RPE delta, in --delta-unit.")] = 1.0,
    delta_unit: Annotated[
        str, typer.Option("--delta-unit", help="f (frames) or m (metres).")
    ] = "f",
    max_diff: Annotated[float, typer.Option("--max-diff", help="Max stamp difference, s.")] = 0.01,
    plots: Annotated[Path | None, typer.Option(help="Write PNG plots into this folder.")] = None,
    json_out: JsonFlag = False,
) -> None:
    """APE and RPE (translation in m, rotation in deg) of EST against GT, as evo computes them."""
    from sunsync.eval_traj import eval_traj_command

    typer.echo(eval_traj_command(gt, est, align, delta, delta_unit, max_diff, plots, json_out))


@app.command("feasibility")
@one_line_errors
def feasibility(json_out: JsonFlag = False) -> None:
    """Table 5 of the paper: distance, speed, power and array area for Sun-synchronous
    circuits on Mercury, Earth, the Moon and Mars (equatorial, 80 deg, 5 km radius)."""
    import dataclasses

    from sunsync.planning.feasibility import feasibility_table, format_feasibility

    rows = feasibility_table()
    if json_out:
        _print_json([dataclasses.asdict(r) for r in rows])
    else:
        typer.echo(format_feasibility(rows))


def _window(text: str) -> tuple[int, int]:
    """ISO8601/ISO8601 to [open, close) in ns."""
    import datetime as dt

    try:
        a, b = (
            dt.datetime.fromisoformat(p.strip().replace("Z", "+00:00")) for p in text.split("/")
        )
    except ValueError:
        raise SunsyncError(
            f"--start-window '{text}' is not ISO8601/ISO8601, "
            "e.g. 2001-07-19T00:00Z/2001-07-20T00:00Z"
        ) from None
    if a.tzinfo is None or b.tzinfo is None or b <= a:
        raise SunsyncError(
            f"--start-window '{text}': both ends need a UTC offset and must increase"
        )
    return int(a.timestamp() * 1e9), int(b.timestamp() * 1e9)


@app.command("plan")
@one_line_errors
def plan(
    scenario: Annotated[
        str, typer.Option(help="Embedded scenario name or a scenario TOML path.")
    ] = "devon-2001",
    start_window: Annotated[
        str | None,
        typer.Option("--start-window", help="Override the window: ISO8601/ISO8601 (UTC)."),
    ] = None,
    out: Annotated[Path, typer.Option(help="Output directory for the plan files.")] = Path(
        "runs/plan"
    ),
    cache: Annotated[
        Path | None, typer.Option(help="Lighting cache folder (default ~/.cache/sunsync/lighting).")
    ] = None,
    dem: Annotated[
        Path | None,
        typer.Option(help="Plan on this GeoTIFF instead (with --start-enu-m, --goals)."),
    ] = None,
    start_enu_m: Annotated[
        str | None, typer.Option("--start-enu-m", help="With --dem: start as X,Y in map metres.")
    ] = None,
    goals: Annotated[
        Path | None, typer.Option(help="With --dem: a file of 'x_m,y_m' lines, in order.")
    ] = None,
    json_out: JsonFlag = False,
) -> None:
    """Plan a Sun-synchronous mission with TEMPEST: plan.csv, plan.geojson, plan.png (Fig. 17),
    pointing.png (Fig. 26a) and summary.json, with the baseline planner from the same start."""
    from sunsync.plan_run import run_plan, scenario_from_dem

    window = _window(start_window) if start_window else None
    if dem is not None:
        if start_enu_m is None or goals is None:
            raise SunsyncError("--dem needs --start-enu-m X,Y and --goals FILE")
        try:
            sx, sy = (float(v) for v in start_enu_m.split(","))
        except ValueError:
            raise SunsyncError(f"--start-enu-m '{start_enu_m}' is not X,Y in metres") from None
        s = run_plan(scenario_from_dem(dem, (sx, sy), goals), out, window, cache)
    else:
        s = run_plan(scenario, out, window, cache)
    if json_out:
        _print_json(s)
        return
    b = s["baseline"]
    margin = (
        "the baseline from the same start is infeasible (its battery runs flat)"
        if b["required_initial_wh"] is None
        else f"baseline needs {b['required_initial_wh']:.0f} Wh to start, TEMPEST "
        f"{s['required_initial_wh']:.0f} Wh"
    )
    typer.echo(
        f"{s['scenario']}: start {s['start_utc']}, {s['distance_m'] / 1000:.2f} km in "
        f"{s['duration_s'] / 3600:.1f} h ({s['driving_s'] / 3600:.1f} h driving), "
        f"planned in {s['planning_s']:.1f} s\n"
        f"battery: start {s['battery_start_wh']:.0f} Wh, end {s['battery_end_wh']:.0f} Wh, "
        f"min {s['battery_min_wh']:.0f} Wh (reserve {s['reserve_wh']:.0f} Wh); "
        f"baseline min {b['battery_min_wh']:.0f} Wh\n"
        f"Sun within 15 deg of the panel: "
        f"{100 * (s['incidence_within_15deg_fraction'] or 0):.0f} % of driving (3-D), "
        f"{100 * (s['azimuth_within_15deg_fraction'] or 0):.0f} % (azimuth)\n"
        f"margin: {margin}\nfiles: {out}"
    )


@app.command("view")
@one_line_errors
def view(
    bag: Annotated[Path, typer.Argument(help="A recorded bag (folder or file), ROS 1 or ROS 2.")],
    save: Annotated[
        Path | None,
        typer.Option(help="Also save the recording here (.rrd); default without a display."),
    ] = None,
    spawn: Annotated[
        bool | None,
        typer.Option(
            "--spawn/--no-spawn", help="Open the rerun viewer (default: when a display exists)."
        ),
    ] = None,
    json_out: JsonFlag = False,
) -> None:
    """Open a recorded mission in rerun: fused and true trajectories, plan, maps, images,
    battery, executive status and autonomy mode on one `mission` timeline."""
    from rich.progress import SpinnerColumn, TextColumn

    from sunsync.view import view_bag

    if not bag.exists():
        raise SunsyncError(f"bag {bag} does not exist; pass a bag folder or file")
    with _progress(
        json_out,
        SpinnerColumn(),
        TextColumn("reading {task.fields[n]} messages"),
    ) as progress:
        task = progress.add_task("view", n=0)
        result = view_bag(bag, save, spawn, lambda n: progress.update(task, n=n))
    if json_out:
        _print_json(result)
        return
    logged = ", ".join(f"{k} ({v})" for k, v in result["entities"].items())
    rrd = result["rrd"]
    where = f"saved {rrd}; open it with `rerun {rrd}`" if rrd else "sent to the viewer"
    typer.echo(f"{bag}: {where}\nlogged: {logged}")


stereo_app = typer.Typer(help="Stereo perception tools.", no_args_is_help=True)
app.add_typer(stereo_app, name="stereo")


@stereo_app.command("tune")
@one_line_errors
def stereo_tune(
    source: Annotated[
        list[str],
        typer.Argument(
            help="A bag, a left/right image pair (two files or a folder), or a scenario."
        ),
    ],
    params: Annotated[Path | None, typer.Option(help="Stereo parameters TOML.")] = None,
    sweep: Annotated[
        str | None, typer.Option(help="NAME=V1,V2,...: one entity path per setting.")
    ] = None,
    watch: Annotated[bool, typer.Option(help="Re-run whenever --params changes.")] = False,
    save: Annotated[
        Path | None, typer.Option(help="Save the recording here (default: viewer if a display).")
    ] = None,
    out: Annotated[Path, typer.Option(help="Output directory for summary.json.")] = Path(
        "runs/stereo_tune"
    ),
    frames: Annotated[int, typer.Option(help="At most this many frames.")] = 10,
    focal_px: Annotated[float | None, typer.Option(help="Image pairs: focal length.")] = None,
    baseline_m: Annotated[float | None, typer.Option(help="Image pairs: baseline.")] = None,
    json_out: JsonFlag = False,
) -> None:
    """Tune stereo in rerun (Fig. 12): images, disparity, the cloud coloured by
    traversability, the patch grid as a mesh, per-frame valid fraction and range error."""
    from rich.progress import BarColumn, MofNCompleteColumn, TextColumn

    from sunsync.stereo_tune import run_tune

    with _progress(
        json_out,
        TextColumn("[bold]stereo tune[/bold]"),
        BarColumn(),
        MofNCompleteColumn(),
    ) as bar:

        def progress(total: int) -> Callable[[], None]:
            task = bar.add_task("tune", total=total)
            return lambda: bar.advance(task)

        s = run_tune(
            source, params, sweep, watch, save, out, frames, focal_px, baseline_m, progress
        )
    if json_out:
        _print_json(s)
        return
    where = f"saved {s['recording']}" if s["recording"] else "sent to the viewer"
    typer.echo(f"{' '.join(source)}: {s['frames']} frames, {where}; summary {out / 'summary.json'}")
    for row in s["settings"]:
        err = row["range_error_m"]
        typer.echo(
            f"  {row['entity']:<32} valid {row['valid_fraction']:.3f}  "
            f"range error {'-' if err is None else f'{err:.3f} m'}  "
            f"impassable {row['impassable_fraction']:.3f}  {row['ms_median']:.0f} ms"
        )


sim_app = typer.Typer(help="The physics world: drive it, characterise it.", no_args_is_help=True)
app.add_typer(sim_app, name="sim")


@sim_app.command("drive")
@one_line_errors
def sim_drive_command(
    scenario: Annotated[
        str, typer.Option(help="Embedded scenario name or a scenario TOML path.")
    ] = "devon-2001",
    arc_radius_m: Annotated[
        float, typer.Option(help="R_robot in m, positive left; 'inf' drives straight.")
    ] = float("inf"),
    speed_mps: Annotated[float, typer.Option(help="Commanded speed, m/s.")] = 0.3,
    duration_s: Annotated[float, typer.Option(help="Simulated seconds to drive.")] = 60.0,
    seed: Annotated[int | None, typer.Option(help="World seed; default: the scenario's.")] = None,
    out: Annotated[Path, typer.Option(help="Output directory (bag, summary.json).")] = Path(
        "runs/sim_drive"
    ),
    json_out: JsonFlag = False,
) -> None:
    """Drive a fixed arc in the physics world with the steering controller in the loop;
    record DIR/bag and write DIR/summary.json (with the track's fitted error or radius)."""
    from rich.progress import BarColumn, TextColumn, TimeRemainingColumn

    from sunsync.datasets.scenarios import load_scenario
    from sunsync.sim_drive import check_command, sim_drive

    sc = load_scenario(scenario)
    check_command(sc, arc_radius_m, speed_mps, duration_s)
    with _progress(
        json_out,
        TextColumn("driving"),
        BarColumn(),
        TextColumn("{task.completed:.0f}/{task.total:.0f} s"),
        TimeRemainingColumn(),
    ) as progress:
        task = progress.add_task("drive", total=duration_s)
        summary = sim_drive(
            sc,
            arc_radius_m,
            speed_mps,
            duration_s,
            sc.seed if seed is None else seed,
            out,
            lambda t_s: progress.update(task, completed=t_s),
        )
    if json_out:
        _print_json(summary)
        return
    if "track_error_cm_mean" in summary:
        fit = f"track error {summary['track_error_cm_mean']:.1f} cm mean"
    elif "fitted_radius_m" in summary:
        pct = summary["radius_error_pct"]
        fit = f"fitted radius {summary['fitted_radius_m']:.2f} m ({pct:+.1f} %)"
    else:
        fit = "track too short to fit"
    typer.echo(
        f"{summary['distance_m']:.1f} m in {duration_s:.0f} s, {fit}, "
        f"{summary['collisions']} collisions, {summary['realtime_factor']:.1f}x real time; "
        f"bag {summary['bag']}, summary {out / 'summary.json'}"
    )


def parse_stereo_size(text: str) -> tuple[int, int]:
    """'WxH' (pixels, e.g. '640x480') as (width, height); a SunsyncError otherwise."""
    w, sep, h = text.lower().partition("x")
    if sep and w.isdigit() and h.isdigit() and int(w) >= 32 and int(h) >= 24:
        return int(w), int(h)
    raise SunsyncError(
        f"--stereo-px '{text}' is not WIDTHxHEIGHT in pixels of at least 32x24; "
        "use e.g. 640x480 (the paper's cameras) or 320x240 (faster, noisier maps)"
    )


nav_app = typer.Typer(help="Navigation in the physics world.", no_args_is_help=True)
app.add_typer(nav_app, name="nav")


@nav_app.command("course")
@one_line_errors
def nav_course_command(
    density_fraction: Annotated[
        float, typer.Option(help="Fraction of the corridor covered by impassable rocks.")
    ] = 0.069,
    seeds: Annotated[int, typer.Option(help="Courses 0..N-1, each its own seed.")] = 1,
    length_m: Annotated[float, typer.Option(help="Start-to-goal distance, m (east).")] = 100.0,
    scenario: Annotated[str, typer.Option(help="Embedded scenario name.")] = "devon-2001",
    out: Annotated[Path, typer.Option(help="Output directory (summary.json).")] = Path(
        "runs/nav_course"
    ),
    stereo_px: Annotated[
        str, typer.Option(help="Stereo resolution WxH (320x240: faster, noisier maps).")
    ] = "640x480",
    json_out: JsonFlag = False,
) -> None:
    """Drive seeded obstacle courses (section 3.4) with the closed loop: rendered stereo,
    perception, fused pose, D* and arcs, steering controller, laser bumper; write
    DIR/summary.json (reached, collisions, heading error, compute per cycle)."""
    from rich.progress import BarColumn, TextColumn, TimeRemainingColumn
    from rich.table import Table

    from sunsync.closed_loop import ClosedLoopConfig
    from sunsync.nav_course import CourseSpec, format_rows, nav_course

    config = ClosedLoopConfig(stereo_size_px=parse_stereo_size(stereo_px))
    spec = CourseSpec(density_fraction, length_m, scenario=scenario, config=config)
    with _progress(
        json_out,
        TextColumn("{task.description}"),
        BarColumn(),
        TextColumn("{task.percentage:>3.0f}%"),
        TimeRemainingColumn(),
    ) as progress:
        task = progress.add_task("courses", total=float(seeds))
        summary = nav_course(
            spec,
            seeds,
            out,
            progress=lambda s, f: progress.update(
                task, completed=s + f, description=f"course {s + 1}/{seeds}"
            ),
        )
    if json_out:
        _print_json(summary)
        return
    table = Table(
        "seed", "outcome", "collisions", "heading err deg", "mission s", "cycle ms", "covered"
    )
    for row in format_rows(summary):
        table.add_row(*row)
    from rich.console import Console

    Console().print(table)
    heading = summary["heading_error_deg"]
    typer.echo(
        f"success {summary['success_rate']:.0%} ({summary['seeds']} courses, "
        f"{summary['collisions']} collisions), heading error "
        f"{'-' if heading is None else f'{heading:.1f} deg'}; summary {out / 'summary.json'}"
    )
