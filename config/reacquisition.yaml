# Parameters of the reacquisition node `reacquisition` (gnc_replay.nodes.reacquisition,
# core gnc_replay.core.reacq, products gnc_replay.io.ck).
#
# ROS 2 params-file layout: also usable as `--ros-args --params-file config/reacquisition.yaml`.
# Every value names its source:
#   [Burk17]   T. A. Burk, "High Fidelity Reconstructed Attitude Estimation Using Cassini
#              Flight Telemetry", 2017 (shared/seeds/000_*), section / equation / table.
#   [Sensors]  config/cassini_sensors.yaml, the simulator's sensor model (itself sourced).
#   [Req]      a requirement of the project for this node (a behaviour or a default).
#   ASSUMPTION not in the seeds; the value is ours and says why.
# SI units: rad, s, rad/s; scale factors as FRACTIONS (1e-4 = 0.01 %), measured =
# (1 + eps) * true [Burk17 eq. 2]. Body frame +X SRU boresight, +Y boom, -Z HGA.

reacquisition:
  ros__parameters:
    # Runs on /clock from the player (bag time).
    use_sim_time: true

    # --- which history is corrected -----------------------------------------------------
    # "onboard": /aacs/attitude, the telemetered gyro-only attitude Burk corrected
    # [Burk17 sec. IV]; "ekf": the ground EKF's gyro-only /attitude/estimate. [Req]
    source: onboard

    # --- priors of the MAP fit (Burk17 eq. 4-8) -------------------------------------------
    # Scale-factor prior mean, body X Y Z = [-0.003, 0.026, -0.03] % [Burk17 Tables 2, 4, 5]:
    # Y 0.026 % and Z -0.03 % in nearly every fit; X -0.003 % in 7 of the 10 fits.
    # Sign: these are the FIT values' signs (decoded as in gnc_replay.sim.grand_finale). The
    # 2016 calibration [Burk17 sec. III, Z +0.0215 %] is NOT used here: the seed does not say
    # how its sign relates to the fits' (Group B's +19.8 mrad on a roll of either sign), so
    # it is not mixed in silently.
    scale_factor_mean: [-3.0e-5, 2.6e-4, -3.0e-4]
    # Scale-factor prior 1-sigma. X: 0.02 % covers Burk's spread -0.0356 ... -0.003 %
    # (-0.0356 % is 1.6 sigma from the mean) [Burk17 Tables 2, 4, 5]. Y, Z: 0.005 %
    # ASSUMPTION, covering the fits' 0.026-0.027 / -0.027 ... -0.03 % and Group B's
    # eps_z = theta_reacq / theta_slew = 0.027-0.028 % [Burk17 sec. V] with room.
    scale_factor_sigma: [2.0e-4, 5.0e-5, 5.0e-5]
    # Drift-rate prior 1-sigma per J2000 component, rad/s, mean 0. [Burk17 sec. V]: quiescent
    # drift magnitudes 4.7e-8 - 6.9e-8 rad/s; an isotropic prior with per-component sigma s
    # has an RMS magnitude sqrt(3) s, so s = 6.9e-8 / sqrt(3) = 4.0e-8 puts the top of that
    # range at 1 sigma (the RMS of the 30 components of Tables 2, 4, 5 is 3.9e-8). The former
    # 5e-8 implied an RMS magnitude of 8.7e-8, above every sec. V value.
    drift_sigma: [4.0e-8, 4.0e-8, 4.0e-8]
    # Misalignment prior 1-sigma, rad; 0 = not in the model, as [Burk17 sec. IV eq. 6]
    # ("misalignment errors are not included as separate error sources"). [Sensors]: 5-20 urad
    # left by the yearly calibrations; 1.3e-5 is the RMS of a magnitude uniform in 5-20 urad.
    # They matter in the band: a long roll about Z turns theta_xz, theta_yz into an error
    # circling in J2000 (~18 urad RMS over Rev 273) that no end vector can see.
    misalignment_sigma: 1.3e-5
    # Angle random walk, rad/sqrt(s): the ARW bridge sigma^2 t (T - t) / T of the band.
    # [Sensors] iru.angle_random_walk_rad_rts (HRG class, [Req] ~2.4e-7).
    angle_random_walk: 2.4e-7
    # Rate random walk, rad/s^1.5: the bias wanders off the estimate frozen at the suspend
    # start (~14 urad per axis over 5 h). [Sensors] iru.rate_random_walk_rad_s15 (HRG class).
    rate_random_walk: 1.0e-11
    # Error of the onboard rate-bias estimate frozen at the suspend start, 1-sigma per body
    # axis, rad/s (body-fixed: its J2000 effect follows the rotation). [Sensors] onboard: the
    # constant-gain loop (attitude 60 s, bias 6 h) started at 2e-10 rad/s and run over the
    # 300-420 s of 1 Hz fixes (18/72 urad) before the suspends gives 3.9e-10 - 5.2e-10
    # (`bench/reacq_accuracy.py --priors`); in steady state, after hours of star-aided data,
    # it would be 1.6e-9 (the rate random walk outruns the 6 h bias gain): use that for
    # real telemetry.
    bias_error_sigma: 5.0e-10
    # The corrected history's own attitude error at the suspend start, 1-sigma per body axis
    # X Y Z, rad (0 = the correction is identity there, as [Burk17 eq. 3]). [Sensors] onboard:
    # the same loop's steady state, 6.7 urad about the +X SRU boresight (roll, 72 urad fixes)
    # and 2.1 urad cross-boresight (18 urad fixes) (`bench/reacq_accuracy.py --priors`).
    start_attitude_sigma: [6.7e-6, 2.1e-6, 2.1e-6]
    # The two priors above are the ONBOARD loop's. Correcting the EKF's own history (source
    # "ekf", or the fallback of a suspend the onboard history does not cover), both are
    # taken instead from the EKF's covariance [dtheta, db] (with its cross-terms) at the
    # suspend's first sample, as /attitude/estimate carries it: the history's own filter
    # knows its start error and bias error [Req, issue 23 item 5: on a Basilisk run the EKF's
    # bias was off by ~2e-8 rad/s with an honest sigma of that size, its roll start error
    # 15.5 urad; with the onboard priors X/Y coverage fell to 0.42].
    # A body-fixed step of the rate bias at an unknown time during a suspend, 1-sigma per
    # body axis, rad/s (0 = none). A step s at a time uniform over the suspend has the bias
    # covariance of a rate random walk of intensity sigma^2 / T, so it enters the fit and
    # band as that walk (exact second moments; test/core/reacq/test_reacq_history_priors.py
    # checks 1-sigma coverage 0.68 +- 0.05 with it). ASSUMPTION 0: [Sensors] models no bias
    # step and [Burk17] Tables 2-5 fit every suspend without one; for an IRU that may step,
    # set it to the step size expected (e.g. 3.9e-8, the step of the Basilisk run in issue
    # 23, which left the band's coverage at 0.49-0.70 without it).
    bias_step_sigma: 0.0

    # --- gaps (docs/failures.md) ----------------------------------------------------------
    # A hole in the history being corrected longer than this, s, splits the suspend into
    # pieces (each flagged: prior-only before the hole, fitted to theta_reacq after it with
    # its start prior widened to the earlier piece's end 1-sigma); a shorter one is bridged
    # (the model takes the rotation across it as one step) and flagged. Holes in the IRU
    # stream alone are always bridged: the onboard history had its gyro. Value: the
    # worst-case error of that one step is eps * omega * gap (the unmodelled scale factor
    # times the rotation with an axis change inside the hole): 5.5e-4 [Burk17 sec. III,
    # largest final calibration] * 3.9 mrad/s [Burk17 Table 1 Group B, highest slew rate]
    # * 60 s = 0.13 mrad, a quarter of the 0.5 mrad budget of [Burk17 sec. II]; and a node
    # restart's hole (55 s at most, see checkpoint_period_s) stays below it.
    max_bridge_gap_s: 60.0

    # --- methods -----------------------------------------------------------------------
    # Total rotation (integral of |omega| dt, rad) below which a suspend is "quiescent" and
    # interpolated linearly in time [Burk17 sec. V, Group C]. [Req] default 0.05 rad.
    quiescent_threshold: 0.05
    # Joint fit over all suspends of the run sharing one set of scale factors, with a drift
    # per suspend [Burk17 sec. III: factors stable for years]. Per-suspend fits are always
    # made as they end; with joint_fit the products are rewritten from the joint fit when the
    # node shuts down or on the last suspend. [Req]
    joint_fit: false
    # Hierarchical joint fit: 1-sigma of each suspend's scale factors about the shared set
    # (fractions, body X Y Z); 0 = one shared set (Burk17 sec. III). ASSUMPTION: 0. On the
    # simulated suite (whose truth is Burk's per-rev fitted values, X -0.0356 ... -0.003 %)
    # no spread beats the per-suspend fits overall (docs/reacquisition.md).
    joint_scale_factor_spread: [0.0, 0.0, 0.0]

    # --- theta_reacq from several fixes ([Req], beyond Burk) -----------------------------
    # Seconds of SRU fixes after reacquisition propagated back to the first fix with the gyro.
    # ASSUMPTION: 300 s ("the first several minutes"); ARW over 300 s is ~4 urad, below the
    # 18 urad fix noise [Sensors].
    reacq_window: 300.0
    # At most this many fixes (the earliest) enter theta_reacq. ASSUMPTION (1 Hz fixes
    # [Sensors] -> 300 in the window).
    reacq_max_fixes: 600
    # Robust theta_reacq (issue 21; core/reacq/measurement.py `outliers`): each fix of the
    # window is compared with this many nearest fixes; one that agrees with fewer than half
    # is left out (a star misidentification) and reported (reacquisition.fix_outlier).
    # ASSUMPTION 6 (3 on each side, 6 s at 1 Hz [Sensors]): two bad fixes next to each
    # other still leave a good one 4 of 6 agreeing neighbours.
    reacq_outlier_neighbours: 6
    # Chi-square (3 dof) probability of the agreement test of two fixes (their noise, the
    # smoother's random walk between them, the tolerance below). ASSUMPTION 0.99999, as the
    # EKF's gate_probability (config/ekf.yaml).
    reacq_outlier_probability: 0.99999
    # Two fixes may differ by this beyond their noise and the gyro's, rad. ASSUMPTION 1e-4,
    # as the EKF's fix_tolerance (5x the [Sensors] 18 urad cross-boresight sigma).
    reacq_outlier_tolerance: 1.0e-4

    # --- reports ---------------------------------------------------------------------------
    # Background field for the magnetometer-equivalent error, nT [Burk17 sec. II: ~20,000 nT,
    # 0.5 mrad -> ~10 nT].
    field_magnitude_nt: 20000.0

    # --- products --------------------------------------------------------------------------
    # Directory for <suspend>.bc/.csv/.json, the whole bag's history.bc/.csv/.json and the
    # run's kernel set (meta-kernel gnc_replay.tm; docs/cli.md); "" = no files. [Req]
    output_dir: ""
    # The bags replayed (':'-separated): each CK's comment area names them with their SHA-256, and a bag of
    # `gnc-replay import-ck` says the data's clock (its CK frame and SCLK kernels). `run`
    # sets it. [Req]
    source_bags: ""
    # SCLK and frame kernels of the data's real clock, ':'-separated (e.g.
    # /k/cas00172.tsc:/k/cas_v43.tf):
    # the CKs are written against that SCLK and frame and the run writes no SCLK or frame
    # kernel of its own. "": the import-ck bag's kernels, else the simulated data's own
    # ids (spacecraft/SCLK -1000082, frame -1000082000: no mission's; io/spice_set.py). [Req]
    spice_kernels: ""
    # CK frame of that data; 0 = the import-ck bag's, else Cassini's CASSINI_SC_COORD -82000.
    ck_frame_id: 0
    # Step (s) longer than this starts a new CK interpolation interval; 0 = 4x the median
    # step. ASSUMPTION: /aacs/attitude comes every 2 s [Sensors], so gaps > 8 s.
    gap_threshold: 0.0
    # Quaternions (onboard attitude, fixes, estimates) within this of unit norm are
    # renormalised and counted (logged at the end), beyond it rejected: the quantisation
    # bound of Cassini telemetry, derived in config/ekf.yaml (quaternion_norm_tolerance).
    quaternion_norm_tolerance: 3.2e-5
    # IRU packets of more samples, or with sample stamps closer than this (s), are
    # rejected whole: the bounds derived in config/ekf.yaml ([Sensors] 8 Hz, 8 per packet).
    iru_max_samples_per_packet: 4096
    iru_min_sample_spacing_s: 1.0e-3
    # Input reorder window, s of header-stamp time (held, then handled in stamp order; an
    # older arrival is dropped and counted as `late_input`; 0 = off). The value and its
    # source: config/ekf.yaml (reorder_window_s).
    reorder_window_s: 10.0
    # Samples per /attitude/corrected message. ASSUMPTION: 1000 (a 5 h suspend at 2 s is
    # 9 chunks; at 8 Hz 144).
    chunk_size: 1000
    # --max flow control: acknowledge every N messages of each player topic to the player
    # (gnc_msgs/Ack on /player/ack, see docs/player.md); 0 = no acks (plain replay).
    ack_every: 0

    # --- checkpoint (docs/failures.md) ----------------------------------------------------
    # Directory of this node's checkpoint; "" = none. `gnc-replay run --processes` sets
    # OUTDIR/<bag>/checkpoints/reacquisition; resumed on start only with checkpoint_resume.
    checkpoint_path: ""
    # Id of the run the checkpoints belong to (written into each); a checkpoint of another
    # run is never resumed. `run --processes` gives every node the run's id.
    checkpoint_run_id: ""
    # Resume from the checkpoint found at checkpoint_path on start (false: a checkpoint
    # there is removed, this node's own replace it). `run --processes` sets it for a restart.
    checkpoint_resume: false
    # Bag time between checkpoints, s (incremental: each writes only the new samples).
    # ASSUMPTION: 10 s, as the EKF's (config/ekf.yaml): a restart's hole in the history is
    # at most this + reorder_window_s + the messages in flight (33 s of 1 s packets) + one
    # /aacs/attitude period (2 s, [Sensors]) = 55 s, below max_bridge_gap_s: bridged, not
    # split (with 20 s: up to 65 s, and the suspend was split now and then).
    checkpoint_period_s: 10.0
