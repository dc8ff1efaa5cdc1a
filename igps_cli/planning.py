"""OMPL joint-space planning for the UR5 against a :class:`~igps_cli.scene.PlanningScene`.

The thesis planned with MoveIt, which calls OMPL; this module makes the same joint-space query directly:
``RealVectorStateSpace(6)`` bounded by the URDF limits, the scene's collision check as state validity
checker, OMPL's discrete motion validator stepping ``resolution_rad`` in joint space, one of OMPL's
geometric planners, then OMPL's path simplifier. The straight segment is tried first, so that a free
move is never replaced by a random detour.

Reproducibility (OMPL 2.0.1 Python bindings, probed):

* Every OMPL object (sampler, planner, simplifier, nearest-neighbour structure, projection) draws its own
  seed from ONE process-wide seed generator when it is constructed. ``RNG.setSeed`` re-seeds that
  generator even after random numbers have been used (it then logs "Random number generation already
  started ... will not lead to deterministic sampling", silenced here: that warning is about objects that
  already exist). Each call therefore re-seeds first and then builds every OMPL object afresh, so the
  same inputs and seed give the same path call after call in one process and in a new process. Nothing
  OMPL is kept between calls.
* Time limits are not reproducible: anytime planners (:data:`ANYTIME_PLANNERS`) keep improving until they
  are stopped, so a faster machine would return another path. They are stopped by a *work budget* in
  state validity checks instead (``max_checks``, default :data:`CHECKS_PER_SECOND` per second of
  ``time_limit_s``, 40-50 % of what this 2-core machine manages): at the first iteration with the budget
  spent and a path found. The wall clock is only a safety cap. First-solution planners (RRTConnect, RRT,
  the KPIECEs) return the first path they find, which depends on the seed only; the time limit decides
  only whether they find one. A result is reproducible unless the cap fired (``stopped_by == "time"``).
* PRM and PRMstar look for a solution in a second thread that polls the roadmap every millisecond, so
  where they stop depends on thread timing: their paths are NOT reproducible (``reproducible=False``).
  They also get only C++ time limits: a Python termination condition polled from that thread deadlocks
  (the thread waits for the GIL while the main thread, holding it, joins the thread). They plan in slices
  of :data:`PRM_SLICE_S`, and a stop signal is seen between two slices.
* Simplification runs to convergence (OMPL's ``simplifyMax``), not for a duration.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from ompl import base as ob
from ompl import geometric as og
from ompl import util as ou

from igps_cli.errors import PlanningError
from igps_cli.kinematics import drop_repeats
from igps_cli.metrics import polyline_length
from igps_cli.planner_names import PLANNERS, resolve_planner
from igps_cli.scene import PlanningScene
from igps_cli.signals import check_stop, stop_requested

# OMPL logs from C++ to stderr and the CLI owns the terminal; a validated query has no useful warnings.
ou.setLogLevel(ou.LOG_ERROR)

#: Planners that optimise path length until stopped (the rest return their first solution).
ANYTIME_PLANNERS = frozenset({"RRTstar", "InformedRRTstar", "SORRTstar", "BITstar", "AORRTC", "PRMstar"})
#: Planners whose result depends on thread timing (solution checked in a second thread).
NON_REPRODUCIBLE_PLANNERS = frozenset({"PRM", "PRMstar"})
#: How long PRM plans between two looks at the stop flag (s): what a Ctrl-C waits at most.
PRM_SLICE_S = 0.2
#: Default work budget of the anytime planners per second of ``time_limit_s`` (state validity checks).
CHECKS_PER_SECOND = 20_000
#: Extra obstacle clearance required at OMPL's checked states per rad of checking step. Between two states
#: one step apart no point of a UR5 moves more than ~0.75 m/rad * step from the nearer one (reach < 1 m;
#: root of the summed squared distances to the six joint axes < 1.5 m), so no contact can hide between
#: checked states. Without it, 3 of 39 planned paths grazed the obstacle by 0.1-0.7 mm between the
#: 0.01 rad checks (found by a 0.005 rad re-check). Reduced near a start or goal that is closer than that.
PAD_M_PER_RAD = 0.75

_PLANNER_FACTORIES: dict[str, Callable[[ob.SpaceInformation], ob.Planner]] = {
    **{name: getattr(og, name) for name in PLANNERS if name != "PRMstar"},
    "PRMstar": lambda si: og.PRM(si, True),  # PRM with the star strategy (k-nearest, asymptotically optimal)
}


@dataclass(frozen=True)
class PlanResult:
    """A collision-free joint-space path.

    Attributes:
        path: (N, 6) joint positions (rad); first row = start, last = goal, no two consecutive rows equal
            (N = 1 when start = goal). Straight joint-space lines between rows are collision-free when
            checked at half the planning resolution.
        planner: ``"direct"`` when the straight segment was used, else the OMPL planner name.
        planning_time_s: Wall time of the whole call (validation, solve, simplification, re-check).
        path_length_rad: Sum of the joint-space (L2) segment norms.
        validity_checks: State validity checks spent in OMPL (solve + simplification), 0 for ``"direct"``.
        stopped_by: ``"direct"``, ``"solution"`` (the planner finished by itself), ``"budget"`` (an anytime
            planner used up its check budget) or ``"time"`` (the wall-clock cap fired).
        reproducible: Whether the same inputs and seed give this path again, on any machine.
    """

    path: np.ndarray
    planner: str
    planning_time_s: float
    path_length_rad: float
    validity_checks: int = 0
    stopped_by: str = "direct"
    reproducible: bool = True


def _fmt_q(q: Sequence[float] | np.ndarray) -> str:
    return "[" + ", ".join(f"{v:.3f}" for v in q) + "]"


def _validated_state(scene: PlanningScene, q: Sequence[float] | np.ndarray, label: str) -> np.ndarray:
    """Return ``q`` as a float array clipped into the limits, or raise a PlanningError saying why not.

    OMPL rejects a start outside its bounds by 2e-16 while users write ``math.pi`` for the URDF's
    15-digit pi, so values within the scene's limit tolerance are clipped onto the limits.
    """
    arr = np.asarray(q, dtype=float)
    if arr.shape != (scene.dof,):
        raise PlanningError(f"{label} must have {scene.dof} joint values, got shape {arr.shape}")
    bad = scene.limit_violations(arr)
    if bad:
        raise PlanningError(f"{label} (joints {_fmt_q(arr)}) is outside the joint limits: {'; '.join(bad)}")
    arr = np.clip(arr, scene.joint_limits[:, 0], scene.joint_limits[:, 1])
    hits = scene.collisions(arr)
    if hits:
        raise PlanningError(f"{label} (joints {_fmt_q(arr)}) collides: {', '.join(hits)}")
    if not scene.is_valid(arr):  # defensive: is_valid and collisions() agree by construction
        raise PlanningError(f"{label} (joints {_fmt_q(arr)}) is invalid in the planning scene")
    return arr


def _reseed(seed: int) -> None:
    """Re-seed OMPL's seed generator, silently (it logs an error once random numbers were used).

    OMPL seeds must be in [1, 2**32): 0 is replaced by 1, or ignored once sampling has started.
    """
    level = ou.getLogLevel()
    ou.setLogLevel(ou.LOG_NONE)
    try:
        ou.RNG.setSeed(int(seed) % 0xFFFF_FFFE + 1)
    finally:
        ou.setLogLevel(level)


def _free_clearance(scene: PlanningScene, q: np.ndarray, cap_m: float) -> float:
    """Obstacle clearance of ``q`` beyond margin_m, capped, and a little less so that ``q`` stays valid."""
    d = scene.min_obstacle_distance(q, scene.margin_m + cap_m)
    return min(cap_m, max(0.0, (d - scene.margin_m) * 0.99))


def _has_path_fn(name: str, planner: ob.Planner, ss: og.SimpleSetup) -> Callable[[], bool]:
    """A cheap "has an exact solution" test usable while ``solve`` runs.

    RRTstar, its informed variants and BITstar publish their path to the problem definition only when
    solve() returns, so their best cost is asked instead (infinite until a path reaches the goal).
    AORRTC publishes as it goes, and calling its ``bestCost()`` from Python leaks (nanobind reports 3
    instances at exit), so the problem definition is asked for it and any other planner.
    """
    if name in {"RRTstar", "InformedRRTstar", "SORRTstar", "BITstar"}:
        return lambda: math.isfinite(planner.bestCost().value())
    pdef = ss.getProblemDefinition()
    return lambda: pdef.hasExactSolution()


def plan_joint_path(
    scene: PlanningScene,
    q_start: Sequence[float] | np.ndarray,
    q_goal: Sequence[float] | np.ndarray,
    *,
    planner: str = "RRTConnect",
    time_limit_s: float = 1.0,
    simplify: bool = True,
    seed: int = 0,
    resolution_rad: float = 0.01,
    target: str = "goal",
    max_checks: int | None = None,
) -> PlanResult:
    """Plan a collision-free joint-space path from ``q_start`` to ``q_goal``.

    Args:
        scene: The nominal robot and the obstacles.
        q_start: Start joint positions (rad).
        q_goal: Goal joint positions (rad).
        planner: One of :data:`PLANNERS` (MoveIt spellings accepted, see :func:`resolve_planner`).
        time_limit_s: Wall-clock cap of the OMPL solve; also sets the anytime planners' default budget.
        simplify: Run OMPL's path simplifier (shortcuts, vertex reduction, B-spline smoothing).
        seed: OMPL random seed; the same inputs and seed give the same path (see the module docstring).
        resolution_rad: Largest joint-space (L2) step between the states OMPL checks on a motion. The
            result is re-checked at half this step.
        target: How messages name the goal, e.g. ``"target 2"``.
        max_checks: Work budget of the anytime planners in state validity checks (default
            ``CHECKS_PER_SECOND * time_limit_s``): once spent, the solve stops as soon as a path exists;
            without one it goes on until ``time_limit_s``. First-solution planners stop at their first
            path anyway; PRM/PRMstar ignore it.

    Returns:
        The path and how it was found.

    Raises:
        PlanningError: Unknown planner, bad arguments, start or goal out of limits or colliding, no exact
            solution within the time limit, or a planned path failing the dense re-check. Its hints name
            the settings as a scenario's ``trajectory.planner`` section does: the fields a user changes.
    """
    t0 = time.perf_counter()
    name = resolve_planner(planner)
    if not (math.isfinite(time_limit_s) and time_limit_s > 0):
        raise PlanningError(f"time_limit_s must be > 0, got {time_limit_s}")
    if not (math.isfinite(resolution_rad) and resolution_rad > 0):
        raise PlanningError(f"resolution_rad must be > 0, got {resolution_rad}")
    if max_checks is not None and max_checks < 1:
        raise PlanningError(f"max_checks must be >= 1, got {max_checks}")
    budget: int | None = None
    if name in ANYTIME_PLANNERS:
        budget = (
            int(max_checks) if max_checks is not None else max(1, round(CHECKS_PER_SECOND * time_limit_s))
        )
    qs = _validated_state(scene, q_start, "start state")
    qg = _validated_state(scene, q_goal, target)
    recheck_res = resolution_rad / 2.0

    if np.linalg.norm(qg - qs) <= 1e-12:
        return PlanResult(qs[None, :].copy(), "direct", time.perf_counter() - t0, 0.0)
    straight = np.stack([qs, qg])
    if scene.first_invalid(straight, recheck_res) is None:
        return PlanResult(straight, "direct", time.perf_counter() - t0, polyline_length(straight))

    cap = PAD_M_PER_RAD * resolution_rad
    pad = min(_free_clearance(scene, qs, cap), _free_clearance(scene, qg, cap))
    path, checks, stopped_by, status = _solve(
        scene, qs, qg, name, time_limit_s, budget, simplify, seed, resolution_rad, pad
    )
    check_stop()  # the solve ended early for a signal: stop, not "no path"
    if path is None:
        raise PlanningError(
            f"no collision-free path to {target} (joints {_fmt_q(qg)}) within {time_limit_s:g} s "
            f"(planner {name}, {status}); a larger trajectory.planner.time_limit_s or another "
            "trajectory.planner.name may help"
        )
    path = drop_repeats(path, 1e-12)
    if len(path) < 2 or np.max(np.abs(path[0] - qs)) > 1e-9 or np.max(np.abs(path[-1] - qg)) > 1e-9:
        raise PlanningError(f"{name} returned a path that does not join the start to {target}")
    path[0], path[-1] = qs, qg
    bad = scene.first_invalid(path, recheck_res)
    if bad is not None:
        raise PlanningError(
            f"the {name} path to {target} (joints {_fmt_q(qg)}) collides between its waypoints {bad} and "
            f"{bad + 1} when re-checked at {recheck_res:g} rad; try a smaller "
            "trajectory.planner.resolution_rad or a margin"
        )
    return PlanResult(
        path=path,
        planner=name,
        planning_time_s=time.perf_counter() - t0,
        path_length_rad=polyline_length(path),
        validity_checks=checks,
        stopped_by=stopped_by,
        reproducible=stopped_by != "time" and name not in NON_REPRODUCIBLE_PLANNERS,
    )


def _solve(
    scene: PlanningScene,
    qs: np.ndarray,
    qg: np.ndarray,
    name: str,
    time_limit_s: float,
    budget: int | None,
    simplify: bool,
    seed: int,
    resolution_rad: float,
    pad_m: float,
) -> tuple[np.ndarray | None, int, str, str]:
    """Run one OMPL query on fresh objects.

    Returns the path (copied out of OMPL; None without an exact solution), the checks spent, why the solve
    stopped and OMPL's status. It raises nothing itself, so that no traceback keeps this frame, and with
    it the OMPL objects and their Python callbacks, alive (nanobind reports those as leaks at exit).
    """
    dof = scene.dof
    _reseed(seed)  # before ANY OMPL object of this call exists: each draws its seed at construction

    space = ob.RealVectorStateSpace(dof)
    bounds = ob.RealVectorBounds(dof)
    for i, (lo, hi) in enumerate(scene.joint_limits):
        bounds.setLow(i, float(lo))  # not bounds.low[i] = ...: that writes to a copy
        bounds.setHigh(i, float(hi))
    space.setBounds(bounds)
    ss = og.SimpleSetup(space)

    checks = [0]
    valid = scene.validity_checker(pad_m)
    idx = range(dof)  # never index a state at dof or beyond: s[6] returns garbage instead of raising

    def checker(s: ob.State) -> bool:
        checks[0] += 1
        # After a stop signal every state is invalid, at once: the path simplifier polls its termination
        # condition only between passes, and one pass at a fine resolution runs thousands of checks.
        return not stop_requested() and valid([s[i] for i in idx])

    ss.setStateValidityChecker(checker)
    si = ss.getSpaceInformation()
    si.setStateValidityCheckingResolution(resolution_rad / space.getMaximumExtent())  # fraction of extent
    planner = _PLANNER_FACTORIES[name](si)
    ss.setPlanner(planner)
    start, goal = si.allocState(), si.allocState()  # from si: freed with it (space.allocState leaks)
    start[0:dof] = [float(v) for v in qs]
    goal[0:dof] = [float(v) for v in qg]
    ss.setStartAndGoalStates(start, goal)

    deadline = time.perf_counter() + time_limit_s
    if name in NON_REPRODUCIBLE_PLANNERS:
        # Polled from PRM's solution thread too: must not call into Python (GIL deadlock at join). So it
        # runs in C++-timed slices, the stop flag looked at between them; PRM is a multi-query planner and
        # its roadmap grows across solve() calls, so slicing only adds a look at the flag.
        budget = None
        ptc = None
    elif budget is None:
        ptc = ob.PlannerTerminationCondition(lambda: time.perf_counter() >= deadline or stop_requested())
    else:
        limit = budget
        has_path = _has_path_fn(name, planner, ss)

        def stop() -> bool:
            # Budget spent AND a path in hand: a deterministic point. Without a path, search on until
            # the wall-clock cap (the first solution itself is still seed-determined).
            # A stop signal (Ctrl-C) ends the search too; the caller then raises Interrupted.
            return (checks[0] >= limit and has_path()) or time.perf_counter() >= deadline or stop_requested()

        ptc = ob.PlannerTerminationCondition(stop)
    if ptc is not None:
        status = ss.solve(ptc)
    else:
        while True:
            left = deadline - time.perf_counter()
            status = ss.solve(ob.timedPlannerTerminationCondition(max(1e-3, min(PRM_SLICE_S, left))))
            found = status == ob.PlannerStatus.EXACT_SOLUTION and name not in ANYTIME_PLANNERS
            if found or stop_requested() or time.perf_counter() >= deadline:
                break
    if budget is not None and checks[0] >= budget and time.perf_counter() < deadline:
        stopped_by = "budget"
    elif time.perf_counter() >= deadline or name in ANYTIME_PLANNERS:  # PRMstar: time-limited
        stopped_by = "time"
    else:
        stopped_by = "solution"

    if not (status == ob.PlannerStatus.EXACT_SOLUTION and ss.haveExactSolutionPath()):
        return None, checks[0], stopped_by, status.asString().lower()
    if simplify:
        # To convergence, deterministic: simplifyMax is simplify() under a condition that never ends it;
        # this one ends it only for a stop signal (at a fine resolution shortcutting alone takes tens of s).
        ss.simplifySolution(ob.PlannerTerminationCondition(stop_requested))
    path = np.array([[st[i] for i in idx] for st in ss.getSolutionPath().getStates()], dtype=float)
    return path, checks[0], stopped_by, status.asString().lower()  # copied: states dangle after clear()
