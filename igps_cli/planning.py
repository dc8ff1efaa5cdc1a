"""OMPL joint-space planning for the UR5 against a :class:`~igps_cli.scene.PlanningScene`.

The thesis planned with MoveIt, which calls OMPL; this module makes the same joint-space query directly:
``RealVectorStateSpace(6)`` bounded by the URDF limits, the scene's collision check as state validity
checker, OMPL's discrete motion validator stepping ``resolution_rad`` in joint space, one of OMPL's
geometric planners, then OMPL's path simplifier. The straight segment is tried first, so that a free
move is never replaced by a random detour.

Reproducibility (OMPL 2.0.1 Python bindings, probed): the same inputs and seed give the same path in any
process, on any machine, however loaded; a search that the wall clock would end differently fails instead.

* Every OMPL object (sampler, planner, simplifier, nearest-neighbour structure, projection) draws its own
  seed from ONE process-wide seed generator when it is constructed. ``RNG.setSeed`` re-seeds that
  generator even after random numbers have been used (it then logs "Random number generation already
  started ... will not lead to deterministic sampling", silenced here: that warning is about objects that
  already exist). Each call therefore re-seeds first and then builds every OMPL object afresh. Nothing
  OMPL is kept between calls.
* Anytime planners (:data:`ANYTIME_PLANNERS`) keep improving until they are stopped, so a time limit would
  give a faster machine another path. They stop on a *work budget* in state validity checks
  (``budget_checks``): at the first iteration with the budget spent and a path found. Without a path by
  then they search on for the first one, which the seed decides. First-solution planners (RRTConnect, RRT,
  the KPIECEs) return the first path they find. Any search still without a path after
  :data:`GIVE_UP_BUDGETS` budgets of checks gives up: a query with no path fails at the same point of its
  work everywhere. The wall clock (``time_limit_s``) is only a safety cap:
  when it ends a search first, the call raises a PlanningError rather than return what it had.
* PRM and PRMstar are not run by their own ``solve()``: it grows the roadmap in time slices (twice 0.2 s
  of sampling for each 0.2 s of expansion) while a second thread polls it for a path every millisecond, so
  the roadmap and the path would depend on thread timing. The roadmap is grown from here instead, in the
  same 2:1 ratio counted in checks (:data:`PRM_GROW_CHECKS`, :data:`PRM_EXPAND_CHECKS`), until start and
  goal share a component (PRM) or also the budget is spent (PRMstar). Only then does ``solve()`` run, on a
  frozen roadmap (every new state invalid, so nothing is added), to find the shortest path in it. Its
  solution thread never calls Python: a Python condition polled from it deadlocks on the GIL.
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
from igps_cli.planner_names import (
    DEFAULT_BUDGET_CHECKS,
    DEFAULT_TIME_LIMIT_S,
    GIVE_UP_BUDGETS,
    PLANNERS,
    resolve_planner,
)
from igps_cli.scene import PlanningScene
from igps_cli.signals import check_stop, stop_requested

# OMPL logs from C++ to stderr and the CLI owns the terminal; a validated query has no useful warnings.
ou.setLogLevel(ou.LOG_ERROR)

#: Planners that optimise path length until stopped (the rest return their first solution).
ANYTIME_PLANNERS = frozenset({"RRTstar", "InformedRRTstar", "SORRTstar", "BITstar", "AORRTC", "PRMstar"})
#: Roadmap planners, whose roadmap is grown from here (their own solve() is timed, see the module docstring).
ROADMAP_PLANNERS = frozenset({"PRM", "PRMstar"})
#: Checks of one roadmap growth slice and of one expansion slice: OMPL's own 2:1 ratio (2 x 0.2 s : 0.2 s).
PRM_GROW_CHECKS = 2_000
PRM_EXPAND_CHECKS = 1_000
#: Wall time a finished roadmap's query gets at least (s), even past the cap (see _solve_roadmap).
QUERY_GRACE_S = 1.0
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
    """A collision-free joint-space path, the same for the same inputs and seed on any machine.

    Attributes:
        path: (N, 6) joint positions (rad); first row = start, last = goal, no two consecutive rows equal
            (N = 1 when start = goal). Straight joint-space lines between rows are collision-free when
            checked at half the planning resolution.
        planner: ``"direct"`` when the straight segment was used, else the OMPL planner name.
        planning_time_s: Wall time of the whole call (validation, solve, simplification, re-check).
        path_length_rad: Sum of the joint-space (L2) segment norms.
        validity_checks: State validity checks spent in OMPL (solve + simplification), 0 for ``"direct"``.
        stopped_by: ``"direct"``, ``"solution"`` (the planner ended with its first path, or by itself) or
            ``"budget"`` (an anytime planner spent its work budget with a path in hand).
    """

    path: np.ndarray
    planner: str
    planning_time_s: float
    path_length_rad: float
    validity_checks: int = 0
    stopped_by: str = "direct"


@dataclass(frozen=True)
class _Outcome:
    """What one OMPL query gave: the path (None without an exact solution) and how the search ended.

    ``stopped_by`` is ``"solution"``, ``"budget"``, ``"gave_up"`` (no path within the give-up bound of
    checks), ``"time"`` (the safety cap ended it first) or ``"stop"`` (a stop signal); ``status`` is
    OMPL's, in lower case.
    """

    path: np.ndarray | None
    checks: int
    stopped_by: str
    status: str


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
    time_limit_s: float = DEFAULT_TIME_LIMIT_S,
    simplify: bool = True,
    seed: int = 0,
    resolution_rad: float = 0.01,
    target: str = "goal",
    budget_checks: int = DEFAULT_BUDGET_CHECKS,
) -> PlanResult:
    """Plan a collision-free joint-space path from ``q_start`` to ``q_goal``.

    Args:
        scene: The nominal robot and the obstacles.
        q_start: Start joint positions (rad).
        q_goal: Goal joint positions (rad).
        planner: One of :data:`PLANNERS` (MoveIt spellings accepted, see :func:`resolve_planner`).
        time_limit_s: Safety cap on the wall time of the OMPL search (s). It never decides which path is
            returned: a search it ends fails (see Raises).
        simplify: Run OMPL's path simplifier (shortcuts, vertex reduction, B-spline smoothing).
        seed: OMPL random seed; the same inputs and seed give the same path (see the module docstring).
        resolution_rad: Largest joint-space (L2) step between the states OMPL checks on a motion. The
            result is re-checked at half this step.
        target: How messages name the goal, e.g. ``"target 2"``.
        budget_checks: Work budget of the anytime planners in state validity checks: once spent, the
            search stops as soon as a path exists. First-solution planners and PRM stop at their first
            path and ignore it.

    Returns:
        The path and how it was found.

    Raises:
        PlanningError: Unknown planner, bad arguments, start or goal out of limits or colliding, the safety
            cap reached before the budget was spent or before any path was found, no path within the give-up
            bound of checks, or a planned path failing
            the dense re-check. Its hints name the settings as a scenario's ``trajectory.planner`` section
            does: the fields a user changes.
    """
    t0 = time.perf_counter()
    name = resolve_planner(planner)
    if not (math.isfinite(time_limit_s) and time_limit_s > 0):
        raise PlanningError(f"time_limit_s must be > 0, got {time_limit_s}")
    if not (math.isfinite(resolution_rad) and resolution_rad > 0):
        raise PlanningError(f"resolution_rad must be > 0, got {resolution_rad}")
    if isinstance(budget_checks, bool) or int(budget_checks) != budget_checks or budget_checks < 1:
        raise PlanningError(f"budget_checks must be a whole number >= 1, got {budget_checks}")
    budget = int(budget_checks) if name in ANYTIME_PLANNERS else None
    give_up = GIVE_UP_BUDGETS * int(budget_checks)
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
    out = _solve(scene, qs, qg, name, time_limit_s, budget, give_up, simplify, seed, resolution_rad, pad)
    check_stop()  # the search ended early for a signal: stop, not "no path"
    if out.stopped_by == "gave_up":
        raise PlanningError(
            f"no collision-free path to {target} (joints {_fmt_q(qg)}) within {give_up:,} checks "
            f"({GIVE_UP_BUDGETS} x trajectory.planner.budget_checks): planner {name}; a larger "
            "trajectory.planner.budget_checks or another trajectory.planner.name may help"
        )
    if out.stopped_by == "time" and budget is not None and out.checks < budget:
        raise PlanningError(
            f"planner {name} spent {out.checks:,} of its {budget:,}-check work budget "
            f"(trajectory.planner.budget_checks) before the {time_limit_s:g} s safety cap "
            f"(trajectory.planner.time_limit_s) on the way to {target}: raise the cap, or lower the budget"
        )
    if out.path is None or out.stopped_by == "time":
        why = (
            f"within the {time_limit_s:g} s safety cap (trajectory.planner.time_limit_s)"
            if out.stopped_by == "time"
            else f"({out.status})"
        )
        spent = f", its {budget:,}-check budget spent" if budget is not None else ""
        raise PlanningError(
            f"no collision-free path to {target} (joints {_fmt_q(qg)}) {why}: planner {name}, "
            f"{out.checks:,} checks{spent}; a larger trajectory.planner.time_limit_s or another "
            "trajectory.planner.name may help"
        )
    path = drop_repeats(out.path, 1e-12)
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
        validity_checks=out.checks,
        stopped_by=out.stopped_by,
    )


class _Search:
    """Termination conditions of one query, counted in checks first and in wall time only as a cap.

    Each condition is polled by OMPL between iterations in this thread. The work test comes first, so a
    poll that finds the budget spent ends the search the same way whatever the clock says; ``why`` keeps
    the reason the first condition fired.
    """

    def __init__(self, time_limit_s: float) -> None:
        self.checks = 0
        self.frozen = False
        self.why = ""
        self.deadline = time.perf_counter() + time_limit_s

    def _ended(self, work_done: Callable[[], bool]) -> bool:
        if self.why:
            return True
        if stop_requested():
            self.why = "stop"
        elif work_done():
            self.why = "work"
        elif time.perf_counter() >= self.deadline:
            self.why = "time"
        return bool(self.why)

    def condition(self, work_done: Callable[[], bool]) -> ob.PlannerTerminationCondition:
        """A condition that fires once ``work_done()`` holds, or at the cap, or for a stop signal."""
        return ob.PlannerTerminationCondition(lambda: self._ended(work_done))

    def left_s(self) -> float:
        """Wall time left before the cap (s), never negative."""
        return max(0.0, self.deadline - time.perf_counter())


def _solve(
    scene: PlanningScene,
    qs: np.ndarray,
    qg: np.ndarray,
    name: str,
    time_limit_s: float,
    budget: int | None,
    give_up: int,
    simplify: bool,
    seed: int,
    resolution_rad: float,
    pad_m: float,
) -> _Outcome:
    """Run one OMPL query on fresh objects.

    The path is copied out of OMPL. It raises nothing itself, so that no traceback keeps this frame, and
    with it the OMPL objects and their Python callbacks, alive (nanobind reports those as leaks at exit).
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

    search = _Search(time_limit_s)
    valid = scene.validity_checker(pad_m)
    idx = range(dof)  # never index a state at dof or beyond: s[6] returns garbage instead of raising

    def checker(s: ob.State) -> bool:
        if search.frozen:  # a roadmap's query: nothing new may enter it (see _solve_roadmap)
            return False
        search.checks += 1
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

    if name in ROADMAP_PLANNERS:
        status = _solve_roadmap(ss, planner, si, search, budget, give_up)
    elif budget is None:
        # The first path ends the search by itself; without one, the give-up bound does.
        status = ss.solve(search.condition(lambda: search.checks >= give_up))
    else:
        has_path = _has_path_fn(name, planner, ss)
        # Budget spent AND a path in hand: a deterministic point. Without a path, search on (the first
        # solution itself is still seed-determined) up to the give-up bound.
        status = ss.solve(
            search.condition(lambda: (search.checks >= budget and has_path()) or search.checks >= give_up)
        )
    exact = status is not None and status == ob.PlannerStatus.EXACT_SOLUTION and ss.haveExactSolutionPath()
    if search.why == "gave_up" or (search.why == "work" and not exact):
        return _Outcome(None, search.checks, "gave_up", "no path")
    if search.why == "work":
        stopped_by = "budget" if budget is not None else "solution"  # PRM: its roadmap joined the two
    elif search.why == "time" and (name in ANYTIME_PLANNERS or not exact):
        # An anytime planner's path at the cap is whatever the clock allowed; a first-solution planner's
        # first path is the seed's, even when the cap fired as it was found.
        stopped_by = "time"
    elif search.why == "stop":
        stopped_by = "stop"
    else:
        stopped_by = "solution"
    status_text = status.asString().lower() if status is not None else "timeout"
    if not exact or stopped_by in {"time", "stop"}:
        return _Outcome(None, search.checks, stopped_by, status_text)
    if simplify:
        # To convergence, deterministic: simplifyMax is simplify() under a condition that never ends it;
        # this one ends it only for a stop signal (at a fine resolution shortcutting alone takes tens of s).
        ss.simplifySolution(ob.PlannerTerminationCondition(stop_requested))
    path = np.array([[st[i] for i in idx] for st in ss.getSolutionPath().getStates()], dtype=float)
    return _Outcome(path, search.checks, stopped_by, status_text)  # copied: states dangle after clear()


def _solve_roadmap(
    ss: og.SimpleSetup,
    planner: og.PRM,
    si: ob.SpaceInformation,
    search: _Search,
    budget: int | None,
    give_up: int,
) -> ob.PlannerStatus | None:
    """PRM and PRMstar, driven by work: grow the roadmap here, then let ``solve()`` query it frozen.

    ``solve()`` first adds the start and goal as milestones, then grows the roadmap in time slices while its
    solution thread polls for a path. So: one ``solve()`` under a condition that is already true adds the
    start and goal only; the roadmap then grows in check-counted slices (sampling, then expansion from
    poorly connected milestones, as OMPL alternates them) until start and goal share a component, for
    PRMstar also with the budget spent; and a last ``solve()`` with every new state invalid adds nothing,
    so its solution thread finds the one shortest path of the finished roadmap, whenever it looks. The
    objective accepts any path, so that PRMstar's thread returns that path at once instead of polling on
    until the cap (on a fixed roadmap no later look finds a shorter one).

    Returns:
        OMPL's status of the query, or None when the cap, a stop signal or the give-up bound ended the
        growth (``search.why``).
    """
    objective = ob.PathLengthOptimizationObjective(si)
    objective.setCostThreshold(objective.infiniteCost())
    ss.setOptimizationObjective(objective)
    pdef = ss.getProblemDefinition()
    ss.solve(ob.plannerAlwaysTerminatingCondition())  # start and goal become milestones; nothing grows
    pdef.clearSolutionPaths()  # an approximate one, from the start towards the goal, may have been added

    def connected() -> bool:
        data = ob.PlannerData(si)
        planner.getPlannerData(data)  # start and goal vertices are tagged with their component
        return data.getStartVertex(0).getTag() == data.getGoalVertex(0).getTag()

    slices = ((planner.growRoadmapPtc, PRM_GROW_CHECKS), (planner.expandRoadmapPtc, PRM_EXPAND_CHECKS))
    while True:
        for grow, n in slices:
            end = search.checks + n
            grow(search.condition(lambda end=end: search.checks >= end))
            if search.why != "work":
                return None  # the cap or a stop signal: this roadmap is not one the work alone decides
            search.why = ""
        if (budget is None or search.checks >= budget) and connected():
            break
        if search.checks >= give_up:
            search.why = "gave_up"  # start and goal still apart after the whole bound of work
            return None
    search.why = "work"
    search.frozen = True
    try:
        # C++-timed only: this condition is polled from the solution thread too. The thread finds the path
        # at its first look (microseconds); the grace past the cap keeps a finished roadmap from failing
        # on when that thread is scheduled.
        status = ss.solve(ob.timedPlannerTerminationCondition(max(search.left_s(), QUERY_GRACE_S)))
    finally:
        search.frozen = False
    if status != ob.PlannerStatus.EXACT_SOLUTION:
        search.why = "time"  # connected, so only the timer can have ended the query without the path
    return status
