# One stellar reference unit (star tracker) output.
# Attitude convention of the whole project: q = (x, y, z, w), Hamilton, is the attitude
# matrix R(q) with v_body = R(q) * v_J2000 (the SPICE C-matrix; the conjugate of REP-103's
# "orientation of body in world"). Example: body turned +90 deg about J2000 Z has
# q = (0, 0, -0.7071, 0.7071), and R(q) maps J2000 x to body (0, -1, 0).
uint8 STATE_TRACKING = 0         # stars identified, fixes valid
uint8 STATE_SID_SUSPENDED = 1    # star identification suspended (bright body): status only
uint8 STATE_REACQUIRED = 2       # first valid fix after a suspend (the reacquisition fix)

std_msgs/Header header           # stamp: fix time (UTC, POSIX); frame_id "body"
uint64 seq                       # sequence number of this stream, +1 per message
uint8 unit_id                    # SRU unit: 1 = prime (SRU-A), 2 = backup (SRU-B)
uint8 sid_state                  # one of STATE_*
bool valid                       # false during a suspend: attitude and sigma are then meaningless
geometry_msgs/Quaternion attitude  # J2000 -> body, convention above
float64[3] sigma                 # rad, 1-sigma per body axis: [0] roll about +X boresight, [1],[2] cross-boresight
uint16 stars_identified          # stars used in this fix (0 when suspended)
