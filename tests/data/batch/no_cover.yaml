# no_cover: 10 km with one tower at the start only and a 10 m bound that dead
# reckoning cannot keep: infeasible (batch tests).
name: no-cover
origin: {lat: 12.9716, lon: 77.5946, alt_m: 920}
start: {east_m: 0, north_m: 0, heading_deg: 90}
goal: {east_m: 10000, north_m: 0, radius_m: 150}
vehicle: {speed_mps: 18, min_turn_radius_m: 120, altitude_m: 120}
navigation:
  dt_s: 1.0
  initial_sigma_m: 5
  initial_heading_sigma_deg: 2
  speed_noise_m_per_sqrt_s: 0.5
  gyro_noise_deg_per_sqrt_s: 0.05
  max_position_sigma_m: 10
towers:
  - {id: TA, east_m: 0, north_m: 0, range_m: 1500, range_sigma_m: 15, bearing_sigma_deg: 3}
planner: {objective: time, method: pso, waypoints: 2, particles: 16, iterations: 10, seed: 1}
