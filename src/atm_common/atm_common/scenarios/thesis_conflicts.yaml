# The thesis's pairwise conflict encounters (chapter 3), the embedded scenario
# `thesis_conflicts` (the default scenario's en-route section before it flew jets on routes).
#
# West of JFK, three conflicting pairs flown at the speed of the thesis's conflict model
# (5 km/min, 162 kt), which lose the thesis's protected radius of 5 km unless someone
# turns: a right-angle crossing at about 20:10, a near head-on with 1 km lateral offset at
# about 20:12, and a pair converging at 90 degrees that appears at 20:20 and meets at about
# 20:30; two aircraft that stay clear; and the A320 at FL360 whose route a drifting storm
# cell crosses (thesis section 2.5, case 1 geometry). No routes are given: each aircraft
# flies its generated flight plan, one exit waypoint straight ahead on its initial heading,
# with the track held by its lateral navigation. Wind, actuator noise and weather are the
# default scenario's; there are no arrivals.
#
# Units: km, kt, ft, minutes, clock times, compass degrees (0 = north, clockwise);
# the simulator converts everything to SI and ENU at load.

name: thesis_conflicts
start_time: "20:00"
duration_min: 45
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
    - {time: "21:00", from_deg: 345, speed_kt: 13}
    - {time: "21:15", from_deg: 355, speed_kt: 14}
    - {time: "21:30", from_deg: 360, speed_kt: 15}
    - {time: "21:45", from_deg: 5, speed_kt: 16}
    - {time: "22:00", from_deg: 10, speed_kt: 16}

actuator_noise:
  turn_rate_std_rad_per_min: 0.26   # thesis sigma_a, read as a turn-rate standard deviation

en_route:
  # Pair 1: crossing at right angles at (-350, 0) km about 20:10.
  - {callsign: AAL101, type: A321, wake: LARGE, position_km: [-400, 0], altitude_ft: 33000, heading_deg: 90, speed_kt: 162}
  - {callsign: UAL202, type: B738, wake: LARGE, position_km: [-350, -50], altitude_ft: 33000, heading_deg: 0, speed_kt: 162}
  # Pair 2: nearly head-on, 1 km lateral offset, meeting about 20:12.
  - {callsign: DAL303, type: A320, wake: LARGE, position_km: [-300, 65], altitude_ft: 31000, heading_deg: 270, speed_kt: 162}
  - {callsign: JBU404, type: A320, wake: LARGE, position_km: [-420, 66], altitude_ft: 31000, heading_deg: 90, speed_kt: 162}
  # Pair 3: converging at 90 degrees, appearing at 20:20 and meeting about 20:30.
  - {callsign: SWA505, type: B737, wake: LARGE, position_km: [-450, -60], altitude_ft: 29000, heading_deg: 45, speed_kt: 162, spawn: "20:20"}
  - {callsign: AAL606, type: A319, wake: LARGE, position_km: [-380, -60], altitude_ft: 29000, heading_deg: 315, speed_kt: 162, spawn: "20:20"}
  # Traffic that stays separated.
  - {callsign: FDX707, type: B763, wake: HEAVY, position_km: [-650, 150], altitude_ft: 35000, heading_deg: 90, speed_kt: 250}
  - {callsign: UPS808, type: B752, wake: B757, position_km: [150, -150], altitude_ft: 37000, heading_deg: 270, speed_kt: 300}
  # The A320 whose route the storm cell drifts across (goal 400 km east of its start).
  - {callsign: AFR001, type: A320, wake: LARGE, position_km: [-650, -200], altitude_ft: 36000, heading_deg: 90, speed_kt: 450, mass_kg: 64000}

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

