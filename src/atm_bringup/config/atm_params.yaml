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

runway_manager:
  ros__parameters:
    use_sim_time: true           # the simulator owns /clock
    scenario: ""                 # the simulator's scenario (its flight plans); empty = the embedded default
    seed: 0                      # the simulator's seed (same generated traffic)
    initial_configuration: ""    # e.g. "22L,22R"; empty = the runway node of the default runway
    candidate_configurations: "" # e.g. "31L,31R;4L,4R"; empty = every other runway node
    replan_period: 60.0          # [s of sim time] between periodic re-solves
    freeze_horizon: 180.0        # [s] decisions due within this stay fixed
    planning_horizon: 7200.0     # [s] arrivals entering within this are planned
    solver: exact                # exact | milp
    runway_assignment: optimal   # optimal (within the runway node) | earliest
    milp_time_limit: 10.0        # [s] per landing problem (solver milp)
    feasibility_level: 0.5       # lambda_w of Eq. 5.2
    switch_window_half_width: 1800.0   # delta_w [s]
    max_crosswind: 10.289        # [m/s] (20 kt)
    max_tailwind: 4.1156         # [m/s] (8 kt)
    speed_tolerance: 0.12        # speeds within nominal times (1 -/+ this)
    max_holds: 2                 # H
    merge_spacing: 120.0         # [s], Problem 5.7
    hold_penalty: 600.0          # w [s of delay per holding pattern]
    auto_command: true           # send speeds, holds and runways to the simulator
