# Deterministic wind as a bivariate polynomial in horizontal position, valid at one time.
# With u = (east - origin_east) / length_scale and v = (north - origin_north) / length_scale
# (see WindField), each component is sum_k c_k u^i_k v^j_k over the monomials of total
# degree <= degree in graded order: 1, u, v, u^2, u v, v^2, u^3, u^2 v, ...
# so (degree + 1)(degree + 2) / 2 coefficients per component.
builtin_interfaces/Time valid_time
uint8 degree
float64[] east_coefficients     # [m/s]
float64[] north_coefficients    # [m/s]
