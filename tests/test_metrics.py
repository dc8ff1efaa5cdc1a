"""Error metrics (docs/DESIGN.md "Metrics") against hand-computed values, each with its arithmetic."""

from __future__ import annotations

import math

import numpy as np
import pytest

from igps_cli.metrics import error_metrics, nearest_on_polyline, rms, target_error

EXACT = 1e-12

#: An L: 1 along x, then 1 along y.
L_PATH = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0]])


def _nearest(points, path):
    nearest, vec = nearest_on_polyline(np.array(points, dtype=float), np.array(path, dtype=float))
    return nearest, vec, np.linalg.norm(vec, axis=1)


# ------------------------------------------------------------------------------------ nearest_on_polyline
@pytest.mark.parametrize(
    ("point", "nearest", "vec", "dist"),
    [
        # interior of the first segment: drop the y offset -> (0.5, 0, 0), |(0, -0.2, 0)| = 0.2
        ((0.5, -0.2, 0.0), (0.5, 0.0, 0.0), (0.0, -0.2, 0.0), 0.2),
        # interior of the second segment, off the plane: (1, 0.5, 0); |(-0.1, 0, 0.3)| = sqrt(0.01 + 0.09)
        # (the first segment is farther: |(0, 0.5, 0.3)| = sqrt(0.34))
        ((0.9, 0.5, 0.3), (1.0, 0.5, 0.0), (-0.1, 0.0, 0.3), math.sqrt(0.1)),
        # outside the corner: both segments clamp to the vertex (1, 0, 0); |(0.3, -0.4, 0)| = 0.5 (3-4-5)
        ((1.3, -0.4, 0.0), (1.0, 0.0, 0.0), (0.3, -0.4, 0.0), 0.5),
        # before the start: clamped to (0, 0, 0), not extended; |(-0.3, 0.4, 0)| = 0.5
        ((-0.3, 0.4, 0.0), (0.0, 0.0, 0.0), (-0.3, 0.4, 0.0), 0.5),
        # past the end: clamped to (1, 1, 0); |(0, 0.6, 0.8)| = 1.0
        ((1.0, 1.6, 0.8), (1.0, 1.0, 0.0), (0.0, 0.6, 0.8), 1.0),
        # on the path: zero
        ((0.25, 0.0, 0.0), (0.25, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0),
    ],
    ids=["interior-1", "interior-2", "vertex", "before-start", "past-end", "on-path"],
)
def test_nearest_point_on_an_l_shaped_polyline(point, nearest, vec, dist):
    n, v, d = _nearest([point], L_PATH)
    assert n[0] == pytest.approx(nearest, abs=EXACT)
    assert v[0] == pytest.approx(vec, abs=EXACT)
    assert d[0] == pytest.approx(dist, abs=EXACT)


def test_many_points_at_once_keep_their_order():
    # the same three cases as above, in one call: distances 0.2, 0.5 (vertex), 1.0 (past the end)
    _, vec, dist = _nearest([(0.5, -0.2, 0.0), (1.3, -0.4, 0.0), (1.0, 1.6, 0.8)], L_PATH)
    assert dist == pytest.approx([0.2, 0.5, 1.0], abs=EXACT)
    assert vec[1] == pytest.approx([0.3, -0.4, 0.0], abs=EXACT)


def test_point_equidistant_from_two_segments():
    # inside the corner at (0.75, 0.25): 0.25 from the x segment (y = 0) and 1 - 0.75 = 0.25 from the
    # y segment (x = 1); either foot point is right, the distance is 0.25 either way
    n, v, d = _nearest([(0.75, 0.25, 0.0)], L_PATH)
    assert d[0] == pytest.approx(0.25, abs=EXACT)
    assert n[0].tolist() in ([0.75, 0.0, 0.0], [1.0, 0.25, 0.0])
    assert v[0] == pytest.approx(np.array([0.75, 0.25, 0.0]) - n[0], abs=EXACT)


def test_single_point_path_is_the_distance_to_that_point():
    # (1, 2, 2) - (1, 0, 0) = (0, 2, 2), |.| = sqrt(8); (4, 0, 0) - (1, 0, 0) = (3, 0, 0), |.| = 3
    n, v, d = _nearest([(1.0, 2.0, 2.0), (4.0, 0.0, 0.0)], [(1.0, 0.0, 0.0)])
    assert n == pytest.approx(np.array([[1.0, 0.0, 0.0]] * 2), abs=EXACT)
    assert v == pytest.approx(np.array([[0.0, 2.0, 2.0], [3.0, 0.0, 0.0]]), abs=EXACT)
    assert d == pytest.approx([math.sqrt(8.0), 3.0], abs=EXACT)


def test_repeated_vertices_act_as_the_segment_between_them():
    # [A, A, B, B] with A = 0, B = (1, 0, 0): the zero-length segments add nothing
    path = [(0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (1.0, 0.0, 0.0), (1.0, 0.0, 0.0)]
    _, v, d = _nearest([(0.5, 0.1, 0.0), (-1.0, 0.0, 0.0), (2.0, 0.0, 0.3)], path)
    assert v == pytest.approx(np.array([[0.0, 0.1, 0.0], [-1.0, 0.0, 0.0], [1.0, 0.0, 0.3]]), abs=EXACT)
    # |(1, 0, 0.3)| = sqrt(1.09)
    assert d == pytest.approx([0.1, 1.0, math.sqrt(1.09)], abs=EXACT)


def test_a_path_of_one_repeated_vertex_is_that_vertex():
    # three copies of (0, 0, 1): (0, 3, 5) - (0, 0, 1) = (0, 3, 4), |.| = 5
    _, v, d = _nearest([(0.0, 3.0, 5.0)], [(0.0, 0.0, 1.0)] * 3)
    assert v[0] == pytest.approx([0.0, 3.0, 4.0], abs=EXACT)
    assert d[0] == pytest.approx(5.0, abs=EXACT)


def test_no_points_give_empty_arrays():
    nearest, vec = nearest_on_polyline(np.zeros((0, 3)), L_PATH)
    assert nearest.shape == (0, 3) and vec.shape == (0, 3)


def test_empty_path_raises_value_error_today():
    # today's behaviour: there is no nearest point of an empty path; numpy's reduction raises ValueError
    with pytest.raises(ValueError):
        nearest_on_polyline(np.zeros((1, 3)), np.zeros((0, 3)))


# ------------------------------------------------------------------------------------------ target_error
def test_target_position_error_is_the_euclidean_distance_in_mm():
    # (3 mm, 4 mm, 0) off -> sqrt(9 + 16) = 5 mm; same orientation -> 0 deg
    pos, rot = target_error([0.403, 0.204, 0.3], [0, 0, 0, 1], [0.4, 0.2, 0.3], [0, 0, 0, 1])
    assert pos == pytest.approx(5.0, abs=1e-9)
    assert rot == pytest.approx(0.0, abs=1e-9)


def test_target_orientation_error_is_the_rotation_angle_in_degrees():
    s = math.sqrt(0.5)
    # 90 deg about z: q = (0, 0, sin 45, cos 45); vs identity, 2 acos(cos 45) = 90 deg
    assert target_error([0, 0, 0], [0, 0, s, s], [0, 0, 0], [0, 0, 0, 1]) == pytest.approx((0.0, 90.0))
    # 180 deg about x: q = (1, 0, 0, 0); 2 acos(0) = 180 deg
    assert target_error([0, 0, 0], [1, 0, 0, 0], [0, 0, 0], [0, 0, 0, 1])[1] == pytest.approx(180.0)
    # 0.5 deg about an arbitrary unit axis: q = (sin 0.25 deg * axis, cos 0.25 deg)
    axis = np.array([1.0, 2.0, 2.0]) / 3.0
    h = math.radians(0.25)
    q = [*(math.sin(h) * axis), math.cos(h)]
    assert target_error([0, 0, 0], q, [0, 0, 0], [0, 0, 0, 1])[1] == pytest.approx(0.5, rel=1e-7)


def test_target_orientation_error_respects_the_quaternion_double_cover_and_scale():
    s = math.sqrt(0.5)
    # q and -q are the same orientation -> 0 deg, not 360 deg
    assert target_error([0, 0, 0], [0, 0, 0, 1], [0, 0, 0], [0, 0, 0, -1])[1] == pytest.approx(0.0, abs=1e-6)
    assert target_error([0, 0, 0], [0, 0, -s, -s], [0, 0, 0], [0, 0, s, s])[1] == pytest.approx(0.0, abs=1e-6)
    # -q90 vs identity is still 90 deg (not 270)
    assert target_error([0, 0, 0], [0, 0, -s, -s], [0, 0, 0], [0, 0, 0, 1])[1] == pytest.approx(90.0)
    # a quaternion that is not unit length is normalised: 2 * identity vs identity -> 0 deg
    assert target_error([0, 0, 0], [0, 0, 0, 2], [0, 0, 0], [0, 0, 0, 1])[1] == pytest.approx(0.0, abs=1e-6)


# ----------------------------------------------------------------------------------------------- RMS
def test_rms_of_known_vectors():
    assert rms(np.array([3.0, 4.0])) == pytest.approx(math.sqrt(12.5), abs=EXACT)  # sqrt((9 + 16) / 2)
    assert rms(np.array([1.0, -1.0, 1.0, -1.0])) == pytest.approx(1.0, abs=EXACT)  # sign does not matter
    assert rms(np.array([2.0])) == pytest.approx(2.0, abs=EXACT)


def test_rms_of_nothing_is_nan():
    # no samples, no RMS: NaN (written as null in summary.json), never a reassuring 0.0
    assert math.isnan(rms(np.array([])))


# ------------------------------------------------------------------------------------------ error_metrics
MM = 1e-3
#: A straight 10 mm path along x.
LINE = np.array([[0.0, 0.0, 0.0], [10.0, 0.0, 0.0]]) * MM


def test_error_metrics_of_a_hand_made_trace():
    desired = np.array([[0, 0, 0], [6, 0, 0], [8, 0, 0], [10, 0, 0]], dtype=float) * MM
    true = np.array([[0, 0, 0], [2, -3, 0], [8, 0, 4], [4, 0, 0]], dtype=float) * MM
    # path error vectors (mm): (0,0,0), (0,-3,0), (0,0,4), (0,0,0) -> distances 0, 3, 4, 0
    # tracking (true - desired, mm): 0, |(-4,-3,0)| = 5, |(0,0,4)| = 4, |(-6,0,0)| = 6
    m = error_metrics(true, desired, LINE, [3.0, 4.0], [0.5, 1.0])
    expected = {
        "path_max_mm": 4.0,  # max(0, 3, 4, 0)
        "path_rms_mm": 2.5,  # sqrt((0 + 9 + 16 + 0) / 4) = sqrt(6.25)
        "path_rms_axis_mm": [0.0, 1.5, 2.0],  # x: 0; y: sqrt(9 / 4); z: sqrt(16 / 4)
        "tracking_max_mm": 6.0,  # max(0, 5, 4, 6)
        "tracking_rms_mm": math.sqrt(77 / 4),  # sqrt((0 + 25 + 16 + 36) / 4)
        "target_position_mm": [3.0, 4.0],
        "target_orientation_deg": [0.5, 1.0],
        "target_error_max_mm": 4.0,  # max(3, 4)
        "target_error_rms_mm": math.sqrt(12.5),  # sqrt((9 + 16) / 2)
        "samples": 4,
        # no sensor readings given: no sensor-measured numbers
        "sensor_path_max_mm": None,
        "sensor_path_rms_mm": None,
        "sensor_samples": 0,
    }
    d = m.to_dict()
    assert set(d) == set(expected)
    for key, value in expected.items():
        assert d[key] == pytest.approx(value, abs=EXACT), key
    assert isinstance(d["samples"], int)


def test_path_error_ignores_lag_along_the_path_but_tracking_does_not():
    # the robot follows the line exactly, 3 mm behind the set-point: path error 0, tracking error 3 mm
    desired = np.array([[3, 0, 0], [5, 0, 0], [7, 0, 0], [10, 0, 0]], dtype=float) * MM
    true = desired - np.array([3.0, 0.0, 0.0]) * MM
    lag = error_metrics(true, desired, LINE)
    assert lag.path_max_mm == pytest.approx(0.0, abs=EXACT)
    assert lag.path_rms_mm == pytest.approx(0.0, abs=EXACT)
    assert lag.tracking_max_mm == pytest.approx(3.0, abs=EXACT)
    assert lag.tracking_rms_mm == pytest.approx(3.0, abs=EXACT)  # sqrt(4 * 9 / 4)
    # on time but 3 mm beside the line: both see 3 mm, all of it in y
    beside = error_metrics(desired + np.array([0.0, 3.0, 0.0]) * MM, desired, LINE)
    assert beside.path_rms_mm == pytest.approx(3.0, abs=EXACT)
    assert beside.tracking_rms_mm == pytest.approx(3.0, abs=EXACT)
    assert beside.path_rms_axis_mm == pytest.approx([0.0, 3.0, 0.0], abs=EXACT)


def test_path_error_is_measured_to_the_path_not_to_the_desired_samples():
    # the path's vertices are 10 mm apart; a true point between them, on the line, is on the path
    m = error_metrics(np.array([[5.0, 0.0, 0.0]]) * MM, np.array([[0.0, 0.0, 0.0]]), LINE)
    assert m.path_max_mm == pytest.approx(0.0, abs=EXACT)
    assert m.tracking_max_mm == pytest.approx(5.0, abs=EXACT)  # |(5, 0, 0)| mm from the set-point


def test_without_targets_the_target_fields_are_empty_and_none():
    m = error_metrics(np.zeros((2, 3)), np.zeros((2, 3)), LINE)
    d = m.to_dict()
    assert d["target_position_mm"] == [] and d["target_orientation_deg"] == []
    assert d["target_error_max_mm"] is None and d["target_error_rms_mm"] is None
    assert d["samples"] == 2


def test_an_empty_trace_gives_no_numbers():
    # no motion samples: NaN (null in summary.json) rather than a reassuring 0.0, and no exception
    m = error_metrics(np.zeros((0, 3)), np.zeros((0, 3)), LINE)
    d = m.to_dict()
    assert d["samples"] == 0
    for key in ("path_max_mm", "path_rms_mm", "tracking_max_mm", "tracking_rms_mm"):
        assert math.isnan(d[key]), key
    assert all(math.isnan(v) for v in d["path_rms_axis_mm"])


def test_the_sensor_measured_path_error_by_hand():
    # Readings beside the y-line at x = 0: 3 mm, 4 mm and on it -> max 4, RMS sqrt((9 + 16 + 0) / 3).
    line = np.array([[0.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    readings = np.array([[0.003, 0.2, 0.0], [0.0, 0.5, 0.004], [0.0, 0.9, 0.0]])
    m = error_metrics(np.zeros((1, 3)), np.zeros((1, 3)), line, sensor_points=readings)
    assert m.sensor_path_max_mm == pytest.approx(4.0, abs=EXACT)
    assert m.sensor_path_rms_mm == pytest.approx(math.sqrt(25 / 3), abs=EXACT)
    assert m.sensor_samples == 3
    # a reading past the end of the path is measured to the end point, not to the infinite line
    past = error_metrics(
        np.zeros((1, 3)), np.zeros((1, 3)), line, sensor_points=np.array([[0.0, 1.003, 0.0]])
    )
    assert past.sensor_path_max_mm == pytest.approx(3.0, abs=EXACT)
    # none arrived while scored: no number, and no pretend zero
    empty = error_metrics(np.zeros((1, 3)), np.zeros((1, 3)), line, sensor_points=np.zeros((0, 3)))
    assert math.isnan(empty.sensor_path_rms_mm) and empty.sensor_samples == 0
