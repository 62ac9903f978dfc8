"""Mission sweeps on dask.distributed: seeded variations of one scenario, each a
whole mission, run on a LocalCluster or an existing scheduler.

A sweep is the product of `seeds` x `delays_h`. Case (i, delay) draws from
`numpy.random.default_rng([base_seed, i])`, so a case is the same whatever the
rest of the sweep:

- the start time: when `vary_start` is set, a start drawn uniformly over the
  scenario's window, and TEMPEST must start there (a one-step window);
  otherwise TEMPEST chooses within the whole window;
- the true flux factor: uniform over `flux_range`, multiplying the scenario's
  true flux scale (the world's, never the planner's: section 4.2);
- the injected delay: the rover held in place for `delay` hours from a time
  drawn between 1 h and 8 h of mission time (section 3.5: 3 h behind plan);
- a fault: when `faults` is set, one kind drawn from it, at a time drawn
  between 0.5 h and 8 h, for 60 s.

Each case writes its mission to DIR/<case id>/ and its outcome to the sweep's
DIR/summary.json; a case that fails is reported with its reason, and the others
finish.
"""

from __future__ import annotations

import dataclasses
import itertools
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from sunsync.datasets.errors import SunsyncError
from sunsync.datasets.injection import Delay, Fault, FaultKind, Timeline
from sunsync.datasets.scenarios import Scenario, load_scenario
from sunsync.outputs import write_json_atomic
from sunsync.planning.tempest import TempestConfig

FAULT_DURATION_S = 60.0


@dataclass(frozen=True)
class SweepCase:
    """One mission of a sweep; times are hours after the plan's start."""

    case_id: str
    seed: int
    start_offset_h: float | None  # None: TEMPEST chooses within the scenario's window
    flux_factor: float
    delay_h: float
    delay_at_h: float
    fault: str | None
    fault_at_h: float | None

    def timeline(self) -> Timeline:
        delays = (
            (Delay(self.delay_at_h * 3600.0, self.delay_h * 3600.0),) if self.delay_h > 0 else ()
        )
        faults: tuple[Fault, ...] = ()
        if self.fault is not None and self.fault_at_h is not None:
            faults = (Fault(FaultKind(self.fault), self.fault_at_h * 3600.0, FAULT_DURATION_S),)
        return Timeline(delays, faults, source=f"sweep case {self.case_id}")

    def scenario(self, base: Scenario) -> Scenario:
        true = dataclasses.replace(base.true, flux_scale=base.true.flux_scale * self.flux_factor)
        mission = base.mission
        if self.start_offset_h is not None:
            mission = dataclasses.replace(
                mission,
                start_window_open_ns=mission.start_window_open_ns
                + round(self.start_offset_h * 3600e9),
                start_window_s=TempestConfig().dt_s,  # one TEMPEST step: a fixed start
            )
        return dataclasses.replace(base, true=true, mission=mission)


def sweep_cases(
    base: Scenario,
    seeds: int,
    delays_h: Sequence[float] = (0.0,),
    flux_range: tuple[float, float] = (1.0, 1.0),
    vary_start: bool = False,
    faults: Sequence[str] = (),
    base_seed: int | None = None,
) -> list[SweepCase]:
    """The sweep's cases, in a stable order (seed-major)."""
    if seeds < 1:
        raise SunsyncError(f"--seeds {seeds}: a sweep needs at least one seed")
    for kind in faults:
        if kind not in {k.value for k in FaultKind}:
            raise SunsyncError(
                f"--faults: unknown fault '{kind}'; choose from {[k.value for k in FaultKind]}"
            )
    if any(d < 0 for d in delays_h):
        raise SunsyncError(f"--delays-h {list(delays_h)}: delays must be >= 0 hours")
    lo, hi = flux_range
    if not 0 < lo <= hi:
        raise SunsyncError(f"--flux-range {lo},{hi}: need 0 < low <= high")
    root = base.seed if base_seed is None else base_seed
    window_h = base.mission.start_window_s / 3600.0
    cases = []
    for i, delay in itertools.product(range(seeds), delays_h):
        rng = np.random.default_rng([root, i])
        start = float(rng.uniform(0.0, window_h)) if vary_start else None
        flux = float(rng.uniform(lo, hi))
        delay_at = float(rng.uniform(1.0, 8.0))
        fault = str(rng.choice(list(faults))) if faults else None
        fault_at = float(rng.uniform(0.5, 8.0)) if faults else None
        cases.append(
            SweepCase(
                f"seed{i:03d}-delay{delay:g}h",
                int(rng.integers(2**31)),
                None if start is None else round(start, 3),
                round(flux, 4),
                float(delay),
                round(delay_at, 3),
                fault,
                None if fault_at is None else round(fault_at, 3),
            )
        )
    return cases


def run_case(
    case: SweepCase, base: Scenario, out_dir: Path, fidelity: str, cache_dir: Path | None
) -> dict[str, Any]:
    """One mission; never raises: a failure is returned as its reason."""
    from sunsync.mission import Fidelity, run_mission

    row: dict[str, Any] = {**dataclasses.asdict(case), "status": "failed", "reason": None}
    t0 = time.perf_counter()
    try:
        result = run_mission(
            case.scenario(base),
            out_dir / case.case_id,
            Fidelity(fidelity),
            case.seed,
            cache_dir=cache_dir,
            timeline=case.timeline(),
        )
    except Exception as exc:  # one case's failure must not lose the others
        row["reason"] = f"{type(exc).__name__}: {exc}"
    else:
        s = result.summary
        row.update(
            status="ok",
            reached_final_goal=s.get("reached_final_goal"),
            distance_m=s.get("distance_m"),
            battery_start_wh=s.get("battery_start_wh"),
            battery_end_wh=s.get("battery_end_wh"),
            battery_min_wh=s.get("battery_min_wh"),
            replans=s.get("replans"),
            summary=str(result.summary_path),
        )
    row["wall_s"] = round(time.perf_counter() - t0, 2)
    return row


def _aggregate(rows: list[dict[str, Any]]) -> dict[str, Any]:
    ok = [r for r in rows if r["status"] == "ok"]
    home_full = [
        r
        for r in ok
        if r.get("reached_final_goal")
        and r.get("battery_end_wh") is not None
        and r["battery_end_wh"] >= 0.99 * r["battery_start_wh"]
    ]
    reached = sum(bool(r.get("reached_final_goal")) for r in ok)
    return {
        "cases": len(rows),
        "ok": len(ok),
        "failed": len(rows) - len(ok),
        "reached_final_goal_fraction": None if not ok else round(reached / len(ok), 4),
        "home_full_fraction": None if not ok else round(len(home_full) / len(ok), 4),
    }


def run_sweep(
    scenario_name: str,
    cases: list[SweepCase],
    out_dir: Path,
    fidelity: str = "kinematic",
    workers: int | None = None,
    scheduler: str | None = None,
    cache_dir: Path | None = None,
    on_done: Callable[[int, int], None] | None = None,
) -> dict[str, Any]:
    """Run every case on Dask; write DIR/summary.json and return it."""
    import dask
    from dask.distributed import Client, LocalCluster, as_completed

    base = load_scenario(scenario_name)
    out_dir.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    cluster = None
    if scheduler is None:
        # not daemonic: a physics case starts its own stereo worker process
        with dask.config.set({"distributed.worker.daemon": False}):
            cluster = LocalCluster(
                n_workers=workers or 1, threads_per_worker=1, processes=True, dashboard_address=None
            )
    client = Client(cluster if cluster is not None else scheduler)
    startup_s = time.perf_counter() - t0
    rows: dict[str, dict[str, Any]] = {}
    try:
        futures = [
            client.submit(run_case, c, base, out_dir, fidelity, cache_dir, key=f"case-{c.case_id}")
            for c in cases
        ]
        for n, future in enumerate(as_completed(futures), start=1):
            try:
                row = future.result()
            except Exception as exc:  # a worker lost mid-case
                row = {"case_id": future.key, "status": "failed", "reason": str(exc)}
            rows[row["case_id"]] = row
            if on_done is not None:
                on_done(n, len(cases))
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    ordered = [rows.get(c.case_id) or {"case_id": c.case_id, "status": "failed"} for c in cases]
    summary = {
        "scenario": base.name,
        "fidelity": fidelity,
        "scheduler": scheduler or f"LocalCluster({workers or 1} workers)",
        "cluster_startup_s": round(startup_s, 2),
        "wall_s": round(time.perf_counter() - t0, 2),
        **_aggregate(ordered),
        "runs": ordered,
    }
    write_json_atomic(out_dir / "summary.json", summary)
    return summary


def format_sweep(summary: dict[str, Any]) -> str:
    """A readable table of the sweep's cases."""
    lines = [
        f"{'case':<22} {'status':<7} {'home':<5} {'km':>6} {'end Wh':>7} {'min Wh':>7} "
        f"{'replans':>7}"
    ]
    for r in summary["runs"]:
        if r["status"] != "ok":
            lines.append(f"{r['case_id']:<22} failed  {r.get('reason') or ''}")
            continue
        lines.append(
            f"{r['case_id']:<22} ok      {'yes' if r['reached_final_goal'] else 'no':<5} "
            f"{r['distance_m'] / 1000:>6.2f} {r['battery_end_wh']:>7.0f} "
            f"{r['battery_min_wh']:>7.0f} {r['replans'] if r['replans'] is not None else '-':>7}"
        )
    lines.append(
        f"{summary['ok']}/{summary['cases']} ran; home with full batteries: "
        f"{summary['home_full_fraction']}; {summary['wall_s']:.0f} s wall "
        f"(cluster start {summary['cluster_startup_s']:.1f} s)"
    )
    return "\n".join(lines)
