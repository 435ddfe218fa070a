# One component of a dV event (a maneuver phase, Goodson Fig. 4 / Roth sec. III).
uint8 SOURCE_RCS = 0             # Roth eq. 1 (thruster pulses)
uint8 SOURCE_MAIN_ENGINE = 1     # Roth eq. 2 (accelerometer)

string name                      # e.g. "burn", "yaw_turn", "post_burn", "deadband_tightening"
uint8 source                     # one of SOURCE_*
builtin_interfaces/Time start
builtin_interfaces/Time end
geometry_msgs/Vector3 dv_icrf    # m/s, ICRF (= J2000 to ~20 mas)
float64 magnitude                # m/s
