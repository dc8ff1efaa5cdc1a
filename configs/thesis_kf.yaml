# The thesis's own filter (Table 5.6): state = joint angles, H = I for encoder and iGPS-IK angles,
# R_encoder = 1e-9, R_igps = 1e-6, Q = 1e-6. The encoder is trusted a thousand times more, so the fused
# value sits on the encoder reading and what the encoders cannot see (the sag of the flexible joints,
# the kinematic errors) stays uncorrected. Compare with configs/joint_traj.yaml (kf.model: bias).
#   igps compare configs/thesis_kf.yaml
extends: physical_like.yaml
name: thesis_kf
strategy: joint_loop
kf:
  model: thesis
  q: 1.0e-6
  r_encoder: 1.0e-9
  r_igps: 1.0e-6
