"""A plug-in's strategy as the runner calls it: a stop ends it, it prints to stderr, its slips are its own.

igps's own strategies are called directly. A strategy from another package is code igps neither wrote nor
can trust to return, so every call into it goes through :class:`PluginStrategy`, which

- marks the call as plug-in code (``signals.plugin_zone``): a stop signal raises right there, ending a
  ``time.sleep`` or a busy loop, instead of waiting for a control tick the plug-in never gives back;
- sends what it prints to stderr, so that ``--json`` keeps stdout for the JSON;
- hands it read-only views of the arrays it is given, so that an in-place ``q_d += c`` is an error in the
  plug-in instead of a silent drift of igps's own trajectory;
- turns what only a process's owner may raise (``SystemExit``, ``KeyboardInterrupt`` under igps's own
  signal handlers, ``GeneratorExit``, any other ``BaseException``) into a :class:`PluginAbort`, an ordinary
  exception that fails the run as the plug-in's bug, named, while a sweep keeps its other results;
- checks what it returns where numpy would otherwise fail deep inside igps and blame it.
"""

from __future__ import annotations

import contextlib
import signal
import sys
from dataclasses import dataclass, replace
from threading import get_ident
from typing import TYPE_CHECKING, Any

import numpy as np

from igps_cli.errors import PluginAbort, SimulationError, first_line
from igps_cli.schema import N_JOINTS
from igps_cli.signals import Interrupted, check_stop, plugin_zone, stop_acted_on, stop_requested
from igps_cli.strategies.base import Move, Strategy, Tick

if TYPE_CHECKING:
    from collections.abc import Callable

    from igps_cli.control import JointControlLaw

#: where a move's kind says it goes
MOVE_KINDS = ("cartesian", "joint")


def is_plugin(cls: object) -> bool:
    """Whether ``cls`` is a strategy (or controller law) class from outside igps: a plug-in's, or a test's."""
    return isinstance(cls, type) and cls.__module__.partition(".")[0] != "igps_cli"


def plugin_name(name: str, cls: type) -> str:
    """How a plug-in is named in its bugs' reports: the strategy's name and its entry point's value."""
    return f"the plug-in strategy '{name}' ({cls.__module__}:{cls.__qualname__})"


def sigint_may_be_real() -> bool:
    """Whether a ``KeyboardInterrupt`` may be a real Ctrl-C: Python's own SIGINT handler raises them.

    Under igps's handlers (every command that runs something installs them, and a pool worker ignores
    SIGINT) a Ctrl-C never raises one: a ``KeyboardInterrupt`` is then the code's own.
    """
    return signal.getsignal(signal.SIGINT) is signal.default_int_handler


def raise_instead(e: BaseException, what: str, whose: str) -> None:
    """Raise what igps reports for ``e``, raised by plug-in code; return to let the caller re-raise ``e``.

    - ``Interrupted`` (a stop raised inside the plug-in's code) is the stop: it goes on up, acted on.
    - Anything else while a stop is pending: the plug-in swallowed or wrapped the stop; the stop wins.
    - An ``Exception`` is the plug-in's bug as it is (``culprit`` names the plug-in from its frames).
    - A ``KeyboardInterrupt`` where a real Ctrl-C could have raised it goes on up as one.
    - Any other ``BaseException`` becomes a ``PluginAbort`` naming ``whose``.
    """
    if isinstance(e, Interrupted):
        stop_acted_on()
        return
    if stop_requested():
        check_stop()  # raises the pending stop, ``e`` as its context
    if isinstance(e, Exception) or (isinstance(e, KeyboardInterrupt) and sigint_may_be_real()):
        return
    said = first_line(repr(e))
    raise PluginAbort(
        f"{what} raised {said}, which would end igps: plug-in code must fail with an Exception", whose
    ) from e


def raise_for_plugin(e: BaseException, what: str) -> None:
    """``raise_instead`` for code that may have called a plug-in's (validation): whose it is, from its frames.

    Returns (the caller re-raises ``e``) for an ``Exception`` or a ``BaseException`` not raised in a
    plug-in's code.
    """
    if isinstance(e, Exception):
        return
    from igps_cli.strategies import culprit

    whose = culprit(e)
    if whose != "igps":
        raise_instead(e, what, whose)


def call_plugin(fn: Callable[..., Any], what: str, whose: str, *args: Any) -> Any:
    """``fn(*args)`` as plug-in code: stoppable at once, printing to stderr, its BaseExceptions its bugs.

    The flag and ``sys.stdout`` are set inside the ``try``: a signal may raise anywhere, and neither may stay
    changed after the call.
    """
    zone = plugin_zone()
    outer, stdout = zone[0], sys.stdout
    try:
        zone[0] = get_ident()
        sys.stdout = sys.stderr
        if stop_requested():
            check_stop()  # noted in igps's code just before: the plug-in might never come back to a tick
        return fn(*args)
    except BaseException as e:
        raise_instead(e, what, whose)
        raise
    finally:
        sys.stdout = stdout
        zone[0] = outer


def read_only(a: np.ndarray) -> np.ndarray:
    """A view of ``a`` that cannot be written: what a plug-in is handed of igps's own arrays."""
    v = a.view()
    v.flags.writeable = False
    return v


def _read_only_tick(tick: Tick) -> Tick:
    """The tick with read-only views of its arrays (``replace``: a field added to a reading stays)."""
    enc = tick.encoder
    return replace(
        tick,
        encoder=replace(enc, q=read_only(enc.q), dq=read_only(enc.dq)),
        poses=tuple(replace(p, T_base=read_only(p.T_base)) for p in tick.poses),
        estimate=None if tick.estimate is None else read_only(tick.estimate),
    )


def _is_pose(T: object) -> bool:
    return isinstance(T, np.ndarray) and T.shape == (4, 4) and bool(np.isfinite(T).all())


def _is_joints(q: object) -> bool:
    return isinstance(q, np.ndarray) and q.shape == (N_JOINTS,) and bool(np.isfinite(q).all())


@dataclass
class PluginStrategy:
    """A plug-in's strategy behind the hooks the runner calls (``call_plugin`` around each).

    ``name`` is the strategy's scenario name, ``whose`` how its bugs name it (``plugin_name``).
    """

    strategy: Strategy
    name: str
    whose: str
    #: its entry point's value, ``module:Class``
    entry: str

    def __post_init__(self) -> None:
        self._tick: Tick | None = None
        self._frozen: Tick | None = None
        self.uses_estimate = bool(self._get("uses_estimate"))

    @classmethod
    def build(cls, factory: type[Strategy], name: str, ctx: Any, options: Any) -> PluginStrategy:
        """Construct the plug-in's strategy (its ``__init__`` is plug-in code too)."""
        whose, entry = plugin_name(name, factory), f"{factory.__module__}:{factory.__qualname__}"
        strategy = call_plugin(factory, f"{factory.__qualname__}()", whose, ctx, options)
        if not isinstance(strategy, Strategy):
            kind = type(strategy).__name__
            raise SimulationError(f"strategy {name} ({entry}): constructing it gave a {kind}, not a Strategy")
        return cls(strategy, name, whose, entry)

    def _get(self, attribute: str) -> Any:
        return call_plugin(getattr, f"its {attribute}", self.whose, self.strategy, attribute)

    def _bad(self, what: str) -> SimulationError:
        """A return value igps cannot use, said with the plug-in's name (as the runner's set-point checks)."""
        return SimulationError(f"strategy {self.name} ({self.entry}) {what}")

    def _frozen_tick(self, tick: Tick) -> Tick:
        if tick is not self._tick:  # once a tick: observe, setpoint and feedback share it
            self._tick, self._frozen = tick, _read_only_tick(tick)
        return self._frozen  # type: ignore[return-value]

    # ------------------------------------------------------------------------ the hooks the runner calls
    @property
    def settle_s(self) -> float:
        """The strategy's hold after each move, s."""
        value = self._get("settle_s")
        if isinstance(value, bool) or not isinstance(value, int | float) or not 0.0 <= value < float("inf"):
            raise self._bad(f"has a settle_s of {value!r}, not a duration in seconds")
        return float(value)

    def moves(self, q_start: np.ndarray, poses: list[np.ndarray]) -> list[Move]:
        """Its motions, from copies of igps's start and targets (they are the score's reference path)."""
        out = call_plugin(
            self.strategy.moves, "moves()", self.whose, q_start.copy(), [T.copy() for T in poses]
        )
        if not isinstance(out, list | tuple):
            raise self._bad(f"returned {type(out).__name__} from moves(), not a list of Move")
        return [self._check_move(m, "moves()") for m in out]

    def goal(self, move: Move) -> Move:
        """The move it plans instead of ``move``, checked."""
        return self._check_move(call_plugin(self.strategy.goal, "goal()", self.whose, move), "goal()")

    def _check_move(self, move: object, hook: str) -> Move:
        """A move the planner can take: poses finite 4x4 transforms, joint goals six finite angles."""
        if not isinstance(move, Move):
            raise self._bad(f"returned {type(move).__name__} from {hook}, not a Move")
        where = f"from {hook} for move {move.index}"
        if move.kind not in MOVE_KINDS:
            kinds = ", ".join(MOVE_KINDS)
            raise self._bad(f"returned a move of kind {move.kind!r} {where} (choose from {kinds})")
        poses = move.poses if isinstance(move.poses, list | tuple) else None
        if poses is None or not all(_is_pose(T) for T in poses):
            raise self._bad(f"returned a move {where} whose poses are not finite 4x4 transforms (NaN?)")
        if move.q_goal is not None and not _is_joints(move.q_goal):
            raise self._bad(f"returned a move {where} whose q_goal is not {N_JOINTS} finite joint angles")
        if not poses and (move.kind == "cartesian" or move.q_goal is None):
            raise self._bad(f"returned a move {where} with nowhere to go (no poses, no q_goal)")
        if move.target is not None and not _is_pose(move.target):
            raise self._bad(f"returned a move {where} whose target is not a finite 4x4 transform")
        ref = move.reference
        if ref is not None and not (
            isinstance(ref, tuple) and len(ref) == 2 and _is_pose(ref[0]) and ref[1] in ("world", "tool")
        ):
            raise self._bad(f"returned a move {where} whose reference is not (finite 4x4, 'world' or 'tool')")
        return move

    def observe(self, tick: Tick) -> None:
        """Its look at this tick's readings."""
        call_plugin(self.strategy.observe, "observe()", self.whose, self._frozen_tick(tick))

    def setpoint(self, tick: Tick, q_d: np.ndarray, qd_d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Its set-point (the runner checks its shape and finiteness, as for every strategy)."""
        q, qd = read_only(q_d), read_only(qd_d)
        out = call_plugin(self.strategy.setpoint, "setpoint()", self.whose, self._frozen_tick(tick), q, qd)
        if not (isinstance(out, tuple | list) and len(out) == 2):
            raise self._bad(f"returned {type(out).__name__} from setpoint(), not (q, qd)")
        return out[0], out[1]

    def feedback(self, tick: Tick) -> np.ndarray:
        """Its feedback signal (checked by the runner)."""
        return call_plugin(self.strategy.feedback, "feedback()", self.whose, self._frozen_tick(tick))

    def after_move(self, move: Move, k: int) -> None:
        """Its look at a finished move."""
        call_plugin(self.strategy.after_move, "after_move()", self.whose, move, k)

    def counts(self) -> dict[str, int]:
        """Its counters for summary.json: whole numbers by name."""
        out = call_plugin(self.strategy.counts, "counts()", self.whose)
        if not isinstance(out, dict):
            raise self._bad(f"returned {type(out).__name__} from counts(), not a dict of counts")
        for key, value in out.items():
            if not isinstance(key, str) or isinstance(value, bool) or not isinstance(value, int):
                raise self._bad(f"returned {key!r}: {value!r} from counts(), not a name and a whole number")
        return out

    def control_law(self) -> JointControlLaw | None:
        """Its controller law, or None; a plug-in's own law is called as plug-in code too."""
        law = call_plugin(self.strategy.control_law, "control_law()", self.whose)
        if law is None or not is_plugin(type(law)):
            return law
        if not all(callable(getattr(law, m, None)) for m in ("motor_setpoint", "reset")):
            kind = type(law).__name__
            raise self._bad(f"returned a {kind} from control_law(), with no motor_setpoint() and reset()")
        return PluginLaw(law, self)


@dataclass
class PluginLaw:
    """A plug-in strategy's controller law, called as plug-in code."""

    law: Any
    owner: PluginStrategy

    def reset(self) -> None:
        """Its power-up."""
        call_plugin(self.law.reset, "its control law's reset()", self.owner.whose)

    def motor_setpoint(self, q_cmd: np.ndarray, q_fb: np.ndarray, q_enc: np.ndarray) -> np.ndarray:
        """Its motor set-point, six finite angles."""
        theta = call_plugin(
            self.law.motor_setpoint,
            "its control law's motor_setpoint()",
            self.owner.whose,
            read_only(q_cmd),
            read_only(q_fb),
            read_only(q_enc),
        )
        if not _is_joints(theta):
            raise self.owner._bad("returned a motor set-point that is not 6 finite joint angles")
        return theta


def exit_past_stray_threads(code: int | str | None) -> None:
    """End the process now with ``code`` if a thread a plug-in started would keep it alive; else return.

    Python waits for every non-daemon thread before a process exits: a plug-in's thread left running kept
    ``igps run`` (its result already printed) and a pool worker (and with it the whole sweep) from ever
    ending. igps starts only daemon threads, so one that is not is said by name on stderr and not waited
    for. ``code`` is ``SystemExit``'s: None is 0, text is printed and is 1.
    """
    import os
    import threading

    stray = [
        t for t in threading.enumerate() if t is not threading.main_thread() and not t.daemon and t.is_alive()
    ]
    if not stray:
        return
    if isinstance(code, str):
        sys.stderr.write(f"{code}\n")
    status = code if isinstance(code, int) else (0 if code is None else 1)
    names = ", ".join(repr(t.name) for t in stray)
    sys.stderr.write(f"warning: not waiting for the thread(s) {names}, still running (a plug-in's?)\n")
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(OSError, ValueError):
            stream.flush()
    os._exit(status)
