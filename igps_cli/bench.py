"""``make bench``: the speed figures the issues ask for, measured in one process on this machine.

Speed goals live here, not in timed tests: each figure is printed with its target, nothing asserts.
"""

from __future__ import annotations

import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from igps_cli.config import REPO_ROOT, load_config

CONFIGS = REPO_ROOT / "configs"


def bench_run_vs_physics(repeats: int = 3) -> dict[str, float]:
    """Wall time of run_scenario on configs/joint_traj.yaml against bare PyBullet stepping of its robot."""
    from igps_cli.runner import run_scenario
    from igps_cli.world import World, sample_kinematic_errors

    cfg = load_config(CONFIGS / "joint_traj.yaml")
    walls, plan, steps = [], [], 0
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(repeats):
            t0 = time.perf_counter()
            r = run_scenario(cfg, out_dir=Path(tmp))
            walls.append(time.perf_counter() - t0)
            tr = r.summary.trajectory
            plan.append(tr.planning_time_s + tr.parametrization_time_s)
            steps = round(r.summary.sim_duration_s * cfg.sim.physics_hz)
    errors = sample_kinematic_errors(cfg.robot.errors, np.random.default_rng(0))
    bare = []
    for _ in range(repeats):
        with World(cfg.robot.urdf, cfg.robot, errors, cfg.sim.physics_hz, cfg.sim.solver_iterations) as w:
            w.reset(np.array([0.0, -1.57, 1.57, -1.57, -1.57, 0.0]))
            t0 = time.perf_counter()
            w.step_bare(steps)
            bare.append(time.perf_counter() - t0)
    run_s, bare_s, plan_s = min(walls), min(bare), min(plan)
    return {
        "physics_steps": steps,
        "run_wall_s": run_s,
        "planning_and_parametrization_s": plan_s,
        "bare_physics_s": bare_s,
        "ratio_run_to_bare": run_s / bare_s,
        "ratio_loop_to_bare": (run_s - plan_s) / bare_s,
    }


def bench_cartesian_ik() -> dict[str, float]:
    """IK of a 1 mm-step Cartesian path over 0.5 m with the analytic solver."""
    from igps_cli.kinematics import IkSolver, load_chain, pose_from_list
    from igps_cli.trajectory import cartesian_path

    chain = load_chain(REPO_ROOT / "robots" / "ur5.urdf")
    ik = IkSolver(chain, REPO_ROOT / "robots" / "ur5.urdf", "analytic")
    a = pose_from_list([0.45, -0.25, 0.25, 1.0, 0.0, 0.0, 0.0])
    b = pose_from_list([0.45, 0.25, 0.25, 1.0, 0.0, 0.0, 0.0])
    q0 = ik.solve(a, np.array([0.0, -1.57, 1.57, -1.57, -1.57, 0.0]))
    times = []
    for _ in range(5):
        t0 = time.perf_counter()
        path = cartesian_path(ik, q0, [b], eef_step_m=0.001)
        times.append(time.perf_counter() - t0)
    return {"points": len(path.q), "total_ms": 1e3 * statistics.median(times)}


def bench_obstacle() -> dict[str, float]:
    """Planning and parametrization time on configs/obstacle.yaml, apart from the simulation."""
    from igps_cli.runner import run_scenario

    cfg = load_config(CONFIGS / "obstacle.yaml")
    best = None
    for _ in range(3):
        t0 = time.perf_counter()
        r = run_scenario(cfg, write=False)
        wall = time.perf_counter() - t0
        tr = r.summary.trajectory
        row = {
            "planning_s": tr.planning_time_s,
            "parametrization_s": tr.parametrization_time_s,
            "wall_s": wall,
        }
        row["simulation_s"] = wall - row["planning_s"] - row["parametrization_s"]
        best = row if best is None or wall < best["wall_s"] else best
    return best


def bench_tune_parallel() -> dict[str, float]:
    """A 3 x 3 tune-kf grid on the default config with both cores: wall time against the sum of the runs."""
    from igps_cli.experiments.tuning import make_grid, run_points

    cfg = load_config(CONFIGS / "joint_traj.yaml")
    grid = make_grid(cfg, {"q_bias": "1e-10:1e-8:3", "r_igps": "1e-7:1e-5:3"}, None, None)
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        (folder / "points").mkdir()
        t0 = time.perf_counter()
        done, n = run_points(cfg, grid.points(), grid.seeds, folder, jobs=2)
        wall = time.perf_counter() - t0
    total = sum(r.wall_s for r in done.values())
    return {"runs": n, "wall_s": wall, "sum_of_runs_s": total, "ratio": total / wall}


def main() -> None:
    """Print every figure with its target."""
    from igps_cli.estimation.filter import bench_estimator

    rows: list[tuple[str, str, str]] = []
    r = bench_run_vs_physics()
    rows.append(("run_scenario(joint_traj.yaml) wall", f"{r['run_wall_s']:.3f} s", ""))
    rows.append(("  of which planning + parametrization", f"{r['planning_and_parametrization_s']:.3f} s", ""))
    rows.append((f"bare pybullet stepping, {r['physics_steps']} steps", f"{r['bare_physics_s']:.3f} s", ""))
    rows.append(("ratio run / bare physics", f"{r['ratio_run_to_bare']:.2f}x", "<= 2.5x"))
    rows.append(("ratio closed loop (no planning) / bare", f"{r['ratio_loop_to_bare']:.2f}x", ""))
    ob = bench_obstacle()
    rows.append(("obstacle.yaml: OMPL planning", f"{ob['planning_s']:.3f} s", ""))
    rows.append(("obstacle.yaml: toppra parametrization", f"{ob['parametrization_s']:.3f} s", ""))
    rows.append(("obstacle.yaml: simulation (rest of the run)", f"{ob['simulation_s']:.3f} s", ""))
    cold, warm = bench_tune_parallel(), bench_tune_parallel()
    rows.append(("tune-kf 3x3 grid, --jobs 2: sum of runs / wall", f"{cold['ratio']:.2f}x", "close to 2x"))
    rows.append(("  the same, worker server already started", f"{warm['ratio']:.2f}x", ""))
    ik = bench_cartesian_ik()
    rows.append(
        (f"analytic IK, 0.5 m path at 1 mm ({ik['points']} poses)", f"{ik['total_ms']:.1f} ms", "< 50 ms")
    )
    kf = bench_estimator()
    rows.append(
        ("KF predict+update, 6-joint bias model (median)", f"{kf['predict_update_us']:.1f} us", "< 50 us")
    )
    rows.append(
        ("KF delayed reading, 10-step rewind (median)", f"{kf['delayed_replay_10_us']:.1f} us", "< 500 us")
    )
    from igps_cli.experiments.batch import bench_batch

    b = bench_batch()
    rows.append(
        (
            f"batch, {b['runs']:.0f} runs: jobs=1 / jobs=2 wall",
            f"{b['serial_wall_s']:.1f} / {b['pool_wall_s']:.1f} s",
            "",
        )
    )
    rows.append(("batch speed-up jobs=2 vs jobs=1", f"{b['speedup_jobs2_vs_jobs1']:.2f}x", ">= 1.7x"))
    rows.append(
        (
            "Dask per-run overhead vs pool (running LocalCluster)",
            f"{100 * b['dask_warm_overhead_fraction']:+.1f} %",
            "< 10 %",
        )
    )
    rows.append(
        (
            "--executor dask incl. LocalCluster start, whole batch",
            f"{100 * b['dask_overhead_fraction']:+.1f} %",
            "",
        )
    )
    rows.append(("same numbers on every executor", "yes" if b["same_numbers"] else "NO", "yes"))
    width = max(len(a) for a, _, _ in rows)
    print(f"{'figure':<{width}}  {'measured':>12}  target")
    for a, b, c in rows:
        print(f"{a:<{width}}  {b:>12}  {c}")


if __name__ == "__main__":
    main()
