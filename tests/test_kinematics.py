"""The URDF's kinematics against an independent implementation, and both IK solvers."""

from __future__ import annotations

import math

import numpy as np
import pybullet as p
import pytest
from conftest import ROOT, URDF
from ur_analytic_ik import ur5

from igps_cli.errors import ConfigError, PlanningError
from igps_cli.kinematics import (
    RZ_PI,
    IkSolver,
    _closest_branch,
    _closest_branch_numpy,
    fk,
    fk_batch,
    jacobian,
    load_chain,
    matrix_from_quat,
    matrix_from_rotvec,
    pose_from_list,
    quat_from_matrix,
    require_ik,
    rot_axis_angle,
    rot_rpy,
)

CHAIN = load_chain(URDF)
RNG = np.random.default_rng(2345)
Q = RNG.uniform(-np.pi, np.pi, (500, 6))


def test_urdf_fk_matches_ur_analytic_ik():
    # ur-analytic-ik uses the UR controller's `base` frame; ROS's base_link is it turned by pi about z.
    err = max(np.abs(fk(CHAIN, q) - RZ_PI @ ur5.forward_kinematics(*q)).max() for q in Q)
    assert err < 1e-6
    assert CHAIN.joint_names[0] == "shoulder_pan_joint" and CHAIN.n == 6


def test_pybullet_reads_the_same_urdf_kinematics():
    cid = p.connect(p.DIRECT)
    try:
        body = p.loadURDF(str(URDF), useFixedBase=True, physicsClientId=cid)
        tool = [
            j
            for j in range(p.getNumJoints(body, physicsClientId=cid))
            if p.getJointInfo(body, j, physicsClientId=cid)[12] == b"tool0"
        ][0]
        for q in Q[:100]:
            for i in range(6):
                p.resetJointState(body, i + 1, q[i], physicsClientId=cid)
            ls = p.getLinkState(body, tool, computeForwardKinematics=1, physicsClientId=cid)
            assert np.abs(np.array(ls[4]) - fk(CHAIN, q)[:3, 3]).max() < 1e-6
    finally:
        p.disconnect(cid)


def test_batch_fk_and_jacobian():
    np.testing.assert_allclose(fk_batch(CHAIN, Q[:50]), np.array([fk(CHAIN, q) for q in Q[:50]]), atol=1e-14)
    q = Q[0]
    dq = RNG.normal(0, 1e-7, 6)
    np.testing.assert_allclose(
        fk(CHAIN, q + dq)[:3, 3] - fk(CHAIN, q)[:3, 3], jacobian(CHAIN, q)[:3] @ dq, atol=1e-12
    )


def test_published_masses_and_limits():
    cid = p.connect(p.DIRECT)
    try:
        body = p.loadURDF(
            str(URDF), useFixedBase=True, flags=p.URDF_USE_INERTIA_FROM_FILE, physicsClientId=cid
        )
        masses = [p.getDynamicsInfo(body, j, physicsClientId=cid)[0] for j in range(1, 7)]
        # Fixed frames must be massless (pybullet would give them 1 kg without an explicit inertial).
        fixed = [p.getDynamicsInfo(body, j, physicsClientId=cid)[0] for j in (7, 8, 9)]
    finally:
        p.disconnect(cid)
    np.testing.assert_allclose(masses, [3.7, 8.393, 2.275, 1.219, 1.219, 0.1879])
    assert fixed == [0.0, 0.0, 0.0]
    np.testing.assert_allclose(CHAIN.velocity_limits, [3.15, 3.15, 3.15, 3.2, 3.2, 3.2])
    np.testing.assert_allclose(CHAIN.effort_limits, [150, 150, 150, 28, 28, 28])


def test_analytic_ik_round_trip_returns_the_closest_branch():
    ik = IkSolver(CHAIN, URDF, "analytic")
    for q in Q[:200]:
        sol = ik.solve(fk(CHAIN, q), q + 0.01)
        assert sol is not None
        np.testing.assert_allclose(sol, q, atol=1e-8)


def test_analytic_ik_tolerates_a_slightly_non_orthonormal_rotation():
    # ur-analytic-ik drops every solution when R is off by > 1e-9; the solver re-orthonormalises first.
    ik = IkSolver(CHAIN, URDF, "analytic")
    T = fk(CHAIN, Q[3])
    T[:3, :3] += 1e-7
    sol = ik.solve(T, Q[3])
    assert sol is not None
    # the rotation is kept, only made orthonormal: the same arm pose, to the size of the perturbation
    np.testing.assert_allclose(sol, Q[3], atol=1e-6)


def test_the_branch_choice_in_python_floats_is_the_vectorised_ones_to_the_bit():
    # _closest_branch (Python floats, shortcuts, the last winner tried first) against the numpy version
    # it replaces: solver-like branches, exact ties (a wrist singularity repeats branches), NaN, angles
    # at +-pi and -0.0, seeds near and far, limits +-pi (the UR URDFs), +-2 pi (turns matter) and tight.
    rng = np.random.default_rng(17)
    for case in range(4000):
        k = int(rng.integers(1, 9))
        sols = [rng.uniform(-np.pi, np.pi, 6) for _ in range(k)]
        if case % 5 == 0 and k > 1:
            sols[int(rng.integers(k))] = sols[0].copy()
        if case % 17 == 0:
            sols[int(rng.integers(k))][int(rng.integers(6))] = np.nan
        if case % 7 == 0:
            sols[0][int(rng.integers(6))] = rng.choice([np.pi, -np.pi, -0.0])
        near = sols[int(rng.integers(k))] + rng.normal(0.0, rng.choice([0.01, 1.0, 4.0]), 6)
        seed = near if case % 4 else rng.uniform(-7.0, 7.0, 6)
        limit = (np.pi, 2 * np.pi, 1.5)[case % 3] + 1e-9
        lo, hi = np.full(6, -limit), np.full(6, limit)
        expected, _ = _closest_branch_numpy(sols, seed, lo, hi)
        for first in (0, int(rng.integers(1, 9))):
            got, _ = _closest_branch(sols, seed, lo, hi, first)
            assert (got is None) == (expected is None)
            assert got is None or got.tobytes() == expected.tobytes()


def test_rotation_helpers_in_python_floats_keep_numpys_bits():
    # quat_from_matrix and matrix_from_rotvec run on Python floats: the numpy-scalar originals are the
    # reference, on random rotations, the four branches of Shepperd's method and rotation vectors of all
    # sizes (the iGPS's noise rotation is ~1e-4 rad).
    def quat_numpy(m):
        tr = m[0, 0] + m[1, 1] + m[2, 2]
        if tr > 0:
            s = 2.0 * math.sqrt(tr + 1.0)
            q = [(m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, 0.25 * s]
        elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
            s = 2.0 * math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
            q = [0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s, (m[2, 1] - m[1, 2]) / s]
        elif m[1, 1] > m[2, 2]:
            s = 2.0 * math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
            q = [(m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s, (m[0, 2] - m[2, 0]) / s]
        else:
            s = 2.0 * math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
            q = [(m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s, (m[1, 0] - m[0, 1]) / s]
        out = np.array(q)
        return -out if out[3] < 0 else out

    rng = np.random.default_rng(19)
    for case in range(3000):
        w = rng.normal(0.0, (1e-13, 1e-4, 1.0, 3.0)[case % 4], 3)
        angle = float(np.linalg.norm(w))
        expected = np.eye(3) if angle < 1e-12 else rot_axis_angle(np.asarray(w) / angle, angle)
        assert matrix_from_rotvec(w).tobytes() == expected.tobytes()
        R = rot_rpy(*rng.choice([0.0, np.pi / 2, np.pi, -np.pi / 2], 3)) if case % 3 == 0 else expected
        T = np.eye(4)
        T[:3, :3] = R
        assert quat_from_matrix(T[:3, :3]).tobytes() == quat_numpy(T[:3, :3]).tobytes()


def test_numeric_and_analytic_ik_agree():
    analytic = IkSolver(CHAIN, URDF, "analytic")
    numeric = IkSolver(CHAIN, URDF, "numeric")
    for q in Q[:3]:
        T = fk(CHAIN, q)
        qa = analytic.solve(T, q + 0.05)
        qn = numeric.solve(T, q + 0.05)
        assert qn is not None
        np.testing.assert_allclose(qn, qa, atol=1e-6)
        np.testing.assert_allclose(fk(CHAIN, qn), T, atol=1e-9)


def test_unreachable_pose_is_an_error_naming_it():
    ik = IkSolver(CHAIN, URDF, "analytic")
    T = pose_from_list([2.0, 0.0, 0.3, 1.0, 0.0, 0.0, 0.0])
    assert ik.solve(T, np.zeros(6)) is None
    with pytest.raises(PlanningError, match=r"target 4: pose at \(2.000, 0.000, 0.300\) m is out of reach"):
        require_ik(ik, T, np.zeros(6), "target 4")


def test_pose_formats():
    T = pose_from_list([0.1, 0.2, 0.3, 0.0, 0.0, np.sin(0.25), np.cos(0.25)])
    T2 = pose_from_list([0.1, 0.2, 0.3, 0.0, 0.0, 0.5])  # roll pitch yaw
    np.testing.assert_allclose(T, T2, atol=1e-12)
    q = quat_from_matrix(T[:3, :3])
    np.testing.assert_allclose(matrix_from_quat(q), T[:3, :3], atol=1e-12)
    with pytest.raises(ConfigError, match="far from unit length"):
        pose_from_list([0, 0, 0, 0, 0, 0, 0.1])


def test_analytic_solver_refuses_a_non_ur5_chain(tmp_path):
    text = URDF.read_text().replace('xyz="-0.425 0 0"', 'xyz="-0.5 0 0"')
    other = tmp_path / "long_arm.urdf"
    other.write_text(text)
    with pytest.raises(ConfigError, match="set trajectory.ik: numeric"):
        IkSolver(load_chain(other), other, "analytic")


# ------------------------------------------------------------------------------------------ UR family
@pytest.mark.parametrize("model", ["ur3", "ur5", "ur10", "ur3e", "ur5e", "ur10e", "ur16e"])
def test_each_models_urdf_fk_matches_ur_analytic_ik(model):
    import ur_analytic_ik

    from igps_cli.kinematics import RZ_PI, fk, load_chain

    chain = load_chain(ROOT / "robots" / f"{model}.urdf")
    solver = getattr(ur_analytic_ik, model)
    rng = np.random.default_rng(7)
    worst = 0.0
    for q in rng.uniform(-np.pi, np.pi, (200, 6)):
        T, T_ref = fk(chain, q), RZ_PI @ solver.forward_kinematics(*q)
        worst = max(worst, float(np.abs(T[:3, 3] - T_ref[:3, 3]).max()))
        assert np.abs(T[:3, :3] - T_ref[:3, :3]).max() < 1e-9
    assert worst < 1e-6, f"{model}: {worst:.2e} m"


def test_the_analytic_ik_of_one_model_refuses_another_models_urdf():
    from igps_cli.errors import ConfigError
    from igps_cli.kinematics import IkSolver, load_chain

    urdf = ROOT / "robots" / "ur10e.urdf"
    IkSolver(load_chain(urdf), urdf, "analytic", "ur10e")
    with pytest.raises(ConfigError, match="UR5's DH kinematics"):
        IkSolver(load_chain(urdf), urdf, "analytic", "ur5")


def test_another_arms_urdf_under_the_wrong_model_names_the_arm_and_the_scenario(tmp_path):
    """A UR10's URDF copied elsewhere, under the default model: the fix is robot.model, said with its file."""
    import shutil

    from conftest import CONFIGS, invoke

    arm = tmp_path / "cell_arm.urdf"
    shutil.copy(ROOT / "robots" / "ur10.urdf", arm)
    scenario = CONFIGS / "joint_traj.yaml"
    r = invoke("validate", str(scenario), "--set", f"robot.urdf={arm}")
    assert r.returncode == 2, r.stderr
    assert r.stderr.strip() == (
        f"error: {scenario}: {arm}: trajectory.ik 'analytic' needs the UR5's DH kinematics "
        "(robot.model: ur5; this chain is 343.7 mm off it; it is the UR10's); set robot.model: ur10, or set "
        "trajectory.ik: numeric"
    )
    ur10 = ["--set", f"robot.urdf={arm}", "--set", "robot.model=ur10"]
    r = invoke("validate", str(scenario), *ur10)
    assert r.returncode == 0, r.stderr


def test_the_urdfs_are_what_the_generator_writes():
    import subprocess
    import sys

    r = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "make_ur_urdfs.py"), "--check"],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 0, r.stdout + r.stderr
