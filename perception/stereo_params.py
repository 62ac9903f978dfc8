"""Every stereo parameter in one validated TOML: OpenCV SGBM, the filters, the cloud.

Section 2.9.1: Hyperion limited the number of disparities for speed, which is why it
could not range closer than about 1 m. Here the number of disparities is derived the
same way, from baseline x focal / minimum range (rounded up to OpenCV's multiple of
16), unless the file sets it. A file may set any subset of fields; the rest keep the
defaults below (tuned on Middlebury *motorcycle*, see benchmarks/stereo_middlebury.py).

    [sgbm]
    mode = "sgbm_3way"        # sgbm | hh | sgbm_3way | hh4 (cv2.STEREO_SGBM_MODE_*)
    block_size_px = 3
    p1 = 72                   # 8 * block^2
    p2 = 288                  # 32 * block^2
    # num_disparities = 112   # default: derived from the calibration and min_range_m

    [filters]
    left_right_max_diff_px = 0.0  # 1.0: explicit check, 2x SGBM cost (see StereoFilters)
    min_range_m = 1.0
    max_range_m = 12.0
    max_range_step_m = 1.3    # and no farther than where a pixel of disparity spans this

    [cloud]
    voxel_m = 0.05
    stride_px = 2
"""

from __future__ import annotations

import enum
import math
import tomllib
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import cv2
from sunsync.datasets.errors import StereoConfigError


class SgbmMode(enum.Enum):
    """cv2.StereoSGBM modes: path count and memory/speed trade-off."""

    SGBM = "sgbm"  # 5 directions
    HH = "hh"  # full 8-direction dynamic programming (slowest)
    SGBM_3WAY = "sgbm_3way"  # 3-way, fastest
    HH4 = "hh4"

    @property
    def cv2_mode(self) -> int:
        return {
            SgbmMode.SGBM: cv2.STEREO_SGBM_MODE_SGBM,
            SgbmMode.HH: cv2.STEREO_SGBM_MODE_HH,
            SgbmMode.SGBM_3WAY: cv2.STEREO_SGBM_MODE_SGBM_3WAY,
            SgbmMode.HH4: cv2.STEREO_SGBM_MODE_HH4,
        }[self]


@dataclass(frozen=True)
class SgbmParams:
    """cv2.StereoSGBM_create's arguments. `num_disparities` None: derived (see module doc)."""

    mode: SgbmMode = SgbmMode.SGBM_3WAY
    block_size_px: int = 3
    p1: int = 72
    p2: int = 288
    min_disparity_px: int = 0
    num_disparities: int | None = None
    uniqueness_ratio_pct: int = 15
    speckle_window_px: int = 200
    speckle_range_px: int = 2
    disp12_max_diff_px: int = 1  # OpenCV's built-in left-right check (integer px); -1 off
    pre_filter_cap: int = 63


@dataclass(frozen=True)
class StereoFilters:
    """Post-filters on the disparity: an explicit sub-pixel left-right consistency
    check (the right image matched against the left by a second SGBM pass, twice the
    cost; 0 disables it and leaves SGBM's built-in integer check, disp12_max_diff_px),
    a range window, and matching of the left border (both images padded by the
    disparity range so that pixels whose match lies inside the right image get a
    disparity)."""

    left_right_max_diff_px: float = 0.0
    min_range_m: float = 1.0  # section 2.9.1
    max_range_m: float = 12.0
    # ... and no farther than where one pixel of disparity spans this much range,
    # r^2 / (f B): 1.3 m is the 640 x 480 pair's at 12 m, so 320 x 240 (half the focal
    # length) maps to 8.5 m. Assumed rule: at 320 x 240 beyond ~9 m, 1-2 % of the
    # 25 cm cells on open ground read a height spread over 9 cm (0.1-0.5 % nearer, under
    # 0.1 % at 640 x 480 out to 12 m), and each became a phantom wall in the fused map
    max_range_step_m: float = 1.3
    match_left_border: bool = True


@dataclass(frozen=True)
class CloudParams:
    """The map-frame cloud: every `stride_px`-th pixel of rows and columns is
    reprojected (at 7 m a pixel is 1.3 cm across, so 2 still oversamples 5 cm voxels
    there), then voxel-downsampled to `voxel_m`."""

    voxel_m: float = 0.05
    stride_px: int = 2


@dataclass(frozen=True)
class StereoParams:
    sgbm: SgbmParams = field(default_factory=SgbmParams)
    filters: StereoFilters = field(default_factory=StereoFilters)
    cloud: CloudParams = field(default_factory=CloudParams)


_SECTIONS: dict[str, type] = {"sgbm": SgbmParams, "filters": StereoFilters, "cloud": CloudParams}


def num_disparities_for(max_disparity_px: float, min_disparity_px: int = 0) -> int:
    """OpenCV's disparity count covering [min, max]: a positive multiple of 16."""
    span = max(max_disparity_px - min_disparity_px + 1.0, 1.0)
    return int(16 * math.ceil(span / 16.0))


def derived_num_disparities(
    params: StereoParams, focal_px: float, baseline_m: float, doffs_px: float = 0.0
) -> int:
    """The file's `num_disparities`, else the count that reaches min_range_m:
    d_max = focal x baseline / min_range - doffs (Middlebury's doffs, the principal
    points' x offset between the rectified cameras; 0 for a ROS-rectified pair)."""
    if params.sgbm.num_disparities is not None:
        return params.sgbm.num_disparities
    d_max = focal_px * baseline_m / params.filters.min_range_m - doffs_px
    return num_disparities_for(d_max, params.sgbm.min_disparity_px)


def _problem(p: StereoParams) -> tuple[str, Any, str] | None:
    """The first invalid (field, value, fix), or None."""
    s, f, c = p.sgbm, p.filters, p.cloud
    checks: list[tuple[bool, str, Any, str]] = [
        (
            s.block_size_px % 2 == 1 and 1 <= s.block_size_px <= 11,
            "sgbm.block_size_px",
            s.block_size_px,
            "use an odd number from 1 to 11",
        ),
        (s.p1 >= 0, "sgbm.p1", s.p1, "use a non-negative integer (8 * block^2 is usual)"),
        (s.p2 > s.p1, "sgbm.p2", s.p2, f"must exceed p1 = {s.p1} (32 * block^2 is usual)"),
        (
            s.num_disparities is None or (s.num_disparities > 0 and s.num_disparities % 16 == 0),
            "sgbm.num_disparities",
            s.num_disparities,
            "use a positive multiple of 16, or leave it out to derive it",
        ),
        (
            0 <= s.uniqueness_ratio_pct <= 100,
            "sgbm.uniqueness_ratio_pct",
            s.uniqueness_ratio_pct,
            "use 0..100 (5..15 is usual)",
        ),
        (s.speckle_window_px >= 0, "sgbm.speckle_window_px", s.speckle_window_px, "use >= 0"),
        (s.speckle_range_px >= 0, "sgbm.speckle_range_px", s.speckle_range_px, "use >= 0"),
        (
            1 <= s.pre_filter_cap <= 63,
            "sgbm.pre_filter_cap",
            s.pre_filter_cap,
            "use 1..63",
        ),
        (
            f.left_right_max_diff_px >= 0,
            "filters.left_right_max_diff_px",
            f.left_right_max_diff_px,
            "use >= 0 (0 disables the check)",
        ),
        (
            f.min_range_m > 0,
            "filters.min_range_m",
            f.min_range_m,
            "use a positive range in metres (the paper: about 1 m)",
        ),
        (
            f.max_range_m > f.min_range_m,
            "filters.max_range_m",
            f.max_range_m,
            f"must exceed min_range_m = {f.min_range_m}",
        ),
        (
            f.max_range_step_m > 0,
            "filters.max_range_step_m",
            f.max_range_step_m,
            "use a positive range in metres per pixel of disparity",
        ),
        (c.voxel_m > 0, "cloud.voxel_m", c.voxel_m, "use a positive voxel size in metres"),
        (c.stride_px >= 1, "cloud.stride_px", c.stride_px, "use 1 (every pixel) or more"),
    ]
    for ok, name, value, fix in checks:
        if not ok:
            return name, value, fix
    return None


def validated(params: StereoParams, source: str = "stereo parameters") -> StereoParams:
    """`params` unchanged, or StereoConfigError naming the source, field, value and fix."""
    bad = _problem(params)
    if bad is not None:
        name, value, fix = bad
        raise StereoConfigError(f"{source}: field '{name}' = {value!r}: {fix}")
    return params


def _coerce(source: str, section: str, name: str, value: Any, default: Any) -> Any:
    where = f"{source}: field '{section}.{name}' = {value!r}"
    if isinstance(default, SgbmMode) or name == "mode":
        try:
            return SgbmMode(value)
        except ValueError:
            raise StereoConfigError(
                f"{where}: choose one of {[m.value for m in SgbmMode]}"
            ) from None
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise StereoConfigError(f"{where}: use true or false")
        return value
    if isinstance(default, int) or name == "num_disparities":
        if isinstance(value, bool) or not isinstance(value, int):
            raise StereoConfigError(f"{where}: use an integer")
        return value
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise StereoConfigError(f"{where}: use a number")
    return float(value)


def params_from_dict(doc: dict[str, Any], source: str = "stereo parameters") -> StereoParams:
    """StereoParams from a parsed TOML document; unknown sections or fields are errors."""
    out = StereoParams()
    for section, value in doc.items():
        cls = _SECTIONS.get(section)
        if cls is None or not isinstance(value, dict):
            raise StereoConfigError(
                f"{source}: unknown section '{section}'; use [sgbm], [filters] or [cloud]"
            )
        current = getattr(out, section)
        known = {f.name for f in fields(cls)}
        updates = {}
        for name, v in value.items():
            if name not in known:
                raise StereoConfigError(
                    f"{source}: unknown field '{section}.{name}'; known: {sorted(known)}"
                )
            updates[name] = _coerce(source, section, name, v, getattr(current, name))
        out = replace(out, **{section: replace(current, **updates)})
    return validated(out, source)


def load_stereo_params(path: str | Path) -> StereoParams:
    """Read and validate a stereo TOML; StereoConfigError names the file and field."""
    p = Path(path)
    try:
        doc = tomllib.loads(p.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise StereoConfigError(f"{p}: not valid TOML: {exc}") from None
    except OSError as exc:
        raise StereoConfigError(f"{p}: cannot read: {exc.strerror}") from None
    return params_from_dict(doc, str(p))


def with_setting(params: StereoParams, dotted: str, value: Any) -> StereoParams:
    """A copy with one field set, by `section.field` or a unique bare field name
    (for sweeps: `--sweep block_size_px=3,5,7`); validated."""
    section, _, name = dotted.rpartition(".")
    if not section:
        owners = [s for s, cls in _SECTIONS.items() if name in {f.name for f in fields(cls)}]
        if len(owners) != 1:
            raise StereoConfigError(
                f"sweep field '{dotted}': not a stereo parameter; use section.field, "
                f"e.g. sgbm.block_size_px"
            )
        section = owners[0]
    doc = params_as_dict(params)
    return params_from_dict(
        {**doc, section: {**doc[section], name: value}},
        f"sweep {dotted}={value!r}",
    )


def params_as_dict(params: StereoParams) -> dict[str, dict[str, Any]]:
    """The parameters as a TOML-shaped dict (for summary.json and sweeps)."""
    out: dict[str, dict[str, Any]] = {}
    for section in _SECTIONS:
        part = getattr(params, section)
        out[section] = {
            f.name: (getattr(part, f.name).value if f.name == "mode" else getattr(part, f.name))
            for f in fields(part)
            if getattr(part, f.name) is not None
        }
    return out
