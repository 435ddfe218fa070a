# A run of the ground EKF's estimates, in stamp order: what the nodes that keep the whole
# history (reacquisition, delta_v) take of /attitude/estimate, several estimates per
# message (one DDS sample for a chunk instead of one per estimate). Each estimate is the
# AttitudeEstimate of the same seq; the convention is its: v_body = R(q) * v_J2000.
std_msgs/Header header           # stamp: the last estimate's time (UTC, POSIX); frame_id "body"
uint64 seq                       # seq of the chunk's first estimate (AttitudeEstimate.seq)
int64[] stamp_ns                 # N estimate times, UTC POSIX ns
float64[] attitude               # 4N: x, y, z, w per estimate, J2000 -> body
uint8[] mode                     # N: AttitudeEstimate.MODE_*
float64[] covariance             # 36N: each estimate's 6 x 6 [dtheta (rad), b (rad/s)] block, row-major
