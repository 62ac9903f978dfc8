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
bags_app = typer.Typer(help="Inspect ROS 1 and ROS 2 bags.", no_args_is_help=True)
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
        str, typer.Option(help="World fidelity: 'kinematic' (the only one so far).")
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
    json_out: JsonFlag = False,
) -> None:
    """Plan and run a full mission; write DIR/mission_bag, DIR/report.html, DIR/summary.json."""
    from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn

    from sunsync.mission import Fidelity, Planner, run_mission

    try:
        fid = Fidelity(fidelity)
        chosen = Planner(planner)
    except ValueError:
        raise SunsyncError(
            f"unknown --fidelity '{fidelity}' or --planner '{planner}'; choose from "
            f"{[f.value for f in Fidelity]} and {[p.value for p in Planner]}"
        ) from None
    with Progress(
        TextColumn("[bold]mission[/bold]"),
        BarColumn(),
        TextColumn("{task.fields[hours]}"),
        TimeRemainingColumn(),
        transient=True,
        console=None if not json_out else _stderr_console(),
    ) as progress:
        task = progress.add_task("mission", total=1.0, hours="planning")

        def on_progress(done_s: float, total_s: float) -> None:
            progress.update(
                task,
                completed=done_s / max(total_s, 1.0),
                hours=f"{done_s / 3600:.1f} / {total_s / 3600:.1f} h mission time",
            )

        result = run_mission(scenario, out, fid, seed, on_progress, chosen)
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


def _stderr_console() -> Any:
    from rich.console import Console

    return Console(file=sys.stderr)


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
    from rich.progress import Progress, SpinnerColumn, TextColumn

    from sunsync.view import view_bag

    if not bag.exists():
        raise SunsyncError(f"bag {bag} does not exist; pass a bag folder or file")
    with Progress(
        SpinnerColumn(),
        TextColumn("reading {task.fields[n]} messages"),
        transient=True,
        console=None if not json_out else _stderr_console(),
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
