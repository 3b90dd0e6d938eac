# Built by `mavplan scenario` from a cell-site export (OpenCelliD / Mozilla Location Service format);
# every number's source is in the comment above it (docs/cells.md: defaults and their reasons).
# cells: missions/cells/excerpt.csv (171 rows, 0 malformed skipped)
# template: missions/cells/template.yaml (its towers, if any, are not used)
# corridor: cells whose coverage comes within 5000 m of the 19.0 km segment start-goal (default: route/4, >= 5 km, <= route/2)
# filters: radio all; min samples 1
# 137 cells -> 24 sites (cells within 50 m merged) -> 4 dominated dropped -> 1 dropped by coverage depth 3 -> 19 towers
# per radio type: range_sigma_m, bearing_sigma_deg, default_range_m, max_range_m (option or default):
#   GSM: 160 (default), 6 (default), 4000 (default), 15000 (default)
#   UMTS: 40 (default), 3 (default), 2500 (default), 10000 (default)
#   LTE: 25 (default), 3 (default), 3000 (default), 10000 (default)
name: "tumakuru-gubbi-cells"
# origin: the template's origin
origin: {lat: 13.3392000, lon: 77.1140000, alt_m: 822}
# start: the template's; heading_deg: the template's
start: {lat: 13.3392000, lon: 77.1140000, heading_deg: 280}
# goal: the template's; radius_m: the template's
goal: {lat: 13.3120000, lon: 76.9410000, radius_m: 150}
# vehicle: the template's
vehicle:
  speed_mps: 18
  min_turn_radius_m: 120
  altitude_m: 120
# navigation: the template's
navigation:
  initial_heading_sigma_deg: 2
  gyro_noise_deg_per_sqrt_s: 0.02
  speed_noise_m_per_sqrt_s: 0.5
  max_position_sigma_m: 60
# planner: the template's
planner:
  coverage_margin_m: 200
  waypoints: 6
  seed: 1
towers:
  # line 35 +6 cells within 50 m (LTE-404-45-8204-5246976, LTE-404-45-8204-5246978, +4 more); lat/lon: mean of 7 cells weighted by samples; range_m: the export (best of the site); sigmas: LTE
  - {id: LTE-404-45-8204-5246977, lat: 13.3258849, lon: 77.1224554, range_m: 3184, range_sigma_m: 25, bearing_sigma_deg: 3}
  # line 62 +6 cells within 50 m (GSM-404-10-6425-20508, GSM-404-10-6425-20509, +4 more); lat/lon: mean of 7 cells weighted by samples; range_m: the export (best of the site); sigmas: GSM
  - {id: GSM-404-10-6425-20510, lat: 13.3611772, lon: 77.1108311, range_m: 3107, range_sigma_m: 160, bearing_sigma_deg: 6}
  # line 48 +8 cells within 50 m (LTE-404-45-3451-5248256, LTE-404-45-3451-5248257, +6 more); lat/lon: mean of 9 cells weighted by samples; range_m: the export (best of the site); sigmas: GSM
  - {id: GSM-404-10-3451-20503, lat: 13.3424141, lon: 77.1113596, range_m: 3139, range_sigma_m: 160, bearing_sigma_deg: 6}
  # line 75 +4 cells within 50 m (LTE-404-45-8047-5251840, LTE-404-45-8047-5251841, +2 more); lat/lon: mean of 5 cells weighted by samples; range_m: the export (best of the site); sigmas: UMTS
  - {id: UMTS-404-10-8047-20516, lat: 13.3381740, lon: 77.1117269, range_m: 2759, range_sigma_m: 40, bearing_sigma_deg: 3}
  # line 24 +9 cells within 50 m (GSM-404-10-1242-20488, NR-404-45-1242-5245184, +7 more); lat/lon: mean of 10 cells weighted by samples; range_m: the export (best of the site); sigmas: UMTS
  - {id: UMTS-404-10-1242-20491, lat: 13.3254354, lon: 77.1117602, range_m: 3220, range_sigma_m: 40, bearing_sigma_deg: 3}
  # line 81 +4 cells within 50 m (LTE-404-45-3135-5252608, UMTS-404-10-3135-20519, +2 more); lat/lon: mean of 5 cells weighted by samples; range_m: the export (best of the site); sigmas: UMTS
  - {id: UMTS-404-10-3135-20521, lat: 13.3395792, lon: 77.1077350, range_m: 3080, range_sigma_m: 40, bearing_sigma_deg: 3}
  # line 4 +6 cells within 50 m (GSM-404-10-7205-20481, GSM-404-10-7205-20482, +4 more); lat/lon: mean of 7 cells weighted by samples; range_m: the export (best of the site); sigmas: GSM
  - {id: GSM-404-10-7205-20483, lat: 13.3433106, lon: 77.1050044, range_m: 3475, range_sigma_m: 160, bearing_sigma_deg: 6}
  # line 71 +1 cell within 50 m (LTE-404-45-5109-5251584); lat/lon: mean of 2 cells weighted by samples; range_m: the export (best of the site); sigmas: GSM
  - {id: GSM-404-10-5109-20513, lat: 13.3283459, lon: 77.1015533, range_m: 2827, range_sigma_m: 160, bearing_sigma_deg: 6}
  # line 53 +6 cells within 50 m (NR-404-45-8364-5249536, NR-404-45-8364-5249537, +4 more); lat/lon: mean of 7 cells weighted by samples; range_m: the export (best of the site); sigmas: GSM
  - {id: GSM-404-10-8364-20505, lat: 13.3499822, lon: 77.0951458, range_m: 2926, range_sigma_m: 160, bearing_sigma_deg: 6}
  # line 10 +3 cells within 50 m (GSM-404-10-6934-20484, GSM-404-10-6934-20486, +1 more); lat/lon: mean of 4 cells weighted by samples; range_m: the export (best of the site); sigmas: GSM
  - {id: GSM-404-10-6934-20485, lat: 13.3408554, lon: 77.0908714, range_m: 3078, range_sigma_m: 160, bearing_sigma_deg: 6}
  # line 67 +3 cells within 50 m (LTE-404-45-4320-5250817, GSM-404-10-4320-20512, +1 more); lat/lon: mean of 4 cells weighted by samples; range_m: the export (best of the site); sigmas: LTE
  - {id: LTE-404-45-4320-5250816, lat: 13.3294617, lon: 77.0910216, range_m: 2969, range_sigma_m: 25, bearing_sigma_deg: 3}
  # line 118 +5 cells within 50 m (NR-404-45-7292-5256960, GSM-404-10-2808-20537, +3 more); lat/lon: mean of 6 cells weighted by samples; range_m: the export (best of the site); sigmas: GSM
  - {id: GSM-404-10-7292-20537, lat: 13.3694457, lon: 77.0652380, range_m: 3697, range_sigma_m: 160, bearing_sigma_deg: 6}
  # line 132 +7 cells within 50 m (GSM-404-10-2492-20544, GSM-404-10-2492-20546, +5 more); lat/lon: mean of 8 cells weighted by samples; range_m: the export (best of the site); sigmas: GSM
  - {id: GSM-404-10-2492-20545, lat: 13.2851029, lon: 77.0325002, range_m: 3179, range_sigma_m: 160, bearing_sigma_deg: 6}
  # line 124 +4 cells within 50 m (GSM-404-10-8843-20540, GSM-404-10-8843-20541, +2 more); lat/lon: mean of 5 cells weighted by samples; range_m: the export (best of the site); sigmas: LTE
  - {id: LTE-404-45-8843-5257984, lat: 13.3647646, lon: 77.0125857, range_m: 3750, range_sigma_m: 25, bearing_sigma_deg: 3}
  # line 129 +1 cell within 50 m (GSM-404-10-4088-20543); lat/lon: mean of 2 cells weighted by samples; range_m: the export (best of the site); sigmas: UMTS
  - {id: UMTS-404-10-4088-20542, lat: 13.3636449, lon: 77.0096659, range_m: 3538, range_sigma_m: 40, bearing_sigma_deg: 3}
  # line 90 +3 cells within 50 m (GSM-404-10-2301-20523, UMTS-404-10-2301-20525, +1 more); lat/lon: mean of 4 cells weighted by samples; range_m: the export (best of the site); sigmas: UMTS
  - {id: UMTS-404-10-2301-20524, lat: 13.3076059, lon: 76.9434044, range_m: 3348, range_sigma_m: 40, bearing_sigma_deg: 3}
  # line 115 +6 cells within 50 m (LTE-404-45-4229-5255936, UMTS-404-10-4229-20532, +4 more); lat/lon: mean of 7 cells weighted by samples; range_m: the export (best of the site); sigmas: GSM
  - {id: GSM-404-10-4229-20535, lat: 13.3130180, lon: 76.9389525, range_m: 3321, range_sigma_m: 160, bearing_sigma_deg: 6}
  # line 88 +5 cells within 50 m (LTE-404-45-1610-5253376, LTE-404-45-1610-5253377, +3 more); lat/lon: mean of 6 cells weighted by samples; range_m: the export (best of the site); sigmas: GSM
  - {id: GSM-404-10-1610-20524, lat: 13.3121402, lon: 76.9383294, range_m: 3423, range_sigma_m: 160, bearing_sigma_deg: 6}
  # line 96 +4 cells within 50 m (NR-404-45-7105-5254400, NR-404-45-7105-5254401, +2 more); lat/lon: mean of 5 cells weighted by samples; range_m: the export (best of the site); sigmas: LTE
  - {id: LTE-404-45-7105-5254657, lat: 13.3140157, lon: 76.9347018, range_m: 3356, range_sigma_m: 25, bearing_sigma_deg: 3}
