# Fit of the gyro errors over one SID suspend (Burk 2017 eq. 4-8), from the reacquisition node.
uint8 METHOD_SCALE_FACTOR_DRIFT = 0    # MAP fit of 3 scale factors + 3 J2000 drift rates
uint8 METHOD_LINEAR_INTERPOLATION = 1  # quiescent suspend: linear in time (Burk Group C)
uint8 METHOD_JOINT = 2                 # joint fit over several suspends sharing scale factors

std_msgs/Header header           # stamp: time the fit was made (UTC, POSIX)
uint64 seq
string suspend_id
builtin_interfaces/Time suspend_start
builtin_interfaces/Time suspend_end
bool suspend_ended               # false: history flushed before reacquisition, no fit possible
uint8 method                     # one of METHOD_*
string source                    # history corrected: "onboard" (/aacs/attitude) or "ekf"
float64[3] scale_factors         # dimensionless fractions, body X Y Z (measured = (1 + eps) true)
float64[3] drift_rate_j2000      # rad/s, inertially fixed drift rate, J2000 X Y Z
float64[36] covariance           # posterior, row-major 6x6 over [eps_x eps_y eps_z w_x w_y w_z]
geometry_msgs/Vector3 reacq_error_body      # rad, theta_reacq used by the fit
geometry_msgs/Vector3 accum_error_end_body  # rad, modelled accumulated error at the end (eq. 8)
float64 fit_residual             # rad, |theta_accum_end - theta_reacq| (Burk "fit accuracy")
float64 random_walk_contribution # rad, |accum without drift| - |accum with drift| (Burk Table 3)
float64 total_rotation           # rad, integrated |omega| dt over the suspend
