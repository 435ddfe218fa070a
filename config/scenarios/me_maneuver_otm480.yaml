# A main-engine maneuver of 2.5 m/s (Roth et al. 2008 §III-A, Fig. 1; Goodson et al.):
# roll wind (RWA), spin-down and deadband tightening (RCS), yaw wind, 0.9 deg offset turn,
# accelerometer-terminated burn, unwinds, post-maneuver firings, wheel spin-up, roll unwind.
name: me_maneuver_otm480
title: "Main-engine maneuver OTM-480: 2.5 m/s, roll 40 deg / yaw 70 deg, 0.9 deg offset turn"
epoch_utc: "2017-05-20T15:00:00Z"
seed: 480
storage: mcap
initial_attitude: {earth_ra_deg: 84.5, earth_dec_deg: 22.0, roll_deg: -15.0}
segments:
  - {kind: hold, duration_s: 300}
  - {kind: me_maneuver, event_id: OTM-480, roll_deg: 40.0, yaw_deg: 70.0, dv_m_s: 2.5, settle_s: 120}
  - {kind: hold, duration_s: 120}
