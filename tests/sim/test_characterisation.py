"""The paper's field characterisation (section 3.1, Table 4) in the physics world,
one test per row of the issue's table; bands are two-sided, so a frictionless,
perfect world fails them as surely as a broken one. Short versions of
benchmarks/sim.py (same functions, fewer drives)."""

import numpy as np
import pytest
from sunsync.datasets.scenarios import load_scenario

from sunsync.sim_characterise import (
    TABLE4_SEQUENCES,
    Transition,
    arc_radius_errors_pct,
    steering_transitions,
    straight_track_errors_m,
)

pytestmark = pytest.mark.slow  # ~40 s on two cores: physics drives


@pytest.fixture(scope="module")
def transitions() -> list[Transition]:
    # the left-turn half of Table 4: straight -> 10 m -> 7.5 m -> 5 m -> 10 m
    return steering_transitions(load_scenario("devon-2001"), 1, 20.0, TABLE4_SEQUENCES[:1])


def test_time_constant_between_arcs(transitions: list[Transition]) -> None:
    taus = [t.fit.time_constant_s for t in transitions]
    # Table 4: average 3.31 s; the band is +/- 25 %
    assert 0.75 * 3.31 <= np.mean(taus) <= 1.25 * 3.31


def test_steady_state_axle_error(transitions: list[Transition]) -> None:
    err_deg = np.degrees([t.steady_state_error_rad for t in transitions])
    assert 0.1 <= np.mean(err_deg) <= 1.0  # Table 4: 0.46 deg mean absolute error


def test_straight_ground_track_error() -> None:
    sc = load_scenario("devon-2001")
    means_cm = [100 * straight_track_errors_m(sc, seed, 90.0).mean() for seed in (1, 2)]
    assert 3.0 <= np.mean(means_cm) <= 10.0  # Fig. 19: mean 6.0 cm


def test_fitted_arc_radius_error() -> None:
    errors = arc_radius_errors_pct(load_scenario("devon-2001"), 1, radii_m=(2.5, -5.0))
    assert 0.3 <= np.mean(np.abs(errors)) <= 3.0  # section 3.1.1: within 3 %
