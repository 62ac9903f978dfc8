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
