# The default scenario's storm encounter alone, for the closed-loop weather test: the A320
# AFR001 at FL360 heading east towards a goal 400 km away, a 42.2 x 14.4 km storm cell
# 100 km ahead drifting north across its route at 15 kt, with the default scenario's
# centre noise (1 km^2/min), rotation (+-30 deg) and stochastic wind. Only the storm and
# the noise differ between seeds.
name: storm_avoidance
start_time: "20:00"
duration_min: 16
frame_id: map
domain_km: [-700, 200, -350, 250]

wind:
  origin_km: [0, 0]
  length_scale_km: 100
  sigma_km_per_min: 0.73
  beta_per_km: 0.1
  sample_period_min: 0.1
  forecast_std_kt: 3
  keyframes:
    - {time: "20:00", from_deg: 250, speed_kt: 8}
    - {time: "20:15", from_deg: 270, speed_kt: 8}

actuator_noise:
  turn_rate_std_rad_per_min: 0.26

en_route:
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
      semi_axes_km: [21.1, 7.2]
      orientation_deg: 90
      drift_kt: [0, 15]
      center_noise_km2_per_min: 1.0
      rotation_bound_deg: 30
      protected_radius_km: 8
