# An RCS trajectory-correction maneuver (Roth et al. 2008 §III-B, Fig. 5) of 45 mm/s,
# followed by the Earth-pointed reaction-wheel bias. Event ids are illustrative.
name: rcs_tcm_otm482
title: "RCS TCM OTM-482: 45 mm/s on the four Z-facing thrusters, roll 35 deg / yaw 60 deg, then wheel bias"
epoch_utc: "2017-06-05T12:00:00Z"
seed: 482
storage: sqlite3
initial_attitude: {earth_ra_deg: 84.5, earth_dec_deg: 22.0, roll_deg: 20.0}
segments:
  - {kind: hold, duration_s: 300}
  - {kind: rcs_maneuver, event_id: OTM-482, roll_deg: 35.0, yaw_deg: 60.0, dv_m_s: 0.045, settle_s: 120}
  - {kind: wheel_bias, event_id: RWA-BIAS-482, dv_m_s: 0.002, duration_s: 300}
  - {kind: hold, duration_s: 120}
