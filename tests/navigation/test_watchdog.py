"""The progress watchdog: a leg that stops closing on its goal is stuck."""

import math

import numpy as np
from sunsync.navigation.watchdog import ProgressWatchdog

CYCLE_S = 1 / 1.5  # the navigation cycle


def _straight(distance_m: float) -> float:
    """A place that is its own distance to the goal: the straight-line measure."""
    return distance_m


def _first_fire_s(distances_m: np.ndarray, dog: ProgressWatchdog) -> float | None:
    for i, d in enumerate(distances_m):
        if dog.update(float(d), _straight, CYCLE_S):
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
    assert not dog.update(50.0, _straight, 1.0)
    for _ in range(9):
        assert not dog.update(49.0, _straight, 1.0)  # 1 m closer: not enough
    assert not dog.update(47.5, _straight, 1.0)  # 2.5 m closer: the window starts again
    for _ in range(9):
        assert not dog.update(47.0, _straight, 1.0)
    assert dog.update(47.0, _straight, 1.0)
    dog.restart()  # a restart forgets the mark: farther off is no longer behind it
    for _ in range(10):
        assert not dog.update(60.0, _straight, 1.0)
    assert dog.update(60.0, _straight, 1.0)


def test_nearness_is_priced_on_the_present_map() -> None:
    """A rover drives 10 m into a pocket toward the goal, finds it a dead end, and drives
    30 m back out and round: in a straight line it draws away for all that time, but by
    the planner's present cost-to-goal it gains all the way out."""
    into = [(float(x), 0.0) for x in np.arange(0.0, 10.0, 0.2)]  # goal at (50, 0)
    out_and_round = [(10.0 - float(t), float(t)) for t in np.arange(0.0, 30.0, 0.2)]
    dead_end = {"known": False}

    def cost_to_goal(p: tuple[float, float]) -> float:
        x, y = p
        if not dead_end["known"]:
            return math.hypot(50.0 - x, y)
        # the way round: back to x = 0, then 60 m on; the pocket's depth counts twice
        return x + 60.0 - y if y < 30.0 else math.hypot(50.0 - x, y)

    def straight(p: tuple[float, float]) -> float:
        return math.hypot(50.0 - p[0], p[1])

    for measure, stuck in ((cost_to_goal, False), (straight, True)):
        dead_end["known"] = False
        dog: ProgressWatchdog[tuple[float, float]] = ProgressWatchdog(2.0, 60.0)
        fired = False
        for p in into:
            fired |= dog.update(p, measure, 1.0)
        dead_end["known"] = True
        for p in out_and_round:
            fired |= dog.update(p, measure, 1.0)
        assert fired is stuck
