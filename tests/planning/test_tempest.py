"""TEMPEST: optimal against a separately written slow reference on random small
instances, forward-consistent energies, plans that obey the goals, corridors and
operator constraints, replanning, and typed infeasibility with the goal and reason."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from reference_search import reference_search
from sunsync.datasets.errors import InfeasiblePlan
from sunsync.datasets.sunlight.table import SunSample
from sunsync.datasets.terrain import horn_slope_rad
from sunsync.planning.tempest import (
    TempestConfig,
    TempestConfigError,
    TempestResult,
    plan_tempest,
    replan,
)
from tempest_instances import (
    CELL_M,
    T0_NS,
    corridor_instance,
    flat_dem,
    hand_sun,
    lit_maps,
    low_sun,
    random_instance,
    small_scenario,
)

SEEDS = range(30)
TOL_WH = 1e-6  # the search's tie tolerance; float sums in other orders differ by ~1e-13 Wh


def _run(inst):  # type: ignore[no-untyped-def]
    return plan_tempest(inst.scenario, inst.dem, inst.sun, inst.lighting, inst.config)


@pytest.fixture(scope="module")
def solved() -> dict[int, TempestResult | InfeasiblePlan]:
    out: dict[int, TempestResult | InfeasiblePlan] = {}
    for seed in SEEDS:
        try:
            out[seed] = _run(random_instance(seed))
        except InfeasiblePlan as exc:
            out[seed] = exc
    return out


def _feasible(solved):  # type: ignore[no-untyped-def]
    return [(s, r) for s, r in solved.items() if isinstance(r, TempestResult)]


def test_matches_reference_on_random_instances(solved) -> None:  # type: ignore[no-untyped-def]
    starts = set()
    for seed in SEEDS:
        inst = random_instance(seed)
        ref = reference_search(inst.scenario, inst.dem, inst.sun, inst.lighting, inst.config)
        got = solved[seed]
        assert isinstance(got, TempestResult) == ref.feasible, f"seed {seed}: {got}"
        if ref.feasible:
            assert isinstance(got, TempestResult)
            # the recursion alone: the same optimum, term by term
            plain = _run(
                dataclasses.replace(
                    inst, config=dataclasses.replace(inst.config, finish_early=False)
                )
            )
            assert plain.required_initial_wh == pytest.approx(ref.required_initial_wh, abs=TOL_WH)
            assert plain.peak_required_wh == pytest.approx(ref.peak_required_wh, abs=TOL_WH)
            assert plain.start_step == ref.start_step, f"seed {seed}"
            # finishing early keeps the start and the required energy, and never raises the
            # peak (it can lower it: where the reserve clip ties continuations, the recursion
            # keeps only one of them)
            assert got.required_initial_wh == pytest.approx(ref.required_initial_wh, abs=TOL_WH)
            assert got.peak_required_wh <= ref.peak_required_wh + TOL_WH
            assert got.start_step == ref.start_step, f"seed {seed}"
            assert got.plan.end_ns <= plain.plan.end_ns
            starts.add(got.start_step)
    n_ok = len(_feasible(solved))
    # the instance mix exercises both verdicts and the start-time choice
    assert n_ok >= 8 and len(SEEDS) - n_ok >= 8
    assert len(starts) >= 2


def test_forward_consistency(solved) -> None:  # type: ignore[no-untyped-def]
    for seed, res in _feasible(solved):
        inst = random_instance(seed)
        bat = inst.scenario.rover.battery
        conv = inst.scenario.predicted.power_conversion_efficiency
        plan = res.plan
        # the shared power equations' battery power along the plan, step by step
        battery_w = plan.solar_w[:-1] * conv - plan.load_w[:-1]
        de = battery_w * inst.config.dt_s / 3600.0
        e = res.required_initial_wh
        energies = [e]
        for d in de:
            e = min(
                max(e + (d * bat.charge_efficiency if d > 0 else d / bat.discharge_efficiency), 0),
                bat.capacity_wh,
            )
            energies.append(e)
        energies_a = np.array(energies)
        assert energies_a.min() >= bat.reserve_wh - TOL_WH, f"seed {seed}"
        assert energies_a[-1] >= inst.config.final_min_wh - TOL_WH, f"seed {seed}"
        # the search's own per-step energies agree with the shared equations: its
        # required energies are the inverse chain of these steps
        r = max(inst.config.final_min_wh, bat.reserve_wh)
        chain = [r]
        for d in de[::-1]:
            r = r - d * bat.charge_efficiency if d > 0 else r - d / bat.discharge_efficiency
            r = max(r, bat.reserve_wh)
            chain.append(r)
        np.testing.assert_allclose(res.plan.required_wh, chain[::-1], atol=TOL_WH)
        assert res.plan.required_wh[0] == pytest.approx(res.required_initial_wh, abs=TOL_WH)
        assert res.plan.required_wh.max() == pytest.approx(res.peak_required_wh, abs=TOL_WH)
        # from a full battery, Plan.energy_wh is that same forward simulation
        e = bat.capacity_wh
        full = [e]
        for d in de:
            e = min(
                max(e + (d * bat.charge_efficiency if d > 0 else d / bat.discharge_efficiency), 0),
                bat.capacity_wh,
            )
            full.append(e)
        np.testing.assert_allclose(plan.energy_wh, full, atol=TOL_WH)
        assert np.all(plan.energy_wh >= res.plan.required_wh - TOL_WH)


def _segment_distance_m(p, a, b) -> float:  # type: ignore[no-untyped-def]
    ab = np.subtract(b, a)
    ap = np.subtract(p, a)
    u = 0.0 if not ab.any() else float(np.clip(ap @ ab / (ab @ ab), 0, 1))
    return float(np.hypot(*(ap - u * ab)))


def test_plans_visit_goals_in_order_and_obey_constraints(solved) -> None:  # type: ignore[no-untyped-def]
    for seed, res in _feasible(solved):
        inst = random_instance(seed)
        m, plan, cfg, dem = inst.scenario.mission, res.plan, inst.config, inst.dem
        goals = np.array(m.goals_xy_m)
        assert np.all(np.diff(plan.goal_sample) >= 0)
        np.testing.assert_allclose(plan.xy_m[plan.goal_sample], goals, atol=1e-9)
        np.testing.assert_allclose(plan.xy_m[0], m.start_xy_m, atol=1e-9)
        assert plan.goal_sample[-1] == len(plan.t_ns) - 1
        assert np.all(np.diff(plan.t_ns) == round(cfg.dt_s * 1e9))
        assert plan.speed_mps.max() <= inst.scenario.rover.max_speed_mps
        # one cell at most between samples (8-connected moves)
        assert np.all(np.abs(np.diff(plan.xy_m, axis=0)) <= CELL_M + 1e-9)
        points = [m.start_xy_m, *m.goals_xy_m]
        slope = np.nan_to_num(horn_slope_rad(dem.elevation_m, dem.cell_size_m))
        i, j = dem.cell_of(plan.xy_m[:, 0], plan.xy_m[:, 1])
        assert np.all(slope[i, j] <= m.max_slope_rad), f"seed {seed}"
        for s in np.flatnonzero(res.action_start):
            g = int(np.searchsorted(plan.goal_sample, s, side="left"))  # leg being driven
            g = min(g, len(goals) - 1)
            centre = (j[s] * CELL_M, i[s] * CELL_M)
            ends = [tuple(dem.cell_of(*points[g])), tuple(dem.cell_of(*points[g + 1]))]
            inside = _segment_distance_m(centre, points[g], points[g + 1]) <= cfg.corridor_m + 1e-9
            assert inside or (i[s], j[s]) in ends, f"seed {seed} sample {s} leaves the corridor"
        if cfg.min_sun_elevation_deg is not None:
            elevation = np.degrees(np.arcsin(inst.sun.at(plan.t_ns).sun_enu[:, 2]))
            driving = plan.speed_mps > 0
            assert np.all(elevation[driving] >= cfg.min_sun_elevation_deg - 1e-9)
        assert set(res.plan.actions) <= {"drive", "charge", "wait"}


def test_a_wait_keeps_its_heading_and_counts_diffuse_light_only() -> None:
    """Hyperion cannot turn on the spot, so only a Charge faces the Sun. A Wait holds
    the heading it arrived with, and its solar input is the diffuse light alone."""
    # no driving at steps 3-12: the plan drives 3 steps, then waits and charges
    sc, dem, sun, config = corridor_instance(min_sun_elevation_deg=10.0)
    sun = low_sun(sun, 3, 13)
    res = plan_tempest(sc, dem, sun, lit_maps((9, 9), sun.t_ns), config)
    plan = res.plan
    wait = np.flatnonzero(plan.actions == "wait")
    assert len(wait) >= 1 and wait.min() > 0 and np.sum(plan.actions == "charge") >= 9
    np.testing.assert_array_equal(plan.yaw_rad[wait], plan.yaw_rad[wait - 1])
    # the diffuse light does not depend on the attitude, so any yaw gives it
    s = sun.at(plan.t_ns[wait])
    dark = SunSample(s.sun_enu, np.zeros(len(wait)), s.diffuse_horizontal_w_m2)
    zero = np.zeros(len(wait))
    diffuse_w = res.tables.model.power(dark, zero, zero, zero, zero).solar_w
    np.testing.assert_allclose(plan.solar_w[wait], diffuse_w, atol=1e-9)
    charge = plan.actions == "charge"
    assert np.all(plan.solar_w[charge][:-1] > diffuse_w.max())  # a charge faces the Sun


def test_a_reserve_margin_plans_as_a_higher_reserve() -> None:
    """reserve_margin_wh is the same search as a battery whose reserve is that much higher;
    the plan still reports the battery's own reserve."""
    sc, dem, sun, config = corridor_instance()
    margin_wh = 8.0  # of a 60 Wh battery whose reserve is 5 Wh
    lit = lit_maps((9, 9), sun.t_ns)
    kept = plan_tempest(sc, dem, sun, lit, dataclasses.replace(config, reserve_margin_wh=margin_wh))
    bat = sc.rover.battery
    raised = dataclasses.replace(
        sc,
        rover=dataclasses.replace(
            sc.rover, battery=dataclasses.replace(bat, reserve_wh=bat.reserve_wh + margin_wh)
        ),
    )
    ref = plan_tempest(raised, dem, sun, lit, config)
    np.testing.assert_array_equal(kept.plan.actions, ref.plan.actions)
    np.testing.assert_allclose(kept.plan.energy_wh, ref.plan.energy_wh, atol=TOL_WH)
    # the floor binds the required energy (17.1 Wh at no margin on this instance)
    assert kept.required_initial_wh == pytest.approx(ref.required_initial_wh, abs=TOL_WH)
    assert kept.required_initial_wh > 17.1 + 1.0
    assert kept.plan.reserve_wh == bat.reserve_wh
    assert kept.plan.energy_wh.min() >= bat.reserve_wh + margin_wh - TOL_WH
    with pytest.raises(TempestConfigError, match="reserve_margin_wh"):
        plan_tempest(sc, dem, sun, lit, dataclasses.replace(config, reserve_margin_wh=60.0))


def test_shadow_avoidance_keeps_out_of_a_shadowed_wall() -> None:
    sc, dem, sun, config = corridor_instance(avoid_shadow=True)
    shadowed = np.zeros((len(sun.t_ns), 9, 9), dtype=bool)
    shadowed[:, 1:9, 4] = True  # a shadowed wall across the map with a gap at row 0
    res = plan_tempest(sc, dem, sun, lit_maps((9, 9), sun.t_ns, shadowed), config)
    i, j = dem.cell_of(res.plan.xy_m[:, 0], res.plan.xy_m[:, 1])
    assert not np.any(shadowed[0, i, j])
    assert np.any(i == 0)  # it went round through the gap


def test_exclusion_polygon_is_avoided() -> None:
    wall = ((35.0, 5.0), (45.0, 5.0), (45.0, 95.0), (35.0, 95.0))
    sc, dem, sun, config = corridor_instance(exclusion_polygons_xy_m=(wall,))
    res = plan_tempest(sc, dem, sun, lit_maps((9, 9), sun.t_ns), config)
    x, y = res.plan.xy_m.T
    inside = (x > 35) & (x < 45) & (y > 5)
    assert not np.any(inside)
    assert np.any((np.abs(x - 40) < 1e-9) & (y < 5))  # through the gap south of the wall


def test_min_sun_elevation_stops_driving_when_the_sun_is_low() -> None:
    sc, dem, sun, config = corridor_instance()
    sun = low_sun(sun, 0, 10)  # the Sun at 3 deg for the first ten minutes
    free = plan_tempest(sc, dem, sun, lit_maps((9, 9), sun.t_ns), config)
    limited = plan_tempest(
        sc,
        dem,
        sun,
        lit_maps((9, 9), sun.t_ns),
        dataclasses.replace(config, min_sun_elevation_deg=10.0),
    )
    step = ((limited.plan.t_ns - T0_NS) / 60e9).round().astype(int)
    assert np.all(limited.plan.speed_mps[step < 10] == 0.0)
    assert limited.required_initial_wh >= free.required_initial_wh - TOL_WH


def test_replan_from_mid_plan_reproduces_the_rest(solved) -> None:  # type: ignore[no-untyped-def]
    checked = 0
    for _seed, res in _feasible(solved):
        plan = res.plan
        starts = np.flatnonzero(res.action_start[:-1])
        for s in starts[len(starts) // 3 :: max(1, len(starts) // 3)]:
            g = int(np.searchsorted(plan.goal_sample, s, side="right"))
            again = replan(res, tuple(plan.xy_m[s]), int(plan.t_ns[s]), float(plan.energy_wh[s]), g)
            assert again.required_initial_wh == pytest.approx(res.plan.required_wh[s], abs=TOL_WH)
            assert again.peak_required_wh == pytest.approx(
                res.plan.required_wh[s:].max(), abs=TOL_WH
            )
            np.testing.assert_allclose(
                again.plan.xy_m[again.plan.goal_sample], plan.xy_m[plan.goal_sample[g:]]
            )
            assert again.plan.start_ns == plan.t_ns[s]
            checked += 1
    assert checked >= 5


def test_replan_after_delay_or_off_track_is_feasible_or_clear(solved) -> None:  # type: ignore[no-untyped-def]
    outcomes = set()
    for seed, res in _feasible(solved):
        plan = res.plan
        s = len(plan.t_ns) // 3
        g = int(np.searchsorted(plan.goal_sample, s, side="right"))
        if g >= len(plan.goal_sample):
            continue
        inst = random_instance(seed)
        far = (float(inst.dem.shape[1] - 1) * CELL_M - plan.xy_m[s, 0], plan.xy_m[s, 1])
        for xy, delay_s in ((tuple(plan.xy_m[s]), 300.0), (far, 0.0)):
            t = int(plan.t_ns[s] + delay_s * 1e9)
            try:
                again = replan(res, xy, t, float(plan.energy_wh[s]), g)
            except InfeasiblePlan as exc:
                assert (
                    "goal" in str(exc) and "cannot be reached" in str(exc)
                ) or "impassable" in str(exc)
                outcomes.add("infeasible")
                continue
            p = again.plan
            assert p.start_ns >= t
            assert p.energy_wh.min() >= p.reserve_wh - TOL_WH
            np.testing.assert_allclose(p.xy_m[0], xy)
            np.testing.assert_allclose(p.xy_m[p.goal_sample], plan.xy_m[plan.goal_sample[g:]])
            outcomes.add("feasible")
    assert "feasible" in outcomes


def test_replan_is_refused_with_too_little_energy(solved) -> None:  # type: ignore[no-untyped-def]
    for _seed, res in _feasible(solved):
        s = np.flatnonzero(res.action_start)[0]
        if res.plan.required_wh[s] > res.plan.reserve_wh + 1.0:
            with pytest.raises(InfeasiblePlan, match=r"goal 0 .*energy"):
                replan(res, tuple(res.plan.xy_m[s]), int(res.plan.t_ns[s]), res.plan.reserve_wh, 0)
            return
    pytest.fail("no instance needs more than the reserve at its start")


# --- infeasibility: the first goal that cannot be reached, and why ---------


def _two_goal(**config_changes):  # type: ignore[no-untyped-def]
    rng = np.random.default_rng(3)
    config = TempestConfig(
        dt_s=60.0,
        straight_steps=(1, 2),
        diagonal_steps=(1, 2),
        charge_steps=3,
        charge_headings=8,
        corridor_m=15.0,  # rows 1-3 of 5: the borders, where Horn's slope is undefined, stay out
        max_duration_s=30 * 60.0,
        final_min_wh=10.0,
    )
    config = dataclasses.replace(config, **config_changes)
    sun = hand_sun(40, 60.0, rng)
    sc = small_scenario((10.0, 20.0), [(50.0, 20.0), (90.0, 20.0)], 60.0, capacity_wh=60.0)
    return sc, sun, config


SHAPE = (5, 11)


def test_infeasible_slope_names_the_goal() -> None:
    sc, sun, config = _two_goal()
    z = np.zeros(SHAPE)
    z[:, 7:] = 30.0  # a cliff between goal 0 and goal 1
    dem = flat_dem(*SHAPE, z)
    with pytest.raises(InfeasiblePlan, match=r"^goal 1 .*slope"):
        plan_tempest(sc, dem, sun, lit_maps(SHAPE, sun.t_ns), config)


def test_infeasible_goal_on_steep_ground() -> None:
    sc, sun, config = _two_goal()
    z = np.zeros(SHAPE)
    z[:, 8:] = 30.0 * np.arange(3)  # goal 1's own cell is on a steep ramp
    with pytest.raises(InfeasiblePlan, match=r"^goal 1 .*impassable .*slope"):
        plan_tempest(sc, flat_dem(*SHAPE, z), sun, lit_maps(SHAPE, sun.t_ns), config)


def test_infeasible_exclusion_names_the_goal() -> None:
    wall = ((25.0, -20.0), (35.0, -20.0), (35.0, 60.0), (25.0, 60.0))
    sc, sun, config = _two_goal(exclusion_polygons_xy_m=(wall,))
    with pytest.raises(InfeasiblePlan, match=r"^goal 0 .*exclusion"):
        plan_tempest(sc, flat_dem(*SHAPE), sun, lit_maps(SHAPE, sun.t_ns), config)


def test_infeasible_time_window_names_the_goal() -> None:
    sc, sun, config = _two_goal(max_duration_s=6 * 60.0)  # 8 cells need >= 8 steps
    with pytest.raises(InfeasiblePlan, match=r"^goal 1 .*time window"):
        plan_tempest(sc, flat_dem(*SHAPE), sun, lit_maps(SHAPE, sun.t_ns), config)


def test_infeasible_energy_names_the_goal() -> None:
    sc, sun, config = _two_goal(final_min_wh=5.0)
    dark = dataclasses.replace(
        sun,
        direct_normal_w_m2=np.zeros_like(sun.t_ns, float),
        diffuse_horizontal_w_m2=np.zeros_like(sun.t_ns, float),
    )
    # 60 Wh at ~2 Wh a step in the dark reaches goal 0 (4 cells) but not goal 1
    sc = dataclasses.replace(
        sc,
        rover=dataclasses.replace(
            sc.rover, battery=dataclasses.replace(sc.rover.battery, capacity_wh=18.0)
        ),
    )
    with pytest.raises(InfeasiblePlan, match=r"^goal 1 .*energy"):
        plan_tempest(sc, flat_dem(*SHAPE), dark, lit_maps(SHAPE, dark.t_ns), config)


def test_infeasible_final_minimum_names_the_final_goal() -> None:
    sc, sun, config = _two_goal(final_min_wh=None)  # come home full
    dark = dataclasses.replace(sun, direct_normal_w_m2=np.zeros_like(sun.t_ns, float))
    with pytest.raises(InfeasiblePlan, match=r"^goal 1 .*final_min_wh"):
        plan_tempest(sc, flat_dem(*SHAPE), dark, lit_maps(SHAPE, dark.t_ns), config)


def test_goal_outside_the_dem_and_bad_config_are_refused() -> None:
    sc, sun, config = _two_goal()
    far = dataclasses.replace(
        sc, mission=dataclasses.replace(sc.mission, goals_xy_m=((50.0, 20.0), (900.0, 20.0)))
    )
    with pytest.raises(InfeasiblePlan, match=r"goal 1 .*outside the DEM"):
        plan_tempest(far, flat_dem(*SHAPE), sun, lit_maps(SHAPE, sun.t_ns), config)
    fast = dataclasses.replace(config, straight_steps=(1,), diagonal_steps=(1,), dt_s=20.0)
    with pytest.raises(TempestConfigError, match="max_speed_mps"):
        plan_tempest(sc, flat_dem(*SHAPE), sun, lit_maps(SHAPE, sun.t_ns), fast)
    short = lit_maps(SHAPE, sun.t_ns[:5])
    with pytest.raises(TempestConfigError, match="does not cover the planning horizon"):
        plan_tempest(sc, flat_dem(*SHAPE), sun, short, config)
    assert math.isfinite(config.tie_tolerance_wh)
