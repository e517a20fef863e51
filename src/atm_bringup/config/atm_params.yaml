# Parameters of every node of the graph, keyed by node name.
simulator:
  ros__parameters:
    scenario: ""                 # empty = the embedded default scenario
    seed: 0
    physics_step: 1.0            # [s]
    publish_rate: 1.0            # aircraft states per sim second [Hz]
    real_time_factor: 60.0       # sim seconds per wall second; 0 = as fast as possible
    duration: 0.0                # [s]; 0 = the scenario's duration
    stop_at_end: true
    progress_period: 600.0       # sim seconds between progress lines
