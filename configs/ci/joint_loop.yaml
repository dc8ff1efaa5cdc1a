# CI regression suite: the fused estimate (bias KF) in the joint controller's feedback (thesis 3.3), the
# thesis's real set-up (thesis_ur5.yaml), on the 0.2 m line. Measured, seeds 1-6: path RMS 1.52-1.93 mm =
# 0.273-0.345 of the baseline, path max 4.19-4.26 mm. Until this round the bounds were 0.1 and 0.5 mm,
# measured with an unscored, corrected start hold and exact sampling times told to the filter.
extends: ../thesis_ur5.yaml
name: ci_joint_loop
strategy: joint_loop
trajectory:
  waypoints:
    - [0.45, -0.10, 0.25, 1.0, 0.0, 0.0, 0.0]
    - [0.45,  0.10, 0.25, 1.0, 0.0, 0.0, 0.0]
expect:
  rms_ratio_to_baseline: {max: 0.5}
  path_rms_mm: {max: 2.6}
