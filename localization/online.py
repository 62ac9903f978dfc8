"""Online fusion with iSAM2: records go in as they arrive, each keyframe's factors
(the same `graph.KeyframeGraph` as batch) go into an incremental smoother, and
`update()` answers with the latest keyframe's pose and marginal covariance.

With `lag_s` the smoother is gtsam's IncrementalFixedLagSmoother instead: keyframes
older than `lag_s` before the newest are marginalized out, so that an update costs the
same after a day of driving as after a minute. Over the whole graph iSAM2's update grew
with it: fed the whole bag of session 12's 18 h physics mission (62k keyframes, 97.5k
navigation cycles, `benchmarks/live_fuser_replay.py`), `update()` took a median 1.9 ms
over the first 4k keyframes and 26-38 ms from 52k on, 862 s in all; with a 120 s lag
0.6-2 ms throughout, 132 s in all, and the live poses within 2.8 mm of the full
smoother's. The live pose (`live_pose.FusedPose`) uses a lag; the full smoother remains
for `trajectory()`.

Keyframes follow batch's rule (`keyframes.keyframes_after`) on the candidate
stream. A candidate is only decided once records more than `gnss_association_s` newer
have arrived, so that a fix stamped just after it can still anchor it, as in batch.
Records must arrive in time order per stream; only the records since the last
keyframe are kept.

World frame: ENU at the first GNSS fix when GNSS is fused (origin at the first
fix), else the first pose's (origin at the first position). `trajectory()`
returns the smoothed keyframes shifted as batch shifts them, so that the two can
be compared.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import Any

import gtsam
import numpy as np
from numpy.typing import NDArray
from sunsync.datasets.errors import FusionError
from sunsync.datasets.geodesy import EnuFrame
from sunsync.datasets.records import GnssFix, GnssHeading, ImuSample, Odometry, Tilt
from sunsync.localization.batch import candidates, extract
from sunsync.localization.fusion import FusedTrajectory, FusionConfig
from sunsync.localization.graph import (
    B,
    GnssLockout,
    KeyframeGraph,
    V,
    X,
    pose_covariance_world,
    quat_wxyz,
)
from sunsync.localization.keyframes import NO_ANCHOR_NS, keyframes_after
from sunsync.localization.sensor_set import Extrinsic, SensorSet
from sunsync.localization.streams import (
    GnssArrays,
    Streams,
    gnss_enu,
    gnss_frame,
    gnss_variances,
    nearest_within,
)

FloatArray = NDArray[np.float64]
Record = Odometry | ImuSample | GnssFix | GnssHeading | Tilt


@dataclass(frozen=True)
class OnlineEstimate:
    """The latest keyframe: pose of base_link in the world and its marginal covariance
    (6 x 6, ROS order x y z rx ry rz, world axes)."""

    t_ns: int
    position_m: tuple[float, float, float]
    quat_wxyz: tuple[float, float, float, float]
    covariance: FloatArray
    keyframes: int
    gnss_rejected: int


@dataclass
class _Buffers:
    odometry: list[Odometry] = field(default_factory=list)
    imu: list[ImuSample] = field(default_factory=list)
    gnss: list[GnssFix] = field(default_factory=list)
    heading: list[GnssHeading] = field(default_factory=list)
    tilt: list[Tilt] = field(default_factory=list)


class OnlineFuser:
    """iSAM2 over Pose3 keyframes; see the module docstring."""

    def __init__(
        self,
        config: FusionConfig = FusionConfig(),  # noqa: B008 - frozen, hence safe to share
        odometry_use: frozenset[str] = frozenset({"twist"}),
        imu_use: frozenset[str] = frozenset(),
        extrinsics: Mapping[str, Extrinsic] | None = None,
        enu_frame: EnuFrame | None = None,
        lag_s: float | None = None,
    ) -> None:
        self.cfg = config
        self.template = SensorSet(
            odometry_use=odometry_use,
            imu_use=imu_use,
            extrinsics=dict(extrinsics or {}),
            enu_frame=enu_frame,
        )
        params = gtsam.ISAM2Params()
        # QR, not Cholesky: Cholesky squares the condition number, and a parked step's
        # 2 mm odometry after a pose known to metres (a first keyframe with no fix of
        # its own, or the end of a long drop-out) threw IndeterminantLinearSystem
        params.setFactorization("QR")
        params.setRelinearizeThreshold(0.01)
        params.relinearizeSkip = 1
        # a keyframe's factors join it to the one before, at most a heartbeat earlier
        if lag_s is not None and not lag_s > config.heartbeat_s:
            raise FusionError(
                f"OnlineFuser lag_s = {lag_s}: use more than the keyframe heartbeat "
                f"({config.heartbeat_s} s), or None to smooth every keyframe"
            )
        self.lag_s = lag_s
        self.isam: gtsam.ISAM2 | gtsam.IncrementalFixedLagSmoother = (
            gtsam.ISAM2(params)
            if lag_s is None
            else gtsam.IncrementalFixedLagSmoother(lag_s, params)
        )
        self.buf = _Buffers()
        self.key_t_ns: list[int] = []
        self.estimate = gtsam.Values()
        self.last_cov = np.eye(6)
        self.latest_ns = -(2**62)
        self.gnss_rejected = 0
        self._latest: OnlineEstimate | None = None
        self._lockout = GnssLockout(config.gnss_lockout_fixes)
        self._anchored_ns = NO_ANCHOR_NS  # the last keyframe with a fix near it
        self._gnss_enu = np.zeros((0, 3))  # ENU of the buffered fixes converted so far
        self._frame: EnuFrame | None = None

    def add(self, record: Record) -> None:
        """Buffer one record (Odometry, ImuSample, GnssFix, GnssHeading or Tilt)."""
        slots: dict[type, list[Any]] = {
            Odometry: self.buf.odometry,
            ImuSample: self.buf.imu,
            GnssFix: self.buf.gnss,
            GnssHeading: self.buf.heading,
            Tilt: self.buf.tilt,
        }
        slots[type(record)].append(record)
        self.latest_ns = max(self.latest_ns, record.t_ns)
        if isinstance(record, GnssFix) and self.template.enu_frame is None:
            self.template = replace(self.template, enu_frame=gnss_frame([record]))

    def update(self) -> OnlineEstimate | None:
        """Add every keyframe now decidable; the latest keyframe's estimate (None
        before the first)."""
        if self.key_t_ns and not self._maybe_due():
            return self.latest()
        streams = self._streams()
        t, speed, _ = candidates(streams)
        tol_ns = int(self.cfg.gnss_association_s * 1e9)
        # strictly: a fix stamped exactly gnss_association_s after a candidate may still
        # be on its way while records of the newest stamp arrive one by one
        settled = t[t < self.latest_ns - tol_ns]
        if len(settled) == 0:
            return self.latest()

        def anchored_at(stamps: NDArray[np.int64]) -> NDArray[np.bool_]:
            if not len(streams.gnss.t_ns):
                return np.ones(len(stamps), dtype=np.bool_)
            return nearest_within(streams.gnss.t_ns, stamps, tol_ns) >= 0

        if not self.key_t_ns:
            f = KeyframeGraph(streams, self.cfg, settled[:1], 0).first()
            self._commit(f.graph, f.values, int(settled[0]))
            if anchored_at(settled[:1])[0]:
                self._anchored_ns = int(settled[0])
        last = self.key_t_ns[-1]
        after = settled > last
        cand, cand_speed = settled[after], speed[: len(settled)][after]
        anchored = anchored_at(cand)
        chosen = keyframes_after(
            np.ascontiguousarray(cand),
            np.ascontiguousarray(cand_speed),
            anchored,
            last,
            self._anchored_ns,
            self.cfg.moving_speed_mps,
            int(1e9 / self.cfg.keyframe_rate_hz),
            int(self.cfg.heartbeat_s * 1e9),
        )
        if len(chosen):
            if np.any(anchored[chosen]):
                self._anchored_ns = int(cand[chosen][anchored[chosen]][-1])
            run = np.concatenate([[last], cand[chosen]]).astype(np.int64)
            builder = KeyframeGraph(streams, self.cfg, run, len(self.key_t_ns) - 1)
            for j in range(1, len(run)):
                f = builder.next(j, self.estimate, self.last_cov, self._lockout.reanchor)
                self._lockout.saw(f)
                self.gnss_rejected += f.gnss_rejected
                self._commit(f.graph, f.values, int(run[j]))
        self._trim()
        return self.latest()

    def _maybe_due(self) -> bool:
        """Whether a keyframe could be decided now: the newest settled stamp is after the
        last keyframe and at least the shorter period after the last anchored one, which
        is no later than the last keyframe (keyframes.py; cheap: saves rebuilding arrays)."""
        period = min(1e9 / self.cfg.keyframe_rate_hz, self.cfg.heartbeat_s * 1e9)
        settled = self.latest_ns - int(self.cfg.gnss_association_s * 1e9) - 1
        return settled > self.key_t_ns[-1] and settled - self._anchored_ns >= int(
            period - period / 100
        )

    def _commit(self, graph: gtsam.NonlinearFactorGraph, values: gtsam.Values, t_ns: int) -> None:
        """iSAM2 update; only the latest keyframe's variables are read back (the next
        keyframe's prediction needs no more), so the cost does not grow with the graph.
        The fixed-lag smoother stamps the new variables (seconds after the first
        keyframe, which keeps the float's resolution)."""
        if isinstance(self.isam, gtsam.ISAM2):
            self.isam.update(graph, values)
        else:
            t0_ns = self.key_t_ns[0] if self.key_t_ns else t_ns
            stamps = gtsam.FixedLagSmootherKeyTimestampMap()
            for key in values.keys():  # noqa: SIM118 - gtsam.Values is not iterable
                stamps.insert((key, (t_ns - t0_ns) / 1e9))
            self.isam.update(graph, values, stamps)
        k = len(self.key_t_ns)
        self.key_t_ns.append(t_ns)
        latest = gtsam.Values()
        latest.insert(X(k), self.isam.calculateEstimatePose3(X(k)))
        if values.exists(V(k)):
            latest.insert(V(k), self.isam.calculateEstimateVector(V(k)))
            latest.insert(B(k), self.isam.calculateEstimateConstantBias(B(k)))
        self.estimate = latest
        self.last_cov = self.isam.marginalCovariance(X(k))

    def latest(self) -> OnlineEstimate | None:
        """The latest keyframe's estimate (None before the first)."""
        if not self.key_t_ns:
            return None
        k = len(self.key_t_ns) - 1
        if self._latest is None or self._latest.keyframes != k + 1:
            pose = self.estimate.atPose3(X(k))
            x, y, z = (float(v) for v in pose.translation())
            qw, qx, qy, qz = (float(v) for v in quat_wxyz(pose.rotation()))
            self._latest = OnlineEstimate(
                self.key_t_ns[-1],
                (x, y, z),
                (qw, qx, qy, qz),
                pose_covariance_world(pose.rotation().matrix(), self.last_cov),
                k + 1,
                self.gnss_rejected,
            )
        return self._latest

    def trajectory(self) -> FusedTrajectory:
        """The smoothed keyframes so far, shifted as batch's (origin at the first)."""
        if not isinstance(self.isam, gtsam.ISAM2):
            raise FusionError(
                f"this OnlineFuser keeps the last {self.lag_s} s of keyframes only; "
                "construct it with lag_s=None to smooth the whole trajectory"
            )
        kt = np.asarray(self.key_t_ns, dtype=np.int64)
        return extract(
            self.isam.calculateEstimate(), kt, self._streams(), self.isam.getFactorsUnsafe(), []
        )

    def _streams(self) -> Streams:
        """The buffered records as arrays; GNSS fixes are converted to ENU once each."""
        b = self.buf
        streams = Streams.of(
            replace(self.template, odometry=b.odometry, imu=b.imu, heading=b.heading, tilt=b.tilt)
        )
        if not b.gnss:
            return streams
        frame = self.template.enu_frame or gnss_frame(b.gnss)
        if self._frame != frame:  # keep the instance that holds the built transformer
            self._frame = frame
        new = gnss_enu(b.gnss[len(self._gnss_enu) :], self._frame)
        self._gnss_enu = np.vstack([self._gnss_enu, new])
        t = np.array([g.t_ns for g in b.gnss], dtype=np.int64)
        var = gnss_variances(b.gnss)
        ok = np.all(np.isfinite(self._gnss_enu), axis=1)
        return replace(streams, gnss=GnssArrays(t[ok], self._gnss_enu[ok], var[ok], frame))

    def _trim(self) -> None:
        """Keep, per stream, the last record at or before the last keyframe and all
        after it (zero-order hold needs the one before)."""
        last = self.key_t_ns[-1]
        keep = last - int(self.cfg.gnss_association_s * 1e9) - 1
        for name in ("odometry", "imu", "gnss", "heading", "tilt"):
            rec = getattr(self.buf, name)
            stamps = np.array([r.t_ns for r in rec], dtype=np.int64)
            i = int(np.searchsorted(stamps, min(keep, last), side="right")) - 1
            if name == "gnss":
                self._gnss_enu = self._gnss_enu[max(i, 0) :]
            setattr(self.buf, name, rec[max(i, 0) :])
