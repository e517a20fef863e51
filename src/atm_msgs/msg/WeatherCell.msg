# A hazardous-weather cell as a stochastic ellipse (thesis Example 4.1, Eq. 4.2-4.3).
# A horizontal position x is inside the cell when (x - center)^T M (x - center) <= 1.
# The true centre moves as c(t + dt) = c(t) + center_drift dt + eta, eta ~ N(0, dt Q),
# and the true shape is R(theta) M R(theta)^T with theta ~ U[-rotation_bound, rotation_bound].
uint32 id
geometry_msgs/Point center              # ENU centre [m]; z = altitude of the cell's centre [m]
float64[4] shape_matrix                 # M, row-major 2x2, symmetric positive definite [1/m^2]
geometry_msgs/Vector3 center_drift      # b, centre velocity [m/s] (z unused)
float64[4] center_diffusion             # Q, row-major 2x2 covariance rate of the centre [m^2/s]
float64 rotation_bound                  # a [rad]
float64 protected_radius                # radius added around the ellipse (Minkowski sum) [m]
float64 vertical_semi_axis              # [m]; 0 = the cell spans every altitude
