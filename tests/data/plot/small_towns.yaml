# two_towns (missions/two_towns.yaml) with a small, quick planner budget, for tests/test_plot.py
name: small-towns
origin: {lat: 12.9716, lon: 77.5946, alt_m: 920}
start: {east_m: 0, north_m: 0, heading_deg: 60}
goal: {east_m: 24000, north_m: 9000, radius_m: 150}
vehicle:
  speed_mps: 18
  min_turn_radius_m: 120
  altitude_m: 120
navigation:
  dt_s: 1.0
  initial_sigma_m: 5
  initial_heading_sigma_deg: 2
  speed_noise_m_per_sqrt_s: 0.5
  gyro_noise_deg_per_sqrt_s: 0.02
  max_position_sigma_m: 60
towers:
  - {id: TA, east_m: 900, north_m: -700, range_m: 5000, range_sigma_m: 15, bearing_sigma_deg: 3}
  - {id: TB, east_m: 23500, north_m: 8600, range_m: 5000, range_sigma_m: 15, bearing_sigma_deg: 3}
  - {id: V1, east_m: 3700, north_m: 9000, range_m: 4000, range_sigma_m: 15, bearing_sigma_deg: 3}
  - {id: V2, east_m: 10200, north_m: 11400, range_m: 4000, range_sigma_m: 15, bearing_sigma_deg: 3}
  - {id: V3, east_m: 16400, north_m: 13800, range_m: 4000, range_sigma_m: 15, bearing_sigma_deg: 3}
  - {id: V4, east_m: 12000, north_m: -1500, range_m: 3000, range_sigma_m: 15, bearing_sigma_deg: 3}
planner:
  objective: time
  method: pso
  waypoints: 4
  particles: 16
  iterations: 15
  seed: 3
