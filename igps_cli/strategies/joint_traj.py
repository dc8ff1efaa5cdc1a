"""Correction in the joint trajectory (thesis 3.2), in the converging form of docs/DESIGN.md.

``c <- c + k * (measured offset)`` at the set-point rate, ``q_cmd = q_d + c``. Thesis Eq. 3.4-3.5 as printed
uses the measured error directly as the next correction, which alternates between -e and 0 for ever on a
constant error e; accumulating it with 0 < k <= 1 converges (k = 1 cancels a constant error in one step).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Literal

from pydantic import Field

from igps_cli.schema import InputModel
from igps_cli.strategies.base import Strategy, Tick

if TYPE_CHECKING:
    import numpy as np


class JointTrajOptions(InputModel):
    """Correction in the joint trajectory (thesis 3.2, Eq. 3.4-3.5).

    ``form: accumulate`` (default) is the converging form ``c <- c + gain * err``. ``form: as_printed`` is
    thesis Eq. 3.4-3.5 as printed, ``c = err``: with ``reference: desired_minus_measured`` it alternates
    between -e and 0 on a constant error e (it never converges); with ``sensor_offset`` it equals the
    accumulating form at gain 1, because that reference does not contain the correction itself.
    """

    #: 0.1 Hz (one set-point per 10 s) to 1 kHz (above any controller's rate: UR's is 125 or 500 Hz)
    setpoint_hz: float = Field(default=10.0, ge=0.1, le=1000.0)
    #: k of the accumulating form, c <- c + k err (1 cancels a constant error in one step)
    gain: float = Field(default=1.0, gt=0.0, le=1.0)
    #: the error measured: fused arm angles - encoder angles (what the encoders cannot see), or thesis Eq.
    #: 3.4's desired - measured
    reference: Literal["sensor_offset", "desired_minus_measured"] = "sensor_offset"
    #: accumulate (converges) or as_printed (thesis Eq. 3.4-3.5 as printed: c = err)
    form: Literal["accumulate", "as_printed"] = "accumulate"
    #: a correction takes effect this long after it is computed (the robot driver's and the trajectory
    #: interface's delay); 0 applies it at the set-point it was computed for
    delay_s: float = Field(default=0.0, ge=0.0, le=10.0)


def accumulate_correction(c: np.ndarray, err: np.ndarray, gain: float) -> np.ndarray:
    """c_i+1 = c_i + k err_i: the converging form of thesis Eq. 3.4-3.5 (k = 1 cancels a constant error)."""
    return c + gain * err


class JointTraj(Strategy):
    """Corrects the set-points by the accumulated joint error, updated at ``setpoint_hz``."""

    Options = JointTrajOptions
    uses_estimate = True

    def __init__(self, ctx, options: JointTrajOptions | None = None) -> None:
        import numpy as np  # lazily: config imports strategies for their options; validating needs none

        super().__init__(ctx, options or JointTrajOptions())
        self.every = max(1, round(1.0 / (self.options.setpoint_hz * ctx.dt_s)))
        self.delay_ticks = round(self.options.delay_s * ctx.physics_hz)
        self.c = np.zeros(6)  # the correction computed last
        self.applied = np.zeros(6)  # the correction in effect now
        self._pending: list[tuple[int, np.ndarray]] = []  # (tick it takes effect, correction)

    def counts(self) -> dict[str, int]:
        """``corrections`` computed, and of them ``corrections_pending_at_end``: still inside ``delay_s``.

        Only the ones that took effect are logged on ``/strategy/correction``: computed = logged + pending.
        """
        return super().counts() | {"corrections_pending_at_end": len(self._pending)}

    def setpoint(self, tick: Tick, q_d: np.ndarray, qd_d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Correct the set-point by the joint error, updated at the set-point rate, after the delay."""
        if tick.index % self.every == 0:
            opts = self.options
            if opts.reference == "sensor_offset":
                # What the encoders cannot see: (fused arm angles) - (encoder angles) at the same instant.
                raw = -(tick.estimate - tick.encoder.q)
            else:
                # Thesis Eq. 3.4: q_d - q_a (includes the controller's tracking lag and the correction).
                raw = q_d - tick.estimate
            if opts.form == "as_printed":
                self.c = raw
            else:
                err = raw - self.c if opts.reference == "sensor_offset" else raw
                self.c = accumulate_correction(self.c, err, opts.gain)
            self.corrections += 1
            self._pending.append((tick.k + self.delay_ticks, self.c))
        while self._pending and self._pending[0][0] <= tick.k:
            self.applied = self._pending.pop(0)[1]
            self.ctx.log.joints("/strategy/correction", self.ctx.stamp_ns(tick.k), self.applied)
        return q_d + self.applied, qd_d
