# The current plan of every aircraft the trajectory planner serves, one per callsign.
std_msgs/Header header          # stamp = time of the latest change; frame_id = ENU frame
TrajectoryPlan[] plans          # ordered by callsign; a failed re-plan keeps the last plan, stale
