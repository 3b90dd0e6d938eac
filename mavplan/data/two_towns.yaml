# two_towns: the README's demo.  An emergency delivery at night from a
# hospital in town A (start, 0/0) to town B, 25.6 km away (the paper's
# scenario, Fig. 1).  Without GPS the aircraft dead-reckons on airspeed and
# gyro; each town has a cellular macro cell, three villages north of the
# straight line have their own towers, and one more village (V4) lies south.
#
# Why the straight line fails: it leaves town A's coverage 5 km out and does
# not meet another tower for ~16 km; dead reckoning over that gap grows the
# 1-sigma position error to ~155 m, far over the 60 m bound.  There are two
# ways round: north through the three villages (~4% longer, sigma <= ~50 m),
# or south, just clipping the northern edge of V4's coverage to split the
# gap in two (~3% longer, sigma just under the bound).  The time
# objective finds the southern one; `objective: covariance` prefers the
# northern one.  Both need the heading that the towers' fixes estimate: the
# compass's 2 deg alone would drift 60 m in under 2 km.
#
# Numbers and where they come from:
# - vehicle: small fixed-wing delivery UAV (Skywalker X8 / Zipline-class
#   airframes cruise at 18-28 m/s).  18 m/s with a 120 m minimum turn radius
#   is a 15 deg bank (R = v^2 / (g tan(bank))), a gentle, wind-tolerant turn.
# - initial_heading_sigma_deg 2: a ground-calibrated magnetometer/compass
#   gives 1-3 deg heading (there is no GPS to align with).
# - gyro 0.02 deg/sqrt(s) = 1.2 deg/sqrt(h): an industrial MEMS IMU has an
#   angle random walk of 0.2-0.4 deg/sqrt(h) (e.g. ADIS16470 0.34) plus a bias
#   instability of a few deg/h that a filter without GPS cannot calibrate;
#   lumped as one random walk, 0.5 deg after 10 minutes.  (Tactical grade,
#   e.g. HG1700, would be ~0.005 deg/sqrt(s); the model's default 0.05 deg/sqrt(s)
#   is a poor consumer part.)
# - speed noise 0.5 m/s/sqrt(s): airspeed-based dead reckoning with an
#   uncertain wind, ~12 m after 10 minutes.
# - towers: rural LTE macro cells reach 5-10 km for handsets on the ground;
#   an aircraft at 120 m AGL sees the down-tilted sectors only in their side
#   lobes, so 3-5 km of usable range is assumed.  Range sigma 15 m is better
#   than LTE timing advance (78 m steps, ~23 m rms) and typical of PRS/NR
#   ranging; bearing sigma 3 deg is an angle-of-arrival estimate from a small
#   array.  (the model's defaults, docs/model.md.)
# - bound 60 m, 1-sigma: inside the 150 m goal ball at ~2.5 sigma; once in
#   town B's coverage the aircraft re-localises for the landing.
name: two-towns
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
  waypoints: 4                # either detour needs at most 4 (the fastest needs 1)
  particles: 64
  iterations: 200
  seed: 1
  # Plan on fixes only 200 m inside each tower's range (~3.3 x the 60 m
  # bound): a vehicle that drifts off the line must still get the fixes the
  # plan counts on.  Monte Carlo (mavplan verify, 500 flights): with 0 m,
  # 39% of flights see their on-board sigma go over the bound (up to 157 m)
  # because the plan grazes V4's coverage edge; with 200 m none do, for
  # 7 s (0.5%) more flight time.
  coverage_margin_m: 200
