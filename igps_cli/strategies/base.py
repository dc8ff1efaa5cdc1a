"""The strategy interface and the baseline ``none``: encoder feedback, no correction.

A strategy hooks in exactly where the thesis puts its correction structure (chapter 3): the target before
planning (``goal``), the trajectory set-point (``setpoint``) or the controller's feedback (``feedback``).
It is built from a :class:`StrategyContext` (what a real controller knows: the nominal model, the clock,
the user's trajectory request, a log sink) and is handed a :class:`Tick` every control period (this tick's
readings and the fused estimate). It never sees the world or any true state. A subclass that overrides
nothing behaves exactly like ``none``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from threading import get_ident
from typing import TYPE_CHECKING, ClassVar

from igps_cli.signals import check_stop, plugin_zone, stop_requested

if TYPE_CHECKING:
    import numpy as np

    from igps_cli.config import TrajectoryConfig
    from igps_cli.control import JointControlLaw
    from igps_cli.kinematics import Chain, IkSolver
    from igps_cli.schema import InputModel
    from igps_cli.sensors import ArrivedPose, EncoderReading


@dataclass(frozen=True)
class Move:
    """One planned motion: a Cartesian path through ``poses`` or a joint move to ``q_goal``/``poses[-1]``."""

    kind: str  # "cartesian" | "joint"
    index: int
    poses: list[np.ndarray] = field(default_factory=list)
    q_goal: np.ndarray | None = None
    target: np.ndarray | None = None  # the user's target pose (for the target error), 4x4
    #: maps the commanded tool path back onto the user's path (pre_plan's correction E and its frame)
    reference: tuple[np.ndarray, str] | None = None


class LogSink:
    """What a strategy may write to the run's log: joint vectors and base-frame poses, at a tick's time."""

    CORRECTION = "/strategy/correction"

    def __init__(self, recorder) -> None:
        self._rec = recorder
        #: the thread that runs the simulation: the log is written from its hooks, never from another thread
        self._thread = get_ident()
        #: when the first correction that changes anything was logged (the scored window must include it)
        self.first_correction_ns: int | None = None

    def joints(self, topic: str, stamp_ns: int, q: np.ndarray) -> None:
        """A joint vector (rad) as sensor_msgs/JointState, stamped and log-timed ``stamp_ns``."""
        from igps_cli.kinematics import JOINT_NAMES

        if topic == self.CORRECTION and self.first_correction_ns is None and any(q != 0.0):
            self.first_correction_ns = stamp_ns
        self._write(self._rec.joint_state, topic, stamp_ns, stamp_ns, JOINT_NAMES, q)

    def pose(self, topic: str, stamp_ns: int, T: np.ndarray) -> None:
        """A 4x4 pose in the base frame as geometry_msgs/PoseStamped."""
        from igps_cli.kinematics import quat_from_matrix
        from igps_cli.tf_tree import BASE_FRAME

        moved = T[:3, 3].any() or (T[:3, :3] != [[1, 0, 0], [0, 1, 0], [0, 0, 1]]).any()
        if topic == self.CORRECTION and self.first_correction_ns is None and moved:
            self.first_correction_ns = stamp_ns
        self._write(
            self._rec.pose, topic, stamp_ns, stamp_ns, BASE_FRAME, T[:3, 3], quat_from_matrix(T[:3, :3])
        )

    def _write(self, record, *args) -> None:
        """Write a log record as igps's own code, even when a plug-in's hook called the sink.

        A stop signal raises at once in a plug-in's code (``signals.request_stop``), and a record cut in
        half could leave the log's open chunk unreadable: while it is written a stop waits, as in igps's
        code, and is acted on as soon as the plug-in's code resumes. The recorder is not thread-safe: a
        record from a thread of the strategy's own, written beside the simulation's, could break the log.
        """
        if get_ident() != self._thread:
            raise RuntimeError(
                "a strategy's log sink was called from a thread of its own: log from its hooks, which the "
                "simulation's thread calls (the log is written by that thread alone)"
            )
        zone = plugin_zone()
        outer = zone[0]
        try:
            zone[0] = 0
            record(*args)
        finally:
            zone[0] = outer
        if outer and stop_requested():
            check_stop()


@dataclass(frozen=True)
class StrategyContext:
    """What a strategy knows for the whole run: nothing of the true robot or the true sensor frame.

    Attributes:
        trajectory: the user's request (mode, targets, settle times).
        chain: the nominal kinematic model (FK, Jacobians).
        ik: IK on the nominal model.
        physics_hz: the one clock's rate; ticks are integers, t = k / physics_hz.
        dt_s: the control period, s.
        log: where the strategy logs what it adds (``/strategy/correction``).
    """

    trajectory: TrajectoryConfig
    chain: Chain
    ik: IkSolver
    physics_hz: int
    dt_s: float
    log: LogSink

    def stamp_ns(self, tick: int) -> int:
        """The log time of a physics tick (integer ns)."""
        return tick * 1_000_000_000 // self.physics_hz


@dataclass(frozen=True)
class Tick:
    """One control period as the controller sees it.

    Attributes:
        k: physics tick now.
        index: control tick now (k // ticks per control period).
        encoder: the newest encoder reading that has arrived.
        poses: external-sensor readings that arrived since the last control tick (base frame, calibrated).
        estimate: the fused joint angles (rad), or None when the strategy reads no filter.
    """

    k: int
    index: int
    encoder: EncoderReading
    poses: tuple[ArrivedPose, ...]
    estimate: np.ndarray | None


def build_moves(traj: TrajectoryConfig, chain: Chain, poses: list[np.ndarray], split: bool) -> list[Move]:
    """The scenario's motions: one Cartesian path (or one per waypoint when ``split``), or joint moves."""
    import numpy as np

    from igps_cli.kinematics import fk

    if traj.mode == "joints":
        return [
            Move("joint", i, q_goal=np.array(q, dtype=float), target=fk(chain, np.array(q, dtype=float)))
            for i, q in enumerate(traj.joints)
        ]
    if traj.mode == "poses":
        return [Move("joint", i, poses=[T], target=T) for i, T in enumerate(poses)]
    if split:
        return [Move("cartesian", i, poses=[T], target=T) for i, T in enumerate(poses)]
    return [Move("cartesian", 0, poses=poses, target=poses[-1])]


class Strategy:
    """Identity hooks: encoder feedback, no correction (the baseline ``none``)."""

    #: the strategy's own options, validated from the scenario's section of the strategy's name
    Options: ClassVar[type[InputModel] | None] = None
    #: whether the runner runs the estimation stage for it (Tick.estimate is None otherwise)
    uses_estimate: ClassVar[bool] = False

    def __init__(self, ctx: StrategyContext, options: InputModel | None = None) -> None:
        self.ctx = ctx
        self.options = options
        self.corrections = 0
        #: time held at rest after each move (part of the motion for the path error)
        self.settle_s = ctx.trajectory.settle_s

    def moves(self, q_start: np.ndarray, poses: list[np.ndarray]) -> list[Move]:
        """The motions to execute from ``q_start``."""
        return build_moves(self.ctx.trajectory, self.ctx.chain, poses, split=False)

    def goal(self, move: Move) -> Move:
        """Hook before planning a move (pre_plan corrects the target here)."""
        return move

    def observe(self, tick: Tick) -> None:
        """Called first every control tick, with this tick's readings (pre_plan keeps them here)."""

    def setpoint(self, tick: Tick, q_d: np.ndarray, qd_d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Hook on the trajectory set-point given to the controller (joint_traj corrects it here)."""
        return q_d, qd_d

    def feedback(self, tick: Tick) -> np.ndarray:
        """Hook on the controller's feedback signal, joint angles (joint_loop gives the fused estimate)."""
        return tick.encoder.q

    def after_move(self, move: Move, k: int) -> None:
        """Hook after a move has settled, at physics tick ``k``."""

    def counts(self) -> dict[str, int]:
        """The strategy's counters for summary.json's ``sensors``: ``corrections`` it computed.

        A strategy whose corrections take effect later (joint_traj's ``delay_s``) adds how many had not yet
        when the run ended, so the count can be matched with ``/strategy/correction``'s messages.
        """
        return {"corrections": self.corrections}

    def control_law(self) -> JointControlLaw | None:
        """The joint controller's law this structure brings, or None for the ``controller:`` section's.

        Called once at set-up; only ``joint_loop`` brings one (its structure is the controller).
        """
        return None
