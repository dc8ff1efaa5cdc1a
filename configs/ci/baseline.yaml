# CI regression suite (igps batch configs/ci): the physical-like UR5 on a 0.2 m line, no correction.
# Guards the error model itself: if the baseline drifts, every ratio below means something else.
# Measured (seed 1): path RMS 5.58 mm, path max 7.66 mm; seeds 1-6 agree within 0.01 mm.
extends: ../physical_like.yaml
name: ci_baseline
strategy: none
trajectory:
  waypoints:
    - [0.45, -0.10, 0.25, 1.0, 0.0, 0.0, 0.0]
    - [0.45,  0.10, 0.25, 1.0, 0.0, 0.0, 0.0]
expect:
  path_rms_mm: {min: 4.5, max: 6.5}
  path_max_mm: {max: 9.0}
