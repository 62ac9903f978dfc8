"""The online fuser with a fixed lag (`OnlineFuser(lag_s=...)`, the live pose's): its
latest estimates against the full iSAM2's over the same records, and a window that
stays bounded while the drive goes on."""

import numpy as np
import pytest
from loc_synthetic import FRAME, drive
from sunsync.datasets.errors import FusionError
from sunsync.datasets.records import Odometry
from sunsync.localization.fusion import FusionConfig
from sunsync.localization.online import OnlineFuser

LAG_S = 90.0  # more than the 60 s heartbeat, much less than the drive


@pytest.fixture(scope="module")
def estimates() -> tuple[dict[int, np.ndarray], dict[int, np.ndarray], OnlineFuser]:
    """Latest positions of both fusers at every odometry record of a 600 s drive whose
    dGPS drops out for a minute after the first window has been marginalized."""
    d = drive(seed=11, duration_s=600.0, dropouts_s=((300.0, 360.0),))
    full, lagged = OnlineFuser(enu_frame=FRAME), OnlineFuser(enu_frame=FRAME, lag_s=LAG_S)
    out: tuple[dict[int, np.ndarray], dict[int, np.ndarray]] = ({}, {})
    for r in sorted([*d.odometry, *d.gnss, *d.heading, *d.tilt], key=lambda r: r.t_ns):
        for fuser, latest in zip((full, lagged), out, strict=True):
            fuser.add(r)
            if isinstance(r, Odometry):
                est = fuser.update()
                if est is not None:
                    latest[est.t_ns] = np.array(est.position_m)
    return out[0], out[1], lagged


def test_the_lagged_latest_pose_is_the_full_smoothers(estimates) -> None:  # type: ignore[no-untyped-def]
    full, lagged, _ = estimates
    assert full.keys() == lagged.keys() and len(full) > 1000
    diff_m = np.array([np.linalg.norm(full[t] - lagged[t]) for t in full])
    # marginalizing freezes the old keyframes' linearization only: the latest pose
    # moves by well under the 2 cm dGPS noise, also through the drop-out
    assert diff_m.max() < 0.005, diff_m.max()


def test_the_window_holds_the_lag_and_no_more(estimates) -> None:  # type: ignore[no-untyped-def]
    _, _, lagged = estimates
    kept = lagged.isam.calculateEstimate().size()
    per_s = FusionConfig().keyframe_rate_hz
    assert len(lagged.key_t_ns) > 1000
    # one pose per keyframe (plus none else: no IMU), 2 Hz while driving, over the lag
    assert kept <= LAG_S * per_s + 2, kept
    with pytest.raises(FusionError, match="lag_s=None"):
        lagged.trajectory()


def test_a_lag_within_the_heartbeat_is_refused() -> None:
    with pytest.raises(FusionError, match="heartbeat"):
        OnlineFuser(enu_frame=FRAME, lag_s=FusionConfig().heartbeat_s)
