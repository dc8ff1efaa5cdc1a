"""Error metrics of a run (docs/DESIGN.md "Metrics"), pure functions of arrays, in millimetres and degrees.

- Path error: distance from the true tool position to the nearest point of the path the user asked for
  (the straight lines between the waypoints, or for poses/joints the nominal FK of the uncorrected plan),
  never a corrected command; the runner builds that polyline and logs it as /ee/reference. Ignores lag
  along the path, as the thesis's "error in trajectory" does.
- Tracking error: distance between true and desired tool position at the same instant.
- Target error: at each target after settling, position (mm) and orientation (deg) error.
The same functions serve the runner and ``igps report``, which recomputes them from the log alone.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields

import numpy as np


def nearest_on_polyline(points: np.ndarray, path: np.ndarray, k: int = 6) -> tuple[np.ndarray, np.ndarray]:
    """For each point (N, 3), the nearest point on the polyline ``path`` (M, 3) and the difference vector.

    The k nearest vertices (KD-tree) and the segments on either side of each are searched; exact for a
    polyline whose segments are short next to their distance from other parts of the path.
    """
    from scipy.spatial import cKDTree

    points = np.asarray(points, dtype=float)
    path = np.asarray(path, dtype=float)
    if len(path) == 1:
        nearest = np.broadcast_to(path[0], points.shape).copy()
        return nearest, points - nearest
    k = min(k, len(path))
    _, idx = cKDTree(path).query(points, k=k)
    idx = np.atleast_2d(idx).reshape(len(points), k)
    best = np.full(len(points), np.inf)
    nearest = np.zeros_like(points)
    for start in (idx - 1, idx):
        a_i = np.clip(start, 0, len(path) - 2)
        a = path[a_i]  # (N, k, 3)
        b = path[a_i + 1]
        ab = b - a
        denom = np.maximum(np.einsum("nki,nki->nk", ab, ab), 1e-30)
        t = np.clip(np.einsum("nki,nki->nk", points[:, None, :] - a, ab) / denom, 0.0, 1.0)
        c = a + t[..., None] * ab
        d = np.linalg.norm(points[:, None, :] - c, axis=2)
        j = np.argmin(d, axis=1)
        dj = d[np.arange(len(points)), j]
        better = dj < best
        best = np.where(better, dj, best)
        nearest[better] = c[np.arange(len(points)), j][better]
    return nearest, points - nearest


def polyline(points: np.ndarray) -> np.ndarray:
    """Points (M, 3) less consecutive exact repeats: a held pose adds no segment to a path."""
    keep = np.ones(len(points), dtype=bool)
    keep[1:] = np.any(points[1:] != points[:-1], axis=1)
    return points[keep]


def polyline_length(points: np.ndarray) -> float:
    """The length of a polyline (N, d): the sum of its segments' norms (0 for fewer than two points)."""
    return float(np.linalg.norm(np.diff(points, axis=0), axis=1).sum())


def target_error(
    p_true: np.ndarray, quat_true: np.ndarray, p_target: np.ndarray, quat_target: np.ndarray
) -> tuple[float, float]:
    """Position (mm) and orientation (deg) error at a target, from positions and quaternions (x, y, z, w).

    Quaternions, not matrices, so the same numbers come out of the log (``igps report``).
    """
    pos = float(np.linalg.norm(np.asarray(p_true) - np.asarray(p_target)) * 1e3)
    a, b = np.asarray(quat_true, dtype=float), np.asarray(quat_target, dtype=float)
    dot = abs(float(np.dot(a / np.linalg.norm(a), b / np.linalg.norm(b))))
    return pos, math.degrees(2.0 * math.acos(min(1.0, dot)))


def rms(x: np.ndarray) -> float:
    """Root mean square of all elements; NaN for no samples.

    Not 0.0: no samples means no error was measured, and 0.0 would read as a perfect run. Strict JSON
    writes that NaN as null.
    """
    x = np.asarray(x, dtype=float)
    return float(math.sqrt(np.mean(np.square(x)))) if x.size else math.nan


@dataclass(frozen=True)
class ErrorMetrics:
    """Headline numbers of a run (mm, deg)."""

    path_max_mm: float
    path_rms_mm: float
    path_rms_axis_mm: list[float]
    tracking_max_mm: float
    tracking_rms_mm: float
    target_position_mm: list[float] = field(default_factory=list)
    target_orientation_deg: list[float] = field(default_factory=list)
    target_error_max_mm: float | None = None
    target_error_rms_mm: float | None = None
    samples: int = 0
    #: the path error as the external sensor itself saw it (its readings that arrived while scored, in
    #: the base frame through the calibrated transform): what the thesis's real-UR5 tables measured
    sensor_path_max_mm: float | None = None
    sensor_path_rms_mm: float | None = None
    sensor_samples: int = 0

    def to_dict(self) -> dict:
        """Plain data for summary.json."""
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> ErrorMetrics:
        """Read ``to_dict``'s output back (lists stay lists, so the round trip compares equal)."""
        return cls(**{f.name: d[f.name] for f in fields(cls) if f.name in d})


def error_metrics(
    p_true: np.ndarray,
    p_desired: np.ndarray,
    path: np.ndarray,
    target_position_mm: list[float] | None = None,
    target_orientation_deg: list[float] | None = None,
    sensor_points: np.ndarray | None = None,
) -> ErrorMetrics:
    """Path and tracking errors over the scored samples, plus the target errors measured after settling.

    Args:
        p_true: true tool positions at the scored ticks, shape (N, 3), m.
        p_desired: desired tool positions at the same ticks, shape (N, 3), m.
        path: the user's path polyline, shape (M, 3), m.
        target_position_mm: position error at each target (already measured), mm.
        target_orientation_deg: orientation error at each target, deg.
        sensor_points: the external sensor's positions while scored, shape (K, 3), m (None: not given).
    """
    _, vec = nearest_on_polyline(p_true, path)
    dist_mm = np.linalg.norm(vec, axis=1) * 1e3
    track_mm = np.linalg.norm(p_true - p_desired, axis=1) * 1e3
    tp = list(target_position_mm or [])
    return ErrorMetrics(
        path_max_mm=float(dist_mm.max()) if len(dist_mm) else math.nan,
        path_rms_mm=rms(dist_mm),
        path_rms_axis_mm=[rms(vec[:, i] * 1e3) for i in range(3)],
        tracking_max_mm=float(track_mm.max()) if len(track_mm) else math.nan,
        tracking_rms_mm=rms(track_mm),
        target_position_mm=tp,
        target_orientation_deg=list(target_orientation_deg or []),
        target_error_max_mm=max(tp) if tp else None,
        **_sensor_path(sensor_points, path),
        target_error_rms_mm=rms(np.array(tp)) if tp else None,
        samples=len(dist_mm),
    )


def _sensor_path(points: np.ndarray | None, path: np.ndarray) -> dict:
    """The sensor-measured path error: each reading's distance to the user's path (mm)."""
    if points is None:
        return {}
    points = np.asarray(points, dtype=float).reshape(-1, 3)
    if not len(points):
        return {"sensor_path_max_mm": math.nan, "sensor_path_rms_mm": math.nan, "sensor_samples": 0}
    _, vec = nearest_on_polyline(points, path)
    d_mm = np.linalg.norm(vec, axis=1) * 1e3
    return {
        "sensor_path_max_mm": float(d_mm.max()),
        "sensor_path_rms_mm": rms(d_mm),
        "sensor_samples": len(d_mm),
    }
