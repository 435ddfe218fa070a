# State of the player, published latched (transient local) on every change and at 1 Hz.
uint8 STATE_PLAYING = 0
uint8 STATE_PAUSED = 1
uint8 STATE_STOPPED = 2
uint8 STATE_FINISHED = 3

std_msgs/Header header           # stamp: wall-clock time of this state
uint8 state                      # one of STATE_*
float64 rate                     # playback rate (1.0 = real time; 0 = as fast as possible)
builtin_interfaces/Time position # bag time of the last message sent (UTC, POSIX)
builtin_interfaces/Time start    # bag time of the first message of the selection
builtin_interfaces/Time end      # bag time of the last message of the selection
uint64 messages_sent
uint64 messages_total
string bag                       # bag path(s) being played
