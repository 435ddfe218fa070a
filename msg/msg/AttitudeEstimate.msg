# Ground EKF attitude estimate. Quaternion convention: v_body = R(q) * v_J2000, see SruFix.msg.
# Error state (body frame, small angles then gyro terms), covariance row-major n x n:
#   n = 6:  [dtheta_x, dtheta_y, dtheta_z (rad), b_x, b_y, b_z (rad/s)]
#   n = 15: as above, then scale factors eps_x, eps_y, eps_z and misalignments
#           th_xy, th_xz, th_yx, th_yz, th_zx, th_zy (dimensionless, Burk eq. 2)
uint8 MODE_STAR_AIDED = 0
uint8 MODE_GYRO_ONLY = 1

std_msgs/Header header           # stamp: estimate time (UTC, POSIX); frame_id "body"
uint64 seq                       # sequence number of this stream
geometry_msgs/Quaternion attitude  # J2000 -> body
geometry_msgs/Vector3 rate       # rad/s, body, bias- (and scale-) corrected
geometry_msgs/Vector3 gyro_bias  # rad/s, body
float64[3] scale_factor          # dimensionless fractions (1e-4 = 0.01 %); zero when not estimated
float64[6] misalignment          # rad, th_xy th_xz th_yx th_yz th_zx th_zy; zero when not estimated
uint8 n_states                   # 6 or 15
float64[] covariance             # n_states x n_states, row-major
uint8 mode                       # one of MODE_*
float64 time_since_fix           # s since the last accepted SRU fix
