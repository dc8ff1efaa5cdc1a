"""Multi-rate Kalman filter with delayed measurements (thesis section 3.4), as a reusable library piece.

The filter runs at integer output steps ``k = 0, 1, 2, ...`` (the output rate f_o; callers convert seconds
to steps, never accumulating floats). Sensors deliver readings at their own rates, late, and out of order:

* **Multi-rate (thesis 3.4.2).** A sensor slower than f_o updates the filter at the step its reading was
  taken; between readings the filter only predicts. A sensor faster than f_o is down-sampled *by the
  estimator*: of several readings of one sensor taken at the same step only the latest taken one is kept
  (the others are counted ``"downsampled"``).
* **Delays (thesis 3.4.3).** A reading taken at an earlier step is inserted at that step and the filter
  re-runs predict/update from there to the current step with every reading it has. For this the estimator
  keeps, for the last ``history_steps`` steps, the prior ``(x_k^-, P_k^-)`` and the readings of each step
  (a fixed-size ring buffer: memory is bounded). Readings taken before the kept history are rejected
  (``"rejected_old"``), never applied at a wrong step.
* **Canonical order.** Within one step the readings are applied in the order of ``model.sensors`` (one per
  sensor after down-sampling), whatever order they arrived in. Hence, once every reading taken up to step k
  has arrived, the state at k is the one of an ordinary Kalman filter that saw every reading at its true
  step (the property tested in ``tests/test_estimator.py``, to 1e-12 against filterpy).
* **Gating.** A reading whose Mahalanobis distance ``sqrt(y' S^-1 y)`` exceeds its sensor's ``gate``
  (robot_localization's ``rejection_threshold``) is not applied (``"gated"``). The decision is *recomputed*
  whenever its step is replayed, against the replayed prior, so gating too is independent of arrival order;
  the price is that a reading's status may change after :meth:`Estimator.add` returned (``counts`` always
  shows the latest decision of every reading).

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

The bias model (:func:`bias_model`) adds an explicit offset state b (random walk) that the encoder cannot
observe and the iGPS can: x = [q_m, b], encoder H = [I 0], iGPS H = [I I], output C = [I I]. The filter
keeps the encoder's rate and smoothness for q_m and takes the absolute position (q_m + b) from the iGPS.
q_bias sets how fast the offset may drift. With the defaults (q = 1e-6, q_bias = 1e-9, R_enc = 1e-9,
R_igps = 1e-6 per step of 1/125 s): with both sensors every step the steady-state iGPS gain on b is 0.031
per reading (time constant ~32 readings, 0.26 s) and std(b) = 1.8e-4 rad; with the iGPS every third step
(~40 Hz, the thesis's rate) the gain is 0.053 per reading (~19 readings, 0.45 s) and std(b) = 2.3e-4 rad
(about 0.1 mm at a 0.5 m lever), against 1e-3 rad for a single iGPS reading. A larger q_bias tracks a
changing deflection faster and lets more iGPS noise through (the gain grows like sqrt(q_bias / R_igps)).

Numerics: predict/update are written in numpy for speed (no per-call allocation; products with an H of
identity and zero blocks and a diagonal R are selections, see ``_SensorWork``): ``x = F x``,
``P = F P F' + Q``; ``S = H P H' + R``, ``K = P H' S^-1`` by one LU solve of ``S [K' | S^-1 y] = [H P | y]``
(LAPACK ``dgesv``, the gufunc of ``np.linalg.solve`` called without that function's argument handling,
:func:`_lu_solve`; no explicit inverse. scipy's ``lapack.dgesv`` would cost its import, scipy.linalg, 0.17 s
before a run's first step; it returns the same bits here, checked on 18,000 random systems and by
``make same``) and the Joseph form ``P = (I-KH) P (I-KH)' + K R K'`` (the form filterpy uses; it keeps P
symmetric PSD with the 1e3 contrast between R_enc and P). The tests compare it with filterpy's
``KalmanFilter`` on the same data to 1e-12. (A Cholesky solve, ``dposv``, is slightly faster but rounds K
differently; in a constant-velocity model with P0 = 1 and R = 1e-9 the first update cancels nine orders of
magnitude and that rounding shows up as a 3e-12 relative difference in the velocity variance -- both answers
are equally right, LU simply agrees with filterpy.)
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = [
    "STATUSES",
    "Estimator",
    "KFModel",
    "SensorModel",
    "check_history",
    "history_steps_for",
    "steady_state_gains",
]

STATUSES: tuple[str, ...] = ("applied", "gated", "downsampled", "rejected_old", "rejected_future")
"""Every status a reading can have; keys of each sensor's entry in :attr:`Estimator.counts`."""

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
# history sizing


def _delay_items(delays_s: Mapping[str, float] | Sequence[float]) -> list[tuple[str, float]]:
    """Normalize delays given by name or as a plain sequence to (label, seconds) pairs."""
    if isinstance(delays_s, Mapping):
        items = [(f"sensor {name!r}", float(d)) for name, d in delays_s.items()]
    else:
        items = [(f"sensor #{i}", float(d)) for i, d in enumerate(delays_s)]
    for label, d in items:
        if not (math.isfinite(d) and d >= 0.0):
            raise ValueError(f"delay of {label} must be finite and >= 0 s, got {d!r}")
    return items


def history_steps_for(
    delays_s: Mapping[str, float] | Sequence[float], rate_hz: float, *, margin_steps: int = 1
) -> int:
    """Number of history steps that keeps every reading with the given delays.

    A reading taken at time t is mapped to step floor(t f_o) and arrives at floor((t + d) f_o), at most
    ceil(d f_o) steps later; ``margin_steps`` (default 1) absorbs rounding when the caller rounds instead.

    Args:
        delays_s: Worst-case delay (taken -> available) per sensor, s; by name or a plain sequence.
        rate_hz: Filter output rate f_o, Hz.
        margin_steps: Extra steps added to the longest delay.

    Returns:
        ``ceil(max(delays_s) * rate_hz) + margin_steps`` (``margin_steps`` without delays).
    """
    if not (math.isfinite(rate_hz) and rate_hz > 0.0):
        raise ValueError(f"rate_hz must be > 0, got {rate_hz!r}")
    if margin_steps < 0:
        raise ValueError(f"margin_steps must be >= 0, got {margin_steps!r}")
    longest = max((d for _, d in _delay_items(delays_s)), default=0.0)
    # the 1e-9 keeps exact products exact: 0.08 s * 125 Hz is 10.000000000000002 in floating point
    return math.ceil(longest * rate_hz - 1e-9) + int(margin_steps)


def check_history(history_s: float, delays_s: Mapping[str, float] | Sequence[float]) -> list[str]:
    """Warnings for sensors whose delay exceeds the estimator's history (their readings would be lost).

    Args:
        history_s: Length of the kept history, s (``history_steps / f_o``).
        delays_s: Delay per sensor, s; by name or a plain sequence.

    Returns:
        One human-readable warning per offending sensor; empty if all fit.
    """
    if not (math.isfinite(history_s) and history_s >= 0.0):
        raise ValueError(f"history_s must be finite and >= 0, got {history_s!r}")
    return [
        f"{label}: delay {d:.4g} s exceeds the estimator history {history_s:.4g} s; a reading older than "
        f"the history when it arrives is rejected, not applied (raise the history to at least {d:.4g} s)"
        for label, d in _delay_items(delays_s)
        if d > history_s
    ]


# ----------------------------------------------------------------------------------------------------------
# the estimator


class _Reading:
    """One stored reading: the measurement, its stamp and its latest status."""

    __slots__ = ("z", "stamp", "status")

    def __init__(self, z: np.ndarray, stamp: float | None) -> None:
        self.z = z
        self.stamp = stamp
        self.status = ""  # "" until decided, then "applied" | "gated" | "downsampled"


class _SensorWork:
    """Per-sensor constants (H, H', R, gate^2), scratch buffers for the in-place update, and their views.

    The views (``rhs_hp``, ``rhs_y``, ``Si_y``, ``KT``, ``K``) are taken once: slicing is a Python call per
    update, and each view has the strides the fresh arrays of the straightforward code had, so every BLAS
    call sees the same operands.

    Every shipped model's H is a row of m x m blocks, each the identity or zero, at most two of them the
    identity (encoder [I 0], iGPS [I I], thesis I, ...), and its R is diagonal. Then the products with H
    and R only select, add two numbers or multiply two: ``H x`` is ``x_a`` or ``x_a + x_b`` rounded once
    whatever order BLAS sums the zeros in, ``I - K H`` is ``I - K`` on the selected columns and I elsewhere,
    ``K R`` is ``K_ij R_jj``. So :meth:`Estimator._update` takes those blocks (``blocks``) instead of the
    products: the same numbers; only an exact zero may come out with the other sign, and a signed zero
    only ever meets +, -, x and LAPACK's pivoting by magnitude, so no other number can change (the run's
    log, which records the estimate, is bit-identical: ``make same``). Any other H or R: the products.
    """

    __slots__ = (
        "model",
        "H",
        "HT",
        "R",
        "m",
        "gate2",
        "hx",
        "y",
        "PHT",
        "PHT_T",
        "S",
        "rhs",
        "rhs_hp",
        "rhs_y",
        "sol",
        "Si_y",
        "KT",
        "K",
        "KR",
        "counts",
        "blocks",
        "r_diag",
        "IKH",
        "IKH_T",
        "xs",
        "P_cols",
        "PHT_rows",
        "IKH_cols",
    )

    def __init__(self, model: SensorModel, n: int) -> None:
        m = model.H.shape[0]
        self.model = model
        self.H = np.ascontiguousarray(model.H)
        self.HT = np.ascontiguousarray(model.H.T)
        self.R = np.ascontiguousarray(model.R)
        self.m = m
        self.gate2 = None if model.gate is None else model.gate**2
        self.hx = np.empty(m)
        self.y = np.empty(m)
        self.PHT = np.empty((n, m))
        self.S = np.empty((m, m))
        self.rhs = np.empty((m, n + 1))  # [H P | y]: one solve gives K' and S^-1 y
        self.sol = np.empty((m, n + 1))  # [K' | S^-1 y]
        self.KR = np.empty((n, m))
        self.counts: dict[str, int] = {}  # the estimator's counts of this sensor (set by the estimator)
        self.blocks = _identity_blocks(self.H)
        R = self.R
        self.r_diag = np.diag(R).copy() if np.array_equal(R, np.diag(np.diag(R))) else None
        self.IKH = np.eye(n)  # I - K H; with blocks, only the selected columns ever change
        self._views()

    def _views(self) -> None:
        """The views of the buffers above (again after a copy: a copied view no longer aliases them)."""
        n = self.PHT.shape[0]
        self.PHT_T = self.PHT.T  # H P (P symmetric)
        self.rhs_hp, self.rhs_y = self.rhs[:, :n], self.rhs[:, n]
        self.Si_y, self.KT = self.sol[:, n], self.sol[:, :n]
        self.K = self.KT.T  # K = P H' S^-1
        self.IKH_T = self.IKH.T
        self.xs: list[np.ndarray] = []
        self.P_cols: list[np.ndarray] = []
        self.PHT_rows: list[np.ndarray] = []
        self.IKH_cols: list[tuple[np.ndarray, np.ndarray]] = []

    def __getstate__(self) -> dict[str, object]:
        """What a copy or a pickle keeps: the buffers, not their views (see :meth:`_views`)."""
        return {name: getattr(self, name) for name in _SENSOR_WORK_STATE}

    def __setstate__(self, state: dict[str, object]) -> None:
        for name, value in state.items():
            setattr(self, name, value)
        self._views()

    def bind(self, x: np.ndarray, P: np.ndarray, eye: np.ndarray) -> None:
        """Views of the estimator's state (``x``, ``P``: updated in place, never replaced) on H's blocks."""
        if self.blocks is None:
            return
        self.xs = [x[b] for b in self.blocks]
        self.P_cols = [P[:, b] for b in self.blocks]
        self.PHT_rows = [self.PHT[b, :] for b in self.blocks]
        self.IKH_cols = [(eye[:, b], self.IKH[:, b]) for b in self.blocks]


#: the attributes of a _SensorWork that are not views
_SENSOR_WORK_STATE = (
    "model", "H", "HT", "R", "m", "gate2", "hx", "y", "PHT", "S", "rhs", "sol", "KR", "counts", "blocks",
    "r_diag", "IKH",
)  # fmt: skip


def _identity_blocks(H: np.ndarray) -> tuple[slice, ...] | None:
    """The state slices H selects if H is a row of m x m identity or zero blocks, one or two identities."""
    m, n = H.shape
    if n % m:
        return None
    eye, blocks = np.eye(m), []
    for start in range(0, n, m):
        block = H[:, start : start + m]
        if np.array_equal(block, eye):
            blocks.append(slice(start, start + m))
        elif np.any(block):
            return None
    return tuple(blocks) if 1 <= len(blocks) <= 2 else None


class Estimator:
    """Kalman filter at output steps k = 0, 1, 2, ...; measurements arrive out of order, late, at any rate.

    Step 0 starts from the prior ``(model.x0, model.P0)``; each :meth:`advance` by one step is one predict.
    :meth:`add` applies a reading at the step it was *taken*; readings of earlier steps trigger a replay
    (thesis 3.4.3). The state is always the posterior of all applied readings taken up to :attr:`step`.

    Args:
        model: The validated model.
        history_steps: How many past steps are kept for delayed readings (>= 0). A reading taken at step
            ``k >= step - history_steps`` is accepted; older ones are ``"rejected_old"``. Use
            :func:`history_steps_for` to size it from the sensor delays.
    """

    def __init__(self, model: KFModel, *, history_steps: int) -> None:
        if not isinstance(model, KFModel):
            raise ValueError(f"model must be a KFModel, got {type(model).__name__}")
        if isinstance(history_steps, bool) or not isinstance(history_steps, int | np.integer):
            raise ValueError(f"history_steps must be an integer >= 0, got {history_steps!r}")
        if history_steps < 0:
            raise ValueError(f"history_steps must be >= 0, got {history_steps}")
        n = model.n
        self._model = model
        self._history = int(history_steps)
        self._L = self._history + 1  # ring slots: the current step and `history` past steps
        self._names = {s.name: i for i, s in enumerate(model.sensors)}
        self._work = [_SensorWork(s, n) for s in model.sensors]
        self._n_sensors = len(model.sensors)
        self._F = np.ascontiguousarray(model.F)
        self._FT = np.ascontiguousarray(model.F.T)
        # F = I (thesis and bias models): x = F x and F P F' are exact no-ops, skip them
        self._F_is_identity = bool(np.array_equal(model.F, np.eye(n)))
        self._Q = np.ascontiguousarray(model.Q)
        self._C = np.ascontiguousarray(model.C)
        # ring buffer of priors (x_k^-, P_k^-) and of the readings taken at each step, indexed by k % L
        self._xp = np.empty((self._L, n))
        self._Pp = np.empty((self._L, n, n))
        self._slots: list[list[_Reading | None]] = [[None] * self._n_sensors for _ in range(self._L)]
        self._xp[0] = model.x0
        self._Pp[0] = model.P0
        # posterior at the current step (working arrays, updated in place)
        self._x = np.array(model.x0, dtype=float)
        self._P = np.array(model.P0, dtype=float)
        self._I = np.eye(n)
        for w in self._work:
            w.bind(self._x, self._P, self._I)
        self._step = 0
        # scratch
        self._tmp_n = np.empty(n)
        self._tmp_nn = np.empty((n, n))
        self._KH = np.empty((n, n))
        self._counts = {s.name: dict.fromkeys(STATUSES, 0) for s in model.sensors}
        for w in self._work:
            w.counts = self._counts[w.model.name]
        self._last_sensor = self._n_sensors - 1

    def __setstate__(self, state: dict[str, object]) -> None:
        """After a copy or an unpickle: the sensors' views of the state point at the copy's arrays."""
        self.__dict__.update(state)
        for w in self._work:
            w.bind(self._x, self._P, self._I)

    # -- public API ------------------------------------------------------------------------------------------

    @property
    def model(self) -> KFModel:
        """The model this estimator runs."""
        return self._model

    @property
    def step(self) -> int:
        """The current output step k."""
        return self._step

    @property
    def history_steps(self) -> int:
        """Number of past steps kept for delayed readings."""
        return self._history

    @property
    def counts(self) -> dict[str, dict[str, int]]:
        """Per sensor, how many readings have each status in :data:`STATUSES` (a copy).

        Every reading given to :meth:`add` is counted once, under its latest decision: a gated reading can
        become applied (or the reverse) when a delayed reading replays its step, and an applied one becomes
        ``"downsampled"`` when a later-taken reading of the same sensor at the same step replaces it.
        """
        return {name: dict(c) for name, c in self._counts.items()}

    def advance(self, k: int) -> None:
        """Predict forward to step ``k`` (one predict per step; no-op if ``k`` is the current step).

        Steps without readings are plain predictions, so during a sensor dropout the covariance grows and
        shrinks again once readings return.

        Raises:
            ValueError: ``k`` is before the current step.
        """
        if k < self._step:
            raise ValueError(f"cannot advance backwards: step {k} < current step {self._step}")
        while self._step < k:
            self._predict()  # x = F x, P = F P F' + Q (in place, on the posterior of the current step)
            self._step += 1
            slot = self._step % self._L  # overwrites step - L: it leaves the history, its readings are final
            self._xp[slot] = self._x
            self._Pp[slot] = self._P
            readings = self._slots[slot]
            for i in range(self._n_sensors):
                readings[i] = None

    def add(
        self, sensor: str, taken_k: int, z: np.ndarray | Sequence[float], *, stamp: float | None = None
    ) -> str:
        """Give the filter one reading of ``sensor`` taken at step ``taken_k``.

        A reading taken at the current step is applied now; one taken earlier (delayed) is inserted at its
        own step and the filter re-runs predict/update from there to the current step with every reading it
        holds, in canonical order (sensor order of the model; one reading per sensor and step).

        Args:
            sensor: Sensor name (one of ``model.sensors``).
            taken_k: Step at which the reading was taken (not when it arrived).
            z: The measurement, shape (m,) or (m, 1).
            stamp: Optional finer time at which the reading was taken (any monotonic unit). Only used to
                choose the latest reading when several readings of one sensor fall on the same step; without
                stamps (or on equal stamps) the later-added one is kept.

        Returns:
            "applied", "gated" (Mahalanobis distance above the gate), "downsampled" (a later-taken reading of
            this sensor at this step is kept instead), "rejected_old" (taken before the kept history) or
            "rejected_future" (``taken_k`` after the current step).

        Raises:
            ValueError: Unknown sensor, wrong shape or non-finite values of ``z``.
        """
        i = self.index(sensor)
        work = self._work[i]
        zz = np.array(z, dtype=float)  # a copy: the reading is stored for replays
        if zz.shape != (work.m,):
            if zz.shape == (work.m, 1):
                zz = zz[:, 0].copy()
            else:
                raise ValueError(f"z of sensor {sensor!r} has shape {zz.shape}, expected ({work.m},)")
        if not np.isfinite(zz).all():
            raise ValueError(f"z of sensor {sensor!r} contains non-finite values")
        return self._insert(i, taken_k, zz, stamp)

    def index(self, sensor: str) -> int:
        """The position of ``sensor`` in ``model.sensors``: the key of :meth:`add_own`.

        Raises:
            ValueError: Unknown sensor.
        """
        i = self._names.get(sensor)
        if i is None:
            raise ValueError(f"unknown sensor {sensor!r}; the model has {list(self._names)}")
        return i

    def add_own(self, i: int, taken_k: int, z: np.ndarray) -> str:
        """:meth:`add` for a caller whose readings are already right: the estimation stage, every tick.

        ``i`` is :meth:`index` of the sensor; ``z`` must be a finite float64 array of shape (m,) that the
        caller will not change afterwards (it is kept, not copied, for replays). No stamp. The public
        :meth:`add` checks (and copies) what an outside caller gives; the stage makes its readings itself
        and checks them once, so here they go straight to the filter.
        """
        return self._insert(i, taken_k, z, None)

    def _insert(self, i: int, taken_k: int, z: np.ndarray, stamp: float | None) -> str:
        """Store reading ``z`` of sensor ``i`` at its step and apply it (now, or by a replay)."""
        work = self._work[i]
        counts = work.counts
        if taken_k > self._step:
            counts["rejected_future"] += 1
            return "rejected_future"
        if taken_k < self._step - self._history or taken_k < 0:
            counts["rejected_old"] += 1
            return "rejected_old"

        reading = _Reading(z, stamp)
        slot = self._slots[taken_k % self._L]
        previous = slot[i]
        if previous is not None:
            if stamp is not None and previous.stamp is not None and stamp < previous.stamp:
                counts["downsampled"] += 1  # taken before the one kept: multi-rate down-sampling
                return "downsampled"
            counts[previous.status] -= 1  # a stored reading is always decided
            counts["downsampled"] += 1
            previous.status = "downsampled"
        slot[i] = reading

        if (
            taken_k == self._step
            and previous is None
            and (i == self._last_sensor or all(r is None for r in slot[i + 1 :]))
        ):
            # fast path: a reading of the current step that comes last in canonical order
            self._decide(reading, self._update(work, z), counts)
        else:
            self._replay(taken_k)
        return reading.status

    def state(self) -> tuple[np.ndarray, np.ndarray]:
        """Return copies of ``(x, P)`` at the current step: the posterior of all applied readings."""
        return self._x.copy(), self._P.copy()

    def output(self) -> tuple[np.ndarray, np.ndarray]:
        """Return the reported joint angles and their covariance, ``(C x, C P C')``."""
        return self._C @ self._x, self._C @ self._P @ self._C.T  # y = C x, P_y = C P C'

    def output_mean(self) -> np.ndarray:
        """The reported joint angles ``C x`` alone (a new array): ``output()[0]`` without ``C P C'``."""
        return self._C @ self._x

    # -- internals -------------------------------------------------------------------------------------------

    def _decide(self, reading: _Reading, applied: bool, counts: dict[str, int]) -> None:
        """Record the (re)computed decision for a reading, keeping counts consistent."""
        status = "applied" if applied else "gated"
        if reading.status != status:
            if reading.status:
                counts[reading.status] -= 1
            counts[status] += 1
            reading.status = status

    def _replay(self, k0: int) -> None:
        """Re-filter from the prior of step ``k0`` to the current step with every stored reading."""
        L = self._L
        np.copyto(self._x, self._xp[k0 % L])
        np.copyto(self._P, self._Pp[k0 % L])
        k = k0
        while True:
            slot = k % L
            if k > k0:
                self._predict()  # x = F x, P = F P F' + Q
                np.copyto(self._xp[slot], self._x)  # the prior of step k changed with the inserted reading
                np.copyto(self._Pp[slot], self._P)
            for i, reading in enumerate(self._slots[slot]):
                if reading is not None and reading.status != "downsampled":
                    work = self._work[i]
                    self._decide(reading, self._update(work, reading.z), work.counts)
            if k == self._step:
                return
            k += 1

    def _predict(self) -> None:
        """Time update in place on the working posterior."""
        if self._F_is_identity:
            self._P += self._Q  # P = F P F' + Q with F = I (x = F x is a no-op)
            return
        np.matmul(self._F, self._x, out=self._tmp_n)
        np.copyto(self._x, self._tmp_n)  # x = F x
        np.matmul(self._F, self._P, out=self._tmp_nn)  # F P
        np.matmul(self._tmp_nn, self._FT, out=self._P)  # F P F'
        self._P += self._Q  # P = F P F' + Q

    def _update(self, w: _SensorWork, z: np.ndarray) -> bool:
        """Measurement update in place; returns False (state untouched) if the reading is gated."""
        x, P = self._x, self._P
        matmul = np.matmul
        if w.blocks is None:
            matmul(w.H, x, out=w.hx)
            np.subtract(z, w.hx, out=w.y)  # y = z - H x
            matmul(P, w.HT, out=w.PHT)  # P H'
            matmul(w.H, w.PHT, out=w.S)
            w.S += w.R  # S = H P H' + R
        elif len(w.xs) == 1:  # H selects one block (see _SensorWork): H x = x_a, P H' = P_:a, H P H' = P_aa
            np.subtract(z, w.xs[0], out=w.y)
            np.copyto(w.PHT, w.P_cols[0])
            np.add(w.PHT_rows[0], w.R, out=w.S)
        else:  # two blocks: H x = x_a + x_b, P H' = P_:a + P_:b, H (P H') = its rows a + rows b
            np.add(w.xs[0], w.xs[1], out=w.hx)
            np.subtract(z, w.hx, out=w.y)
            np.add(w.P_cols[0], w.P_cols[1], out=w.PHT)
            np.add(w.PHT_rows[0], w.PHT_rows[1], out=w.S)
            w.S += w.R
        np.copyto(w.rhs_hp, w.PHT_T)  # H P (P symmetric)
        np.copyto(w.rhs_y, w.y)
        try:
            _lu_solve(w.S, w.rhs, w.sol)  # S [K' | S^-1 y] = [H P | y] (LU)
        except np.linalg.LinAlgError:
            raise np.linalg.LinAlgError(
                f"sensor {w.model.name!r}: innovation covariance S = H P H' + R is singular "
                "(R and P both degenerate)"
            ) from None
        if w.gate2 is not None and float(w.y @ w.Si_y) > w.gate2:  # d^2 = y' S^-1 y > gate^2
            return False
        tmp_nn = self._tmp_nn
        matmul(w.PHT, w.Si_y, out=self._tmp_n)
        x += self._tmp_n  # x = x + K y
        if w.blocks is None:
            matmul(w.K, w.H, out=self._KH)  # K H
            np.subtract(self._I, self._KH, out=w.IKH)  # I - K H
        else:
            for eye_cols, IKH_cols in w.IKH_cols:
                np.subtract(eye_cols, w.K, out=IKH_cols)  # I - K H: K on each selected block
        matmul(w.IKH, P, out=tmp_nn)  # (I-KH) P
        matmul(tmp_nn, w.IKH_T, out=P)  # (I-KH) P (I-KH)'
        if w.r_diag is None:
            matmul(w.K, w.R, out=w.KR)  # K R
        else:
            np.multiply(w.K, w.r_diag, out=w.KR)  # K R = K_ij R_jj
        matmul(w.KR, w.KT, out=tmp_nn)  # K R K'
        P += tmp_nn  # P = (I-KH) P (I-KH)' + K R K'  (Joseph form)
        return True


def _lu_solve(S: np.ndarray, rhs: np.ndarray, out: np.ndarray) -> None:
    """``S X = rhs`` into ``out`` by LAPACK ``dgesv``: ``np.linalg.solve``'s own routine, without its wrapper.

    ``np.linalg.solve`` is this gufunc under this ``np.errstate`` (LAPACK's "singular" becomes LinAlgError)
    plus 2-3 us of argument conversion the filter does not need (it solves 1,500 times a run, on float64
    arrays it owns). The gufunc is numpy's private ``numpy.linalg._umath_linalg.solve``; without it, the
    public function. ``tests/test_estimator.py`` checks that both give the same bits and the same error.
    """
    if _GESV is None:
        np.copyto(out, np.linalg.solve(S, rhs))
        return
    with np.errstate(call=_singular, invalid="call", over="ignore", divide="ignore", under="ignore"):
        _GESV(S, rhs, out, signature="dd->d")


def _singular(err: str, flag: int) -> None:
    raise np.linalg.LinAlgError("Singular matrix")


def _private_gesv() -> Any:
    """The private solve gufunc of numpy if it is there and answers as ``np.linalg.solve`` does, else None.

    numpy is not pinned: a release that renames it or changes its call falls back to the public function
    instead of failing a run.
    """
    try:
        from numpy.linalg import _umath_linalg

        gesv = _umath_linalg.solve
        S, rhs = np.array([[4.0, 1.0], [1.0, 3.0]]), np.array([[1.0, 0.5], [2.0, -1.0]])
        out = np.empty((2, 2))
        gesv(S, rhs, out, signature="dd->d")
    except Exception:  # pragma: no cover - another numpy
        return None
    return gesv if out.tobytes() == np.linalg.solve(S, rhs).tobytes() else None


_GESV = _private_gesv()


# ----------------------------------------------------------------------------------------------------------
# analysis and benchmark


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
