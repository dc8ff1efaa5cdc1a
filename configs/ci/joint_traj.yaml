# CI regression suite: correction in the joint trajectory (thesis 3.2) on the 0.2 m line.
# Measured (seed 1): path RMS 0.12 mm = 0.022 of the baseline's 5.58 mm, path max 0.50 mm;
# over seeds 1-6: ratio 0.020-0.035, max 0.40-0.52 mm. Bounds leave about 3x and 2x margin.
extends: ../physical_like.yaml
name: ci_joint_traj
strategy: joint_traj
trajectory:
  waypoints:
    - [0.45, -0.10, 0.25, 1.0, 0.0, 0.0, 0.0]
    - [0.45,  0.10, 0.25, 1.0, 0.0, 0.0, 0.0]
joint_traj: {setpoint_hz: 10.0, gain: 1.0, reference: sensor_offset}
expect:
  rms_ratio_to_baseline: {max: 0.1}
  path_max_mm: {max: 1.0}
