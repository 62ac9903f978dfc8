"""The progress watchdog: a leg that stops closing on its goal is stuck."""

import numpy as np
from sunsync.navigation.watchdog import ProgressWatchdog

CYCLE_S = 1 / 1.5  # the navigation cycle


def _first_fire_s(distances_m: np.ndarray, dog: ProgressWatchdog) -> float | None:
    for i, d in enumerate(distances_m):
        if dog.update(float(d), CYCLE_S):
            return (i + 1) * CYCLE_S
    return None


def test_a_rover_closing_on_its_goal_is_never_stuck() -> None:
    # 0.3 m/s straight at a goal 100 m off, then a 40 m detour sideways at 0.1 m/s net
    closing = 100.0 - 0.3 * CYCLE_S * np.arange(300)
    detour = closing[-1] - 0.1 * CYCLE_S * np.arange(240)
    assert _first_fire_s(np.concatenate([closing, detour]), ProgressWatchdog(2.0, 180.0)) is None


def test_a_rover_rocking_in_place_is_stuck_after_the_window() -> None:
    # reverse 1 m, forward 1 m, for ever, 30 m from the goal (seeded jitter of the pose)
    rng = np.random.default_rng(9)
    rocking = 30.0 + np.abs(np.sin(np.arange(600) * 0.2)) + rng.normal(0.0, 0.05, 600)
    fired = _first_fire_s(rocking, ProgressWatchdog(2.0, 180.0))
    # the first cycle sets the mark; the window then runs out, to a cycle
    assert fired is not None and abs(fired - (180.0 + CYCLE_S)) <= CYCLE_S


def test_progress_resets_the_window() -> None:
    dog = ProgressWatchdog(2.0, 10.0)
    assert not dog.update(50.0, 1.0)
    for _ in range(9):
        assert not dog.update(49.0, 1.0)  # 1 m closer: not enough
    assert not dog.update(47.5, 1.0)  # 2.5 m closer: the window starts again
    for _ in range(9):
        assert not dog.update(47.0, 1.0)
    assert dog.update(47.0, 1.0)
