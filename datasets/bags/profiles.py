"""Recording profiles: which messages of which topic a bag keeps, so that bags
stay usable (ARCHITECTURE.md, "Recording profiles").

A profile gives each topic a `TopicRate`: a rate while driving and a rate while
parked. None keeps every message, 0 keeps none, r > 0 decimates: the clock is cut
into windows of 1 / r (stamp // period), and the first message of a topic in each
window is kept. So streams sampled on whole periods keep the same stamps: parked, the
1 Hz of 5 Hz odometry falls on the whole seconds of the 1 Hz dGPS fixes, and a batch
fusion of the bag anchors its parked keyframes to them. (The rule before, a message at
least 1 / r after the last kept one, kept the phase the rover stopped at: issue 8's
24-hour physics bag had its parked odometry 0.2 s off every fix, beyond the fusion's
50 ms association.)
Topics a profile does not list get its `default` (every message while driving,
at most 1 Hz parked).

Budget of `mission` (ARCHITECTURE.md: 24 h in 2 GB or less). Measured there: one
Imu message is 363 B, a 640 x 480 grey PNG about 195 KB (a JPEG of it is smaller).
Over 86 400 s: IMU at 10 Hz ~ 0.31 GB; left JPEG at 0.2 Hz ~ 17 280 frames, at
most ~ 1 GB even at PNG size; scan at 1 Hz (1 078 beams as in the PlotJuggler
bag, ~ 8.7 KB) ~ 0.75 GB before zstd, which packs float ranges well. The other
rates below are *assumed*, chosen to keep the total under the budget.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Final

_NS_PER_S: Final = 1_000_000_000


@dataclass(frozen=True)
class TopicRate:
    """Rates in Hz: None keeps every message, 0 keeps none."""

    driving_hz: float | None
    parked_hz: float | None

    def rate_hz(self, *, driving: bool) -> float | None:
        return self.driving_hz if driving else self.parked_hz


KEEP_ALL: Final = TopicRate(None, None)
DROP: Final = TopicRate(0.0, 0.0)
#: What a topic not listed in a profile gets (ARCHITECTURE.md).
DEFAULT_RATE: Final = TopicRate(None, 1.0)


@dataclass(frozen=True)
class RecordingProfile:
    """A named set of per-topic rates; `default` applies to unlisted topics."""

    name: str
    rates_hz: Mapping[str, TopicRate]
    default: TopicRate = field(default=DEFAULT_RATE)

    def rate_for(self, topic: str) -> TopicRate:
        return self.rates_hz.get(topic, self.default)


def period_ns(rate_hz: float) -> int:
    """The window of one kept message at `rate_hz` > 0, in ns."""
    return round(_NS_PER_S / rate_hz)


def keep(rate_hz: float | None, t_ns: int, last_kept_ns: int | None) -> bool:
    """Whether a message stamped `t_ns` is kept at `rate_hz`, given the stamp of
    the last kept message of its topic (None if none yet): the first in its window."""
    if rate_hz is None:
        return True
    if rate_hz <= 0.0:
        return False
    period = period_ns(rate_hz)
    return last_kept_ns is None or t_ns // period > last_kept_ns // period


_DROP_ALL_NS: Final = -1  # a topic's window when it keeps none (None: keeps all)


def _window_ns(rate_hz: float | None) -> int | None:
    if rate_hz is None:
        return None
    return _DROP_ALL_NS if rate_hz <= 0.0 else period_ns(rate_hz)


class Decimator:
    """Applies a profile message by message (as `keep` does); remembers the last kept
    stamp per topic. Each topic's windows (driving, parked) are worked out once: a
    mission asks about a million times."""

    def __init__(self, profile: RecordingProfile) -> None:
        self.profile = profile
        self._last_kept_ns: dict[str, int] = {}
        self._windows_ns: dict[str, tuple[int | None, int | None]] = {}

    def keep(self, topic: str, t_ns: int, *, driving: bool) -> bool:
        windows = self._windows_ns.get(topic)
        if windows is None:
            rate = self.profile.rate_for(topic)
            windows = (_window_ns(rate.driving_hz), _window_ns(rate.parked_hz))
            self._windows_ns[topic] = windows
        window = windows[0] if driving else windows[1]
        if window == _DROP_ALL_NS:
            return False
        if window is not None:
            last = self._last_kept_ns.get(topic)
            if last is not None and t_ns // window <= last // window:
                return False
        self._last_kept_ns[topic] = t_ns
        return True


# Every profile keeps /tf_static whole: each static publisher sends its transforms
# once, often within a second of the others, and a dropped one breaks the tf tree.
_LATCHED: Final[dict[str, TopicRate]] = {"/tf_static": KEEP_ALL}

_RAW_IMAGES: Final = (
    "/stereo/left/image_raw",
    "/stereo/right/image_raw",
)
_COMPRESSED_IMAGES: Final = (
    "/stereo/left/image_raw/compressed",
    "/stereo/right/image_raw/compressed",
)
_CAMERA_INFO: Final = ("/stereo/left/camera_info", "/stereo/right/camera_info")
_IMAGES: Final = (*_RAW_IMAGES, *_COMPRESSED_IMAGES, "/ground_truth/depth")

PROFILES: Final[dict[str, RecordingProfile]] = {
    "mission": RecordingProfile(
        "mission",
        {
            **_LATCHED,
            "/stereo/left/image_raw/compressed": TopicRate(0.2, 0.0),
            "/stereo/left/image_raw": DROP,  # left kept as JPEG CompressedImage only
            "/stereo/right/image_raw": DROP,
            "/stereo/right/image_raw/compressed": DROP,
            "/ground_truth/depth": DROP,
            "/stereo/left/camera_info": TopicRate(0.2, 0.0),  # one per kept image
            "/stereo/right/camera_info": TopicRate(0.2, 0.0),  # stereo baseline
            "/imu/data": TopicRate(10.0, 1.0),
            "/scan": TopicRate(1.0, 1.0),  # assumed, see the budget above
            "/traversability": TopicRate(0.2, 0.0),  # assumed: local map per 5 s
            "/traversability/certainty": TopicRate(0.2, 0.0),  # assumed
        },
    ),
    "full": RecordingProfile(
        "full",
        {**_LATCHED, **{t: KEEP_ALL for t in (*_IMAGES, *_CAMERA_INFO)}},
    ),
    "minimal": RecordingProfile(
        "minimal",
        {**_LATCHED, **{t: DROP for t in _IMAGES}},
    ),
}
