"""The stereo TOML: defaults, derived disparity count, and errors naming file and field."""

from __future__ import annotations

from pathlib import Path

import pytest
from sunsync.datasets.errors import StereoConfigError
from sunsync.perception.stereo_params import (
    SgbmMode,
    StereoParams,
    derived_num_disparities,
    load_stereo_params,
    num_disparities_for,
    params_as_dict,
    params_from_dict,
    with_setting,
)


def test_defaults_validate_and_round_trip() -> None:
    p = StereoParams()
    assert params_from_dict(params_as_dict(p)) == p


def test_num_disparities_reaches_min_range() -> None:
    # Hyperion's pair (section 2.9.1): 20 cm baseline, 60 deg over 640 px -> f = 554.3 px;
    # 1 m needs d = 110.9 px, so 112 disparities (a multiple of 16 covering 0..110.9)
    f_px = 320.0 / 0.5773502691896257
    n = derived_num_disparities(StereoParams(), f_px, 0.20)
    assert n == 112
    assert n >= f_px * 0.20 / 1.0
    assert num_disparities_for(15.0) == 16
    assert num_disparities_for(16.0) == 32  # 0..16 is 17 values


def test_file_overrides_and_explicit_count(tmp_path: Path) -> None:
    path = tmp_path / "stereo.toml"
    path.write_text(
        '[sgbm]\nmode = "hh"\nblock_size_px = 5\np1 = 200\np2 = 800\nnum_disparities = 64\n'
        "[filters]\nmin_range_m = 2.0\n"
    )
    p = load_stereo_params(path)
    assert p.sgbm.mode is SgbmMode.HH
    assert p.sgbm.block_size_px == 5
    assert p.filters.min_range_m == 2.0
    assert derived_num_disparities(p, 500.0, 0.2) == 64


@pytest.mark.parametrize(
    ("text", "field"),
    [
        ("[sgbm]\nblock_size_px = 4\n", "sgbm.block_size_px"),
        ("[sgbm]\np1 = 300\np2 = 200\n", "sgbm.p2"),
        ("[sgbm]\nnum_disparities = 50\n", "sgbm.num_disparities"),
        ('[sgbm]\nmode = "fast"\n', "sgbm.mode"),
        ("[filters]\nmin_range_m = 5.0\nmax_range_m = 4.0\n", "filters.max_range_m"),
        ("[filters]\nmin_range_m = 'near'\n", "filters.min_range_m"),
        ("[sgbm]\nblock = 5\n", "sgbm.block"),
        ("[stereo]\nx = 1\n", "stereo"),
    ],
)
def test_errors_name_file_and_field(tmp_path: Path, text: str, field: str) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(StereoConfigError) as err:
        load_stereo_params(path)
    assert str(path) in str(err.value)
    assert field in str(err.value)


def test_unparsable_and_missing_files(tmp_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text("[sgbm\n")
    with pytest.raises(StereoConfigError, match="not valid TOML"):
        load_stereo_params(bad)
    with pytest.raises(StereoConfigError, match="cannot read"):
        load_stereo_params(tmp_path / "missing.toml")


def test_sweep_setting_by_bare_or_dotted_name() -> None:
    p = with_setting(StereoParams(), "block_size_px", 7)
    assert p.sgbm.block_size_px == 7
    assert with_setting(p, "filters.min_range_m", 1.5).filters.min_range_m == 1.5
    with pytest.raises(StereoConfigError, match="not a stereo parameter"):
        with_setting(p, "nonsense", 1)
    with pytest.raises(StereoConfigError, match="block_size_px"):
        with_setting(p, "block_size_px", 4)
