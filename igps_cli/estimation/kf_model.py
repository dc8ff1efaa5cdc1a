"""The linear-Gaussian model the filter runs: :class:`KFModel` and its sensors' :class:`SensorModel`.

A model is data: matrices checked once, here, for shape, finiteness and (covariances) symmetry and
positive semi-definiteness, so that a bad configuration is refused where it is written rather than as NaN
gains a few steps into a run. The builders of the shipped models (``igps_cli.estimation.models``) use the
helpers below; :func:`steady_state_gains` is what a model implies before any reading is seen.

Why the thesis's filter lets the encoder win
--------------------------------------------
The thesis (Table 5.6) fuses UR5 encoder angles and iGPS-IK angles with state = joint angles, F = H = I for
both sensors, R_encoder = 1e-9, R_igps = 1e-6 and Q = 1e-6 (rad^2). Per joint and step the prior variance is
about Q = 1e-6, a thousand times R_encoder, so the encoder gain is p/(p + R_enc) = 0.999; after that update
the variance is ~1e-9 and the iGPS gain is 1e-9/(1e-9 + 1e-6) = 9.98e-4 -- the iGPS weight is R_enc/R_igps
~ 1e-3 of the encoder's (steady state with both sensors every step, :func:`steady_state_gains`:
K_encoder = 0.99900, K_igps = 9.980e-4). The fused value sits on the encoder reading: a constant difference
d between the two moves the output by ~1e-3 d away from the encoder (2 urad for a 2 mrad deflection).
That would be right if both sensors measured the same thing, but they do not: the encoder sees the motor
side, the iGPS-IK angles see where the links really are (joint flexibility, gravity sag, kinematic errors).
The thesis model treats that difference as iGPS noise and throws it away, so the "corrected" joint angles
are the encoder angles.

The bias model (``igps_cli.estimation.models.bias``) adds an explicit offset state b (random walk) that the
encoder cannot observe and the iGPS can: x = [q_m, b], encoder H = [I 0], iGPS H = [I I], output C = [I I].
The filter keeps the encoder's rate and smoothness for q_m and takes the absolute position (q_m + b) from
the iGPS. q_bias sets how fast the offset may drift. With the defaults (q = 1e-6, q_bias = 1e-9,
R_enc = 1e-9, R_igps = 1e-6 per step of 1/125 s): with both sensors every step the steady-state iGPS gain on
b is 0.031 per reading (time constant ~32 readings, 0.26 s) and std(b) = 1.8e-4 rad; with the iGPS every
third step (~40 Hz, the thesis's rate) the gain is 0.053 per reading (~19 readings, 0.45 s) and std(b) =
2.3e-4 rad (about 0.1 mm at a 0.5 m lever), against 1e-3 rad for a single iGPS reading. A larger q_bias
tracks a changing deflection faster and lets more iGPS noise through (the gain grows like sqrt(q_bias /
R_igps)).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

__all__ = [
    "KFModel",
    "SensorModel",
    "check_n_joints",
    "check_psd",
    "initial_state",
    "per_joint",
    "steady_state_gains",
]

_KINDS = ("thesis", "constant_velocity", "bias", "bias_rate", "custom")
_SYM_RTOL = 1e-12  # |A - A'| <= 1e-12 * max|A|
_PSD_RTOL = 1e-12  # min eigenvalue >= -1e-12 * max |eigenvalue|


# ----------------------------------------------------------------------------------------------------------
# validation helpers


def _as_matrix(value: object, what: str) -> np.ndarray:
    """Return a read-only float copy of a 2-D matrix, rejecting other ranks and non-finite entries."""
    a = np.array(value, dtype=float)
    if a.ndim != 2:
        raise ValueError(f"{what} must be a 2-D matrix, got an array of shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{what} contains non-finite values")
    a.setflags(write=False)
    return a


def _as_vector(value: object, what: str) -> np.ndarray:
    """Return a read-only float copy of a 1-D vector (a column (n, 1) is flattened)."""
    a = np.array(value, dtype=float)
    if a.ndim == 2 and a.shape[1] == 1:
        a = a[:, 0].copy()
    if a.ndim != 1:
        raise ValueError(f"{what} must be a vector, got an array of shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{what} contains non-finite values")
    a.setflags(write=False)
    return a


def _check_square(a: np.ndarray, n: int, what: str, reason: str) -> None:
    """Raise ValueError unless ``a`` has shape (n, n); ``reason`` says where n comes from."""
    if a.shape != (n, n):
        raise ValueError(f"{what} has shape {a.shape}, expected ({n}, {n}) ({reason})")


def check_psd(a: np.ndarray, what: str) -> None:
    """Raise ValueError unless ``a`` is symmetric (1e-12 relative) and PSD (eigenvalues >= -1e-12 max).

    A covariance that is not symmetric PSD makes the filter's P indefinite after a few steps (negative
    variances, NaN gains), far from the configuration error that caused it; so it is refused up front.
    """
    scale = float(np.max(np.abs(a))) if a.size else 0.0
    asym = float(np.max(np.abs(a - a.T))) if a.size else 0.0
    if asym > _SYM_RTOL * scale:
        raise ValueError(
            f"{what} is not symmetric positive semi-definite "
            f"(max |A - A'| = {asym:.3g}, max |A| = {scale:.3g})"
        )
    if a.size == 0:
        return
    w = np.linalg.eigvalsh(a)
    if w[0] < -_PSD_RTOL * float(np.max(np.abs(w))):
        raise ValueError(f"{what} is not symmetric positive semi-definite (min eigenvalue {w[0]:.3g})")


def per_joint(value: float | Sequence[float] | np.ndarray, n_joints: int, what: str) -> np.ndarray:
    """Broadcast a scalar variance to one value per joint, or check a per-joint array of them."""
    a = np.array(value, dtype=float)
    if a.ndim == 0:
        a = np.full(n_joints, float(a))
    if a.shape != (n_joints,):
        raise ValueError(
            f"{what} must be a scalar or have one entry per joint ({n_joints}), got shape {a.shape}"
        )
    if not np.all(np.isfinite(a)) or np.any(a < 0.0):
        raise ValueError(f"{what} must be finite and >= 0 (a variance), got {a.tolist()}")
    return a


def initial_state(x0: object, n_joints: int, n_x: int, what: str) -> np.ndarray:
    """Initial state: None -> zeros; n_joints values -> angles (rest zero); n_x values -> the full state."""
    if x0 is None:
        return np.zeros(n_x)
    a = np.array(x0, dtype=float).reshape(-1)
    if a.shape == (n_x,):
        return a
    if a.shape == (n_joints,):
        return np.concatenate([a, np.zeros(n_x - n_joints)])
    raise ValueError(
        f"{what} must have {n_joints} (joint angles) or {n_x} (full state) entries, got {a.size}"
    )


# ----------------------------------------------------------------------------------------------------------
# models


@dataclass(frozen=True, eq=False)
class SensorModel:
    """Linear sensor ``z = H x + v``, ``v ~ N(0, R)``.

    Attributes:
        name: Sensor name used in :meth:`Estimator.add` and :attr:`Estimator.counts`.
        H: Measurement matrix, shape (m, n).
        R: Measurement noise covariance, shape (m, m), symmetric PSD (validated).
        gate: Mahalanobis distance threshold ``sqrt(y' S^-1 y)`` above which a reading is not applied
            (robot_localization's ``rejection_threshold``); None disables gating.
    """

    name: str
    H: np.ndarray
    R: np.ndarray
    gate: float | None = None

    def __post_init__(self) -> None:
        """Validate and freeze the matrices (read-only float copies)."""
        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"sensor name must be a non-empty string, got {self.name!r}")
        H = _as_matrix(self.H, f"H of sensor {self.name!r}")
        R = _as_matrix(self.R, f"R of sensor {self.name!r}")
        m = H.shape[0]
        if m == 0:
            raise ValueError(f"H of sensor {self.name!r} has no rows: a sensor must measure something")
        _check_square(R, m, f"R of sensor {self.name!r}", f"H has {m} rows")
        check_psd(R, f"R of sensor {self.name!r}")
        if self.gate is not None and not (math.isfinite(self.gate) and self.gate > 0.0):
            raise ValueError(f"gate of sensor {self.name!r} must be > 0 or None, got {self.gate!r}")
        object.__setattr__(self, "H", H)
        object.__setattr__(self, "R", R)
        object.__setattr__(self, "gate", None if self.gate is None else float(self.gate))


@dataclass(frozen=True, eq=False)
class KFModel:
    """A linear-Gaussian model ``x_k = F x_{k-1} + w``, ``w ~ N(0, Q)``, with its sensors and output.

    Attributes:
        kind: "thesis" | "constant_velocity" | "bias" | "custom" (what built it; informational).
        F: State transition, shape (n, n).
        Q: Process noise covariance per step, shape (n, n), symmetric PSD.
        x0: Prior mean at step 0 (before any reading of step 0), shape (n,).
        P0: Prior covariance at step 0, shape (n, n), symmetric PSD.
        C: Output matrix, shape (p, n): what the filter reports as "the joint angles of the arm".
        sensors: The sensors, in canonical update order.
    """

    kind: str
    F: np.ndarray
    Q: np.ndarray
    x0: np.ndarray
    P0: np.ndarray
    C: np.ndarray
    sensors: tuple[SensorModel, ...]

    def __post_init__(self) -> None:
        """Validate shapes and covariances; every error names the matrix (and sensor) at fault."""
        if self.kind not in _KINDS:
            raise ValueError(f"kind must be one of {_KINDS}, got {self.kind!r}")
        x0 = _as_vector(self.x0, "x0")
        n = x0.shape[0]
        if n == 0:
            raise ValueError("x0 is empty: the state needs at least one component")
        F = _as_matrix(self.F, "F")
        Q = _as_matrix(self.Q, "Q")
        P0 = _as_matrix(self.P0, "P0")
        C = _as_matrix(self.C, "C")
        reason = f"the state has {n} components (length of x0)"
        _check_square(F, n, "F", reason)
        _check_square(Q, n, "Q", reason)
        _check_square(P0, n, "P0", reason)
        if C.shape[1] != n:
            raise ValueError(f"C has {C.shape[1]} columns, state has {n}")
        check_psd(Q, "Q")
        check_psd(P0, "P0")
        sensors = tuple(self.sensors)
        names = [s.name for s in sensors]
        for s in sensors:
            if not isinstance(s, SensorModel):
                raise ValueError(f"sensors must be SensorModel instances, got {type(s).__name__}")
            if s.H.shape[1] != n:
                raise ValueError(f"sensor {s.name!r}: H has {s.H.shape[1]} columns, state has {n}")
            if names.count(s.name) > 1:
                raise ValueError(f"sensor name {s.name!r} is used more than once")
        for name, value in (("x0", x0), ("F", F), ("Q", Q), ("P0", P0), ("C", C)):
            object.__setattr__(self, name, value)
        object.__setattr__(self, "sensors", sensors)

    @property
    def n(self) -> int:
        """State dimension."""
        return int(self.x0.shape[0])

    def sensor(self, name: str) -> SensorModel:
        """Return the sensor called ``name``.

        Raises:
            ValueError: No such sensor (the message lists the known ones).
        """
        for s in self.sensors:
            if s.name == name:
                return s
        raise ValueError(f"unknown sensor {name!r}; the model has {[s.name for s in self.sensors]}")


def check_n_joints(n_joints: int) -> int:
    """Validate a joint count (a positive int)."""
    if isinstance(n_joints, bool) or not isinstance(n_joints, int | np.integer) or n_joints < 1:
        raise ValueError(f"n_joints must be a positive integer, got {n_joints!r}")
    return int(n_joints)


# ----------------------------------------------------------------------------------------------------------
# analysis


def steady_state_gains(
    model: KFModel, *, max_iter: int = 100_000, rtol: float = 1e-13
) -> dict[str, np.ndarray]:
    """Steady-state Kalman gains when every sensor updates at every step, in canonical order.

    Iterates the Riccati recursion (predict, then one Joseph update per sensor) until P stops changing.
    Because updates are sequential, a later sensor's gain is computed on the covariance already reduced by
    the earlier ones -- the thesis model's iGPS gain is therefore ~R_enc/R_igps.

    Args:
        model: The model (its x0/readings do not matter, only F, Q, H, R and P0).
        max_iter: Iteration limit.
        rtol: Convergence threshold on max |P_new - P| / max |P|.

    Returns:
        Sensor name -> gain K, shape (n, m).

    Raises:
        ValueError: No convergence within ``max_iter`` (e.g. an unobservable unstable mode).
    """
    P = np.array(model.P0, dtype=float)
    F, Q = model.F, model.Q
    n = model.n
    gains: dict[str, np.ndarray] = {}
    for _ in range(max_iter):
        P_start = P
        P = F @ P @ F.T + Q  # P = F P F' + Q
        for s in model.sensors:
            S = s.H @ P @ s.H.T + s.R  # S = H P H' + R
            K = np.linalg.solve(S, s.H @ P).T  # K = P H' S^-1
            I_KH = np.eye(n) - K @ s.H
            P = I_KH @ P @ I_KH.T + K @ s.R @ K.T  # P = (I-KH) P (I-KH)' + K R K'
            gains[s.name] = K
        if np.max(np.abs(P - P_start)) <= rtol * max(float(np.max(np.abs(P))), 1e-300):
            return gains
    raise ValueError(f"steady_state_gains: P did not converge within {max_iter} iterations")
