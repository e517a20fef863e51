# One aircraft's part of a runway schedule (thesis chapter 5, Problems 5.7-5.8).
string callsign
uint8 wake_category           # AircraftState HEAVY, B757, LARGE, SMALL
string runway                 # e.g. "31L"
string[] route                # nodes from the entry fix to the runway node
uint8[] holds                 # holding patterns at each node of route (last entry 0)
float64[] edge_speeds         # speed on each edge of route [m/s]
builtin_interfaces/Time landing_time
builtin_interfaces/Time nominal_landing_time
float64 delay                 # landing_time - nominal_landing_time [s]
bool frozen                   # inside the freeze horizon: no longer re-planned
