"""The strategies' names, without the strategies: ``--help`` lists them without importing numpy or pydantic.

The registry (``igps_cli.strategies``) is built from these names, so the two cannot disagree.
"""

from __future__ import annotations

#: the built-in correction structures, in the thesis's order (chapter 3), baseline first
BUILTIN_NAMES: tuple[str, ...] = ("none", "pre_plan", "joint_traj", "joint_loop")
#: the built-in strategies that run the Kalman filter (``Strategy.uses_estimate``): what tune-kf tunes
FUSING_NAMES: tuple[str, ...] = ("joint_traj", "joint_loop")
#: where installed packages declare their strategies (name -> a ``Strategy`` subclass)
ENTRY_POINT_GROUP = "igps.strategies"


def plugin_names() -> list[str]:
    """The names installed packages declare in :data:`ENTRY_POINT_GROUP`, sorted, none of them loaded.

    Names only: loading a plug-in (and checking it) is the registry's work, and a broken one is reported
    there, when a scenario needs the registry.
    """
    from importlib import metadata

    return sorted({ep.name for ep in metadata.entry_points(group=ENTRY_POINT_GROUP)} - set(BUILTIN_NAMES))
