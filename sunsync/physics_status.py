"""The physics world's records that no sensor makes, for `sunsync.physics_mission`:
the states on the whole-second grid the power truth, comm link and truth log are
sampled on, `/hardware/status` at 2 Hz, the parked `/bumper`, and the processes'
`/diagnostics` heartbeats at 1 Hz."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from sunsync.datasets.records import BumperEvent, Diagnostics, DiagnosticStatus, HardwareStatus
from sunsync.navigation.health import NOMINAL_BUS_V, PROCESSES
from sunsync.sim.physics_world import WorldState
from sunsync.sim.power_truth import drive_power_w

FloatArray = NDArray[np.float64]
Records = list[tuple[str, object]]
STATUS_HZ = 2.0  # /hardware/status and the parked /bumper (as the kinematic world)
HEARTBEAT_HZ = 1.0  # /diagnostics heartbeats
NS_PER_S = 1_000_000_000


def whole_second_samples(
    states: list[WorldState], t_from_ns: int, parked: bool
) -> tuple[NDArray[np.int64], FloatArray, FloatArray, FloatArray, FloatArray]:
    """(t_ns, position_m, quat_wxyz, wheel_torque_nm, wheel_radps) on the whole seconds
    after `t_from_ns`: the states that fall on them while driving; while `parked`, the
    one held state repeated on the 1 Hz grid up to its time, wheels still."""
    t_end = states[-1].t_ns
    if parked:
        grid = np.arange(
            -(-(t_from_ns + 1) // NS_PER_S) * NS_PER_S, t_end + 1, NS_PER_S, dtype=np.int64
        )
        s, n = states[-1], grid.size
        return (
            grid,
            np.tile(s.position_m, (n, 1)),
            np.tile(s.quat_wxyz, (n, 1)),
            np.zeros((n, 4)),
            np.zeros((n, 4)),
        )
    whole = [x for x in states if x.t_ns % NS_PER_S == 0]
    return (
        np.array([x.t_ns for x in whole], dtype=np.int64),
        np.array([x.position_m for x in whole]).reshape(-1, 3),
        np.array([x.quat_wxyz for x in whole]).reshape(-1, 4),
        np.array([x.wheel_torque_nm for x in whole]).reshape(-1, 4),
        np.array([x.wheel_radps for x in whole]).reshape(-1, 4),
    )


def status_records(
    t_from_ns: int,
    t_end_ns: int,
    states: list[WorldState],
    drive_efficiency: float,
    standing: bool,
    stereo_valid_fraction: float | None,
) -> Records:
    """`/hardware/status` at 2 Hz (the true limit switch, motor currents of each
    drive's power), `/bumper` clear while the rover is not commanded to move (the
    bumper checks the arc's envelope only when moving) and heartbeats at 1 Hz with
    the stereo mapper's latest valid fraction, over (t_from_ns, t_end_ns]."""
    out: Records = []
    period = round(NS_PER_S / STATUS_HZ)
    fast = np.arange(-(-(t_from_ns + 1) // period) * period, t_end_ns + 1, period, dtype=np.int64)
    stamps = np.array([x.t_ns for x in states], dtype=np.int64)
    for t in fast.tolist():
        k = max(int(np.searchsorted(stamps, t, side="right")) - 1, 0)
        x = states[k]
        a = drive_power_w(x.wheel_torque_nm, x.wheel_radps, drive_efficiency) / NOMINAL_BUS_V
        amps = (float(a[0]), float(a[1]), float(a[2]), float(a[3]))
        out.append(("/hardware/status", HardwareStatus(t, x.limit_switch, (True,) * 4, amps, ())))
        if standing:
            out.append(("/bumper", BumperEvent(t, "front_axle", False, None, None)))
    beat = round(NS_PER_S / HEARTBEAT_HZ)
    valid = stereo_valid_fraction
    for t in range(-(-(t_from_ns + 1) // beat) * beat, t_end_ns + 1, beat):
        statuses = tuple(
            DiagnosticStatus(
                p,
                0,
                "ok",
                "hyperion",
                (("heartbeat_ns", str(t)), ("stereo_valid_fraction", f"{valid:.3f}"))
                if p == "stereo_mapper" and valid is not None
                else (("heartbeat_ns", str(t)),),
            )
            for p in PROCESSES
        )
        out.append(("/diagnostics", Diagnostics(t, statuses)))
    return out
