# A dV event: a maneuver, a reaction-wheel bias or other RCS activity (Roth et al. 2008).
uint8 KIND_MAIN_ENGINE_MANEUVER = 0
uint8 KIND_RCS_MANEUVER = 1
uint8 KIND_WHEEL_BIAS = 2
uint8 KIND_OTHER_RCS = 3

std_msgs/Header header           # stamp: end of the event (UTC, POSIX)
uint64 seq
string event_id                  # the id of /aacs/mode (and /truth/dv)
uint8 kind                       # one of KIND_*
builtin_interfaces/Time start
builtin_interfaces/Time end
geometry_msgs/Vector3 dv_icrf    # m/s, ICRF, sum of the components (misalignment-corrected)
float64 magnitude                # m/s
float64 ra_deg                   # right ascension, [0, 360)
float64 dec_deg                  # declination, [-90, 90]
float64[9] covariance_icrf       # (m/s)^2, row-major 3x3
DeltaVComponent[] components
string source                    # e.g. "telemetry" or "telemetry+apriori"
bool flagged                     # input to this event was damaged or rejected
string flag_reason
