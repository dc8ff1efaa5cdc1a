"""What a scenario asks of the robot, checked before anything runs or is written.

The schema (``config.py``) checks each value alone; this checks the scenario against the nominal robot:
every joint target within the URDF's limits, every pose reachable (the straight lines between waypoints
too, with the run's own IK and step), no target colliding with the scene's obstacles or the robot itself,
and the work the run would take: the simulated time it needs at least (the joint velocity, acceleration
and tool-speed limits) must fit in ``sim.max_duration_s``, and its memory in ``MAX_RUN_BYTES``.

Every problem is a ``ConfigError`` naming the file and the field, so ``validate``, ``batch``'s
pre-validation and ``run`` refuse the same scenarios, before a run folder exists. Only the nominal model
is used (the planner knows nothing else either). pybullet is imported only for a scene with obstacles or
joint targets (self-collision), so ``igps validate`` of a waypoint scenario stays fast.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from igps_cli import config as C
from igps_cli.errors import CartesianPathError, ConfigError, PlanningError
from igps_cli.kinematics import Chain, IkSolver, fk, load_chain, pose_from_list, require_ik

if TYPE_CHECKING:
    from igps_cli.scene import PlanningScene

#: Memory a run may plan on. A run keeps, per control tick, the metrics' trace and the trajectory's samples
#: (about RUN_BYTES_PER_CONTROL_TICK), and per iGPS reading its schedule over sim.max_duration_s; 2 GB
#: leaves room for the other runs of a sweep on a small machine (this one has 2 cores and shares them).
MAX_RUN_BYTES = 2_000_000_000
#: Per control tick: 4 position/quaternion arrays of the trace (about 120 B each as numpy arrays, plus
#: list slots), the tick's stamp, the trajectory's q/qd/qdd rows (3 x 48 B) and the reference pose (128 B):
#: about 1 kB, rounded up.
RUN_BYTES_PER_CONTROL_TICK = 1_000
#: Per scheduled iGPS reading: one int in a Python set (about 60-70 B).
RUN_BYTES_PER_READING = 100
#: retime's own margin on the limits (trajectory.retime scales them by 0.95)
_LIMIT_MARGIN = 0.95


@dataclass(frozen=True)
class Work:
    """What a run needs at least: simulated seconds, and bytes of memory at most."""

    sim_s: float
    motion_s: float
    memory_bytes: float
    #: the field of the largest share of ``sim_s``: the limit that makes the motion as long as
    #: ``motion_s``, or a hold (named when the run is too long)
    binding: str
    #: moves the run makes, each followed by ``trajectory.settle_s``
    moves: int = 1


def check_scenario(
    cfg: C.ScenarioConfig, source: str, layers: list[tuple[str, dict[str, Any]]] | None = None
) -> Work:
    """Geometry and work of a validated scenario; ConfigError naming ``source`` and the field.

    ``layers`` (as ``config.validate_dict`` takes them): a field whose value came from ``--set`` is named
    as the command line's, one from an ``extends`` base as that file's, as a wrong value is.

    Returns:
        The work estimate (for reports and tests).
    """
    where = C.field_namer(source, layers)
    traj = cfg.trajectory
    # The controller's model (nominal, or robot.controller_urdf): what the run's planner and IK know.
    model_urdf = C.controller_urdf(cfg)
    try:
        chain = load_chain(model_urdf)
    except ConfigError as e:  # it names the URDF only; the scenario's field that chose it comes first
        raise ConfigError(f"{where(C.controller_urdf_field(cfg))}: {e}") from None
    _check_arm_joints(cfg, chain, where)
    for field, q in _joint_targets(traj):
        _check_limits(chain, q, where(field))
    rows = C.target_pose_rows(traj)
    names = [f"trajectory.waypoints[{i}]" for i in range(len(traj.waypoints))]
    names += [f"trajectory.poses_file pose {i}" for i in range(len(rows) - len(names))]
    poses = [pose_from_list(r) for r in rows] if traj.mode != "joints" else []
    if traj.mode != "joints" and traj.start_joints is None and len(poses) < 2:
        raise ConfigError(
            f"{where('trajectory')}: {len(poses)} pose(s) and no start_joints is no motion (the run starts "
            "at the first pose): give a second pose or start_joints"
        )
    try:
        ik = IkSolver(chain, model_urdf, traj.ik, cfg.robot.model)
    except ConfigError as e:  # it names the URDF; the fix is in the scenario, so that file comes first
        raise ConfigError(f"{source}: {e}") from None
    q0, path, tool_m, labels = _joint_path(cfg, chain, ik, poses, names, where)
    _check_collisions(cfg, chain, path, labels, where)
    work = estimate_work(cfg, path, tool_m)
    _check_work(cfg, work, where)
    return work


def _joint_targets(traj: C.TrajectoryConfig) -> list[tuple[str, list[float]]]:
    out = [("trajectory.start_joints", list(traj.start_joints))] if traj.start_joints is not None else []
    if traj.mode == "joints":
        out += [(f"trajectory.joints[{i}]", list(q)) for i, q in enumerate(traj.joints)]
    return out


def _check_arm_joints(cfg: C.ScenarioConfig, model: Chain, where: Callable[[str], str]) -> None:
    """The true robot's URDF must have the UR arm's six joints by name, as a controller model must.

    The simulated world drives them by name (``world.ARM_JOINTS``); a URDF whose joints are named otherwise
    would otherwise pass every check and stop the run at its set-up. ``model`` is the controller's chain,
    the true robot's own when there is no ``robot.controller_urdf`` (checked by ``config.check_files``).
    """
    urdf = cfg.robot.urdf
    try:
        chain = model if cfg.robot.controller_urdf is None else load_chain(urdf)
    except ConfigError as e:
        raise ConfigError(f"{where('robot.urdf')}: {e}") from None
    C.check_arm_joint_names(chain.joint_names, urdf, where("robot.urdf"))


def _check_limits(chain: Chain, q: list[float], where: str) -> None:
    for j, (v, (lo, hi)) in enumerate(zip(q, chain.limits, strict=True)):
        if not lo - 1e-9 <= v <= hi + 1e-9:
            raise ConfigError(
                f"{where}[{j}]: {v:g} rad is outside the limits of {chain.joint_names[j]}, "
                f"[{lo:.4g}, {hi:.4g}] rad (the URDF's)"
            )


def _joint_path(
    cfg: C.ScenarioConfig,
    chain: Chain,
    ik: IkSolver,
    poses: list[np.ndarray],
    names: list[str],
    where: Callable[[str], str],
) -> tuple[np.ndarray, np.ndarray, float, list[str]]:
    """The start, a joint path through every target, the tool's path length and each row's field.

    For waypoints it is the run's Cartesian path (same IK, step and jump checks), so a line that leaves the
    workspace is found here; for poses and joints the straight joint segments between the targets (OMPL's
    detours around obstacles only make the motion longer). A row is labelled with the field to change:
    the start's ``trajectory.start_joints``, or the first pose's own field when the run starts there
    without it; a target's, or a Cartesian row's, the waypoint (or poses-file pose) its line leads to.
    """
    from igps_cli.trajectory import cartesian_path

    traj = cfg.trajectory
    home = np.array(C.HOME)
    if traj.start_joints is not None:
        q0 = np.array(traj.start_joints, dtype=float)
    elif traj.mode == "joints":
        q0 = home
    else:
        q0 = _solve(ik, poses[0], home, where(names[0]))
    # The run starts at pose 0 without start_joints: messages still count from the file's first pose.
    skipped = 1 if traj.start_joints is None and traj.mode != "joints" else 0
    start_label = names[0] if skipped else "trajectory.start_joints"
    all_names = names
    poses, names = poses[skipped:], names[skipped:]
    if traj.mode == "joints":
        targets = [np.array(q, dtype=float) for q in traj.joints]
    elif traj.mode == "poses":
        targets = []
        seed = q0
        for T, name in zip(poses, names, strict=True):
            seed = _solve(ik, T, seed, where(name))
            targets.append(seed)
    else:
        try:
            cpath = cartesian_path(
                ik,
                q0,
                poses,
                eef_step_m=traj.eef_step_m,
                jump_threshold=traj.jump_threshold,
                max_joint_step_rad=traj.max_joint_step_rad,
                first_index=skipped,
            )
        except CartesianPathError as e:  # its waypoint counts from the file's first pose, as names do
            raise ConfigError(f"{where(all_names[e.waypoint])}: {e}") from None
        labels = [start_label]
        for name, a, b in zip(names, (0, *cpath.ends[:-1]), cpath.ends, strict=True):
            labels += [name] * (b - a)
        ends = [fk(chain, q0)[:3, 3], *(T[:3, 3] for T in poses)]
        tool_m = float(sum(np.linalg.norm(b - a) for a, b in zip(ends[:-1], ends[1:], strict=True)))
        return q0, cpath.q, tool_m, labels
    path = np.array([q0, *targets])
    ends = [fk(chain, q)[:3, 3] for q in path]
    tool_m = float(sum(np.linalg.norm(b - a) for a, b in zip(ends[:-1], ends[1:], strict=True)))
    if traj.mode == "joints":
        names = [f"trajectory.joints[{i}]" for i in range(len(targets))]
    return q0, path, tool_m, [start_label, *names]


def _solve(ik: IkSolver, T: np.ndarray, seed: np.ndarray, where: str) -> np.ndarray:
    try:
        return require_ik(ik, T, seed, where)
    except PlanningError as e:  # the run's own message, as bad input: it is known before anything runs
        raise ConfigError(str(e)) from None


def _check_collisions(
    cfg: C.ScenarioConfig, chain: Chain, path: np.ndarray, labels: list[str], where: Callable[[str], str]
) -> None:
    """Targets free of the obstacles and of the robot itself, as the run's planner checks them.

    For waypoints every point of the Cartesian path is checked, but only with obstacles or a given
    ``start_joints``, which the run refuses when it is not free (the run checks the line for self-collision
    itself, at its planning: here it would put a PyBullet scene into every validation); for joints
    and poses the start and every target (the planner goes around obstacles between them, or says it
    cannot). ``labels`` names the field of each row of ``path``.
    """
    traj = cfg.trajectory
    if traj.mode == "waypoints" and not traj.obstacles and traj.start_joints is None:
        return
    from igps_cli.scene import Obstacle, PlanningScene

    obstacles = [
        Obstacle(o.kind, tuple(o.position_m), tuple(o.size_m), quat_xyzw=tuple(o.quat_xyzw), name=o.name)
        for o in traj.obstacles
    ]
    with PlanningScene(C.controller_urdf(cfg), obstacles) as scene:
        if traj.mode == "waypoints":
            checked = path if traj.obstacles else path[:1]  # the start alone: what the run checks
            bad = next((i for i, q in enumerate(checked) if not scene.is_valid(q)), None)
            if bad is not None:
                p = fk(chain, path[bad])[:3, 3]
                what = "; ".join(scene.collisions(path[bad])) or "joint limits"
                on_line = "" if bad == 0 else " on the line to it"
                raise ConfigError(
                    f"{where(labels[bad])}: the tool path collides{on_line} at ({p[0]:.3f}, {p[1]:.3f}, "
                    f"{p[2]:.3f}) m ({what}){_obstacle_hint(scene, path[bad])}"
                )
            return
        for q, label in zip(path, labels, strict=True):
            what = scene.collisions(q)
            if what:
                hint = _obstacle_hint(scene, q)
                raise ConfigError(f"{where(label)}: the robot collides there ({'; '.join(what)}){hint}")


def _obstacle_hint(scene: PlanningScene, q: np.ndarray) -> str:
    """Which obstacle fields to look at when the path runs into one: the obstacle may be the mistake."""
    hit = scene.colliding_obstacles(q)
    if not hit:
        return ""
    fields = ", ".join(f"trajectory.obstacles[{i}]" for i in hit)
    return f"; or move {fields} (position_m, size_m)"


def motion_lower_bound_s(cfg: C.ScenarioConfig, path: np.ndarray, tool_m: float) -> tuple[float, str]:
    """The least time the motion can take along ``path`` under the scenario's limits, and the binding one.

    Per joint, covering its total travel D at speed at most v takes D / v, and from rest to rest with
    acceleration at most a at least 2 sqrt(D / a) (each monotone piece starts and ends at rest, and
    sqrt is subadditive). The tool covers at least the straight lines between the targets.
    """
    traj = cfg.trajectory
    travel = np.abs(np.diff(path, axis=0)).sum(axis=0) if len(path) > 1 else np.zeros(6)
    v = np.array(traj.velocity_limits_rad_s) * traj.speed_scale * _LIMIT_MARGIN
    a = np.array(traj.acceleration_limits_rad_s2) * traj.speed_scale * _LIMIT_MARGIN
    with np.errstate(over="ignore", divide="ignore"):  # a limit of 1e-320 rad/s is an infinite time
        bounds = {
            "trajectory.velocity_limits_rad_s x trajectory.speed_scale": float(np.max(travel / v)),
            "trajectory.acceleration_limits_rad_s2 x trajectory.speed_scale": float(
                np.max(2 * np.sqrt(travel / a))
            ),
        }
    if traj.max_tool_speed_m_s is not None:
        bounds["trajectory.max_tool_speed_m_s"] = tool_m / (traj.max_tool_speed_m_s * _LIMIT_MARGIN)
    field = max(bounds, key=bounds.__getitem__)
    return bounds[field], field


def estimate_work(cfg: C.ScenarioConfig, path: np.ndarray, tool_m: float) -> Work:
    """Simulated time (at least) and memory (at most, the run being stopped at sim.max_duration_s).

    The run holds ``settle_s`` after every move: once after a Cartesian path, after each target of the
    joints and poses modes (``path`` is then the start and the targets). The binding field is the
    largest share of the time, so a scenario that is too long for its holds names the hold.
    """
    traj = cfg.trajectory
    motion_s, binding = motion_lower_bound_s(cfg, path, tool_m)
    moves = 1 if traj.mode == "waypoints" else max(1, len(path) - 1)
    shares = {
        binding: motion_s,
        "trajectory.settle_s": traj.settle_s * moves,
        "trajectory.start_settle_s": traj.start_settle_s,
        "trajectory.correction_hold_s": traj.correction_hold_s,
    }
    sim_s = sum(shares.values())
    binding = max(shares, key=shares.__getitem__)
    horizon = cfg.sim.max_duration_s
    memory = (
        horizon * cfg.controller.rate_hz * RUN_BYTES_PER_CONTROL_TICK
        + horizon * cfg.sensors.igps.rate_hz * RUN_BYTES_PER_READING
    )
    return Work(sim_s=sim_s, motion_s=motion_s, memory_bytes=memory, binding=binding, moves=moves)


def _check_work(cfg: C.ScenarioConfig, work: Work, where: Callable[[str], str]) -> None:
    limit = cfg.sim.max_duration_s
    if work.sim_s > limit:
        settle = f" ({cfg.trajectory.settle_s:g} s after each of {work.moves} moves)"
        held = settle if work.binding == "trajectory.settle_s" else ""
        raise ConfigError(
            f"{where(work.binding)}{held}: the motion takes at least {_seconds(work.motion_s)} "
            f"(with the holds {_seconds(work.sim_s)} of simulated time), more than sim.max_duration_s = "
            f"{limit:g} s: faster limits, a shorter path or a longer sim.max_duration_s (at most 3600 s)"
        )
    if work.memory_bytes > MAX_RUN_BYTES:
        raise ConfigError(
            f"{where('sim.max_duration_s')}: {limit:g} s at controller.rate_hz = {cfg.controller.rate_hz:g} "
            f"and sensors.igps.rate_hz = {cfg.sensors.igps.rate_hz:g} would need about "
            f"{work.memory_bytes / 1e9:.1f} GB, more than {MAX_RUN_BYTES / 1e9:.0f} GB: a shorter "
            "sim.max_duration_s or slower rates"
        )


def _seconds(s: float) -> str:
    return f"{s:.3g} s" if s < 1e6 else f"{s:.2e} s"


# ------------------------------------------------------------------------------------ counts of runs
#: Runs one command may make: compare's rows x seeds, budget's runs x seeds, a batch's scenarios x matrix
#: points, tune-kf's grid points or search trials x seeds. Each is a closed-loop simulation of a second or
#: more; 10 000 of them are hours to days on this 2-core machine, so a larger count is a slip (a digit too
#: many), not a plan. Checked before the list of runs (or any folder) is made: ``--seeds 100000000`` would
#: fill the memory (at 130-240 MB/s on this machine) before anything ran.
MAX_RUNS = 10_000
#: Wall time of one physics step inside a run, s: ``run_scenario(configs/joint_traj.yaml)`` takes 0.56-0.64 s
#: for its 6856 steps on this 2-core machine (README "Speed"), about 90 us a step with the control ticks,
#: sensors, filter and log; rounded up. Only for the work estimate a refusal states.
RUN_WALL_S_PER_PHYSICS_STEP = 1e-4


def run_wall_s(cfg: C.ScenarioConfig, work: Work) -> float:
    """An estimate of one run's wall time (s): its least simulated time at the physics rate, per step."""
    steps = min(work.sim_s, cfg.sim.max_duration_s) * cfg.sim.physics_hz
    return steps * RUN_WALL_S_PER_PHYSICS_STEP


def estimate_run_s(cfg: C.ScenarioConfig, source: str = "") -> float | None:
    """``run_wall_s`` of a scenario whose work is not at hand (it is checked again); None if it is invalid.

    For a refusal only: the scenario's geometry and work are computed again (milliseconds), so the commands
    that count their runs need not carry the work estimate from their validation.
    """
    try:
        return run_wall_s(cfg, check_scenario(cfg, source or cfg.name))
    except ConfigError:
        return None


def check_run_count(
    n_runs: int,
    what: str,
    advice: str,
    run_s: float | Callable[[], float | None] | None = None,
) -> None:
    """ConfigError when a command would make more than ``MAX_RUNS`` runs, with the work they would take.

    ``what`` leads the message (``<file>: --seeds 100000000:``), ``advice`` ends it. ``run_s`` is one run's
    estimated wall time (s), or a callable computing it (only called when refusing: it may simulate
    nothing but may check the scenario again), or None when unknown.
    """
    if n_runs <= MAX_RUNS:
        return
    per_run = run_s() if callable(run_s) else run_s
    work = ""
    if per_run is not None and per_run > 0:
        step_ms = RUN_WALL_S_PER_PHYSICS_STEP * 1e3
        work = (
            f"; at least {per_run:.2g} s a run (its least simulated time at {step_ms:g} ms a physics "
            f"step), {duration_text(n_runs * per_run)} on one core"
        )
    raise ConfigError(f"{what} {n_runs} runs, more than {MAX_RUNS}{work}: {advice}")


def duration_text(s: float) -> str:
    """A long wall time as people read it: seconds, minutes, hours, days or years, two digits."""
    for unit, size in (("years", 365.25 * 86400), ("days", 86400), ("h", 3600), ("min", 60)):
        if s >= size:
            return f"{s / size:.2g} {unit}"
    return f"{s:.2g} s"


def check_seed_range(first: int, n_seeds: int, option: str = "--seeds") -> None:
    """ConfigError when ``n_seeds`` seeds from ``first`` run past the largest seed (2**32 - 1).

    The runs' seeds are ``first``, ``first + 1``, ...: past the bound the later runs' scenarios are
    invalid, which only the runs found (after their folder was made).
    """
    top = 2**32 - 1
    if first + n_seeds - 1 > top:
        raise ConfigError(
            f"{option} {n_seeds}: seeds {first} to {first + n_seeds - 1} pass the largest seed, {top} "
            "(fewer seeds, or a smaller seed)"
        )
