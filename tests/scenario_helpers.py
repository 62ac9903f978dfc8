"""Small scenarios for fast end-to-end tests, written from devon-2001's TOML."""

from __future__ import annotations

import re
from pathlib import Path

from sunsync.datasets import scenarios

DEVON = Path(__file__).resolve().parents[1] / "datasets" / "scenario_files" / "devon-2001.toml"

# the fields every mission's summary.json has (README's table), at either fidelity
MISSION_SUMMARY_FIELDS = frozenset(
    {
        "scenario", "fidelity", "seed", "distance_m", "duration_s", "wall_s",
        "battery_start_wh", "battery_end_wh", "battery_min_wh", "reserve_wh",
        "autonomy_fraction", "collisions", "replans", "faults", "ate_rmse_m", "bag", "report",
        "peak_rss_bytes",
    }
)  # fmt: skip

# a 4-leg, ~1.2 km clockwise circuit from the devon-2001 start
SMALL_GOALS = "[[700.0, -1000.0], [560.0, -760.0], [820.0, -640.0], [919.0, -919.0]]"


# the synthetic-terrain parameters, which a scenario on a loaded DEM must not carry
SYNTHETIC_KEYS = ("size_m", *scenarios.SYNTHETIC_KEYS)


def small_scenario(folder: Path, drop: tuple[str, ...] = (), **replace: str) -> Path:
    """devon-2001 with a short circuit; `replace` maps a parameter line's start to a new
    line, and the parameters named in `drop` are removed."""
    text = DEVON.read_text()
    text = re.sub(
        r"goals_xy_m = \{.*?\] \}",
        f'goals_xy_m = {{ status = "assumed", reason = "test circuit", value = {SMALL_GOALS} }}',
        text,
        flags=re.S,
    )
    text = text.replace('name = "devon-2001"', 'name = "small-test"')
    for key in drop:
        text = re.sub(rf"^{re.escape(key)} = .*\n", "", text, flags=re.M)
    for start, line in replace.items():
        text = re.sub(rf"^{re.escape(start)}.*$", line, text, flags=re.M)
    path = folder / "small.toml"
    path.write_text(text)
    return path
