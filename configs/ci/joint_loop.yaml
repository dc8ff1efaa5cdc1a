# CI regression suite: the fused estimate (bias KF) in the joint controller's feedback (thesis 3.3), the
# thesis's real set-up (thesis_ur5.yaml, with joint_loop's own controller and filter tuning from there),
# on the 0.2 m line. Measured with joint_loop's offset_pi controller, seeds 1-6: path RMS
# 0.809-1.051 mm = 0.145-0.188 of the baseline, path max 4.19 mm (the start, before any correction).
# Bounds: the worst seed plus about 3.5 times the seeds' spread (std 0.085 mm), and below law: integral
# (purely integral on the estimate: 1.52-1.93 mm, 0.273-0.345), so falling back to it fails.
extends: ../thesis_ur5.yaml
name: ci_joint_loop
strategy: joint_loop
trajectory:
  waypoints:
    - [0.45, -0.10, 0.25, 1.0, 0.0, 0.0, 0.0]
    - [0.45,  0.10, 0.25, 1.0, 0.0, 0.0, 0.0]
expect:
  rms_ratio_to_baseline: {max: 0.25}
  path_rms_mm: {max: 1.35}
