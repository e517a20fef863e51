# A flight plan of a switched system: mode sequence, switch times and sampled states
# (thesis chapter 2). Modes use AircraftState's CONTROL_SPEED, CONTROL_HEADING, CONTROL_ALTITUDE.

# Status codes.
uint8 OK = 0
uint8 INFEASIBLE = 1          # no plan meets every constraint
uint8 SOLVER_FAILED = 2       # the optimiser stopped without a solution
uint8 INVALID_INPUT = 3       # ownship, wind or weather input unusable
uint8 PREEMPTED = 4           # a newer request replaced this one

std_msgs/Header header        # stamp = start of the plan; frame_id = ENU frame
string callsign
uint32 plan_id
uint32 forecast_id            # weather forecast the plan was made against (or, published again, found clear of)
geometry_msgs/Point goal      # ENU [m] the position the plan flies to; z NaN when the altitude is free
uint8 status
string status_message
bool stale                    # true when a newer input could not be planned for

uint8[] mode_sequence
float64[] switch_times        # [s] after header.stamp, one fewer than modes
float64 final_time            # [s] after header.stamp

# Samples of the planned trajectory.
float64[] sample_times        # [s] after header.stamp
geometry_msgs/Point[] positions   # ENU [m]
float64[] headings            # [rad]
float64[] airspeeds           # [m/s]
float64[] masses              # [kg]

float64 cost
float64 solve_time            # wall-clock time of the optimisation [s]
