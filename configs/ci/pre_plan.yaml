# CI regression suite: correction before motion planning (thesis 3.1), the thesis's real set-up
# (thesis_ur5.yaml: targets 0.1 m apart, joint moves between them as MoveIt's PoseMoveInterface), on the
# 0.2 m line. Measured, seeds 1-6: path RMS 2.99-3.06 mm = 0.536-0.549 of the baseline, scored against
# the user's line (not against the corrected command, which would hide the uncorrected first
# target: 1.50 mm that way); target errors 7.34 mm at the first target (nothing measured yet, so
# uncorrected, as the baseline's 7.45 mm). target_error_mm bounds that largest one: it guards against a
# correction that makes things worse; the RMS bounds carry the regression check.
extends: ../thesis_ur5.yaml
name: ci_pre_plan
strategy: pre_plan
trajectory:
  waypoints:
    - [0.45, -0.10, 0.25, 1.0, 0.0, 0.0, 0.0]
    - [0.45,  0.10, 0.25, 1.0, 0.0, 0.0, 0.0]
expect:
  path_rms_mm: {max: 4.0}
  rms_ratio_to_baseline: {max: 0.7}
  target_error_mm: {max: 8.5}
