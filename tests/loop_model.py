"""The joint loop linearised: the flexible arm, its drives, the filter's offset path and the controller.

For the design note and the margin test of ``joint_loop``'s controller (``igps_cli.control``). Around a
configuration, for the joints that have a spring:

- the drives: rotors ``J_m`` behind the stable-PD motor servo of ``world.World`` (gains as the runner sets
  them: ``kp = J w^2``, ``kd = 2 z J w`` from the nominal link + rotor inertia, divided by
  ``1 + kd dt / J_m``; the position error is taken one step ahead, so ``kp dt`` adds to the damping);
- the springs ``K``, dampers ``C`` to the links, which move with the true (payload-including) mass matrix
  ``M``: the coupled flexible modes the encoders cannot see. Joint by joint the arm's modes are missed:
  on the physical-like UR5 the shoulder, elbow and wrist share a 5 Hz mode that no single joint has;
- the filter's offset estimate: the springs' deflection seen ``latency_s`` late through a first-order lag
  of the filter's offset time constant;
- the controller at ``control_dt_s``, its output held one period (half a period of delay on average):
  ``theta = r - g b_hat + C(s) (r - q_hat)``, ``C = Kp + 1 / (Ti s)``, ``q_hat = q_m + b_hat`` (the
  estimate) or ``q_m`` (the encoders).

Opened at the motor set-points, ``L = D [(g + C w) F P_delta + C P_m]`` (``w`` 1 on the estimate, 0 on the
encoders). Stability is the generalised Nyquist criterion on ``det(I + L)``; the phase margin is the one
every channel tolerates at once, from the smallest singular value ``a`` of ``I + L``: ``2 asin(a / 2)``.
numpy only; the delays are exact on the frequency grid (no Pade approximation).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class JointLoopModel:
    """The loop of the flexible joints (n of them); SI units, named with them.

    Matrices are (n, n), vectors (n,), in the order of the joints they stand for.
    """

    #: the links' mass matrix about the flexible joints, payload included, rotors excluded (the truth)
    link_mass_matrix_kgm2: np.ndarray
    rotor_inertia_kgm2: np.ndarray
    #: the inertias the drives' gains are set from (the nominal model's diagonal + rotor: no payload)
    servo_inertia_kgm2: np.ndarray
    stiffness_nm_per_rad: np.ndarray
    damping_nms_per_rad: np.ndarray
    servo_bandwidth_hz: float
    servo_damping_ratio: float
    physics_dt_s: float
    control_dt_s: float
    #: from the pose's sampling to the filter's use of it, s
    latency_s: float
    #: the filter's offset time constant, s (an offset step reaches 95 % after about 3 of them)
    filter_time_constant_s: float
    integral_time_s: float | None
    proportional_gain: float
    offset_gain: float
    #: whether the controller's feedback is the estimate (joint_loop) or the encoders (every other)
    on_estimate: bool = True

    def plant(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(P_m, P_delta) at each complex s (m,), (m, n, n) each.

        Motor angles and spring deflections per unit motor set-point.
        """
        s = np.asarray(s, dtype=complex)[:, None, None]
        J = np.asarray(self.servo_inertia_kgm2, dtype=float)
        Jm = np.asarray(self.rotor_inertia_kgm2, dtype=float)
        w = 2 * math.pi * self.servo_bandwidth_hz
        kp, kd = J * w * w, 2 * self.servo_damping_ratio * J * w
        spd = 1.0 / (1.0 + kd * self.physics_dt_s / Jm)
        eye = np.eye(len(J))
        spring = eye * (np.asarray(self.stiffness_nm_per_rad) + s * np.asarray(self.damping_nms_per_rad))
        M = np.asarray(self.link_mass_matrix_kgm2, dtype=float)
        g_link = np.linalg.solve(M * s * s + spring, spring)  # link angles per motor angles
        servo = eye * (Jm * s * s + spd * (kp + (kd + kp * self.physics_dt_s) * s))
        p_m = np.linalg.solve(servo + spring @ (eye - g_link), np.broadcast_to(eye * spd * kp, servo.shape))
        return p_m, (g_link - eye) @ p_m

    def loop(self, s: np.ndarray) -> np.ndarray:
        """The open loop L(s) at each s (m, n, n), opened at the motor set-points (negative feedback)."""
        p_m, p_delta = self.plant(s)
        s = np.asarray(s, dtype=complex)[:, None, None]
        c = self.proportional_gain + (
            0.0 if self.integral_time_s is None else 1.0 / (self.integral_time_s * s)
        )
        f = np.exp(-s * self.latency_s) / (self.filter_time_constant_s * s + 1.0)
        hold = np.exp(-s * self.control_dt_s / 2)
        w = 1.0 if self.on_estimate else 0.0
        return hold * ((self.offset_gain + c * w) * f * p_delta + c * p_m)

    def is_stable(self, f_max_hz: float = 500.0, n: int = 20000) -> bool:
        """Generalised Nyquist: det(I + L) must not encircle 0 (the open loop has no right-half-plane pole).

        The contour runs up the imaginary axis and around the integrators' poles at 0 on a small
        half-circle to the right; beyond ``f_max_hz`` the loop is negligible (|L| -> 0).
        """
        eps = 1e-3
        arc = eps * np.exp(1j * np.linspace(-math.pi / 2, math.pi / 2, 400))
        up = 2j * math.pi * np.logspace(math.log10(eps / (2 * math.pi)), math.log10(f_max_hz), n)
        contour = np.concatenate([np.conj(up[::-1]), arc, up])
        d = np.linalg.det(np.eye(len(self.rotor_inertia_kgm2)) + self.loop(contour))
        winding = (np.unwrap(np.angle(d))[-1] - np.angle(d[0])) / (2 * math.pi)
        return bool(abs(winding) < 0.5)

    def margins(self, f_hz: np.ndarray | None = None) -> Margins:
        """Whether the loop is stable, its crossover, and the phase margin all channels tolerate at once."""
        f = np.logspace(-2, 2.5, 3000) if f_hz is None else np.asarray(f_hz, dtype=float)
        L = self.loop(2j * math.pi * f)
        eye = np.eye(L.shape[-1])
        sigma_min = np.linalg.svd(eye + L, compute_uv=False)[:, -1]
        gain = np.linalg.svd(L, compute_uv=False)[:, 0]
        below = np.nonzero(gain < 1.0)[0]
        a = float(sigma_min.min())
        stable = self.is_stable()
        return Margins(
            stable=stable,
            crossover_hz=float(f[below[0]]) if len(below) else float("nan"),
            phase_margin_deg=math.degrees(2 * math.asin(min(a, 2.0) / 2)) if stable else 0.0,
            return_difference_min=a,
            worst_hz=float(f[int(sigma_min.argmin())]),
            offset_loop_gain_max=float(
                np.linalg.svd(L - self._without_offset(f), compute_uv=False)[:, 0].max()
            ),
        )

    def _without_offset(self, f_hz: np.ndarray) -> np.ndarray:
        from dataclasses import replace

        return replace(self, offset_gain=0.0).loop(2j * math.pi * f_hz)


@dataclass(frozen=True)
class Margins:
    """Stability and margins of a loop."""

    stable: bool
    #: where the largest loop gain falls below one, Hz
    crossover_hz: float
    #: a phase shift every channel can take at once without instability, deg (0 when unstable)
    phase_margin_deg: float
    #: the smallest singular value of I + L over frequency
    return_difference_min: float
    #: the frequency where it is smallest, Hz
    worst_hz: float
    #: the largest gain of the offset feed-forward's own path through the flexible modes
    offset_loop_gain_max: float


def from_scenario(cfg, q: np.ndarray, **changes) -> JointLoopModel:
    """The linearised loop of a scenario's joint_loop at joint angles q: its robot, drives, filter, gains.

    The true mass matrix (payload, no rotors) comes from the true robot built rigid without kinematic
    errors; the filter's offset time constant from ``tune-kf``'s offset response (95 % after 3 of them,
    less the iGPS delay that is in it); the latency is the iGPS's plus its IK delay, dynamic lag and half
    a sampling period. ``changes`` replace fields (detuned variants).
    """
    import tempfile
    from dataclasses import replace
    from pathlib import Path

    from igps_cli import config as C
    from igps_cli.estimation.properties import filter_properties
    from igps_cli.experiments.tuning import sweepable
    from igps_cli.world import KinematicErrors, NominalDynamics, build_true_urdf

    jl = sweepable(C.with_overrides(cfg, {"strategy": "joint_loop"}, f"{cfg.name} (joint_loop)"))
    opts, errs = jl.strategy_options(), cfg.robot.errors
    flex = [i for i, k in enumerate(errs.stiffness_nm_per_rad or []) if k is not None]
    rigid = cfg.robot.model_copy(update={"errors": errs.model_copy(update={"stiffness_nm_per_rad": None})})
    zero = KinematicErrors(np.zeros((6, 3)), np.zeros((6, 3)))
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "rigid.urdf"
        path.write_text(build_true_urdf(cfg.robot.urdf, rigid, zero))
        true_dyn, nominal = NominalDynamics(path), NominalDynamics(cfg.robot.urdf)
        try:
            M = true_dyn.mass_matrix(q)
            m_nominal = nominal.mass_matrix_diagonal(q)
        finally:
            true_dyn.close()
            nominal.close()
    rotor = np.array(errs.rotor_inertia_kgm2)
    igps = cfg.sensors.igps
    latency_s = igps.latency_s + igps.ik_delay_s + igps.dynamic_lag_s + 0.5 / igps.rate_hz
    tau_s = max(filter_properties(jl)["offset_response_s"] - igps.latency_s, 0.0) / 3.0
    model = JointLoopModel(
        link_mass_matrix_kgm2=M[np.ix_(flex, flex)] - np.diag(rotor[flex]),
        rotor_inertia_kgm2=rotor[flex],
        servo_inertia_kgm2=m_nominal[flex] + rotor[flex],
        stiffness_nm_per_rad=np.array([errs.stiffness_nm_per_rad[i] for i in flex]),
        damping_nms_per_rad=np.array([errs.damping_nms_per_rad[i] for i in flex]),
        servo_bandwidth_hz=cfg.controller.servo_bandwidth_hz,
        servo_damping_ratio=cfg.controller.servo_damping_ratio,
        physics_dt_s=1.0 / cfg.sim.physics_hz,
        control_dt_s=1.0 / cfg.controller.rate_hz,
        latency_s=latency_s,
        filter_time_constant_s=tau_s,
        integral_time_s=opts.integral_time_s,
        proportional_gain=opts.proportional_gain,
        offset_gain=opts.offset_gain,
    )
    return replace(model, **changes)
