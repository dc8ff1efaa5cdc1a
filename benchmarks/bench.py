"""``make bench``: the speed figures the issues ask for, measured in one process on this machine.

Speed goals live here, not in timed tests: each figure is printed with its target, nothing asserts.
"""

from __future__ import annotations

import json
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from igps_cli.config import REPO_ROOT, ScenarioConfig, load_config

CONFIGS = REPO_ROOT / "configs"
#: the arm's pose for bare stepping and the micro-benchmarks' seed (upright, elbow bent)
HOME = np.array([0.0, -1.57, 1.57, -1.57, -1.57, 0.0])


def _bare_stepping(cfg: ScenarioConfig, steps: int) -> tuple[float, float]:
    """Wall and CPU seconds of ``steps`` bare PyBullet steps of the scenario's true robot (no drives)."""
    from igps_cli.world import World, sample_kinematic_errors

    errors = sample_kinematic_errors(cfg.robot.errors, np.random.default_rng(0))
    with World(cfg.robot.urdf, cfg.robot, errors, cfg.sim.physics_hz, cfg.sim.solver_iterations) as w:
        w.reset(HOME)
        t0, c0 = time.perf_counter(), time.process_time()
        w.step_bare(steps)
        return time.perf_counter() - t0, time.process_time() - c0


def bench_run_vs_physics(repeats: int = 3) -> dict[str, float]:
    """Wall time of run_scenario on configs/joint_traj.yaml against bare PyBullet stepping of its robot.

    Each repetition runs the scenario, then bare-steps its robot for as many steps, so a machine whose speed
    drifts affects both alike; the minimum of each is kept. The closed loop is the run minus its set-up
    (from the call to the first physics step, marked through ``IGPS_FIRST_STEP_FILE``) and its planning.
    """
    from igps_cli.runner import FIRST_STEP_ENV, run_scenario

    cfg = load_config(CONFIGS / "joint_traj.yaml")
    walls, setup, plan, bare, steps = [], [], [], [], 0
    cpu_run, cpu_bare = [], []  # CPU seconds of this process: less moved by a busy machine than wall time
    saved = os.environ.get(FIRST_STEP_ENV)
    try:
        with tempfile.TemporaryDirectory() as tmp:
            mark = Path(tmp) / "first-step"
            os.environ[FIRST_STEP_ENV] = str(mark)
            for _ in range(repeats):
                mark.unlink(missing_ok=True)
                t0, t0_wall, c0 = time.perf_counter(), time.time(), time.process_time()
                r = run_scenario(cfg, out_dir=Path(tmp))
                walls.append(time.perf_counter() - t0)
                cpu_run.append(time.process_time() - c0)
                setup.append(float(mark.read_text().split()[0]) - t0_wall)
                tr = r.summary.trajectory
                plan.append(tr.planning_time_s + tr.parametrization_time_s)
                steps = round(r.summary.sim_duration_s * cfg.sim.physics_hz)
                wall, cpu = _bare_stepping(cfg, steps)
                bare.append(wall)
                cpu_bare.append(cpu)
    finally:
        if saved is None:
            os.environ.pop(FIRST_STEP_ENV, None)
        else:
            os.environ[FIRST_STEP_ENV] = saved
    run_s, bare_s, plan_s, setup_s = min(walls), min(bare), min(plan), min(setup)
    return {
        "physics_steps": steps,
        "run_wall_s": run_s,
        "setup_s": setup_s,
        "planning_and_parametrization_s": plan_s,
        "bare_physics_s": bare_s,
        "ratio_run_to_bare": run_s / bare_s,
        "ratio_loop_to_bare": (run_s - setup_s - plan_s) / bare_s,
        "cpu_ratio_run_to_bare": min(cpu_run) / min(cpu_bare),
    }


def bench_step_floor(steps: int, repeats: int = 3) -> dict[str, float]:
    """What no per-tick optimisation can remove: the drives' and springs' physics steps, against bare ones.

    The scenario's own robot, drives and springs (``Simulation.power_up``), a held set-point, ``steps``
    calls of ``World.step`` (read the joints, the torques in Python, write them, step) and as many bare
    steps, alternated; the minimum of each. A run's closed loop adds its control ticks to this.
    """
    from igps_cli.io.recorder import NullRecorder
    from igps_cli.runner import Simulation

    cfg = load_config(CONFIGS / "joint_traj.yaml")
    q0 = HOME
    driven, bare = [], []
    sim = Simulation(cfg, NullRecorder())
    try:
        w = sim.world
        for _ in range(repeats):
            sim.power_up(q0)
            w.command(q0, np.zeros(6), sim.nominal.inverse_dynamics(q0, np.zeros(6), np.zeros(6)))
            t0 = time.perf_counter()
            for _ in range(steps):
                w.step()
            driven.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            w.step_bare(steps)
            bare.append(time.perf_counter() - t0)
    finally:
        sim.close()
    return {"driven_s": min(driven), "bare_s": min(bare), "ratio": min(driven) / min(bare)}


#: What a closed loop exists to do: each part's methods ("module:Class.method"), timed where the runner
#: calls them, inside the control ticks of a real run (``bench_loop_parts``). None calls another of these.
LOOP_PARTS: dict[str, tuple[str, ...]] = {
    "physics, drives and springs": ("igps_cli.world:World.step",),
    "encoder and iGPS readings": (
        "igps_cli.sensors.encoder:Encoder.read",
        "igps_cli.sensors.pose_tracker:PoseTracker.read",
    ),
    "filter": tuple(f"igps_cli.estimation.filter:Estimator.{m}" for m in ("advance", "add_own")),
    "IK": ("igps_cli.kinematics:IkSolver.solve",),
    "dynamics and truth": (
        "igps_cli.world:NominalDynamics.inverse_dynamics",
        "igps_cli.world:World.tool_pose",
        "igps_cli.world:World.motor_state",
    ),
    "log": (
        *(f"igps_cli.io.recorder:Recorder.{m}" for m in ("joint_state", "pose", "tf")),
        "igps_cli.tf_tree:LinkTree.moving",  # the true arm's link transforms, computed for the log alone
    ),
}


def loop_part_methods() -> list[tuple[str, type, str]]:
    """(part, class, method name) of every method of :data:`LOOP_PARTS`."""
    import importlib

    out = []
    for part, methods in LOOP_PARTS.items():
        for spec in methods:
            module, qualified = spec.split(":")
            cls_name, method = qualified.split(".")
            out.append((part, getattr(importlib.import_module(module), cls_name), method))
    return out


class _PartTimers:
    """Timers for :func:`bench_loop_parts`: wrapped methods add their time to a part inside a control tick."""

    def __init__(self) -> None:
        self.parts = dict.fromkeys(LOOP_PARTS, 0.0)
        self.calls = 0  # timed part calls, each adding one timer's cost to the loop
        self.loop_s = 0.0
        self.ticks = 0
        self._inside = False

    def part(self, fn, part: str):
        """``fn`` timed under ``part`` when called inside a control tick."""
        clock = time.perf_counter

        def timed(*args, **kwargs):
            if not self._inside:
                return fn(*args, **kwargs)
            self.calls += 1
            t0 = clock()
            out = fn(*args, **kwargs)
            self.parts[part] += clock() - t0
            return out

        return timed

    def tick(self, fn):
        """``Simulation.control_tick`` timed, the parts' timers on while it runs."""
        clock = time.perf_counter

        def timed(*args, **kwargs):
            self._inside = True
            t0 = clock()
            try:
                return fn(*args, **kwargs)
            finally:
                self.loop_s += clock() - t0
                self.ticks += 1
                self._inside = False

        return timed


def bench_loop_parts(repeats: int = 3) -> dict[str, object]:
    """Where a closed loop's time goes: its own parts against everything between them, in a real run.

    ``run_scenario(configs/joint_traj.yaml)`` with each method of :data:`LOOP_PARTS` and
    ``Simulation.control_tick`` wrapped in a timer (class attributes, put back afterwards; the run and its
    numbers are the usual ones). The loop is the time inside the control ticks; a part counts only there,
    not in set-up, planning or scoring. The timers' own cost (calibrated on an empty call) is taken off the
    loop. The fastest of ``repeats`` loops with its parts, and the fastest of as many bare steppings of its
    robot (one after each run). The parts are what no
    rearrangement of the runner removes without changing a number; the rest is the runner, the strategy,
    the control law and the estimation stage's own code.
    """
    from igps_cli.runner import Simulation, run_scenario

    cfg = load_config(CONFIGS / "joint_traj.yaml")
    best: dict[str, object] | None = None
    bare: list[float] = []
    for _ in range(repeats):
        timers = _PartTimers()
        saved = [(Simulation, "control_tick", Simulation.__dict__["control_tick"])]
        Simulation.control_tick = timers.tick(Simulation.__dict__["control_tick"])
        for part, cls, method in loop_part_methods():
            saved.append((cls, method, cls.__dict__[method]))
            setattr(cls, method, timers.part(cls.__dict__[method], part))
        try:
            with tempfile.TemporaryDirectory() as tmp:
                r = run_scenario(cfg, out_dir=Path(tmp))
        finally:
            for cls, method, fn in saved:
                setattr(cls, method, fn)
        bare.append(_bare_stepping(cfg, round(r.summary.sim_duration_s * cfg.sim.physics_hz))[0])
        loop_s = timers.loop_s - timers.calls * _timer_cost()
        row = {"loop_s": loop_s, "ticks": timers.ticks, "parts_s": timers.parts}
        if best is None or loop_s < best["loop_s"]:
            best = row  # the fastest loop, with its own parts; the fastest bare stepping, as elsewhere
    assert best is not None
    parts_s = sum(best["parts_s"].values())
    bare_s = min(bare)
    return best | {
        "bare_s": bare_s,
        "own_parts_s": parts_s,
        "ratio_loop_to_bare": best["loop_s"] / bare_s,
        "ratio_parts_to_bare": parts_s / bare_s,
        "rest_per_tick_us": 1e6 * (best["loop_s"] - parts_s) / best["ticks"],
    }


def _timer_cost(n: int = 20000) -> float:
    """Seconds a part's timer adds to a call beyond what it measures (least of 3 tries, an empty call)."""
    timers = _PartTimers()
    timers._inside = True
    part = next(iter(timers.parts))

    def empty() -> None:
        return None

    timed = timers.part(empty, part)
    clock = time.perf_counter
    costs = []
    for _ in range(3):
        t0 = clock()
        for _ in range(n):
            empty()
        plain = clock() - t0
        timers.parts[part] = 0.0
        t0 = clock()
        for _ in range(n):
            timed()
        costs.append((clock() - t0 - plain - timers.parts[part]) / n)
    return max(0.0, min(costs))


#: (what is varied, its --set key, three values, the unit the cost is counted in): docs/performance.md
#: "How a run's cost grows"
GROWTH = (
    ("trajectory.start_settle_s", (1.0, 4.0, 7.0), "simulated s"),
    ("sim.physics_hz", (500, 1000, 2000), "physics step"),
    ("sensors.igps.rate_hz", (10.0, 40.0, 100.0), "iGPS reading"),
)


def bench_growth(repeats: int = 2) -> list[dict[str, object]]:
    """How a run's CPU time grows with simulated duration, physics rate and iGPS readings: 3 points each.

    ``run_scenario(configs/joint_traj.yaml)`` with one setting changed, the minimum CPU time of ``repeats``,
    beside bare stepping of as many steps, and the cost of one more unit (least squares over the three).
    """
    from igps_cli.runner import run_scenario

    out = []
    with tempfile.TemporaryDirectory() as tmp:
        run_scenario(load_config(CONFIGS / "joint_traj.yaml"), out_dir=Path(tmp))  # the lazy imports, once
        for key, values, unit in GROWTH:
            run_s, bare_s, steps, units = [], [], [], []
            for value in values:
                cfg = load_config(CONFIGS / "joint_traj.yaml", {key: value})
                cpu = []
                for _ in range(repeats):
                    c0 = time.process_time()
                    r = run_scenario(cfg, out_dir=Path(tmp))
                    cpu.append(time.process_time() - c0)
                n = round(r.summary.sim_duration_s * cfg.sim.physics_hz)
                bare_s.append(_bare_stepping(cfg, n)[1])
                run_s.append(min(cpu))
                steps.append(n)
                readings = r.summary.sensors.igps_readings if r.summary.sensors else 0
                units.append({"simulated s": r.summary.sim_duration_s, "physics step": n}.get(unit, readings))
            slope = float(np.polyfit(units, run_s, 1)[0])
            out.append(
                {"key": key, "values": values, "unit": unit, "steps": steps, "units": units}
                | {"run_cpu_s": run_s, "bare_cpu_s": bare_s, "slope_s_per_unit": slope}
            )
    return out


def _igps(*args: str, env: dict[str, str] | None = None, cwd: Path = REPO_ROOT) -> tuple[float, int]:
    """Wall time of one ``python -m igps_cli ...`` process, from launch to exit, and its exit code."""
    t0 = time.perf_counter()
    proc = subprocess.run(
        [sys.executable, "-m", "igps_cli", *args],
        env={**os.environ, **(env or {})},
        cwd=cwd,
        capture_output=True,
        check=False,
    )
    return time.perf_counter() - t0, proc.returncode


def bench_startup(repeats: int = 3) -> dict[str, float]:
    """A command's start-up, from outside: ``igps run`` to its first physics step, ``--help``, a bad input.

    Each is the minimum over ``repeats`` fresh processes. The first physics step is the wall-clock time the
    run writes to ``IGPS_FIRST_STEP_FILE``, less the time just before the process was launched.
    """
    first, first_cpu, whole, help_s, bad_s, key_s = [], [], [], [], [], []
    with tempfile.TemporaryDirectory() as tmp:
        mark = Path(tmp) / "first-step"
        for _ in range(repeats):
            mark.unlink(missing_ok=True)
            t0 = time.time()
            wall, code = _igps(
                "run",
                str(CONFIGS / "joint_traj.yaml"),
                "--quiet",
                "--out",
                tmp,
                env={"IGPS_FIRST_STEP_FILE": str(mark)},
            )
            if code != 0:
                raise RuntimeError(f"bench_startup: igps run exited with {code}")
            wall_at_step, cpu_at_step = (float(v) for v in mark.read_text().split()[:2])
            first.append(wall_at_step - t0)
            first_cpu.append(cpu_at_step)
            whole.append(wall)
            help_s.append(_igps("--help")[0])
            wall, code = _igps("run", str(Path(tmp) / "missing.yaml"))
            if code != 2:
                raise RuntimeError(f"bench_startup: igps run missing.yaml exited with {code}, not 2")
            bad_s.append(wall)
            typo = Path(tmp) / "typo.yaml"  # a mistake only the scenario models find
            typo.write_text(f"extends: {CONFIGS / 'joint_traj.yaml'}\nsensors:\n  igps:\n    rate_hzz: 40\n")
            wall, code = _igps("run", str(typo))
            if code != 2:
                raise RuntimeError(f"bench_startup: igps run with an unknown key exited with {code}, not 2")
            key_s.append(wall)
    return {
        "first_step_s": min(first),
        "first_step_cpu_s": min(first_cpu),
        "run_command_s": min(whole),
        "help_s": min(help_s),
        "bad_input_s": min(bad_s),
        "unknown_key_s": min(key_s),
    }


def _jobs_speedup(
    name: str, *args: str, repeats: int, runs_in: Callable[[Path], list[float]] | None = None
) -> dict[str, float]:
    """Whole ``igps`` commands, launch to exit, with ``--jobs 1`` against ``--jobs 2``.

    Alternated so that both see the same machine, each in a fresh output folder; the minimum of each.
    ``runs_in`` reads the wall times of the command's runs from its output folder: given, the result also
    holds their sum for the fastest command of each (``jobs1_runs_s``) and how many there were (``runs``).
    """
    walls: dict[int, list[tuple[float, list[float]]]] = {1: [], 2: []}
    for _ in range(repeats):
        for jobs in (1, 2):
            with tempfile.TemporaryDirectory() as tmp:
                wall, code = _igps(*args, "--jobs", str(jobs), "--quiet", "--out", tmp)
                runs = runs_in(Path(tmp)) if runs_in is not None and code == 0 else []
            if code != 0:
                raise RuntimeError(f"{name}: igps {args[0]} --jobs {jobs} exited with {code}")
            walls[jobs].append((wall, runs))
    (one, runs_1), (two, runs_2) = min(walls[1]), min(walls[2])
    out = {"jobs1_wall_s": one, "jobs2_wall_s": two, "speedup": one / two}
    if runs_in is not None:
        out |= {"runs": float(len(runs_1)), "jobs1_runs_s": sum(runs_1), "jobs2_runs_s": sum(runs_2)}
    return out


def bench_tune_cold(repeats: int = 2) -> dict[str, float]:
    """``igps tune-kf`` on a cold 3 x 3 grid (a fresh process, no point computed yet): --jobs 1 against 2."""
    grid = ("--q-bias", "1e-10:1e-8:3", "--r-igps", "1e-7:1e-5:3")
    return _jobs_speedup(
        "bench_tune_cold", "tune-kf", str(CONFIGS / "joint_traj.yaml"), *grid, repeats=repeats
    )


def _batch_run_walls(folder: Path) -> list[float]:
    """The wall time of every run of an ``igps batch`` output folder, from its ``results/*.json``."""
    return [json.loads(p.read_text())["wall_s"] for p in sorted((folder / "results").glob("*.json"))]


def bench_batch_commands(repeats: int = 2) -> dict[str, float]:
    """``igps batch`` as a user waits for it, launch to exit: ``--jobs 1`` against ``--jobs 2``.

    The eight runs of ``bench_batch`` (configs/ci over seeds 1 and 2, slowed to about 2 s a run, no
    expectations). Whole commands count what each pays for its imports: the serial one in its first run,
    the pool in its fork server. The runs' own wall times are kept too, for ``batch_size_model``.
    """
    from igps_cli.experiments.batch import BENCH_SPEED_M_S

    with tempfile.TemporaryDirectory() as tmp:
        matrix = Path(tmp) / "matrix.yaml"
        matrix.write_text("seed: [1, 2]\n")
        sets = ("--set", f"trajectory.max_tool_speed_m_s={BENCH_SPEED_M_S}", "--set", "expect=null")
        args = ("batch", str(CONFIGS / "ci"), "--matrix", str(matrix), *sets)
        return _jobs_speedup("bench_batch_commands", *args, repeats=repeats, runs_in=_batch_run_walls)


def batch_size_model(measured: dict[str, float], target: float = 1.9) -> dict[str, float]:
    """What each ``igps batch`` command pays once and per run, and what bounds ``--jobs 2``'s speed-up.

    From one command of each (``bench_batch_commands``): a run costs its command ``per_run_j`` = the runs'
    summed wall time / (jobs x runs), a worker's share of a run; the rest of the command's wall time,
    ``once_j``, is what no second core shares: the imports before the first run (the serial command's in
    it), a worker idle while the other finishes the last run, the table and the exit. Two bounds follow:

    - ``slowdown``: how much longer a run takes beside another than alone (``2 per_run_2 / per_run_1 - 1``);
      however many runs, the speed-up stays below ``bound`` = 2 / (1 + slowdown);
    - ``runs_for_target``: were two runs at once each as fast as one alone, the smallest number of runs of
      this length whose speed-up ``(once_1 + n per_run_1) / (once_2 + n per_run_1 / 2)`` reaches
      ``target``: what the costs paid once alone ask.

    The serial command imports toppra inside its first run (about half a second), the pool's fork server
    before any: that import counts in the serial runs' share and in the pool's ``once``, so ``slowdown``
    is understated and ``runs_for_target`` overstated by about that much.
    """
    n = measured["runs"]
    fit: dict[str, float] = {}
    for jobs in (1, 2):
        per_run = measured[f"jobs{jobs}_runs_s"] / (jobs * n)
        fit[f"jobs{jobs}_per_run_s"] = per_run
        fit[f"jobs{jobs}_once_s"] = measured[f"jobs{jobs}_wall_s"] - n * per_run
    fit["slowdown"] = 2 * fit["jobs2_per_run_s"] / fit["jobs1_per_run_s"] - 1
    fit["bound"] = 2 / (1 + fit["slowdown"])
    # target (once_2 + n r / 2) <= once_1 + n r  <=>  n r (1 - target / 2) >= target once_2 - once_1
    need = target * fit["jobs2_once_s"] - fit["jobs1_once_s"]
    per_run = fit["jobs1_per_run_s"] * (1 - target / 2)
    fit["runs_for_target"] = float(max(1, math.ceil(need / per_run))) if target < 2 else math.inf
    return fit


def bench_cartesian_ik() -> dict[str, float]:
    """IK of a 1 mm-step Cartesian path over 0.5 m with the analytic solver."""
    from igps_cli.kinematics import IkSolver, load_chain, pose_from_list
    from igps_cli.trajectory import cartesian_path

    chain = load_chain(REPO_ROOT / "robots" / "ur5.urdf")
    ik = IkSolver(chain, REPO_ROOT / "robots" / "ur5.urdf", "analytic")
    a = pose_from_list([0.45, -0.25, 0.25, 1.0, 0.0, 0.0, 0.0])
    b = pose_from_list([0.45, 0.25, 0.25, 1.0, 0.0, 0.0, 0.0])
    q0 = ik.solve(a, HOME)
    times = []
    for _ in range(5):
        t0 = time.perf_counter()
        path = cartesian_path(ik, q0, [b], eef_step_m=0.001)
        times.append(time.perf_counter() - t0)
    return {"points": len(path.q), "total_ms": 1e3 * statistics.median(times)}


def bench_sensing(ticks: int = 1000, repeats: int = 5) -> dict[str, float]:
    """Per-call cost of the sensing and estimation path of a run, on joint_traj.yaml's own set-up.

    The real encoder and iGPS of the scenario read a moving arm (the true tool pose from the chain's FK);
    what arrives goes through the estimation stage (IK, filter) as in a run. Each figure is the least over
    ``repeats`` of the mean over the calls: the stage per control tick (an iGPS reading every third one),
    the analytic IK per reading, and the two sensors' ``read`` per reading.
    """
    from igps_cli.config import controller_urdf, with_strategy_kf
    from igps_cli.estimation.stage import EstimationStage
    from igps_cli.io.recorder import NullRecorder
    from igps_cli.kinematics import IkSolver, fk, load_chain
    from igps_cli.sensors import ENCODER, IGPS, make_sensors

    cfg = load_config(CONFIGS / "joint_traj.yaml")
    physics_hz = int(cfg.sim.physics_hz)
    cpt = round(physics_hz / cfg.controller.rate_hz)
    urdf = controller_urdf(cfg)
    chain = load_chain(urdf)
    home = HOME

    def q_at(i: int) -> np.ndarray:  # a slow swing of every joint, 0.2 rad
        return home + 0.2 * np.sin(np.full(6, i / physics_hz))

    clock = time.perf_counter
    best = {"stage_tick_us": np.inf, "ik_solve_us": np.inf, "igps_read_us": np.inf, "encoder_read_us": np.inf}
    for _ in range(repeats):
        rngs = [np.random.default_rng(s) for s in range(4)]
        sensors = make_sensors(
            cfg, physics_hz, ticks * cpt, {ENCODER: rngs[0], IGPS: rngs[1]}, rngs[2], rngs[3]
        )
        encoder, tracker = sensors[ENCODER], sensors[IGPS]
        ik = IkSolver(chain, urdf, cfg.trajectory.ik, cfg.robot.model)
        stage = EstimationStage(with_strategy_kf(cfg), ik, physics_hz, cpt, NullRecorder())
        t_stage = t_igps = t_enc = 0.0
        n_igps = 0
        for k in range(0, ticks * cpt, cpt):
            q, dq = q_at(k), np.zeros(6)
            t0 = clock()
            enc = encoder.read(k, q, dq)
            t_enc += clock() - t0
            arrived = [tracker.arrived_pose(r) for r in tracker.deliver(k)]
            t0 = clock()
            stage.update(k, enc, arrived)
            t_stage += clock() - t0
            for i in range(k, k + cpt):
                if tracker.due(i):
                    T = fk(chain, q_at(i))
                    t0 = clock()
                    tracker.take(i, _PoseProbe(T))
                    t_igps += clock() - t0
                    n_igps += 1
        poses = [(fk(chain, q_at(i)), q_at(i) + 1e-3) for i in range(0, ticks * cpt, 3 * cpt)]
        t0 = clock()
        for T, seed in poses:
            ik.solve(T, seed)
        t_ik = clock() - t0
        row = {
            "stage_tick_us": 1e6 * t_stage / ticks,
            "ik_solve_us": 1e6 * t_ik / len(poses),
            "igps_read_us": 1e6 * t_igps / max(n_igps, 1),
            "encoder_read_us": 1e6 * t_enc / ticks,
        }
        best = {key: min(best[key], row[key]) for key in best}
    return best


class _PoseProbe:
    """The true tool pose for one reading (what the runner's probe gives a sensor)."""

    def __init__(self, T: np.ndarray) -> None:
        self._T = T

    def tool_pose(self) -> np.ndarray:
        return self._T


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


def bench_recorder(ticks: int = 857, repeats: int = 5) -> dict[str, float]:
    """Per-message cost of the MCAP recorder on a run's mix of messages, file creation to finished file.

    The mix is configs/joint_traj.yaml's per 125 Hz control tick (857 ticks): five JointStates with one
    to three arrays, two poses from a matrix's columns, the arm's six moving links as one TF; on every third
    tick an iGPS pose logged on arrival with its joint solution and its TF; after the motion a pose and an
    error vector per tick, stamped back in time. The arguments are made beforehand, so only the recorder is
    timed (encoding, chunking, zstd, indexes, the summary); the minimum over ``repeats`` files.
    """
    import xml.etree.ElementTree as ET

    from igps_cli.io.recorder import Recorder
    from igps_cli.kinematics import JOINT_NAMES
    from igps_cli.names import IGPS
    from igps_cli.tf_tree import BASE_FRAME, MEASURED_TOOL_FRAME, LinkTree, urdf_joints

    links = LinkTree(urdf_joints(ET.parse(REPO_ROOT / "robots" / "ur5.urdf").getroot()), JOINT_NAMES)

    rng = np.random.default_rng(0)
    dt = 8_000_000  # one control tick, ns
    calls: list[tuple[str, tuple]] = []
    for k in range(ticks):
        ns = k * dt
        q, qd, qdd, tau = rng.normal(size=(4, 6))
        T = np.eye(4)
        T[:3, 3] = rng.normal(size=3)
        quat = rng.normal(size=4)
        calls += [
            ("joint_state", ("/joint_states/encoder", max(ns - dt, 0), ns, JOINT_NAMES, q, qd)),
            ("joint_state", ("/joint_states/estimate", ns, ns, JOINT_NAMES, q + 1e-4)),
            ("joint_state", ("/joint_states/desired", ns, ns, JOINT_NAMES, q, qd, qdd)),
            ("joint_state", ("/joint_states/command", ns, ns, JOINT_NAMES, q, qd, tau)),
            ("joint_state", ("/joint_states/true", ns, ns, JOINT_NAMES, q - 1e-4, qd)),
            ("pose", ("/ee/desired", ns, ns, BASE_FRAME, T[:3, 3], quat)),
            ("pose", ("/ee/true", ns, ns, BASE_FRAME, T[:3, 3], quat)),
            ("tf", ("/tf", ns, ns, links.moving(q))),
        ]
        if k % 3 == 0:
            calls.append(("pose", ("/igps/pose", ns, ns + 2 * dt, IGPS, T[:3, 3], quat)))
            calls.append(
                ("tf", ("/tf", ns + 2 * dt, ns + 2 * dt, [(IGPS, MEASURED_TOOL_FRAME, T[:3, 3], quat)]))
            )
            calls.append(("joint_state", ("/igps/joints", ns, ns + 2 * dt, JOINT_NAMES, q)))
    for k in range(ticks):
        calls.append(
            ("pose", ("/ee/motion", k * dt, k * dt, BASE_FRAME, rng.normal(size=3), rng.normal(size=4)))
        )
        calls.append(("vector3", ("/ee/error", k * dt, k * dt, BASE_FRAME, rng.normal(size=3))))
    best = float("inf")
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(repeats):
            t0 = time.perf_counter()
            with Recorder(Path(tmp) / "bench.mcap") as rec:
                methods = {name: getattr(rec, name) for name in ("joint_state", "pose", "vector3", "tf")}
                for name, args in calls:
                    methods[name](*args)
            best = min(best, time.perf_counter() - t0)
    return {"messages": len(calls), "total_ms": 1e3 * best, "per_message_us": 1e6 * best / len(calls)}


def main() -> None:
    """Print every figure with its target."""
    from benchmarks.estimator import bench_estimator

    rows: list[tuple[str, str, str]] = []
    r = bench_run_vs_physics()
    rows.append(("run_scenario(joint_traj.yaml) wall", f"{r['run_wall_s']:.3f} s", ""))
    rows.append(("  of which set-up (to the first physics step)", f"{r['setup_s']:.3f} s", ""))
    rows.append(("  of which planning + parametrization", f"{r['planning_and_parametrization_s']:.3f} s", ""))
    rows.append((f"bare pybullet stepping, {r['physics_steps']} steps", f"{r['bare_physics_s']:.3f} s", ""))
    rows.append(("ratio run / bare physics", f"{r['ratio_run_to_bare']:.2f}x", "<= 3.5x"))
    rows.append(
        ("  the same in CPU time (a busy machine moves it less)", f"{r['cpu_ratio_run_to_bare']:.2f}x", "")
    )
    rows.append(
        ("ratio closed loop (no set-up, planning) / bare", f"{r['ratio_loop_to_bare']:.2f}x", "<= 2.5x")
    )
    fl = bench_step_floor(r["physics_steps"])
    rows.append(("  floor: the drives' and springs' steps alone / bare", f"{fl['ratio']:.2f}x", ""))
    lp = bench_loop_parts()
    rows.append(
        ("the control ticks of a run, timed inside it / bare", f"{lp['ratio_loop_to_bare']:.2f}x", "")
    )
    rows.append(("  of which the loop's own parts / bare", f"{lp['ratio_parts_to_bare']:.2f}x", ""))
    for part, seconds in lp["parts_s"].items():
        rows.append((f"    {part}", f"{seconds / lp['bare_s']:.2f}x", ""))
    rows.append(
        ("  the runner's code between them, per control tick", f"{lp['rest_per_tick_us']:.0f} us", "")
    )
    st = bench_startup()
    rows.append(
        ("igps run joint_traj.yaml: launch to first physics step", f"{st['first_step_s']:.3f} s", "<= 0.5 s")
    )
    rows.append(("  the same in the process's CPU time", f"{st['first_step_cpu_s']:.3f} s", ""))
    rows.append(("igps run joint_traj.yaml: whole command", f"{st['run_command_s']:.3f} s", ""))
    rows.append(("igps --help", f"{st['help_s']:.3f} s", "<= 0.3 s"))
    rows.append(("igps run missing.yaml (bad input, exit 2)", f"{st['bad_input_s']:.3f} s", "<= 0.3 s"))
    rows.append(("igps run, an unknown key (bad input, exit 2)", f"{st['unknown_key_s']:.3f} s", "<= 0.3 s"))
    ob = bench_obstacle()
    rows.append(("obstacle.yaml: OMPL planning", f"{ob['planning_s']:.3f} s", ""))
    rows.append(("obstacle.yaml: toppra parametrization", f"{ob['parametrization_s']:.3f} s", ""))
    rows.append(("obstacle.yaml: simulation (rest of the run)", f"{ob['simulation_s']:.3f} s", ""))
    tk = bench_tune_cold()
    rows.append(
        (
            "tune-kf cold 3x3 grid: --jobs 1 / --jobs 2 wall",
            f"{tk['jobs1_wall_s']:.1f} / {tk['jobs2_wall_s']:.1f} s",
            "",
        )
    )
    rows.append(("tune-kf cold 3x3 grid speed-up, 2 cores", f"{tk['speedup']:.2f}x", ">= 1.6x"))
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
    mc = bench_recorder()
    rows.append(
        (
            f"MCAP recorder, a run's mix of {mc['messages']:.0f} messages: per message",
            f"{mc['per_message_us']:.2f} us",
            "",
        )
    )
    se = bench_sensing()
    rows.append(("estimation stage per control tick (IK, filter)", f"{se['stage_tick_us']:.1f} us", ""))
    rows.append(("  analytic IK of an iGPS reading", f"{se['ik_solve_us']:.1f} us", ""))
    rows.append(
        ("iGPS reading / encoder reading", f"{se['igps_read_us']:.1f} / {se['encoder_read_us']:.1f} us", "")
    )
    from benchmarks.batch import bench_batch

    b = bench_batch()
    rows.append(
        (
            f"run_batch in this process, {b['runs']:.0f} runs: jobs=1 / jobs=2 wall",
            f"{b['serial_wall_s']:.1f} / {b['pool_wall_s']:.1f} s",
            "",
        )
    )
    rows.append(
        (
            "  its speed-up (imports done before the serial one; the pool pays its server's)",
            f"{b['speedup_jobs2_vs_jobs1']:.2f}x",
            "",
        )
    )
    bc = bench_batch_commands()
    rows.append(
        (
            f"igps batch, {b['runs']:.0f} runs: --jobs 1 / --jobs 2, launch to exit",
            f"{bc['jobs1_wall_s']:.1f} / {bc['jobs2_wall_s']:.1f} s",
            "",
        )
    )
    rows.append(("igps batch speed-up --jobs 2 vs --jobs 1", f"{bc['speedup']:.2f}x", ">= 1.9x"))
    fit = batch_size_model(bc)
    rows.append(
        (
            "  paid once, --jobs 1 / --jobs 2 (all but the runs' shares)",
            f"{fit['jobs1_once_s']:.2f} / {fit['jobs2_once_s']:.2f} s",
            f"a run {fit['jobs1_per_run_s']:.2f} s alone",
        )
    )
    rows.append(
        (
            "  a run beside another against alone; the speed-up's bound",
            f"{100 * fit['slowdown']:+.1f} %",
            f"{fit['bound']:.2f}x",
        )
    )
    rows.append(
        (
            "  runs of this length 1.9x needs, by what is paid once",
            f"{fit['runs_for_target']:.0f}",
            "",
        )
    )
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
    for g in bench_growth():
        rows.append(
            (
                f"CPU growth, {g['key']} {'/'.join(f'{v:g}' for v in g['values'])}",
                f"{'/'.join(f'{v:.2f}' for v in g['run_cpu_s'])} s",
                f"bare {'/'.join(f'{v:.2f}' for v in g['bare_cpu_s'])} s, "
                f"{1e3 * float(g['slope_s_per_unit']):.3g} ms per {g['unit']} "
                f"({'/'.join(f'{u:g}' for u in g['units'])})",
            )
        )
    width = max(len(a) for a, _, _ in rows)
    print(f"{'figure':<{width}}  {'measured':>12}  target")
    for a, b, c in rows:
        print(f"{a:<{width}}  {b:>12}  {c}")


if __name__ == "__main__":
    main()
