"""The array layouts of the compiled flight: config vectors, record and output columns, codes.

The kernels of `mavplan.sim` take the model numbers as one float vector
``cfg`` (N_CFG,) and one int vector ``icfg`` (N_ICFG,) (`FlightModel.cfg`,
`FlightModel.icfg` build them), and write per-flight outputs and per-step
records in the columns named here.
"""

from __future__ import annotations

# how the mission ends (FlightPlan.end_kind)
END_WAYPOINT = 0
END_LOITER = 1
END_LAND = 2
END_NAMES = {END_WAYPOINT: "waypoint", END_LOITER: "loiter", END_LAND: "land"}
END_KINDS = {name: kind for kind, name in END_NAMES.items()}

# flight phases
PHASE_ENROUTE = 0
PHASE_CIRCLING = 1  # arrived: circling G (loiter end, or a waypoint end)
PHASE_LANDED = 2

# cfg vector of the compiled kernels.  C_WIND_E/N: the drift's wind the vehicle does NOT know (truth only);
# C_KWIND_E/N: the scenario's known wind (truth, the EKF's predict and the guidance); C_QWIND: its noise
# [m^2/s]; C_L1_PERIOD .. C_ROLL_LIMIT: the L1 law's l1_cfg, in mavplan.model.guidance's L1_* order.
# C_WERR_SIG .. C_BETA_SIG: the airframe error sources (ModelParams.wind_error_sigma_mps,
# wind_error_psd_m2_per_s3, airspeed_scale_sigma, heading_bias_sigma_rad), drawn by the truth, carried
# by the augmented EKF.  C_MAX_FIX_ACC: ModelParams.max_fix_accuracy_m (gps_input fixes) [m].
# C_AP_Q: ModelParams.autopilot_velocity_psd_m2_per_s3, the autopilot's own gain (0: the optimal one) [m^2/s^3];
# C_AP_HOLD: ModelParams.autopilot_hold_var_m2, where its belief's position variance stops in a gap (0: none) [m^2].
(C_V, C_UMAX, C_DT, C_GAIN, C_CARROT, C_QV, C_QW, C_SIG0, C_HSIG0, C_GOAL_E, C_GOAL_N, C_GOAL_R,
 C_BIAS, C_WIND_E, C_WIND_N, C_NOISE, C_LOITER_R, C_START_E, C_START_N, C_START_PSI,
 C_KWIND_E, C_KWIND_N, C_QWIND, C_L1_PERIOD, C_L1_DAMPING, C_L1_XTRACK_I, C_ROLL_LIMIT,
 C_WERR_SIG, C_WERR_Q, C_KSIG, C_BETA_SIG, C_MAX_FIX_ACC, C_AP_Q, C_AP_HOLD) = range(34)
N_CFG = 34
N_L1 = 4  # cfg[C_L1_PERIOD:C_L1_PERIOD + N_L1] is the guidance's l1_cfg
# int config vector; I_CLIMB_PT: index of the climb-out point in the plan's path, or -1;
# I_N_STATE .. I_I_BIAS, I_I_VEL: the augmented EKF's layout (mavplan.model.augmented.AugmentedLayout; 3 and
# -1s: none); I_FIX_SOURCE: ModelParams.fix_source (mavplan.model.params.FIX_RANGE_BEARING or FIX_GPS_INPUT)
(I_END, I_MAX_STEPS, I_FIX_INTERVAL, I_LAW, I_CLIMB_PT, I_N_STATE, I_I_WIND, I_I_SCALE, I_I_BIAS,
 I_FIX_SOURCE, I_I_VEL) = range(11)
N_ICFG = 11

# record columns of `fly_record`
(R_TRUE_E, R_TRUE_N, R_TRUE_PSI, R_EST_E, R_EST_N, R_EST_PSI,
 R_P00, R_P01, R_P02, R_P11, R_P12, R_P22, R_U) = range(13)
N_REC = 13
# record int columns: segment, phase, fixes applied at that step
(RI_SEG, RI_PHASE, RI_FIXES) = range(3)
N_REC_I = 3

# outputs of fly_batch, float columns per flight
(O_GOAL_MISS, O_MAX_TRUE_ERR, O_MAX_SIGMA, O_FINAL_TRUE_ERR, O_FINAL_SIGMA, O_FINAL_NEES) = range(6)
N_OUT_F = 6
# int columns per flight
(O_ARRIVAL_STEP, O_STEPS, O_FIXES, O_EXCEED3) = range(4)
N_OUT_I = 4
