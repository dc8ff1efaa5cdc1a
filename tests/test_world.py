"""The true robot: what the error model does to the tool, checked against statics and a perfect robot."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import URDF

from igps_cli.config import ErrorModelConfig, RobotConfig, load_config
from igps_cli.errors import SimulationError
from igps_cli.kinematics import fk, jacobian, load_chain
from igps_cli.runner import run_scenario
from igps_cli.world import NominalDynamics, World, sample_kinematic_errors

CHAIN = load_chain(URDF)
K = [2.0e4, 2.0e4, 1.0e4, 3.0e3, None, None]
Q_HOLD = np.array([0.3, -1.2, 1.6, -1.9, -1.57, 0.0])


def _settle(world: World, nominal: NominalDynamics, q: np.ndarray, rotor: np.ndarray, seconds: float = 2.0):
    """Hold q with the drives' servo and an integrator on the motor angle, as the runner's controller does."""
    w = 2 * np.pi * 15
    J = np.array([1.5, 2.5, 0.8, 0.05, 0.03, 0.03]) + rotor
    world.set_servo_gains(J * w * w, 1.4 * J * w, CHAIN.effort_limits, rotor)
    integ = np.zeros(6)
    g = nominal.inverse_dynamics(q, np.zeros(6), np.zeros(6))
    for k in range(int(seconds * 1000)):
        if k % 8 == 0:
            qm, _ = world.motor_state()
            integ += (q - qm) * 0.008 / 0.3
            world.command(q + integ, np.zeros(6), g)
        world.step()


@pytest.mark.parametrize("payload_kg", [0.0, 2.0])
def test_gravity_sag_matches_statics(payload_kg):
    robot = RobotConfig(payload_kg=payload_kg, errors=ErrorModelConfig(stiffness_nm_per_rad=K))
    errors = sample_kinematic_errors(robot.errors, np.random.default_rng(0))
    nominal = NominalDynamics(URDF)
    with World(URDF, robot, errors, 1000.0) as world:
        world.reset(Q_HOLD)
        _settle(world, nominal, Q_HOLD, np.array(robot.errors.rotor_inertia_kgm2))
        qm, _ = world.motor_state()
        measured = world.tool_pose()[:3, 3] - fk(CHAIN, qm)[:3, 3]
        deflection = world.deflection()
    # Statics: the springs carry the gravity torque, tau = -k * deflection.
    tau_g = nominal.inverse_dynamics(Q_HOLD, np.zeros(6), np.zeros(6))
    J = jacobian(CHAIN, Q_HOLD)
    if payload_kg:
        T = fk(CHAIN, Q_HOLD)
        r = T[:3, :3] @ np.array(robot.payload_com_m)
        Jv_com = J[:3] - np.cross(r, J[3:].T).T  # velocity of the payload's centre of mass
        tau_g = tau_g + Jv_com.T @ np.array([0.0, 0.0, payload_kg * 9.81])
    stiff = np.array([k or np.inf for k in K])
    predicted_defl = -tau_g / stiff
    predicted = J[:3] @ predicted_defl
    nominal.close()
    np.testing.assert_allclose(deflection[:4], predicted_defl[:4], rtol=0.03, atol=1e-7)
    assert measured[2] < 0  # the arm sags
    np.testing.assert_allclose(measured, predicted, rtol=0.05, atol=2e-5)
    assert 0.5e-3 < np.linalg.norm(measured) < 5e-3  # millimetres, as docs/DESIGN.md's statics estimate


def test_kinematic_errors_are_seeded_and_move_the_tool():
    cfg = ErrorModelConfig(origin_sigma_mm=1.0, origin_sigma_deg=0.05)
    a = sample_kinematic_errors(cfg, np.random.default_rng(7))
    b = sample_kinematic_errors(cfg, np.random.default_rng(7))
    np.testing.assert_array_equal(a.offset_m, b.offset_m)
    robot = RobotConfig(errors=cfg)
    with World(URDF, robot, a, 1000.0) as world:
        world.reset(Q_HOLD)
        off = np.linalg.norm(world.tool_pose()[:3, 3] - fk(CHAIN, Q_HOLD)[:3, 3])
    assert 0.5e-3 < off < 2e-2


def test_a_perfect_robot_follows_a_slow_line_to_0_05_mm(tmp_path):
    cfg = load_config(
        URDF.parent.parent / "configs" / "sim_like.yaml",
        {"robot.errors.stiffness_nm_per_rad": None, "trajectory.speed_scale": 0.2},
    )
    result = run_scenario(cfg, write=False)
    assert result.metrics.path_max_mm < 0.05
    assert result.metrics.samples > 500


def test_flexibility_makes_an_error_to_correct():
    cfg = load_config(URDF.parent.parent / "configs" / "sim_like.yaml")
    result = run_scenario(cfg, write=False)
    # Thesis Table 5.7 (simulator, no correction): 0.89 mm RMS, 1.33 mm max; the same order here.
    assert 0.5 < result.metrics.path_rms_mm < 2.0
    assert 0.7 < result.metrics.path_max_mm < 2.5


def test_unstable_settings_stop_with_a_clear_message():
    cfg = load_config(
        URDF.parent.parent / "configs" / "sim_like.yaml",
        {"controller.servo_bandwidth_hz": 100.0, "robot.errors.rotor_inertia_kgm2": [0.001] * 6},
    )
    with pytest.raises(SimulationError, match=r"diverged at t = \d+\.\d+ s"):
        run_scenario(cfg, write=False)
