"""Planning scene (pybullet) and OMPL joint-space planning, with the real libraries (no mocks)."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pybullet as p
import pytest

from igps_cli.errors import IgpsError
from igps_cli.planning import (
    ANYTIME_PLANNERS,
    PLANNERS,
    PlanningError,
    plan_joint_path,
    resolve_planner,
)
from igps_cli.scene import Obstacle, PlanningScene

URDF = Path(__file__).resolve().parents[1] / "robots" / "ur5.urdf"
HOME = np.array([0.0, -1.57, 1.57, -1.57, -1.57, 0.0])
ZERO = np.zeros(6)
FOLDED_PLUS = np.array([0.0, -1.57, 3.1, 0.0, 0.0, 0.0])
FOLDED_MINUS = np.array([0.0, -1.57, -3.1, 0.0, 0.0, 0.0])
# Blocked problem: swing the arm from one side to the other; the wall stands in the straight sweep.
A = np.array([-1.2, -1.2, 1.4, -1.77, -1.57, 0.0])
B = np.array([1.2, -1.2, 1.4, -1.77, -1.57, 0.0])
WALL = Obstacle("box", (0.6, 0.05, 0.25), (0.12, 0.3, 0.5), name="wall")
# A small box on the circle that the upper arm's proximal end cap sweeps at pan = 0 whatever the other
# joints do (it is centred 0.136 m off the pan axis at the shoulder height): pan cannot pass 0 and the
# +-pi limits forbid going round, so A (pan -1.2) and B (pan +1.2) are in different components.
GATE = Obstacle("box", (0.0, 0.136, 0.089), (0.02, 0.02, 0.02), name="gate")


@pytest.fixture(scope="module")
def free_scene():
    with PlanningScene(URDF) as scene:
        yield scene


@pytest.fixture(scope="module")
def wall_scene():
    with PlanningScene(URDF, [WALL]) as scene:
        yield scene


# ------------------------------------------------------------------------------------------- scene
def test_joint_limits_and_acm(free_scene):
    assert free_scene.dof == 6
    assert free_scene.joint_names[0] == "shoulder_pan_joint" and free_scene.joint_names[-1] == "wrist_3_joint"
    np.testing.assert_allclose(free_scene.joint_limits, [[-np.pi, np.pi]] * 6, atol=1e-12)
    assert free_scene.joint_limits.shape == (6, 2)
    # Adjacent = parent/child over links with geometry: base_link_inertia (0) .. wrist_3_link (6).
    assert free_scene.adjacent_pairs == {(0, 1), (1, 2), (2, 3), (3, 4), (4, 5), (5, 6)}
    # The only pair in contact at q = 0 (0.1 mm, cylinder primitives): base_link_inertia-upper_arm_link.
    assert free_scene.default_pairs == {(0, 2)}
    assert len(free_scene.checked_self_pairs) == 21 - 6 - 1
    assert "upper_arm_link–wrist_1_link" in free_scene.checked_self_pairs


def test_self_collision(free_scene):
    assert free_scene.is_valid(HOME)
    assert free_scene.collisions(HOME) == []
    assert free_scene.is_valid(ZERO)  # valid thanks to the default pair excluded above
    for folded in (FOLDED_PLUS, FOLDED_MINUS):
        assert not free_scene.is_valid(folded)
        hits = free_scene.collisions(folded)
        assert "upper_arm_link–wrist_1_link" in hits
        assert "shoulder_link–forearm_link" in hits


def test_limits_and_bad_input(free_scene):
    q = HOME.copy()
    q[2] = 3.5
    assert not free_scene.is_valid(q)
    assert "elbow_joint" in free_scene.limit_violations(q)[0]
    q[2] = np.pi  # math.pi is 3e-15 beyond the URDF's 15-digit limit: tolerated
    assert free_scene.limit_violations(q) == []
    q[2] = np.nan
    assert not free_scene.is_valid(q)
    with pytest.raises(ValueError):
        free_scene.is_valid(np.zeros(5))


def test_is_valid_agrees_with_fresh_queries():
    """is_valid (collision pass + confirmation) and collisions() (fresh pair queries) agree."""
    obstacles = [
        WALL,
        Obstacle("sphere", (-0.4, 0.3, 0.4), (0.15,)),
        Obstacle("cylinder", (0.0, -0.5, 0.3), (0.1, 0.6)),
    ]
    rng = np.random.default_rng(7)
    for margin in (0.0, 0.03):
        with PlanningScene(URDF, obstacles, margin_m=margin) as scene:
            qs = rng.uniform(-np.pi, np.pi, (300, 6))
            # and a random walk, where stale contact manifolds would show up
            walk = np.clip(np.cumsum(rng.normal(0, 0.03, (300, 6)), axis=0) + A, -np.pi, np.pi)
            for q in np.vstack([qs, walk]):
                assert scene.is_valid(q) == (not scene.collisions(q)), q


def test_obstacle_margin_and_labels():
    with PlanningScene(URDF) as scene:
        assert scene.min_obstacle_distance(HOME) == np.inf
    ball = Obstacle("sphere", (0.487, 0.109, 0.64), (0.05,), name="ball")  # above the wrist at HOME
    with PlanningScene(URDF, [ball]) as scene:
        d = scene.min_obstacle_distance(HOME)
        assert 0.01 < d < 0.2
        assert scene.is_valid(HOME)
    with PlanningScene(URDF, [ball], margin_m=d + 0.002) as scene:
        assert not scene.is_valid(HOME)
        assert any(h.endswith("–sphere 'ball'") for h in scene.collisions(HOME))
    with PlanningScene(URDF, [ball], margin_m=d - 0.002) as scene:
        assert scene.is_valid(HOME) and scene.collisions(HOME) == []
    unnamed = Obstacle("box", (0.487, 0.109, 0.432), (0.1, 0.1, 0.1))
    with PlanningScene(URDF, [unnamed]) as scene:
        assert any(h.endswith("–box #0") for h in scene.collisions(HOME))


def test_obstacle_validation():
    with pytest.raises(ValueError, match="box needs 3"):
        Obstacle("box", (0, 0, 0), (0.1, 0.1))
    with pytest.raises(ValueError, match="positive"):
        Obstacle("sphere", (0, 0, 0), (-0.1,))
    with pytest.raises(ValueError, match="kind"):
        Obstacle("cone", (0, 0, 0), (0.1,))  # type: ignore[arg-type]
    ob = Obstacle("cylinder", [1, 2, 3], [0.1, 0.5], quat_xyzw=(0, 0, 0, 2), name="c")
    assert ob.position == (1.0, 2.0, 3.0) and ob.quat_xyzw == (0.0, 0.0, 0.0, 1.0)
    hash(ob)  # frozen and hashable


def test_first_invalid(wall_scene):
    assert wall_scene.is_valid(A) and wall_scene.is_valid(B)
    straight = np.stack([A, B])
    assert wall_scene.first_invalid(straight, 0.005) == 0
    assert wall_scene.first_invalid(np.stack([A, A + 0.1]), 0.005) is None
    assert wall_scene.first_invalid(np.stack([A, A + 0.1, B]), 0.005) == 1
    assert wall_scene.first_invalid(np.stack([FOLDED_PLUS]), 0.005) == 0


def _folding_line_rows() -> np.ndarray:
    """IK rows (1 mm) of a straight tool line at 5 cm height towards the base: the forearm folds onto the
    shoulder on the way (no IK jump, every point reachable), as a Cartesian path may."""
    from igps_cli.kinematics import IkSolver, load_chain, pose_from_list
    from igps_cli.trajectory import cartesian_path

    ik = IkSolver(load_chain(URDF), URDF, "analytic")
    a = pose_from_list([0.35, 0.1, 0.05, 1.0, 0.0, 0.0, 0.0])
    b = pose_from_list([0.13, 0.1, 0.05, 1.0, 0.0, 0.0, 0.0])
    return cartesian_path(ik, ik.solve(a, HOME), [b], eef_step_m=0.001).q


def test_first_invalid_row_keeps_the_guarantee_with_fewer_checks(free_scene, monkeypatch):
    """Rows are checked resolution_rad apart along the path, not each of them: the first invalid row it
    finds is the densely found one or at most resolution_rad of path after it."""
    rows = _folding_line_rows()
    res = 0.01
    dense = free_scene.first_invalid(rows, res)
    assert dense is not None and free_scene.collisions(rows[dense + 1]) == ["shoulder_link–forearm_link"]
    checks = []
    real = free_scene.is_valid
    monkeypatch.setattr(free_scene, "is_valid", lambda q: checks.append(1) or real(q))
    row = free_scene.first_invalid_row(rows, res)
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(rows, axis=0), axis=1))])
    assert dense + 1 <= row and arc[row] - arc[dense + 1] <= res
    assert not free_scene.is_valid(rows[row])
    assert len(checks) < (dense + 1) / 2  # a fraction of the rows up to there
    checks.clear()
    valid = rows[: dense - 5]
    assert free_scene.first_invalid_row(valid, res) is None
    assert 1 < len(checks) < len(valid) / 2
    steps = np.linalg.norm(np.diff(valid, axis=0), axis=1).sum()
    assert len(checks) >= steps / res  # but never more than resolution_rad of path between two checks
    assert free_scene.first_invalid_row(np.stack([FOLDED_PLUS, HOME]), res) == 0
    assert free_scene.first_invalid_row(np.stack([HOME, FOLDED_PLUS]), res) == 1  # a long step, checked along


def test_a_cartesian_line_through_the_arm_itself_is_refused_naming_its_waypoint(tmp_path):
    """The true robot's links do not collide with each other: a line that folds the forearm onto the
    shoulder must not be simulated as if it could be driven; the run stops before the move."""
    from conftest import SHORT, run_cli, write_yaml

    waypoints = [[0.35, 0.1, 0.05, 1, 0, 0, 0], [0.13, 0.1, 0.05, 1, 0, 0, 0]]
    path = write_yaml(
        tmp_path / "fold.yaml", {**SHORT, "trajectory": {**SHORT["trajectory"], "waypoints": waypoints}}
    )
    r = run_cli("run", str(path), "--out", str(tmp_path / "out"))
    assert r.returncode == 2, r.stderr
    assert (
        "waypoint 1 cannot be reached along a straight line: the robot collides (shoulder_link–forearm_link)"
        in (" ".join(r.stderr.split()))
    )
    assert "Traceback" not in r.stderr
    (summary,) = (tmp_path / "out").glob("*/summary.json")
    assert json.loads(summary.read_text())["status"] == "failed"


def test_add_to_world(wall_scene):
    cid = p.connect(p.DIRECT)
    try:
        n0 = p.getNumBodies(physicsClientId=cid)
        ids = wall_scene.add_to_world(cid)
        assert len(ids) == 1 and p.getNumBodies(physicsClientId=cid) == n0 + 1
        pos, orn = p.getBasePositionAndOrientation(ids[0], physicsClientId=cid)
        np.testing.assert_allclose(pos, WALL.position, atol=1e-9)
        assert p.getDynamicsInfo(ids[0], -1, physicsClientId=cid)[0] == 0.0  # static
        # A 5 cm ball 0.2 m in front of the wall's -x face (x = 0.54): distance 0.15 m.
        ball = p.createMultiBody(
            0.0,
            p.createCollisionShape(p.GEOM_SPHERE, radius=0.05, physicsClientId=cid),
            basePosition=[0.34, 0.05, 0.25],
            physicsClientId=cid,
        )
        d = p.getClosestPoints(ball, ids[0], 1.0, physicsClientId=cid)[0][8]
        assert d == pytest.approx(0.15, abs=1e-6)
    finally:
        p.disconnect(cid)
    with pytest.raises(ValueError):
        wall_scene.add_to_world(wall_scene.client_id)


def test_two_scenes_and_close():
    s1 = PlanningScene(URDF, [WALL])
    s2 = PlanningScene(URDF)
    assert s1.client_id != s2.client_id
    assert s2.first_invalid(np.stack([A, B])) is None and s1.first_invalid(np.stack([A, B])) == 0
    s1.close()
    s1.close()  # idempotent
    s2.close()
    with pytest.raises(RuntimeError):
        _ = s1.client_id


# ---------------------------------------------------------------------------------------- planning
def test_direct_when_free(free_scene):
    r = plan_joint_path(free_scene, A, B)
    assert r.planner == "direct" and r.path.shape == (2, 6) and r.stopped_by == "direct"
    np.testing.assert_array_equal(r.path, [A, B])
    assert r.path_length_rad == pytest.approx(2.4)
    same = plan_joint_path(free_scene, A, A)
    assert same.path.shape == (1, 6) and same.path_length_rad == 0.0


def _assert_good_path(scene, result, start, goal):
    assert result.path.ndim == 2 and result.path.shape[1] == 6 and len(result.path) >= 3
    np.testing.assert_array_equal(result.path[0], start)
    np.testing.assert_array_equal(result.path[-1], goal)
    assert np.all(np.linalg.norm(np.diff(result.path, axis=0), axis=1) > 0)
    assert scene.first_invalid(result.path, 0.005) is None
    seg = np.linalg.norm(np.diff(result.path, axis=0), axis=1).sum()
    assert result.path_length_rad == pytest.approx(seg)


def test_blocked_rrtconnect(wall_scene):
    r = plan_joint_path(wall_scene, A, B, planner="RRTConnect", seed=0)
    assert r.planner == "RRTConnect" and r.stopped_by == "solution"
    _assert_good_path(wall_scene, r, A, B)
    assert r.validity_checks > 0 and r.planning_time_s > 0


@pytest.mark.parametrize("name", PLANNERS)
def test_every_planner_solves_blocked(wall_scene, name):
    # Anytime planners stop at the first iteration with 20 000 checks spent and a path found; the others
    # (PRM too) at their first path. The RRT* family is the slowest to a first path here (up to ~1 s; at
    # 20 000-40 000 checks it had none for 2-3 of 8 seeds, so it searches on past the budget).
    r = plan_joint_path(wall_scene, A, B, planner=name, seed=0, budget_checks=20_000)
    assert r.planner == name
    _assert_good_path(wall_scene, r, A, B)
    assert r.stopped_by == ("budget" if name in ANYTIME_PLANNERS else "solution")
    if name in ANYTIME_PLANNERS:
        assert r.validity_checks >= 20_000


def test_same_seed_same_path_in_process(wall_scene):
    r1 = plan_joint_path(wall_scene, A, B, seed=5)
    other = plan_joint_path(wall_scene, A, B, seed=6)  # consumes random numbers in between
    r2 = plan_joint_path(wall_scene, A, B, seed=5)
    np.testing.assert_array_equal(r1.path, r2.path)
    assert not np.array_equal(r1.path, other.path)


_SCRIPT = """
import json, sys
from pathlib import Path
from igps_cli.planning import plan_joint_path
from igps_cli.scene import Obstacle, PlanningScene
wall = Obstacle("box", (0.6, 0.05, 0.25), (0.12, 0.3, 0.5), name="wall")
with PlanningScene(Path(sys.argv[1]), [wall]) as s:
    r = plan_joint_path(s, [-1.2, -1.2, 1.4, -1.77, -1.57, 0.0], [1.2, -1.2, 1.4, -1.77, -1.57, 0.0],
                        planner=sys.argv[2], seed=int(sys.argv[3]), budget_checks=int(sys.argv[4]))
    print(json.dumps(r.path.tolist()))
"""


@pytest.mark.parametrize("name", ["RRTConnect", "BITstar", "PRMstar"])
def test_same_seed_same_path_in_fresh_processes_quiet_or_loaded(wall_scene, core_load, name):
    """The budget, not the clock, ends the search: with every core busy a fresh process plans the path that
    a quiet one does, and that this process does after other calls."""
    args = [sys.executable, "-c", _SCRIPT, str(URDF), name, "11", "20000"]
    quiet = subprocess.run(args, capture_output=True, text=True, check=True, timeout=120)
    here = plan_joint_path(wall_scene, A, B, planner=name, seed=11, budget_checks=20_000)
    with core_load:
        loaded = subprocess.run(args, capture_output=True, text=True, check=True, timeout=120)
    paths = [np.array(json.loads(o.stdout.strip().splitlines()[-1])) for o in (quiet, loaded)]
    np.testing.assert_array_equal(paths[0], paths[1])
    np.testing.assert_array_equal(here.path, paths[0])
    assert quiet.stdout.count("\n") == 1  # the library prints nothing itself


def test_prm_paths_are_seed_determined(wall_scene):
    """PRM's roadmap grows by checks, not in its solve()'s time slices: one seed, one path."""
    for name in ("PRM", "PRMstar"):
        r1 = plan_joint_path(wall_scene, A, B, planner=name, seed=5, budget_checks=20_000)
        r2 = plan_joint_path(wall_scene, A, B, planner=name, seed=5, budget_checks=20_000)
        other = plan_joint_path(wall_scene, A, B, planner=name, seed=6, budget_checks=20_000)
        np.testing.assert_array_equal(r1.path, r2.path)
        assert r1.validity_checks == r2.validity_checks
        assert not np.array_equal(r1.path, other.path)


def test_the_safety_cap_fails_a_search_that_has_not_spent_its_budget(wall_scene):
    """An anytime planner stopped by the clock would return a load-dependent path: it fails instead."""
    for name in ("BITstar", "PRMstar"):
        with pytest.raises(
            PlanningError,
            match=rf"^planner {name} spent [\d,]+ of its 10,000,000-check work budget "
            r"\(trajectory\.planner\.budget_checks\) before the 0\.05 s safety cap "
            r"\(trajectory\.planner\.time_limit_s\) on the way to target 1: "
            r"raise the cap, or lower the budget$",
        ):
            plan_joint_path(
                wall_scene, A, B, planner=name, time_limit_s=0.05, budget_checks=10_000_000, target="target 1"
            )


# ------------------------------------------------------------------------------------------ errors
def test_unknown_planner(wall_scene):
    with pytest.raises(PlanningError, match=r"did you mean 'RRTConnect'\?.*Valid planners: RRTConnect"):
        plan_joint_path(wall_scene, A, B, planner="RRTConect")
    assert issubclass(PlanningError, IgpsError)
    assert resolve_planner("RRTConnectkConfigDefault") == "RRTConnect"
    assert resolve_planner("geometric::rrtstar") == "RRTstar"


def test_start_colliding(free_scene):
    blocker = Obstacle("box", (0.487, 0.109, 0.432), (0.1, 0.1, 0.1), name="blocker")
    with PlanningScene(URDF, [blocker]) as scene:
        with pytest.raises(
            PlanningError, match=r"^start state \(joints \[0\.000, -1\.570.*collides: .*box 'blocker'"
        ):
            plan_joint_path(scene, HOME, A)
        with pytest.raises(PlanningError, match=r"^target 2 \(joints .*collides: .*–box 'blocker'"):
            plan_joint_path(scene, A, HOME, target="target 2")
    with pytest.raises(PlanningError, match=r"start state .*collides: .*upper_arm_link–wrist_1_link"):
        plan_joint_path(free_scene, FOLDED_PLUS, HOME)


def test_goal_out_of_limits(free_scene):
    goal = HOME.copy()
    goal[2] = 4.0
    with pytest.raises(
        PlanningError, match=r"target 3 \(joints .*outside the joint limits: elbow_joint = 4\.0000"
    ):
        plan_joint_path(free_scene, HOME, goal, target="target 3")
    with pytest.raises(PlanningError, match="6 joint values"):
        plan_joint_path(free_scene, HOME, [0.0] * 5)


def test_impossible_goal():
    with PlanningScene(URDF, [GATE]) as scene:
        assert scene.is_valid(A) and scene.is_valid(B)
        for q in (A, B, HOME, ZERO):  # the gate blocks pan = 0 whatever the other joints do
            q0 = q.copy()
            q0[0] = 0.0
            assert not scene.is_valid(q0)
        cap = r"within the {} s safety cap \(trajectory\.planner\.time_limit_s\): planner {}, [\d,]+ checks"
        with pytest.raises(
            PlanningError, match=r"no collision-free path to target 1 .* " + cap.format(r"0\.2", "RRTConnect")
        ):  # a budget the cap comes long before: the cap's line
            plan_joint_path(scene, A, B, time_limit_s=0.2, target="target 1", budget_checks=10_000_000)
        # Every planner, first-solution, anytime or roadmap, gives up at the same count of checks on any
        # machine: 10 budgets without a path, long before a generous cap.
        gave_up = r"to target 1 .* within 2,000 checks \(10 x trajectory\.planner\.budget_checks\)"
        for name in ("RRTConnect", "BITstar", "PRM", "PRMstar"):
            with pytest.raises(PlanningError, match=gave_up + f": planner {name};"):
                plan_joint_path(
                    scene, A, B, planner=name, budget_checks=200, time_limit_s=60, target="target 1"
                )


def test_bad_arguments(free_scene):
    with pytest.raises(PlanningError, match="time_limit_s"):
        plan_joint_path(free_scene, A, B, time_limit_s=0)
    with pytest.raises(PlanningError, match="resolution_rad"):
        plan_joint_path(free_scene, A, B, resolution_rad=-1)
    for bad in (0, 2.5, True):
        with pytest.raises(PlanningError, match="budget_checks must be a whole number >= 1"):
            plan_joint_path(free_scene, A, B, budget_checks=bad)


# ------------------------------------------------------------------------------------- through the CLI
def test_a_bitstar_run_logs_the_same_bytes_quiet_or_loaded(tmp_path, core_load):
    """`igps run` with an anytime planner: the log of a run with every core busy is the quiet run's."""
    from conftest import CONFIGS, run_cli

    args = ["run", str(CONFIGS / "obstacle.yaml"), "--set", "trajectory.planner.name=BITstar", "--quiet"]
    quiet = run_cli(*args, "--out", str(tmp_path / "quiet"))
    with core_load:
        loaded = run_cli(*args, "--out", str(tmp_path / "loaded"))
    assert quiet.returncode == 0, quiet.stderr
    assert loaded.returncode == 0, loaded.stderr
    (quiet_dir,) = (tmp_path / "quiet").iterdir()
    (loaded_dir,) = (tmp_path / "loaded").iterdir()
    assert json.loads((quiet_dir / "summary.json").read_text())["trajectory"]["planners"] == ["BITstar"]
    # The whole file, metadata included: the resolved scenario it embeds holds the scenario's own absolute
    # paths (its URDF), the same for both runs, and neither the run folder nor a time.
    assert (quiet_dir / "log.mcap").read_bytes() == (loaded_dir / "log.mcap").read_bytes()


def test_the_safety_cap_before_the_budget_fails_the_run_with_one_line(tmp_path):
    """A cap that fires while the budget is still being spent is bad input (exit 2), never another path."""
    from conftest import CONFIGS, run_cli

    r = run_cli(
        "run",
        str(CONFIGS / "obstacle.yaml"),
        *("--set", "trajectory.planner.name=BITstar"),
        *("--set", "trajectory.planner.time_limit_s=0.05"),
        *("--set", "trajectory.planner.budget_checks=10000000"),
        *("--out", str(tmp_path / "out"), "--quiet"),
    )
    assert r.returncode == 2, r.stderr
    (line,) = r.stderr.strip().splitlines()
    assert re.fullmatch(
        r"error: \S+obstacle\.yaml: planner BITstar spent [\d,]+ of its 10,000,000-check work budget "
        r"\(trajectory\.planner\.budget_checks\) before the 0\.05 s safety cap "
        r"\(trajectory\.planner\.time_limit_s\) on the way to target 0: raise the cap, or lower the budget",
        line,
    ), line
    (summary,) = (tmp_path / "out").glob("*/summary.json")
    data = json.loads(summary.read_text())
    assert data["status"] == "failed" and data["error"] == line.removeprefix("error: ")
