# Default scenario of the ATM decision-support stack.
#
# One local ENU frame centred on JFK. West of the terminal area, an en-route sector where
# jets fly flight plans over named waypoints at 430-480 kt true airspeed between FL290 and
# FL380 (lateral navigation holds each route's track against the wind and the noise).
# Three pairs lose the 5 nmi (9.26 km) en-route separation unless someone acts, all
# meeting at a fix, each closing to less than 1 km: a right-angle crossing at KARLO at
# 20:15, a near head-on (tracks 10 deg from opposite) at RIDGE at 20:13, and a pair
# converging at 60 degrees at VIPER at 20:34 that appears at 20:20; two aircraft that stay
# clear (one of them at a conflicting pair's level, more than 5 nmi from everyone); and an
# A320 at FL360 whose route a drifting storm cell crosses (thesis section 2.5, case 1
# geometry). Then two hours of JFK arrivals from three entry fixes (thesis section 5.4)
# while the surface wind veers from south-west to north, so that runways 22L/R exceed an
# 8 kt tailwind about an hour in. The thesis's 162 kt encounters are the embedded
# scenario `thesis_conflicts`.
#
# Units: km, kt, ft, minutes, clock times, compass degrees (0 = north, clockwise);
# the simulator converts everything to SI and ENU at load.

name: default
start_time: "20:00"
duration_min: 120
frame_id: map
domain_km: [-700, 200, -350, 250]

envelope:
  speed_kt: [100, 520]
  max_turn_rate_deg_s: 3.0
  standard_turn_rate_deg_s: 1.5
  altitude_ft: [0, 45000]
  vertical_rate_ft_min: 2000
  arrival_speed_fraction: [0.7, 1.3]
  max_holds: 10

wind:
  origin_km: [0, 0]
  length_scale_km: 100
  sigma_km_per_min: 0.73        # thesis section 3.4
  beta_per_km: 0.1
  sample_period_min: 0.1        # the conflict model's time step
  forecast_std_kt: 3
  keyframes:                    # uniform wind, "from" direction, linear in time between frames
    - {time: "20:00", from_deg: 250, speed_kt: 8}
    - {time: "20:15", from_deg: 270, speed_kt: 8}
    - {time: "20:30", from_deg: 295, speed_kt: 9}
    - {time: "20:45", from_deg: 320, speed_kt: 11}
    - {time: "21:00", from_deg: 345, speed_kt: 14}   # 14 kt: the thesis's window 20:30-21:30
    - {time: "21:15", from_deg: 355, speed_kt: 14}
    - {time: "21:30", from_deg: 360, speed_kt: 15}
    - {time: "21:45", from_deg: 5, speed_kt: 16}
    - {time: "22:00", from_deg: 10, speed_kt: 16}

actuator_noise:
  turn_rate_std_rad_per_min: 0.26   # thesis sigma_a, read as a turn-rate standard deviation

waypoints:                      # en-route fixes [east_km, north_km]
  # AAL101 / UAL202 crossing at KARLO
  LUMAS: [-458.3, 0]
  KARLO: [-350, 0]
  NOLAN: [-180, 0]
  OMEGA: [20, 30]
  PERRY: [190, 40]
  OSKAR: [-350, -102.2]
  QUINN: [-350, 120]
  RUBIN: [-300, 240]
  # DAL303 / JBU404 nearly head-on at RIDGE
  SABLE: [-307.3, 80]
  RIDGE: [-400, 80]
  TULIP: [-560, 80]
  UNDER: [-690, 60]
  VEGAS: [-488.5, 64.4]
  WHALE: [-230, 110]
  XYLON: [-120, 150]
  # SWA505 / AAL606 converging at VIPER
  YOKUM: [-346.6, -160.7]
  VIPER: [-300, -80]
  ZEBRA: [-210, 75]
  ARGON: [-150, 240]
  BORAX: [-252.1, -163]
  CEDAR: [-390, 75]
  DUNES: [-460, 240]
  # clear traffic
  ELBOW: [-480, 175]
  FROST: [-240, 185]
  GLINT: [-20, 215]
  HOPPS: [-60, -130]
  IRONS: [-380, -110]
  JETTY: [-690, -60]
  # AFR001 across the storm (TIGER: the trajectory planner's goal, 400 km east of its start)
  CELTA: [-450, -200]
  TIGER: [-250, -200]
  EMBLA: [-50, -200]
  FALCO: [190, -200]

en_route:                       # heading_deg omitted: on course to the first waypoint
  # Pair 1: crossing at right angles at KARLO about 20:15, FL330.
  - {callsign: AAL101, type: A321, wake: LARGE, position_km: [-566.5, 0], altitude_ft: 33000, speed_kt: 460,
     route: [LUMAS, KARLO, NOLAN, OMEGA, PERRY]}
  - {callsign: UAL202, type: B738, wake: LARGE, position_km: [-350, -204.4], altitude_ft: 33000, speed_kt: 440,
     route: [OSKAR, KARLO, QUINN, RUBIN]}
  # Pair 2: nearly head-on (tracks 270 and 080) at RIDGE about 20:13, FL310.
  - {callsign: DAL303, type: A320, wake: LARGE, position_km: [-214.5, 80], altitude_ft: 31000, speed_kt: 470,
     route: [SABLE, RIDGE, TULIP, UNDER]}
  - {callsign: JBU404, type: A320, wake: LARGE, position_km: [-577, 48.8], altitude_ft: 31000, speed_kt: 440,
     route: [VEGAS, RIDGE, WHALE, XYLON]}
  # Pair 3: converging (tracks 030 and 330), appearing at 20:20 and meeting at VIPER about 20:34, FL290.
  - {callsign: SWA505, type: B737, wake: LARGE, position_km: [-393.2, -241.5], altitude_ft: 29000, speed_kt: 430,
     route: [YOKUM, VIPER, ZEBRA, ARGON], spawn: "20:20"}
  - {callsign: AAL606, type: A319, wake: LARGE, position_km: [-204.2, -246], altitude_ft: 29000, speed_kt: 450,
     route: [BORAX, VIPER, CEDAR, DUNES], spawn: "20:20"}
  # Traffic that stays clear: FDX707 at FL310 passes north of pair 2, UPS808 alone at FL380.
  - {callsign: FDX707, type: B763, wake: HEAVY, position_km: [-690, 165], altitude_ft: 31000, speed_kt: 470,
     route: [ELBOW, FROST, GLINT]}
  - {callsign: UPS808, type: B752, wake: B757, position_km: [190, -120], altitude_ft: 38000, speed_kt: 480,
     route: [HOPPS, IRONS, JETTY]}
  # The A320 whose route the storm cell drifts across (start, heading and level of thesis section 2.5).
  - {callsign: AFR001, type: A320, wake: LARGE, position_km: [-650, -200], altitude_ft: 36000, heading_deg: 90,
     speed_kt: 450, mass_kg: 64000, route: [CELTA, TIGER, EMBLA, FALCO]}

weather:
  forecast_period_min: 5
  forecast_step_min: 5
  forecast_horizon_min: 30
  truth_period_s: 10
  rotation_period_min: 1
  cells:
    - id: 1
      center_km: [-550, -215]
      altitude_ft: 36000
      semi_axes_km: [21.1, 7.2]          # thesis section 2.5: axes 42.2 km x 14.4 km
      orientation_deg: 90                # compass bearing of the first semi-axis
      drift_kt: [0, 15]                  # east, north
      center_noise_km2_per_min: 1.0      # thesis Sigma_eta = I per minute
      rotation_bound_deg: 30             # thesis a = pi / 6
      protected_radius_km: 8

arrivals:
  airport_km: [0, 0]
  entry_altitude_ft: 11000
  holding_time_min: 3
  default_runway: 22L
  graph:                                 # thesis Figure 5.2(b), straight edges between nodes
    nodes_km:
      v1: [-90, 55]                      # entry fix, north-west
      v2: [85, 60]                       # entry fix, north-east
      v3: [-20, -95]                     # entry fix, south
      v4: [-38, 22]                      # merge fixes
      v5: [38, 28]
      v6: [-10, -42]
      v7: [4, 4]                         # runways 22L/R
      v8: [3, -3]                        # runways 31L/R
    runways: {v7: [22L, 22R], v8: [31L, 31R]}
    entry_nodes: [v1, v2, v3]
    edges:                               # speed_factor: nominal speed / landing speed
      - {from: v1, to: v4, speed_factor: 1.5}
      - {from: v2, to: v5, speed_factor: 1.5}
      - {from: v3, to: v6, speed_factor: 1.5}
      - {from: v4, to: v7, speed_factor: 1.15}
      - {from: v4, to: v8, speed_factor: 1.15}
      - {from: v5, to: v7, speed_factor: 1.15}
      - {from: v5, to: v8, speed_factor: 1.15}
      - {from: v6, to: v7, speed_factor: 1.15}
      - {from: v6, to: v8, speed_factor: 1.15}
  traffic:                               # thesis section 5.4: 85 arrivals in two hours
    start: "20:00"
    interval_min: 15
    counts: [11, 10, 11, 10, 11, 11, 10, 11]
    type_probabilities: {HEAVY: 0.390, B757: 0.066, LARGE: 0.179, SMALL: 0.365}
    callsign_prefix: JFK
