# The same robot and line as joint_traj.yaml at 0.5 m/s, with a filter tuned to follow (a q_bias that
# lets the offset move, a faster integral in the joint controller): where the error changes during the
# motion, feedback in the joint control loop (thesis 3.3) beats the 10 Hz trajectory correction.
#   igps compare configs/fast_line.yaml
extends: physical_like.yaml
name: fast_line
strategy: joint_loop
trajectory:
  speed_scale: 1.0
  max_tool_speed_m_s: 0.5
controller:
  integral_time_s: 0.1
kf:
  model: bias
  q_bias: 1.0e-8
