# Cassini IRU / SRU / timing parameters for the telemetry simulator (gnc_replay.sim).
#
# Sources:
#   [Burk17]  T. A. Burk, "High Fidelity Reconstructed Attitude Estimation Using Cassini
#             Flight Telemetry", 2017 (shared/seeds/000_*): eq. 1-8, Tables 1-5, sec. III-V.
#   [Roth08]  D. C. Roth et al., "Navigational Use of Cassini dV Telemetry", AIAA 2008
#             (shared/seeds/001_*).
#   [Req]     a requirement of the project for the simulator, where it fixes a default.
#   ASSUMPTION  not in the seeds; the value is ours and says why.
#
# SI units unless the key says otherwise. Body frame: +X SRU boresight, +Y magnetometer
# boom, -Z high-gain antenna [Burk17 sec. II]. A scenario may override any key of `iru`,
# `sru`, `onboard`, `timing` and `dynamics` under the same names.

timing:
  # [Req]: IRU sampled at the AACS control interval, default 8 Hz (125 ms).
  iru_rate_hz: 8.0
  # Samples per /iru/rates packet (8 -> one packet per second). ASSUMPTION (downlink-style
  # packets keep the graph fast; any N >= 1 is valid).
  samples_per_packet: 8
  # SRU fix rate. ASSUMPTION: 1 Hz (one fix, or one status message while suspended, per s).
  sru_rate_hz: 1.0
  # [Roth08 sec. III-A/B]: "telemetry is typically recorded at two-second intervals";
  # /aacs/attitude is written at this period.
  attitude_period_s: 2.0
  # /truth/rate decimation: one truth rate (the mean over the IRU interval ending at the
  # stamp) per this many IRU samples. 8 -> 1 Hz: the rate is also the difference of
  # consecutive /truth/attitude samples, which are at every IRU sample [Req]; every
  # message costs 16 uncompressed index bytes in MCAP, so this halves the truth's size.
  truth_rate_decimation: 8

iru:
  # [Burk17 eq. 1-2]: measured = (1 + eps) * true + misalignment * true + bias + noise.
  # Scale-factor errors in PERCENT as Burk's tables print them (-0.027 % -> -2.7e-4).
  # Default: the final prime-gyro calibration, Sept 2016 [Burk17 sec. III]:
  # [2.2E-3, -5.5E-2, 2.15E-2] %. Scenarios override with Tables 2, 4, 5.
  scale_factor_pct: [0.0022, -0.055, 0.0215]
  # Six misalignments th_xy th_xz th_yx th_yz th_zx th_zy (rad), off-diagonal of
  # [Burk17 eq. 2]. Burk's fit leaves them out ("misalignment errors are not included as
  # separate error sources", sec. IV) and so must the truth not: ASSUMPTION, residuals of
  # 5-20 urad after the yearly calibrations (Burk sec. III), chosen so they stay below what
  # long Z rolls would show ("no systematic error accumulation in X or Y", sec. IV).
  misalignment_rad: [1.2e-5, -8.0e-6, 1.5e-5, -1.0e-5, 6.0e-6, -1.4e-5]
  # Initial rate bias (rad/s, body). ASSUMPTION: ~0.02 deg/h class (HRG); the onboard
  # filter estimates it while star-aided [Burk17 sec. III], so only its random walk during a
  # suspend matters.
  bias_rad_s: [1.5e-7, -1.0e-7, 2.0e-7]
  # Bias rate random walk (rad/s^1.5): the bias drifts away from the frozen onboard
  # estimate during a suspend. ASSUMPTION: 1e-11 rad/s^1.5 (HRG class), giving ~10 urad per
  # axis over 5 h; not in Burk's fit model, on purpose.
  rate_random_walk_rad_s15: 1.0e-11
  # Angle random walk (rad/sqrt(s)). [Req] default ~2.4e-7 rad/sqrt(s), HRG class
  # (ASSUMPTION: no Cassini figure in the seeds): ~32 urad per axis over 5 h.
  angle_random_walk_rad_rts: 2.4e-7
  # Quantization of the ACCUMULATED angle (rad). [Burk17 sec. III]: "~0.25 urad
  # quantization". We use 2^-22 rad = 0.238 urad: within "~0.25 urad", and an exact binary
  # fraction, so the quantized delta angles (and rate = delta / 0.125 s) are short binary
  # numbers that the bag compression packs ~3x better. The remainder is carried, so the
  # quantization error never accumulates.
  quantum_rad: 2.384185791015625e-07
  # Inertially fixed drift rate (rad/s, J2000), Burk's "random walk" term [Burk17 eq. 6-7],
  # acting only inside SID suspends [Req]. Scenarios set it from Tables 2, 4, 5 (Group C:
  # 4.7e-8 - 6.9e-8 rad/s magnitude, sec. V). Default none.
  drift_j2000_rad_s: [0.0, 0.0, 0.0]
  unit_id: 1

sru:
  # [Req]: Cassini SRU ~53 urad 3-sigma cross-boresight -> 18 urad 1-sigma.
  cross_boresight_sigma_rad: 1.8e-5
  # Roll about the +X boresight. ASSUMPTION: 4x cross-boresight (72 urad 1-sigma), the
  # usual ratio for a ~15 deg field-of-view tracker ("several times larger" [Req]).
  roll_sigma_rad: 7.2e-5
  # Stars identified per valid fix, uniform in [min, max]. ASSUMPTION.
  stars_min: 4
  stars_max: 9
  unit_id: 1

onboard:
  # The onboard estimator that /aacs/attitude telemeters: gyro propagation with the
  # onboard bias estimate, corrected at each SRU fix by a constant-gain second-order loop
  # (a steady-state stand-in for the FSW extended Kalman-Bucy filter [Burk17 sec. III]);
  # gyro-only (no corrections, bias estimate frozen) through SID suspends.
  # ASSUMPTION: attitude time constant 60 s; bias time constant 6 h (a stable HRG bias
  # makes the FSW filter's bias gain small): bias-estimate noise ~2e-9 rad/s.
  attitude_time_constant_s: 60.0
  bias_time_constant_s: 21600.0
  # Initial estimate errors (1-sigma): attitude (rad, per axis) and bias (rad/s, per axis).
  # ASSUMPTION: a converged filter.
  initial_attitude_sigma_rad: 5.0e-6
  initial_bias_sigma_rad_s: 2.0e-10

dynamics:
  # ASSUMPTION (not in the seeds): late-mission principal inertia (kg m^2, body X Y Z) of
  # the ~2700 kg tour spacecraft (propellant mostly spent); off-diagonal terms neglected.
  inertia_kg_m2: [8000.0, 7500.0, 4500.0]
  # RWA slews: peak rate and acceleration. [Burk17 Table 1 Group B]: 3.9 mrad/s was "the
  # highest slew rate of the mission" in RWA. ASSUMPTION: 2 mrad/s and 2e-5 rad/s^2 for
  # ordinary turns.
  rwa_turn_rate_rad_s: 2.0e-3
  rwa_turn_accel_rad_s2: 2.0e-5
  # RCS slews: ASSUMPTION 1e-4 rad/s^2 (thrusters give ~10x the wheels' authority).
  rcs_turn_accel_rad_s2: 1.0e-4
  # Deadband limit cycling in RCS holds and spins (per body axis): deadband (rad) and
  # drift rate (rad/s) of the limit cycle; the turn-arounds are thruster pulses.
  # ASSUMPTION: 2 mrad deadband [Roth08 sec. III-B tight deadband], 5 urad/s drift.
  rcs_deadband_rad: [2.0e-3, 2.0e-3, 2.0e-3]
  rcs_limit_cycle_rate_rad_s: [5.0e-6, 5.0e-6, 5.0e-6]
  # RWA pointing jitter (rad, 1-sigma per axis) and its correlation time (s): first-order
  # Gauss-Markov on the truth attitude. ASSUMPTION: 2 urad, 30 s.
  rwa_jitter_sigma_rad: 2.0e-6
  rwa_jitter_tau_s: 30.0
  # After a reacquisition in RWA the controller nulls the reacquisition error [Burk17
  # sec. IV]; ASSUMPTION: over this many seconds (cosine ramp). In RCS the error is left
  # to the deadband [Burk17 sec. V].
  reacq_correction_s: 120.0
  reacq_correction_rcs_s: 600.0
