# Weather advice for every en-route aircraft whose route meets the weather.
std_msgs/Header header          # stamp = time of the aircraft states evaluated
uint32 forecast_id              # the forecast the advice is built from
WeatherAdvisory[] advisories
