# CI regression suite: the fused estimate (bias KF) in the joint controller's feedback (thesis 3.3).
# Measured (seed 1): path RMS 0.18 mm = 0.032 of the baseline, path max 0.60 mm;
# over seeds 1-6: RMS 0.17-0.25 mm, ratio 0.031-0.045. Bounds leave 2x margin or more.
extends: ../physical_like.yaml
name: ci_joint_loop
strategy: joint_loop
trajectory:
  waypoints:
    - [0.45, -0.10, 0.25, 1.0, 0.0, 0.0, 0.0]
    - [0.45,  0.10, 0.25, 1.0, 0.0, 0.0, 0.0]
expect:
  rms_ratio_to_baseline: {max: 0.1}
  path_rms_mm: {max: 0.5}
