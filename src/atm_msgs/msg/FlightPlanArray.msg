# Every flight plan known to the flight data processor, active or still to come.
std_msgs/Header header           # stamp = sim time the set was issued; frame_id = ENU frame ("map")
FlightPlan[] plans
