# Runway configuration plan and arrival schedule.

# Status codes.
uint8 OK = 0
uint8 NO_FEASIBLE_CONFIGURATION = 1   # no configuration meets the wind criterion (Eq. 5.2)
uint8 INFEASIBLE_ARRIVALS = 2         # an aircraft cannot meet its time window
uint8 SOLVER_FAILED = 3
uint8 INVALID_INPUT = 4
uint8 FEASIBLE = 5                    # the best schedule found within the solver's time limit, not proven optimal

std_msgs/Header header                # stamp = time the schedule was computed
uint32 schedule_id
uint8 status
string status_message
bool stale                            # true when the latest inputs could not be scheduled

string[] current_configuration        # runways in use, e.g. ["22L", "22R"]
string[] next_configuration           # empty when no switch is planned
builtin_interfaces/Time switch_time
builtin_interfaces/Time switch_window_start
builtin_interfaces/Time switch_window_end

ScheduledArrival[] arrivals
float64 total_delay                   # [s]
uint32 total_holds
float64 cost                          # delays [s] plus holding penalty
float64 cost_bound                    # [s] lower bound on the cost proven by the solver (= cost when optimal)
float64 optimality_gap                # (cost - cost_bound) / cost; 0 when proven optimal

# The switch-time sweep of the solve that chose switch_time (Problem 5.8 per candidate): every candidate
# switch time of the window's grid and the cost J(t_s) of the best schedule with that switch
# (+inf when infeasible). Empty when no switch is planned.
builtin_interfaces/Time[] candidate_switch_times
float64[] candidate_costs
float64 solve_time                    # [s] wall clock
