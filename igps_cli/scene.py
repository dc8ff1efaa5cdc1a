"""The planning scene: the NOMINAL robot plus static obstacles, used only for collision queries.

The planner must know only what MoveIt would know on the real cell: the nominal URDF and the obstacles,
never the perturbed "true" robot of ``world.py``. So the scene owns its own pybullet DIRECT client and
never steps it; joint states are teleported and only collision detection runs.

Self-collision follows MoveIt's allowed-collision matrix (ACM): every pair of links with collision
geometry is checked except

* *adjacent* pairs: parent/child in the kinematic tree, where links without collision geometry (fixed
  frames such as ``base_link``, ``flange``, ``tool0``) are skipped, so links joined through such a frame
  also count as adjacent, and
* *default* pairs: pairs already in contact at the zero configuration (clipped into the joint limits), as
  MoveIt's setup assistant disables pairs colliding in the default pose.

For ``robots/ur5.urdf`` this gives 6 adjacent pairs (base_link_inertia-shoulder_link, shoulder_link-
upper_arm_link, upper_arm_link-forearm_link, forearm_link-wrist_1_link, wrist_1_link-wrist_2_link,
wrist_2_link-wrist_3_link) and ONE default pair: base_link_inertia-upper_arm_link, whose cylinders are
reported 0.1 mm into each other at q = 0 (designed clearance ~1 mm; the upper arm swings in a plane offset
0.136 m from the base axis, so the pair can never really collide). The home pose
``[0, -1.57, 1.57, -1.57, -1.57, 0]`` has no contact besides adjacent pairs. 14 self pairs are checked.

How a state is checked, and why (measured on this 2-core machine, random UR5 states):

* Self-collision: ``performCollisionDetection`` + one ``getContactPoints(robot, robot)`` call, with the
  ACM applied via ``setCollisionFilterPair``: 18-30 us per state, against 50-80 us for
  ``getClosestPoints`` over the 14 explicit pairs. Every penetration it reports is confirmed with a fresh
  ``getClosestPoints`` on that pair, because Bullet's persistent contact manifolds may keep stale points
  after a teleport; stale points could only make a state look *more* colliding (the fresh closest point
  of every overlapping pair is always added), and 60 000 random-walk states gave the same pairs as fresh
  queries, so the confirmation only removes a theoretical history dependence.
* Obstacles: one fresh ``getClosestPoints(robot, obstacle, margin)`` per obstacle (3-4 us each). The
  manifolds are not used for them because they miss pairs at small positive distances (167 of 3000
  random states were wrongly free with a 15 mm margin), and a margin is always in play while planning.
* Joint states are set with one ``resetJointStatesMultiDof`` call (7 us; six ``resetJointState`` calls
  take 30 us).

Totals per ``is_valid``: 18-22 us for a free state with 0-1 obstacles, 36 us with 5; 50-95 us for a
colliding state (Bullet's penetration depth computation dominates).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np

from igps_cli.world import bullet_stdout_silenced, import_pybullet, urdf_refused

p = import_pybullet()

_SIZE_LEN = {"box": 3, "sphere": 1, "cylinder": 2}
#: Tolerance on the joint limits (rad): the URDF writes pi with 15 digits, users write math.pi.
LIMIT_TOL_RAD = 1e-9
_OBSTACLE_RGBA = (0.8, 0.3, 0.2, 0.6)


@dataclass(frozen=True)
class Obstacle:
    """A static obstacle in the robot base frame (= pybullet world frame, ``base_link`` at the origin).

    Positional order is ``(kind, position, size)``; ``quat_xyzw`` and ``name`` are keyword-only (a
    dataclass cannot put a field without a default after one with a default).

    Attributes:
        kind: ``"box"``, ``"sphere"`` or ``"cylinder"`` (cylinder axis = local z).
        position: Centre of the shape (m).
        size: Box: full extents ``(x, y, z)``; sphere: ``(radius,)``; cylinder: ``(radius, length)`` (m).
        quat_xyzw: Orientation, pybullet order; normalised on construction.
        name: Shown in collision reports; ``""`` reports the obstacle by its index.
    """

    kind: Literal["box", "sphere", "cylinder"]
    position: tuple[float, float, float]
    quat_xyzw: tuple[float, float, float, float] = field(default=(0.0, 0.0, 0.0, 1.0), kw_only=True)
    size: tuple[float, ...]
    name: str = field(default="", kw_only=True)

    def __post_init__(self) -> None:
        """Validate and normalise, so that a scene never holds a shape pybullet would silently mangle."""
        if self.kind not in _SIZE_LEN:
            raise ValueError(f"obstacle kind must be one of {sorted(_SIZE_LEN)}, got {self.kind!r}")
        pos = tuple(float(v) for v in self.position)
        size = tuple(float(v) for v in self.size)
        quat = tuple(float(v) for v in self.quat_xyzw)
        if len(pos) != 3 or not all(math.isfinite(v) for v in pos):
            raise ValueError(f"obstacle position must be 3 finite numbers, got {self.position!r}")
        need = _SIZE_LEN[self.kind]
        if len(size) != need or not all(math.isfinite(v) and v > 0 for v in size):
            raise ValueError(f"a {self.kind} needs {need} positive size value(s), got {self.size!r}")
        norm = math.sqrt(sum(v * v for v in quat)) if len(quat) == 4 else 0.0
        if not (math.isfinite(norm) and norm > 1e-9):
            raise ValueError(
                f"obstacle quat_xyzw must be 4 numbers with a non-zero norm, got {self.quat_xyzw!r}"
            )
        object.__setattr__(self, "position", pos)
        object.__setattr__(self, "size", size)
        object.__setattr__(self, "quat_xyzw", tuple(v / norm for v in quat))

    @property
    def label(self) -> str:
        """Human-readable name for collision reports, e.g. ``box 'table'``."""
        return f"{self.kind} {self.name!r}"


def _create_obstacle_body(ob: Obstacle, client_id: int, visual: bool) -> int:
    """Create one obstacle as a static (mass 0) multibody in ``client_id`` and return its body id."""
    if ob.kind == "box":
        half = [s / 2.0 for s in ob.size]
        col = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=client_id)
        vis_kw: dict = {"halfExtents": half}
    elif ob.kind == "sphere":
        col = p.createCollisionShape(p.GEOM_SPHERE, radius=ob.size[0], physicsClientId=client_id)
        vis_kw = {"radius": ob.size[0]}
    else:
        col = p.createCollisionShape(
            p.GEOM_CYLINDER, radius=ob.size[0], height=ob.size[1], physicsClientId=client_id
        )
        vis_kw = {"radius": ob.size[0], "length": ob.size[1]}
    vis = -1
    if visual:
        geom = {"box": p.GEOM_BOX, "sphere": p.GEOM_SPHERE, "cylinder": p.GEOM_CYLINDER}[ob.kind]
        vis = p.createVisualShape(geom, rgbaColor=_OBSTACLE_RGBA, physicsClientId=client_id, **vis_kw)
    return p.createMultiBody(
        baseMass=0.0,
        baseCollisionShapeIndex=col,
        baseVisualShapeIndex=vis,
        basePosition=list(ob.position),
        baseOrientation=list(ob.quat_xyzw),
        physicsClientId=client_id,
    )


class PlanningScene:
    """Own pybullet DIRECT client with the NOMINAL robot and the obstacles; used only for collision queries.

    Not thread-safe (one pybullet client, joint states are teleported per query). Use as a context
    manager or call :meth:`close`.

    Args:
        urdf_path: The nominal robot (loaded once into this scene's own client, fixed base at the origin).
        obstacles: Static obstacles in the base frame.
        margin_m: Robot-obstacle clearance: a link closer than this to an obstacle counts as a collision.
            It does not apply to self-collision (adjacent-ish UR5 links are designed millimetres apart).
    """

    def __init__(self, urdf_path: Path, obstacles: Sequence[Obstacle] = (), *, margin_m: float = 0.0) -> None:
        self._cid: int | None = None
        urdf_path = Path(urdf_path)
        if not urdf_path.is_file():
            raise FileNotFoundError(f"URDF not found: {urdf_path}")
        if not (math.isfinite(margin_m) and margin_m >= 0.0):
            raise ValueError(f"margin_m must be finite and >= 0, got {margin_m}")
        self._margin = float(margin_m)
        self._obstacles: tuple[Obstacle, ...] = tuple(obstacles)
        self._cid = p.connect(p.DIRECT)
        try:
            self._build(urdf_path)
        except BaseException:
            self.close()
            raise

    # ------------------------------------------------------------------------------------------ build
    def _build(self, urdf_path: Path) -> None:
        cid = self._cid
        try:
            with bullet_stdout_silenced():
                self._robot = p.loadURDF(
                    str(urdf_path), useFixedBase=True, flags=p.URDF_USE_SELF_COLLISION, physicsClientId=cid
                )
        except p.error as e:  # bad input, not a bug
            raise urdf_refused(str(urdf_path), e) from None
        robot = self._robot
        n = p.getNumJoints(robot, physicsClientId=cid)
        infos = [p.getJointInfo(robot, j, physicsClientId=cid) for j in range(n)]
        self._link_names = {-1: p.getBodyInfo(robot, physicsClientId=cid)[0].decode()}
        parent: dict[int, int] = {}
        joints: list[int] = []
        limits: list[tuple[float, float]] = []
        for j, info in enumerate(infos):
            self._link_names[j] = info[12].decode()
            parent[j] = info[16]
            if info[2] in (p.JOINT_REVOLUTE, p.JOINT_PRISMATIC):
                lo, hi = float(info[8]), float(info[9])
                if not lo < hi:
                    raise ValueError(f"joint {info[1].decode()!r} in {urdf_path} has no finite limits")
                joints.append(j)
                limits.append((lo, hi))
        self._joints = joints
        self._joint_names = [infos[j][1].decode() for j in joints]
        self._limits = np.array(limits, dtype=float).reshape(-1, 2)
        self._limits.setflags(write=False)

        geometric = [j for j in range(-1, n) if p.getCollisionShapeData(robot, j, physicsClientId=cid)]
        self._geometric = geometric
        adjacent = self._adjacent_pairs(geometric, parent)
        all_pairs = set(itertools.combinations(sorted(geometric), 2))
        candidates = sorted(all_pairs - adjacent)
        self._set_q(np.clip(np.zeros(len(joints)), self._limits[:, 0], self._limits[:, 1]))
        default = {
            pair for pair in candidates if self._pair_distance(robot, pair[0], robot, pair[1], 0.0) < 0.0
        }
        self.adjacent_pairs: frozenset[tuple[int, int]] = frozenset(adjacent)
        self.default_pairs: frozenset[tuple[int, int]] = frozenset(default)
        self._self_pairs: frozenset[tuple[int, int]] = frozenset(set(candidates) - default)
        for a, b in all_pairs - self._self_pairs:
            p.setCollisionFilterPair(robot, robot, a, b, 0, physicsClientId=cid)

        self._obstacle_ids = [_create_obstacle_body(ob, cid, visual=False) for ob in self._obstacles]
        self._obstacle_index = {bid: i for i, bid in enumerate(self._obstacle_ids)}
        # Obstacles are queried with getClosestPoints (the manifolds miss pairs at small positive
        # distances: 167 of 3000 random states with a 15 mm margin), so keep them out of the collision pass.
        for bid in self._obstacle_ids:
            p.setCollisionFilterGroupMask(bid, -1, 0, 0, physicsClientId=cid)
        lo, hi = self._limits[:, 0] - LIMIT_TOL_RAD, self._limits[:, 1] + LIMIT_TOL_RAD
        self._lo, self._hi = lo.tolist(), hi.tolist()

    @staticmethod
    def _adjacent_pairs(geometric: list[int], parent: dict[int, int]) -> set[tuple[int, int]]:
        """Pairs of geometric links connected through a chain of links without collision geometry."""
        geo = set(geometric)
        nbrs: dict[int, set[int]] = {j: set() for j in [-1, *parent]}
        for child, par in parent.items():
            nbrs[child].add(par)
            nbrs[par].add(child)
        pairs: set[tuple[int, int]] = set()
        for a in geometric:
            seen, stack = {a}, list(nbrs[a])
            while stack:
                b = stack.pop()
                if b in seen:
                    continue
                seen.add(b)
                if b in geo:
                    pairs.add((min(a, b), max(a, b)))
                else:
                    stack.extend(nbrs[b])
        return pairs

    # ------------------------------------------------------------------------------------- lifecycle
    def close(self) -> None:
        """Disconnect the scene's pybullet client (idempotent)."""
        if self._cid is not None:
            try:
                p.disconnect(physicsClientId=self._cid)
            finally:
                self._cid = None

    def __enter__(self) -> PlanningScene:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:  # interpreter shutdown: pybullet may be gone already
            pass

    # ------------------------------------------------------------------------------------ properties
    @property
    def client_id(self) -> int:
        """The scene's own pybullet client (never step it: the runner's nominal dynamics share it)."""
        if self._cid is None:
            raise RuntimeError("PlanningScene is closed")
        return self._cid

    @property
    def dof(self) -> int:
        """Number of movable joints (6 for the UR5)."""
        return len(self._joints)

    @property
    def joint_names(self) -> list[str]:
        """Movable joint names in URDF order."""
        return list(self._joint_names)

    @property
    def joint_limits(self) -> np.ndarray:
        """(dof, 2) lower/upper position limits from the URDF (rad), read-only."""
        return self._limits

    @property
    def obstacles(self) -> tuple[Obstacle, ...]:
        """The obstacles in this scene."""
        return self._obstacles

    @property
    def margin_m(self) -> float:
        """Robot-obstacle clearance that counts as a collision (m)."""
        return self._margin

    @property
    def checked_self_pairs(self) -> list[str]:
        """Self-collision pairs that are checked, as ``"link_a–link_b"`` (the complement of the ACM)."""
        return [self._pair_label(a, b) for a, b in sorted(self._self_pairs)]

    # --------------------------------------------------------------------------------------- queries
    def _set_q(self, q: np.ndarray) -> None:
        # One MultiDof call: 7 us instead of 30 us for six resetJointState calls (also used in _valid).
        p.resetJointStatesMultiDof(
            self._robot, self._joints, [[float(v)] for v in q], physicsClientId=self._cid
        )

    def _check_q(self, q: np.ndarray) -> np.ndarray:
        q = np.asarray(q, dtype=float)
        if q.shape != (len(self._joints),):
            raise ValueError(f"q must have shape ({len(self._joints)},), got {q.shape}")
        return q

    def limit_violations(self, q: np.ndarray) -> list[str]:
        """Joints outside their limits (or not finite), human-readable; empty if all are within."""
        q = self._check_q(q)
        out = []
        for name, v, (lo, hi) in zip(self._joint_names, q, self._limits, strict=True):
            if not math.isfinite(v):
                out.append(f"{name} = {v} is not finite")
            elif v < lo - LIMIT_TOL_RAD or v > hi + LIMIT_TOL_RAD:
                out.append(f"{name} = {v:.4f} rad is outside its limits [{lo:.4f}, {hi:.4f}]")
        return out

    def _pair_distance(self, body_a: int, link_a: int, body_b: int, link_b: int, max_d: float) -> float:
        """Fresh signed distance of two links (``inf`` if farther than ``max_d``)."""
        pts = p.getClosestPoints(
            body_a, body_b, max_d, linkIndexA=link_a, linkIndexB=link_b, physicsClientId=self._cid
        )
        return min((c[8] for c in pts), default=math.inf)

    def is_valid(self, q: np.ndarray) -> bool:
        """True if ``q`` is within the limits, free of self-collision and clear of every obstacle.

        A robot-obstacle distance below margin_m counts as a collision (touching is allowed with margin 0).
        """
        return self._valid(self._check_q(q), self._margin)

    def validity_checker(self, extra_margin_m: float = 0.0) -> Callable[[np.ndarray], bool]:
        """A lean :meth:`is_valid` for planners, optionally with a larger obstacle clearance.

        A planner checks motions at discrete states; between two of them a robot point moves up to about
        ``0.75 m/rad * step``, so keeping that much extra clearance at the checked states keeps the whole
        motion clear. The returned function skips the shape check: pass a float array of shape (dof,).

        Args:
            extra_margin_m: Added to margin_m for robot-obstacle distances (not for self-collision).
        """
        if not (math.isfinite(extra_margin_m) and extra_margin_m >= 0.0):
            raise ValueError(f"extra_margin_m must be finite and >= 0, got {extra_margin_m}")
        limit = self._margin + float(extra_margin_m)
        valid = self._valid
        return lambda q: valid(q, limit)

    def _valid(self, q: np.ndarray, limit: float) -> bool:
        """Core check: obstacles by fresh distance queries, self-collision by one collision pass."""
        for v, lo, hi in zip(q, self._lo, self._hi, strict=True):
            if not lo <= v <= hi:  # also False for NaN
                return False
        cid, robot = self._cid, self._robot
        p.resetJointStatesMultiDof(robot, self._joints, [[float(v)] for v in q], physicsClientId=cid)
        for bid in self._obstacle_ids:
            for c in p.getClosestPoints(robot, bid, limit, physicsClientId=cid):
                if c[8] < limit:
                    return False
        if not self._self_pairs:
            return True
        p.performCollisionDetection(physicsClientId=cid)
        stale: set[tuple[int, int]] = set()  # pairs whose manifold points turned out stale
        for c in p.getContactPoints(bodyA=robot, bodyB=robot, physicsClientId=cid):
            if c[8] >= 0.0:
                continue
            pair = (c[3], c[4]) if c[3] < c[4] else (c[4], c[3])
            if pair not in self._self_pairs or pair in stale:
                continue
            if self._pair_distance(robot, pair[0], robot, pair[1], 0.0) < 0.0:
                return False
            stale.add(pair)
        return True

    def collisions(self, q: np.ndarray) -> list[str]:
        """Every colliding pair at ``q``, human-readable; empty if collision-free.

        Uses fresh explicit-pair distance queries (slower than :meth:`is_valid`, exact), e.g.
        ``"forearm_link–box 'table'"`` or ``"upper_arm_link–wrist_2_link"``. Joint limits are not
        reported here (see :meth:`limit_violations`).
        """
        q = self._check_q(q)
        if not np.all(np.isfinite(q)):
            raise ValueError(f"q must be finite, got {q}")
        robot = self._robot
        self._set_q(q)
        out = [
            self._pair_label(a, b)
            for a, b in sorted(self._self_pairs)
            if self._pair_distance(robot, a, robot, b, 0.0) < 0.0
        ]
        labels = self._link_names
        out += [f"{labels[link]}–{self._obstacle_label(bid)}" for link, bid in self._obstacle_contacts()]
        return out

    def colliding_obstacles(self, q: np.ndarray) -> list[int]:
        """Indices (in the order given) of the obstacles the robot touches at ``q``, as :meth:`collisions`."""
        self._set_q(self._check_q(q))
        return list(dict.fromkeys(self._obstacle_index[bid] for _, bid in self._obstacle_contacts()))

    def _obstacle_contacts(self) -> list[tuple[int, int]]:
        """(robot link, obstacle body) pairs within the margin at the configuration set last."""
        robot, margin = self._robot, self._margin
        return [
            (link, bid)
            for bid in self._obstacle_ids
            for link in self._geometric
            if self._pair_distance(robot, link, bid, -1, margin) < margin
        ]

    def min_obstacle_distance(self, q: np.ndarray, max_distance_m: float = 1.0) -> float:
        """Smallest robot-obstacle distance at ``q`` (m), ``inf`` if none is within ``max_distance_m``."""
        q = self._check_q(q)
        self._set_q(q)
        return min(
            (
                c[8]
                for bid in self._obstacle_ids
                for c in p.getClosestPoints(self._robot, bid, max_distance_m, physicsClientId=self._cid)
            ),
            default=math.inf,
        )

    def first_invalid(self, path: np.ndarray, resolution_rad: float = 0.01) -> int | None:
        """Dense re-check of a joint-space polyline.

        Each segment is split into ``ceil(|dq|_2 / resolution_rad)`` equal steps (the same L2 rule as
        OMPL's discrete motion validator), so no two consecutive checked states are farther apart than
        ``resolution_rad``.

        Args:
            path: (N, dof) joint positions, N >= 1.
            resolution_rad: Largest joint-space (L2) step between checked states.

        Returns:
            The index i of the first segment (rows i -> i+1) containing an invalid state, 0 if the first
            row itself is invalid, or None if every checked state is valid.
        """
        path = np.asarray(path, dtype=float)
        if path.ndim != 2 or path.shape[1] != self.dof or len(path) == 0:
            raise ValueError(f"path must have shape (N, {self.dof}) with N >= 1, got {path.shape}")
        if not (math.isfinite(resolution_rad) and resolution_rad > 0):
            raise ValueError(f"resolution_rad must be > 0, got {resolution_rad}")
        if not self.is_valid(path[0]):
            return 0
        for i in range(len(path) - 1):
            a, b = path[i], path[i + 1]
            steps = max(1, math.ceil(float(np.linalg.norm(b - a)) / resolution_rad))
            for k in range(1, steps + 1):
                if not self.is_valid(a + (b - a) * (k / steps)):
                    return i
        return None

    def first_invalid_row(self, rows: np.ndarray, resolution_rad: float = 0.01) -> int | None:
        """The first invalid row of a densely sampled joint path, its rows checked ``resolution_rad`` apart.

        A path sampled far finer than the resolution (a Cartesian path's IK rows at 1 mm) need not be
        checked at every row: a row is checked whenever the path has gone ``resolution_rad`` (L2, summed
        along the rows) since the last checked one, which keeps :meth:`first_invalid`'s guarantee (no two
        consecutive checked states farther apart) with a fraction of its checks (configs/joint_traj.yaml's
        line: about 150 of 500 rows). A step between two rows longer than that is checked along its length,
        as :meth:`first_invalid` does.

        Returns:
            The index of the first row found invalid (or of the row that ends a long step whose inside is
            invalid), or None if every checked state is valid.
        """
        rows = np.asarray(rows, dtype=float)
        if not self.is_valid(rows[0]):
            return 0
        steps = np.linalg.norm(np.diff(rows, axis=0), axis=1)
        picked = [0]
        since = 0.0  # path length from the last picked row to row i
        for i, step in enumerate(steps.tolist()):
            if since + step > resolution_rad and picked[-1] != i:
                picked.append(i)
                since = 0.0
            since += step
        if picked[-1] != len(rows) - 1:
            picked.append(len(rows) - 1)
        bad = self.first_invalid(rows[picked], resolution_rad)
        return None if bad is None else picked[bad + 1]

    def add_to_world(self, client_id: int) -> list[int]:
        """Create the same obstacles (static, mass 0, with a visual shape) in ANOTHER pybullet client.

        The simulated true world must contain exactly the obstacles the planner avoided.

        Args:
            client_id: A connected pybullet client other than this scene's.

        Returns:
            The new body ids, in the order of :attr:`obstacles`.
        """
        if client_id == self._cid:
            raise ValueError("add_to_world needs another client; the scene already holds its obstacles")
        return [_create_obstacle_body(ob, client_id, visual=True) for ob in self._obstacles]

    # -------------------------------------------------------------------------------------- labels
    def _obstacle_label(self, body_id: int) -> str:
        i = self._obstacle_index[body_id]
        ob = self._obstacles[i]
        return ob.label if ob.name else f"{ob.kind} #{i}"

    def _pair_label(self, a: int, b: int) -> str:
        return f"{self._link_names[a]}–{self._link_names[b]}"
