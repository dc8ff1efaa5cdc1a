"""The correction structures of the thesis (chapter 3), each hooking in exactly where the thesis puts it.

- ``none``: encoder feedback only.
- ``pre_plan`` (3.1): corrects the next target pose before it is planned (``goal`` hook).
- ``joint_traj`` (3.2): corrects the trajectory set-points at 10 Hz (``setpoint`` hook).
- ``joint_loop`` (3.3): the joint controller's feedback is the Kalman-filter estimate (``feedback`` hook).

Strategies see only the nominal model, sensor readings and their own estimator, never the truth.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING

import numpy as np

from igps_cli import estimator as E
from igps_cli.config import ScenarioConfig
from igps_cli.kinematics import Chain, IkSolver, fk, quat_from_matrix
from igps_cli.sensors import EncoderReading, PoseReading, PoseTracker, tick_ns
from igps_cli.world import ARM_JOINTS

if TYPE_CHECKING:
    from igps_cli.runner import Simulation


@dataclass(frozen=True)
class Move:
    """One planned motion: a Cartesian path through ``poses`` or a joint move to ``q_goal``/``poses[-1]``."""

    kind: str  # "cartesian" | "joint"
    index: int
    poses: list[np.ndarray] = field(default_factory=list)
    q_goal: np.ndarray | None = None
    target: np.ndarray | None = None  # the user's target pose (for the target error), 4x4
    #: maps the commanded tool path back onto the user's path (pre_plan's correction E and its frame)
    reference: tuple[np.ndarray, str] | None = None


def build_moves(cfg: ScenarioConfig, chain: Chain, poses: list[np.ndarray], split: bool) -> list[Move]:
    """The scenario's motions: one Cartesian path (or one per waypoint when ``split``), or joint moves."""
    mode = cfg.trajectory.mode
    if mode == "joints":
        return [
            Move("joint", i, q_goal=np.array(q, dtype=float), target=fk(chain, np.array(q, dtype=float)))
            for i, q in enumerate(cfg.trajectory.joints)
        ]
    if mode == "poses":
        return [Move("joint", i, poses=[T], target=T) for i, T in enumerate(poses)]
    if split:
        return [Move("cartesian", i, poses=[T], target=T) for i, T in enumerate(poses)]
    return [Move("cartesian", 0, poses=poses, target=poses[-1])]


class Strategy:
    """Identity hooks: encoder feedback, no correction (the baseline ``none``)."""

    name = "none"
    uses_kf = False

    def __init__(
        self,
        cfg: ScenarioConfig,
        chain: Chain,
        ik: IkSolver,
        tracker: PoseTracker,
        dt_c: float,
        rng: np.random.Generator,
    ) -> None:
        self.cfg = cfg
        self.chain = chain
        self.ik = ik
        self.tracker = tracker
        self.dt_c = dt_c
        self.corrections = 0
        self.ik_failures = 0
        #: time held at rest after each move (part of the motion for the path error)
        self.settle_s = cfg.trajectory.settle_s

    def moves(self, chain: Chain, q_start: np.ndarray, poses: list[np.ndarray]) -> list[Move]:
        """The motions to execute from ``q_start``."""
        return build_moves(self.cfg, chain, poses, split=False)

    def goal(self, move: Move, sim: Simulation) -> Move:
        """Hook before planning a move (pre_plan corrects the target here)."""
        return move

    def setpoint(
        self,
        k: int,
        q_d: np.ndarray,
        qd_d: np.ndarray,
        enc: EncoderReading,
        arrived: list[PoseReading],
        sim: Simulation,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Hook on the trajectory set-point given to the controller (joint_traj corrects it here)."""
        return q_d, qd_d

    def feedback(
        self, k: int, enc: EncoderReading, arrived: list[PoseReading], sim: Simulation
    ) -> tuple[np.ndarray, np.ndarray]:
        """Hook on the controller's feedback signal (joint_loop gives the fused estimate here)."""
        return enc.q, enc.dq

    def after_move(self, move: Move, sim: Simulation) -> None:
        """Hook after a move has settled."""

    def counts(self) -> dict[str, int]:
        """Counters for summary.json."""
        return {"corrections": self.corrections, "ik_failures": self.ik_failures}


class FusionStrategy(Strategy):
    """Common part of joint_traj and joint_loop: IK of every iGPS reading, fused with the encoders."""

    uses_kf = True

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        model = kf_model_for(self.cfg, self.dt_c)
        kf = self.cfg.kf
        igps = self.cfg.sensors.igps
        delay_s = igps.latency_s + igps.ik_delay_s
        self.history = max(2, math.ceil(kf.history_s / self.dt_c))
        self.warnings = E.check_history(kf.history_s, {"igps": delay_s})
        self.kf = E.Estimator(model, history_steps=self.history)
        self.ik_delay_ticks = round(igps.ik_delay_s * self.cfg.sim.physics_hz)
        self._ik_pending: list[tuple[int, int, np.ndarray]] = []  # (available tick, taken tick, q_ik)
        self._enc_hist: list[tuple[int, np.ndarray]] = []
        self.estimate = np.zeros(6)  # replaced once the first encoder reading arrives
        self.started = False
        self._last_step = -1

    def _enc_at(self, tick: int) -> np.ndarray | None:
        """Encoder angles interpolated at a physics tick (readings are at control ticks)."""
        h = self._enc_hist
        for (t0, q0), (t1, q1) in zip(h[:-1], h[1:], strict=True):
            if t0 <= tick <= t1:
                return q0 + (q1 - q0) * ((tick - t0) / max(t1 - t0, 1))
        return None

    def update_estimate(
        self, k: int, enc: EncoderReading, arrived: list[PoseReading], sim: Simulation
    ) -> None:
        """Advance the filter to this control tick and give it the readings that are available now."""
        cpt = sim.cpt
        step = k // cpt
        if not self.started:
            # Start the filter at the first encoder reading (the arm is at rest, the offset unknown).
            self.kf = E.Estimator(replace(self.kf.model, x0=self._x0(enc.q)), history_steps=self.history)
            self.started = True
        if step == self._last_step:
            return
        self._last_step = step
        self.kf.advance(step)
        self._enc_hist.append((enc.taken_tick, enc.q))
        del self._enc_hist[: max(0, len(self._enc_hist) - self.history - 2)]
        self.kf.add("encoder", enc.taken_tick // cpt, enc.q)
        for r in arrived:
            T = self.tracker.to_base(r)
            seed = self._enc_at(r.taken_tick)
            seed = enc.q if seed is None else seed
            q_ik = (
                None
                if r.ik_fails
                else self.ik.solve(T, self.estimate if self.cfg.kf.model == "bias" else seed)
            )
            sim.rec.joint_state(
                "/igps/joints",
                tick_ns(r.taken_tick, sim.physics_hz),
                tick_ns(r.arrival_tick + self.ik_delay_ticks, sim.physics_hz),
                ARM_JOINTS,
                q_ik if q_ik is not None else np.full(6, np.nan),
            )
            if q_ik is None or np.abs(q_ik - seed).max() > 0.2:
                self.ik_failures += 1
                continue
            self._ik_pending.append((r.arrival_tick + self.ik_delay_ticks, r.taken_tick, q_ik))
        ready = [p for p in self._ik_pending if p[0] <= k]
        self._ik_pending = [p for p in self._ik_pending if p[0] > k]
        for _, taken, q_ik in ready:
            j = round(taken / cpt)
            # Move the reading from the instant it was taken to the filter step it is applied at, by the
            # encoders' motion in between (the two clocks do not coincide; at 0.3 rad/s 4 ms is 1 mrad).
            qa, qb = self._enc_at(taken), self._enc_at(j * cpt)
            z = q_ik + (qb - qa) if qa is not None and qb is not None else q_ik
            self.kf.add("igps", min(j, step), z)
        x, _ = self.kf.output()
        self.estimate = x
        ns = tick_ns(k, sim.physics_hz)
        sim.rec.joint_state("/joint_states/estimate", ns, ns, ARM_JOINTS, x)

    def _x0(self, q: np.ndarray) -> np.ndarray:
        n = self.kf.model.n
        return np.concatenate([q, np.zeros(n - 6)])

    def counts(self) -> dict[str, int]:
        """Counters for summary.json, including the filter's per-sensor counts."""
        out = super().counts()
        for sensor, c in self.kf.counts.items():
            for status, v in c.items():
                out[f"kf_{sensor}_{status}"] = v
        return out


class JointTrajCorrection(FusionStrategy):
    """Thesis 3.2 in the converging form (DESIGN.md): c <- c + k (measured offset), q_cmd = q_d + c."""

    name = "joint_traj"

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        jt = self.cfg.joint_traj
        self.every = max(1, round(1.0 / (jt.setpoint_hz * self.dt_c)))
        self.c = np.zeros(6)

    def setpoint(self, k, q_d, qd_d, enc, arrived, sim):
        """Correct the set-point by the accumulated joint error, updated at the set-point rate."""
        self.update_estimate(k, enc, arrived, sim)
        ctick = k // sim.cpt
        if ctick % self.every == 0:
            jt = self.cfg.joint_traj
            if jt.reference == "sensor_offset":
                # What the encoders cannot see: (fused arm angles) - (encoder angles) at the same instant.
                err = offset_error(self.c, self.estimate - enc.q)
            else:
                # Thesis Eq. 3.4 with accumulation: q_d - q_a (includes the controller's tracking lag).
                err = q_d - self.estimate
            self.c = accumulate_correction(self.c, err, jt.gain)
            self.corrections += 1
            ns = tick_ns(k, sim.physics_hz)
            sim.rec.joint_state("/strategy/correction", ns, ns, ARM_JOINTS, self.c)
        return q_d + self.c, qd_d


class JointLoopFeedback(FusionStrategy):
    """Thesis 3.3: the controller closes its loop on the fused estimate instead of the encoders."""

    name = "joint_loop"

    def feedback(self, k, enc, arrived, sim):
        """The fused estimate of the arm's joint angles, velocity from the encoders."""
        self.update_estimate(k, enc, arrived, sim)
        return self.estimate, enc.dq


class PrePlanCorrection(Strategy):
    """Thesis 3.1, Eq. 3.3 in the form that cancels the error: T_cmd,i+1 = E_i^-1 T_d,i+1 (world frame)."""

    name = "pre_plan"

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.E = np.eye(4)
        self.T_cmd: np.ndarray | None = None
        self.settle_s = max(self.settle_s, self.cfg.pre_plan.settle_s)

    def moves(self, chain, q_start, poses):
        """One move per target pose, so there is a settled pose to measure before each next one.

        A Cartesian path becomes targets ``pre_plan.target_spacing_m`` apart along its lines.
        """
        if self.cfg.trajectory.mode == "waypoints":
            poses = _split_lines(fk(chain, q_start), poses, self.cfg.pre_plan.target_spacing_m)
        return build_moves(self.cfg, chain, poses, split=True)

    def goal(self, move, sim):
        """Correct the target pose by the error measured at the previous target."""
        if move.target is None:
            return move
        self.T_cmd = corrected_target(self.E, move.target, self.cfg.pre_plan.error_frame)
        # Until the first measurement the correction is the identity: a joint target stays as given.
        q_goal = move.q_goal if self.corrections == 0 else None
        return replace(
            move, poses=[self.T_cmd], q_goal=q_goal, reference=(self.E, self.cfg.pre_plan.error_frame)
        )

    def after_move(self, move, sim):
        """Measure the settled pose with the iGPS (averaged) and form the error E_i = T_a T_cmd^-1."""
        if self.T_cmd is None:
            return
        T_a = sim.average_igps(self.cfg.pre_plan.average_window_s)
        if T_a is None:
            return  # no line of sight during the window: keep the last correction
        # The robot lands at E T_cmd (world frame) or T_cmd E (tool frame); measured against the corrected
        # command, E is the whole error, so the next command is E^-1 T_d (not T_d E, Eq. 3.3 as printed).
        self.E = pose_error(T_a, self.T_cmd, self.cfg.pre_plan.error_frame)
        self.corrections += 1
        ns = tick_ns(sim.k, sim.physics_hz)
        sim.rec.pose("/strategy/correction", ns, ns, "base", self.E[:3, 3], quat_from_matrix(self.E[:3, :3]))


def kf_model_for(cfg: ScenarioConfig, dt_s: float, x0: np.ndarray | None = None) -> E.KFModel:
    """The scenario's Kalman-filter model (``kf`` section), joint state starting at ``x0`` (default zeros).

    Raises:
        ConfigError: a covariance that is not positive semi-definite or of the wrong size.
    """
    from igps_cli.errors import ConfigError

    kf = cfg.kf
    n = 6
    q0 = np.zeros(n) if x0 is None else np.asarray(x0, dtype=float)
    try:
        if kf.model == "thesis":
            return E.thesis_model(n, kf.q, kf.r_encoder, kf.r_igps, kf.p0, q0, gate_igps=kf.gate_igps)
        if kf.model == "bias":
            return E.bias_model(
                n, kf.q, kf.q_bias, kf.r_encoder, kf.r_igps, kf.p0, 1e-4, q0, gate_igps=kf.gate_igps
            )
        return E.constant_velocity_model(
            n, dt_s, kf.q, kf.r_encoder, kf.r_igps, kf.p0, q0, gate_igps=kf.gate_igps
        )
    except ValueError as e:
        raise ConfigError(f"kf: {e}") from None


def pose_error(T_a: np.ndarray, T_cmd: np.ndarray, frame: str = "world") -> np.ndarray:
    """E with T_a = E T_cmd (world frame) or T_a = T_cmd E (tool frame): thesis Eq. 3.2 made explicit."""
    return T_a @ np.linalg.inv(T_cmd) if frame == "world" else np.linalg.inv(T_cmd) @ T_a


def corrected_target(E: np.ndarray, T_d: np.ndarray, frame: str = "world") -> np.ndarray:
    """The command that lands on T_d under the error E: E^-1 T_d (world) or T_d E^-1 (tool).

    Thesis Eq. 3.3 as printed, T_d E, multiplies by the error instead of its inverse and doubles a
    constant error; this is the form that cancels it (DESIGN.md).
    """
    Einv = np.linalg.inv(E)
    return Einv @ T_d if frame == "world" else T_d @ Einv


def offset_error(c: np.ndarray, offset: np.ndarray) -> np.ndarray:
    """How far the correction c is from cancelling a measured link-minus-motor offset (want c = -offset)."""
    return -offset - c


def accumulate_correction(c: np.ndarray, err: np.ndarray, gain: float) -> np.ndarray:
    """c_i+1 = c_i + k err_i: the converging form of thesis Eq. 3.4-3.5 (k = 1 cancels a constant error)."""
    return c + gain * err


def _split_lines(T0: np.ndarray, poses: list[np.ndarray], spacing_m: float) -> list[np.ndarray]:
    """Target poses at most ``spacing_m`` apart on the straight lines T0 -> poses[0] -> poses[1] ..."""
    from igps_cli.trajectory import interpolate_poses

    out: list[np.ndarray] = []
    prev = T0
    for T in poses:
        out.extend(interpolate_poses(prev, T, spacing_m, rot_step_rad=math.radians(5.0)))
        prev = T
    return out


STRATEGIES: dict[str, type[Strategy]] = {
    "none": Strategy,
    "pre_plan": PrePlanCorrection,
    "joint_traj": JointTrajCorrection,
    "joint_loop": JointLoopFeedback,
}


def make_strategy(
    cfg: ScenarioConfig,
    chain: Chain,
    ik: IkSolver,
    tracker: PoseTracker,
    dt_c: float,
    rng: np.random.Generator,
) -> Strategy:
    """The strategy the scenario names (the config's Literal is the single source of valid names)."""
    return STRATEGIES[cfg.strategy](cfg, chain, ik, tracker, dt_c, rng)
