# Main-engine accelerometer output for one control interval (Roth et al. 2008, eq. 2):
#   dV_i = (k_sf * delta_v_dn - k_bias * interval) / (z_pre_aim + delta_z) * u_i
std_msgs/Header header           # stamp: end of the control interval (UTC, POSIX); frame_id "body"
uint64 seq                       # sequence number of this stream
float64 interval                 # s, time since the last accelerometer reading (dt_i)
int64 delta_v_dn                 # accelerometer data numbers (DN) accumulated in the interval
float64[2] gimbal_angle          # rad, main-engine gimbal angles about body X and Y (EGE)
geometry_msgs/Vector3 thrust_direction  # unit vector, body: the thrust direction u_i as flight software knows it
float64 z_pre_aim                # projection of the pre-aim ME thrust unit vector on the accelerometer axis (~cos 6 deg)
float64 delta_z                  # projection of the gimbal angle about the pre-aim vector on the accelerometer axis
bool engine_on                   # main engine firing in this interval
