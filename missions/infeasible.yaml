# infeasible: a crossing that no path can make under the bound.  A 36 km
# flight across a reservoir and forest with towers only on the two shores:
# every path from S to G spends at least ~26 km (~24 minutes) outside
# coverage, and a cheap consumer-grade IMU (the model's default gyro,
# 0.05 deg/sqrt(s) = 3 deg/sqrt(h)) drifts to a 1-sigma error of several
# hundred metres over that, far above the 40 m bound.  Detours do not help:
# there is no other tower to fly to, and a longer path only drifts longer.
# mavplan must say so (exit code 4), with the best sigma it could reach,
# and write no mission.
#
# Vehicle: 20 m/s cruise, 130 m turn radius (17 deg bank).  Towers as
# elsewhere: LTE macro cells, 5 km usable at 120 m AGL, 15 m / 3 deg.
name: reservoir-crossing
origin: {lat: 16.2000, lon: 74.9000, alt_m: 560}
start: {east_m: 0, north_m: 0}
goal: {east_m: 36000, north_m: 0, radius_m: 150}
vehicle:
  speed_mps: 20
  min_turn_radius_m: 130
navigation:
  initial_heading_sigma_deg: 2
  gyro_noise_deg_per_sqrt_s: 0.05
  speed_noise_m_per_sqrt_s: 0.5
  max_position_sigma_m: 40
towers:
  - {id: WEST-SHORE, east_m: 1500, north_m: 1200, range_m: 5000}
  - {id: EAST-SHORE, east_m: 34500, north_m: -1200, range_m: 5000}
planner:
  waypoints: 4
  particles: 48
  # no path exists; a short search is enough to show the best sigma reachable
  iterations: 60
  seed: 1
