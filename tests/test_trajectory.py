"""Cartesian paths and toppra time parametrization, checked on the sampled trajectory."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import URDF

from igps_cli.errors import PlanningError
from igps_cli.kinematics import IkSolver, fk_batch, jacobian, load_chain, pose_from_list
from igps_cli.trajectory import cartesian_path, retime

CHAIN = load_chain(URDF)
IK = IkSolver(CHAIN, URDF)
VLIM = np.array([3.15, 3.15, 3.15, 3.2, 3.2, 3.2])
ALIM = np.array([4.0, 4.0, 4.0, 8.0, 8.0, 8.0])
A = pose_from_list([0.45, -0.25, 0.25, 1.0, 0.0, 0.0, 0.0])
B = pose_from_list([0.45, 0.25, 0.25, 1.0, 0.0, 0.0, 0.0])
HOME = np.array([0.0, -1.57, 1.57, -1.57, -1.57, 0.0])


def trapezoid_duration(
    path: np.ndarray, velocity_limits: np.ndarray, acceleration_limits: np.ndarray, speed_scale: float
) -> float:
    """Duration of a naive parametrization: each segment a synchronised trapezoid, stopping at every vertex.

    Used as the reference toppra must beat (it may not be slower than stopping at every point).
    """
    total = 0.0
    vl = np.asarray(velocity_limits) * speed_scale
    al = np.asarray(acceleration_limits) * speed_scale
    for a, b in zip(path[:-1], path[1:], strict=True):
        d = np.abs(b - a)
        t = 0.0
        for di, v, acc in zip(d, vl, al, strict=True):
            if di <= v * v / acc:
                ti = 2 * math.sqrt(di / acc)
            else:
                ti = di / v + v / acc
            t = max(t, ti)
        total += t
    return total


def _line():
    q0 = IK.solve(A, HOME)
    return cartesian_path(IK, q0, [B], eef_step_m=0.001)


def test_cartesian_path_is_straight_and_dense():
    path = _line()
    X = fk_batch(CHAIN, path.q)[:, :3, 3]
    assert len(path.q) == 501  # 0.5 m at 1 mm
    # Every IK point lies on the line x = 0.45, z = 0.25 to machine precision.
    assert np.abs(X[:, 0] - 0.45).max() < 1e-9 and np.abs(X[:, 2] - 0.25).max() < 1e-9
    assert np.all(np.diff(X[:, 1]) > 0)


def test_cartesian_path_unreachable_waypoint_is_named():
    q0 = IK.solve(A, HOME)
    far = pose_from_list([1.2, 0.0, 0.25, 1.0, 0.0, 0.0, 0.0])
    with pytest.raises(PlanningError, match=r"waypoint 2 cannot be reached.*out of reach.*% of the path"):
        cartesian_path(IK, q0, [B, far], eef_step_m=0.005, first_index=1)


def test_cartesian_path_rejects_a_joint_jump():
    q0 = IK.solve(A, HOME)
    with pytest.raises(PlanningError, match="joint jump"):
        cartesian_path(IK, q0, [B], eef_step_m=0.001, max_joint_step_rad=1e-4)


def test_the_fraction_achieved_counts_a_line_that_only_turns_the_tool():
    # 0.1 m along y, then a quarter turn of the tool on the spot, which flips the IK branch 62 % of
    # the way: the turn is part of the path, so the path is not "100 % achieved" (it was, counted by
    # position only).
    start = pose_from_list([0.45, -0.35, 0.25, 1.0, 0.0, 0.0, 0.0])
    corner = pose_from_list([0.45, -0.25, 0.25, 1.0, 0.0, 0.0, 0.0])
    turned = pose_from_list([0.45, -0.25, 0.25, 0.7071068, 0.0, 0.7071068, 0.0])
    q0 = IK.solve(start, HOME)
    with pytest.raises(PlanningError, match="waypoint 1 cannot be reached") as e:
        cartesian_path(IK, q0, [corner, turned], eef_step_m=0.002)
    achieved = float(str(e.value).rsplit("; ", 1)[1].split(" %")[0])
    # 50 steps along the line and 79 of the turn (0.02 rad each): the flip comes after the line
    assert 50 / 129 * 100 < achieved < 100.0


def test_toppra_respects_limits_and_beats_the_trapezoid():
    path = _line().q
    dt = 1 / 125
    traj = retime(path, velocity_limits=VLIM, acceleration_limits=ALIM, speed_scale=1.0, dt_s=dt)
    assert np.all(np.abs(traj.qd) <= VLIM + 1e-9)
    assert np.all(np.abs(traj.qdd) <= ALIM + 1e-9)
    assert traj.duration_s <= trapezoid_duration(path, VLIM, ALIM, 1.0)
    np.testing.assert_allclose(traj.q[0], path[0], atol=1e-12)
    np.testing.assert_allclose(traj.q[-1], path[-1], atol=1e-12)
    assert np.all(traj.qd[0] == 0) and np.all(traj.qd[-1] == 0)
    assert traj.n == int(np.ceil(traj.duration_s / dt - 1e-9)) + 1


def test_speed_scale_and_tool_speed_limit():
    path = _line().q
    fast = retime(path, velocity_limits=VLIM, acceleration_limits=ALIM, speed_scale=1.0, dt_s=0.008)
    slow = retime(path, velocity_limits=VLIM, acceleration_limits=ALIM, speed_scale=0.25, dt_s=0.008)
    assert slow.duration_s > 1.5 * fast.duration_s
    capped = retime(
        path,
        velocity_limits=VLIM,
        acceleration_limits=ALIM,
        speed_scale=1.0,
        dt_s=0.008,
        chain=CHAIN,
        max_tool_speed_m_s=0.1,
    )
    speed = [np.linalg.norm(jacobian(CHAIN, q)[:3] @ qd) for q, qd in zip(capped.q, capped.qd, strict=True)]
    assert max(speed) <= 0.1
    assert max(speed) > 0.09  # the cap is reached, not merely respected
    assert capped.duration_s >= 0.5 / 0.1


def _corner_path() -> np.ndarray:
    """A right-angle corner in joint space, densified as an OMPL path is (0.02 rad rows)."""
    from igps_cli.runner import densify

    corner = HOME + np.array([0.5, 0, 0, 0, 0, 0])
    return densify(np.array([HOME, corner, corner + np.array([0, 0.5, 0, 0, 0, 0])]), 0.02)


def test_a_sharp_corner_is_retimed_within_the_limits(monkeypatch: pytest.MonkeyPatch) -> None:
    """toppra bounds the acceleration at its gridpoints only; at a corner the first grid exceeds it.

    On the first grid alone (no refinement) the corner's trajectory goes 1.19x over shoulder_pan_joint's
    acceleration limit, which ``retime`` must refuse rather than hand to the controller; with the denser
    grids it stays within every limit, the 0.95 margin nearly kept.
    """
    import igps_cli.trajectory as T

    path = _corner_path()
    traj = retime(path, velocity_limits=VLIM, acceleration_limits=ALIM, speed_scale=1.0, dt_s=0.008)
    assert np.all(np.abs(traj.qd) <= VLIM)
    assert np.abs(traj.qdd / ALIM).max() <= 1.0
    np.testing.assert_allclose(traj.q[-1], path[-1], atol=0)
    monkeypatch.setattr(T, "GRID_REFINEMENTS", 0)
    with pytest.raises(PlanningError, match=r"exceeds shoulder_pan_joint's acceleration limit by 1\.\d\dx"):
        retime(path, velocity_limits=VLIM, acceleration_limits=ALIM, speed_scale=1.0, dt_s=0.008)


def test_a_refined_grid_is_used_only_where_the_first_one_exceeds_a_limit(monkeypatch) -> None:
    """A trajectory already within its limits keeps the first grid: its numbers do not change."""
    import igps_cli.trajectory as T

    path = _line().q
    first = retime(path, velocity_limits=VLIM, acceleration_limits=ALIM, speed_scale=1.0, dt_s=0.008)
    monkeypatch.setattr(T, "GRID_REFINEMENTS", 0)
    only = retime(path, velocity_limits=VLIM, acceleration_limits=ALIM, speed_scale=1.0, dt_s=0.008)
    assert first.duration_s == only.duration_s and np.array_equal(first.qdd, only.qdd)


def test_two_point_joint_move():
    traj = retime(
        np.array([HOME, HOME + 0.3]),
        velocity_limits=VLIM,
        acceleration_limits=ALIM,
        speed_scale=0.5,
        dt_s=0.008,
    )
    np.testing.assert_allclose(traj.q[-1], HOME + 0.3)
    assert np.all(np.abs(traj.qdd) <= ALIM * 0.5 + 1e-9)


def test_a_run_imports_no_pyplot_and_plotting_still_works(short_yaml: Path, tmp_path: Path) -> None:
    """toppra imports pyplot at module level; a run must not pay for it, and nothing may break for that.

    In a fresh process: a whole run (which retimes with toppra) leaves matplotlib unimported; afterwards
    the report's plot is drawn with the real matplotlib, and toppra's own ``plt`` reaches the real pyplot.
    """
    code = f"""
import sys
from pathlib import Path
from igps_cli.config import load_config
from igps_cli.runner import run_scenario

r = run_scenario(load_config(Path({str(short_yaml)!r})), out_dir=Path({str(tmp_path)!r}))
assert "toppra.algorithm" in sys.modules, "the run did not retime"
assert "matplotlib" not in sys.modules and "matplotlib.pyplot" not in sys.modules, "a run imported matplotlib"
from igps_cli.report import report
png = report(r.run_dir).plot
assert png.read_bytes()[:8] == b"\\x89PNG\\r\\n\\x1a\\n"
import matplotlib.pyplot as plt
import toppra.algorithm.algorithm as toppra_algorithm
assert toppra_algorithm.plt.plot is plt.plot
print("ok")
"""
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip().endswith("ok")
