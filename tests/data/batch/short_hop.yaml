# short_hop: a 6 km hop between two towns whose cells overlap the route
# (batch tests; numbers as in missions/two_towns.yaml, a small swarm so that
# planning takes well under a second).
name: short-hop
origin: {lat: 12.9716, lon: 77.5946, alt_m: 920}
start: {east_m: 0, north_m: 0, heading_deg: 90}
goal: {east_m: 6000, north_m: 1000, radius_m: 150}
vehicle: {speed_mps: 18, min_turn_radius_m: 120, altitude_m: 120}
navigation:
  dt_s: 1.0
  initial_sigma_m: 5
  initial_heading_sigma_deg: 2
  speed_noise_m_per_sqrt_s: 0.5
  gyro_noise_deg_per_sqrt_s: 0.02
  max_position_sigma_m: 40
towers:
  - {id: TA, east_m: 500, north_m: -300, range_m: 3000, range_sigma_m: 15, bearing_sigma_deg: 3}
  - {id: TB, east_m: 5600, north_m: 1200, range_m: 3000, range_sigma_m: 15, bearing_sigma_deg: 3}
planner: {objective: time, method: pso, waypoints: 2, particles: 16, iterations: 15, seed: 3}
