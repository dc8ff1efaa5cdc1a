"""Correction before motion planning (thesis 3.1): the next target corrected by the last measured error.

The correction takes the form that cancels the error: ``T_cmd,i+1 = E_i^-1 T_d,i+1`` (world frame, default).

Thesis Eq. 3.3 as printed multiplies by the error instead of its inverse and doubles a constant error
(docs/DESIGN.md). Whether E composes on the left (world frame) or the right (tool frame) matters when the
orientation changes between targets: ``error_frame``.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import TYPE_CHECKING, Annotated, Literal

from pydantic import Field, model_validator

from igps_cli.schema import InputModel
from igps_cli.strategies.base import Move, Strategy, StrategyContext, Tick, build_moves

if TYPE_CHECKING:
    import numpy as np

#: readings kept for averaging at a target: 10 s at 40 Hz, far more than any averaging window
_KEPT_READINGS = 400


class PrePlanOptions(InputModel):
    """Correction before motion planning (thesis 3.1, Eq. 3.2-3.3 in the form that cancels the error)."""

    #: time at rest at each target before the iGPS is averaged (the window is the end of it)
    settle_s: Annotated[float, Field(ge=0.0, le=30.0)] = 0.5
    #: the iGPS readings averaged at each target, s (the end of settle_s)
    average_window_s: Annotated[float, Field(gt=0.0, le=30.0)] = 0.25
    #: compose the measured pose error in the world frame (left) or the tool frame (right)
    error_frame: Literal["world", "tool"] = "world"
    #: a Cartesian path is executed as targets this far apart (the thesis moved through poses on a line);
    #: at least 1 mm (below it the targets, each with its settle, only multiply the run's length)
    target_spacing_m: Annotated[float, Field(ge=1e-3, le=10.0)] = 0.05
    #: how the arm moves from target to target on a Cartesian path: on the straight line, or as a joint
    #: move to each pose (MoveIt's PoseMoveInterface, which the thesis used, section 4.1 and 5.3)
    between_targets: Literal["cartesian", "joint"] = "cartesian"

    @model_validator(mode="after")
    def _window_fits(self) -> PrePlanOptions:
        if self.average_window_s > self.settle_s:
            raise ValueError("average_window_s must not be longer than settle_s")
        return self


def pose_error(T_a: np.ndarray, T_cmd: np.ndarray, frame: str = "world") -> np.ndarray:
    """E with T_a = E T_cmd (world frame) or T_a = T_cmd E (tool frame): thesis Eq. 3.2 made explicit."""
    import numpy as np  # lazily, as in every function here: config imports this file for its options

    return T_a @ np.linalg.inv(T_cmd) if frame == "world" else np.linalg.inv(T_cmd) @ T_a


def corrected_target(E: np.ndarray, T_d: np.ndarray, frame: str = "world") -> np.ndarray:
    """The command that lands on T_d under the error E: E^-1 T_d (world) or T_d E^-1 (tool).

    Thesis Eq. 3.3 as printed, T_d E, multiplies by the error instead of its inverse and doubles a
    constant error; this is the form that cancels it (docs/DESIGN.md).
    """
    import numpy as np

    Einv = np.linalg.inv(E)
    return Einv @ T_d if frame == "world" else T_d @ Einv


def split_lines(T0: np.ndarray, poses: list[np.ndarray], spacing_m: float) -> list[np.ndarray]:
    """Target poses at most ``spacing_m`` apart on the straight lines T0 -> poses[0] -> poses[1] ..."""
    from igps_cli.trajectory import interpolate_poses

    out: list[np.ndarray] = []
    prev = T0
    for T in poses:
        out.extend(interpolate_poses(prev, T, spacing_m, rot_step_rad=math.radians(5.0)))
        prev = T
    return out


class PrePlan(Strategy):
    """Moves target by target; at each, averages the iGPS and corrects the next target by the error."""

    Options = PrePlanOptions

    def __init__(self, ctx: StrategyContext, options: PrePlanOptions | None = None) -> None:
        import numpy as np

        super().__init__(ctx, options or PrePlanOptions())
        self.E = np.eye(4)
        self.T_cmd: np.ndarray | None = None
        self.settle_s = max(self.settle_s, self.options.settle_s)
        self._recent: list[tuple[int, np.ndarray]] = []  # (stamp tick, base-frame pose)

    def moves(self, q_start: np.ndarray, poses: list[np.ndarray]) -> list[Move]:
        """One move per target pose, so there is a settled pose to measure before each next one.

        A Cartesian path becomes targets ``target_spacing_m`` apart along its lines.
        """
        from igps_cli.kinematics import fk

        if self.ctx.trajectory.mode == "waypoints":
            poses = split_lines(fk(self.ctx.chain, q_start), poses, self.options.target_spacing_m)
            if self.options.between_targets == "joint":
                return [Move("joint", i, poses=[T], target=T) for i, T in enumerate(poses)]
        return build_moves(self.ctx.trajectory, self.ctx.chain, poses, split=True)

    def goal(self, move: Move) -> Move:
        """Correct the target pose by the error measured at the previous target."""
        if move.target is None:
            return move
        frame = self.options.error_frame
        self.T_cmd = corrected_target(self.E, move.target, frame)
        # Until the first measurement the correction is the identity: a joint target stays as given.
        q_goal = move.q_goal if self.corrections == 0 else None
        return replace(move, poses=[self.T_cmd], q_goal=q_goal, reference=(self.E, frame))

    def observe(self, tick: Tick) -> None:
        """Keep the recent readings for averaging at the next target."""
        self._recent.extend((r.stamp_tick, r.T_base) for r in tick.poses)
        del self._recent[:-_KEPT_READINGS]

    def average(self, k: int) -> np.ndarray | None:
        """Mean pose over the averaging window ending at tick k: mean position, projected mean rotation."""
        import numpy as np

        from igps_cli.kinematics import orthonormalize

        since = k - round(self.options.average_window_s * self.ctx.physics_hz)
        Ts = [T for taken, T in self._recent if taken >= since]
        if not Ts:
            return None
        T = np.eye(4)
        T[:3, 3] = np.mean([t[:3, 3] for t in Ts], axis=0)
        T[:3, :3] = orthonormalize(np.mean([t[:3, :3] for t in Ts], axis=0))
        return T

    def after_move(self, move: Move, k: int) -> None:
        """Measure the settled pose with the iGPS (averaged) and form the error E_i = T_a T_cmd^-1."""
        if self.T_cmd is None:
            return
        T_a = self.average(k)
        if T_a is None:
            return  # no line of sight during the window: keep the last correction
        # The robot lands at E T_cmd (world frame) or T_cmd E (tool frame); measured against the corrected
        # command, E is the whole error, so the next command is E^-1 T_d (not T_d E, Eq. 3.3 as printed).
        self.E = pose_error(T_a, self.T_cmd, self.options.error_frame)
        self.corrections += 1
        self.ctx.log.pose("/strategy/correction", self.ctx.stamp_ns(k), self.E)
