# Template for `mavplan scenario`: everything but the towers, which come
# from a cell export (see README.md in this folder).  Start, goal, vehicle
# and navigation are those of ../latlon.yaml (Tumakuru to Gubbi; 18 m/s,
# 120 m turn radius = 15 deg bank at 18 m/s; 2 deg compass heading; MEMS
# gyro lumped as 0.02 deg/sqrt(s); 0.5 m/sqrt(s) airspeed noise).  Any
# towers given here would be ignored.
name: tumakuru-gubbi-cells
origin: {lat: 13.3392, lon: 77.1140, alt_m: 822}
start: {lat: 13.3392, lon: 77.1140, heading_deg: 280}
goal: {lat: 13.3120, lon: 76.9410, radius_m: 150}
vehicle:
  speed_mps: 18
  min_turn_radius_m: 120
  altitude_m: 120
navigation:
  initial_heading_sigma_deg: 2
  gyro_noise_deg_per_sqrt_s: 0.02
  speed_noise_m_per_sqrt_s: 0.5
  max_position_sigma_m: 60
planner:
  # fixes counted only 200 m inside each tower's range, as in the other
  # bundled scenarios (README: Decisions, coverage margin)
  coverage_margin_m: 200
  waypoints: 6
  seed: 1
