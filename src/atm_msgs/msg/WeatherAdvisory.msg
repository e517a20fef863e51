# Weather advice for one en-route aircraft whose route meets a forecast cell within the
# look-ahead (thesis section 4.2, Theorem 4.1): how likely it is to reach the next
# waypoint beyond the weather while staying clear of every cell, and the heading that
# makes that most likely. ENU frame of the enclosing header; SI units, angles [rad] ENU yaw.

# Status values.
uint8 OK = 0
uint8 TABLE_PENDING = 1         # the table for this target is being built: no probability yet
uint8 OUT_OF_DOMAIN = 2         # the aircraft lies outside its table's grid
uint8 OUT_OF_TABLE_SPEEDS = 3   # no speed class covers the aircraft's true airspeed
uint8 TABLE_EXPIRED = 4         # the forecast the table was built from is older than its horizon

string callsign
uint8 status
string status_message

string target_waypoint          # the first waypoint of the route past the weather
geometry_msgs/Point target_position
float64 time_to_weather         # [s] flying the route at the present speed until the first cell is met
int32[] cell_ids                # forecast cells the route meets within the look-ahead

float64 heading                 # the aircraft's heading [rad]
float64 probability             # P(reach the target box, clear of the cells) from the aircraft's state,
                                # following the table's policy (NaN unless OK)
uint8 maneuver                  # the policy's action now: ConflictAdvisory STRAIGHT, LEFT or RIGHT
float64 recommended_heading     # the heading with the highest success probability at this position [rad]
float64 recommended_probability # that probability (NaN unless OK)

string table_id                 # forecast id and content hash of the table, shared by every
                                # aircraft with the same target and speed class
uint32 forecast_id
