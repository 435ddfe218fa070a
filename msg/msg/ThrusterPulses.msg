# RCS thrusters fired in one AACS control interval (real-time increment, RTI).
std_msgs/Header header           # stamp: start of the control interval (UTC, POSIX); frame_id "body"
uint64 seq                       # sequence number of this stream
float64 interval                 # s, length of the control interval (0.125 at 8 Hz)
uint8[] thruster_ids             # thruster ids fired (1..8, see config/cassini_propulsion.yaml rcs.thrusters)
float64[] on_time                # s, commanded pulse width of each fired thruster, same order
