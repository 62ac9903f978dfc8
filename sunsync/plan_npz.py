"""A plan saved whole, for `sunsync mission run --plan FILE`: every array of
`planning.plan.Plan` in one NumPy `.npz` (no pickles), with the scenario it was planned
for. plan.csv and plan.geojson are for people and GIS; they drop the predicted panel
output and load, which the executive's energy margin needs, so they are not read back.
"""

from __future__ import annotations

import io
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from sunsync.datasets.errors import PlanFileError
from sunsync.outputs import write_bytes_atomic
from sunsync.planning.plan import Plan

FORMAT = "sunsync-plan-1"
ARRAYS = ("t_ns", "xy_m", "yaw_rad", "speed_mps", "energy_wh", "solar_w", "load_w")


def write_plan_npz(plan: Plan, scenario_name: str, path: Path) -> None:
    """`plan` and the name of its scenario to `path`, atomically."""
    arrays: dict[str, Any] = {
        "format": np.array(FORMAT),
        "scenario": np.array(scenario_name),
        "planner": np.array(plan.planner),
        "reserve_wh": np.array(plan.reserve_wh),
        "margin_wh": np.array(plan.margin_wh),
        "goal_sample": np.asarray(plan.goal_sample, dtype=np.int64),
        **{k: np.asarray(getattr(plan, k)) for k in ARRAYS},
    }
    if plan.action is not None:
        arrays["action"] = np.asarray(plan.action, dtype=np.str_)
    if plan.required_wh is not None:
        arrays["required_wh"] = np.asarray(plan.required_wh, dtype=np.float64)
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    write_bytes_atomic(path, buf.getvalue())


def read_plan_npz(path: Path, scenario_name: str) -> Plan:
    """The plan in `path`, checked to be a sunsync plan for `scenario_name`."""
    try:
        with np.load(path, allow_pickle=False) as z:
            fields = {k: z[k] for k in z.files}
    except FileNotFoundError:
        raise PlanFileError(f"{path}: no such plan file; write one with `sunsync plan`") from None
    except (OSError, ValueError, zipfile.BadZipFile) as exc:
        raise PlanFileError(
            f"{path}: not a plan file ({exc}); pass the plan.npz that `sunsync plan` writes"
        ) from None
    missing = [k for k in ("format", "scenario", "planner", "reserve_wh", "goal_sample", *ARRAYS)
               if k not in fields]  # fmt: skip
    if missing or str(fields["format"]) != FORMAT:
        raise PlanFileError(
            f"{path}: field {missing[0] if missing else 'format'} missing or not {FORMAT}; "
            "pass the plan.npz that `sunsync plan` writes"
        )
    if str(fields["scenario"]) != scenario_name:
        raise PlanFileError(
            f"{path}: field scenario is '{fields['scenario']}', but the mission runs "
            f"'{scenario_name}'; plan this scenario or pass --scenario {fields['scenario']}"
        )
    n = len(fields["t_ns"])
    for k in ARRAYS[1:]:
        if len(fields[k]) != n:
            raise PlanFileError(f"{path}: field {k} has {len(fields[k])} samples, t_ns has {n}")
    if n < 2 or np.any(np.diff(fields["t_ns"]) <= 0):
        raise PlanFileError(f"{path}: field t_ns must hold at least 2 increasing times")
    f64 = {k: fields[k].astype(np.float64) for k in ARRAYS[1:]}
    return Plan(
        planner=str(fields["planner"]),
        t_ns=fields["t_ns"].astype(np.int64),
        xy_m=f64["xy_m"].reshape(n, 2),
        yaw_rad=f64["yaw_rad"],
        speed_mps=f64["speed_mps"],
        energy_wh=f64["energy_wh"],
        solar_w=f64["solar_w"],
        load_w=f64["load_w"],
        goal_sample=fields["goal_sample"].astype(np.int64),
        reserve_wh=float(fields["reserve_wh"]),
        action=fields.get("action"),
        required_wh=fields["required_wh"].astype(np.float64) if "required_wh" in fields else None,
        # plan files from before session 11 carry no margin: their floor is the reserve
        margin_wh=float(fields["margin_wh"]) if "margin_wh" in fields else 0.0,
    )
