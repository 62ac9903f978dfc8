"""One exception class per failure kind.

Each is raised at the boundary where the bad input came in, and its message
names the file, field or value and says how to fix it. The CLI turns any
`SunsyncError` into one line on stderr and exit status 1.
"""


class SunsyncError(Exception):
    """Base of every error the CLI reports as one line."""


class ScenarioNotFound(SunsyncError):
    """No scenario of that name or path."""


class ScenarioError(SunsyncError):
    """A scenario TOML that does not parse or does not validate."""


class DemError(SunsyncError):
    """A DEM that cannot be used: unreadable, wrong CRS, all nodata."""


class BagFormatError(SunsyncError):
    """A bag that cannot be opened or decoded."""


class EphemerisError(SunsyncError):
    """Ephemeris data missing, or a time outside the kernels' span."""


class InfeasiblePlan(SunsyncError):
    """No route or schedule satisfies the mission's constraints."""


class FusionError(SunsyncError):
    """Too little, or unusable, sensor data to fuse a trajectory."""


class SceneError(SunsyncError):
    """A simulated world's geometry that cannot be ray cast: a malformed mesh."""


class SensorConfigError(SunsyncError):
    """A simulated sensor's configuration that cannot work: a bad rate, size or window."""


class TopicMapError(SunsyncError):
    """A topic map (TOML) that does not parse or validate, or that names a topic,
    type or frame the bag does not have."""


class InjectionError(SunsyncError):
    """A fault/delay/operator timeline TOML that does not parse or does not validate."""


class StereoConfigError(SunsyncError):
    """A stereo parameters TOML, or a camera calibration pair, that does not parse or
    validate (names the file, field and value, and the fix)."""


class PerceptionConfigError(SunsyncError):
    """Traversability-grid or virtual-bumper parameters, or perception inputs (image
    sizes, encodings), that cannot work."""


class OperatorCommandError(SunsyncError):
    """An operator command (a JSON line of the live channel) that cannot be used."""


class DriveCommandError(SunsyncError):
    """A fixed drive command (arc radius, speed, duration) the rover cannot drive."""


class StereoWorkerError(SunsyncError):
    """The stereo renderer's worker process failed or exited."""


class PlanFileError(SunsyncError):
    """A saved plan file (plan.npz) that cannot be read or does not fit the mission."""
