# Golden-file scenario for the mission formats: the two-towns demo
# scenario (Bengaluru origin), with the mission section spelled out.
# The waypoints are FIXED (waypoints.csv beside this file), not planned,
# so the golden files do not move when the planner changes.
name: two-towns-golden
origin: {lat: 12.9716, lon: 77.5946, alt_m: 920}
start: {east_m: 0, north_m: 0, heading_deg: 60}
goal: {east_m: 24000, north_m: 9000, radius_m: 150}
vehicle:
  speed_mps: 18
  min_turn_radius_m: 120
  altitude_m: 120
navigation:
  max_position_sigma_m: 60
towers:
  - {id: T1, east_m: 6000, north_m: 1500, range_m: 3000, range_sigma_m: 15, bearing_sigma_deg: 3}
  - {id: T2, east_m: 12000, north_m: 6000, range_m: 4000}
  - {id: T3, lat: 13.03, lon: 77.79, range_m: 3500}
guidance:
  carrot_distance_m: 240
  switch_radius_m: 120
mission:
  autopilot: ardupilot
  takeoff: true
  takeoff_altitude_m: 60
  takeoff_pitch_deg: 12
  end: loiter
  loiter_radius_m: 150
