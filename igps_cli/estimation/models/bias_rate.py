"""Motor-side angles, the offset only the end-effector sensor sees, and that offset's rate of change.

The bias model's offset is a random walk: when the deflection changes steadily along a path (the sag grows
as the arm reaches out), its estimate lags by about its time constant times that rate. With the rate as a
state, a steadily changing offset is followed without that lag; the price is more iGPS noise let through.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

from igps_cli.estimation.models.spec import FilterModelSpec
from igps_cli.names import ENCODER, IGPS

if TYPE_CHECKING:
    import numpy as np

    from igps_cli.config import KfConfig
    from igps_cli.estimation.kf_model import KFModel

#: prior variance of the offset, rad^2: as the bias model's (10 mrad)^2
P0_BIAS_RAD2 = 1e-4
#: prior variance of the offset's rate, (rad/s)^2: the sag changes by about 2 mrad over a 5 s line on the
#: physical-like UR5, 4e-4 rad/s; (1 mrad/s)^2 is above that, so the first readings set it
P0_BIAS_RATE = 1e-6


def bias_rate_model(
    n_joints: int = 6,
    dt_s: float = 1.0 / 125.0,
    q: float | Sequence[float] | np.ndarray = 1e-6,
    q_bias: float | Sequence[float] | np.ndarray = 1e-9,
    q_bias_rate: float | Sequence[float] | np.ndarray = 1e-9,
    r_encoder: float | Sequence[float] | np.ndarray = 1e-9,
    r_igps: float | Sequence[float] | np.ndarray = 1e-6,
    p0: float | Sequence[float] | np.ndarray = 1.0,
    x0: Sequence[float] | np.ndarray | None = None,
    *,
    gate_igps: float | None = None,
) -> KFModel:
    """``x = [q_m, b, b_dot]``: reported angles ``q = q_m + b``; ``b`` integrates its rate ``b_dot``.

    F = [[I 0 0] [0 I dt I] [0 0 I]], Q = diag(q I, q_bias I, q_bias_rate I), encoder H = [I 0 0],
    iGPS H = [I I 0], C = [I I 0].

    Args:
        n_joints: Number of joints.
        dt_s: Filter step, s.
        q: Process noise variance of q_m per step, rad^2.
        q_bias: Random-walk variance of the offset per step, rad^2.
        q_bias_rate: Random-walk variance of the offset's rate per step, (rad/s)^2.
        r_encoder: Encoder noise variance, rad^2.
        r_igps: iGPS-IK angle noise variance, rad^2.
        p0: Initial variance of q_m, rad^2.
        x0: Initial q_m (n_joints,), or the full state (3 n_joints,); None -> zeros.
        gate_igps: Mahalanobis gate of the iGPS sensor.
    """
    import math

    # numpy and the filter (scipy) only when a model is built: config checks the names without them
    import numpy as np

    from igps_cli.estimation.kf_model import KFModel, SensorModel, check_n_joints, initial_state, per_joint

    n = check_n_joints(n_joints)
    if not (math.isfinite(dt_s) and dt_s > 0.0):
        raise ValueError(f"dt_s must be > 0, got {dt_s!r}")
    eye, zero = np.eye(n), np.zeros((n, n))
    F = np.block([[eye, zero, zero], [zero, eye, dt_s * eye], [zero, zero, eye]])  # b += dt b_dot
    Q = np.diag(
        np.concatenate(
            [per_joint(q, n, "q"), per_joint(q_bias, n, "q_bias"), per_joint(q_bias_rate, n, "q_bias_rate")]
        )
    )
    P0 = np.diag(np.concatenate([per_joint(p0, n, "p0"), np.full(n, P0_BIAS_RAD2), np.full(n, P0_BIAS_RATE)]))
    return KFModel(
        kind="bias_rate",
        F=F,
        Q=Q,
        x0=initial_state(x0, n, 3 * n, "x0"),
        P0=P0,
        C=np.hstack([eye, eye, zero]),  # q = q_m + b
        sensors=(
            SensorModel(ENCODER, np.hstack([eye, zero, zero]), np.diag(per_joint(r_encoder, n, "r_encoder"))),
            SensorModel(
                IGPS, np.hstack([eye, eye, zero]), np.diag(per_joint(r_igps, n, "r_igps")), gate_igps
            ),
        ),
    )


def _build(kf: KfConfig, dt_s: float, x0: np.ndarray) -> KFModel:
    return bias_rate_model(
        6, dt_s, kf.q, kf.q_bias, kf.q_bias_rate, kf.r_encoder, kf.r_igps, kf.p0, x0, gate_igps=kf.gate_igps
    )


SPEC = FilterModelSpec(
    name="bias_rate",
    build=_build,
    params=("q", "q_bias", "q_bias_rate", "r_encoder", "r_igps"),
    link_side_output=True,
)
