"""The thesis's filter (Table 5.6): the joint angles alone, both sensors measuring them directly."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

from igps_cli.estimation.models.spec import FilterModelSpec
from igps_cli.names import ENCODER, IGPS

if TYPE_CHECKING:
    import numpy as np

    from igps_cli.config import KfConfig
    from igps_cli.estimation.kf_model import KFModel


def thesis_model(
    n_joints: int = 6,
    q: float | Sequence[float] | np.ndarray = 1e-6,
    r_encoder: float | Sequence[float] | np.ndarray = 1e-9,
    r_igps: float | Sequence[float] | np.ndarray = 1e-6,
    p0: float | Sequence[float] | np.ndarray = 1.0,
    x0: Sequence[float] | np.ndarray | None = None,
    *,
    gate_igps: float | None = None,
) -> KFModel:
    """The thesis's filter (Table 5.6): state = joint angles, F = I, H = I for "encoder" and "igps".

    Both sensors are modelled as noisy measurements of the *same* joint angles, so the weights are set by
    the variances alone. With the defaults (Q = 1e-6, R_enc = 1e-9, R_igps = 1e-6) the steady-state gains
    are K_encoder = 0.9990 and K_igps = 9.98e-4 per joint: the fused value sits on the encoder reading and a
    persistent encoder-vs-link difference (flexibility, kinematic errors) is filtered out as iGPS noise.
    Kept to reproduce the thesis; :func:`bias_model` is the model that lets the iGPS correct the arm.

    Args:
        n_joints: Number of joints (state dimension).
        q: Process noise variance per step and joint, rad^2 (scalar or one per joint).
        r_encoder: Encoder noise variance, rad^2 (scalar or per joint).
        r_igps: Variance of the iGPS-IK joint angles, rad^2 (scalar or per joint).
        p0: Initial variance of the angles, rad^2 (large: x0 is usually a guess).
        x0: Initial angles, shape (n_joints,), rad; None -> zeros.
        gate_igps: Mahalanobis gate of the iGPS sensor (None: no gating).

    Returns:
        The validated model; output C = I.
    """
    # numpy and the filter (scipy) only when a model is built: config checks the names without them
    import numpy as np

    from igps_cli.estimation.kf_model import KFModel, SensorModel, check_n_joints, initial_state, per_joint

    n = check_n_joints(n_joints)
    eye = np.eye(n)
    return KFModel(
        kind="thesis",
        F=eye,
        Q=np.diag(per_joint(q, n, "q")),  # Q = q I
        x0=initial_state(x0, n, n, "x0"),
        P0=np.diag(per_joint(p0, n, "p0")),
        C=eye,
        sensors=(
            SensorModel(ENCODER, eye, np.diag(per_joint(r_encoder, n, "r_encoder"))),
            SensorModel(IGPS, eye, np.diag(per_joint(r_igps, n, "r_igps")), gate_igps),
        ),
    )


def _build(kf: KfConfig, dt_s: float, x0: np.ndarray) -> KFModel:
    return thesis_model(6, kf.q, kf.r_encoder, kf.r_igps, kf.p0, x0, gate_igps=kf.gate_igps)


SPEC = FilterModelSpec(
    name="thesis",
    build=_build,
    params=("q", "r_encoder", "r_igps"),
    # its output sits on the encoder (the iGPS weight is ~1e-3): IK seeds from the encoder angles
    link_side_output=False,
)
