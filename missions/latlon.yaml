# latlon: the same kind of problem given entirely in WGS84 latitude and
# longitude, as a ground-station user would copy points off a map:
# a night-time medical delivery from Tumakuru (Karnataka) to Gubbi, ~19 km
# west.  Tower positions are illustrative (village macro cells north and
# south of the route), not a survey of real sites.
#
# The straight line has ~11 km without coverage and breaks the 60 m bound;
# the two villages north of it are close enough for a small detour.
# Vehicle and navigation numbers as in two_towns.yaml (18 m/s, 120 m turn
# radius = 15 deg bank; 2 deg compass heading; MEMS gyro lumped as
# 0.02 deg/sqrt(s); LTE towers: 15 m range, 3 deg bearing, 3.5-4 km usable
# range at 120 m AGL).
name: tumakuru-gubbi
origin: {lat: 13.3392, lon: 77.1140, alt_m: 822}
start: {lat: 13.3392, lon: 77.1140, heading_deg: 280}
goal: {lat: 13.3120, lon: 76.9410, radius_m: 150}
vehicle:
  speed_mps: 18
  min_turn_radius_m: 120
  altitude_m: 120
  # The climb-out: ArduPlane climbs at full throttle, not at the takeoff
  # item's 15 deg minimum pitch; on ArduPlane SITL's plane model it reached
  # 120 m 357 m along the start heading (an 18.6 deg path angle, measured),
  # where the plan puts the climb-out point T.
  climb_angle_deg: 18.6
# An ArduPilot mission: the planner flies ArduPlane's L1 law (NAVL1_PERIOD
# 15 s, NAVL1_DAMPING 0.75: its defaults) so the plan is the path it flies.
guidance:
  law: l1
navigation:
  initial_heading_sigma_deg: 2
  gyro_noise_deg_per_sqrt_s: 0.02
  speed_noise_m_per_sqrt_s: 0.5
  max_position_sigma_m: 60
towers:
  - {id: TUMAKURU, lat: 13.33649, lon: 77.11769, range_m: 4000}
  - {id: NORTH-1, lat: 13.37173, lon: 77.06600, range_m: 3500}
  - {id: NORTH-2, lat: 13.36268, lon: 77.01247, range_m: 3500}
  - {id: SOUTH-1, lat: 13.28496, lon: 77.03095, range_m: 3500}
  - {id: GUBBI, lat: 13.31381, lon: 76.94377, range_m: 4000}
planner:
  # Fixes counted only 200 m inside coverage, as in two_towns: without it
  # the plan grazes coverage edges and 47% of 500 Monte Carlo flights
  # (mavplan verify) saw their on-board sigma exceed the bound; with it none.
  coverage_margin_m: 200
  waypoints: 6
  seed: 1
