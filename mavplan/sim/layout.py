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

# cfg vector of the compiled kernels
(C_V, C_UMAX, C_DT, C_GAIN, C_CARROT, C_QV, C_QW, C_SIG0, C_HSIG0, C_GOAL_E, C_GOAL_N, C_GOAL_R,
 C_BIAS, C_WIND_E, C_WIND_N, C_NOISE, C_LOITER_R, C_START_E, C_START_N, C_START_PSI) = range(20)
N_CFG = 20
# int config vector
I_END, I_MAX_STEPS, I_FIX_INTERVAL, I_LAW = range(4)
N_ICFG = 4

# record columns of `fly_record`
(R_TRUE_E, R_TRUE_N, R_TRUE_PSI, R_EST_E, R_EST_N, R_EST_PSI,
 R_P00, R_P01, R_P02, R_P11, R_P12, R_P22, R_U) = range(13)
N_REC = 13
# record int columns: segment, phase, fixes
N_REC_I = 3

# outputs of fly_batch, float columns per flight
(O_GOAL_MISS, O_MAX_TRUE_ERR, O_MAX_SIGMA, O_FINAL_TRUE_ERR, O_FINAL_SIGMA, O_FINAL_NEES) = range(6)
N_OUT_F = 6
# int columns per flight
(O_ARRIVAL_STEP, O_STEPS, O_FIXES, O_EXCEED3) = range(4)
N_OUT_I = 4
