# Parameters of the ground EKF node `ekf` (gnc_replay.nodes.ekf, core gnc_replay.core.mekf).
#
# ROS 2 params-file layout: also usable as `--ros-args --params-file config/ekf.yaml`.
# Every value names its source:
#   [Burk17]   T. A. Burk, "High Fidelity Reconstructed Attitude Estimation Using Cassini
#              Flight Telemetry", 2017 (shared/seeds/000_*), section / equation / table.
#   [Sensors]  config/cassini_sensors.yaml, the simulator's sensor model (itself sourced).
#   [Req]      a requirement of the project for this node (a behaviour or a default).
#   ASSUMPTION not in the seeds; the value is ours and says why.
# SI units: rad, s, rad/s. Body frame +X SRU boresight, +Y magnetometer boom, -Z HGA.

ekf:
  ros__parameters:
    # Runs on /clock from the player (bag time). Set false to run on wall time.
    use_sim_time: true

    # --- gyro noise model (Burk17 eq. 1-2) ---------------------------------------------
    # Angle random walk, rad/sqrt(s). [Sensors] iru.angle_random_walk_rad_rts (HRG class).
    arw: 2.4e-7
    # Rate (bias) random walk, rad/s^1.5. [Sensors] iru.rate_random_walk_rad_s15 is 1e-11;
    # ASSUMPTION: 1e-10 here so the bias estimate keeps tracking over a multi-week replay.
    rrw: 1.0e-10
    # Unmodelled scale-factor error (6-state filter), 1-sigma. [Burk17 sec. III] final
    # calibration [2.2e-3, -5.5e-2, 2.15e-2] % -> largest 5.5e-4; 6e-4 covers every axis.
    scale_factor_sigma: 6.0e-4
    # Unmodelled misalignment (6-state filter), rad, 1-sigma. [Burk17 sec. IV]: no
    # systematic X/Y accumulation over long Z rolls; ASSUMPTION 5e-5 (above [Sensors] 5-20 urad).
    misalignment_sigma: 5.0e-5
    # Unmodelled constant rate error, rad/s, 1-sigma: Burk's J2000 "random walk" rate
    # [Burk17 eq. 6-7; sec. V Group C 4.7e-8 - 6.9e-8 rad/s]; 7e-8 covers the largest.
    drift_sigma: 7.0e-8

    # --- calibration (15 states) ----------------------------------------------------------
    # "off", "on", or "auto" = follow gyro_calibration on /aacs/mode, as the flight team
    # switched the onboard filter by a single command [Burk17 sec. III].
    calibration: auto
    # Prior 1-sigma of the scale-factor states; ASSUMPTION 1e-3 (twice the largest error
    # [Burk17 sec. III]).
    initial_scale_factor_sigma: 1.0e-3
    # Prior 1-sigma of the misalignment states, rad; ASSUMPTION 1e-3 (uninformative).
    initial_misalignment_sigma: 1.0e-3
    # Random walk of the calibration states, 1/sqrt(s). ASSUMPTION 0: constants over a
    # calibration (Burk17 Fig. 2: stable for years).
    calibration_process_noise: 0.0

    # --- initialization -------------------------------------------------------------------
    # Initial rate-bias 1-sigma, rad/s. ASSUMPTION: 1e-6 (0.2 deg/h), well above the
    # [Sensors] bias of ~2e-7 rad/s. The attitude starts from the first fix with its sigma.
    initial_bias_sigma: 1.0e-6

    # --- SRU updates ----------------------------------------------------------------------
    # Chi-square gate (3 dof) probability; fixes beyond are rejected, counted and reported
    # (bad.fix_gated, exit 3) [Req; issue 21].
    # ASSUMPTION 0.99999 (d^2 = 25.9): one false rejection per 1e5 good fixes.
    gate_probability: 0.99999
    # After this many gated fixes in a row the attitude is re-initialized from the fix
    # (the filter, not the SRU, has diverged). ASSUMPTION: 20 (20 s at 1 Hz [Sensors]).
    max_consecutive_rejections: 20
    # Star misidentification (issue 21; src/gnc_replay/core/mekf/confirm.py): every valid
    # fix is gated on the filter's covariance plus the fix's plus W = (sf^2 + mis^2) |A|^2 I,
    # A the rotation per body axis since the last accepted fix (a suspend's hours of it).
    # Scale-factor 1-sigma the gate allows: [Burk17 sec. III] final calibration's largest
    # error 5.5e-4 (0.055 %) -> 1e-3, twice that (as initial_scale_factor_sigma). Rev 273's
    # genuine theta_reacq, 20.5 mrad after a ~76 rad roll (eps_z ~2.7e-4, [Burk17 sec. V]),
    # is then 0.3 sigma; a 10 deg (175 mrad) fix after Rev 283's suspend is 45 sigma.
    gate_scale_factor_sigma: 1.0e-3
    # Misalignment 1-sigma the gate allows, rad: ASSUMPTION 1e-4, five times the top of the
    # 5-20 urad [Sensors] leaves after the yearly calibrations (twice misalignment_sigma).
    gate_misalignment_sigma: 1.0e-4
    # A reacquisition (first valid fix after a suspend) is accepted only when this many of
    # the fixes after it agree with it [Burk17 sec. II, Table 1: a reacquisition is one
    # event followed by steady tracking]. ASSUMPTION 3 (3 s of 1 Hz fixes [Sensors]): a lone
    # misidentified fix is followed by SUSPENDED statuses or by fixes that disagree with it.
    confirm_fixes: 3
    # SRU error beyond a fix's own sigma (systematic, timing) that the gate (added to S) and
    # the confirmation (two fixes agree when their errors against the gyro-only attitude
    # pass the chi-square of gate_probability on their sigmas, the gyro noise between them
    # and this) allow, rad. ASSUMPTION 1e-4: 5x the [Sensors] 18 urad cross-boresight sigma,
    # 1/170 of a 1 deg misidentification; without it a 0.17 mrad fix of a synthetic roll
    # (test/core/mekf/test_mekf_confirm.py) fails the plain gate and would read as damage.
    fix_tolerance: 1.0e-4
    # The confirming fixes must come within this of the reacquisition, s (bag time); a
    # candidate is rejected after it. ASSUMPTION 60 s: 20x the 3 s that 3 fixes take at
    # 1 Hz [Sensors], room for dropped fixes; it is also the longest the estimates wait.
    confirm_window_s: 60.0
    # A gap in valid fixes this long counts as a suspend even without SID status messages,
    # s. ASSUMPTION: 300 s; [Burk17 sec. II] suspends last 1-5 h.
    suspend_gap_s: 300.0
    # Mode is gyro-only when no fix was accepted for this long, s. ASSUMPTION: 10 fix
    # periods at the [Sensors] 1 Hz.
    fix_timeout_s: 10.0

    # --- telemetered quaternions ----------------------------------------------------------
    # A fix whose quaternion is within this of unit norm is accepted, renormalised and
    # counted (/diagnostics quaternions_renormalised); beyond it, rejected as damage
    # (bad.fix_rejected). Telemetry quantises each component: a step s rounds a component
    # by <= s/2, so |q| moves by <= (s/2) * sum|q_i| <= s (sum|q_i| <= 2 for a unit q).
    # Cassini AACS telemetry (the reconstructed CK 13056_13057ra.bc, ../shared/data/cassini/
    # SOURCES.md): component steps 3.00e-5 - 3.10e-5, so | |q| - 1 | <= 3.1e-5; measured
    # max 2.80e-5 over its 57,032 records, 95 % of them beyond 1e-6 (the strict rule).
    # 3.2e-5 = that bound, rounded up. [Req: accept real telemetry, reject damage]
    # The delta_v and reacquisition nodes and `gnc-replay import` use the same value.
    quaternion_norm_tolerance: 3.2e-5
    # An IRU packet of more samples than this is rejected whole, with the reason [Req:
    # bound the packet, issue 21]. [Sensors] timing: 8 samples per packet at 8 Hz, one
    # packet per second. ASSUMPTION: 4096 = 512 s of 8 Hz samples in one packet, 512x the
    # simulator's packet and beyond any downlink frame, while a 2,000,000-sample packet
    # (112 MB of arrays, 69 h at 8 Hz) is refused before a node touches it.
    # The reacquisition node uses the same value.
    iru_max_samples_per_packet: 4096
    # An IRU packet whose consecutive sample stamps are closer than this, s, is rejected
    # whole. [Sensors] timing.iru_rate_hz: the IRU is sampled at the AACS control interval,
    # 8 Hz (0.125 s). ASSUMPTION: 1 ms = 1/125 of it (room for any IRU up to 1 kHz); stamps
    # 1 ns apart are not gyro samples. The reacquisition node uses the same value.
    iru_min_sample_spacing_s: 1.0e-3
    # Input reorder window, s of header-stamp time: the IRU, SRU and mode messages are held
    # until the newest stamp is this far past them and then handled in stamp order (the
    # player keeps rosbag2's receive-time order); a message older than one already handled
    # is dropped and counted (`late_input`, reported once per topic). 0 = off (receive
    # order). ASSUMPTION: 10 s, twice the 0-5 s receive-time jitter of a recorder measured
    # in issue 21, and ten times the 1 s SRU / 1 s IRU-packet spacing [Sensors]; the live
    # outputs (/attitude/estimate) lag the input by that much bag time. A recorder clock
    # stepping back by more than this loses the messages it puts behind: raise it to keep
    # them (docs/failures.md).
    reorder_window_s: 10.0

    # --- merge buffer and bad input -------------------------------------------------------
    # IRU samples wait this long (s, bag time) for fixes stamped before them [Req:
    # stamp-ordered merge]. It must cover the largest skew between the IRU and SRU streams
    # as they reach this node: under --max the player keeps up to max_in_flight (32 in
    # `gnc-replay run`) unacknowledged messages per topic, i.e. 32 s of 1 Hz packets and
    # fixes, so 40 s keeps the result independent of arrival order. Costs only latency.
    merge_latency_s: 40.0
    # Without a fix to apply (a suspend), IRU samples are propagated once this much data
    # time is pending, s: a batch goes through in one vectorized pass (same estimates to
    # rounding, tested), instead of one pass per 1-s packet. ASSUMPTION: 10 s, a quarter of
    # merge_latency_s, so it adds little latency (bench/bench_graph.py measures the gain).
    batch_s: 10.0
    # A fix stamped more than this ahead of the newest IRU sample is "future" and rejected,
    # s. Same skew bound as merge_latency_s (a valid fix may arrive before its IRU packet).
    max_fix_lead_s: 40.0
    # IRU samples whose rate (or delta angle / interval) exceeds this, rad/s, are dropped as
    # implausible and bridged. ASSUMPTION: 0.5 rad/s, far above Cassini's fastest turns
    # (3.9 mrad/s in RWA [Burk17 Table 1]; RCS a few times that).
    max_rate: 0.5
    # IRU gaps longer than this many samples are reported [Req: "longer than N"]; N =
    # [Sensors] timing.samples_per_packet.
    max_gap_samples: 8
    # IRU gaps longer than this are not bridged: the attitude is lost until the next fix,
    # s. ASSUMPTION: 60 s. Inside a SID suspend (no fix before the reacquisition could
    # restart it) a longer gap is propagated across instead, see gap_rate_sigma.
    max_bridge_s: 60.0
    # 1-sigma, rad/s, of the body rate's departure from the mean-rate bridge over an IRU gap
    # longer than max_bridge_s inside a SID suspend: the attitude 1-sigma grows by this
    # times the gap (a 300 s gap: 0.68 rad, i.e. unknown), so the suspend and its
    # reacquisition are kept and the reacquisition node decides by its own history
    # (docs/failures.md). [Burk17 Table 1 Group B]: 3.9 mrad/s, the highest slew rate of the
    # mission; a rate anywhere in +-3.9 mrad/s (uniform) has 1-sigma 3.9e-3 / sqrt(3).
    gap_rate_sigma: 2.25e-3
    # Stamps (or /clock) this far behind the newest are a time jump (bag loop, seek): the
    # filter resets and says so [Req], s. ASSUMPTION: 1 s.
    time_jump_s: 1.0

    # --- output ---------------------------------------------------------------------------
    # /attitude/estimate rate in bag time, Hz. ASSUMPTION: 1 Hz, the [Sensors] SRU rate.
    publish_rate_hz: 1.0
    # Estimates per /attitude/history message, the copy of /attitude/estimate that the
    # reacquisition and delta_v nodes take: one DDS sample per chunk instead of one per
    # estimate (each sample costs rclpy and DDS ~30-60 us a subscriber; 18k estimates in
    # Rev 273). A chunk goes out sooner before a reacquisition event, a checkpoint, the end
    # of the replay, or 0.1 s of wall time without a new estimate. MEASURED, not sourced:
    # 16 (16 s of bag time at most held back, far inside reacquisition's 300-s window).
    history_chunk: 16
    # /diagnostics period, s (node clock). ASSUMPTION: 1 s (ROS diagnostics convention).
    diagnostics_period_s: 1.0
    # --max flow control: acknowledge every N messages of each player topic to the player
    # (gnc_msgs/Ack on /player/ack, docs/player.md); 0 = no acks (plain replay).
    ack_every: 0

    # --- checkpoint (docs/failures.md) ----------------------------------------------------
    # Directory of this node's checkpoint; "" = none. `gnc-replay run --processes` sets
    # OUTDIR/<bag>/checkpoints/ekf; resumed on start only with checkpoint_resume.
    checkpoint_path: ""
    # Id of the run the checkpoints belong to (written into each); a checkpoint of another
    # run is never resumed. `run --processes` gives every node the run's id.
    checkpoint_run_id: ""
    # Resume from the checkpoint found at checkpoint_path on start (false: a checkpoint
    # there is removed, this node's own replace it). `run --processes` sets it for a restart.
    checkpoint_resume: false
    # Bag time between checkpoints, s. ASSUMPTION: 10 s, so that a restart's IRU gap stays
    # below max_bridge_s = 60 s and is bridged (the gyro-only attitude through a suspend
    # survives a kill). The gap is at most this period + reorder_window_s (input held for
    # ordering is not in the state saved) + the messages in flight under --max (33 packets
    # of 1 s: graph.settings.MAX_IN_FLIGHT + 1, [Sensors] timing) = 53 s; with 20 s it
    # reached 63 s (measured 51-58 s in test_faults' kills; test_config checks the sum).
    checkpoint_period_s: 10.0
