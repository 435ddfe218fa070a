# Cassini propulsion, accelerometer and dV error models for gnc_replay.
#
# Read by gnc_replay.core.dv (the dV computation) and by the simulator (truth model), so
# both sides use one set of numbers. Every value names its source:
#   [Roth08]    Roth et al., "Navigational Use of Cassini dV Telemetry", AIAA 2008
#               (shared/seeds/001_*), section / equation / table as given.
#   [Goodson00] Goodson, Gray, Hahn, Peralta, "Cassini Maneuver Experience: Finishing
#               Inner Cruise", AAS 00-167 (shared/seeds/003_*).
#   ASSUMPTION  not in the seeds; the value is ours and says why.
#
# Units are SI unless the key says otherwise (…_mm_s, …_deg, …_mrad, …_pct).
# Body frame = Cassini spacecraft coordinates [Goodson00, Fig. 3 and "Maneuver
# Execution"]: +Z points from the high-gain antenna (HGA) to the main engine, so the HGA
# boresight, Earth-pointed in cruise and tour, is -Z; +Y points away from the Huygens probe;
# +X completes the right-handed set. Origin: the spacecraft centre of mass (ASSUMPTION:
# the seeds give no coordinates).
# A thruster's "direction" is its thrust (dV) direction on the spacecraft, i.e. OPPOSITE
# its plume, as a unit vector in body coordinates.

spacecraft:
  # ASSUMPTION: Cassini's tour-era wet mass is not in the seeds. 2700 kg is a round tour
  # value (launch ~5700 kg with the 320 kg probe, dry ~2100 kg); change it per scenario.
  mass_kg: 2700.0
  # [Roth08 §II]: "Spacecraft mass one-sigma uncertainties are less than 0.5 %".
  mass_sigma_fraction: 0.005

rcs:
  # [Goodson00 "Maneuver Execution"]: "about 0.98 Newtons each when fully pressurized".
  # Tour thrust is lower (blow-down, [Roth08 §III-C, Fig. 9]); calibrate with
  # `gnc-replay dv-calibrate-thrust`.
  thrust_n: 0.98
  # [Goodson00 "Maneuver Execution"]: Isp about 195 s (hydrazine).
  isp_s: 195.0
  # Roth eq. 1 time constants. [Roth08 §II] names them (tau_R rise, tau_F tail-off) and says
  # they are "much shorter than the thrust pulse widths" of RCS maneuvers, but gives no
  # values (they come from Bates & Lee 2007, Roth ref. 15, not a seed).
  # ASSUMPTION: 20 ms rise, 40 ms tail-off, typical of 1 N hydrazine thrusters.
  tau_rise_s: 0.020
  tau_fall_s: 0.040
  # A thruster held open across consecutive control intervals is ONE pulse for eq. 1
  # (its width w is the total on-time: one rise, one tail-off). This is how [Roth08 §II] can
  # say the time constants hardly matter for RCS maneuvers (their pulses last seconds);
  # chopping a 30 s burn into 125 ms pulses would add a tail-off every interval (~16 %).
  # Pulses are contiguous when the next starts within this tolerance of the previous end.
  merge_contiguous_pulses: true
  contiguity_tolerance_s: 1.0e-4
  # Input validation: an on-time longer than its control interval (plus this tolerance) or
  # longer than max_on_time_s is absurd and rejected. ASSUMPTION: 1 s covers any interval
  # of the 8 Hz AACS (125 ms) and its slower modes.
  on_time_tolerance_s: 1.0e-6
  max_on_time_s: 1.0
  # [Goodson00 "Maneuver Execution", Fig. 4]: 4 clusters, 8 primary (+8 backup) thrusters.
  # The +-Y-facing set makes balanced (coupled) roll turns about Z; the Z-facing set makes
  # unbalanced pitch (about X) and yaw (about Y) turns and, having no opposite
  # counterparts, imparts dV [Goodson00]. [Roth08 §III]: the four uncoupled thrusters are
  # aligned with Z, so their dV lies along the HGA / Earth line; "misalignments are
  # negligible". [Roth08 §II]: eight 1 N thrusters, four coupled and four uncoupled.
  # The Z-facing thrusters fire their plumes toward +Z (away from the HGA, beside the
  # main engine), so their dV is -Z, toward Earth on Earth-point: the sense in which
  # [Roth08 §III-C] "dV is imparted along the spacecraft-to-Earth line".
  # ASSUMPTION (positions, not in the seeds): clusters A..D at (+-1.2, +-0.9, +1.5) m from
  # the centre of mass; ids 1..4 Z-facing, 5..8 roll thrusters; pairs (5,7) and (6,8)
  # each give a pure torque about Z and zero net force:
  #   5 at A (+X,+Y) thrust -Y and 7 at C (-X,-Y) thrust +Y: torque -Z,
  #   6 at B (-X,+Y) thrust -Y and 8 at D (+X,-Y) thrust +Y: torque +Z.
  # Eq. 1 sums uncoupled pulses only; coupled pairs impart no net dV.
  thrusters:
    - {id: 1, position_m: [1.2, 0.9, 1.5], direction: [0.0, 0.0, -1.0], coupled: false, pair: null}
    - {id: 2, position_m: [-1.2, 0.9, 1.5], direction: [0.0, 0.0, -1.0], coupled: false, pair: null}
    - {id: 3, position_m: [-1.2, -0.9, 1.5], direction: [0.0, 0.0, -1.0], coupled: false, pair: null}
    - {id: 4, position_m: [1.2, -0.9, 1.5], direction: [0.0, 0.0, -1.0], coupled: false, pair: null}
    - {id: 5, position_m: [1.2, 0.9, 1.5], direction: [0.0, -1.0, 0.0], coupled: true, pair: 7}
    - {id: 6, position_m: [-1.2, 0.9, 1.5], direction: [0.0, -1.0, 0.0], coupled: true, pair: 8}
    - {id: 7, position_m: [-1.2, -0.9, 1.5], direction: [0.0, 1.0, 0.0], coupled: true, pair: 5}
    - {id: 8, position_m: [1.2, -0.9, 1.5], direction: [0.0, 1.0, 0.0], coupled: true, pair: 6}

main_engine:
  # [Goodson00 "Maneuver Execution"]: 445 N fully pressurized, Isp about 304 s.
  # [Roth08 §II, §III-A] calls it "the 440 N main engine".
  thrust_n: 445.0
  isp_s: 304.0
  # [Goodson00]: MEA and MEB sit side by side along Y; thrusting through the centre of
  # gravity puts the thrust about 7.2 deg (0.13 rad) off -Z. ASSUMPTION: MEA is the +Y
  # nozzle, so its thrust (toward the centre of mass) tilts to -Y. The flight software's
  # nominal direction; the accelerometer telemetry carries u_i itself.
  thrust_direction_body: [0.0, -0.12533323356430426, -0.9921147013144779]  # -Z tilted 7.2 deg to -Y
  # [Roth08 §III-A, eq. 3]: the 0.9 deg main-engine misalignment, removed on the ground by
  # rotating the ME part of the telemetered dV by 0.9 deg about the ANTI-offset-turn axis.
  # Sense (for the truth model): the ACTUAL thrust direction is the nominal one turned by
  # misalignment_deg about -offset_turn_axis_body (body frame). The offset turn turns the
  # body by +misalignment_deg about offset_turn_axis_body, which puts the actual thrust
  # where the nominal pointed before the turn (the desired dV); the flight software, which
  # sums along the nominal u_i, then reports a dV 0.9 deg past the desired one.
  misalignment_deg: 0.9
  # Axis (body) of the 0.9 deg offset turn (the "pointing-bias-fix" / 7OFFSET turn of
  # [Goodson00]). Measured from the attitude across the offset-turn phase when the input
  # has it; this value is the fallback. ASSUMPTION: +X (a rotation in the Y-Z plane, which
  # holds the thrust direction); the seeds do not give the axis.
  offset_turn_axis_body: [1.0, 0.0, 0.0]
  # A measured offset turn whose angle differs from misalignment_deg by more than this is
  # not trusted as the axis source (the configured axis is used, and the event says so).
  offset_turn_angle_tolerance_deg: 0.3
  # [Roth08 §III-A]: maneuvers above about 0.27 m/s use the main engine, below it the RCS.
  rcs_me_threshold_m_s: 0.27
  # [Roth08 §III-A]: the Engine Gimbal Electronics pre-aim the engine ~15 s before ignition.
  pre_aim_lead_s: 15.0

accelerometer:
  # [Roth08 §II]: after AACS FSW A8.7.2 (late May 2005) the dV data number is 0.04 mm/s
  # (2 mm/s before). Roth eq. 2 k_sf, m/s per DN.
  k_sf_m_s_per_dn: 4.0e-5
  k_sf_before_a872_m_s_per_dn: 2.0e-3
  # [Roth08 eq. 2]: z_pre-aim, the projection of the initial ME thrust unit vector on the
  # accelerometer sensing axis, "approximately cosine 6 deg" (used when a sample lacks it).
  z_pre_aim: 0.9945218953682733
  # [Roth08 eq. 2]: k_bias is "computed on-board ... during a quiescent period after the
  # accelerometer is powered on and before maneuver execution". We estimate it from the
  # engine-off samples of the maneuver before the burn when they span at least
  # min_quiescent_s; otherwise k_bias_default is used. ASSUMPTION: 10 s; default 0.
  min_quiescent_s: 10.0
  k_bias_default_m_s2: 0.0
  # A sample with z_pre_aim + delta_z below this is damaged (the sensing axis would be
  # > 60 deg from the thrust). ASSUMPTION.
  min_projection: 0.5
  # [Roth08 §III-A]: telemetry recorded at 2 s intervals during the burn phases
  # (4 s before OTM069). For reference; the inputs here are per control interval.
  telemetry_interval_s: 2.0

# A-priori execution-error (Gates) models [Goodson00 "Maneuver Execution": Gates model,
# four independent zero-mean sources: fixed and proportional magnitude, fixed and
# proportional pointing; per pointing-plane axis]. 1-sigma values.
gates_model:
  # Model used per event kind. Goodson's ML fit is for main-engine maneuvers only (TCM-2,
  # an RCS maneuver, is excluded from it [Goodson00 "New Execution Error Model"]); RCS
  # maneuvers default to the pre-launch RCS requirement of [Goodson00 Table II].
  main_engine: goodson_ml
  rcs: goodson_table2_rcs
  models:
    goodson_ml:
      # [Goodson00 "Results"]: weighted ML fit, DSM excluded, -0.095 % magnitude and
      # 1.7 mrad +Y pointing biases removed: sigma1 = 1.8 mm/s, sigma2 = 0.03 %,
      # sigma3 = 2e-6 mm/s, sigma4 = 0.55 mrad (0.032 deg).
      fixed_magnitude_mm_s: 1.8
      proportional_magnitude_pct: 0.03
      fixed_pointing_mm_s: 2.0e-6
      proportional_pointing_mrad: 0.55
    goodson_conservative:
      # [Goodson00 "Recommended Model"]: 0.2 % proportional magnitude, 2 mrad (0.11 deg)
      # proportional pointing "covers all the errors". Goodson makes no recommendation for
      # the fixed terms; ASSUMPTION: keep those of goodson_ml.
      fixed_magnitude_mm_s: 1.8
      proportional_magnitude_pct: 0.2
      fixed_pointing_mm_s: 2.0e-6
      proportional_pointing_mrad: 2.0
    goodson_table2_rcs:
      # [Goodson00 Table II]: pre-launch RCS requirement, 3-sigma 10.5 mm/s, 6 %, 10.5 mm/s,
      # 25.5 mrad; divided by 3 for 1-sigma.
      fixed_magnitude_mm_s: 3.5
      proportional_magnitude_pct: 2.0
      fixed_pointing_mm_s: 3.5
      proportional_pointing_mrad: 8.5
    goodson_table2_mea_calibrated:
      # [Goodson00 Table II]: pre-launch calibrated main-engine requirement, 3-sigma 50 mm/s,
      # 3 %, 105 mm/s, 20 mrad; divided by 3 for 1-sigma.
      fixed_magnitude_mm_s: 16.666666666666668
      proportional_magnitude_pct: 1.0
      fixed_pointing_mm_s: 35.0
      proportional_pointing_mrad: 6.666666666666667

# Accuracy of dV computed from telemetry, compared with navigation reconstructions.
# This section is Roth's Cassini model ("roth08", the default); telemetry_accuracy_models
# below holds named alternatives (selected with the delta_v parameter
# telemetry_accuracy_model or --telemetry-model), each overriding keys of this section.
telemetry_accuracy:
  name: roth08
  main_engine:
    # [Roth08 Table 2] (56 ME maneuvers, OTM025-OTM156). Biases are navigation minus
    # telemetry. The 5.63 mm/s magnitude bias is a systematic error of the Cassini
    # telemetry record [Roth08 §III-A], not of the equations: apply_biases is false.
    magnitude_bias_mm_s: 5.63
    magnitude_sigma_mm_s: 6.47
    ra_normalized_bias_deg: -0.001
    ra_normalized_sigma_deg: 0.056
    dec_bias_deg: -0.005
    dec_sigma_deg: 0.046
  rcs_maneuver:
    # [Roth08 Table 4] (35 RCS maneuvers). No magnitude: the virtual accelerometer ends the
    # burn at the commanded magnitude [Roth08 §III-B], so the magnitude carries the thrust
    # calibration (below) instead.
    ra_normalized_bias_deg: 0.028
    ra_normalized_sigma_deg: 0.171
    dec_bias_deg: -0.005
    dec_sigma_deg: 0.137
  rcs_other:
    # [Roth08 §III-C]: non-maneuver activity; pointing not assessed, "expected to be within
    # approximately 1 deg". ASSUMPTION: 1 deg is taken as 1-sigma per axis.
    ra_normalized_sigma_deg: 1.0
    dec_sigma_deg: 1.0
  # [Roth08 §III-C]: RCS dV magnitude constraints "should be at least 2 % of the total
  # telemetry computations" (propulsion-model uncertainty 1.7 %, data scatter 1.8 %).
  # Applied to every RCS magnitude the virtual accelerometer did not terminate, and to RCS
  # maneuvers (whose achieved dV differs from the commanded one by the thrust error).
  rcs_thrust_calibration_fraction: 0.02
  propulsion_model_sigma_fraction: 0.017
  apply_biases: false
  # [Roth08 §III-B]: post-burn dV of RCS maneuvers (deadband cycling and the 2 mrad
  # tightening), method 1: 4.47 +- 0.55 mm/s, method 2: 4.51 +- 0.54 mm/s; designs assume
  # 4.5 mm/s along the burn attitude.
  rcs_post_burn_dv_mm_s: 4.5
  rcs_post_burn_dv_sigma_mm_s: 0.55

# Reference dV of maneuver phases, for the simulator and for sanity checks.
maneuver_phases:
  # [Goodson00 TCM-9, TCM-10]: ~3 mm/s deadband-tightening dV before ME maneuvers.
  me_deadband_tightening_dv_mm_s: 3.0
  # [Goodson00 "TCM-6", "TCM-10"]: the pointing-bias-fix (offset) turn imparts ~7.6 mm/s.
  me_offset_turn_dv_mm_s: 7.6
  # [Goodson00 Table VII]: post-maneuver firings 0.08-1.6 mm/s ("less than 1 mm/s" typical).
  me_post_maneuver_dv_mm_s_max: 2.0
  # [Roth08 §III-B]: RCS maneuver deadbands loosened to (8.7, 8.7, 17.5) mrad 15 s before the
  # burn, tightened to (2, 2, 2) mrad two minutes after burn termination.
  rcs_burn_deadband_mrad: [8.7, 8.7, 17.5]
  rcs_tight_deadband_mrad: [2.0, 2.0, 2.0]
  rcs_tightening_delay_s: 120.0
  # [Goodson00 "Maneuver Execution"]: before ME maneuvers the deadband is reduced from
  # 20 mrad to 2 mrad.
  me_deadband_mrad_before: 20.0
  me_deadband_mrad_after: 2.0

# Named alternatives to telemetry_accuracy (each overrides its keys, per kind and key).
telemetry_accuracy_models:
  simulator:
    # Calibrated on gnc_replay.sim: Roth eq. 4-5 (`gnc-replay dv-accuracy`, sigma_ODP = 0,
    # simulator truth as the navigation solution) over seeds 1000-1015 of
    # me_maneuver_otm480, rcs_tcm_otm482 and wheel_bias, with the true RCS thrust, mass and
    # accelerometer scale drawn from their stated uncertainties
    # (`python test/e2e/test_dv_montecarlo.py --calibrate DIR`; docs/dv.md). The
    # simulator lacks the error sources behind Roth's numbers (the flawed ME magnitude
    # record, thruster misalignments, plume effects), so against its truth Roth's model is
    # inflated; this one is what the Monte-Carlo NEES test uses. Not a Cassini model.
    apply_biases: true
    main_engine:
      # nav - tel = +0.136 % +- 0.044 % of the burn (n = 16): the accelerometer scale error
      # (drawn N(-0.095 %, 0.03 %)) plus the misaligned thrust's projection on the sensing
      # axis (Roth eq. 2 divides by the nominal z_pre-aim); proportional, so as a fraction.
      magnitude_bias_mm_s: 0.0
      magnitude_bias_pct: 0.136
      # ASSUMPTION: 0.2 mm/s floor (0.04 mm/s DN, k_bias residual) with the 0.044 %
      # scatter; one magnitude (2.5 m/s) cannot separate the two terms.
      magnitude_sigma_mm_s: 0.2
      magnitude_sigma_pct: 0.044
      # RA/Dec biases (-0.005 / +0.002 deg) are within their standard errors: not applied;
      # sigmas are the RMS.
      ra_normalized_bias_deg: 0.0
      ra_normalized_sigma_deg: 0.021
      dec_bias_deg: 0.0
      dec_sigma_deg: 0.0125
    rcs_maneuver:
      # The fit gives biases +0.0165 / -0.022 deg with 0.0002 deg scatter: one geometry's
      # systematic (the simulator's truth applies a held-open pulse at its mid-pulse
      # attitude; the core rotates each interval's share with its own), so the RMS is
      # the sigma and no bias is applied.
      ra_normalized_bias_deg: 0.0
      ra_normalized_sigma_deg: 0.017
      dec_bias_deg: 0.0
      dec_sigma_deg: 0.022
    rcs_other:
      # Wheel biases (n = 32): 0.0004 deg, the onboard attitude's knowledge. The magnitude
      # keeps the >= 2 % thrust calibration (the drawn thrust and mass give 1.77 %).
      ra_normalized_sigma_deg: 0.00042
      dec_sigma_deg: 0.00041
