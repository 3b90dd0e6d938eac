# The navigation error sources of ArduPlane 4.7.0-dev SITL (the binary of ../shared/ardupilot-sitl),
# as `mavplan calibrate` fitted them from a GPS-denied calibration zig-zag (missions/calibration_zigzag.yaml,
# calm) flown with the airspeed sensor calibrated (missions/arduplane-sitl-airspeed.parm loaded after
# missions/arduplane-gps-denied.parm), 2026-12-21 (BENCHMARKS.md "With the airspeed sensor calibrated",
# "The autopilot's own gain"; docs/calibrate.md):
#   true wind 0.08 m/s; airspeed scale k = -0.0024 +- 0.0044 (SE); heading bias -0.22 +- 0.25 deg;
#   wind-estimate error 0.131 m/s rms per axis; autopilot fix gain 0.531 +- 0.250 m/s/sqrt(s).
# autopilot_gap_sigma_m: its belief in a gap, fitted 2026-12-21 on a second such zig-zag (the same SITL,
# parameters and mission; its other keys differ from the first flight's within their SEs and are not used):
#   EKF3's sigma at the end of its 4 gaps 21.6, 29.2, 30.7, 29.4 m: the smallest is the key.
# A scenario flown by that SITL takes these keys in its navigation: block (benchmarks/bench_fitted.py,
# tests/test_arduplane_fitted.py); its other keys (the bound, dt_s, ...) stay.  A real aircraft needs its
# own calibration flight.
navigation:
  wind_error_sigma_mps: 0.314
  wind_error_noise_mps_per_sqrt_s: 0
  airspeed_scale_sigma: 0.0113
  heading_bias_sigma_deg: 0.73
  gyro_noise_deg_per_sqrt_s: 0.0598
  autopilot_velocity_noise_mps_per_sqrt_s: 0.531
  autopilot_gap_sigma_m: 21.6
  fixes: gps_input
