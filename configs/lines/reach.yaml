# A line nobody tuned on: the thesis's set-up (thesis_ur5.yaml), 0.3 m straight out along x,
# so the shoulder's gravity load and its spring's deflection grow along the line.
#   igps compare configs/lines/reach.yaml --seeds 3
extends: ../thesis_ur5.yaml
name: line_reach
strategy: joint_loop
trajectory:
  waypoints:
    - [0.30, 0.10, 0.30, 1.0, 0.0, 0.0, 0.0]
    - [0.60, 0.10, 0.30, 1.0, 0.0, 0.0, 0.0]
