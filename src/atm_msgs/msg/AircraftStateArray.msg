# All aircraft in the simulated airspace at one instant.
std_msgs/Header header                # stamp = sim time of the snapshot; frame_id = ENU frame ("map")
AircraftState[] aircraft
