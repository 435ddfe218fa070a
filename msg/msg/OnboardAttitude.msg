# The spacecraft's own telemetered attitude estimate (what Burk corrected on the ground).
# Quaternion convention: v_body = R(q) * v_J2000 (SPICE C-matrix), see SruFix.msg.
uint8 MODE_STAR_AIDED = 0        # onboard filter receiving SRU fixes
uint8 MODE_GYRO_ONLY = 1         # SID suspended: IRU-only propagation
uint8 MODE_UNKNOWN = 2           # not telemetered (e.g. imported from a C-kernel: no mode in it)

std_msgs/Header header           # stamp: estimate time (UTC, POSIX); frame_id "body"
uint64 seq                       # sequence number of this stream
geometry_msgs/Quaternion attitude  # J2000 -> body
geometry_msgs/Vector3 rate       # rad/s, body: the filtered rate the onboard estimator used
uint8 mode                       # one of MODE_*
