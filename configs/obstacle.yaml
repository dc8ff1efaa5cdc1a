# Collision-free planning (thesis 2.4, MoveIt's JointMoveInterface): two joint targets on either side of a
# box standing in the way of the straight joint-space move. OMPL (RRTConnect) plans around it on the
# nominal robot; the true robot executes the plan and never touches the box (the run counts contacts).
#   igps run configs/obstacle.yaml       (summary.json: trajectory.planners, obstacle_contacts)
extends: sim_like.yaml
name: obstacle
strategy: none
trajectory:
  mode: joints
  start_joints: [-1.2, -1.3, 1.7, -1.97, -1.57, 0.0]
  joints:
    - [1.2, -1.3, 1.7, -1.97, -1.57, 0.0]
  speed_scale: 0.5
  max_tool_speed_m_s: null
  planner: {name: RRTConnect, simplify: true}
  obstacles:
    - {kind: box, name: pillar, position_m: [0.45, 0.0, 0.20], size_m: [0.10, 0.10, 0.40]}
