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

The module is the estimator's bookkeeping: the history ring, the replays, the statuses and counts. The model
it runs is ``igps_cli.estimation.kf_model`` (:class:`KFModel`, validated there), the arithmetic of one
measurement update ``igps_cli.estimation.kernels`` (the fast paths and why they give the same bits).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np

from igps_cli.estimation.kernels import SensorWork, lu_solve
from igps_cli.estimation.kf_model import (
    KFModel,
    SensorModel,
    check_n_joints,
    check_psd,
    initial_state,
    per_joint,
    steady_state_gains,
)

__all__ = [
    "STATUSES",
    "Estimator",
    "KFModel",
    "SensorModel",
    "check_history",
    "check_n_joints",
    "check_psd",
    "history_steps_for",
    "initial_state",
    "per_joint",
    "steady_state_gains",
]

STATUSES: tuple[str, ...] = ("applied", "gated", "downsampled", "rejected_old", "rejected_future")
"""Every status a reading can have; keys of each sensor's entry in :attr:`Estimator.counts`."""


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
        self._work = [SensorWork(s, n) for s in model.sensors]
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
        self._step = 0
        # scratch
        self._tmp_n = np.empty(n)
        self._tmp_nn = np.empty((n, n))
        self._KH = np.empty((n, n))
        self._bind()
        self._counts = {s.name: dict.fromkeys(STATUSES, 0) for s in model.sensors}
        for w in self._work:
            w.counts = self._counts[w.model.name]
        self._last_sensor = self._n_sensors - 1

    def __setstate__(self, state: dict[str, object]) -> None:
        """After a copy or an unpickle: the sensors' views of the state point at the copy's arrays."""
        self.__dict__.update(state)
        self._bind()

    def _bind(self) -> None:
        """Hand every sensor's update the working state and the scratch it changes in place."""
        for w in self._work:
            w.bind(self._x, self._P, self._I, self._tmp_n, self._tmp_nn, self._KH)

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
            self._decide(reading, work.update(z), counts)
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
                    self._decide(reading, work.update(reading.z), work.counts)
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


# The solve's old name here; the solve and its fallback switch (``_GESV``) are the kernel module's.
_lu_solve = lu_solve
