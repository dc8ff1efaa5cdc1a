"""joint_loop's controller (issue 14): its law, its margins on the linearised loop, its step on PyBullet."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import CONFIGS

from igps_cli import config as C
from igps_cli.control import IntegralAction, OffsetFeedForwardPI

DT = 0.008


def test_the_offset_is_fed_forward_at_once_and_the_integral_takes_only_the_rest():
    law = OffsetFeedForwardPI(0.3, 0.0, 1.0, 0.02, DT)
    q_cmd, q_enc = np.full(6, 0.5), np.full(6, 0.5)
    b = np.array([2e-3, -1e-3, 0.5e-3, 0.0, 0.0, 0.0])
    # the encoders on the set-point, the estimate off by b: the motor set-point is moved by -b at once
    theta = law.motor_setpoint(q_cmd, q_enc + b, q_enc)
    assert np.allclose(theta, q_cmd - b - b * DT / 0.3)
    # once the motors have moved by -b, the estimate is on the set-point: nothing left to integrate
    law.reset()
    for _ in range(50):
        theta = law.motor_setpoint(q_cmd, q_cmd.copy(), q_cmd - b)
    assert np.allclose(theta, q_cmd - b)


def test_the_integral_stops_at_its_limit_instead_of_winding_up():
    law = OffsetFeedForwardPI(0.05, 0.0, 1.0, 0.02, DT)
    q = np.zeros(6)
    for _ in range(2000):  # an error the motors never remove (a saturated drive, an iGPS stuck)
        law.motor_setpoint(q + 0.1, q, q)
    assert np.all(law.integ == 0.02)
    # and it comes off the limit as soon as the error turns
    law.motor_setpoint(q - 0.1, q, q)
    assert np.allclose(law.integ, 0.02 - 0.1 * DT / 0.05)


def test_on_the_encoders_the_offset_law_is_the_integral_controller():
    # q_fb = q_enc: no offset to feed forward; the same integral as every other strategy's controller
    rng = np.random.default_rng(1)
    a, b = OffsetFeedForwardPI(0.3, 0.2, 1.0, 0.05, DT), IntegralAction(0.3, 0.2, DT)
    for _ in range(100):
        q_cmd, q_enc = rng.normal(size=6) * 1e-3, rng.normal(size=6) * 1e-3
        assert np.allclose(a.motor_setpoint(q_cmd, q_enc, q_enc), b.motor_setpoint(q_cmd, q_enc, q_enc))


def test_a_strategy_kf_override_is_validated_and_merged_over_the_scenario_kf():
    cfg = C.load_config(CONFIGS / "thesis_ur5.yaml", {"strategy": "joint_loop"})
    assert cfg.kf.q_bias == 1e-9  # joint_traj's, the thesis's Q
    kf = C.with_strategy_kf(cfg).kf
    assert kf.q_bias == 3e-8 and kf.model == "bias" and kf.r_igps == cfg.kf.r_igps
    # other strategies run the scenario's kf
    assert C.with_strategy_kf(C.with_overrides(cfg, {"strategy": "joint_traj"})).kf.q_bias == 1e-9
    with pytest.raises(C.ConfigError, match="q_bais"):
        C.with_overrides(cfg, {"joint_loop.kf": {"q_bais": 1e-8}})
    with pytest.raises(C.ConfigError, match="model"):
        C.with_overrides(cfg, {"joint_loop.kf": {"model": "nope"}})


def test_tune_kf_sweeps_the_filter_the_strategy_runs():
    from igps_cli.experiments.tuning import point_config, sweepable

    cfg = sweepable(C.load_config(CONFIGS / "thesis_ur5.yaml", {"strategy": "joint_loop"}))
    assert cfg.kf.q_bias == 3e-8 and cfg.strategy_options().kf is None
    point = C.with_strategy_kf(point_config(cfg, {"model": "bias", "q_bias": 1e-7}))
    assert point.kf.q_bias == 1e-7


# ------------------------------------------------------------------------------------ the margins
@pytest.fixture(scope="module")
def thesis_start():
    from igps_cli.kinematics import IkSolver, load_chain, pose_from_list, require_ik

    cfg = C.load_config(CONFIGS / "thesis_ur5.yaml")
    chain = load_chain(cfg.robot.urdf)
    ik = IkSolver(chain, cfg.robot.urdf, cfg.trajectory.ik)
    return cfg, require_ik(ik, pose_from_list(cfg.trajectory.waypoints[0]), np.array(C.HOME), "start")


#: the phase margin every channel keeps at once (from the smallest return difference, a conservative
#: measure): 30 deg, a common floor for a loop whose plant is known to a few tens of percent
MIN_PHASE_MARGIN_DEG = 30.0


def test_the_shipped_joint_loop_has_its_phase_margin_on_the_linearised_arm(thesis_start):
    from loop_model import from_scenario

    cfg, q = thesis_start
    m = from_scenario(cfg, q)
    assert m.latency_s == pytest.approx(0.030 + 0.002 + 0.0033 + 0.0125)
    margins = m.margins()
    assert margins.stable
    assert margins.phase_margin_deg >= MIN_PHASE_MARGIN_DEG
    # the worst frequency is the arm's coupled flexible mode (about 5 Hz), far above the crossover
    assert 3.0 < margins.worst_hz < 7.0 and margins.crossover_hz < 1.0
    # the offset feed-forward alone stays far from closing a loop through that mode
    assert margins.offset_loop_gain_max < 0.5


@pytest.mark.parametrize(
    "detuned",
    [{"integral_time_s": 0.05}, {"on_estimate": False, "offset_gain": 0.0, "integral_time_s": 0.05}],
    ids=["joint_loop Ti 0.05 s", "encoders Ti 0.05 s"],
)
def test_a_detuned_integral_is_unstable_on_the_model_as_on_the_simulated_arm(thesis_start, detuned):
    # Both go unstable in the simulation (5 Hz, elbow and wrist foremost); the model must say so.
    from loop_model import from_scenario

    cfg, q = thesis_start
    assert not from_scenario(cfg, q, **detuned).margins().stable


# ------------------------------------------------------------------------------ the step on PyBullet
def correction_step(overrides: dict) -> tuple[float, float, float]:
    """The arm at rest at the line's start, the filter converged; the correction starts (a step).

    Returns (overshoot of the tool's move, as a fraction of the move; 10 % settling time, s; remaining
    error / error before the step) over the 1.5 s corrected hold.
    """
    from igps_cli.io.recorder import NullRecorder
    from igps_cli.runner import Simulation

    start = [0.45, -0.25, 0.25, 1.0, 0.0, 0.0, 0.0]
    cfg = C.load_config(
        CONFIGS / "thesis_ur5.yaml",
        {
            "strategy": "joint_loop",
            "trajectory.start_settle_s": 2.0,
            "trajectory.correction_hold_s": 1.5,
            "trajectory.settle_s": 0.0,
            "trajectory.waypoints": [start, [0.45, -0.24, 0.25, 1.0, 0.0, 0.0, 0.0]],
            **overrides,
        },
    )
    sim = Simulation(cfg, NullRecorder())
    try:
        sim.run()
    finally:
        sim.close()
    p = np.array(sim.hold_trace.p_true)
    move = p[-1] - p[0]
    y = (p - p[0]) @ move / (move @ move)
    outside = np.nonzero(np.abs(y - 1.0) > 0.1)[0]
    settle_s = (outside[-1] + 1) * sim.dt_c if len(outside) else 0.0
    err = np.linalg.norm(p - np.array(start[:3]), axis=1)
    return float(y.max() - 1.0), settle_s, float(err[-1] / err[0])


#: The flexible mode (damping ratio 0.12-0.17) overshoots a position step by exp(-pi z / sqrt(1 - z^2)),
#: 0.58-0.68, whatever the controller: the bound leaves that and refuses a controller's own ringing.
MAX_STEP_OVERSHOOT = 0.8


def test_the_correction_step_settles_on_the_pybullet_arm():
    overshoot, settle_s, left = correction_step({})
    assert overshoot <= MAX_STEP_OVERSHOOT
    assert settle_s <= 0.5
    assert left < 0.15  # 7.5 mm before, about 0.6 mm after (the iGPS chain's own errors remain)


def test_a_detuned_joint_loop_fails_the_step():
    overshoot, settle_s, left = correction_step({"joint_loop.integral_time_s": 0.05})
    assert overshoot > MAX_STEP_OVERSHOOT or settle_s > 0.5


def test_a_rate_limited_feed_forward_shapes_the_step():
    overshoot, settle_s, left = correction_step({"joint_loop.offset_rate_limit_rad_s": 0.02})
    assert overshoot < 0.1 and left < 0.15


def test_tune_kf_of_two_strategies_in_one_folder_does_not_share_points():
    from igps_cli.experiments.tuning import _key

    cfg = C.load_config(CONFIGS / "ci" / "joint_traj.yaml")
    point = {"model": "bias", "q_bias": 1e-8}
    other = C.with_overrides(cfg, {"strategy": "joint_loop"})
    assert _key(cfg, point, 1) != _key(other, point, 1)
    assert _key(cfg, point, 1) == _key(C.load_config(CONFIGS / "ci" / "joint_traj.yaml"), point, 1)
    assert _key(cfg, point, 1) != _key(cfg, point, 2)
