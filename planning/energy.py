"""The predictive energy model: `datasets.rover`'s power equations with a
scenario's *predicted* environment. Shadows are not modelled yet (the
lighting maps come with TEMPEST)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray
from sunsync.datasets.bodies import BODY_CONSTANTS
from sunsync.datasets.rover import (
    BatteryParams,
    PowerBalance,
    RoverParams,
    integrate_battery_wh,
    power_balance,
)
from sunsync.datasets.scenarios import Environment, Scenario
from sunsync.datasets.sunlight.table import SunSample

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class EnergyModel:
    rover: RoverParams
    environment: Environment
    gravity_mps2: float

    @classmethod
    def predicted(cls, scenario: Scenario) -> EnergyModel:
        gravity = BODY_CONSTANTS[scenario.site.body].gravity_mps2
        return cls(scenario.rover, scenario.predicted, gravity)

    def power(
        self,
        sun: SunSample,
        yaw_rad: ArrayLike,
        speed_mps: ArrayLike,
        slope_along_rad: ArrayLike,
        slope_across_rad: ArrayLike,
    ) -> PowerBalance:
        """Power flows with the body pitched and rolled by the terrain slopes."""
        env = self.environment
        along = np.asarray(slope_along_rad)
        across = np.asarray(slope_across_rad)
        return power_balance(
            self.rover,
            flux_scale=env.flux_scale,
            rolling_resistance=env.rolling_resistance,
            conversion_efficiency=env.power_conversion_efficiency,
            gravity_mps2=self.gravity_mps2,
            sun_enu=sun.sun_enu,
            direct_normal_w_m2=sun.direct_normal_w_m2,
            diffuse_horizontal_w_m2=sun.diffuse_horizontal_w_m2,
            yaw_rad=yaw_rad,
            pitch_rad=-along,  # REP-103: climbing is nose up, negative pitch
            roll_rad=across,
            speed_mps=speed_mps,
            slope_along_rad=along,
            slope_across_rad=across,
        )

    def battery_wh(
        self, battery_w: ArrayLike, dt_s: float, energy0_wh: float | None = None
    ) -> FloatArray:
        """Predicted battery energy after each step, starting full unless told."""
        battery = self.rover.battery
        start = battery.capacity_wh if energy0_wh is None else energy0_wh
        return integrate_battery_wh(start, battery_w, dt_s, battery)


def required_energy_wh(
    battery_w: ArrayLike, dt_s: float, battery: BatteryParams, final_min_wh: float
) -> FloatArray:
    """Backward over a power series: the least battery energy before each step with which
    every later step keeps the battery at or above reserve and the end at or above
    `final_min_wh` (inf where no battery within capacity suffices). The inverse of
    `datasets.rover.battery_step_wh`, exact because that step is monotone in the energy."""
    p = np.ascontiguousarray(battery_w, dtype=np.float64)
    return _required_backward(
        p,
        float(dt_s),
        battery.capacity_wh,
        battery.charge_efficiency,
        battery.discharge_efficiency,
        battery.reserve_wh,
        float(final_min_wh),
    )


@njit(cache=True)
def _required_backward(
    p: FloatArray, dt: float, cap: float, eta_c: float, eta_d: float, reserve: float, final: float
) -> FloatArray:
    out = np.empty(p.shape[0] + 1)
    r = max(final, reserve)
    out[p.shape[0]] = r if r <= cap else np.inf
    for k in range(p.shape[0] - 1, -1, -1):
        de = p[k] * dt / 3600.0
        step = de * eta_c if de > 0.0 else de / eta_d
        r = max(reserve, r - step)
        if r > cap:
            r = np.inf
        out[k] = r
    return out
