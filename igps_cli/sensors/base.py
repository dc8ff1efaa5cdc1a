"""What every sensor shares: readings stamped with integer ticks, a schedule, and the queue in flight.

Every reading carries the physics tick it was taken at and the tick it becomes available to the
controller (latency), so delays are explicit and integer. Noise comes from the sensor's own seeded
generator: changing one sensor's settings never reshuffles another's noise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from fractions import Fraction
from typing import Any, ClassVar, Protocol

import numpy as np


@dataclass(frozen=True)
class EncoderReading:
    """Motor-side joint angles (rad) and velocities (rad/s)."""

    taken_tick: int
    arrival_tick: int
    q: np.ndarray
    dq: np.ndarray


@dataclass(frozen=True)
class PoseReading:
    """A tool pose measured in the sensor's own world frame (4x4)."""

    taken_tick: int
    arrival_tick: int
    T_sensor: np.ndarray
    #: a simulated IK failure is due on this reading (faults.ik_failure_rate)
    ik_fails: bool = False


@dataclass(frozen=True)
class ArrivedPose:
    """A pose reading as the controller has it: its stamp, its arrival and the pose in the robot base frame.

    ``stamp_tick`` is when the controller is told the reading was taken: the sampling time only with a
    time-synchronised chain, otherwise its arrival (the thesis's tf). The base-frame pose goes through the
    *calibrated* sensor->base transform (what the controller believes), never the true one: this is all a
    strategy or the estimator ever sees of the external sensor.
    """

    stamp_tick: int
    arrival_tick: int
    T_base: np.ndarray
    ik_fails: bool = False


class Probe(Protocol):
    """The true state a sensor samples (only the runner builds one, from the world)."""

    def motor_state(self) -> tuple[np.ndarray, np.ndarray]:
        """Motor-side joint angles (rad) and velocities (rad/s), shape (6,) each."""

    def tool_pose(self) -> np.ndarray:
        """True tool pose in the base frame, 4x4."""


def tick_ns(tick: int, physics_hz: int) -> int:
    """The time of a physics tick in integer nanoseconds (the log's clock; never accumulated floats)."""
    return tick * 1_000_000_000 // physics_hz


def schedule(rate_hz: float, physics_hz: float, n_ticks: int) -> np.ndarray:
    """Physics ticks at which a sensor of ``rate_hz`` takes a reading: ceil(n * physics_hz / rate_hz).

    Exact rational arithmetic: a 30 Hz sensor on a 1 kHz clock alternates 33/34-tick gaps, never drifts.
    """
    ratio = Fraction(physics_hz).limit_denominator(10**6) / Fraction(rate_hz).limit_denominator(10**6)
    n = int(n_ticks / ratio) + 2
    num, den = ratio.numerator, ratio.denominator
    if n * num < 2**62:  # ceil(i num / den) in int64 without overflow: whole-array integer division
        ticks = -((np.arange(n, dtype=np.int64) * -num) // den)
    else:
        ticks = np.array([math.ceil(i * ratio) for i in range(n)], dtype=np.int64)
    return ticks[ticks < n_ticks]


def _arrival_tick(reading: Any) -> int:
    return reading.arrival_tick


class Sensor:
    """One sensor: when it samples, what it reads, and the readings taken but not yet delivered.

    Subclasses set ``name`` (the scenario's ``sensors.<name>`` key and the filter's sensor name) and
    implement :meth:`due` and :meth:`sample`.
    """

    name: ClassVar[str]
    #: True: read at the control tick, before the control law acts (a drive reads its own encoder at the
    #: start of its cycle). False: read at its own physics ticks, between control ticks (an external sensor
    #: runs on its own clock; what it takes during a period is delivered at a later control tick).
    with_controller: ClassVar[bool] = False

    def __init__(self) -> None:
        self.in_flight: list[Any] = []
        self.taken = 0
        self.lost = 0

    def due(self, tick: int) -> bool:
        """Whether the sensor takes a reading at this physics tick."""
        raise NotImplementedError

    def sample(self, tick: int, probe: Probe) -> Any | None:
        """A reading of the true state taken now (None: lost, e.g. no line of sight)."""
        raise NotImplementedError

    def take(self, tick: int, probe: Probe) -> None:
        """Take a reading now and put it in flight."""
        reading = self.sample(tick, probe)
        if reading is None:
            self.lost += 1
            return
        self.taken += 1
        self.in_flight.append(reading)

    def deliver(self, tick: int) -> list[Any]:
        """The readings that have arrived by ``tick``, in order of arrival (they leave the queue)."""
        flight = self.in_flight
        for r in flight:  # most ticks nothing has arrived: one look at each reading, no sort
            if r.arrival_tick <= tick:
                break
        else:
            return []
        if len(flight) == 1:  # the usual case when one has: no sort, no second pass
            self.in_flight = []
            return flight
        arrived = sorted((r for r in flight if r.arrival_tick <= tick), key=_arrival_tick)
        if arrived:
            self.in_flight = [r for r in flight if r.arrival_tick > tick]
        return arrived

    def counts(self) -> dict[str, int]:
        """Counters for summary.json, prefixed with the sensor's name."""
        return {f"{self.name}_readings": self.taken}
