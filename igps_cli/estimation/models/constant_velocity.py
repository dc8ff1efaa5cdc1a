"""Joint angles and velocities driven by white acceleration: smooth output, both sensors on the angles."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING

from igps_cli.estimation.models.spec import FilterModelSpec
from igps_cli.names import ENCODER, IGPS

if TYPE_CHECKING:
    import numpy as np

    from igps_cli.config import KfConfig
    from igps_cli.estimation.kf_model import KFModel


def constant_velocity_model(
    n_joints: int = 6,
    dt_s: float = 1.0 / 125.0,
    q: float | Sequence[float] | np.ndarray = 1.0,
    r_encoder: float | Sequence[float] | np.ndarray = 1e-9,
    r_igps: float | Sequence[float] | np.ndarray = 1e-6,
    p0: float | Sequence[float] | np.ndarray = 1.0,
    x0: Sequence[float] | np.ndarray | None = None,
    *,
    p0_velocity: float | Sequence[float] | np.ndarray = 1.0,
    encoder_velocity: bool = False,
    r_encoder_velocity: float | Sequence[float] | np.ndarray = 1e-6,
    gate_igps: float | None = None,
) -> KFModel:
    """Joint angles and velocities, ``x = [q_1..q_n, qdot_1..qdot_n]``, driven by white acceleration.

    Unlike the random walk of the thesis model, the prediction carries the motion forward (``q += qdot dt``),
    so during an iGPS gap or a delay the estimate does not lag behind a moving arm. It shares the thesis
    model's blind spot: both sensors still measure the same angles.

    Q is the discrete (piecewise-constant) white-acceleration model, per joint
    ``q * [[dt^4/4, dt^3/2], [dt^3/2, dt^2]]`` (filterpy's ``Q_discrete_white_noise(dim=2)``).

    Args:
        n_joints: Number of joints.
        dt_s: Filter step (1/f_o), s.
        q: Variance of the acceleration, (rad/s^2)^2 (scalar or per joint).
        r_encoder: Encoder angle noise variance, rad^2.
        r_igps: iGPS-IK angle noise variance, rad^2.
        p0: Initial angle variance, rad^2.
        x0: Initial angles (n_joints,) or full state (2 n_joints,); None -> zeros.
        p0_velocity: Initial velocity variance, (rad/s)^2.
        encoder_velocity: If True the encoder also measures the velocities (H = I, R = diag(r_enc, r_vel));
            otherwise H = [I 0].
        r_encoder_velocity: Encoder velocity noise variance, (rad/s)^2 (used if ``encoder_velocity``).
        gate_igps: Mahalanobis gate of the iGPS sensor.

    Returns:
        The validated model; output C = [I 0].
    """
    # numpy and the filter (scipy) only when a model is built: config checks the names without them
    import numpy as np

    from igps_cli.estimation.kf_model import KFModel, SensorModel, check_n_joints, initial_state, per_joint

    n = check_n_joints(n_joints)
    if not (math.isfinite(dt_s) and dt_s > 0.0):
        raise ValueError(f"dt_s must be > 0, got {dt_s!r}")
    eye, zero = np.eye(n), np.zeros((n, n))
    F = np.block([[eye, dt_s * eye], [zero, eye]])  # q_k = q_{k-1} + dt qdot_{k-1}
    g = np.array([[dt_s**4 / 4.0, dt_s**3 / 2.0], [dt_s**3 / 2.0, dt_s**2]])  # G G' with G = [dt^2/2, dt]
    Q = np.kron(g, np.diag(per_joint(q, n, "q")))  # Q = G G' q (per joint)
    r_enc = per_joint(r_encoder, n, "r_encoder")
    if encoder_velocity:
        H_enc = np.eye(2 * n)
        R_enc = np.diag(np.concatenate([r_enc, per_joint(r_encoder_velocity, n, "r_encoder_velocity")]))
    else:
        H_enc = np.hstack([eye, zero])
        R_enc = np.diag(r_enc)
    return KFModel(
        kind="constant_velocity",
        F=F,
        Q=Q,
        x0=initial_state(x0, n, 2 * n, "x0"),
        P0=np.diag(np.concatenate([per_joint(p0, n, "p0"), per_joint(p0_velocity, n, "p0_velocity")])),
        C=np.hstack([eye, zero]),
        sensors=(
            SensorModel(ENCODER, H_enc, R_enc),
            SensorModel(IGPS, np.hstack([eye, zero]), np.diag(per_joint(r_igps, n, "r_igps")), gate_igps),
        ),
    )


def _build(kf: KfConfig, dt_s: float, x0: np.ndarray) -> KFModel:
    return constant_velocity_model(6, dt_s, kf.q, kf.r_encoder, kf.r_igps, kf.p0, x0, gate_igps=kf.gate_igps)


SPEC = FilterModelSpec(
    name="constant_velocity",
    build=_build,
    params=("q", "r_encoder", "r_igps"),
    link_side_output=False,
)
