# Advice to one aircraft (the ownship) about one intruder, from a reach-avoid policy table.
# The relative state is the intruder's position and heading in the ownship's frame
# (x ahead, y to the left), as in thesis Eq. 3.29.

# Maneuvers (indices of the action set {0, +a, -a}).
uint8 STRAIGHT = 0
uint8 LEFT = 1
uint8 RIGHT = 2

# Status codes.
uint8 OK = 0
uint8 OUT_OF_DOMAIN = 1      # relative state outside the table's grid; no advice
uint8 INVALID_STATE = 2      # non-finite or inconsistent input; no advice
uint8 NO_TABLE = 3           # no valid table loaded

string ownship
string intruder
uint8 status
string status_message
float64 relative_x              # [m]
float64 relative_y              # [m]
float64 relative_heading        # [rad] in [0, 2 pi)
float64 collision_probability   # worst-case probability of losing separation within the horizon
uint8 maneuver                  # one of STRAIGHT, LEFT, RIGHT
float64 turn_rate               # [rad/s] of the recommended maneuver, counter-clockwise positive
float64 horizon                 # [s] the probability refers to
string table_id                 # content hash of the table that produced it
