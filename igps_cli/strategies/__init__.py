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
import logging
import sys
import traceback
from importlib import metadata

from igps_cli.errors import ConfigError, first_line
from igps_cli.signals import Interrupted
from igps_cli.strategies.base import LogSink, Move, Strategy, StrategyContext, Tick, build_moves
from igps_cli.strategies.joint_loop import JointLoop
from igps_cli.strategies.joint_traj import JointTraj
from igps_cli.strategies.pre_plan import PrePlan
from igps_cli.strategy_names import BUILTIN_NAMES, ENTRY_POINT_GROUP

BUILTIN: dict[str, type[Strategy]] = dict(
    zip(BUILTIN_NAMES, (Strategy, PrePlan, JointTraj, JointLoop), strict=True)
)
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
    "plugins_loaded",
    "registry",
    "strategy_class",
    "unknown_strategy",
    "unusable",
    "unusable_unasked",
]


#: where a plug-in that cannot be used is logged, for a library caller's logging configuration (nothing by
#: default: a pool worker, whose parent has warned, stays quiet); the CLI warns itself (``unusable_unasked``)
logger = logging.getLogger(__name__)
logger.addHandler(logging.NullHandler())


@functools.cache
def _entry_points() -> tuple[dict[str, type[Strategy]], dict[str, str]]:
    """The usable strategies, and why each entry point that cannot be used is left out (by its name)."""
    out: dict[str, type[Strategy]] = dict(BUILTIN)
    unusable: dict[str, str] = {}
    for ep in sorted(metadata.entry_points(group=ENTRY_POINT_GROUP), key=lambda e: e.name):
        dist = getattr(ep, "dist", None)
        package = f"package {dist.name} {dist.version}, " if dist is not None else ""
        where = f"entry point '{ep.name} = {ep.value}' ({package}group {ENTRY_POINT_GROUP})"
        try:
            if ep.name in out or ep.name in RESERVED:
                raise ConfigError(f"{where}: the name '{ep.name}' is already taken")
            out[ep.name] = _load(ep, where)
        except ConfigError as e:
            if ep.name not in out:  # a taken name keeps its strategy: asking for it gets that one
                unusable[ep.name] = str(e)
            logger.warning("%s; strategy '%s' left out", e, ep.name)
    return out, unusable


def registry() -> dict[str, type[Strategy]]:
    """Every strategy: the built-in ones, then those that installed packages declare as entry points.

    An entry point that cannot be used (it does not import, is not a Strategy subclass, has ``Options``
    that are not an ``InputModel`` with a default for every field, or takes a name already used: a
    built-in strategy or a scenario section) is left out, with a warning logged once: a broken plug-in
    package must not break the commands that never ask for it. Asking for it by name is the error
    (``unusable``, ``strategy_class``).
    """
    return _entry_points()[0]


def plugins_loaded() -> bool:
    """Whether this process has loaded a plug-in strategy (without loading the registry to find out)."""
    return _entry_points.cache_info().currsize > 0 and len(registry()) > len(BUILTIN)


def unusable() -> dict[str, str]:
    """The installed entry points that could not be used, by name: why (the warning ``registry`` logged)."""
    return _entry_points()[1]


#: the unusable plug-ins a caller asked for by name (``unknown_strategy``), and those already warned of
_ASKED: set[str] = set()
_WARNED: set[str] = set()


def unusable_unasked() -> dict[str, str]:
    """The unusable plug-ins nothing asked for and not yet returned here: each warned of once per process.

    One asked for by name has had its error (``unknown_strategy``) and needs no warning besides.
    """
    if _entry_points.cache_info().currsize == 0:
        return {}
    out = {n: why for n, why in unusable().items() if n not in _ASKED and n not in _WARNED}
    _WARNED.update(out)
    return out


def _load(ep: metadata.EntryPoint, where: str) -> type[Strategy]:
    """The class an entry point names, checked; ConfigError naming the entry point otherwise.

    Importing a plug-in runs its code: what it prints goes to stderr, and a ``SystemExit`` or another
    ``BaseException`` it raises is its failure to load, not the end of igps. So is a ``KeyboardInterrupt``
    it raises itself: a Ctrl-C meanwhile is told apart by a SIGINT handler of the import's own (Python's
    would raise the same exception), where this is the main thread.
    """
    import signal
    import threading

    from igps_cli.strategies.foreign import sigint_may_be_real

    pressed: list[int] = []

    def ctrl_c(signum: int, frame: object) -> None:
        pressed.append(signum)
        raise KeyboardInterrupt

    own_handler = threading.current_thread() is threading.main_thread() and sigint_may_be_real()
    outer = signal.signal(signal.SIGINT, ctrl_c) if own_handler else None
    stdout = sys.stdout
    try:
        sys.stdout = sys.stderr
        cls = ep.load()
    except BaseException as e:  # noqa: BLE001 - a broken plug-in must say so, not crash every command
        real_ctrl_c = bool(pressed) if own_handler else sigint_may_be_real()
        if isinstance(e, Interrupted) or (isinstance(e, KeyboardInterrupt) and real_ctrl_c):
            raise  # a stop, not the plug-in's failure
        raise ConfigError(f"{where}: cannot load ({type(e).__name__}: {first_line(str(e))})") from None
    finally:
        sys.stdout = stdout
        if own_handler:
            signal.signal(signal.SIGINT, outer)
    if not (isinstance(cls, type) and issubclass(cls, Strategy)):
        raise ConfigError(f"{where}: not a subclass of igps_cli.strategies.Strategy")
    _check_options(cls, ep.name, where)
    return cls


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
    from igps_cli.strategies.foreign import sigint_may_be_real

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
    except BaseException as e:  # a validator that raises something else: the plug-in's, said with its name
        if isinstance(e, Interrupted) or (isinstance(e, KeyboardInterrupt) and sigint_may_be_real()):
            raise
        raise ConfigError(
            f"{where}: its Options() fails with {type(e).__name__}: {first_line(str(e))}"
        ) from None


def strategy_class(name: str) -> type[Strategy]:
    """The strategy registered as ``name``; ConfigError naming the known ones (or why its plug-in is not)."""
    if name in BUILTIN:
        return BUILTIN[name]
    known = registry()
    if name not in known:
        raise ConfigError(unknown_strategy(name))
    return known[name]


def unknown_strategy(name: str) -> str:
    """Why ``name`` is no strategy: its plug-in cannot be used (and why), or no such name is installed."""
    why = unusable().get(name)
    if why is not None:
        _ASKED.add(name)
        return f"the plug-in strategy '{name}' cannot be used: {why}"
    return f"unknown strategy '{name}' (choose from {', '.join(registry())})"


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
    if _entry_points.cache_info().currsize == 0:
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
