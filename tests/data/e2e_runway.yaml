# The default scenario's JFK arrivals, short: the terminal-area graph of thesis Figure
# 5.2(b) at half scale (node positions halved, so every edge is half as long), half an
# hour of arrivals at the default's rate (11 per 15 minutes, the same category mix, fix
# chosen uniformly), and the default's surface wind veering from 250 deg / 8 kt to
# 010 deg / 16 kt four times faster (its keyframes every 3.75 instead of 15 minutes).
# The tailwind on 22L/R then passes 8 kt at about 20:16, while 31L/R stay within the
# 8 kt tailwind and 20 kt crosswind limits. No en-route traffic, no weather.
name: e2e-runway
start_time: "20:00"
duration_min: 75
frame_id: map
domain_km: [-200, 200, -200, 200]

envelope:
  arrival_speed_fraction: [0.7, 1.3]
  max_holds: 10

wind:
  sigma_km_per_min: 0.0
  forecast_std_kt: 3
  keyframes:
    - {time: "20:00", from_deg: 250, speed_kt: 8}
    - {time: "20:03:45", from_deg: 270, speed_kt: 8}
    - {time: "20:07:30", from_deg: 295, speed_kt: 9}
    - {time: "20:11:15", from_deg: 320, speed_kt: 11}
    - {time: "20:15", from_deg: 345, speed_kt: 13}
    - {time: "20:18:45", from_deg: 355, speed_kt: 14}
    - {time: "20:22:30", from_deg: 360, speed_kt: 15}
    - {time: "20:26:15", from_deg: 5, speed_kt: 16}
    - {time: "20:30", from_deg: 10, speed_kt: 16}

arrivals:
  airport_km: [0, 0]
  entry_altitude_ft: 11000
  holding_time_min: 3
  default_runway: 22L
  graph:
    nodes_km:
      v1: [-45, 27.5]                    # entry fixes
      v2: [42.5, 30]
      v3: [-10, -47.5]
      v4: [-19, 11]                      # merge fixes
      v5: [19, 14]
      v6: [-5, -21]
      v7: [2, 2]                         # runways 22L/R
      v8: [1.5, -1.5]                    # runways 31L/R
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
    interval_min: 15
    counts: [11, 11]
    type_probabilities: {HEAVY: 0.390, B757: 0.066, LARGE: 0.179, SMALL: 0.365}
    callsign_prefix: JFK
