# bad_key: a typo (`towrs`) that the scenario loader must refuse (batch tests).
name: bad-key
origin: {lat: 12.9716, lon: 77.5946, alt_m: 920}
start: {east_m: 0, north_m: 0, heading_deg: 90}
goal: {east_m: 6000, north_m: 1000, radius_m: 150}
vehicle: {speed_mps: 18, min_turn_radius_m: 120}
towrs: []
