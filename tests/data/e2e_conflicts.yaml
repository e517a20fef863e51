# The thesis's three en-route conflict geometries at its 162 kt (5 km/min), short: each
# pair starts 4 minutes (20 km per aircraft) before it would meet, so that a run takes 9
# minutes of sim time with time after the encounters for the vectored aircraft to resume
# their routes. No routes are given: each aircraft flies its generated flight plan (one
# exit waypoint straight ahead), its track held by the simulator's lateral navigation
# against the stochastic wind and the turn-rate noise. Three copies of the three pairs,
# 120 km apart (the stochastic wind's correlation exp(-beta d) is e^-12 between copies):
# one seeded run flies nine independent encounters.
#
#   AAL1x / UAL2x  FL330  crossing at right angles at (-350, y) km, about 20:04
#   DAL3x / JBU4x  FL310  nearly head-on, 1 km lateral offset, at (-360, y + 65) km, 20:04
#   SWA5x / AAL6x  FL290  converging at 90 degrees at (-415, y - 25) km, about 20:04
#
# with y = 0, 120 and 240 km for the copies A, B, C. Wind and noise are the thesis's; no
# weather, no arrivals.
name: e2e-conflicts
start_time: "20:00"
duration_min: 9
frame_id: map
domain_km: [-700, 200, -350, 450]

envelope:
  speed_kt: [100, 520]
  max_turn_rate_deg_s: 3.0
  standard_turn_rate_deg_s: 1.5

wind:
  origin_km: [0, 0]
  length_scale_km: 100
  sigma_km_per_min: 0.73
  beta_per_km: 0.1
  sample_period_min: 0.1
  forecast_std_kt: 3
  keyframes:
    - {time: "20:00", from_deg: 250, speed_kt: 8}

actuator_noise:
  turn_rate_std_rad_per_min: 0.26

en_route:
  - {callsign: AAL1A, type: A321, wake: LARGE, position_km: [-370, 0], altitude_ft: 33000, heading_deg: 90, speed_kt: 162}
  - {callsign: UAL2A, type: B738, wake: LARGE, position_km: [-350, -20], altitude_ft: 33000, heading_deg: 0, speed_kt: 162}
  - {callsign: DAL3A, type: A320, wake: LARGE, position_km: [-340, 65], altitude_ft: 31000, heading_deg: 270, speed_kt: 162}
  - {callsign: JBU4A, type: A320, wake: LARGE, position_km: [-380, 66], altitude_ft: 31000, heading_deg: 90, speed_kt: 162}
  - {callsign: SWA5A, type: B737, wake: LARGE, position_km: [-429.14, -39.14], altitude_ft: 29000, heading_deg: 45, speed_kt: 162}
  - {callsign: AAL6A, type: A319, wake: LARGE, position_km: [-400.86, -39.14], altitude_ft: 29000, heading_deg: 315, speed_kt: 162}

  - {callsign: AAL1B, type: A321, wake: LARGE, position_km: [-370, 120], altitude_ft: 33000, heading_deg: 90, speed_kt: 162}
  - {callsign: UAL2B, type: B738, wake: LARGE, position_km: [-350, 100], altitude_ft: 33000, heading_deg: 0, speed_kt: 162}
  - {callsign: DAL3B, type: A320, wake: LARGE, position_km: [-340, 185], altitude_ft: 31000, heading_deg: 270, speed_kt: 162}
  - {callsign: JBU4B, type: A320, wake: LARGE, position_km: [-380, 186], altitude_ft: 31000, heading_deg: 90, speed_kt: 162}
  - {callsign: SWA5B, type: B737, wake: LARGE, position_km: [-429.14, 80.86], altitude_ft: 29000, heading_deg: 45, speed_kt: 162}
  - {callsign: AAL6B, type: A319, wake: LARGE, position_km: [-400.86, 80.86], altitude_ft: 29000, heading_deg: 315, speed_kt: 162}

  - {callsign: AAL1C, type: A321, wake: LARGE, position_km: [-370, 240], altitude_ft: 33000, heading_deg: 90, speed_kt: 162}
  - {callsign: UAL2C, type: B738, wake: LARGE, position_km: [-350, 220], altitude_ft: 33000, heading_deg: 0, speed_kt: 162}
  - {callsign: DAL3C, type: A320, wake: LARGE, position_km: [-340, 305], altitude_ft: 31000, heading_deg: 270, speed_kt: 162}
  - {callsign: JBU4C, type: A320, wake: LARGE, position_km: [-380, 306], altitude_ft: 31000, heading_deg: 90, speed_kt: 162}
  - {callsign: SWA5C, type: B737, wake: LARGE, position_km: [-429.14, 200.86], altitude_ft: 29000, heading_deg: 45, speed_kt: 162}
  - {callsign: AAL6C, type: A319, wake: LARGE, position_km: [-400.86, 200.86], altitude_ft: 29000, heading_deg: 315, speed_kt: 162}
