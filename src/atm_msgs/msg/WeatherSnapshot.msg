# The weather cells valid at one time.
builtin_interfaces/Time valid_time
WeatherCell[] cells
