# Physical-UR5-like preset: the thesis's real robot (Table 5.10: no correction 8.69 mm max / 4.90 mm RMS).
# Its sizes follow from that outcome, not from a measurement of the thesis's robot: the stiffness,
# payload and kinematic errors below are plausible values, picked so that the uncorrected baseline is the
# order of Table 5.10's 4.90 mm RMS (docs/DESIGN.md: "A baseline of about 4.9 mm RMS is reachable with
# such values"); it comes out at 5.37 mm.
# On top of the flexible joints (see sim_like.yaml):
#   payload 2 kg at the tool: a gripper carrying the two i5 probes of the thesis's set-up (Fig. 4.2);
#   kinematic errors of an arm used without its factory calibration: joint-origin offsets of 1-2 mm and
#   0.01-0.2 deg per joint (drawn once with sigma 1.5 mm / 0.12 deg and written out here, so every seed
#   runs the same robot; uncalibrated UR arms are 1-2 mm off their DH model at the tool and more without
#   the factory calibration).
name: physical_like
seed: 1
strategy: none
robot:
  model: ur5                # the thesis's arm, robots/ur5.urdf (--set robot.model=ur10e: another UR)
  payload_kg: 2.0
  errors:
    stiffness_nm_per_rad: [2.0e+4, 2.0e+4, 1.0e+4, 3.0e+3, null, null]
    origin_offset_mm:
      - [2.17, -1.34, 1.10]
      - [0.01, 1.28, 0.24]
      - [1.23, 1.21, 0.33]
      - [1.46, -1.11, 0.89]
      - [-1.07, -1.13, 1.97]
      - [-0.10, 0.77, -0.16]
    origin_offset_deg:
      - [0.101, -0.068, 0.105]
      - [-0.029, 0.195, -0.191]
      - [-0.142, 0.131, -0.014]
      - [0.145, 0.031, 0.027]
      - [0.058, -0.009, -0.067]
      - [-0.126, 0.084, -0.027]
trajectory:
  mode: waypoints
  waypoints:
    - [0.45, -0.25, 0.25, 1.0, 0.0, 0.0, 0.0]
    - [0.45,  0.25, 0.25, 1.0, 0.0, 0.0, 0.0]
  max_tool_speed_m_s: 0.1
sensors:
  igps:
    preset: igps
    # Idealised integration (the question this preset answers: what can a correction structure do when
    # the sensor is only noisy?): the filter is told each reading's true sampling time, the sensor
    # frame and the probe-to-tool0 offset are exact, a moving probe has no dynamic lag. The iGPS's
    # rate, noise and latency stay the preset's (the 30 ms latency is an argument: docs/thesis.md).
    # configs/thesis_ur5.yaml has the chain as it was.
    stamp: sampled
    dynamic_lag_s: 0.0
    calibration_sigma_mm: 0.0
    calibration_sigma_deg: 0.0
    tool_offset_sigma_mm: 0.0
    tool_offset_sigma_deg: 0.0
kf: {model: bias}
