"""Feedback in the joint control loop (thesis 3.3): the controller closes its loop on the fused estimate."""

from __future__ import annotations

from typing import TYPE_CHECKING

from igps_cli.strategies.base import Strategy, Tick

if TYPE_CHECKING:
    import numpy as np


class JointLoop(Strategy):
    """The controller's feedback is the fused estimate of the arm's joint angles."""

    uses_estimate = True

    def feedback(self, tick: Tick) -> np.ndarray:
        """The fused joint angles; what it adds to the encoders' feedback is logged as its correction."""
        self.corrections += 1
        self.ctx.log.joints("/strategy/correction", self.ctx.stamp_ns(tick.k), tick.estimate - tick.encoder.q)
        return tick.estimate
