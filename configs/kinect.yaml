# The physical-like robot with the thesis's camera instead of the iGPS (Table 5.1: Kinect + ViSP,
# 10-30 Hz, 7.9 mm RMS static): the same structures, a sensor forty times noisier.
#   igps compare configs/kinect.yaml
extends: physical_like.yaml
name: kinect
strategy: joint_traj
sensors:
  igps:
    preset: kinect          # 20 Hz, 7.9 mm RMS, 1 deg, 50 ms latency
kf:
  model: bias
  r_igps: 1.0e-3            # the IK angles of a 7.9 mm sensor are ~1e-3 rad noisy on a 0.5 m arm
