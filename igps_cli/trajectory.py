"""Joint paths from Cartesian waypoints, and their time-optimal parametrization with toppra.

A Cartesian path is a straight line in position (and a slerp in orientation) between consecutive poses,
interpolated at ``eef_step_m`` and solved by IK seeded with the previous step, as MoveIt's
computeCartesianPath does; a joint jump (an IK branch flip) stops the path and is an error naming the
waypoint. ``retime`` makes a trajectory under joint velocity/acceleration limits and an optional tool-speed
limit, sampled at the control rate.
"""

from __future__ import annotations

import importlib
import logging
import math
import sys
import types
from dataclasses import dataclass

import numpy as np

from igps_cli.errors import CartesianPathError, PlanningError
from igps_cli.kinematics import (
    JOINT_NAMES,
    Chain,
    IkSolver,
    drop_repeats,
    fk,
    jacobian,
    jacobian_batch,
    matrix_from_rotvec,
    rotvec_from_matrix,
)


class _DeferredModule(types.ModuleType):
    """Stands in for a module that is imported only when one of its attributes is first read.

    toppra imports matplotlib.pyplot at module level for its plotting helpers, which igps never calls:
    a quarter of a second before a run's first physics step, and a GUI-capable pyplot state in every
    sweep worker. While toppra is imported its ``plt`` is bound to one of these instead; should toppra
    ever plot, the first attribute read imports the real pyplot and forwards to it.
    """

    def __getattr__(self, attr: str) -> object:
        if sys.modules.get(self.__name__) is self:  # only while toppra is being imported
            raise AttributeError(f"{self.__name__}.{attr} read while it was deferred")
        return getattr(importlib.import_module(self.__name__), attr)


def import_toppra() -> tuple[types.ModuleType, types.ModuleType, types.ModuleType]:
    """toppra, toppra.algorithm and toppra.constraint, imported without matplotlib.pyplot.

    Imported on the first retiming, not with this module: a run reaches its first physics step before it
    plans (the start hold), and a command that never retimes never pays for toppra and scipy.interpolate
    (which brings scipy.optimize). Stand-ins for matplotlib and pyplot are in ``sys.modules`` only while
    toppra itself is imported (and only if neither was imported before), so every later
    ``import matplotlib`` anywhere gets the real modules.
    """
    if "toppra.algorithm" not in sys.modules:
        stand_ins = {}
        if "matplotlib" not in sys.modules and "matplotlib.pyplot" not in sys.modules:
            pyplot = _DeferredModule("matplotlib.pyplot")
            package = _DeferredModule("matplotlib")
            package.pyplot = pyplot  # what ``import matplotlib.pyplot as plt`` binds
            stand_ins = {"matplotlib": package, "matplotlib.pyplot": pyplot}
        sys.modules.update(stand_ins)
        try:
            importlib.import_module("toppra")
        finally:
            for name, module in stand_ins.items():
                if sys.modules.get(name) is module:
                    del sys.modules[name]
    return sys.modules["toppra"], sys.modules["toppra.algorithm"], sys.modules["toppra.constraint"]


@dataclass(frozen=True)
class JointTrajectory:
    """A time-parametrized joint trajectory sampled at a fixed rate; sample k is at ``k * dt_s``."""

    dt_s: float
    q: np.ndarray  # (N, 6) rad
    qd: np.ndarray  # (N, 6) rad/s
    qdd: np.ndarray  # (N, 6) rad/s^2
    duration_s: float

    @property
    def n(self) -> int:
        """Number of samples."""
        return self.q.shape[0]


@dataclass(frozen=True)
class CartesianPath:
    """Joint path of a Cartesian path; always the whole path (a point that cannot be reached raises)."""

    q: np.ndarray  # (M, 6)
    #: row of ``q`` at which each waypoint's straight line ends (one per waypoint): which line a row is on
    ends: tuple[int, ...] = ()


def interpolate_poses(
    T0: np.ndarray, T1: np.ndarray, eef_step_m: float, rot_step_rad: float = 0.02
) -> np.ndarray:
    """Poses on the straight line T0 -> T1 (excluding T0, including T1); shape (K, 4, 4)."""
    dp = T1[:3, 3] - T0[:3, 3]
    w = rotvec_from_matrix(T1[:3, :3] @ T0[:3, :3].T)
    steps = max(1, math.ceil(max(np.linalg.norm(dp) / eef_step_m, np.linalg.norm(w) / rot_step_rad) - 1e-9))
    out = np.empty((steps, 4, 4))
    for i in range(1, steps + 1):
        s = i / steps
        T = np.eye(4)
        T[:3, :3] = matrix_from_rotvec(s * w) @ T0[:3, :3]
        T[:3, 3] = T0[:3, 3] + s * dp
        out[i - 1] = T
    return out


def unreachable_line(waypoint: int, reason: str, p: np.ndarray, achieved: float) -> CartesianPathError:
    """The error of a Cartesian path stopped on the line to ``waypoint``: why, where (m), how far it got.

    One wording for every reason a line cannot be followed, found by the IK here or by the run's collision
    check (``runner.Simulation.check_cartesian_path``).
    """
    return CartesianPathError(
        f"Cartesian path: waypoint {waypoint} cannot be reached along a straight line: {reason} at "
        f"({p[0]:.3f}, {p[1]:.3f}, {p[2]:.3f}) m; {100 * achieved:.1f} % of the path achieved",
        waypoint,
    )


def cartesian_path(
    ik: IkSolver,
    q_start: np.ndarray,
    poses: list[np.ndarray],
    *,
    eef_step_m: float,
    jump_threshold: float = 0.0,
    max_joint_step_rad: float = 0.2,
    first_index: int = 0,
) -> CartesianPath:
    """Joint path through straight lines from FK(q_start) to each pose in turn.

    Raises:
        CartesianPathError: naming the waypoint whose segment could not be completed (unreachable or a
            jump), with the fraction of the path's interpolated poses that was achieved (MoveIt's
            ``fraction``: it counts rotation steps too, so a line that only turns the tool has one).
    """
    chain = ik.chain
    q = np.asarray(q_start, dtype=float)
    rows = [q]
    ends = []
    T_prev = fk(chain, q)
    lines = [interpolate_poses(a, b, eef_step_m) for a, b in zip([T_prev, *poses[:-1]], poses, strict=True)]
    total = sum(len(line) for line in lines)
    for w, line in enumerate(lines):
        for T in line:
            q_next = ik.solve(T, q)
            reason = None
            if q_next is None:
                reason = "a point on the line is out of reach"
            elif np.abs(q_next - q).max() > max_joint_step_rad:
                reason = (
                    f"joint jump of {np.abs(q_next - q).max():.3g} rad (IK branch flip or singularity; "
                    f"trajectory.max_joint_step_rad = {max_joint_step_rad:g})"
                )
            elif jump_threshold > 0 and len(rows) > 2:
                steps = np.linalg.norm(np.diff(np.array(rows), axis=0), axis=1)
                if np.linalg.norm(q_next - q) > jump_threshold * max(float(steps.mean()), 1e-12):
                    reason = f"joint step over trajectory.jump_threshold = {jump_threshold:g} x the mean step"
            if reason is not None:
                raise unreachable_line(first_index + w, reason, T[:3, 3], (len(rows) - 1) / total)
            q = q_next
            rows.append(q)
        ends.append(len(rows) - 1)
    return CartesianPath(q=np.array(rows), ends=tuple(ends))


#: toppra imposes the limits at its gridpoints only. Between them, where the spline bends sharply (the
#: corners of an OMPL path), a trajectory on the first grid can exceed a limit: configs/obstacle.yaml's went
#: to 1.40x its acceleration limit on 2 points per path row, 1.02x on 4 and 0.98x on 8. A sampled
#: trajectory over a limit is parametrized again on a grid twice as dense, at most this many times (each
#: doubling costs about twice the last parametrization: 19, 32, 57 ms there).
GRID_REFINEMENTS = 4


def retime(
    path: np.ndarray,
    *,
    velocity_limits: np.ndarray,
    acceleration_limits: np.ndarray,
    speed_scale: float,
    dt_s: float,
    chain: Chain | None = None,
    max_tool_speed_m_s: float | None = None,
    max_duration_s: float | None = None,
) -> JointTrajectory:
    """Time-optimal trajectory along a joint path (toppra), at rest at both ends, sampled every dt_s.

    Velocity and acceleration limits are scaled by ``speed_scale`` and by 0.95, a margin for toppra
    imposing them at its gridpoints only. A tool-speed limit becomes a path-dependent joint velocity limit:
    |J_v(q) q'(s)| s_dot <= v_max, spread over the joints in proportion to |q_i'(s)|, which bounds s_dot
    exactly as the Cartesian limit does. The sampled trajectory is then checked against the limits
    themselves (times ``speed_scale``, without the margin) and, where it exceeds one between gridpoints,
    parametrized again on a denser grid (``GRID_REFINEMENTS``): the controller is given only what the
    robot is allowed to do.

    A trajectory longer than ``max_duration_s`` is a PlanningError before it is sampled (1e-9 rad/s
    limits would otherwise allocate tens of GiB of samples); igps_cli.preflight refuses most such scenarios
    before a run, from a lower bound of the duration.

    Raises:
        PlanningError: toppra finds no parametrization, the trajectory is too long, or it still exceeds a
            limit on the densest grid.
    """
    ta, algo, constraint = import_toppra()
    ta.setup_logging("ERROR")
    logging.getLogger("toppra").setLevel(logging.ERROR)
    path = drop_repeats(np.asarray(path, dtype=float), 1e-9)
    if len(path) < 2:
        q = path[:1]
        z = np.zeros_like(q)
        return JointTrajectory(dt_s=dt_s, q=q, qd=z, qdd=z, duration_s=0.0)
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    s /= s[-1]
    spline = ta.SplineInterpolator(s, path) if len(path) > 2 else _LinearPath(path)
    limits = _Limits(
        velocity_rad_s=np.asarray(velocity_limits) * speed_scale,
        acceleration_rad_s2=np.asarray(acceleration_limits) * speed_scale,
        tool_speed_m_s=max_tool_speed_m_s if chain is not None else None,
    )
    n_grid = int(np.clip(2 * len(path), 100, 1000))
    for refinement in range(GRID_REFINEMENTS + 1):
        grid = np.linspace(0.0, 1.0, n_grid)
        traj = _parametrize(algo, constraint, spline, grid, limits, chain, max_duration_s, dt_s, path[-1])
        over = limits.worst_excess(traj, chain)
        if over is None:
            return traj
        if refinement < GRID_REFINEMENTS:
            n_grid *= 2
    what, ratio = over
    raise PlanningError(
        f"the trajectory exceeds {what} by {ratio:.2f}x between toppra's grid points, even on a grid of "
        f"{n_grid} points (trajectory.velocity_limits_rad_s, acceleration_limits_rad_s2, speed_scale; a "
        "path with fewer sharp corners)"
    )


@dataclass(frozen=True)
class _Limits:
    """What the robot may do along a trajectory: the limits times ``speed_scale``, no margin."""

    velocity_rad_s: np.ndarray
    acceleration_rad_s2: np.ndarray
    tool_speed_m_s: float | None

    def worst_excess(self, traj: JointTrajectory, chain: Chain | None) -> tuple[str, float] | None:
        """The limit the sampled trajectory exceeds most and by what factor, or None within every limit.

        A factor up to 1 + 1e-9 is within: toppra meets a limit exactly where it is active.
        """
        worst: tuple[str, float] | None = None
        for name, values, limit in (
            ("velocity", traj.qd, self.velocity_rad_s),
            ("acceleration", traj.qdd, self.acceleration_rad_s2),
        ):
            ratio = np.abs(values).max(axis=0) / limit
            j = int(np.argmax(ratio))
            if ratio[j] > 1.0 + 1e-9 and (worst is None or ratio[j] > worst[1]):
                worst = (f"{JOINT_NAMES[j]}'s {name} limit", float(ratio[j]))
        if self.tool_speed_m_s is not None and chain is not None:
            ratio_tool = float(_tool_speeds(chain, traj.q, traj.qd).max()) / self.tool_speed_m_s
            if ratio_tool > 1.0 + 1e-9 and (worst is None or ratio_tool > worst[1]):
                worst = ("the tool-speed limit (trajectory.max_tool_speed_m_s)", ratio_tool)
        return worst


def _tool_speeds(chain: Chain, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
    """The tool's linear speed |J_v(q) dq| at each row of ``q`` (N, 6), for joint velocities ``dq``."""
    return np.linalg.norm(np.einsum("nij,nj->ni", jacobian_batch(chain, q)[:, :3], dq), axis=1)


def _parametrize(
    algo: types.ModuleType,
    constraint: types.ModuleType,
    spline,
    grid: np.ndarray,
    limits: _Limits,
    chain: Chain | None,
    max_duration_s: float | None,
    dt_s: float,
    end: np.ndarray,
) -> JointTrajectory:
    """One toppra parametrization on one grid, with the 0.95 margin on every limit, sampled every ``dt_s``.

    The last sample is ``end`` exactly, at rest: the move ends where the path does, whatever toppra's
    spline returns there.
    """
    vlim = limits.velocity_rad_s * 0.95
    alim = limits.acceleration_rad_s2 * 0.95
    constraints: list = [
        constraint.JointVelocityConstraint(vlim),
        constraint.JointAccelerationConstraint(alim),
    ]
    if limits.tool_speed_m_s is not None and chain is not None:
        v_tool = limits.tool_speed_m_s * 0.95
        # Tool speed per unit path speed at every gridpoint, in one batch (toppra asks point by point).
        dq_grid = spline(grid, 1)
        speed_per_s = _tool_speeds(chain, spline(grid), dq_grid)
        lim_grid = np.minimum(
            np.abs(dq_grid) * (v_tool / np.maximum(speed_per_s, 1e-12))[:, None] + 1e-9, vlim
        )

        def tool_vlim(si: float) -> np.ndarray:
            i = min(int(np.searchsorted(grid, si - 1e-12)), len(grid) - 1)
            if abs(grid[i] - si) > 1e-9:  # off-grid query: evaluate directly
                dq = spline(si, 1)
                sp = float(np.linalg.norm(jacobian(chain, spline(si))[:3] @ dq))
                lim = np.minimum(np.abs(dq) * v_tool / max(sp, 1e-12) + 1e-9, vlim)
            else:
                lim = lim_grid[i]
            return np.stack([-lim, lim], axis=1)

        constraints.append(constraint.JointVelocityConstraintVarying(tool_vlim))
    inst = algo.TOPPRA(constraints, spline, gridpoints=grid, parametrizer="ParametrizeConstAccel")
    traj = inst.compute_trajectory(0.0, 0.0)
    if traj is None:
        raise PlanningError(f"time parametrization failed (toppra: {inst.problem_data.return_code})")
    T = float(traj.duration)
    if not math.isfinite(T) or (max_duration_s is not None and T > max_duration_s):
        limit = "any" if max_duration_s is None else f"sim.max_duration_s = {max_duration_s:g} s"
        raise PlanningError(
            f"the trajectory takes {T:.3g} s, more than {limit} (trajectory.velocity_limits_rad_s, "
            "acceleration_limits_rad_s2, speed_scale, max_tool_speed_m_s)"
        )
    n = int(math.ceil(T / dt_s - 1e-9)) + 1
    ts = np.minimum(np.arange(n) * dt_s, T)  # toppra extrapolates silently beyond [0, T]
    q = traj(ts)
    qd = traj(ts, 1)
    qdd = traj(ts, 2)
    q[-1], qd[-1], qdd[-1] = end, 0.0, 0.0
    return JointTrajectory(dt_s=dt_s, q=q, qd=qd, qdd=qdd, duration_s=T)


class _LinearPath:
    """A straight joint segment with toppra's interpolator interface (a 2-point spline is ill-posed)."""

    def __init__(self, path: np.ndarray) -> None:
        self.a, self.b = path[0], path[-1]
        self.duration = 1.0
        self.path_interval = np.array([0.0, 1.0])
        self.dof = path.shape[1]

    def __call__(self, s, order: int = 0):  # noqa: D102 - toppra's interface
        s = np.asarray(s, dtype=float)
        d = self.b - self.a
        if order == 0:
            return self.a + np.multiply.outer(s, d)
        if order == 1:
            return np.broadcast_to(d, (*s.shape, self.dof)).copy()
        return np.zeros((*s.shape, self.dof))
