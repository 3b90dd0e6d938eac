# tower_chain: a long GPS-denied transit, 87 km, following a chain of 14
# cellular towers along a highway that bows ~9 km north of the straight
# line (towns and villages sit on the road, not on the straight line).
#
# The straight line leaves coverage for most of its middle 60 km and drifts
# to several hundred metres of 1-sigma error; the planner has to follow the
# chain closely enough to stay in coverage (ranges 4-5 km, tower spacing
# ~6.6 km) while cutting the corners of the bow.
#
# Numbers: a faster delivery airframe (Wingcopter/Zipline class cruise
# 25-30 m/s; 22 m/s here) with a 150 m minimum turn radius (18 deg bank at
# 22 m/s).  Navigation as in two_towns.yaml: 2 deg initial heading
# (compass), MEMS gyro lumped as 0.02 deg/sqrt(s) (1.2 deg/sqrt(h)),
# airspeed dead reckoning 0.5 m/s/sqrt(s), LTE towers with 15 m range and
# 3 deg bearing sigma and 4-5 km usable range at 120 m AGL.  Bound 80 m:
# a long leg, re-localised in the destination town before landing.
name: tower-chain
origin: {lat: 15.3647, lon: 75.1240, alt_m: 640}
start: {east_m: 0, north_m: 0, heading_deg: 60}
goal: {east_m: 86000, north_m: 12000, radius_m: 200}
vehicle:
  speed_mps: 22
  min_turn_radius_m: 150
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
  dt_s: 1.0
  initial_sigma_m: 5
  initial_heading_sigma_deg: 2
  speed_noise_m_per_sqrt_s: 0.5
  gyro_noise_deg_per_sqrt_s: 0.02
  max_position_sigma_m: 80
towers:
  - {id: C01, east_m: 1200, north_m: -900, range_m: 4000}
  - {id: C02, east_m: 6240, north_m: 3080, range_m: 4500}
  - {id: C03, east_m: 13330, north_m: 5560, range_m: 5000}
  - {id: C04, east_m: 19490, north_m: 9170, range_m: 4000}
  - {id: C05, east_m: 26030, north_m: 10730, range_m: 4500}
  - {id: C06, east_m: 33530, north_m: 13150, range_m: 5000}
  - {id: C07, east_m: 39560, north_m: 14480, range_m: 4000}
  - {id: C08, east_m: 46470, north_m: 15170, range_m: 4500}
  - {id: C09, east_m: 52560, north_m: 16090, range_m: 5000}
  - {id: C10, east_m: 59710, north_m: 15730, range_m: 4000}
  - {id: C11, east_m: 66470, north_m: 15250, range_m: 4500}
  - {id: C12, east_m: 73250, north_m: 14040, range_m: 5000}
  - {id: C13, east_m: 79440, north_m: 13210, range_m: 4000}
  - {id: C14, east_m: 86000, north_m: 12000, range_m: 4500}
  # two towers south of the line that lead nowhere
  - {id: S1, east_m: 30000, north_m: -3000, range_m: 4000}
  - {id: S2, east_m: 55000, north_m: -1000, range_m: 4000}
planner:
  # Fixes counted only 200 m inside coverage, as in two_towns: without it
  # the plan grazes coverage edges and 38% of 500 Monte Carlo flights
  # (mavplan verify) saw their on-board sigma exceed the bound; with it none.
  coverage_margin_m: 200
  objective: time
  waypoints: 10
  particles: 64
  iterations: 200
  seed: 1
