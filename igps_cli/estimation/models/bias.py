"""Motor-side angles plus an offset only the end-effector sensor sees (docs/DESIGN.md: the encoder wins)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

from igps_cli.estimation.models.spec import FilterModelSpec
from igps_cli.names import ENCODER, IGPS

if TYPE_CHECKING:
    import numpy as np

    from igps_cli.config import KfConfig
    from igps_cli.estimation.kf_model import KFModel


def bias_model(
    n_joints: int = 6,
    q: float | Sequence[float] | np.ndarray = 1e-6,
    q_bias: float | Sequence[float] | np.ndarray = 1e-9,
    r_encoder: float | Sequence[float] | np.ndarray = 1e-9,
    r_igps: float | Sequence[float] | np.ndarray = 1e-6,
    p0: float | Sequence[float] | np.ndarray = 1.0,
    p0_bias: float | Sequence[float] | np.ndarray = 1e-4,
    x0: Sequence[float] | np.ndarray | None = None,
    *,
    gate_igps: float | None = None,
) -> KFModel:
    """Motor-side angles plus a link-side offset: ``x = [q_m, b]``, reported angles ``q = q_m + b``.

    q_m is what the encoders see; b is a slowly varying offset (joint flexibility, gravity sag, kinematic
    errors) that only the end-effector sensor sees. Encoder H = [I 0], iGPS H = [I I], C = [I I], F = I,
    Q = diag(q I, q_bias I). The encoder fixes q_m at its rate and with its smoothness; the iGPS, through
    the difference between its angles and q_m, estimates b -- a state the encoder cannot observe. This is
    what the thesis model lacks: there the encoder-vs-iGPS difference is noise, here it is the offset.

    q_bias (the random-walk variance of b per step) trades iGPS noise against tracking a changing deflection:
    with the defaults, encoder every step and iGPS every third (125 Hz / ~40 Hz), the steady-state iGPS gain
    on b is 0.053 per reading (time constant ~19 readings, 0.45 s) and std(b) = 2.3e-4 rad, against 1e-3 rad
    for one reading (both sensors every step: gain 0.031, std(b) = 1.8e-4 rad).

    Args:
        n_joints: Number of joints.
        q: Process noise variance of q_m per step, rad^2.
        q_bias: Random-walk variance of the offset per step, rad^2.
        r_encoder: Encoder noise variance, rad^2.
        r_igps: iGPS-IK angle noise variance, rad^2.
        p0: Initial variance of q_m, rad^2.
        p0_bias: Initial variance of the offset, rad^2 (its expected size squared; 1e-4 = (10 mrad)^2).
        x0: Initial q_m (n_joints,) with b = 0, or the full state (2 n_joints,); None -> zeros.
        gate_igps: Mahalanobis gate of the iGPS sensor.

    Returns:
        The validated model; output C = [I I] (the arm's true angles estimate).
    """
    # numpy and the filter (scipy) only when a model is built: config checks the names without them
    import numpy as np

    from igps_cli.estimation.kf_model import KFModel, SensorModel, check_n_joints, initial_state, per_joint

    n = check_n_joints(n_joints)
    eye, zero = np.eye(n), np.zeros((n, n))
    return KFModel(
        kind="bias",
        F=np.eye(2 * n),  # q_m and b are random walks
        Q=np.diag(np.concatenate([per_joint(q, n, "q"), per_joint(q_bias, n, "q_bias")])),
        x0=initial_state(x0, n, 2 * n, "x0"),
        P0=np.diag(np.concatenate([per_joint(p0, n, "p0"), per_joint(p0_bias, n, "p0_bias")])),
        C=np.hstack([eye, eye]),  # q = q_m + b
        sensors=(
            SensorModel(ENCODER, np.hstack([eye, zero]), np.diag(per_joint(r_encoder, n, "r_encoder"))),
            SensorModel(IGPS, np.hstack([eye, eye]), np.diag(per_joint(r_igps, n, "r_igps")), gate_igps),
        ),
    )


#: prior variance of the offset, rad^2: (10 mrad)^2, above the 1-3 mrad that flexibility, sag and
#: uncalibrated joint origins give on the physical-like UR5, so the first iGPS readings set it
P0_BIAS_RAD2 = 1e-4


def _build(kf: KfConfig, dt_s: float, x0: np.ndarray) -> KFModel:
    return bias_model(
        6, kf.q, kf.q_bias, kf.r_encoder, kf.r_igps, kf.p0, P0_BIAS_RAD2, x0, gate_igps=kf.gate_igps
    )


SPEC = FilterModelSpec(
    name="bias",
    build=_build,
    params=("q", "q_bias", "r_encoder", "r_igps"),
    # its output is q_m + b, the link side: the IK of a reading seeds from the previous estimate
    link_side_output=True,
)
