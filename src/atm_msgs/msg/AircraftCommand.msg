# An instruction to one aircraft. One command type per message; fields that the
# type does not use are ignored. The simulator rejects (and counts on /diagnostics)
# a command for an unknown callsign, with a non-finite value, or outside the
# flight envelope.

# TURN_RATE and HEADING are vectors: an en-route aircraft leaves its route until RESUME_NAV.
uint8 TURN_RATE = 1    # fly at turn_rate (e.g. 0, +a, -a of thesis Eq. 3.29) until the next command
uint8 HEADING = 2      # turn at the standard rate onto heading, then hold it
uint8 SPEED = 3        # true airspeed; at node (arrivals) or at once when node is empty
uint8 ALTITUDE = 4     # climb or descend to altitude at the envelope's vertical rate
uint8 HOLD = 5         # fly holds holding patterns at node (arrivals)
uint8 ROUTE = 6        # follow route (node names, runway node last) from the next node on
uint8 RUNWAY = 7       # land on runway (designator of the runway node's configuration)
uint8 RESUME_NAV = 8   # en route: end the vector, fly direct to the next waypoint of the flight plan

std_msgs/Header header
string callsign
uint8 command_type

float64 turn_rate       # [rad/s], counter-clockwise positive       (TURN_RATE)
float64 heading         # [rad] ENU yaw                               (HEADING)
float64 airspeed        # true airspeed [m/s]                         (SPEED)
float64 altitude        # [m]                                         (ALTITUDE)
uint8 holds             # number of holding patterns                  (HOLD)
string node             # graph node the command applies at           (SPEED, HOLD)
string[] route          # graph nodes, the runway node last           (ROUTE)
string runway           # runway designator, e.g. "31L"               (RUNWAY)
