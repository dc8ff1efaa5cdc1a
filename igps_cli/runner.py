"""Run one scenario end to end: the only module that knows the order of operations.

One clock: integer physics ticks ``k`` (t = k / physics_hz); the joint controller runs every
``physics_hz / controller.rate_hz`` ticks; sensors take readings on their own integer schedules and their
readings become available after their latency. The true world is touched only here and by the metrics.
"""

from __future__ import annotations

import contextlib
import math
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from igps_cli import config as C
from igps_cli.control import IntegralAction, JointControlLaw
from igps_cli.errors import (
    IgpsError,
    OutputError,
    PlanningError,
    SimulationError,
    name_source,
)
from igps_cli.estimation.stage import EstimationStage
from igps_cli.io.run_folder import LOG_NAME, MIN_FREE_BYTES, create_unique_folder, write_json, write_text
from igps_cli.kinematics import (
    JOINT_NAMES,
    IkSolver,
    fk,
    fk_batch,
    load_chain,
    pose_from_list,
    quat_from_matrix,
    require_ik,
)
from igps_cli.metrics import (
    ErrorMetrics,
    error_metrics,
    nearest_on_polyline,
    polyline,
    polyline_length,
    target_error,
)
from igps_cli.schema import N_JOINTS
from igps_cli.sensors import ENCODER, IGPS, EncoderReading, PoseTracker, make_sensors, tick_ns
from igps_cli.signals import Interrupted, check_stop
from igps_cli.strategies import LogSink, Move, Strategy, StrategyContext, Tick, strategy_class
from igps_cli.strategies.foreign import PluginStrategy, is_plugin
from igps_cli.summary import Expectation, ScoringFacts, SensorCounts, Summary, TrajectoryFacts
from igps_cli.tf_tree import BASE_FRAME, MEASURED_TOOL_FRAME, WORLD_FRAME
from igps_cli.trajectory import (
    CartesianPath,
    JointTrajectory,
    cartesian_path,
    import_toppra,
    retime,
    unreachable_line,
)
from igps_cli.versions import PACKAGES as PACKAGES  # re-exported: the library list summary.json records
from igps_cli.versions import package_versions


@dataclass(frozen=True)
class RunResult:
    """What one run produced."""

    config: C.ScenarioConfig
    metrics: ErrorMetrics
    summary: Summary
    run_dir: Path | None
    status: str = "complete"


@dataclass
class _Trace:
    """Per-control-tick arrays for the metrics (appended during scored ticks only)."""

    p_true: list = field(default_factory=list)
    p_desired: list = field(default_factory=list)
    quat_desired: list = field(default_factory=list)
    ns: list = field(default_factory=list)  # the tick of each sample, ns
    #: external-sensor positions (base frame, as the controller has them) that arrived while scored
    p_sensor: list = field(default_factory=list)


#: a file path in this variable: each run appends the wall-clock time (``time.time()``) of its first physics
#: step and the process's CPU time by then, so ``make bench`` can time a command from its launch to its
#: first step (imports and set-up included)
FIRST_STEP_ENV = "IGPS_FIRST_STEP_FILE"


def make_run_dir(parent: Path, name: str, strategy: str) -> Path:
    """A fresh, unique run folder ``<name>-<strategy>-<stamp>-<hex>``, refused on a nearly full disk."""
    return create_unique_folder(parent, f"{name}-{strategy}", min_free_bytes=MIN_FREE_BYTES)


def target_poses(cfg: C.ScenarioConfig) -> list[np.ndarray]:
    """The scenario's tool poses (4x4, base frame), from ``waypoints`` or the thesis's poses file."""
    return [pose_from_list(r) for r in C.target_pose_rows(cfg.trajectory)]


#: the run's independent random streams, from one seed: every part draws from its own, so changing one
#: sensor's settings never reshuffles another's noise. Index 3 is unused (it was the strategies' before
#: strategies became deterministic) and stays reserved so the later streams keep their values; a new
#: stream goes at the end.
STREAMS = ("errors", ENCODER, IGPS, "reserved", "faults", "calibration")


class _TickProbe:
    """The true state at a control tick, read once and shared by the log, the metrics and the sensors."""

    def __init__(self, q_m: np.ndarray, dq_m: np.ndarray, T_tool: np.ndarray) -> None:
        self._motor = (q_m, dq_m)
        self._T_tool = T_tool

    def motor_state(self) -> tuple[np.ndarray, np.ndarray]:
        return self._motor

    def tool_pose(self) -> np.ndarray:
        return self._T_tool


#: the shape of every per-joint array a strategy hands the controller
_SIX = (N_JOINTS,)


def all_finite(*vectors: np.ndarray) -> bool:
    """Whether every element of these small vectors is finite, checked every control tick.

    A finite sum of Python floats means every term is finite (about 0.3 us a 6-vector, against 3 us for
    ``np.isfinite(v).all()``); only a sum that is not (a NaN, an infinity, or finite terms that overflow)
    is checked element by element.
    """
    if math.isfinite(sum(sum(v.tolist()) for v in vectors)):
        return True
    return all(bool(np.isfinite(v).all()) for v in vectors)


class Simulation:
    """The closed loop of one run: world, sensors, estimation, strategy, controller, recorder.

    Each control tick runs the named steps of the data flow (docs/DESIGN.md) in order: :meth:`_check_health`,
    :meth:`_sense`, :meth:`_decide`, :meth:`_actuate`, :meth:`_record`, :meth:`_step_physics`.
    """

    def __init__(
        self,
        cfg: C.ScenarioConfig,
        recorder,
        progress: Callable[[float], None] | None = None,
        strategy_factory: Callable[[StrategyContext, object], Strategy] | None = None,
    ) -> None:
        from igps_cli.io.recorder import NullRecorder
        from igps_cli.world import NominalDynamics, World, sample_kinematic_errors, true_link_tree

        self.cfg = cfg
        self.rec = recorder
        self.progress = progress
        physics_hz = int(cfg.sim.physics_hz)
        self.physics_hz = physics_hz
        self.cpt = round(physics_hz / cfg.controller.rate_hz)  # physics ticks per control tick
        self.dt_c = self.cpt / physics_hz
        rngs = dict(
            zip(
                STREAMS,
                (np.random.default_rng(s) for s in np.random.SeedSequence(cfg.seed).spawn(len(STREAMS))),
                strict=True,
            )
        )
        # The controller's model (nominal or calibrated); the true world is always robot.urdf + errors.
        model_urdf = C.controller_urdf(cfg)
        self.chain = load_chain(model_urdf)
        self.ik = IkSolver(self.chain, model_urdf, cfg.trajectory.ik, cfg.robot.model)
        self.errors = sample_kinematic_errors(cfg.robot.errors, rngs["errors"])
        self.world = World(cfg.robot.urdf, cfg.robot, self.errors, physics_hz, cfg.sim.solver_iterations)
        #: the true arm's tf tree, for the log; a run that keeps none (a sweep's) pays nothing for it
        self.links = None if isinstance(recorder, NullRecorder) else true_link_tree(self.world.urdf_text)
        self.scene = make_scene(cfg)
        self.nominal = NominalDynamics(model_urdf, client=self.scene.client_id)
        # The same obstacles stand in the true world; contacts with them are counted, never planned on.
        self.obstacle_bodies = self.scene.add_to_world(self.world.client) if self.scene.obstacles else []
        self.obstacle_contacts = 0
        self.first_contact_s: float | None = None
        self.max_ticks = int(cfg.sim.max_duration_s * physics_hz)
        self.rotor_inertia = np.array(cfg.robot.errors.rotor_inertia_kgm2)
        #: a joint faster than this (rad/s) means the simulation diverged (Python floats: checked every tick)
        self._diverged_speed = (self.chain.velocity_limits * 2.0 + 0.5).tolist()
        self.sensors = make_sensors(
            cfg, physics_hz, self.max_ticks, rngs, rngs["faults"], rngs["calibration"]
        )
        self.tracker: PoseTracker = self.sensors[IGPS]  # type: ignore[assignment]
        self._with_controller = [s for s in self.sensors.values() if s.with_controller]
        self._asynchronous = [s for s in self.sensors.values() if not s.with_controller]
        ctx = StrategyContext(
            trajectory=cfg.trajectory,
            chain=self.chain,
            ik=self.ik,
            physics_hz=physics_hz,
            dt_s=self.dt_c,
            log=LogSink(recorder),
        )
        # A factory (tune-kf --measure-r records the sensors through one) instead of the scenario's own.
        factory = strategy_factory or strategy_class(cfg.strategy)
        if is_plugin(factory):  # code igps cannot trust to return, to keep stdout clean or to stay in bounds
            strategy: Strategy | PluginStrategy = PluginStrategy.build(
                factory, cfg.strategy, ctx, cfg.strategy_options()
            )
        else:
            strategy = factory(ctx, cfg.strategy_options())
        self.strategy = strategy
        self.estimation = (
            EstimationStage(C.with_strategy_kf(cfg), self.ik, physics_hz, self.cpt, recorder)
            if strategy.uses_estimate
            else None
        )
        self.k = 0
        self._first_step_file = os.environ.get(FIRST_STEP_ENV)
        self.trace = _Trace()
        self.hold_trace = _Trace()  # the opt-in convergence hold before the motion, scored on its own
        #: whether the strategy acts (from the motion on, or from an opt-in correction hold)
        self.correcting = False
        self.correction_start_k: int | None = None
        self.scoring_start_k: int | None = None
        self._log = ctx.log
        self.hold_metrics: ErrorMetrics | None = None
        self.run_warnings: list[str] = []  # found while running (the set-up's own come from the stages)
        #: the joint controller's law: the strategy's own (joint_loop), else the controller: section's
        self.control_law: JointControlLaw = strategy.control_law() or IntegralAction(
            cfg.controller.integral_time_s, cfg.controller.feedback_gain, self.dt_c
        )
        self.last_enc: EncoderReading | None = None
        self.target_pos_mm: list[float] = []
        self.target_rot_deg: list[float] = []
        self.planning_time_s = 0.0
        self.parametrization_time_s = 0.0
        self.trajectory_duration_s = 0.0
        self.peak_velocity = np.zeros(6)
        self.planners: list[str] = []
        self.path_length_rad = 0.0
        #: the counters as the run ended (``sensor_counts``)
        self._final_counts: dict[str, int] | None = None

    # ---------------------------------------------------------------------------------- set-up
    def close(self) -> None:
        """Release the physics clients."""
        self.world.close()
        self.nominal.close()
        self.scene.close()

    def start(self, poses: list[np.ndarray]) -> tuple[np.ndarray, list[np.ndarray]]:
        """Start configuration and the poses still to visit.

        Without ``start_joints`` a pose mode starts at its first pose (IK nearest to HOME), as the thesis's
        runs began on the path; a joints mode starts at HOME.
        """
        given = self.cfg.trajectory.start_joints
        if given is not None:
            return np.array(given, dtype=float), poses
        home = np.array(C.HOME)
        if self.cfg.trajectory.mode == "joints" or not poses:
            return home, poses
        return require_ik(self.ik, poses[0], home, "waypoint 0"), poses[1:]

    def _servo_gains(self, q: np.ndarray) -> None:
        J = self.nominal.mass_matrix_diagonal(q) + self.rotor_inertia
        w = 2 * math.pi * self.cfg.controller.servo_bandwidth_hz
        z = self.cfg.controller.servo_damping_ratio
        # At high frequency a motor behind a spring moves only its rotor; a rigid joint moves the link too.
        stiff = self.cfg.robot.errors.stiffness_nm_per_rad or [None] * 6
        hf = np.where([s is None for s in stiff], J, self.rotor_inertia)
        self.world.set_servo_gains(J * w * w, 2 * z * J * w, self.chain.effort_limits, hf)

    # ---------------------------------------------------------------------------------- planning
    def plan_trajectory(self, q_from: np.ndarray, move: Move) -> JointTrajectory:
        """The trajectory a move would have, without counting it in the run's planning facts.

        For the score's reference: the uncorrected plan of a move the strategy corrected.
        """
        stats = (
            self.planning_time_s,
            self.parametrization_time_s,
            self.trajectory_duration_s,
            self.path_length_rad,
            self.peak_velocity.copy(),
            list(self.planners),
        )
        try:
            return self.plan_move(q_from, move)
        finally:
            (
                self.planning_time_s,
                self.parametrization_time_s,
                self.trajectory_duration_s,
                self.path_length_rad,
                self.peak_velocity,
                self.planners,
            ) = stats

    def plan_move(self, q_from: np.ndarray, move: Move) -> JointTrajectory:
        """Joint path and trajectory for one move, timed into planning and parametrization.

        The libraries are imported before the clocks start: a process's first move would otherwise count
        toppra's import (0.4 s, with scipy.interpolate) and OMPL's as planning, ten times the work itself,
        and the summary's times would depend on what the process had run before.
        """
        tcfg = self.cfg.trajectory
        import_toppra()
        if move.kind != "cartesian":
            import igps_cli.planning  # noqa: F401 - OMPL, imported here, not timed
        t0 = time.perf_counter()
        if move.kind == "cartesian":
            path = cartesian_path(
                self.ik,
                q_from,
                move.poses,
                eef_step_m=tcfg.eef_step_m,
                jump_threshold=tcfg.jump_threshold,
                max_joint_step_rad=tcfg.max_joint_step_rad,
                first_index=move.index,
            )
            self.check_cartesian_path(path, move.index)
            path = path.q
            self.planners.append("cartesian")
        else:
            q_goal = move.q_goal
            if q_goal is None:
                q_goal = require_ik(self.ik, move.poses[-1], q_from, f"target {move.index}")
            path = self.plan_joints(q_from, q_goal, move.index)
        self.planning_time_s += time.perf_counter() - t0
        self.path_length_rad += polyline_length(path)
        t1 = time.perf_counter()
        traj = retime(
            path,
            velocity_limits=np.array(tcfg.velocity_limits_rad_s),
            acceleration_limits=np.array(tcfg.acceleration_limits_rad_s2),
            speed_scale=tcfg.speed_scale,
            dt_s=self.dt_c,
            chain=self.chain,
            max_tool_speed_m_s=tcfg.max_tool_speed_m_s,
            max_duration_s=self.cfg.sim.max_duration_s,
        )
        self.parametrization_time_s += time.perf_counter() - t1
        self.check_trajectory(traj, move.index)
        self.trajectory_duration_s += traj.duration_s
        self.peak_velocity = np.maximum(self.peak_velocity, np.abs(traj.qd).max(axis=0))
        return traj

    def plan_joints(self, q_from: np.ndarray, q_goal: np.ndarray, index: int) -> np.ndarray:
        """Joint-space path: the straight segment when it is collision-free, else OMPL around obstacles."""
        from igps_cli.planning import plan_joint_path

        pc = self.cfg.trajectory.planner
        plan = plan_joint_path(
            self.scene,
            q_from,
            q_goal,
            planner=pc.name,
            time_limit_s=pc.time_limit_s,
            budget_checks=pc.budget_checks,
            simplify=pc.simplify,
            seed=self.cfg.seed * 1000 + index + 1,
            resolution_rad=pc.resolution_rad,
            target=f"target {index}",
        )
        self.planners.append(plan.planner)
        path = plan.path if len(plan.path) > 1 else np.vstack([plan.path, plan.path])
        # Dense rows: the spline toppra fits then follows the checked polyline closely.
        return densify(path, 0.02)

    def check_cartesian_path(self, path: CartesianPath, first_index: int) -> None:
        """A Cartesian path's IK rows must be free of self-collision and obstacles, as a planned path is.

        OMPL's joint moves are planned around the robot's own links; a straight line of the tool was not,
        and in a scenario without obstacles (where neither the preflight nor ``check_trajectory`` looks at
        the line) one through the arm's own base would be simulated as if the links were not there (the
        true robot's links do not collide with each other). Checked on the rows, before the
        retiming, so the error can name the waypoint whose line collides, as an unreachable one is named.

        Raises:
            CartesianPathError: the waypoint, the colliding links and where the tool is.
        """
        row = self.scene.first_invalid_row(path.q, self.cfg.trajectory.planner.resolution_rad)
        if row is None:
            return
        q = path.q[row]
        what = "; ".join(self.scene.collisions(q)) or "joint limits"
        w = next(k for k, end in enumerate(path.ends) if end >= row)
        achieved = max(row - 1, 0) / max(len(path.q) - 1, 1)
        raise unreachable_line(
            first_index + w, f"the robot collides ({what})", fk(self.chain, q)[:3, 3], achieved
        )

    def check_trajectory(self, traj: JointTrajectory, index: int) -> None:
        """The sampled trajectory (not only the planned polyline) must be collision-free."""
        if not self.scene.obstacles and self.cfg.trajectory.mode == "waypoints":
            return
        bad = self.scene.first_invalid(traj.q, self.cfg.trajectory.planner.resolution_rad)
        if bad is not None:
            q = traj.q[min(bad + 1, traj.n - 1)]
            what = "; ".join(self.scene.collisions(q)) or "joint limits"
            t = bad * self.dt_c
            raise PlanningError(f"target {index}: the trajectory collides at t = {t:.2f} s ({what})")

    # ---------------------------------------------------------------------------------- loop
    def run(self) -> ErrorMetrics:
        """Execute the scenario; returns the metrics.

        The strategy acts from the motion on (the thesis's Delta_1 = identity, delta_1 = 0), and scoring
        starts there too; the estimator runs from power-up, as a real filter node does. The start hold
        before it is neither corrected nor scored. ``trajectory.correction_hold_s`` (opt-in) inserts a
        corrected hold before the motion, scored on its own (``hold_metrics``).
        """
        cfg = self.cfg
        all_poses = target_poses(cfg) if cfg.trajectory.mode != "joints" else []
        q0, poses = self.start(all_poses)
        skipped = len(all_poses) - len(poses)  # the run starts at pose 0: messages count from the file's pose
        moves = [replace(m, index=m.index + skipped) for m in self.strategy.moves(q0, poses)]
        if not self.scene.is_valid(q0):
            what = "; ".join(self.scene.collisions(q0) + self.scene.limit_violations(q0))
            raise PlanningError(f"the start state is not free: {what}")
        self.power_up(q0)
        self._log_static()
        self.hold(q0, cfg.trajectory.start_settle_s, scored=None)
        self.correcting = True
        self.correction_start_k = self.k
        if cfg.trajectory.correction_hold_s > 0:
            self.hold(q0, cfg.trajectory.correction_hold_s, scored="hold")
        self.scoring_start_k = self.k
        # The user's path: the straight lines between the waypoints, or the nominal FK of the uncorrected
        # plan for poses and joints -- never a corrected command.
        by_lines = cfg.trajectory.mode == "waypoints"
        reference: list[np.ndarray] = [fk(self.chain, q0), *poses] if by_lines else []
        q_cmd_end = q_ref_end = q0
        for move in moves:
            corrected = self.strategy.goal(move)
            traj = self.plan_move(q_cmd_end, corrected)
            if not by_lines:
                ref_traj = traj if corrected is move else self.plan_trajectory(q_ref_end, move)
                reference.extend(fk_batch(self.chain, ref_traj.q))
                q_ref_end = ref_traj.q[-1]
            self._log_plan(traj)
            self.follow(traj, corrected.reference)
            q_cmd_end = traj.q[-1]
            self.hold(q_cmd_end, self.strategy.settle_s, scored="motion", reference=corrected.reference)
            if move.target is not None:
                # The target the move was given, not the one goal() returned: the user's, as the path is.
                self.measure_target(move)
            self.strategy.after_move(corrected, self.k)
        self._final_counts = self._read_counts(best_effort=False)
        if not self.trace.p_true:
            raise PlanningError("the scenario has no motion (no targets or waypoints)")
        path = polyline(np.array([T[:3, 3] for T in reference]))
        if polyline_length(path) < ZERO_PATH_M:
            self.run_warnings.append(
                f"the path has zero length ({ZERO_PATH_CAUSE[cfg.trajectory.mode]}): the tool's position "
                "did not travel (its orientation may have turned), so the path error measures only holding "
                "that position"
            )
        self._log_reference(reference)
        if self.hold_trace.p_true:
            self.hold_metrics = self._score(self.hold_trace, path, log=False)
        return self._score(self.trace, path, log=True, targets=True)

    def _score(self, tr: _Trace, path: np.ndarray, *, log: bool, targets: bool = False) -> ErrorMetrics:
        """The metrics of a scored window against the user's path; logs the error vectors."""
        p_true = np.array(tr.p_true)
        nearest, err = nearest_on_polyline(p_true, path)
        if log:
            # They need the whole path, so they are logged once the motion is over, stamped (and
            # log-timed) at the tick they belong to: the reference point the score used, and the error.
            for ns, c, q, v in zip(tr.ns, nearest, tr.quat_desired, err, strict=True):
                self.rec.pose("/ee/motion", ns, ns, BASE_FRAME, c, q)
                self.rec.vector3("/ee/error", ns, ns, BASE_FRAME, v)
        return error_metrics(
            p_true,
            np.array(tr.p_desired),
            path,
            self.target_pos_mm if targets else [],
            self.target_rot_deg if targets else [],
            sensor_points=np.array(tr.p_sensor).reshape(-1, 3),
        )

    def _log_reference(self, reference: list[np.ndarray]) -> None:
        """The user's path the score is measured against, one pose per vertex, at the scoring start."""
        ns = tick_ns(self.scoring_start_k or 0, self.physics_hz)
        for T in reference:
            self.rec.pose("/ee/reference", ns, ns, BASE_FRAME, T[:3, 3], quat_from_matrix(T[:3, :3]))

    def power_up(self, q0: np.ndarray) -> None:
        """Put the arm at rest at q0 with its drives tuned and the controller's first reading in hand."""
        self._servo_gains(q0)
        g = self.nominal.inverse_dynamics(q0, np.zeros(6), np.zeros(6))
        # Start at the static deflection gravity causes, so the hold phase settles quickly.
        stiff = self.cfg.robot.errors.stiffness_nm_per_rad or [None] * 6
        defl = np.array([-g[i] / s if s else 0.0 for i, s in enumerate(stiff)])
        self.world.reset(q0, defl)
        self.control_law.reset()
        # The controller's reading at power-up, at rest: with encoder latency nothing else has arrived yet.
        q_m, dq_m = self.world.motor_state()
        self.last_enc = EncoderReading(0, 0, q_m.copy(), dq_m.copy())

    def measure_target(self, move: Move) -> None:
        """Target error after settling: true tool pose against the (uncorrected) target pose."""
        T = self.world.tool_pose()
        p, quat = T[:3, 3].copy(), quat_from_matrix(T[:3, :3])
        pd, quat_d = move.target[:3, 3].copy(), quat_from_matrix(move.target[:3, :3])
        pos_mm, rot_deg = target_error(p, quat, pd, quat_d)
        self.target_pos_mm.append(pos_mm)
        self.target_rot_deg.append(rot_deg)
        ns = tick_ns(self.k, self.physics_hz)
        # Both poses go into the log, so the target errors can be recomputed from it alone.
        self.rec.pose("/ee/target", ns, ns, BASE_FRAME, pd, quat_d)
        self.rec.pose("/ee/target_true", ns, ns, BASE_FRAME, p, quat)

    def follow(self, traj: JointTrajectory, reference: tuple[np.ndarray, str] | None = None) -> None:
        """Execute a trajectory sample by sample (one sample per control tick), scored.

        ``reference`` maps the commanded tool poses back into the user's frame (pre_plan plans a corrected
        path) for the tracking error; the path error is measured against the user's path itself.
        """
        X = _map_reference(fk_batch(self.chain, traj.q), reference)
        for i in range(traj.n):
            self.control_tick(traj.q[i], traj.qd[i], traj.qdd[i], X[i], scored="motion")

    def hold(
        self,
        q: np.ndarray,
        duration_s: float,
        *,
        scored: str | None,
        reference: tuple[np.ndarray, str] | None = None,
    ) -> None:
        """Hold a configuration (settling after a move is scored with the motion; the start hold is not)."""
        X = _map_reference(fk(self.chain, q), reference)
        z = np.zeros(6)
        for _ in range(round(duration_s / self.dt_c)):
            self.control_tick(q, z, z, X, scored=scored)

    def drive(self, q_from: np.ndarray, q_to: np.ndarray, peak_rad_s: float) -> None:
        """A straight joint-space move at rest-to-rest (cosine) speed, not scored, nothing planned.

        For ``igps calibrate``'s moves between static poses: the peak joint speed is ``peak_rad_s``.
        """
        dq = q_to - q_from
        span = float(np.abs(dq).max())
        if span == 0.0:
            return
        duration_s = math.pi / 2.0 * span / peak_rad_s
        n = max(1, math.ceil(duration_s / self.dt_c))
        w = math.pi / (n * self.dt_c)
        for j in range(1, n + 1):
            phase = math.pi * j / n
            q = q_from + dq * (1.0 - math.cos(phase)) / 2.0
            qd = dq * (w / 2.0) * math.sin(phase)
            qdd = dq * (w * w / 2.0) * math.cos(phase)
            self.control_tick(q, qd, qdd, fk(self.chain, q), scored=None)

    def control_tick(
        self,
        q_d: np.ndarray,
        qd_d: np.ndarray,
        qdd_d: np.ndarray,
        X_d: np.ndarray,
        *,
        scored: str | None = None,
    ) -> None:
        """One controller period: sensors in, estimation, strategy, controller out, then physics."""
        k = self.k
        q_m, dq_m = self._check_health(k)
        trace = {"motion": self.trace, "hold": self.hold_trace}.get(scored or "")
        tick = self._sense(k, q_m, dq_m, trace)
        q_cmd, qd_cmd, q_fb = self._decide(tick, q_d, qd_d)
        tau_ff = self._actuate(q_cmd, qd_cmd, q_fb, qdd_d, tick.encoder.q)
        T_true = self._record(k, q_d, qd_d, qdd_d, X_d, q_cmd, qd_cmd, tau_ff, q_m, dq_m, trace)
        self._count_contacts(k)
        self._step_physics(k, _TickProbe(q_m, dq_m, T_true))
        if self.progress is not None and tick.index % 25 == 0:
            self.progress(self.k / self.physics_hz)

    def _check_health(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        """Stop on a signal, on the duration limit or on a diverged state; the motor state now."""
        check_stop()
        if k >= self.max_ticks:
            raise SimulationError(
                f"sim.max_duration_s = {self.cfg.sim.max_duration_s:g} s reached before the scenario ended"
            )
        q_m, dq_m = self.world.motor_state()
        if not all_finite(q_m, dq_m):
            raise SimulationError(
                f"the simulation diverged at t = {k / self.physics_hz:.3f} s: non-finite joint state"
            )
        speeds = dq_m.tolist()  # Python floats: six comparisons a tick do not pay numpy's per-call overhead
        for j, limit in enumerate(self._diverged_speed):
            if abs(speeds[j]) > limit:
                raise SimulationError(
                    f"the simulation diverged at t = {k / self.physics_hz:.3f} s: {JOINT_NAMES[j]} turns at "
                    f"{speeds[j]:.1f} rad/s (limit {self.chain.velocity_limits[j]:.2f}); "
                    f"check {self._suspects()}"
                )
        return q_m, dq_m

    def _suspects(self) -> str:
        """What can make the loop unstable, the likeliest first.

        A motion planned faster than the arm can go, then a late feedback signal, before the springs.
        """
        late = []
        tcfg = self.cfg.trajectory
        asked = np.asarray(tcfg.velocity_limits_rad_s) * tcfg.speed_scale
        if (asked > self.chain.velocity_limits).any():
            # Then the arm is told to go faster than its drives' rated speed: no tuning makes it follow.
            late.append(
                f"trajectory.velocity_limits_rad_s x speed_scale (up to {asked.max():.2f} rad/s: above the "
                "arm's rated joint speeds)"
            )
        enc = self.cfg.sensors.encoder.latency_s
        if enc >= self.dt_c:  # the controller acts on a reading at least a period old
            late.append(f"sensors.encoder.latency_s = {enc:g} s (the joint loop acts on old readings)")
        if self.estimation is not None and self.cfg.sensors.igps.latency_s >= 10 * self.dt_c:
            late.append(f"sensors.igps.latency_s = {self.cfg.sensors.igps.latency_s:g} s")
        return ", ".join([*late, "the stiffness, gains and physics rate"])

    def _sense(self, k: int, q_m: np.ndarray, dq_m: np.ndarray, trace: _Trace | None) -> Tick:
        """Readings in: the controller's own sensors now, what has arrived, and the fused estimate."""
        ns = tick_ns(k, self.physics_hz)
        probe = _TickProbe(q_m, dq_m, None)  # a controller-synchronous sensor reads the motors only
        for sensor in self._with_controller:
            if sensor.due(k):
                sensor.take(k, probe)
        for r in self.sensors[ENCODER].deliver(k):
            # The controller works with the newest reading that has arrived (encoder latency).
            self.last_enc = r
            self.rec.joint_state(
                "/joint_states/encoder", tick_ns(r.taken_tick, self.physics_hz), ns, JOINT_NAMES, r.q, r.dq
            )
        poses = []
        for r in self.tracker.deliver(k):
            arrived_ns = tick_ns(r.arrival_tick, self.physics_hz)
            position, quat = r.T_sensor[:3, 3], quat_from_matrix(r.T_sensor[:3, :3])
            self.rec.pose(
                "/igps/pose",
                tick_ns(r.taken_tick, self.physics_hz),
                arrived_ns,
                IGPS,  # the sensor's own frame
                position,
                quat,
            )
            if self.links is not None:
                # Stamped on arrival, as the iGPS's ROS tf is: the frame is where the newest reading that
                # has arrived puts the tool, what the controller knows at that time.
                self.rec.tf("/tf", arrived_ns, arrived_ns, [(IGPS, MEASURED_TOOL_FRAME, position, quat)])
            poses.append(self.tracker.arrived_pose(r))
            if trace is not None:
                trace.p_sensor.append(poses[-1].T_base[:3, 3].copy())
        enc = self._link_side(self.last_enc)
        estimate = self.estimation.update(k, enc, poses) if self.estimation is not None else None
        return Tick(k=k, index=k // self.cpt, encoder=enc, poses=tuple(poses), estimate=estimate)

    def _sag(self, q: np.ndarray) -> np.ndarray:
        """The calibrated model's gravity sag at q (rad): compliance times the joints' gravity torque."""
        g = self.nominal.inverse_dynamics(q, np.zeros(6), np.zeros(6))
        return self.chain.compliance_rad_per_nm * g

    def _link_side(self, enc: EncoderReading) -> EncoderReading:
        """The encoder reading as the controller's model has it: the link-side angles it predicts.

        With a calibrated compliance (``robot.controller_urdf``) the link is where the motors are less the
        sag, so the control loop, the estimator and the strategies all work in link-side angles; without
        one the reading is passed on unchanged.
        """
        if self.chain.compliance_rad_per_nm is None:
            return enc
        return replace(enc, q=enc.q - self._sag(enc.q))

    def _decide(
        self, tick: Tick, q_d: np.ndarray, qd_d: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The strategy's hooks: the set-point and the feedback signal the controller acts on.

        Before the correction starts the controller runs as ``none`` (the strategy only observes).
        """
        self.strategy.observe(tick)
        if self.correcting:
            q_cmd, qd_cmd = self.strategy.setpoint(tick, q_d, qd_d)
            q_fb = self.strategy.feedback(tick)
            for what, v in (("set-point", q_cmd), ("set-point velocity", qd_cmd), ("feedback", q_fb)):
                if not (isinstance(v, np.ndarray) and v.shape == _SIX):
                    # A plug-in's slip, said with its name: numpy would fail deep in the controller, and
                    # the traceback would blame igps.
                    got = f"shape {v.shape}" if isinstance(v, np.ndarray) else type(v).__name__
                    raise SimulationError(
                        f"strategy {self.cfg.strategy} returned a {what} of {got}, not an array of the "
                        f"{N_JOINTS} joints, at t = {tick.k / self.physics_hz:.3f} s"
                    )
        else:
            q_cmd, qd_cmd, q_fb = q_d, qd_d, tick.encoder.q
        if not all_finite(q_cmd, qd_cmd, q_fb):
            # Never hand the drives a NaN: stop, saying where it came from.
            raise SimulationError(
                f"strategy {self.cfg.strategy} produced a non-finite set-point or feedback at "
                f"t = {tick.k / self.physics_hz:.3f} s"
            )
        return q_cmd, qd_cmd, q_fb

    def _actuate(
        self, q_cmd: np.ndarray, qd_cmd: np.ndarray, q_fb: np.ndarray, qdd_d: np.ndarray, q_enc: np.ndarray
    ) -> np.ndarray:
        """The joint controller: its law (``igps_cli.control``) on the feedback, computed-torque feed-forward.

        The drives' servo then tracks the resulting motor set-point at the physics rate.
        """
        theta_set = self.control_law.motor_setpoint(q_cmd, q_fb, q_enc)
        if self.chain.compliance_rad_per_nm is not None:
            # The motors are sent past the set-point by what the springs will give back (feed-forward
            # of the calibrated sag; the feedback already compares link-side angles, see _link_side).
            theta_set = theta_set + self._sag(q_cmd)
        # The drives know their own rotors' inertia; the arm's flexibility, payload and errors they do not.
        tau_ff = self.nominal.inverse_dynamics(q_cmd, qd_cmd, qdd_d) + self.rotor_inertia * qdd_d
        self.world.command(theta_set, qd_cmd, tau_ff)
        return tau_ff

    def _record(
        self,
        k: int,
        q_d: np.ndarray,
        qd_d: np.ndarray,
        qdd_d: np.ndarray,
        X_d: np.ndarray,
        q_cmd: np.ndarray,
        qd_cmd: np.ndarray,
        tau_ff: np.ndarray,
        q_m: np.ndarray,
        dq_m: np.ndarray,
        trace: _Trace | None,
    ) -> np.ndarray:
        """Log this tick and trace it for the metrics; the true tool pose (truth: log and metrics only)."""
        ns = tick_ns(k, self.physics_hz)
        w = self.world
        T_true = w.tool_pose()
        q_link = q_m + w.deflection()  # the motor angles read above, plus the springs' deflection
        rec = self.rec
        rec.joint_state("/joint_states/desired", ns, ns, JOINT_NAMES, q_d, qd_d, qdd_d)
        rec.joint_state("/joint_states/command", ns, ns, JOINT_NAMES, q_cmd, qd_cmd, tau_ff)
        rec.joint_state("/joint_states/true", ns, ns, JOINT_NAMES, q_link, dq_m)
        quat_d, quat_true = quat_from_matrix(X_d[:3, :3]), quat_from_matrix(T_true[:3, :3])
        rec.pose("/ee/desired", ns, ns, BASE_FRAME, X_d[:3, 3], quat_d)
        rec.pose("/ee/true", ns, ns, BASE_FRAME, T_true[:3, 3], quat_true)
        if trace is not None:
            trace.p_true.append(T_true[:3, 3].copy())
            trace.p_desired.append(X_d[:3, 3].copy())
            trace.quat_desired.append(quat_d)
            trace.ns.append(ns)
        if self.links is not None:
            # Every control tick, as /joint_states/true: the tree at any of its stamps is the true arm's.
            rec.tf("/tf", ns, ns, self.links.moving(q_link))
        return T_true

    def _count_contacts(self, k: int) -> None:
        if self.obstacle_bodies:
            n = self.world.contacts_with(self.obstacle_bodies)
            if n and self.first_contact_s is None:
                self.first_contact_s = k / self.physics_hz
            self.obstacle_contacts += n

    def _step_physics(self, k: int, at_control_tick: _TickProbe) -> None:
        """Physics until the next control tick; asynchronous sensors take readings on their own ticks."""
        w = self.world
        if k == 0 and self._first_step_file:
            with open(self._first_step_file, "a") as f:
                f.write(f"{time.time():.6f} {time.process_time():.6f}\n")
        step, asynchronous = w.step, self._asynchronous
        for i in range(k, k + self.cpt):
            for sensor in asynchronous:
                if sensor.due(i):
                    # At the control tick itself the state is the one already read for the log.
                    sensor.take(i, at_control_tick if i == k else w)
            step()
        self.k = k + self.cpt

    def sensor_counts(self) -> dict[str, int]:
        """Every sensor's counters, then the strategy's and the estimation's, for summary.json.

        Read when the motion has ended (``run``), where a strategy whose ``counts()`` fails fails the run as
        any of its hooks does; a run that stopped earlier has them as far as they can be read.
        """
        if self._final_counts is not None:
            return self._final_counts
        return self._read_counts(best_effort=True)

    def _read_counts(self, *, best_effort: bool) -> dict[str, int]:
        out: dict[str, int] = {}
        for sensor in self.sensors.values():
            out.update(sensor.counts())
        estimation = self.estimation.counts() if self.estimation is not None else {"ik_failures": 0}
        try:
            mine = self.strategy.counts()
            taken = sorted(set(mine) & (set(out) | set(estimation)))
            if taken:
                # It would overwrite igps's own count of what the sensors and the filter did.
                raise SimulationError(
                    f"strategy {self.cfg.strategy}: its counts() names igps's own counters "
                    f"({', '.join(taken)}); give its counters names of their own"
                )
        except Exception:
            if not best_effort:
                raise
            mine = {}  # a run that failed already: its own error is what summary.json says
        out.update(mine)
        out.update(estimation)
        return out

    def scoring_facts(self) -> ScoringFacts | None:
        """When the correction started, when scoring started, the first correction that changed anything."""
        if self.correction_start_k is None or self.scoring_start_k is None:
            return None
        first = self._log.first_correction_ns
        # first / 1e9 is the stamp's nearest double, as k / physics_hz is: 1.2 s, not 1.2000000000000002
        return ScoringFacts(
            correction_start_s=self.correction_start_k / self.physics_hz,
            scoring_start_s=self.scoring_start_k / self.physics_hz,
            first_correction_s=None if first is None else first / 1e9,
            scored_s=len(self.trace.ns) * self.dt_c,
        )

    def warnings(self) -> list[str]:
        """What the run's set-up warns of (e.g. a sensor delay beyond the filter's history)."""
        stages = list(self.estimation.warnings) if self.estimation is not None else []
        counts = self.sensor_counts()
        for key, n in counts.items():
            # What happened, from the counters: the set-up's warning can only say what may happen.
            if key.startswith("kf_") and key.endswith("_rejected_old") and n > 0:
                name = key[len("kf_") : -len("_rejected_old")]
                applied = counts.get(f"kf_{name}_applied", 0)
                stages.append(
                    f"{n} readings of {name} were rejected as older than the estimator history "
                    f"(kf.history_s = {self.cfg.kf.history_s:g} s); {applied} were applied"
                )
        taken = counts.get("igps_readings", 0)
        none_applied = counts.get(f"kf_{IGPS}_applied", 0) == 0
        if (
            self.estimation is not None
            and taken > 0
            and none_applied
            and not counts.get(f"kf_{IGPS}_rejected_old")
        ):
            # The table's "iGPS readings" counts readings taken: with a latency beyond the run none arrives,
            # and the run is the uncorrected one under another name. (Readings too old for the history
            # have their own warning above.)
            latency = f"sensors.igps.latency_s = {self.cfg.sensors.igps.latency_s:g} s"
            fates = (
                (counts.get("igps_in_flight_at_end", 0), f"still in flight at the end ({latency})"),
                (counts.get(f"kf_{IGPS}_gated", 0), "gated out by the filter (kf.gate_igps)"),
                (counts.get("ik_failures", 0), "without an IK solution"),
                (counts.get("igps_dropped", 0), "lost to dropouts"),
            )
            why = [f"{n} {fate}" for n, fate in fates if n]
            stages.append(
                f"no iGPS reading was applied by the filter: of {taken} taken, "
                f"{', '.join(why) or 'none reached it'}; the iGPS corrected nothing"
            )
        return stages + self._payload_warnings() + self.run_warnings

    def _payload_warnings(self) -> list[str]:
        """A payload above the arm's rated one: a real controller refuses it; the numbers forecast nothing."""
        from igps_cli.ur_models import MODELS

        arm, payload = MODELS[self.cfg.robot.model], self.cfg.robot.payload_kg
        if payload <= arm.payload_kg:
            return []
        return [
            f"robot.payload_kg = {payload:g} kg is above the {arm.name.upper()}'s rated payload of "
            f"{arm.payload_kg:g} kg (UR's specification sheet): a real arm would not run it, so these errors "
            "are an overloaded arm's, not a forecast"
        ]

    def _log_static(self) -> None:
        rec = self.rec
        rec.string("/robot_description", 0, 0, C.controller_urdf(self.cfg).read_text())
        T = self.tracker.T_base_sensor
        # world is where the true base_link stands: the sensor's true frame relative to the robot base
        sensor = (WORLD_FRAME, IGPS, T[:3, 3], quat_from_matrix(T[:3, :3]))
        rec.tf("/tf_static", 0, 0, [*(self.links.static if self.links is not None else ()), sensor])
        # What the controller believes that frame is (its calibration error included), for the sensor-
        # measured metric: the experiment maps every reading through this, not through the truth.
        Tc = self.tracker.T_base_sensor_calibrated
        rec.pose("/igps/frame_calibrated", 0, 0, BASE_FRAME, Tc[:3, 3], quat_from_matrix(Tc[:3, :3]))

    def _log_plan(self, traj: JointTrajectory) -> None:
        ns = tick_ns(self.k, self.physics_hz)
        for q in traj.q[:: max(1, traj.n // 200)]:
            self.rec.joint_state("/planning/path", ns, ns, JOINT_NAMES, q)


#: a path shorter than this (1 µm, well below the iGPS's 0.2 mm noise) is no motion at all
ZERO_PATH_M = 1e-6
#: why a scored path has zero length, by ``trajectory.mode``: the targets the user gave are in one place
#: (for poses and joints the path is the planned motion's, so it is also one place in between)
ZERO_PATH_CAUSE = {
    "waypoints": "the waypoints are all at the same position",
    "poses": "the poses are all at the same position",
    "joints": "the joint targets all leave the tool at its start position",
}


def make_scene(cfg: C.ScenarioConfig):
    """The planning scene: the nominal robot and the scenario's obstacles (its own pybullet client)."""
    from igps_cli.scene import Obstacle, PlanningScene

    obstacles = [
        Obstacle(o.kind, tuple(o.position_m), tuple(o.size_m), quat_xyzw=tuple(o.quat_xyzw), name=o.name)
        for o in cfg.trajectory.obstacles
    ]
    return PlanningScene(C.controller_urdf(cfg), obstacles)


def densify(path: np.ndarray, step_rad: float) -> np.ndarray:
    """Rows at most ``step_rad`` apart (largest joint change) on the straight segments of a joint path."""
    rows = [path[0]]
    for a, b in zip(path[:-1], path[1:], strict=True):
        n = max(1, math.ceil(float(np.abs(b - a).max()) / step_rad))
        rows.extend(a + (b - a) * (i / n) for i in range(1, n + 1))
    return np.array(rows)


def _map_reference(X: np.ndarray, reference: tuple[np.ndarray, str] | None) -> np.ndarray:
    """Commanded tool poses back onto the user's path: E X (world-frame error) or X E (tool frame)."""
    if reference is None:
        return X
    E, frame = reference
    return E @ X if frame == "world" else X @ E


def run_scenario(
    cfg: C.ScenarioConfig,
    *,
    out_dir: Path | None = None,
    write: bool = True,
    progress: Callable[[float], None] | None = None,
    source: str | None = None,
) -> RunResult:
    """Simulate one scenario end to end and summarize its errors.

    Args:
        cfg: the validated scenario.
        out_dir: parent folder of the run folder (default: the scenario's ``output.dir``).
        write: False runs without a run folder (sweeps that keep only the numbers).
        progress: called with the simulated time now and then.
        source: the scenario file (or the run of it) the run's errors name first, as validation's do
            (``configs/x.yaml: sim.max_duration_s = 5 s reached ...``); None leaves them as raised.

    Returns:
        The metrics, the summary (as written to summary.json) and the run folder.
    """
    from igps_cli.io.recorder import NullRecorder, Recorder

    wall0 = time.perf_counter()
    run_dir = make_run_dir(Path(out_dir or cfg.output.dir), cfg.name, cfg.strategy) if write else None
    recorder = NullRecorder()
    if run_dir is not None:
        scenario_yaml = C.to_yaml(cfg)  # once: the file and the log's metadata hold the same text
        write_text(run_dir / "scenario.yaml", scenario_yaml)
        # Replaced when the run ends, however it ends; one that still says "running" belongs to a process
        # killed outright (SIGKILL, the OOM killer), which no handler outlives.
        running = _summary(cfg, None, None, "running", None, 0.0)
        write_json(run_dir / "summary.json", running.to_dict())
        if cfg.output.log:
            meta = {
                "scenario": {"yaml": scenario_yaml},
                "igps": {"seed": str(cfg.seed), **package_versions()},
            }
            recorder = Recorder(run_dir / LOG_NAME, metadata=meta)
    sim = None
    status, error, metrics = "complete", None, None
    try:
        with recorder:
            sim = Simulation(cfg, recorder, progress)
            try:
                metrics = sim.run()
            finally:
                sim.close()
    except Interrupted as e:
        status = "interrupted"
        if run_dir is not None:
            e.igps_run_dir = str(run_dir)  # the CLI says where what ran is kept
        raise
    except OSError as e:
        # The disk filled up or the folder vanished under the run: say so, not a traceback.
        status = "failed"
        reached = f"{sim.k / sim.physics_hz:.2f}" if sim is not None else "0"
        error = f"cannot write the run folder {run_dir} ({e.strerror}); the run stopped at t = {reached} s"
        raise OutputError(error) from None
    except BaseException as e:
        status = "failed"
        if source is not None and isinstance(e, IgpsError):
            name_source(e, source)  # before summary.json keeps the message: the same text as the user's
        error = str(e)
        if run_dir is not None:
            # The CLI says where what ran is kept, and saves a bug's traceback there.
            with contextlib.suppress(AttributeError):
                e.igps_run_dir = str(run_dir)
        raise
    finally:
        if isinstance(recorder, Recorder) and recorder.finished:
            _write_bag_metadata(recorder.path, best_effort=status != "complete")
        summary = _summary(cfg, sim, metrics, status, error, time.perf_counter() - wall0)
        if run_dir is not None and status != "complete":
            try:
                write_json(run_dir / "summary.json", summary.to_dict())
            except OutputError:
                pass  # best effort: the error being raised already says what went wrong
    if cfg.expect is not None:
        try:
            expectations, baseline_rms_mm = check_expectations(cfg, metrics, source)
        except BaseException as e:
            # The run itself is over and its log finalised; only the check (a baseline run) was cut short.
            # Its summary keeps the metrics and says the expectations were not checked.
            if run_dir is not None:
                stopped = isinstance(e, Interrupted)
                why = f"interrupted ({e})" if stopped else f"{type(e).__name__}: {e}"
                note = f"{why} while checking the expectations (baseline run); they were not checked"
                cut = replace(summary, status="interrupted" if stopped else "failed", error=note)
                with contextlib.suppress(OutputError):
                    write_json(run_dir / "summary.json", cut.to_dict())
            raise
        summary = replace(summary, expectations=tuple(expectations), baseline_path_rms_mm=baseline_rms_mm)
    if run_dir is not None:
        write_json(run_dir / "summary.json", summary.to_dict())
    return RunResult(config=cfg, metrics=metrics, summary=summary, run_dir=run_dir, status=status)


def _write_bag_metadata(log: Path, *, best_effort: bool) -> None:
    """The run folder as a rosbag2 bag (``metadata.yaml``); for a run that already failed, if it can."""
    from igps_cli.io.bag import write_bag_metadata

    try:
        write_bag_metadata(log)
    except (OutputError, OSError, ValueError):
        if not best_effort:
            raise


def check_expectations(
    cfg: C.ScenarioConfig, metrics: ErrorMetrics, source: str | None = None
) -> tuple[list[Expectation], float | None]:
    """Each bound of ``expect:`` against the measured value, and the baseline's path RMS when one was run.

    ``rms_ratio_to_baseline`` needs the same scenario without correction, so it runs it (no run folder);
    its errors name ``source`` as the baseline's (``run_scenario``'s ``source``).
    """
    values: dict[str, float | None] = {
        "path_rms_mm": metrics.path_rms_mm,
        "path_max_mm": metrics.path_max_mm,
        "sensor_path_rms_mm": metrics.sensor_path_rms_mm,
        "sensor_path_max_mm": metrics.sensor_path_max_mm,
        "tracking_rms_mm": metrics.tracking_rms_mm,
        "target_error_mm": metrics.target_error_max_mm,
    }
    exp = cfg.expect
    baseline_rms_mm = None
    if exp.rms_ratio_to_baseline is not None:
        base_cfg = C.with_overrides(cfg, {"strategy": "none", "expect": None}, f"{cfg.name} (baseline)")
        named = None if source is None else f"{source} (baseline)"
        baseline_rms_mm = run_scenario(base_cfg, write=False, source=named).metrics.path_rms_mm
        values["rms_ratio_to_baseline"] = metrics.path_rms_mm / baseline_rms_mm
    out = []
    for name, bound in exp:
        if bound is None:
            continue
        v = values.get(name)
        if v is None:
            message = f"{name}: no value (nothing was measured for it: no targets, or no sensor reading)"
            out.append(Expectation(name, None, bound.model_dump(), False, message))
            continue
        ok = (bound.max is None or v <= bound.max) and (bound.min is None or v >= bound.min)
        limits = " and ".join(
            f"{k} {b:g}" for k, b in (("<=", bound.max), (">=", bound.min)) if b is not None
        )
        out.append(Expectation(name, v, bound.model_dump(), ok, f"{name} = {v:.4g}, expected {limits}"))
    return out, baseline_rms_mm


def _summary(
    cfg: C.ScenarioConfig,
    sim: Simulation | None,
    metrics: ErrorMetrics | None,
    status: str,
    error: str | None,
    wall_s: float,
) -> Summary:
    """The run's summary: the one place that reads the simulation's counters and timings."""
    if sim is None:
        return Summary(
            status, cfg.name, cfg.strategy, cfg.seed, wall_s, package_versions(), error=error, metrics=metrics
        )
    trajectory = TrajectoryFacts(
        duration_s=sim.trajectory_duration_s,
        planning_time_s=sim.planning_time_s,
        parametrization_time_s=sim.parametrization_time_s,
        planners=list(sim.planners),
        path_length_rad=sim.path_length_rad,
        peak_joint_velocity_rad_s=sim.peak_velocity.tolist(),
        cartesian_fraction=1.0 if "cartesian" in sim.planners else None,
        obstacles=len(sim.obstacle_bodies),
        obstacle_contacts=sim.obstacle_contacts,
        first_contact_s=sim.first_contact_s,
    )
    sensors = SensorCounts.from_dict(sim.sensor_counts())
    return Summary(
        status=status,
        name=cfg.name,
        strategy=cfg.strategy,
        seed=cfg.seed,
        wall_time_s=wall_s,
        versions=package_versions(),
        error=error,
        sim_time_reached_s=sim.k / sim.physics_hz,
        metrics=metrics,
        trajectory=trajectory,
        sensors=sensors,
        sim_duration_s=sim.k / sim.physics_hz,
        warnings=tuple(sim.warnings()),
        scoring=sim.scoring_facts(),
        hold_metrics=sim.hold_metrics,
    )
