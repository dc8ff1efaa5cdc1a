# The thesis's real set-up (sections 4.2, 5.3, 5.4; Tables 5.8 and 5.10): the physical-like UR5 with the
# iGPS measurement chain as the thesis had it, the correction starting with the motion. Each value has
# its source or argument beside it. Two follow from the thesis's outcome rather than from a source:
# kf.model: bias (below: chosen because the real UR5 reached 24 %, so what ran must have let the iGPS
# through) and the robot of physical_like.yaml (sized so that its uncorrected baseline is the order of
# Table 5.10's 4.90 mm RMS). Compare in the sensor-measured metric (the thesis names no reference
# instrument: its errors were measured by the iGPS).
#   igps compare configs/thesis_ur5.yaml --seeds 3
extends: physical_like.yaml   # the robot: flexible joints, 2 kg payload, uncalibrated joint origins
name: thesis_ur5
strategy: joint_traj
sensors:
  igps:
    preset: igps
    # Every value the idealised physical_like.yaml switched off, back as the thesis had it (they are
    # the igps preset's, restated here because this file extends that one):
    stamp: arrival              # tf stamped on arrival; Table 5.6: delta_igps = 0 (the filter is not told)
    latency_s: 0.030            # an argument, not a source: one 25 ms beam rotation at 40 Hz + position
                                # engine, server, network, tf (the thesis's 0.3 ms is no latency:
                                # docs/thesis.md)
    time_sync_error_s: 0.0      # nothing beyond stamping on arrival
    dynamic_lag_s: 0.0033       # Wang et al. 2011 (thesis ref [21]): mean 3-4 mm at 1 m/s, systematic
    calibration_pivot: robot_base   # thesis 4.2: the reference frame set up with the i6 probe at the robot
    calibration_sigma_mm: 0.2   # per probed point 0.2 mm (Table 5.1), per axis
    calibration_sigma_deg: 0.02 # 0.2 mm over the ~0.5 m the probed points spread: 4e-4 rad per axis
    tool_offset_sigma_mm: 0.2   # the i5 frame-of-frames -> tool0 offset, measured with the same system
    tool_offset_sigma_deg: 0.02
kf:
  # Chosen from the thesis's outcome, not from its text: the thesis's own filter (Table 5.6,
  # configs/thesis_kf.yaml; state = joint angles, no offset state) keeps its output on the encoders
  # (K_igps ~ 1e-3) and leaves joint_traj at the baseline, yet its real UR5 reached 24 %: what ran must
  # have let the iGPS through. The bias model is a filter that does, with the thesis's Q (1e-6) and R
  # (1e-9 encoders, 1e-6 iGPS); its offset state's q_bias (default 1e-9) is igps's, not the thesis's.
  model: bias
joint_traj:
  setpoint_hz: 10.0           # MoveIt's trajectory point spacing, 0.1-0.2 s (thesis 4.2.2)
  reference: sensor_offset    # docs/thesis.md "The thesis's equation forms": desired_minus_measured
  form: accumulate            # the converging form (docs/DESIGN.md); as printed it alternates for ever
  gain: 1.0
  # Eq. 3.5: the error measured at point i corrects point i+1 (one 0.1 s set-point period later); the
  # UR driver then streams it with servoj, lookahead_time 0.03 s over 0.008 s periods (ur_modern_driver's
  # defaults): 0.1 + 0.03 + 0.008 s.
  delay_s: 0.138
joint_loop:
  # The joint-loop controller (docs/joint-loop.md): the filter's offset estimate fed
  # forward into the motor set-point, PI on the estimate (Ti 0.3 s, no P) with anti-windup.
  law: offset_pi
  integral_time_s: 0.3
  proportional_gain: 0.0
  # Its own filter tuning, chosen by
  #   igps tune-kf configs/joint_traj.yaml --strategy joint_loop --q-bias 1e-9:1e-7:5 --model bias,bias_rate --seeds 3
  # (seeds 1-3, path RMS of bias: q_bias 1e-9 0.956 mm, 3.2e-9 0.812, 1e-8 0.722, 3.2e-8 0.696, 1e-7 0.762;
  # bias_rate is ahead at low q_bias, 0.808 at 1e-9, but at its best, 0.691 at 3.2e-8, within 0.005 mm of
  # bias's best, so the simpler model). joint_traj keeps the kf section above (q_bias at its default
  # 1e-9): at its own best in the same sweep (q_bias 3.2e-8) it reaches 1.094 mm (docs/joint-loop.md).
  kf: {q_bias: 3.0e-8}
pre_plan:
  # "a sequence of poses along a straight line" (thesis 5.3): the count is not stated. 0.1 m apart on the
  # 0.5 m line (6 poses), a hand-written poses2.txt. With joint moves between poses the spacing decides the
  # result (docs/thesis.md: 0.05 m gives 23 %, 0.25 m 171 % of the baseline); this is a guess, said as one.
  target_spacing_m: 0.1
  between_targets: joint      # PoseMoveInterface (thesis 5.3): a joint move to each pose, not a line
  settle_s: 0.5               # at rest before measuring (the robot stops at each MoveIt goal)
  average_window_s: 0.25      # 10 readings at 40 Hz averaged
