# Parameters of every node of the graph, keyed by node name.
simulator:
  ros__parameters:
    scenario: ""                 # empty = the embedded default scenario
    seed: 0
    physics_step: 1.0            # [s]
    publish_rate: 1.0            # aircraft states per sim second [Hz]
    real_time_factor: 30.0       # sim seconds per wall second; 0 = as fast as possible (a cold trajectory
                                 # plan of 2-3 s wall must finish before AFR001 reaches the storm)
    duration: 0.0                # [s]; 0 = the scenario's duration
    stop_at_end: true
    progress_period: 600.0       # sim seconds between progress lines

# reach_avoid: the conflict probe (5 nmi, 5 min look-ahead, jets 250-520 kt) with vectors
# and resumes; the thresholds are the node's defaults. tests/test_e2e_conflicts.py flies
# these thresholds closed loop with the simulator (on a probe at the thesis's 5 km radius).
reach_avoid:
  ros__parameters:
    use_sim_time: true           # the simulator owns /clock
    conflict_table: "~/.cache/atm_reach/probe.atmr"   # conflict-probe table, built there in the background if missing
    conflict_problem: probe      # the probe problem built when the table file is missing (probe, probe-thesis)
    game_table: ""               # thesis game table served to queries as table 'game' (empty = none)
    tick_period: 1.0             # [s of sim time] between pair evaluations
    pair_range: 200000.0         # [m] pairs closer than this horizontally are evaluated (two jets close
                                 # 160 km in the 5 min look-ahead)
    vertical_separation: 300.0   # [m] ... and closer than this vertically
    max_pairs: 4000              # most pairs evaluated per tick; above it the closest (pairs_dropped)
    alert_threshold: 0.15        # probability of the own navigation above which an aircraft is vectored
    resume_threshold: 0.002      # probability of the direct course to the next waypoint at or below
                                 # which a vector ends (RESUME_NAV); below alert_threshold: hysteresis
    resolution_target: 0.0005    # largest probability a chosen heading change may have against any intruder
    traffic_threshold: 0.001     # probability from which a pair is a traffic advisory
    min_hold: 60.0               # [s] shortest time a vector is held before resuming
    report_threshold: 0.001      # pairs advised on /conflict_advisories from this probability on
    auto_resolve: true           # send the vectors (HEADING) and resumes (RESUME_NAV) to the simulator
    frame_id: map                # ENU frame of the aircraft states (the scenario's frame_id)
    weather_rebuild: true        # rebuild the weather table on every forecast
    weather_box: [-660000.0, -460000.0, -250000.0, -150000.0]      # [m] east_min, east_max, north_min, north_max
    weather_target: [-493000.0, -467000.0, -213000.0, -187000.0]   # [m] the weather table's target box
    weather_speed: 118.333333    # [m/s] (7.1 km/min) aircraft speed of the weather table
    weather_shape: [201, 101, 40]   # weather table grid nodes (east, north, heading)
    weather_advice: true         # advise every en-route aircraft whose route meets a forecast cell
    weather_look_ahead: 1800.0   # [s] routes checked this far ahead
    weather_advice_period: 30.0  # [s of sim time] between advice rounds (and one per forecast)
    weather_grid_spacing: 3000.0 # [m] node spacing of the advice tables
    weather_builders: 1          # advice tables built at the same time (child processes; 2 = both cores)

trajectory_planner:
  ros__parameters:
    use_sim_time: true           # the simulator owns /clock
    callsign: AFR001             # the aircraft whose route is planned around the storm cells
    frame_id: map                # ENU frame of the inputs and the plans (the scenario's frame_id)
    goal: [-250000.0, -200000.0] # [m] ENU: 400 km east of AFR001's start (thesis section 2.5 geometry)
    auto_command: true           # fly the plan: heading and speed commands to the simulator
    auto_plan: false             # true: also plan every en-route aircraft whose route meets a cell
    workers: 2                   # planning processes (aircraft planned in parallel)
    replan_on_forecast: true     # re-check the plan on every forecast
    uncertainty_margin: 1.0      # standard deviations of a cell centre's forecast wander added when planning
    suboptimality_threshold: 1.0 # re-plan when theta under a new forecast is below minus this
    lead_time: 30.0              # [s] shortest lead of a plan's start over the ownship's last state
    off_plan_distance: 10000.0   # [m] re-plan when the ownship is farther from its plan
    command_period: 5.0          # [s of sim time] between guidance updates

runway_manager:
  ros__parameters:
    use_sim_time: true           # the simulator owns /clock
    terminal_area: ""            # scenario file whose arrivals section gives the graph and runways (its
                                 # traffic is not read: arrivals come from /flight_plans); empty = the default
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
    absent_timeout: 60.0         # [s of sim time] an arrival missing from /aircraft_states this long is gone
    auto_command: true           # send speeds, holds and runways to the simulator
