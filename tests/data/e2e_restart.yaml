# The whole graph's inputs in a quarter of an hour, for restarting nodes mid-run: the
# default scenario's three conflict geometries once (each pair 4 minutes from meeting,
# as in e2e_conflicts.yaml), its storm cell (forecast every 5 minutes, so that
# reach_avoid rebuilds its weather table), and six JFK arrivals in the first eight
# minutes on the default graph at quarter scale with two-minute holding patterns, the
# surface wind steady from 250 deg at 8 kt (22L/R in use throughout).
name: e2e-restart
start_time: "20:00"
duration_min: 25
frame_id: map
domain_km: [-700, 200, -350, 250]

envelope:
  speed_kt: [100, 520]
  max_turn_rate_deg_s: 3.0
  arrival_speed_fraction: [0.7, 1.3]

wind:
  sigma_km_per_min: 0.73
  beta_per_km: 0.1
  sample_period_min: 0.1
  forecast_std_kt: 3
  keyframes:
    - {time: "20:00", from_deg: 250, speed_kt: 8}

actuator_noise:
  turn_rate_std_rad_per_min: 0.26

en_route:
  - {callsign: AAL101, type: A321, wake: LARGE, position_km: [-370, 0], altitude_ft: 33000, heading_deg: 90, speed_kt: 162}
  - {callsign: UAL202, type: B738, wake: LARGE, position_km: [-350, -20], altitude_ft: 33000, heading_deg: 0, speed_kt: 162}
  - {callsign: DAL303, type: A320, wake: LARGE, position_km: [-340, 65], altitude_ft: 31000, heading_deg: 270, speed_kt: 162}
  - {callsign: JBU404, type: A320, wake: LARGE, position_km: [-380, 66], altitude_ft: 31000, heading_deg: 90, speed_kt: 162}
  - {callsign: SWA505, type: B737, wake: LARGE, position_km: [-429.14, -39.14], altitude_ft: 29000, heading_deg: 45, speed_kt: 162}
  - {callsign: AAL606, type: A319, wake: LARGE, position_km: [-400.86, -39.14], altitude_ft: 29000, heading_deg: 315, speed_kt: 162}

weather:
  forecast_period_min: 5
  forecast_step_min: 5
  forecast_horizon_min: 30
  truth_period_s: 10
  rotation_period_min: 1
  cells:
    - {id: 1, center_km: [-550, -215], altitude_ft: 36000, semi_axes_km: [21.1, 7.2], orientation_deg: 90,
       drift_kt: [0, 15], center_noise_km2_per_min: 1.0, rotation_bound_deg: 30, protected_radius_km: 8}

arrivals:
  airport_km: [0, 0]
  entry_altitude_ft: 9000
  holding_time_min: 2
  default_runway: 22L
  graph:
    nodes_km:
      v1: [-22.5, 13.75]                 # entry fixes
      v2: [21.25, 15]
      v3: [-5, -23.75]
      v4: [-9.5, 5.5]                    # merge fixes
      v5: [9.5, 7]
      v6: [-2.5, -10.5]
      v7: [1, 1]                         # runways 22L/R
      v8: [0.75, -0.75]                  # runways 31L/R
    runways: {v7: [22L, 22R], v8: [31L, 31R]}
    entry_nodes: [v1, v2, v3]
    edges:
      - {from: v1, to: v4, speed_factor: 1.5}
      - {from: v2, to: v5, speed_factor: 1.5}
      - {from: v3, to: v6, speed_factor: 1.5}
      - {from: v4, to: v7, speed_factor: 1.15}
      - {from: v4, to: v8, speed_factor: 1.15}
      - {from: v5, to: v7, speed_factor: 1.15}
      - {from: v5, to: v8, speed_factor: 1.15}
      - {from: v6, to: v7, speed_factor: 1.15}
      - {from: v6, to: v8, speed_factor: 1.15}
  traffic:
    start: "20:00"
    interval_min: 8
    counts: [6]
    type_probabilities: {HEAVY: 0.390, B757: 0.066, LARGE: 0.179, SMALL: 0.365}
    callsign_prefix: JFK
