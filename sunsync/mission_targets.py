"""Issue 8's "Figures to reach" for one mission: each figure measured from the
mission's summary.json (and the run's wall time and peak memory), its target, and
whether it is met. `benchmarks/mission.py` prints them.

The wall-time target depends on the fidelity: the physics mission must run its 24
hours in 30 minutes on 2 cores (48x real time); the kinematic one in 60 s, planning
included. A target that cannot be judged (collisions at kinematic fidelity, which
has no contact model) is `None`, never a pass.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

CIRCUIT_MIN_M = 6000.0
BATTERY_END_TOLERANCE = 0.01  # end at least at start - 1 %
AUTONOMOUS_MIN = 0.90
ATE_MAX_M = 0.10
PHYSICS_WALL_PER_DAY_S = 1800.0  # 30 min for the 24 h
KINEMATIC_WALL_MAX_S = 60.0
PEAK_RSS_MAX_BYTES = 3 * 2**30
BAG_MAX_BYTES = 2e9


@dataclass(frozen=True)
class FigureRow:
    figure: str
    value: float | int | None
    unit: str
    target: str
    passed: bool | None  # None: not measurable at this fidelity

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def figure_rows(
    summary: dict[str, Any], wall_s: float, peak_rss_bytes: int | None
) -> list[FigureRow]:
    """The issue's table for one run's summary.json (`peak_rss_bytes` None: not measured,
    as in the summary of a run from before the field)."""
    s = summary
    start, end, low = s["battery_start_wh"], s["battery_end_wh"], s["battery_min_wh"]
    reserve = s["reserve_wh"]
    auto = s["autonomy_fraction"]["autonomous"]
    collisions = s["collisions"]
    mission_s = float(s["duration_s"])
    factor = mission_s / wall_s if wall_s > 0 else None
    physics = s["fidelity"] == "physics"
    world_s = (s.get("stage_wall_s") or {}).get("world")
    if physics:
        # the target scales with the mission's length: 30 min per 24 h of mission time
        wall_max_s = PHYSICS_WALL_PER_DAY_S * max(mission_s, 1.0) / 86400.0
        wall_target = f"<= {wall_max_s:.0f} s (30 min per 24 h: >= 48x real time)"
    else:
        wall_max_s = KINEMATIC_WALL_MAX_S
        wall_target = "<= 60 s for the whole mission, planning included"
    return [
        FigureRow(
            "circuit length",
            s["distance_m"],
            "m",
            f">= {CIRCUIT_MIN_M:.0f} m, final goal reached",
            bool(s["distance_m"] >= CIRCUIT_MIN_M and s.get("reached_final_goal")),
        ),
        FigureRow("battery at the start", start, "Wh", "(reference)", None),
        FigureRow(
            "battery at the end",
            end,
            "Wh",
            f">= {start * (1 - BATTERY_END_TOLERANCE):.1f} Wh (start - 1 %)",
            bool(end >= start * (1 - BATTERY_END_TOLERANCE)),
        ),
        FigureRow(
            "battery minimum",
            low,
            "Wh",
            f"> {reserve:.1f} Wh (the reserve)",
            bool(low > reserve),
        ),
        FigureRow(
            "driving time autonomous",
            round(100 * auto, 2),
            "%",
            f">= {100 * AUTONOMOUS_MIN:.0f} %",
            bool(auto >= AUTONOMOUS_MIN),
        ),
        FigureRow(
            "collisions",
            collisions,
            "",
            "0" if collisions is not None else "0 (not modelled at kinematic fidelity)",
            None if collisions is None else bool(collisions == 0),
        ),
        FigureRow(
            "localization ATE (unaligned, map)",
            s["ate_rmse_m"],
            "m",
            f"<= {ATE_MAX_M:.2f} m",
            bool(s["ate_rmse_m"] <= ATE_MAX_M),
        ),
        FigureRow("wall time", round(wall_s, 1), "s", wall_target, bool(wall_s <= wall_max_s)),
        FigureRow(
            "x real time",
            None if factor is None else round(factor, 1),
            "x",
            ">= 48x" if physics else f">= {mission_s / KINEMATIC_WALL_MAX_S:.0f}x (60 s)",
            None if factor is None else bool(wall_s <= wall_max_s),
        ),
        FigureRow(
            "x real time, world loop only",
            None if not world_s else round(mission_s / world_s, 1),
            "x",
            "(info: planning, fusion, bag, report excluded)",
            None,
        ),
        FigureRow(
            "peak memory (RSS)",
            None if peak_rss_bytes is None else round(peak_rss_bytes / 2**30, 3),
            "GiB",
            "<= 3 GiB",
            None if peak_rss_bytes is None else bool(peak_rss_bytes <= PEAK_RSS_MAX_BYTES),
        ),
        FigureRow(
            "bag size (mission profile)",
            round(s["bag_bytes"] / 1e9, 3),
            "GB",
            "<= 2 GB",
            bool(s["bag_bytes"] <= BAG_MAX_BYTES),
        ),
    ]


def format_rows(rows: list[FigureRow]) -> str:
    """The table as text: figure, value, target, pass / FAIL / n/a."""
    mark = {True: "pass", False: "FAIL", None: "n/a"}
    lines = [f"{'figure':<36}{'value':>14}  {'target':<52}result"]
    for r in rows:
        value = "null" if r.value is None else f"{r.value:g} {r.unit}".rstrip()
        result = "" if r.target.startswith("(") else mark[r.passed]
        lines.append(f"{r.figure:<36}{value:>14}  {r.target:<52}{result}")
    return "\n".join(lines)
