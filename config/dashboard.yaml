# Ops dashboard (nodes/dashboard/) and Foxglove bridge (nodes/foxglove_bridge.py).
# Both serve on 127.0.0.1 only unless `host` is changed on purpose.
dashboard:
  ros__parameters:
    host: "127.0.0.1"            # loopback: nothing is reachable from another machine
    port: 8780                   # TCP port of the page; 0 = pick a free port (logged)
    player_node: "/player"       # services <player_node>/pause, /resume, /set_rate, /seek
    playback_state_topic: "/player/state"   # gnc_msgs/PlaybackState, latched
    update_period_s: 0.25        # wall-clock s between batched page updates (<= 4 Hz)
    plot_period_s: 1.0           # sim-time s between plotted estimate points (latest always shown)
    max_points_per_s: 40.0       # wall-clock cap on estimates taken (mode changes always are); at --max a replay runs ~900x real time and the page shows <= 4 batches/s (assumption: 10 points per batch is plenty); 0 = take every estimate
    history_points: 50000        # points kept per plotted series (5 h at 1 s = 18,000)
    truth_history_limit: 400000  # truth samples kept (5 h at 8 Hz = 144,000)
    corrected_points_per_chunk: 400
    truth_source: "auto"         # auto: the played bag's /truth/* when readable here, else the topic; bag | topic | none
    truth_period_s: 1.0          # sim s between truth samples kept (truth comes at 8 Hz; slerp between)
    truth_tolerance_s: 1.0       # largest truth gap interpolated over is 2x this (s)
    truth_wait_s: 2.0            # wall s an estimate waits for truth at its stamp
    # Thresholds (limit lines and alarm colours):
    knowledge_limit_rad: 0.0005  # 0.5 mrad attitude knowledge limit (Burk 2017, section II)
    warn_fraction: 0.8           # table cells amber above 80 % of the knowledge limit (assumption)
    field_magnitude_nT: 20000.0       # field for the magnetometer equivalent: 0.5 mrad at 20,000 nT = 10 nT (Burk section II)
    # Alarms (docs/dashboard.md "Alarms"): thresholds [watch, warning, distress, critical] in SI
    # units; a value above one has that severity; .inf disables one.
    alarm_sigma_rad: [0.0004, 0.0005, 0.001, 0.002]       # EKF 1-sigma, max axis: warning = the 0.5 mrad knowledge limit (Burk 2017, section II); watch at 80 % of it, distress 2x, critical 4x (assumption)
    alarm_error_rad: [0.0004, 0.0005, 0.001, 0.002]       # estimate vs truth: the same knowledge limit (Burk section II; the rest as above)
    alarm_time_since_fix_s: [19800.0, 21600.0, 28800.0, 43200.0]  # watch 5.5 h, warning 6 h: above the longest planned Grand Finale suspend (<= 5 h, Burk Table 1; rev273 lasts 17,882 s); distress 8 h, critical 12 h (assumption)
    alarm_reacquisition_rad: [0.03, 0.05, 0.1, 0.2]       # |theta_reacq|, the error the correction removes: 20 mrad after rev273's 5 h (measured, summary.json) is nominal; watch at 1.5x that (assumption)
    alarm_corrected_rad: [0.0004, 0.0005, 0.001, 0.002]   # corrected history vs truth, max: the knowledge limit again (Burk section II)
    alarm_fit_residual_rad: [0.00008, 0.0001, 0.0002, 0.0005]  # reacquisition fit residual: warning 0.1 mrad (assumption, a fifth of the knowledge limit)
    alarm_dv_sigma_m_s: [0.008, 0.01, 0.02, 0.05]         # 1-sigma |dV| along dV: warning 10 mm/s (assumption; Roth 2008 RCS events are mm/s-level)
    alarm_dv_flagged_severity: "warning"   # a dV event whose input was damaged or rejected
    alarm_gyro_only_severity: "warning"    # the EKF gyro-only outside a planned SID suspend
    alarm_expected_in_suspend: ["sigma", "error"]   # limits expected to be exceeded inside a planned SID suspend (/aacs/mode phase SID_SUSPEND): rev273: the 1-sigma passes 0.5 mrad ~5 min in and reaches 41 mrad (error vs truth 20 mrad) at its end, measured with this dashboard
    alarm_suspend_diagnostics: ["gyro_only"]        # /diagnostics WARN messages expected inside a planned suspend (the EKF's mode)
    alarm_startup_diagnostics: ["uninitialized"]    # /diagnostics WARN messages expected before the first estimate (the EKF before its first fix)
    alarm_suspend_grace_s: 30.0            # bag s after a planned suspend's end still covered (the estimate of the reacquisition instant)
    alarm_history_limit: 2000              # alarm transitions kept for the page
    service_timeout_s: 5.0
    raw_source: "auto"           # raw pages (IRU, SRU, thrusters, accelerometer, onboard attitude) and the SRU / AACS mode states: auto: the played bag when readable here (read in a child process, shown as the sim time reaches each stamp; no bag topic is subscribed, which keeps the player's --max flow fast), else the topics; bag | topic | none (none: no raw pages, states from the topics)
    queue_depth: 100

foxglove_bridge:
  ros__parameters:
    host: "127.0.0.1"            # loopback only by default
    port: 8781                   # not 8765, the Foxglove app's default: a running foxglove_bridge holds that (connect the app to ws://127.0.0.1:8781); 0 = pick a free port (logged)
    player_node: "/player"
    playback_state_topic: "/player/state"
    topics: ["/sru/attitude", "/aacs/mode", "/attitude/estimate", "/attitude/reacquisition",
             "/attitude/reacquisition/fit", "/attitude/corrected", "/dv/event", "/dv/increment",
             "/diagnostics", "/aacs/attitude", "/iru/rates", "/thrusters/pulses",
             "/accel/counts", "/player/state", "/truth/attitude", "/truth/rate", "/truth/dv",
             "/truth/iru_parameters"]
    discover_period_s: 1.0       # s between looks for the topics' publishers (types)
    allowed_origins: ["https://app.foxglove.dev"]   # web pages whose WebSocket handshakes pass besides this server's own (the Foxglove web app); no Origin (the desktop app, tools) always passes
    queue_depth: 100
    # High-rate streams, thinned to stream_max_hz messages per wall-clock second each (at
    # --max a replay runs ~900x real time: /iru/rates alone would be ~900 messages/s; the
    # app draws at most a few tens of frames/s). Events (modes, fits, dV, diagnostics,
    # thruster pulses, accelerometer counts) are never thinned.
    stream_topics: ["/iru/rates", "/sru/attitude", "/aacs/attitude", "/attitude/estimate",
                    "/truth/attitude", "/truth/rate"]
    stream_max_hz: 20.0          # per stream topic; 0 = every message
    truth_source: "auto"         # auto: the played bag's /truth/* when it has them (run keeps truth out of the graph), else the graph's topics; bag | topic | none
