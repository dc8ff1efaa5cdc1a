# A line nobody tuned on: the thesis's set-up (thesis_ur5.yaml), 0.3 m straight down at up to
# 0.25 m/s (the other lines run at 0.1 m/s), where the error changes fastest along the path.
#   igps compare configs/lines/vertical_fast.yaml --seeds 3
extends: ../thesis_ur5.yaml
name: line_vertical_fast
strategy: joint_loop
trajectory:
  speed_scale: 1.0
  max_tool_speed_m_s: 0.25
  waypoints:
    - [0.45, -0.05, 0.45, 1.0, 0.0, 0.0, 0.0]
    - [0.45, -0.05, 0.15, 1.0, 0.0, 0.0, 0.0]
