rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data:
    gnc_replay.scenario: "# A main-engine maneuver of 2.5 m/s (Roth et al. 2008 §III-A,
      Fig. 1; Goodson et al.):\n# roll wind (RWA), spin-down and deadband tightening
      (RCS), yaw wind, 0.9 deg offset turn,\n# accelerometer-terminated burn, unwinds,
      post-maneuver firings, wheel spin-up, roll unwind.\nname: me_maneuver_otm480\n\
      title: \"Main-engine maneuver OTM-480: 2.5 m/s, roll 40 deg / yaw 70 deg, 0.9
      deg offset turn\"\nepoch_utc: \"2017-05-20T15:00:00Z\"\nseed: 480\nstorage:
      mcap\ninitial_attitude: {earth_ra_deg: 84.5, earth_dec_deg: 22.0, roll_deg:
      -15.0}\nsegments:\n  - {kind: hold, duration_s: 300}\n  - {kind: me_maneuver,
      event_id: OTM-480, roll_deg: 40.0, yaw_deg: 70.0, dv_m_s: 2.5, settle_s: 120}\n\
      \  - {kind: hold, duration_s: 120}\n"
    gnc_replay.scenario_name: me_maneuver_otm480
    gnc_replay.seed: '480'
    gnc_replay.truth: '{"conventions": "q = (x, y, z, w), v_body = R(q) v_J2000; theta
      with q_fix = q(theta) (x) q_gyro (= measured - true accumulated gyro error);
      scale factors as fractions; dV in ICRF m/s", "dv_events": [{"commanded_icrf_m_s":
      [-1.8498544636725367, 1.4458612966047346, -0.8587919271926532], "components_icrf_m_s":
      {"burn": [-1.8536774611432378, 1.4450320975197697, -0.8621479120341506], "deadband_tightening":
      [0.00027374522793051397, 0.0028294639075162505, 0.001155734961115747], "offset_turn":
      [-0.003113305502655145, 0.0020888514053191277, -0.0009062341853711663], "offset_unwind":
      [-0.003135733380089809, 0.0021102344095786057, -0.0009095288920997963], "post_burn":
      [7.815313167173373e-05, 0.0008025006690881127, 0.00032596311550074744], "wheel_bias":
      [9.49995192326714e-05, 0.0009910594960464941, 0.00039980208576846686], "wheel_spin_down":
      [9.295157877379465e-05, 0.0009614866396539716, 0.0003913701543549789], "yaw_turn":
      [-0.003399309678103308, 0.006964263080542068, 0.0006447718814155077], "yaw_unwind":
      [-0.0034001684174553544, 0.006984203081237255, 0.0006296444301938672]}, "dv_icrf_m_s":
      [-1.8661861286639347, 1.4687641602087536, -0.8604163884832736], "end_ns": 1495297246625000000,
      "event_id": "OTM-480", "magnitude_m_s": 2.5259127432874653}], "epoch_ns": 1495292400000000000,
      "format": "gnc_replay.truth/1", "group": "", "iru": {"angle_random_walk_rad_rts":
      2.4e-07, "bias_initial_rad_s": [1.5e-07, -1e-07, 2e-07], "drift_acts": "inside
      SID suspends only", "drift_j2000_rad_s": [0.0, 0.0, 0.0], "misalignment_order":
      ["th_xy", "th_xz", "th_yx", "th_yz", "th_zx", "th_zy"], "misalignment_rad":
      [1.2e-05, -8e-06, 1.5e-05, -1e-05, 6e-06, -1.4e-05], "quantum_rad": 2.384185791015625e-07,
      "rate_random_walk_rad_s15": 1e-11, "scale_factor": [2.2000000000000003e-05,
      -0.00055, 0.000215], "scale_factor_pct": [0.0022, -0.055, 0.0215], "unit_id":
      1}, "iru_bias_at_suspend_start_rad_s": [], "scenario": "me_maneuver_otm480",
      "seed": 480, "sru": {"rate_hz": 1.0, "sigma_rad": [7.2e-05, 1.8e-05, 1.8e-05]},
      "suspends": [], "title": "Main-engine maneuver OTM-480: 2.5 m/s, roll 40 deg
      / yaw 70 deg, 0.9 deg offset turn", "true_propulsion": {"accel_bias_m_s2": 3e-05,
      "accel_scale_error": -0.00095, "mass0_kg": 2691.9, "me_misalignment_deg": 0.9,
      "me_thrust_n": 440.55, "rcs_thrust_n": 0.99176}}'
  duration:
    nanoseconds: 4966625000000
  files:
  - duration:
      nanoseconds: 4966625000000
    message_count: 58512
    path: me_maneuver_otm480.mcap
    starting_time:
      nanoseconds_since_epoch: 1495292400000000000
  message_count: 58512
  relative_file_paths:
  - me_maneuver_otm480.mcap
  ros_distro: rosbags
  starting_time:
    nanoseconds_since_epoch: 1495292400000000000
  storage_identifier: mcap
  topics_with_message_count:
  - message_count: 1
    topic_metadata:
      name: /truth/iru_parameters
      offered_qos_profiles: []
      serialization_format: cdr
      type: std_msgs/msg/String
      type_description_hash: 
        RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18
  - message_count: 13
    topic_metadata:
      name: /aacs/mode
      offered_qos_profiles: []
      serialization_format: cdr
      type: gnc_msgs/msg/AacsMode
      type_description_hash: 
        RIHS01_0459c6f741a09ca6a4b098a778365132e3bc5001460daebf0be39b379bfebc93
  - message_count: 4967
    topic_metadata:
      name: /iru/rates
      offered_qos_profiles: []
      serialization_format: cdr
      type: gnc_msgs/msg/IruPacket
      type_description_hash: 
        RIHS01_48f3abbb7ebce27d51fa7eb006c4bb2e1fecb5f41a30b24fe89b1d628c3465b9
  - message_count: 4966
    topic_metadata:
      name: /sru/attitude
      offered_qos_profiles: []
      serialization_format: cdr
      type: gnc_msgs/msg/SruFix
      type_description_hash: 
        RIHS01_9f294357e60eb43ff25c7cc896d929f24013a4dea6eda1ecd997c64055ca367a
  - message_count: 2483
    topic_metadata:
      name: /aacs/attitude
      offered_qos_profiles: []
      serialization_format: cdr
      type: gnc_msgs/msg/OnboardAttitude
      type_description_hash: 
        RIHS01_a12b7824c97ef94d72dc04e0a9f934ea02c99b98588913a65ff80a2fe21c6050
  - message_count: 1056
    topic_metadata:
      name: /thrusters/pulses
      offered_qos_profiles: []
      serialization_format: cdr
      type: gnc_msgs/msg/ThrusterPulses
      type_description_hash: 
        RIHS01_2559bea5be617ebe34242bcd38fec404252b87061cbea8363f077438a097e85a
  - message_count: 325
    topic_metadata:
      name: /accel/counts
      offered_qos_profiles: []
      serialization_format: cdr
      type: gnc_msgs/msg/AccelCounts
      type_description_hash: 
        RIHS01_eb7a366bf28581472b5036d537462ab337433a7e26f61fa6101c494c5bfd904c
  - message_count: 39734
    topic_metadata:
      name: /truth/attitude
      offered_qos_profiles: []
      serialization_format: cdr
      type: geometry_msgs/msg/QuaternionStamped
      type_description_hash: 
        RIHS01_381add86c6c3160644d228ca342182c7fd6c7fab11c7a85ad817a9cc22dbac6e
  - message_count: 4966
    topic_metadata:
      name: /truth/rate
      offered_qos_profiles: []
      serialization_format: cdr
      type: geometry_msgs/msg/Vector3Stamped
      type_description_hash: 
        RIHS01_d4829622288cbb443886e7ea94ea5671a3b1be6bab4ad04224432a65f7d7887a
  - message_count: 1
    topic_metadata:
      name: /truth/dv
      offered_qos_profiles: []
      serialization_format: cdr
      type: geometry_msgs/msg/Vector3Stamped
      type_description_hash: 
        RIHS01_d4829622288cbb443886e7ea94ea5671a3b1be6bab4ad04224432a65f7d7887a
  version: 9
