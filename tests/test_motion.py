"""The thesis's three input modes through whole runs: joints (OMPL around obstacles), poses, waypoints."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import CONFIGS, SHORT, invoke, write_yaml

from igps_cli.config import load_config
from igps_cli.errors import PlanningError
from igps_cli.io.readers import read_joint_states
from igps_cli.runner import make_scene, run_scenario


@pytest.fixture(scope="module")
def obstacle_run(tmp_path_factory):
    cfg = load_config(CONFIGS / "obstacle.yaml")
    return run_scenario(cfg, out_dir=tmp_path_factory.mktemp("obst"))


def test_planner_goes_around_the_obstacle_and_the_true_robot_never_touches_it(obstacle_run):
    cfg = obstacle_run.config
    start, goal = np.array(cfg.trajectory.start_joints), np.array(cfg.trajectory.joints[0])
    with make_scene(cfg) as scene:
        # The straight joint-space move is blocked ...
        assert scene.first_invalid(np.array([start, goal]), 0.005) is not None
        # ... the executed plan is not, densely re-checked on the trajectory as logged.
        desired = read_joint_states(obstacle_run.run_dir / "log.mcap", "/joint_states/desired")
        assert scene.first_invalid(desired.position, 0.005) is None
        true = read_joint_states(obstacle_run.run_dir / "log.mcap", "/joint_states/true")
        assert all(scene.is_valid(q) for q in true.position[::5])
    tr = obstacle_run.summary.trajectory
    assert tr.planners == ["RRTConnect"]
    assert tr.obstacles == 1 and tr.obstacle_contacts == 0  # PyBullet contact points, every control tick
    assert tr.planning_time_s > 0 and tr.path_length_rad > np.abs(goal - start).sum() / 2


def test_joint_moves_without_obstacles_go_straight(tmp_path):
    data = {
        **SHORT,
        "trajectory": {
            "mode": "joints",
            "start_joints": [0.0, -1.57, 1.57, -1.57, -1.57, 0.0],
            "joints": [[0.3, -1.4, 1.4, -1.57, -1.57, 0.0], [0.0, -1.57, 1.57, -1.57, -1.57, 0.0]],
            "settle_s": 0.3,
            "start_settle_s": 0.3,
        },
    }
    r = run_scenario(load_config(write_yaml(tmp_path / "j.yaml", data)), write=False)
    assert r.summary.trajectory.planners == ["direct", "direct"]
    assert len(r.metrics.target_position_mm) == 2


def test_poses_mode_quaternions_rpy_and_the_thesis_poses_file_agree(tmp_path):
    quat = [[0.45, -0.10, 0.30, 1.0, 0.0, 0.0, 0.0], [0.40, 0.10, 0.30, 1.0, 0.0, 0.0, 0.0]]
    rpy = [[0.45, -0.10, 0.30, np.pi, 0.0, 0.0], [0.40, 0.10, 0.30, np.pi, 0.0, 0.0]]
    poses_file = tmp_path / "poses.txt"
    poses_file.write_text(
        "# x y z rx ry rz w (thesis format)\n" + "\n".join(" ".join(map(str, p)) for p in quat)
    )
    results = []
    for i, traj in enumerate(({"waypoints": quat}, {"waypoints": rpy}, {"poses_file": "poses.txt"})):
        data = {**SHORT, "trajectory": {"mode": "poses", **traj, "settle_s": 0.3, "start_settle_s": 0.3}}
        results.append(run_scenario(load_config(write_yaml(tmp_path / f"p{i}.yaml", data)), write=False))
    a, b, c = (r.metrics.target_position_mm for r in results)
    assert a == b == c and len(a) == 1  # the run starts at pose 0, one target left


@pytest.mark.parametrize(
    ("trajectory", "message"),
    [
        (
            {"obstacles": [{"kind": "box", "position_m": [0.49, 0.11, 0.43], "size_m": [0.2, 0.2, 0.2]}]},
            "start state",
        ),
        (
            {
                "obstacles": [
                    {
                        "kind": "box",
                        "name": "wall",
                        "position_m": [0.30, 0.45, 0.43],
                        "size_m": [0.3, 0.3, 0.3],
                    }
                ]
            },
            "target 0.*collides",
        ),
    ],
)
def test_planning_errors_exit_2_with_the_reason(tmp_path, trajectory, message):
    data = {
        **SHORT,
        "trajectory": {
            "mode": "joints",
            "start_joints": [0.0, -1.57, 1.57, -1.57, -1.57, 0.0],
            "joints": [[1.2, -1.57, 1.57, -1.57, -1.57, 0.0]],
            **trajectory,
        },
    }
    path = write_yaml(tmp_path / "e.yaml", data)
    with pytest.raises(PlanningError, match=message):
        run_scenario(load_config(path), write=False)
    r = invoke("run", str(path), "--quiet", "--out", str(tmp_path / "runs"))
    assert r.returncode == 2 and "Traceback" not in r.stderr
    # A colliding start or target is refused before anything is written (igps_cli.preflight); a misspelt
    # planner is too, by validation (tests/test_validation2.py).
    assert "trajectory." in r.stderr and "collides" in r.stderr, r.stderr
    assert not (tmp_path / "runs").exists()


def test_a_waypoint_path_through_an_obstacle_is_refused(tmp_path):
    data = {
        **SHORT,
        "trajectory": {
            **SHORT["trajectory"],
            "obstacles": [{"kind": "sphere", "position_m": [0.45, 0.0, 0.25], "size_m": [0.03]}],
        },
    }
    with pytest.raises(PlanningError, match="collides"):
        run_scenario(load_config(write_yaml(tmp_path / "w.yaml", data)), write=False)
