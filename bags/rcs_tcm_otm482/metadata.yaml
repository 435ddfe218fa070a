rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data:
    gnc_replay.scenario: "# An RCS trajectory-correction maneuver (Roth et al. 2008
      §III-B, Fig. 5) of 45 mm/s,\n# followed by the Earth-pointed reaction-wheel
      bias. Event ids are illustrative.\nname: rcs_tcm_otm482\ntitle: \"RCS TCM OTM-482:
      45 mm/s on the four Z-facing thrusters, roll 35 deg / yaw 60 deg, then wheel
      bias\"\nepoch_utc: \"2017-06-05T12:00:00Z\"\nseed: 482\nstorage: sqlite3\ninitial_attitude:
      {earth_ra_deg: 84.5, earth_dec_deg: 22.0, roll_deg: 20.0}\nsegments:\n  - {kind:
      hold, duration_s: 300}\n  - {kind: rcs_maneuver, event_id: OTM-482, roll_deg:
      35.0, yaw_deg: 60.0, dv_m_s: 0.045, settle_s: 120}\n  - {kind: wheel_bias, event_id:
      RWA-BIAS-482, dv_m_s: 0.002, duration_s: 300}\n  - {kind: hold, duration_s:
      120}\n"
    gnc_replay.scenario_name: rcs_tcm_otm482
    gnc_replay.seed: '482'
    gnc_replay.truth: '{"conventions": "q = (x, y, z, w), v_body = R(q) v_J2000; theta
      with q_fix = q(theta) (x) q_gyro (= measured - true accumulated gyro error);
      scale factors as fractions; dV in ICRF m/s", "dv_events": [{"commanded_icrf_m_s":
      [-0.019104333442282136, 0.034811647377449566, -0.021170112200794046], "components_icrf_m_s":
      {"burn": [-0.01939500410797467, 0.03536183514330109, -0.02150002087495524],
      "deadband_tightening": [-0.0006783137479707668, 0.0012407077180218637, -0.0007535005155033395],
      "post_burn": [-0.0007880018973900661, 0.001438895201082856, -0.0008743844717656436]},
      "dv_icrf_m_s": [-0.020861319753335487, 0.03804143806240583, -0.023127905862224223],
      "end_ns": 1496667129250000000, "event_id": "OTM-482", "magnitude_m_s": 0.04916549299334514},
      {"commanded_icrf_m_s": [0.0, 0.0, 0.0], "components_icrf_m_s": {"wheel_bias":
      [0.0001880802495572343, 0.0019296604909828, 0.0007824998822439533]}, "dv_icrf_m_s":
      [0.0001880802495572343, 0.0019296604909828, 0.0007824998822439533], "end_ns":
      1496667489250000000, "event_id": "RWA-BIAS-482", "magnitude_m_s": 0.0020907582013339784}],
      "epoch_ns": 1496664000000000000, "format": "gnc_replay.truth/1", "group": "",
      "iru": {"angle_random_walk_rad_rts": 2.4e-07, "bias_initial_rad_s": [1.5e-07,
      -1e-07, 2e-07], "drift_acts": "inside SID suspends only", "drift_j2000_rad_s":
      [0.0, 0.0, 0.0], "misalignment_order": ["th_xy", "th_xz", "th_yx", "th_yz",
      "th_zx", "th_zy"], "misalignment_rad": [1.2e-05, -8e-06, 1.5e-05, -1e-05, 6e-06,
      -1.4e-05], "quantum_rad": 2.384185791015625e-07, "rate_random_walk_rad_s15":
      1e-11, "scale_factor": [2.2000000000000003e-05, -0.00055, 0.000215], "scale_factor_pct":
      [0.0022, -0.055, 0.0215], "unit_id": 1}, "iru_bias_at_suspend_start_rad_s":
      [], "scenario": "rcs_tcm_otm482", "seed": 482, "sru": {"rate_hz": 1.0, "sigma_rad":
      [7.2e-05, 1.8e-05, 1.8e-05]}, "suspends": [], "title": "RCS TCM OTM-482: 45
      mm/s on the four Z-facing thrusters, roll 35 deg / yaw 60 deg, then wheel bias",
      "true_propulsion": {"accel_bias_m_s2": 3e-05, "accel_scale_error": -0.00095,
      "mass0_kg": 2691.9, "me_misalignment_deg": 0.9, "me_thrust_n": 440.55, "rcs_thrust_n":
      0.99176}}'
  duration:
    nanoseconds: 3609250000000
  files:
  - duration:
      nanoseconds: 3609250000000
    message_count: 41891
    path: rcs_tcm_otm482.db3
    starting_time:
      nanoseconds_since_epoch: 1496664000000000000
  message_count: 41891
  relative_file_paths:
  - rcs_tcm_otm482.db3
  ros_distro: rosbags
  starting_time:
    nanoseconds_since_epoch: 1496664000000000000
  storage_identifier: sqlite3
  topics_with_message_count:
  - message_count: 1
    topic_metadata:
      name: /truth/iru_parameters
      offered_qos_profiles: []
      serialization_format: cdr
      type: std_msgs/msg/String
      type_description_hash: 
        RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18
  - message_count: 10
    topic_metadata:
      name: /aacs/mode
      offered_qos_profiles: []
      serialization_format: cdr
      type: gnc_msgs/msg/AacsMode
      type_description_hash: 
        RIHS01_0459c6f741a09ca6a4b098a778365132e3bc5001460daebf0be39b379bfebc93
  - message_count: 3610
    topic_metadata:
      name: /iru/rates
      offered_qos_profiles: []
      serialization_format: cdr
      type: gnc_msgs/msg/IruPacket
      type_description_hash: 
        RIHS01_48f3abbb7ebce27d51fa7eb006c4bb2e1fecb5f41a30b24fe89b1d628c3465b9
  - message_count: 3609
    topic_metadata:
      name: /sru/attitude
      offered_qos_profiles: []
      serialization_format: cdr
      type: gnc_msgs/msg/SruFix
      type_description_hash: 
        RIHS01_9f294357e60eb43ff25c7cc896d929f24013a4dea6eda1ecd997c64055ca367a
  - message_count: 1804
    topic_metadata:
      name: /aacs/attitude
      offered_qos_profiles: []
      serialization_format: cdr
      type: gnc_msgs/msg/OnboardAttitude
      type_description_hash: 
        RIHS01_a12b7824c97ef94d72dc04e0a9f934ea02c99b98588913a65ff80a2fe21c6050
  - message_count: 371
    topic_metadata:
      name: /thrusters/pulses
      offered_qos_profiles: []
      serialization_format: cdr
      type: gnc_msgs/msg/ThrusterPulses
      type_description_hash: 
        RIHS01_2559bea5be617ebe34242bcd38fec404252b87061cbea8363f077438a097e85a
  - message_count: 28875
    topic_metadata:
      name: /truth/attitude
      offered_qos_profiles: []
      serialization_format: cdr
      type: geometry_msgs/msg/QuaternionStamped
      type_description_hash: 
        RIHS01_381add86c6c3160644d228ca342182c7fd6c7fab11c7a85ad817a9cc22dbac6e
  - message_count: 3609
    topic_metadata:
      name: /truth/rate
      offered_qos_profiles: []
      serialization_format: cdr
      type: geometry_msgs/msg/Vector3Stamped
      type_description_hash: 
        RIHS01_d4829622288cbb443886e7ea94ea5671a3b1be6bab4ad04224432a65f7d7887a
  - message_count: 2
    topic_metadata:
      name: /truth/dv
      offered_qos_profiles: []
      serialization_format: cdr
      type: geometry_msgs/msg/Vector3Stamped
      type_description_hash: 
        RIHS01_d4829622288cbb443886e7ea94ea5671a3b1be6bab4ad04224432a65f7d7887a
  version: 9
