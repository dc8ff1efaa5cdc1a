"""Feedback in the joint control loop (thesis 3.3): the controller closes its loop on the fused estimate.

The structure owns its controller law (``igps_cli.control``): the thesis's third structure *is* a joint
controller that reads the estimate, so its law and gains live in this strategy's section.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Annotated, Any, Literal

from pydantic import Field, field_validator

from igps_cli.schema import InputModel
from igps_cli.strategies.base import Strategy, Tick

if TYPE_CHECKING:
    import numpy as np

    from igps_cli.control import JointControlLaw


class JointLoopOptions(InputModel):
    """The joint-loop controller and, optionally, this structure's own Kalman-filter tuning.

    ``law: offset_pi`` (default) subtracts the filter's offset estimate from the motor set-point and adds
    PI action on the estimate with anti-windup (``igps_cli.control.OffsetFeedForwardPI``). ``law:
    integral`` is the other strategies' controller: the ``controller:`` section's integral action, fed
    with the estimate instead of the encoders.

    ``kf`` overrides keys of the scenario's ``kf:`` section for this strategy only (the comparison is
    structure against structure, each at its own tuning); unset keys keep the scenario's.
    """

    #: offset_pi: the offset fed forward plus PI on the estimate; integral: the controller section's integral
    law: Literal["offset_pi", "integral"] = "offset_pi"
    #: 1 / (integral gain) of the PI on q_cmd - estimate, s; null: no integral action
    integral_time_s: Annotated[float, Field(ge=1e-3, le=1e4)] | None = 0.3  # as controller.integral_time_s
    #: proportional gain on q_cmd - estimate, rad/rad
    proportional_gain: float = Field(default=0.0, ge=0.0, le=2.0, allow_inf_nan=False)
    #: how much of the estimated offset is fed forward (1 cancels it), rad/rad
    offset_gain: float = Field(default=1.0, ge=0.0, le=1.5, allow_inf_nan=False)
    #: the integral stops at this size, rad (anti-windup): above the modelled robot's 1-3 mrad offsets
    #: and what the drives leave, far below a joint's range
    integral_limit_rad: Annotated[float, Field(gt=0.0, le=1.0)] = 0.02  # 1 rad is no fine correction
    #: a slew-rate limit on the fed-forward offset, rad/s (null: none). It shapes the step when the
    #: correction starts (the flexible mode overshoots a step by ~65 %; 0.02 rad/s: 6 %), but costs path
    #: error where the offset must be taken up quickly (docs/joint-loop.md)
    offset_rate_limit_rad_s: Annotated[float, Field(ge=1e-6, le=100.0)] | None = None  # 1 mrad in 17 min
    #: keys of the kf section for this strategy only (validated as kf is); unset keys keep the scenario's
    kf: dict[str, Any] | None = None

    @field_validator("kf")
    @classmethod
    def _kf_keys(cls, v: dict[str, Any] | None) -> dict[str, Any] | None:
        if v is None:
            return None
        # The scenario's own kf model validates the keys and values; config imports strategies, so lazily.
        from igps_cli.config import KfConfig

        checked = KfConfig.model_validate(v)
        return checked.model_dump(mode="json", include=checked.model_fields_set)


class JointLoop(Strategy):
    """The controller's feedback is the fused estimate of the arm's joint angles."""

    Options = JointLoopOptions
    uses_estimate = True

    def __init__(self, ctx, options: JointLoopOptions | None = None) -> None:
        super().__init__(ctx, options or JointLoopOptions())

    def feedback(self, tick: Tick) -> np.ndarray:
        """The fused joint angles; what it adds to the encoders' feedback is logged as its correction."""
        self.corrections += 1
        self.ctx.log.joints("/strategy/correction", self.ctx.stamp_ns(tick.k), tick.estimate - tick.encoder.q)
        return tick.estimate

    def control_law(self) -> JointControlLaw | None:
        """The offset feed-forward PI, or None (``law: integral``: the ``controller:`` section's)."""
        from igps_cli.control import OffsetFeedForwardPI

        o = self.options
        if o.law == "integral":
            return None
        return OffsetFeedForwardPI(
            o.integral_time_s,
            o.proportional_gain,
            o.offset_gain,
            o.integral_limit_rad,
            self.ctx.dt_s,
            o.offset_rate_limit_rad_s,
        )
