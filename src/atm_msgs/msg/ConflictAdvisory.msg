# Advice to one aircraft (the ownship) about one intruder, from a reach-avoid policy table.
# The relative state is the intruder's position and heading in the ownship's frame
# (x ahead, y to the left), as in thesis Eq. 3.29.

# Maneuvers (for turn-rate tables the indices of the action set {0, +a, -a}; for the
# en-route probe tables the sense of the advised heading change).
uint8 STRAIGHT = 0
uint8 LEFT = 1
uint8 RIGHT = 2

# Alert levels.
uint8 CLEAR = 0                 # no action needed against this intruder
uint8 TRAFFIC_ADVISORY = 1      # the probability is above the traffic threshold: watch it
uint8 RESOLUTION_ADVISORY = 2   # the own navigation is unsafe: fly the advised heading change

# Status codes.
uint8 OK = 0
uint8 OUT_OF_DOMAIN = 1      # relative state outside the table's grid; no advice
uint8 INVALID_STATE = 2      # non-finite or inconsistent input; no advice
uint8 NO_TABLE = 3           # no valid table loaded
uint8 OUT_OF_TABLE_SPEEDS = 4   # an aircraft's speed lies outside every table; no advice

string ownship
string intruder
uint8 status
string status_message
float64 relative_x              # [m]
float64 relative_y              # [m]
float64 relative_heading        # [rad] in [0, 2 pi)
float64 collision_probability   # probability of losing separation within the horizon if the own ship keeps its navigation
uint8 maneuver                  # one of STRAIGHT, LEFT, RIGHT
float64 turn_rate               # [rad/s] of the recommended maneuver, counter-clockwise positive (turn-rate tables)
float64 heading_change          # [rad] advised change of the own heading, counter-clockwise positive (0 = none)
float64 horizon                 # [s] the probability refers to
string table_id                 # content hash of the table that produced it

uint8 alert_level                       # CLEAR, TRAFFIC_ADVISORY or RESOLUTION_ADVISORY
float64 time_to_closest_approach        # [s] predicted for both keeping their present velocities (negative: passed)
float64 distance_at_closest_approach    # [m] horizontal, same prediction

# The value of every action against this intruder, so that a display can show the safe and
# unsafe turns: action_heading_changes[k] [rad] (counter-clockwise positive, 0 = keep the
# heading) has collision probability action_values[k].
float64[] action_heading_changes
float64[] action_values
