"""The correction structures of the thesis (chapter 3), one file each, and the registry that names them.

- ``none`` (:class:`Strategy` itself): encoder feedback only.
- ``pre_plan`` (3.1): corrects the next target pose before it is planned (``goal`` hook).
- ``joint_traj`` (3.2): corrects the trajectory set-points at 10 Hz (``setpoint`` hook).
- ``joint_loop`` (3.3): the joint controller's feedback is the Kalman-filter estimate (``feedback`` hook).

Other packages add strategies through the entry-point group ``igps.strategies`` (name -> a ``Strategy``
subclass); they are then usable wherever a built-in one is. A strategy's options live in the scenario's
section of its name, validated by its ``Options`` model.
"""

from __future__ import annotations

import functools
import traceback
from importlib import metadata

from igps_cli.errors import ConfigError, first_line
from igps_cli.strategies.base import LogSink, Move, Strategy, StrategyContext, Tick, build_moves
from igps_cli.strategies.joint_loop import JointLoop
from igps_cli.strategies.joint_traj import JointTraj
from igps_cli.strategies.pre_plan import PrePlan

ENTRY_POINT_GROUP = "igps.strategies"
BUILTIN: dict[str, type[Strategy]] = {
    "none": Strategy,
    "pre_plan": PrePlan,
    "joint_traj": JointTraj,
    "joint_loop": JointLoop,
}
#: names a strategy cannot take: they are the scenario's own sections
RESERVED = frozenset(
    {"name", "seed", "strategy", "robot", "trajectory", "sensors", "kf", "controller", "sim", "output"}
    | {"expect", "tune", "extends"}
)

__all__ = [
    "BUILTIN",
    "ENTRY_POINT_GROUP",
    "LogSink",
    "Move",
    "Strategy",
    "StrategyContext",
    "Tick",
    "build_moves",
    "culprit",
    "registry",
    "strategy_class",
]


@functools.cache
def registry() -> dict[str, type[Strategy]]:
    """Every strategy: the built-in ones, then those that installed packages declare as entry points.

    Raises:
        ConfigError: an entry point that does not load, is not a Strategy subclass, has ``Options`` that
            are not an ``InputModel`` with a default for every field, or takes a name that is already used
            (a built-in strategy or a scenario section).
    """
    out = dict(BUILTIN)
    for ep in sorted(metadata.entry_points(group=ENTRY_POINT_GROUP), key=lambda e: e.name):
        where = f"entry point '{ep.name} = {ep.value}' (group {ENTRY_POINT_GROUP})"
        if ep.name in out or ep.name in RESERVED:
            raise ConfigError(f"{where}: the name '{ep.name}' is already taken")
        try:
            cls = ep.load()
        except Exception as e:  # noqa: BLE001 - a broken plug-in must say so, not crash every command
            raise ConfigError(f"{where}: cannot load ({type(e).__name__}: {e})") from None
        if not (isinstance(cls, type) and issubclass(cls, Strategy)):
            raise ConfigError(f"{where}: not a subclass of igps_cli.strategies.Strategy")
        _check_options(cls, ep.name, where)
        out[ep.name] = cls
    return out


def _check_options(cls: type[Strategy], name: str, where: str) -> None:
    """A plug-in's ``Options`` must be an ``InputModel`` whose every field has a default.

    Checked here, once, because each shortcut fails far from the plug-in: a plain pydantic model ignores
    a misspelt key (the run goes on with the default), anything else breaks pydantic's schema building
    with a ``KeyError`` (exit 3), and a field without a default fails every scenario that lacks the
    section, even those of other strategies, naming the field without its section.

    Raises:
        ConfigError: naming the entry point and what its ``Options`` lacks.
    """
    from pydantic import ValidationError

    from igps_cli.schema import InputModel

    options = cls.Options
    if options is None:
        return
    if not (isinstance(options, type) and issubclass(options, InputModel)):
        raise ConfigError(f"{where}: its Options is not a subclass of igps_cli.schema.InputModel")
    try:
        options()
    except ValidationError as e:
        missing = [".".join(str(x) for x in err["loc"]) for err in e.errors() if err["type"] == "missing"]
        if missing:
            raise ConfigError(
                f"{where}: every field of its Options needs a default (a scenario without a '{name}:' "
                f"section uses them); none for: {', '.join(missing)}"
            ) from None
        raise ConfigError(
            f"{where}: its Options' defaults do not pass its own validation (a scenario without a "
            f"'{name}:' section uses them): {first_line(str(e.errors()[0]['msg']))}"
        ) from None
    except Exception as e:  # a validator that raises something else: the plug-in's, said with its name
        raise ConfigError(
            f"{where}: its Options() fails with {type(e).__name__}: {first_line(str(e))}"
        ) from None


def strategy_class(name: str) -> type[Strategy]:
    """The strategy registered as ``name``; ConfigError naming the known ones otherwise."""
    if name in BUILTIN:
        return BUILTIN[name]
    known = registry()
    if name not in known:
        raise ConfigError(f"unknown strategy '{name}' (choose from {', '.join(known)})")
    return known[name]


def culprit(e: BaseException) -> str:
    """Whose bug ``e`` is: a loaded plug-in strategy whose code is in its traceback, else igps.

    A plug-in's author is the one who can fix it, and without its name they would report it to igps. The
    innermost frame in a plug-in's package decides: a method of the strategy (or of its ``Options``) names
    that strategy; other code of the package names the package and the strategies it declares. Only
    plug-ins already loaded are considered (the registry is never loaded here just to name one). Here, not
    in the CLI, because a sweep's worker must name it too: the parent only ever sees the error's text.
    """
    from igps_cli.errors import PluginAbort

    if isinstance(e, PluginAbort):  # raised by igps in the plug-in's place: it says whose it is
        return e.whose
    if registry.cache_info().currsize == 0:
        return "igps"
    plugins = [
        (name, cls)
        for name, cls in registry().items()
        if name not in BUILTIN and not cls.__module__.startswith("igps_cli")
    ]
    for frame, _ in reversed(list(traceback.walk_tb(e.__traceback__))):  # the innermost frame first
        module = str(frame.f_globals.get("__name__", ""))
        qualname = getattr(frame.f_code, "co_qualname", frame.f_code.co_name)
        for name, cls in plugins:
            owners = [c for c in (cls, cls.Options) if c is not None and c.__module__ == module]
            if any(qualname.startswith(c.__qualname__ + ".") for c in owners):
                return f"the plug-in strategy '{name}' ({cls.__module__}:{cls.__qualname__})"
        package = module.partition(".")[0]
        declared = [name for name, cls in plugins if cls.__module__.partition(".")[0] == package]
        if declared:
            names = ", ".join(f"'{n}'" for n in declared)
            kind = "strategy" if len(declared) == 1 else "strategies"
            return f"the plug-in package '{package}' ({kind} {names})"
    return "igps"
