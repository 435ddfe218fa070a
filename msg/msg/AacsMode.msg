# Attitude and articulation control subsystem (AACS) mode and maneuver phase.
uint8 CONTROL_RWA = 0            # reaction wheels
uint8 CONTROL_RCS = 1            # 1 N thrusters
uint8 CONTROL_MAIN_ENGINE = 2    # 445 N main engine burn

uint8 PHASE_NONE = 0             # no event in progress (cruise, science)
uint8 PHASE_DEADBAND_TIGHTENING = 1
uint8 PHASE_ROLL_TURN = 2        # roll wind turn
uint8 PHASE_YAW_TURN = 3         # yaw wind turn
uint8 PHASE_OFFSET_TURN = 4      # 0.9 deg main-engine misalignment offset turn
uint8 PHASE_BURN = 5
uint8 PHASE_OFFSET_UNWIND = 6
uint8 PHASE_YAW_UNWIND = 7
uint8 PHASE_ROLL_UNWIND = 8
uint8 PHASE_POST_BURN = 9        # deadband cycling and small firings after the burn
uint8 PHASE_WHEEL_SPIN_DOWN = 10
uint8 PHASE_WHEEL_BIAS = 11      # reaction-wheel bias (momentum management)
uint8 PHASE_SID_SUSPEND = 12     # star identification suspended

std_msgs/Header header           # stamp: time the mode took effect (UTC, POSIX)
uint64 seq                       # sequence number of this stream
uint8 control_mode               # one of CONTROL_*
uint8 phase                      # one of PHASE_*
string event_id                  # maneuver or event id, e.g. "OTM-100" (empty when none); /truth/dv carries the same id
geometry_msgs/Vector3 commanded_dv   # m/s, ICRF: commanded dV of the event (zero when none)
bool commanded_dv_valid          # commanded_dv is meaningful
bool gyro_calibration            # onboard gyro calibration (15-state filter) commanded
