"""`sunsync stereo tune` headless: a synthetic ground-plane pair, a sweep, the saved
.rrd read back with rerun's own reader, and summary.json."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest
from rerun.chunk import RrdReader
from sunsync.datasets.errors import SunsyncError

from sunsync.stereo_tune import run_tune

W, H, F, B, CAM_H = 320, 240, 277.0, 0.2, 1.5


def ground_pair(folder: Path) -> tuple[Path, Path]:
    """A level camera 1.5 m above flat ground: row v below the horizon sees the ground
    at depth f h / (v - cy), i.e. disparity B (v - cy) / h; right(x) = left(x + d)."""
    rng = np.random.default_rng(5)
    tex = cv2.GaussianBlur(rng.random((H, W + 64)).astype(np.float32), (0, 0), 1.0)
    tex = (255 * (tex - tex.min()) / np.ptp(tex)).astype(np.uint8)
    left = np.ascontiguousarray(tex[:, :W])
    ys, xs = np.mgrid[0:H, 0:W].astype(np.float32)
    d = np.maximum(B * (ys - (H - 1) / 2) / CAM_H, 0.0).astype(np.float32)
    right = cv2.remap(tex, xs + d, ys, cv2.INTER_LINEAR)
    lp, rp = folder / "left.png", folder / "right.png"
    cv2.imwrite(str(lp), left)
    cv2.imwrite(str(rp), right)
    return lp, rp


def test_headless_sweep_saves_the_entities(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    ground_pair(tmp_path)
    out = tmp_path / "out"
    summary = run_tune([str(tmp_path)], None, "block_size_px=3,5", False, None, out, 1, F, B)
    rrd = out / "stereo_tune.rrd"
    assert summary["recording"] == str(rrd) and rrd.is_file()
    paths = set(RrdReader(rrd).store().schema().entity_paths())
    for entity in ("tune/block_size_px_3", "tune/block_size_px_5"):
        for leaf in ("disparity", "range", "cloud", "patches", "stats/valid_fraction"):
            assert f"/{entity}/{leaf}" in paths, (entity, leaf, sorted(paths))
    assert {"/input/left", "/input/right"} <= paths
    written = json.loads((out / "summary.json").read_text())
    rows = {r["setting"]: r for r in written["settings"]}
    assert set(rows) == {"block_size_px=3", "block_size_px=5"}
    assert rows["block_size_px=5"]["params"]["sgbm"]["block_size_px"] == 5
    # flat ground fills rows below the horizon; inside 1-12 m that is 92 of 240 rows
    # (0.38 of the image): most of it matches, and none of it is impassable
    # the ground from 1 m out to the pair's far limit (8.5 m at f = 277 px): rows 49-120
    # below the horizon, 0.30 of the image
    assert rows["block_size_px=3"]["valid_fraction"] > 0.25
    assert rows["block_size_px=3"]["impassable_fraction"] < 0.05


def test_bad_sources_and_sweeps_are_one_line_errors(tmp_path: Path) -> None:
    with pytest.raises(SunsyncError, match="not a file, folder or scenario"):
        run_tune(["no-such-thing"], None, None, False, tmp_path / "x.rrd", tmp_path)
    lp, rp = ground_pair(tmp_path)
    with pytest.raises(SunsyncError, match="--focal-px"):
        run_tune([str(lp), str(rp)], None, None, False, tmp_path / "x.rrd", tmp_path)
    with pytest.raises(SunsyncError, match="NAME=V1"):
        run_tune([str(lp), str(rp)], None, "block", False, tmp_path / "x.rrd", tmp_path, 1, F, B)
    with pytest.raises(SunsyncError, match="--watch needs --params"):
        run_tune([str(lp), str(rp)], None, None, True, tmp_path / "x.rrd", tmp_path, 1, F, B)


def test_bag_source_with_pose_and_true_depth(tmp_path: Path) -> None:
    from scipy.spatial.transform import Rotation
    from sunsync.datasets.bags import PROFILES, BagWriter
    from sunsync.datasets.records import Image, ImageEncoding, TfMessage, TransformStamped

    from sunsync.stereo_sources import LEVEL_CAMERA, pinhole_pair

    lp, rp = ground_pair(tmp_path)
    left, right = (cv2.imread(str(p), cv2.IMREAD_GRAYSCALE) for p in (lp, rp))
    v = np.arange(H, dtype=np.float32)[:, None] - (H - 1) / 2
    with np.errstate(divide="ignore"):
        depth = np.where(v > 0, F * CAM_H / v, np.inf) * np.ones((1, W), np.float32)
    li, ri = pinhole_pair(W, H, F, B)
    q = Rotation.from_matrix(LEVEL_CAMERA[:3, :3]).as_quat(scalar_first=True)
    pose = TransformStamped(0, "map", "left", (0.0, 0.0, CAM_H), tuple(float(x) for x in q))
    t = 1_000_000_000
    bag = tmp_path / "bag"
    with BagWriter(bag, profile=PROFILES["full"]) as w:
        w.write("/tf_static", TfMessage((pose,)), t_ns=t)
        w.write("/stereo/left/camera_info", li, t_ns=t)
        w.write("/stereo/right/camera_info", ri, t_ns=t)
        w.write("/ground_truth/depth", Image(t, "left", ImageEncoding.DEPTH_32FC1, depth))
        w.write("/stereo/left/image_raw", Image(t, "left", ImageEncoding.MONO8, left))
        w.write("/stereo/right/image_raw", Image(t, "right", ImageEncoding.MONO8, right))
    s = run_tune([str(bag)], None, None, False, tmp_path / "t.rrd", tmp_path / "out")
    row = s["settings"][0]
    assert s["frames"] == 1 and s["pose_frames"] == ["map"]
    # bilinear shifts of a texture at 1.7-12 m: median range error a few cm (0.1 px at
    # d = 4.6 px is 26 cm at 12 m, 0.1 px at 16 px is 1 cm at 1.7 m)
    assert row["range_error_m"] is not None and row["range_error_m"] < 0.1
    paths = set(RrdReader(tmp_path / "t.rrd").store().schema().entity_paths())
    assert {"/tune/base/stats/range_error_m", "/input/depth_truth"} <= paths


def test_watch_reruns_when_the_params_file_changes(tmp_path: Path) -> None:
    import threading
    import time

    lp, rp = ground_pair(tmp_path)
    params = tmp_path / "stereo.toml"
    params.write_text("[sgbm]\nblock_size_px = 3\n")

    def edit() -> None:
        time.sleep(1.0)
        params.write_text("[sgbm]\nblock_size_px = 7\np1 = 392\np2 = 1568\n")

    editor = threading.Thread(target=edit)
    editor.start()
    s = run_tune(
        [str(lp), str(rp)],
        params,
        None,
        True,
        tmp_path / "w.rrd",
        tmp_path,
        1,
        F,
        B,
        max_runs=2,
    )
    editor.join()
    assert s["runs"] == 2
    assert s["settings"][0]["params"]["sgbm"]["block_size_px"] == 7


def test_middlebury_calib_scales_to_the_quarter_size_pair(tmp_path: Path) -> None:
    """motorcycle's calib.txt (full size, 2964 px) read for skimage's 741 px pair gives
    the values shared/data/README.md lists: f 994.978 px, doffs 31.086 px, 193.001 mm."""
    from sunsync.stereo_sources import middlebury_calib

    calib = tmp_path / "calib.txt"
    calib.write_text(
        "cam0=[3979.911 0 1244.772; 0 3979.911 1019.507; 0 0 1]\n"
        "cam1=[3979.911 0 1369.115; 0 3979.911 1019.507; 0 0 1]\n"
        "doffs=124.343\nbaseline=193.001\nwidth=2964\nheight=1988\nndisp=270\n"
    )
    f, _, _, doffs, baseline = middlebury_calib(calib, 741)
    assert f == pytest.approx(994.978, abs=1e-3)
    assert doffs == pytest.approx(31.086, abs=1e-3)
    assert baseline == pytest.approx(0.193001)
    calib.write_text("baseline=1\n")
    with pytest.raises(SunsyncError, match=r"not a Middlebury calib\.txt"):
        middlebury_calib(calib, 741)
