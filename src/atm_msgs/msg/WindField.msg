# Wind over the simulated airspace: a deterministic polynomial part, now and forecast,
# plus the stochastic part of the spatially correlated model (thesis Eq. 3.30).
std_msgs/Header header            # stamp = sim time; frame_id = ENU frame

# Polynomial domain and normalisation.
float64 origin_east               # [m]
float64 origin_north              # [m]
float64 length_scale              # [m], positions are divided by this before the monomials
float64 east_min                  # domain of validity [m]
float64 east_max
float64 north_min
float64 north_max

# Deterministic part: forecast[0] is valid at header.stamp, later entries at their valid_time.
WindPolynomial[] forecast
float64 forecast_std              # standard deviation of the forecast error of each component [m/s]

# Stochastic part: a zero-mean Gaussian velocity field with standard deviation sigma per
# component and correlation exp(-beta * distance) between two positions, drawn afresh every
# sample_period and held in between. Over one period dt the relative displacement of two
# aircraft then has covariance 2 (dt sigma)^2 (1 - exp(-beta d)) I (Eq. 3.30).
float64 sigma                     # [m/s]
float64 beta                      # [1/m]
float64 sample_period             # [s]
