"""`sunsync eval traj` at the function level: the JSON shape, the table, the plots,
and one-line errors (the typer wiring in sunsync/cli.py is the lead's)."""

import json
from pathlib import Path

import pytest
from sunsync.datasets.errors import SunsyncError

from sunsync.eval_traj import PLOT_NAMES, eval_traj, eval_traj_command

STATS = {"rmse", "mean", "median", "max", "min", "std", "sse"}
EVO_6DP = 5e-7  # evo prints 6 decimals: half a unit of the last digit, in metres


@pytest.fixture
def tum(shared_data):  # type: ignore[no-untyped-def]
    folder = shared_data("trajectories")
    return (
        str(folder / "freiburg1_xyz-groundtruth.txt"),
        str(folder / "freiburg1_xyz-rgbdslam.txt"),
    )


def test_json_output_shape_and_values(tum, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    out = eval_traj_command(
        *tum, align="se3", delta=1, delta_unit="f", plots=tmp_path / "p", json_out=True
    )
    result = json.loads(out)
    assert result["align"] == "se3"
    assert result["pairs"] == 785  # 788 estimates, 3 without ground truth within 0.01 s
    for key in ("ape", "rpe", "ape_rot_deg", "rpe_rot_deg"):
        assert set(result[key]) == STATS
        assert result[key]["min"] <= result[key]["median"] <= result[key]["max"]
    assert abs(result["ape"]["rmse"] - 0.013470) <= EVO_6DP
    assert abs(result["rpe"]["rmse"] - 0.005764) <= EVO_6DP
    assert result["rpe_pairs"] == 784
    assert sorted(Path(p).name for p in result["plots"]) == sorted(PLOT_NAMES)
    for name in PLOT_NAMES:
        data = (tmp_path / "p" / name).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000
    assert not [f for f in (tmp_path / "p").iterdir() if f.name.startswith(".")]  # no temp left


def test_table_output(tum) -> None:  # type: ignore[no-untyped-def]
    table = eval_traj_command(*tum)
    assert "785 associated pairs" in table and "no alignment" in table
    ape_row = next(line for line in table.splitlines() if line.startswith("APE translation"))
    assert ape_row.split()[3] == "0.020079"  # rmse column, evo's unaligned value


def test_sim3_and_posyaw_do_not_fit_worse_than_their_subsets(tum) -> None:  # type: ignore[no-untyped-def]
    # Sim(3) contains SE(3), which contains position + yaw: least squares can only improve.
    rmse = {a: eval_traj(*tum, align=a)["ape"]["rmse"] for a in ("none", "posyaw", "se3", "sim3")}
    assert rmse["sim3"] <= rmse["se3"] <= rmse["posyaw"] <= rmse["none"]


def test_metres_delta_and_offset(tum) -> None:  # type: ignore[no-untyped-def]
    result = eval_traj(*tum, align="se3", delta=0.5, delta_unit="m", offset_s=0.0, n_align=100)
    assert result["delta_unit"] == "m" and result["rpe_pairs"] >= 10
    assert result["n_align"] == 100


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"align": "umeyama"}, "--align 'umeyama' is not one of none|se3|sim3|posyaw"),
        ({"delta_unit": "s"}, "--delta-unit 's' is not one of f|m"),
        ({"delta": 0}, "whole number >= 1"),
    ],
)
def test_bad_options_are_sunsync_errors(tum, kwargs: dict[str, object], match: str) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(SunsyncError, match=match):
        eval_traj(*tum, **kwargs)  # type: ignore[arg-type]
