# CI regression suite: correction in the joint trajectory (thesis 3.2), the thesis's real set-up
# (thesis_ur5.yaml: arrival-stamped iGPS, calibration and tool-offset errors, 0.138 s driver delay), on the
# 0.2 m line. Measured, seeds 1-6: path RMS 1.77-2.02 mm = 0.317-0.362 of the baseline, path max 4.29 mm
# (the start: the correction starts with the motion); sensor-measured RMS 1.76-1.95 mm. On this short
# line the start transient weighs more than on the 0.5 m line (24 % there). The bound is not 0.1: no
# start hold hides the transient, and the filter is not told the readings' exact sampling times.
extends: ../thesis_ur5.yaml
name: ci_joint_traj
strategy: joint_traj
trajectory:
  waypoints:
    - [0.45, -0.10, 0.25, 1.0, 0.0, 0.0, 0.0]
    - [0.45,  0.10, 0.25, 1.0, 0.0, 0.0, 0.0]
joint_traj: {setpoint_hz: 10.0, gain: 1.0, reference: sensor_offset}
expect:
  rms_ratio_to_baseline: {max: 0.5}
  path_max_mm: {max: 5.5}
  sensor_path_rms_mm: {max: 2.6}
