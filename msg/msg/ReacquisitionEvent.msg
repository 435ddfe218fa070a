# Published by the EKF when stars return after a SID suspend.
# error_body is theta_reacq: the small rotation (body frame, rad) that takes the gyro-only
# attitude onto the first valid fix (Burk 2017, Table 1 "correction"):
#   R_fix = exp([theta x]) * R_gyro, i.e. q_fix = q(theta) (x) q_gyro (Hamilton product,
#   q(theta) = [sin(|theta|/2) theta/|theta|, cos(|theta|/2)], both J2000 -> body).
# theta then equals the gyro error accumulated over the suspend (measured - true, Burk
# eq. 4-8), so a positive scale-factor error on a positive rotation gives a positive theta.
std_msgs/Header header           # stamp: time of the reacquisition fix (UTC, POSIX)
uint64 seq                       # sequence number of this stream
string suspend_id                # e.g. "rev273" or "suspend-1"
builtin_interfaces/Time suspend_start   # first suspended SRU status
builtin_interfaces/Time suspend_end     # the reacquisition fix
float64 duration                 # s, suspend_end - suspend_start
geometry_msgs/Vector3 error_body # rad, body frame, theta_reacq
float64[9] covariance            # rad^2, body frame, row-major 3x3: gyro-only covariance plus fix covariance
geometry_msgs/Quaternion gyro_only_attitude   # J2000 -> body at the fix time, before the reset
geometry_msgs/Quaternion fix_attitude         # J2000 -> body, the reacquisition fix
