# a long, flat route (60 km east, little north): the figure puts the map above sigma(t)
name: wide-chain
origin: {lat: 15.3647, lon: 75.1240, alt_m: 640}
start: {east_m: 0, north_m: 0, heading_deg: 90}
goal: {east_m: 60000, north_m: 0, radius_m: 200}
vehicle:
  speed_mps: 22
  min_turn_radius_m: 150
  altitude_m: 120
navigation:
  max_position_sigma_m: 80
  gyro_noise_deg_per_sqrt_s: 0.02
towers:
  - {id: C1, east_m: 1000, north_m: 500, range_m: 4000}
  - {id: C2, east_m: 20000, north_m: 1500, range_m: 4000}
  - {id: C3, east_m: 40000, north_m: 1500, range_m: 4000}
  - {id: C4, east_m: 59000, north_m: 500, range_m: 4000}
planner:
  waypoints: 3
  particles: 8
  iterations: 5
  seed: 1
