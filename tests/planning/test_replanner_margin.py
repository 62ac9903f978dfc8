"""The mission's replanner keeps TEMPEST's reserve margin while it can, and plans to the
reserve itself when the battery is already inside the margin (`bounded_replanner`)."""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import numpy as np
import pytest
from sunsync.datasets.errors import InfeasiblePlan
from sunsync.planning.tempest import plan_tempest, replan

from sunsync.onboard import bounded_replanner
from sunsync.plan_run import PlanningContext

sys.path.insert(0, str(Path(__file__).resolve().parent))
from tempest_instances import corridor_instance, lit_maps

MARGIN_WH = 8.0  # of the instance's 60 Wh battery, whose reserve is 5 Wh
TOL_WH = 1e-6  # TEMPEST's tie tolerance


def test_inside_the_margin_the_replan_goes_to_the_reserve() -> None:
    sc, dem, sun, config = corridor_instance()
    config = dataclasses.replace(config, reserve_margin_wh=MARGIN_WH)
    lighting = lit_maps((9, 9), sun.t_ns)
    first = plan_tempest(sc, dem, sun, lighting, config)
    ctx = PlanningContext(sc, dem, sun, lighting, frame=None)  # type: ignore[arg-type]
    replanner = bounded_replanner(ctx, first.plan, config, first)
    plan = first.plan
    s = int(np.argmax(plan.actions == "charge"))  # the plan's first charge
    xy, t = tuple(plan.xy_m[s]), int(plan.t_ns[s])
    reserve = plan.reserve_wh
    # with enough energy the new plan keeps the margin
    kept = replanner(xy, t, float(plan.energy_wh[s]), 0)
    assert kept.energy_wh.min() >= reserve + MARGIN_WH - TOL_WH
    # inside the margin the margin cannot be kept (the search without it needs 9.7 Wh
    # there) ...
    low_wh = reserve + MARGIN_WH - 2.0
    with pytest.raises(InfeasiblePlan, match=r"13 Wh floor \(reserve 5 \+ margin 8\)"):
        replan(first, xy, t, low_wh, 0)
    # ... and the replanner plans to the reserve instead
    to_reserve = replanner(xy, t, low_wh, 0)
    assert to_reserve.energy_wh[0] == pytest.approx(low_wh)
    assert to_reserve.energy_wh.min() >= reserve - TOL_WH
    np.testing.assert_allclose(to_reserve.xy_m[to_reserve.goal_sample], plan.xy_m[plan.goal_sample])
