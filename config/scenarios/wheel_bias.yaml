# A non-maneuver reaction-wheel bias on Earth-point (Roth et al. 2008 §III-C): RCS control,
# balanced Z-facing thruster pairs impart ~3 mm/s along the Earth line.
name: wheel_bias
title: "Reaction-wheel bias RWA-BIAS-490: 3 mm/s on Earth-point"
epoch_utc: "2017-06-20T08:00:00Z"
seed: 490
storage: mcap
initial_attitude: {earth_ra_deg: 84.5, earth_dec_deg: 22.0, roll_deg: 0.0}
segments:
  - {kind: hold, duration_s: 300}
  - {kind: wheel_bias, event_id: RWA-BIAS-490, dv_m_s: 0.003, duration_s: 600}
  - {kind: hold, duration_s: 300}
