# Kalman-filter tuning on the physical-like robot with the filter in the joint control loop (thesis 5.2.4:
# measure R, then tune Q). `igps tune-kf configs/tune_joint_loop.yaml` sweeps the grid below; every point
# is a full closed-loop run. `--search 12` runs an Optuna search over the same ranges instead.
extends: physical_like.yaml
name: tune_joint_loop
strategy: joint_loop
kf:
  model: bias
  q: 1.0e-6          # the thesis's Q
  q_bias: 1.0e-9
  r_encoder: 1.0e-9  # thesis Table 5.6
  r_igps: 1.0e-6
tune:
  q: "1e-10:1e-4:4"        # joint-angle random walk: the thesis's Q
  q_bias: "1e-11:1e-7:5"   # how fast the offset the iGPS sees may drift (bias model only)
  model: [bias, thesis]
