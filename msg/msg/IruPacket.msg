# One downlink-style packet of N >= 1 consecutive IRU samples.
# Frame: spacecraft body (+X SRU boresight, +Y magnetometer boom, -Z HGA). SI units.
# Packets keep the graph fast: one message carries many 8 Hz samples.
std_msgs/Header header          # stamp: time of the last sample (UTC, POSIX); frame_id "body"
uint64 seq                       # packet sequence number of this stream, +1 per packet
uint8 unit_id                    # IRU unit: 1 = prime (IRU-A), 2 = backup (IRU-B)
float64 sample_interval          # s, nominal interval between samples (0.125 at 8 Hz)
int64[] stamp_ns                 # per sample: end of its interval, UTC POSIX nanoseconds
float64[] rate                   # per sample: measured body rate x,y,z (rad/s), 3N values
float64[] delta_angle            # per sample: quantized delta angle x,y,z over the interval (rad), 3N values
