# The thesis's headline experiment (section 5.4, Table 5.10): a UR5 drives a 0.5 m straight line while
# the iGPS pose, turned into joint angles by IK and fused with the encoders in a Kalman filter, corrects
# the joint trajectory at 10 Hz. The robot is the physical-like preset (physical_like.yaml explains its
# error model): without correction about 5 mm RMS path error, as the thesis's real UR5.
#   igps compare configs/joint_traj.yaml      runs all four strategies on this robot and path.
name: joint_traj
seed: 1
strategy: joint_traj
robot:
  urdf: ../robots/ur5.urdf
  payload_kg: 2.0
  errors:
    stiffness_nm_per_rad: [2.0e+4, 2.0e+4, 1.0e+4, 3.0e+3, null, null]
    origin_offset_mm:
      - [2.17, -1.34, 1.10]
      - [0.01, 1.28, 0.24]
      - [1.23, 1.21, 0.33]
      - [1.46, -1.11, 0.89]
      - [-1.07, -1.13, 1.97]
      - [-0.10, 0.77, -0.16]
    origin_offset_deg:
      - [0.101, -0.068, 0.105]
      - [-0.029, 0.195, -0.191]
      - [-0.142, 0.131, -0.014]
      - [0.145, 0.031, 0.027]
      - [0.058, -0.009, -0.067]
      - [-0.126, 0.084, -0.027]
trajectory:
  mode: waypoints
  waypoints:
    - [0.45, -0.25, 0.25, 1.0, 0.0, 0.0, 0.0]
    - [0.45,  0.25, 0.25, 1.0, 0.0, 0.0, 0.0]
  max_tool_speed_m_s: 0.1
sensors:
  igps: {preset: igps}
kf: {model: bias}
joint_traj:
  setpoint_hz: 10.0           # MoveIt's trajectory point spacing (thesis 4.2.2)
  gain: 1.0
  reference: sensor_offset    # (fused arm angles) - (encoder angles): what the encoders cannot see
