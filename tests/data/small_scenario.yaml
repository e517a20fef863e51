# A small deterministic scenario for node integration tests: no stochastic wind,
# no actuator noise, two en-route aircraft and two arrivals on a three-node graph.
name: small
start_time: "10:00"
duration_min: 20
domain_km: [-500, 500, -500, 500]
wind:
  sigma_km_per_min: 0.0
  keyframes:
    - {time: "10:00", from_deg: 270, speed_kt: 10}
en_route:
  - {callsign: ENR1, type: A320, wake: LARGE, position_km: [0, 0], altitude_ft: 33000, heading_deg: 90, speed_kt: 300}
  - {callsign: ENR2, type: B738, wake: LARGE, position_km: [100, 100], altitude_ft: 35000, heading_deg: 180, speed_kt: 300}
weather:
  cells:
    - {id: 7, center_km: [50, 0], semi_axes_km: [10, 5], orientation_deg: 90, drift_kt: [0, 20],
       center_noise_km2_per_min: 1.0, rotation_bound_deg: 30, protected_radius_km: 5}
arrivals:
  entry_altitude_ft: 8000
  holding_time_min: 3
  default_runway: 09L
  graph:
    nodes_km: {e1: [-30, 0], m1: [-15, 0], r1: [0, 0]}
    runways: {r1: [09L, 09R]}
    entry_nodes: [e1]
    edges:
      - {from: e1, to: m1, speed_factor: 1.0}
      - {from: m1, to: r1, speed_factor: 1.0}
  aircraft:
    - {callsign: ARR1, wake: LARGE, type: A320, entry_node: e1, entry_time: "10:00:30"}
    - {callsign: ARR2, wake: LARGE, type: A320, entry_node: e1, entry_time: "10:00:30"}
