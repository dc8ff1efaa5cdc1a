"""Joint-controller laws: what the 125 Hz controller hands the drives as their motor set-point.

Every control period the runner gives a law the (possibly corrected) set-point ``q_cmd``, the feedback
signal the strategy chose ``q_fb`` and the encoder angles ``q_enc``; the law returns the motor set-point
``theta_set`` the drives' motor-side servo tracks at the physics rate (with the set-point's velocity and a
computed-torque feed-forward of the nominal model, which stay in the runner).

- :class:`IntegralAction`: the controller of every strategy but ``joint_loop``: integral (and optional
  proportional) action on ``q_cmd - q_fb``. It removes what the drives' PD leaves (a payload's gravity
  torque the nominal model does not know) when the feedback is the encoders.
- :class:`OffsetFeedForwardPI`: ``joint_loop``'s controller (the design note is in its docstring and
  docs/joint-loop.md).
"""

from __future__ import annotations

from typing import Protocol

import numpy as np


def clip_symmetric(x: np.ndarray, limit: float) -> np.ndarray:
    """``np.clip(x, -limit, limit)`` for ``limit > 0``, without np.clip's 2-3 us of wrapper a call.

    Bit for bit the same: both return x or a bound unchanged (they differ only on the sign of a zero
    bound, and no bound here is zero).
    """
    return np.minimum(np.maximum(x, -limit), limit)


class JointControlLaw(Protocol):
    """A joint controller's law: feedback in, motor set-point out, once per control period."""

    def motor_setpoint(self, q_cmd: np.ndarray, q_fb: np.ndarray, q_enc: np.ndarray) -> np.ndarray:
        """Motor set-point (rad) for the drives from the set-point, the feedback and the encoders."""
        ...

    def reset(self) -> None:
        """Forget the integral state (power-up)."""
        ...


class IntegralAction:
    """``theta = q_cmd + Kp e + (1 / Ti) sum(e dt)``, ``e = q_cmd - q_fb``, the integral clipped at 0.05 rad.

    The controller of every strategy but ``joint_loop`` (``controller.integral_time_s``/``feedback_gain``),
    operation for operation, so their numbers stay byte-identical.
    """

    #: the integral's clip, rad: far above any offset of the modelled robot (1-3 mrad), so it only stops a
    #: runaway
    LIMIT_RAD = 0.05

    def __init__(self, integral_time_s: float | None, feedback_gain: float, dt_s: float) -> None:
        self.integral_time_s = integral_time_s
        self.feedback_gain = feedback_gain
        self.dt_s = dt_s
        self.integ = np.zeros(6)

    def reset(self) -> None:
        """Forget the integral (power-up)."""
        self.integ = np.zeros(6)

    def motor_setpoint(self, q_cmd: np.ndarray, q_fb: np.ndarray, q_enc: np.ndarray) -> np.ndarray:
        """The motor set-point; the encoders are read only through ``q_fb`` (they are its feedback)."""
        e = q_cmd - q_fb
        if self.integral_time_s is not None:
            self.integ = clip_symmetric(self.integ + e * (self.dt_s / self.integral_time_s), self.LIMIT_RAD)
        return q_cmd + self.feedback_gain * e + self.integ


class OffsetFeedForwardPI:
    """Feed-forward of the estimated offset plus PI on the estimate, with anti-windup (``joint_loop``).

    ``b = q_fb - q_enc`` is the filter's offset estimate (what the encoders cannot see: spring deflection,
    sag, kinematic errors mapped to joint angles); ``e = q_cmd - q_fb``;
    ``theta = q_cmd - b + Kp e + (1 / Ti) sum(e dt)``.

    Why this structure (numbers for the thesis's set-up at the start of its line, from
    ``tests/loop_model.py``: the coupled flexible arm, its drives, the filter's offset path, the latency;
    docs/joint-loop.md):

    - The offset is a disturbance the filter already estimates. Subtracting it from the motor set-point
      cancels it at once, instead of integrating toward it: a pure integrator on the estimate sits in
      series with the filter's own offset time constant (0.45 s at q_bias 1e-9) and adds its lag to it.
      The feed-forward is no loop at low frequency: the motor angle does not change the static
      deflection (gravity sets it).
    - It closes a loop only through the flexible modes: a motor move deflects the springs transiently,
      the iGPS sees it 48 ms later (latency, IK, dynamic lag, half a 40 Hz period) and the filter passes
      it with its offset lag (86 ms at q_bias 3e-8). At the arm's coupled mode (about 5 Hz: shoulder,
      elbow and wrist together; each joint alone rings at 14-28 Hz with damping ratio 0.12-0.17) that
      path's loop gain is 0.20, so it costs 6 degrees of phase margin (42 -> 36). A faster filter costs
      more (time constant 20 ms: gain 0.49, margin 22 degrees). The latency hardly moves the margin
      (36-40 degrees from 48 to 300 ms): it costs accuracy, not stability -- the correction follows a
      changing offset latency + filter lag late, 0.13 s, against joint_traj's 0.14 s driver delay plus
      half its 10 Hz period plus the same filter lag.
    - No active damping or notch: the encoders see the modes only on the motor side (the drives' PD
      damps those), and through the iGPS a 5 Hz mode arrives 86 degrees late from the latency alone,
      plus 70 degrees of filter lag: a damping term on it would push where it should brake.
    - The PI on ``e`` removes what the drives leave on the motor side (the payload's gravity torque the
      nominal feed-forward lacks) and the estimate's residual. At Ti 0.3 s its crossover is 0.54 Hz, a
      decade below the 5 Hz mode; Ti 0.1 s leaves 11 degrees, 0.05 s is unstable (in the simulation as
      well: 5 Hz, elbow and wrist foremost). The integral is held at its limit, never beyond it, so an
      iGPS outage or a saturated drive cannot wind it up.
    - It needs a filter whose motor-side angle follows the encoders (``kf.q`` well above ``r_encoder``):
      with ``q`` 1e-10 against ``r_encoder`` 1e-9 that angle lags them, the lag is fed forward as if it
      were an offset, and the loop through the drives goes unstable (docs/commands/tune-kf.md's table).
    - Optionally the fed-forward offset is slew-rate limited (``offset_rate_limit_rad_s``); what it has
      still to apply is then kept out of the integral, or the integral would take it up as well and
      overshoot once the feed-forward has caught up.
    """

    def __init__(
        self,
        integral_time_s: float | None,
        proportional_gain: float,
        offset_gain: float,
        integral_limit_rad: float,
        dt_s: float,
        offset_rate_limit_rad_s: float | None = None,
    ) -> None:
        self.offset_rate_limit_rad_s = offset_rate_limit_rad_s
        self.fed = np.zeros(6)
        self.integral_time_s = integral_time_s
        self.proportional_gain = proportional_gain
        self.offset_gain = offset_gain
        self.integral_limit_rad = integral_limit_rad
        self.dt_s = dt_s
        self.integ = np.zeros(6)

    def reset(self) -> None:
        """Forget the integral (power-up)."""
        self.integ = np.zeros(6)
        self.fed = np.zeros(6)

    def motor_setpoint(self, q_cmd: np.ndarray, q_fb: np.ndarray, q_enc: np.ndarray) -> np.ndarray:
        """The motor set-point: ``q_cmd`` less the estimated offset ``q_fb - q_enc``, plus the PI."""
        want = self.offset_gain * (q_fb - q_enc)
        if self.offset_rate_limit_rad_s is None:
            self.fed = want
        else:
            step = self.offset_rate_limit_rad_s * self.dt_s
            self.fed = self.fed + clip_symmetric(want - self.fed, step)
        e = q_cmd - q_fb
        if self.integral_time_s is not None:
            # What the feed-forward has still to apply is not an error for the integral to take up.
            # Anti-windup: the integral is held at its limit, never beyond, so it leaves it at once when
            # the error turns.
            lim = self.integral_limit_rad
            self.integ = clip_symmetric(
                self.integ + (e + (want - self.fed)) * (self.dt_s / self.integral_time_s), lim
            )
        return q_cmd - self.fed + self.proportional_gain * e + self.integ
