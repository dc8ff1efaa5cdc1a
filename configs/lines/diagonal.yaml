# A line nobody tuned on (a check of the joint-loop tuning): the thesis's set-up
# (thesis_ur5.yaml, which says where each value comes from), a 0.47 m diagonal rising through the workspace.
#   igps compare configs/lines/diagonal.yaml --seeds 3
extends: ../thesis_ur5.yaml
name: line_diagonal
strategy: joint_loop
trajectory:
  waypoints:
    - [0.35, -0.25, 0.20, 1.0, 0.0, 0.0, 0.0]
    - [0.55,  0.15, 0.35, 1.0, 0.0, 0.0, 0.0]
