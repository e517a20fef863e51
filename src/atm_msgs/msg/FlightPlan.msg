# The flight plan of one aircraft, as a flight data processor holds it.
# Frame: the ENU frame named in the enclosing FlightPlanArray header; SI units throughout.

# Kinds of flight.
uint8 EN_ROUTE = 0    # flies its route of waypoints (lateral navigation), then leaves the airspace
uint8 ARRIVAL = 1     # enters the terminal-area graph at its entry fix and lands at a runway node

string callsign
string icao_type                 # ICAO aircraft type designator, e.g. "A320"
uint8 wake_category              # AircraftState HEAVY, B757, LARGE or SMALL
uint8 kind                       # EN_ROUTE or ARRIVAL

Waypoint[] route                 # in flying order; for arrivals the graph nodes, entry fix first, runway node last
float64 requested_altitude       # [m]
float64 requested_speed          # true airspeed [m/s]

# Arrivals (empty strings and 0 for en-route flights).
string entry_fix                 # graph node where the aircraft enters the terminal area
float64 expected_entry_time      # sim time it is expected at the entry fix [s]
string destination_node          # runway node of the graph it lands at (the last route node)
string runway                    # runway designator at that node, e.g. "22L" ("" = not assigned)
