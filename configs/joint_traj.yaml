# The thesis's headline experiment (section 5.4, Table 5.10): a UR5 drives a 0.5 m straight line while
# the iGPS pose, turned into joint angles by IK and fused with the encoders in a Kalman filter, corrects
# the joint trajectory at 10 Hz. Robot and iGPS chain as the thesis had them (thesis_ur5.yaml explains
# every value: arrival-stamped readings 30 ms old, frame set up at the base, the robot driver's delay);
# the correction starts with the motion, and the score is the distance to the line the user asked for.
#   igps compare configs/joint_traj.yaml      runs all four strategies on this robot and path.
extends: thesis_ur5.yaml
name: joint_traj
strategy: joint_traj
kf:
  model: bias               # encoder angles + a slowly varying offset only the iGPS sees (docs/thesis.md)
joint_traj:
  setpoint_hz: 10.0         # MoveIt's trajectory point spacing (thesis 4.2.2)
  gain: 1.0
  reference: sensor_offset  # (fused arm angles) - (encoder angles): what the encoders cannot see
  form: accumulate          # the converging form of thesis Eq. 3.4-3.5 (docs/DESIGN.md)
