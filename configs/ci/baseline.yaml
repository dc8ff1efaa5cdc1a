# CI regression suite (igps batch configs/ci): the thesis's real set-up (thesis_ur5.yaml) on a 0.2 m line,
# no correction. Guards the error model itself: if the baseline drifts, every ratio below means something
# else. Measured, seeds 1-6: path RMS 5.58 mm (all seeds within 0.01 mm: the robot is fixed), path max
# 7.66 mm; as the iGPS saw it (sensor-measured): RMS 5.20-6.15 mm, the seeds' calibration draws differ.
extends: ../thesis_ur5.yaml
name: ci_baseline
strategy: none
trajectory:
  waypoints:
    - [0.45, -0.10, 0.25, 1.0, 0.0, 0.0, 0.0]
    - [0.45,  0.10, 0.25, 1.0, 0.0, 0.0, 0.0]
expect:
  path_rms_mm: {min: 4.5, max: 6.5}
  path_max_mm: {max: 9.0}
  sensor_path_rms_mm: {min: 4.0, max: 7.5}
