"""The UR family: robot.model picks the arm's URDF, IK, speed limits and scales the UR5-stated error model."""

from __future__ import annotations

import json

import pytest
from conftest import CONFIGS, invoke

from igps_cli.config import ConfigError, load_config, validate_dict, with_overrides
from igps_cli.ur_models import MODELS, torque_ratio


def test_the_default_is_the_thesis_ur5_unchanged():
    cfg = load_config(CONFIGS / "joint_traj.yaml")
    assert cfg.robot.model == "ur5" and cfg.robot.urdf.name == "ur5.urdf"
    assert cfg.robot.errors.stiffness_nm_per_rad == [2.0e4, 2.0e4, 1.0e4, 3.0e3, None, None]
    assert cfg.trajectory.velocity_limits_rad_s == [3.15, 3.15, 3.15, 3.2, 3.2, 3.2]


def test_another_model_gets_its_urdf_limits_and_a_scaled_drive_train():
    ur5 = load_config(CONFIGS / "joint_traj.yaml")
    cfg = load_config(CONFIGS / "joint_traj.yaml", {"robot.model": "ur10e"})
    assert cfg.robot.urdf.name == "ur10e.urdf"
    assert cfg.trajectory.velocity_limits_rad_s == pytest.approx(MODELS["ur10e"].velocity_rad_s)
    ratio = torque_ratio("ur10e")
    assert ratio == pytest.approx((2.2, 2.2, 1.0, 2.0, 2.0, 2.0))
    for key in ("stiffness_nm_per_rad", "damping_nms_per_rad", "rotor_inertia_kgm2"):
        base, scaled = getattr(ur5.robot.errors, key), getattr(cfg.robot.errors, key)
        assert scaled == [
            None if b is None else pytest.approx(b * r) for b, r in zip(base, ratio, strict=True)
        ]
    assert cfg.robot.errors.reference_model == "ur10e"
    # the kinematic errors and the payload are the arm's mounting and tooling, not its size: unchanged
    assert cfg.robot.errors.origin_offset_mm == ur5.robot.errors.origin_offset_mm
    # a variant back to the UR5 derives everything again (scaled once, not twice)
    back = with_overrides(cfg, {"robot.model": "ur5"})
    assert back.robot.urdf == ur5.robot.urdf
    assert back.robot.errors.stiffness_nm_per_rad == pytest.approx(ur5.robot.errors.stiffness_nm_per_rad)
    assert back.trajectory.velocity_limits_rad_s == ur5.trajectory.velocity_limits_rad_s


def test_the_default_path_scales_with_reach():
    cfg = validate_dict({"robot": {"model": "ur3"}}, "t.yaml")
    pose, end = cfg.trajectory.waypoints  # two: the run starts at the first (one pose is no motion)
    assert pose[:3] == pytest.approx([0.40 * 0.5 / 0.85, -0.20 * 0.5 / 0.85, 0.30 * 0.5 / 0.85])
    assert end[:3] == pytest.approx([0.40 * 0.5 / 0.85, 0.0, 0.30 * 0.5 / 0.85])


def test_a_urdf_of_another_model_is_refused():
    with pytest.raises(ConfigError, match="urdf is robots/ur5.urdf but model is ur3"):
        validate_dict(
            {"robot": {"model": "ur3", "urdf": str(CONFIGS.parent / "robots" / "ur5.urdf")}}, "t.yaml"
        )


def test_ur10e_runs_the_headline_scenario_under_every_builtin_strategy(tmp_path):
    # configs/joint_traj.yaml on a UR10e, its line shortened to 0.2 m to keep the test short
    r = invoke(
        "compare",
        str(CONFIGS / "joint_traj.yaml"),
        "--set",
        "robot.model=ur10e",
        "--set",
        "trajectory.waypoints=[[0.45, -0.1, 0.25, 1, 0, 0, 0], [0.45, 0.1, 0.25, 1, 0, 0, 0]]",
        "--set",
        "trajectory.start_settle_s=0.5",
        "--jobs",
        "2",
        "--json",
        "--out",
        str(tmp_path),
    )
    assert r.returncode == 0, r.stderr
    rows = {row["strategy"]: row for row in json.loads(r.stdout)["rows"]}
    assert set(rows) == {"none", "pre_plan", "joint_traj", "joint_loop"}
    assert all(not row["errors"] for row in rows.values())
    none = rows["none"]["path_rms_mm"][0]  # mean, std
    assert 0 < rows["joint_traj"]["path_rms_mm"][0] < none  # the correction corrects the big arm too
    (run,) = tmp_path.glob("*/joint_traj-joint_traj-*/scenario.yaml")
    assert "ur10e.urdf" in run.read_text()


@pytest.mark.parametrize("model", list(MODELS))
def test_every_model_runs_a_short_line_closed_loop(model):
    from conftest import SHORT

    from igps_cli.runner import run_scenario

    s = MODELS[model].reach_m / MODELS["ur5"].reach_m  # the 0.2 m line, scaled to the arm's reach
    line = [[0.45 * s, y * s, 0.25 * s, 1.0, 0.0, 0.0, 0.0] for y in (-0.10, 0.10)]
    robot = {k: v for k, v in SHORT["robot"].items() if k != "urdf"}
    data = {
        **SHORT,
        "strategy": "joint_traj",
        "robot": {**robot, "model": model},
        "trajectory": {**SHORT["trajectory"], "waypoints": line},
    }
    result = run_scenario(validate_dict(data, f"{model}.yaml"), write=False)
    m = result.metrics
    assert result.status == "complete"
    assert 0 < m.path_rms_mm < 5.0, f"{model}: {m.path_rms_mm:.3f} mm"  # stable springs, a working IK
