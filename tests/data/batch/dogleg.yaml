# dogleg: 8 km with a coverage gap on the straight line (max sigma 36.5 m >
# the 30 m bound); a dogleg towards the tower north of it keeps the bound
# (batch tests).  TA is 360 m off the start, not on it (a tower exactly at
# S once gave NaN flights in the stub's vehicle).
name: dogleg
origin: {lat: 12.9716, lon: 77.5946, alt_m: 920}
start: {east_m: 0, north_m: 0, heading_deg: 80}
goal: {east_m: 8000, north_m: 0, radius_m: 150}
vehicle: {speed_mps: 18, min_turn_radius_m: 120, altitude_m: 120}
navigation:
  dt_s: 1.0
  initial_sigma_m: 5
  initial_heading_sigma_deg: 2
  speed_noise_m_per_sqrt_s: 0.5
  gyro_noise_deg_per_sqrt_s: 0.02
  max_position_sigma_m: 30
towers:
  - {id: TA, east_m: 300, north_m: -200, range_m: 2500, range_sigma_m: 15, bearing_sigma_deg: 3}
  - {id: TM, east_m: 4000, north_m: 2200, range_m: 2500, range_sigma_m: 15, bearing_sigma_deg: 3}
  - {id: TB, east_m: 8000, north_m: 0, range_m: 2500, range_sigma_m: 15, bearing_sigma_deg: 3}
planner: {objective: time, method: pso, waypoints: 2, particles: 16, iterations: 15, seed: 5}
