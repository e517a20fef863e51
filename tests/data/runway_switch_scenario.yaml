# A runway-configuration switch for the runway_manager node test: 22 arrivals (seeded
# traffic) from three entry fixes between 10:05 and 10:35, two runway nodes - ra = {27L,
# 27R} and rb = {36L, 36R} - and a surface wind that veers from 300 deg / 10 kt to
# 060 deg / 16 kt by 10:30, so that 27L/R exceed the 8 kt tailwind limit about 10:22
# (Stage 1's lambda with lambda_w = 0.5) while 36L/R stay within both limits. No
# stochastic wind, no actuator noise, no en-route traffic or weather: the arrivals fly
# exactly what they are told.
#
# With seed 4: 10 HEAVY, 2 B757, 4 LARGE, 6 SMALL; the static Stage 2 (thesis section
# 5.3) on a +-5 min window switches at 10:19 with 4 holds (3 at entry fix e2, 1 at m1).
name: runway_switch
start_time: "10:00"
duration_min: 60
frame_id: map
domain_km: [-200, 200, -200, 200]
wind:
  sigma_km_per_min: 0.0
  forecast_std_kt: 2
  keyframes:
    - {time: "10:00", from_deg: 300, speed_kt: 10}
    - {time: "10:30", from_deg: 60, speed_kt: 16}
arrivals:
  entry_altitude_ft: 9000
  holding_time_min: 3
  default_runway: 27L
  airport_km: [0, 0]
  graph:
    nodes_km:
      e1: [-40, 10]          # entry fixes
      e2: [8, 40]
      e3: [30, -25]
      m1: [-15, 5]           # merge fixes
      m2: [5, 15]
      m3: [10, -10]
      ra: [1, 0.5]           # runways 27L/R
      rb: [-0.5, -1]         # runways 36L/R
    runways: {ra: [27L, 27R], rb: [36L, 36R]}
    entry_nodes: [e1, e2, e3]
    edges:                   # straight lines between the nodes
      - {from: e1, to: m1, speed_factor: 1.5}
      - {from: e2, to: m2, speed_factor: 1.5}
      - {from: e3, to: m3, speed_factor: 1.5}
      - {from: m1, to: ra, speed_factor: 1.15}
      - {from: m1, to: rb, speed_factor: 1.15}
      - {from: m2, to: ra, speed_factor: 1.15}
      - {from: m2, to: rb, speed_factor: 1.15}
      - {from: m3, to: ra, speed_factor: 1.15}
      - {from: m3, to: rb, speed_factor: 1.15}
  traffic:
    start: "10:05"
    interval_min: 15
    counts: [11, 11]
    callsign_prefix: TST
