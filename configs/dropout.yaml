# Line-of-sight loss: no iGPS readings for 1.5 s in the middle of a line along x, where the arm stretches
# out and the gravity sag it corrects changes. No strategy stops or jumps; the error grows during the
# outage (the filter carries on from the encoders, its offset frozen) and recovers after.
#   igps compare configs/dropout.yaml --strategies none,joint_traj,joint_loop
extends: physical_like.yaml
name: dropout
strategy: joint_loop
trajectory:
  waypoints:
    - [0.30, 0.10, 0.25, 1.0, 0.0, 0.0, 0.0]
    - [0.70, 0.10, 0.25, 1.0, 0.0, 0.0, 0.0]
  start_settle_s: 1.5
  settle_s: 1.5
sensors:
  igps:
    dropouts:
      - {start_s: 2.5, end_s: 4.0}
kf: {model: bias}
