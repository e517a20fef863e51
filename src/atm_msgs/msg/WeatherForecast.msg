# A weather forecast (nominal cells at regular lead times) or the truth (one snapshot).
std_msgs/Header header          # stamp = issue time; frame_id = ENU frame
uint32 forecast_id              # increases with every issue
float64 step                    # spacing of the snapshots [s] (0 for a single snapshot)
WeatherSnapshot[] snapshots     # ordered by valid_time, the first at the issue time
