# Parameters of the mission-level IRU knowledge node `iru_calibration`
# (gnc_replay.nodes.iru_calibration, core gnc_replay.core.iru; docs/iru.md).
#
# ROS 2 params-file layout: also usable as `--ros-args --params-file config/iru_calibration.yaml`.
# Every value names its source:
#   [Burk17]   T. A. Burk, "High Fidelity Reconstructed Attitude Estimation Using Cassini
#              Flight Telemetry", 2017 (shared/seeds/000_*), section / equation / table.
#   [Reacq]    config/reacquisition.yaml, the reacquisition fit's priors (themselves sourced).
#   [Sensors]  config/cassini_sensors.yaml, the simulator's sensor model (itself sourced).
#   ASSUMPTION not in the seeds; the value is ours and says why.
# State: eps_x eps_y eps_z (fractions), th_xy th_xz th_yx th_yz th_zx th_zy (rad), body,
# measured rate = (I + diag(eps) + M(th)) true rate + bias [Burk17 eq. 2].

iru_calibration:
  ros__parameters:
    # The node keeps no clock of its own (each item carries its epoch); true as the graph's.
    use_sim_time: true

    # The knowledge's store (JSON, every item of evidence), kept across bags and runs;
    # "" = none (the knowledge lives as long as the node). `gnc-replay run --iru-store PATH`
    # sets it. A damaged store is an error and is left as it is (docs/iru.md).
    store_path: ""

    # --- prior (what is known without any evidence) -----------------------------------
    # Epoch the prior holds at, UTC POSIX ns: 2017-04-16T00:00:00Z, the start of the Grand
    # Finale (Rev 271) [Burk17 sec. V], the period the [Reacq] priors were fitted over.
    prior_epoch_ns: 1492300800000000000
    # Prior mean and 1-sigma of the scale factors, fractions, body X Y Z: [Reacq]
    # scale_factor_mean / scale_factor_sigma (Burk17 Tables 2, 4, 5).
    prior_scale_factor_mean: [-3.0e-5, 2.6e-4, -3.0e-4]
    prior_scale_factor_sigma: [2.0e-4, 5.0e-5, 5.0e-5]
    # Prior 1-sigma of each misalignment, rad (mean 0): [Reacq] misalignment_sigma, the
    # RMS of the 5-20 urad left by the yearly calibrations [Sensors; Burk17 sec. III].
    prior_misalignment_sigma: 1.3e-5

    # --- random walk (aging between calibrations) ---------------------------------------
    # Z scale-factor walk, 1/sqrt(s): 0.00075 %/month (7.5e-6 per mean month of 2629746 s)
    # of 1-sigma growth, from [Burk17 sec. III-V] Z moving 0.0215 % (Sept 2016 calibration)
    # -> 0.027-0.028 % (Group B, mid 2017; Fig. 3: "a small but continuing change in the
    # physical prime IRU scale factor"). 7.5e-6 / sqrt(2629746) = 4.6249e-9.
    scale_factor_walk: 4.6249e-9
    # X and Y scale-factor walk, 1/sqrt(s): 0. [Burk17 sec. III] the scale factors "have
    # exhibited good stability since ... 2007" and the only trend the seeds show is Z's
    # (sec. III-V); the Grand Finale campaign's truth ages Z only
    # (config/scenarios/campaigns/grand_finale_iru.yaml aging_pct_per_month [0, 0, Z]).
    scale_factor_walk_xy: 0.0
    # Misalignment walk, rad/sqrt(s). ASSUMPTION: 2 urad of 1-sigma growth per year
    # (31556952 s): Burk gives no misalignment trend (sec. IV: no systematic X/Y error over
    # long Z rolls); a yearly calibration leaving 2-5 urad (issue 23's covariance analysis)
    # then stays the dominant term. 2e-6 / sqrt(31556952) = 3.5603e-10.
    misalignment_walk: 3.5603e-10
