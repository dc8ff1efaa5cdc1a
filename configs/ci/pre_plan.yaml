# CI regression suite: correction before motion planning (thesis 3.1), targets 5 cm apart on the 0.2 m line.
# Measured (seed 1): path RMS 1.50 mm = 0.27 of the baseline; target errors 7.33 mm at the first target
# (nothing measured yet, so uncorrected, as the baseline's 7.45 mm) then 0.44, 0.41, 0.40 mm.
# target_error_mm bounds the largest target error, i.e. the first one: it guards against a correction that
# makes things worse; the RMS bounds carry the regression check. Seeds 1-6 agree within 0.01 mm.
extends: ../physical_like.yaml
name: ci_pre_plan
strategy: pre_plan
trajectory:
  waypoints:
    - [0.45, -0.10, 0.25, 1.0, 0.0, 0.0, 0.0]
    - [0.45,  0.10, 0.25, 1.0, 0.0, 0.0, 0.0]
expect:
  path_rms_mm: {max: 2.5}
  rms_ratio_to_baseline: {max: 0.4}
  target_error_mm: {max: 8.5}
