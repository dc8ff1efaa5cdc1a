"""The simulated true world (PyBullet) and the nominal rigid-body dynamics the controller knows.

The true UR5 is the nominal URDF plus an error model: each actuated joint becomes a motor joint (the
encoder sits here, with the rotor's reflected inertia) followed by a passive flexible joint (a spring-damper
standing for the gearbox and link compliance, optionally with backlash), the joint origins are perturbed
(kinematic errors), and a payload hangs at the tool. Only this module and ``scene.py`` import pybullet.
"""

from __future__ import annotations

import ctypes
import math
import os
import sys
import tempfile
import xml.etree.ElementTree as ET
from contextlib import contextmanager
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from igps_cli.config import ErrorModelConfig, RobotConfig
from igps_cli.errors import ConfigError, SimulationError, first_line
from igps_cli.kinematics import JOINT_NAMES, read_urdf, rot_rpy, rpy_from_matrix, transform, urdf_numbers
from igps_cli.tf_tree import LinkTree, urdf_joints

ARM_JOINTS = JOINT_NAMES
TOOL_LINK = "tool0"
#: what build_true_urdf adds per arm joint: the rotor link behind the motor joint, the spring joint after it
ROTOR_SUFFIX = "_rotor"
FLEX_SUFFIX = "_flex"
#: the payload's link and the fixed joint that holds it at tool0
PAYLOAD_LINK = "payload"
PAYLOAD_JOINT = "tool0-payload"


@contextmanager
def bullet_stdout_silenced():
    """Bullet prints b3Warnings to C-level stdout while loading; keep the CLI's stdout machine-readable.

    Its fd 1 goes to /dev/null meanwhile. libc buffers stdout when it is a pipe, so both buffers are
    flushed before fd 1 is restored, or the text would leak out later.
    """
    try:
        saved = os.dup(1)
    except OSError:  # no fd 1 (daemonised): nothing to protect
        yield
        return
    try:
        sys.stdout.flush()
        with open(os.devnull, "w") as devnull:
            os.dup2(devnull.fileno(), 1)
            yield
    finally:
        try:
            ctypes.CDLL(None).fflush(None)
        except (OSError, AttributeError):
            pass
        os.dup2(saved, 1)
        os.close(saved)


def import_pybullet():
    """pybullet, with the build-time banner its C extension prints on stderr at import silenced.

    The banner would land in every command's output (inside a progress line on a terminal) and in every
    pool worker's. Only the import itself is silenced: pybullet's later messages go where they went.
    """
    if "pybullet" in sys.modules:
        return sys.modules["pybullet"]
    try:
        saved = os.dup(2)
    except OSError:  # no fd 2: nothing to protect
        import pybullet

        return pybullet
    try:
        sys.stderr.flush()
        with open(os.devnull, "w") as devnull:
            os.dup2(devnull.fileno(), 2)
            import pybullet
    finally:
        os.dup2(saved, 2)
        os.close(saved)
    return pybullet


@dataclass(frozen=True)
class KinematicErrors:
    """Per-joint perturbation of the joint origins: translation (m) and rotation (rad, roll-pitch-yaw)."""

    offset_m: np.ndarray  # (6, 3)
    offset_rad: np.ndarray  # (6, 3)


def sample_kinematic_errors(cfg: ErrorModelConfig, rng: np.random.Generator) -> KinematicErrors:
    """Given offsets plus seeded Gaussian ones (sigma per component); the same seed gives the same robot."""
    off_m = np.array(cfg.origin_offset_mm, dtype=float) * 1e-3 if cfg.origin_offset_mm else np.zeros((6, 3))
    off_r = (
        np.radians(np.array(cfg.origin_offset_deg, dtype=float))
        if cfg.origin_offset_deg
        else np.zeros((6, 3))
    )
    # Draw both always, so changing one sigma does not reshuffle the other.
    draw_m = rng.normal(0.0, 1.0, (6, 3))
    draw_r = rng.normal(0.0, 1.0, (6, 3))
    return KinematicErrors(
        offset_m=off_m + draw_m * cfg.origin_sigma_mm * 1e-3,
        offset_rad=off_r + draw_r * math.radians(cfg.origin_sigma_deg),
    )


def build_true_urdf(nominal: Path, robot: RobotConfig, errors: KinematicErrors) -> str:
    """URDF text of the true robot: nominal + kinematic errors + flexible joints + payload."""
    root = read_urdf(nominal)  # its numbers checked, as the controller's model's are (load_chain)
    stiffness = robot.errors.stiffness_nm_per_rad or [None] * 6
    joints = {j.get("name"): j for j in root.findall("joint")}
    for i, name in enumerate(ARM_JOINTS):
        joint = joints.get(name)
        if joint is None:
            raise SimulationError(f"{nominal}: joint '{name}' not found (igps drives a UR5-like 6R arm)")
        origin = joint.find("origin")
        if origin is None:
            origin = ET.SubElement(joint, "origin")
        xyz = np.array([float(v) for v in origin.get("xyz", "0 0 0").split()])
        rpy = [float(v) for v in origin.get("rpy", "0 0 0").split()]
        T = transform(rot_rpy(*rpy), xyz) @ transform(rot_rpy(*errors.offset_rad[i]), errors.offset_m[i])
        origin.set("xyz", urdf_numbers(T[:3, 3]))
        origin.set("rpy", urdf_numbers(rpy_from_matrix(T[:3, :3])))
        dyn = joint.find("dynamics")
        if dyn is not None:
            joint.remove(dyn)
        child = joint.find("child")
        axis = joint.find("axis")
        axis_xyz = axis.get("xyz", "1 0 0") if axis is not None else "1 0 0"
        a = np.array([float(v) for v in axis_xyz.split()])
        a = a / np.linalg.norm(a)
        J = robot.errors.rotor_inertia_kgm2[i]
        # Rotor: its reflected inertia about the axis. A rigid body must satisfy the triangle inequality
        # (pybullet zeroes the tensor otherwise), so it gets a disk's J/2 (+1 %) across the axis as well.
        I_r = J * np.outer(a, a) + 0.505 * J * (np.eye(3) - np.outer(a, a))
        rotor = ET.SubElement(root, "link", name=name + ROTOR_SUFFIX)
        inertial = ET.SubElement(rotor, "inertial")
        ET.SubElement(inertial, "origin", xyz="0 0 0", rpy="0 0 0")
        ET.SubElement(inertial, "mass", value="0.01")
        ET.SubElement(
            inertial,
            "inertia",
            ixx=f"{I_r[0, 0]:.9g}",
            ixy=f"{I_r[0, 1]:.9g}",
            ixz=f"{I_r[0, 2]:.9g}",
            iyy=f"{I_r[1, 1]:.9g}",
            iyz=f"{I_r[1, 2]:.9g}",
            izz=f"{I_r[2, 2]:.9g}",
        )
        link_name = child.get("link")
        child.set("link", rotor.get("name"))
        # A rigid joint keeps its rotor, fixed to the link; a flexible one gets the spring joint after it.
        rigid = stiffness[i] is None
        flex = ET.SubElement(root, "joint", name=name + FLEX_SUFFIX, type="fixed" if rigid else "continuous")
        ET.SubElement(flex, "parent", link=rotor.get("name"))
        ET.SubElement(flex, "child", link=link_name)
        ET.SubElement(flex, "origin", xyz="0 0 0", rpy="0 0 0")
        if not rigid:
            ET.SubElement(flex, "axis", xyz=axis_xyz)
    _add_payload(root, robot)
    return ET.tostring(root, encoding="unicode")


#: the link and joint ``_add_payload`` adds (a calibrated model carries those it was calibrated with)
PAYLOAD_ELEMENTS = (PAYLOAD_LINK, PAYLOAD_JOINT)


def nominal_with_payload_urdf(nominal: Path, robot: RobotConfig) -> str:
    """URDF text of a model with the scenario's payload at the tool: what a calibration knows of the load.

    The payload is attached exactly as on the true robot, so a gravity model built from it sees the same
    load; the arm's geometry and masses stay the model's own.
    """
    root = read_urdf(nominal)
    # A model calibrated before carries the payload it was calibrated with: this one replaces it.
    for el in root.findall("link") + root.findall("joint"):
        if el.get("name") in PAYLOAD_ELEMENTS:
            root.remove(el)
    _add_payload(root, robot)
    return ET.tostring(root, encoding="unicode")


def _add_payload(root: ET.Element, robot: RobotConfig) -> None:
    if robot.payload_kg > 0:
        payload = ET.SubElement(root, "link", name=PAYLOAD_LINK)
        inertial = ET.SubElement(payload, "inertial")
        ET.SubElement(inertial, "origin", xyz=urdf_numbers(robot.payload_com_m), rpy="0 0 0")
        ET.SubElement(inertial, "mass", value=f"{robot.payload_kg:.9g}")
        # A 10 cm solid sphere of that mass: enough inertia to be physical, small next to the arm's.
        i = 0.4 * robot.payload_kg * 0.05**2
        ET.SubElement(
            inertial, "inertia", ixx=f"{i:.9g}", ixy="0", ixz="0", iyy=f"{i:.9g}", iyz="0", izz=f"{i:.9g}"
        )
        fixed = ET.SubElement(root, "joint", name=PAYLOAD_JOINT, type="fixed")
        ET.SubElement(fixed, "parent", link=TOOL_LINK)
        ET.SubElement(fixed, "child", link=PAYLOAD_LINK)
        ET.SubElement(fixed, "origin", xyz="0 0 0", rpy="0 0 0")


def true_link_tree(urdf_text: str) -> LinkTree:
    """The true robot's link frames as the log's tf tree, from the URDF text :func:`build_true_urdf` made.

    The tree is the robot the world simulates, not the controller's model: the joint origins carry the
    kinematic errors, and each arm joint turns by its link-side angle (motor angle plus spring deflection,
    the angle ``/joint_states/true`` logs), so its tool0 is the world's true tool pose. The frames keep the
    URDF's link names. A motor joint and the spring joint behind it (same axis, no offset between them)
    are one edge, from the motor joint's parent to the spring's child; the rotor links and the payload,
    bodies only the simulation has, are left out.
    """
    joints = urdf_joints(ET.fromstring(urdf_text))
    springs = {j.name: j for j in joints if j.name.endswith(FLEX_SUFFIX)}
    kept = []
    for j in joints:
        if j.name in springs and j.name[: -len(FLEX_SUFFIX)] in ARM_JOINTS or j.name == PAYLOAD_JOINT:
            continue
        if j.name in ARM_JOINTS:
            j = replace(j, child=springs[j.name + FLEX_SUFFIX].child)
        kept.append(j)
    return LinkTree(kept, ARM_JOINTS)


def _load(p, client: int, urdf_text: str, flags: int, what: str) -> int:
    """Load URDF text into ``client``; ``what`` names where it came from, for the user.

    Raises:
        ConfigError: PyBullet's parser refuses it (two links of one name, say), which ``load_chain`` and
            the scenario's checks let pass: bad input, not a bug.
    """
    # pybullet caches URDFs by path within a connection: always load from a fresh, unique file.
    fd, path = tempfile.mkstemp(prefix="igps-", suffix=".urdf")
    try:
        with os.fdopen(fd, "w") as f:
            f.write(urdf_text)
        with bullet_stdout_silenced():
            return p.loadURDF(path, useFixedBase=True, flags=flags, physicsClientId=client)
    except p.error as e:
        raise urdf_refused(what, e) from None
    finally:
        os.unlink(path)


def urdf_refused(what: str, e: Exception) -> ConfigError:
    """PyBullet's parser refused a URDF that ``load_chain`` and the scenario's checks let pass: bad input."""
    return ConfigError(f"{what}: PyBullet cannot load this URDF ({first_line(str(e))})")


class World:
    """The true robot in its own PyBullet DIRECT client, stepped at the physics rate with explicit torques."""

    def __init__(
        self,
        nominal_urdf: Path,
        robot: RobotConfig,
        errors: KinematicErrors,
        physics_hz: float,
        solver_iterations: int = 50,
    ) -> None:
        p = import_pybullet()

        self._p = p
        self.client = p.connect(p.DIRECT)
        self.dt_s = 1.0 / physics_hz
        p.setGravity(0, 0, -9.81, physicsClientId=self.client)
        p.setPhysicsEngineParameter(
            fixedTimeStep=self.dt_s,
            numSolverIterations=solver_iterations,
            numSubSteps=0,
            physicsClientId=self.client,
        )
        self.urdf_text = build_true_urdf(nominal_urdf, robot, errors)
        self.body = _load(
            p, self.client, self.urdf_text, p.URDF_USE_INERTIA_FROM_FILE, f"robot.urdf: {nominal_urdf}"
        )
        index = {}
        for j in range(p.getNumJoints(self.body, physicsClientId=self.client)):
            info = p.getJointInfo(self.body, j, physicsClientId=self.client)
            index[info[1].decode()] = j
            index["link:" + info[12].decode()] = j
        self.motor_ids = [index[n] for n in ARM_JOINTS]
        stiffness = robot.errors.stiffness_nm_per_rad or [None] * 6
        #: which arm joints have a spring, and the pybullet ids of those springs
        self.flex_axes = [i for i in range(6) if stiffness[i] is not None]
        self.flex_ids = [index[ARM_JOINTS[i] + FLEX_SUFFIX] for i in self.flex_axes]
        self.flexible = bool(self.flex_axes)
        self.all_ids = self.motor_ids + self.flex_ids
        self.tool_link = index["link:" + TOOL_LINK]
        self.stiffness = [float(stiffness[i]) for i in self.flex_axes]
        self.damping = [robot.errors.damping_nms_per_rad[i] for i in self.flex_axes]
        self.half_backlash = [robot.errors.backlash_rad[i] / 2.0 for i in self.flex_axes]
        for link in range(-1, p.getNumJoints(self.body, physicsClientId=self.client)):
            # pybullet's default link damping would be an unmodelled drag; the damping here is explicit.
            p.changeDynamics(
                self.body,
                link,
                linearDamping=0.0,
                angularDamping=0.0,
                jointDamping=0.0,
                physicsClientId=self.client,
            )
        # The default velocity motors hold the arm; torque control needs them off.
        p.setJointMotorControlArray(
            self.body,
            self.all_ids,
            p.VELOCITY_CONTROL,
            forces=[0.0] * len(self.all_ids),
            physicsClientId=self.client,
        )
        self._tau = [0.0] * len(self.all_ids)
        # Bound once: step() runs a thousand times a simulated second.
        self._get_states, self._set_torques = p.getJointStates, p.setJointMotorControlArray
        self._step_simulation, self._torque_mode = p.stepSimulation, p.TORQUE_CONTROL
        self._states: tuple | None = None
        self.set_servo_gains(np.zeros(6), np.zeros(6), np.full(6, 1e9))
        self.command(np.zeros(6), np.zeros(6), np.zeros(6))

    def close(self) -> None:
        """Disconnect the physics client."""
        if self.client is not None:
            self._p.disconnect(physicsClientId=self.client)
            self.client = None

    def __enter__(self) -> World:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def reset(self, q: np.ndarray, deflection: np.ndarray | None = None) -> None:
        """Teleport the arm to motor angles q (rad) with the given spring deflection, at rest."""
        for i, j in enumerate(self.motor_ids):
            self._p.resetJointState(self.body, j, float(q[i]), 0.0, physicsClientId=self.client)
        for i, j in zip(self.flex_axes, self.flex_ids, strict=True):
            d = 0.0 if deflection is None else float(deflection[i])
            self._p.resetJointState(self.body, j, d, 0.0, physicsClientId=self.client)
        self._states = None

    def set_servo_gains(
        self, kp: np.ndarray, kd: np.ndarray, effort_limits: np.ndarray, hf_inertia: np.ndarray | None = None
    ) -> None:
        """Gains of the joint drives' motor-side servo (N m/rad, N m s/rad) and their torque limits (N m).

        ``hf_inertia`` (kg m^2) is what each motor moves at high frequency (its rotor, when a spring decouples
        the link). The servo is evaluated in the stable-PD form (Tan, Liu and Turk 2011): position and
        velocity errors are taken one step ahead, which divides the PD torque by 1 + kd dt / J. A real
        drive's current and velocity loops run at many kHz; an explicit PD sampled at the physics rate on a
        light rotor would chatter or diverge instead.
        """
        J = np.full(6, np.inf) if hf_inertia is None else np.asarray(hf_inertia, dtype=float)
        # Python floats, not numpy scalars: step() does scalar arithmetic on them a thousand times a
        # simulated second, and float64 arithmetic is the same IEEE operation either way.
        self._kp, self._kd, self._effort = kp.tolist(), kd.tolist(), effort_limits.tolist()
        self._spd = (1.0 / (1.0 + kd * self.dt_s / J)).tolist()

    def command(self, theta_set: np.ndarray, dtheta_set: np.ndarray, tau_ff: np.ndarray) -> None:
        """New set-point for the drives, from the joint controller: held (with velocity) until the next."""
        self._set_q, self._set_dq = np.asarray(theta_set).tolist(), np.asarray(dtheta_set).tolist()
        self._tau_ff = np.asarray(tau_ff).tolist()
        self._set_age = 0

    def step_bare(self, n: int) -> None:
        """``n`` physics steps with no drives or springs acting: the floor a run's cost is measured on."""
        for _ in range(n):
            self._p.stepSimulation(physicsClientId=self.client)
        self._states = None

    def step(self) -> None:
        """One physics step.

        The drives close a motor-side PD loop at the physics rate around the controller's set-point (held
        with its velocity: first-order hold), as a UR joint drive does inside the 125 Hz interface; the
        spring-damper torques of the flexible joints are recomputed every step.
        """
        tau = self._tau
        st = self._joint_states()
        dt = self.dt_s
        self._set_age += 1
        h = self._set_age * dt  # the stable-PD form compares the state one step ahead
        kp, kd, spd, effort = self._kp, self._kd, self._spd, self._effort
        set_q, set_dq, tau_ff = self._set_q, self._set_dq, self._tau_ff
        for i in range(6):
            x, v = st[i][0], st[i][1]
            pd = kp[i] * (set_q[i] + set_dq[i] * h - x - dt * v) + kd[i] * (set_dq[i] - v)
            t = tau_ff[i] + pd * spd[i]
            lim = effort[i]
            tau[i] = lim if t > lim else (-lim if t < -lim else t)
        if self.flexible:
            stiffness, damping, half_backlash = self.stiffness, self.damping, self.half_backlash
            for i in range(len(self.flex_ids)):
                x, v = st[6 + i][0], st[6 + i][1]
                hb = half_backlash[i]
                # Dead band of the gearbox: no spring torque inside +-backlash/2.
                dz = x - hb if x > hb else (x + hb if x < -hb else 0.0)
                tau[6 + i] = -stiffness[i] * dz - damping[i] * v
        self._set_torques(self.body, self.all_ids, self._torque_mode, forces=tau, physicsClientId=self.client)
        self._step_simulation(physicsClientId=self.client)
        self._states = None

    def _joint_states(self) -> tuple:
        """The state of every motor and spring joint, read once per physics step and shared.

        The state only changes in stepSimulation and reset, which drop it, so the control tick's motor
        state, deflection and the next step's torques all come from one getJointStates call.
        """
        st = self._states
        if st is None:
            st = self._states = self._get_states(self.body, self.all_ids, physicsClientId=self.client)
        return st

    def motor_state(self) -> tuple[np.ndarray, np.ndarray]:
        """Motor-side angles and velocities (what ideal encoders read), rad and rad/s."""
        st = self._joint_states()[:6]
        return np.array([s[0] for s in st]), np.array([s[1] for s in st])

    def deflection(self) -> np.ndarray:
        """Spring deflection per joint (rad); zeros for a rigid robot."""
        out = np.zeros(6)
        if self.flexible:
            st = self._joint_states()[6:]
            out[self.flex_axes] = [s[0] for s in st]
        return out

    def tool_pose(self) -> np.ndarray:
        """True tool0 pose in the base frame (4x4), fresh forward kinematics."""
        ls = self._p.getLinkState(
            self.body, self.tool_link, computeForwardKinematics=1, physicsClientId=self.client
        )
        m, p = self._p.getMatrixFromQuaternion(ls[5]), ls[4]  # one array built from floats: 1.5 us, not 4
        return np.array(
            (
                (m[0], m[1], m[2], p[0]),
                (m[3], m[4], m[5], p[1]),
                (m[6], m[7], m[8], p[2]),
                (0.0, 0.0, 0.0, 1.0),
            )
        )

    def contacts_with(self, bodies: list[int]) -> int:
        """Number of contact points between the robot and the given bodies after the last step."""
        return sum(len(self._p.getContactPoints(self.body, b, physicsClientId=self.client)) for b in bodies)


class NominalDynamics:
    """Rigid-body inverse dynamics of the NOMINAL model (what the controller believes).

    In its own client, or in a given one (``client``: the planning scene's, which never steps, saving a
    connection per run, about a tenth of a run's set-up). There its model takes no part in collision
    queries, and the client stays its owner's to disconnect. ``urdf_text`` replaces the file's text (a
    model with a payload added).
    """

    def __init__(self, nominal_urdf: Path, urdf_text: str | None = None, client: int | None = None) -> None:
        p = import_pybullet()

        self._p = p
        self._owns_client = client is None
        self.client = p.connect(p.DIRECT) if client is None else client
        p.setGravity(0, 0, -9.81, physicsClientId=self.client)
        text = nominal_urdf.read_text() if urdf_text is None else urdf_text
        self.body = _load(p, self.client, text, p.URDF_USE_INERTIA_FROM_FILE, str(nominal_urdf))
        if not self._owns_client:
            for link in range(-1, p.getNumJoints(self.body, physicsClientId=self.client)):
                p.setCollisionFilterGroupMask(self.body, link, 0, 0, physicsClientId=self.client)

    def inverse_dynamics(self, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray) -> np.ndarray:
        """Joint torques (N m) of the rigid nominal model: M(q) ddq + C(q, dq) dq + g(q)."""
        # Lists only: pybullet's inverse dynamics segfaults on numpy arrays.
        tau = self._p.calculateInverseDynamics(
            self.body, q.tolist(), dq.tolist(), ddq.tolist(), physicsClientId=self.client
        )
        return np.array(tau)

    def mass_matrix_diagonal(self, q: np.ndarray) -> np.ndarray:
        """Diagonal of the nominal joint-space mass matrix M(q) (kg m^2): each drive's link inertia."""
        return self.mass_matrix(q).diagonal()

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """The joint-space mass matrix M(q) (kg m^2, one row per movable joint of the loaded model)."""
        return np.array(self._p.calculateMassMatrix(self.body, q.tolist(), physicsClientId=self.client))

    def close(self) -> None:
        """Disconnect the physics client, if it is this model's own."""
        if self.client is not None:
            if self._owns_client:
                self._p.disconnect(physicsClientId=self.client)
            self.client = None
