# A chunk of the back-corrected attitude history of one SID suspend, with 1-sigma.
# Quaternion convention: v_body = R(q) * v_J2000, see SruFix.msg.
std_msgs/Header header           # stamp: time of the last sample in the chunk (UTC, POSIX)
uint64 seq
string suspend_id
uint32 chunk_index               # 0, 1, ... within the suspend
bool final_chunk                 # last chunk of this suspend
int64[] stamp_ns                 # UTC POSIX nanoseconds, N values
float64[] attitude               # x, y, z, w per sample, 4N values, J2000 -> body
float64[] sigma                  # rad, 1-sigma per body axis, 3N values
