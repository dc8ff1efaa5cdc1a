"""OMPL planner names, without OMPL: validation checks a scenario's planner before anything imports it."""

from __future__ import annotations

import difflib

from igps_cli.errors import PlanningError

#: Planner names as MoveIt's ``ompl_planning.yaml`` and OMPL spell them (``RRTConnectkConfigDefault`` works
#: too).
#: FMT and BFMT exist in the bindings but are left out: FMT found no path for the blocked UR5 test problem
#: within 200 000 checks, BFMT needed ~150 000 (3 s).
PLANNERS: tuple[str, ...] = (
    "RRTConnect",
    "RRT",
    "RRTstar",
    "InformedRRTstar",
    "SORRTstar",
    "BITstar",
    "AORRTC",
    "PRM",
    "PRMstar",
    "KPIECE1",
    "BKPIECE1",
    "LBKPIECE1",
)

#: Work budget of the anytime planners (state validity checks). BITstar spends it on configs/obstacle.yaml's
#: move in 2.5-6.5 s of a 2-core machine shared with other work, and in up to 21 s with both cores also kept
#: busy.
DEFAULT_BUDGET_CHECKS = 40_000
#: Safety cap on one OMPL search (s): about three times the slowest of those, so that only a search that
#: cannot end (no path to find, or a budget far too large for the machine) meets it.
DEFAULT_TIME_LIMIT_S = 60.0
#: A search with no path after this many budgets of checks gives up, on any planner: a query with no
#: solution (or one too hard for the planner) then fails at the same point of its work on every machine,
#: rather than at whatever the safety cap allowed. 10 budgets (400,000 checks by default) is ten times what
#: BITstar's whole search spends on configs/obstacle.yaml's move, and far above RRTConnect's first path.
GIVE_UP_BUDGETS = 10


def resolve_planner(name: str) -> str:
    """Map a user-given planner name to one of :data:`PLANNERS`, or raise a PlanningError with a hint.

    Accepts any letter case and MoveIt's configuration spellings (``RRTConnectkConfigDefault``,
    ``geometric::RRTstar``), because users copy names from MoveIt configs.
    """
    key = str(name).strip().removeprefix("geometric::").removesuffix("kConfigDefault")
    by_lower = {c.lower(): c for c in PLANNERS}
    if key.lower() in by_lower:
        return by_lower[key.lower()]
    close = difflib.get_close_matches(key.lower(), list(by_lower), n=1, cutoff=0.5)
    hint = f"; did you mean {by_lower[close[0]]!r}?" if close else ""
    raise PlanningError(f"unknown planner {name!r}{hint} Valid planners: {', '.join(PLANNERS)}")
