# State of one aircraft as the surveillance picture sees it.
# Frame: the ENU frame named in the enclosing header (REP 103); SI units throughout.

# Wake-turbulence categories (thesis Table 5.1 rows and columns).
uint8 HEAVY = 0
uint8 B757 = 1
uint8 LARGE = 2
uint8 SMALL = 3

# Flight modes. The first three are the control modes of the switched A320 model
# (thesis section 2.5); the rest belong to arrivals flying the terminal-area graph
# (thesis section 5.2).
uint8 CONTROL_SPEED = 1      # speed is the active control, heading and altitude held
uint8 CONTROL_HEADING = 2    # heading (turn rate) is the active control
uint8 CONTROL_ALTITUDE = 3   # climbing or descending to a commanded altitude
uint8 HOLDING = 4            # flying holding patterns at a graph node
uint8 APPROACH = 5           # following an edge of the arrival graph
uint8 LANDED = 6             # reached its runway node; published once, then removed
uint8 LATERAL_NAVIGATION = 7 # en route, steering along its flight plan's route (track held)

string callsign
uint8 wake_category          # one of HEAVY, B757, LARGE, SMALL
string icao_type             # ICAO aircraft type designator, e.g. "A320"

geometry_msgs/Point position          # ENU position [m]; z is the altitude above the frame origin [m]
float64 true_airspeed                 # [m/s]
geometry_msgs/Vector3 ground_velocity # ENU ground velocity, airspeed plus wind [m/s]
float64 heading                       # [rad] ENU yaw: 0 = east, counter-clockwise positive, in (-pi, pi]
float64 turn_rate                     # commanded heading rate [rad/s], counter-clockwise positive
float64 flight_path_angle             # [rad], positive climbing
float64 mass                          # [kg]
uint8 flight_mode                     # one of the flight-mode constants above

# Arrivals on the terminal-area graph; empty strings for aircraft not on it.
string edge_from                      # node at the start of the current edge
string edge_to                        # node at the end of the current edge
float64 edge_progress                 # distance flown along the current edge [m]
string[] route                        # remaining route: arrivals' graph nodes (edge_to first, runway node
                                      # last); en-route aircraft's flight-plan waypoints (the next one first)
uint8 holds_remaining                 # holding patterns still to fly at the current node
string runway                         # assigned runway designator, e.g. "22L" ("" = not assigned)
float64 entry_time                    # sim time the aircraft entered the airspace [s]
