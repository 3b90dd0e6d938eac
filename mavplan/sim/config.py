"""`FlightModel`: everything one simulated flight needs, and the config vectors the kernels read."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..common.errors import ScenarioError
from ..model.augmented import AugmentedLayout
from ..model.params import ModelParams
from .layout import (
    C_AP_HOLD,
    C_AP_Q,
    C_BETA_SIG,
    C_BIAS,
    C_CARROT,
    C_DT,
    C_GAIN,
    C_GOAL_E,
    C_GOAL_N,
    C_GOAL_R,
    C_HSIG0,
    C_KSIG,
    C_KWIND_E,
    C_KWIND_N,
    C_L1_DAMPING,
    C_L1_PERIOD,
    C_L1_XTRACK_I,
    C_LOITER_R,
    C_MAX_FIX_ACC,
    C_NOISE,
    C_QV,
    C_QW,
    C_QWIND,
    C_ROLL_LIMIT,
    C_SIG0,
    C_START_E,
    C_START_N,
    C_START_PSI,
    C_UMAX,
    C_V,
    C_WERR_Q,
    C_WERR_SIG,
    C_WIND_E,
    C_WIND_N,
    I_CLIMB_PT,
    I_END,
    I_FIX_INTERVAL,
    I_FIX_SOURCE,
    I_I_BIAS,
    I_I_SCALE,
    I_I_VEL,
    I_I_WIND,
    I_LAW,
    I_MAX_STEPS,
    I_N_STATE,
    N_CFG,
    N_ICFG,
)
from .plan import FlightPlan
from .truth import Drift

MAX_TOWERS = 10_000


@dataclass(frozen=True, eq=False)
class FlightModel:
    """Everything a flight needs: the model numbers, the drift, the plan, the guidance law id.

    The guidance law, its L1 parameters and the known wind are the params'
    (``guidance_law`` None); `guidance_law` overrides the law.  The drift's
    wind is on top of the known wind, for the truth only.
    """

    params: ModelParams
    plan: FlightPlan
    drift: Drift = Drift()
    guidance_law: int | None = None  # a mavplan.model.guidance LAW_* id; None: params.guidance_law

    def __post_init__(self) -> None:
        if self.params.n_towers > MAX_TOWERS:
            raise ScenarioError(f"{self.params.n_towers} towers, more than {MAX_TOWERS}")

    def cfg(self) -> np.ndarray:
        p, d = self.params, self.drift
        cfg = np.zeros(N_CFG)
        cfg[C_V] = p.speed_mps
        cfg[C_UMAX] = p.max_turn_rate_rad_s
        cfg[C_DT] = p.dt_s
        cfg[C_GAIN] = p.heading_gain_per_s
        cfg[C_CARROT] = p.carrot_distance_m
        cfg[C_QV] = p.speed_psd_m2_per_s
        cfg[C_QW] = p.gyro_psd_rad2_per_s
        cfg[C_SIG0] = p.initial_sigma_m
        cfg[C_HSIG0] = p.initial_heading_sigma_rad
        cfg[C_GOAL_E], cfg[C_GOAL_N] = self.plan.goal_en
        cfg[C_GOAL_R] = p.goal_radius_m
        cfg[C_BIAS] = d.gyro_bias_rad_s
        cfg[C_WIND_E] = d.wind_e_mps
        cfg[C_WIND_N] = d.wind_n_mps
        cfg[C_NOISE] = d.noise_scale
        cfg[C_LOITER_R] = self.plan.loiter_radius_m
        cfg[C_START_E], cfg[C_START_N], cfg[C_START_PSI] = (float(x) for x in p.start)
        cfg[C_KWIND_E] = p.wind_e_mps
        cfg[C_KWIND_N] = p.wind_n_mps
        cfg[C_QWIND] = p.wind_psd_m2_per_s
        cfg[C_L1_PERIOD] = p.navl1_period_s
        cfg[C_L1_DAMPING] = p.navl1_damping
        cfg[C_L1_XTRACK_I] = p.navl1_xtrack_i
        cfg[C_ROLL_LIMIT] = p.roll_limit_rad
        cfg[C_WERR_SIG] = p.wind_error_sigma_mps
        cfg[C_WERR_Q] = p.wind_error_psd_m2_per_s3
        cfg[C_KSIG] = p.airspeed_scale_sigma
        cfg[C_BETA_SIG] = p.heading_bias_sigma_rad
        cfg[C_MAX_FIX_ACC] = p.max_fix_accuracy_m
        cfg[C_AP_Q] = p.autopilot_velocity_psd_m2_per_s3
        cfg[C_AP_HOLD] = p.autopilot_hold_var_m2
        return cfg

    def icfg(self, max_steps: int | None = None) -> np.ndarray:
        icfg = np.zeros(N_ICFG, dtype=np.int64)
        icfg[I_END] = self.plan.end_kind
        icfg[I_MAX_STEPS] = self.params.max_steps if max_steps is None else max_steps
        icfg[I_FIX_INTERVAL] = self.params.fix_interval_steps
        icfg[I_LAW] = self.params.guidance_law if self.guidance_law is None else self.guidance_law
        icfg[I_CLIMB_PT] = self.plan.climb_pt
        layout = AugmentedLayout.of(self.params)
        icfg[I_N_STATE] = layout.n_state
        icfg[I_I_WIND] = layout.i_wind
        icfg[I_I_SCALE] = layout.i_scale
        icfg[I_I_BIAS] = layout.i_bias
        icfg[I_I_VEL] = layout.i_vel
        icfg[I_FIX_SOURCE] = self.params.fix_source
        return icfg

    def kernel_args(self) -> tuple:
        pl = self.plan
        return (pl.path_e, pl.path_n, pl.seg_len_m, pl.accept_m, np.ascontiguousarray(self.params.towers),
                self.cfg(), self.icfg())
