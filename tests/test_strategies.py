"""The correction structures: the bias-cancellation algebra, and end-to-end runs of each strategy."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import IDEAL_IGPS, SHORT, write_yaml

from igps_cli.config import load_config
from igps_cli.experiments.comparison import compare
from igps_cli.io.readers import read_joint_states, read_poses, topic_counts
from igps_cli.kinematics import matrix_from_rotvec, pose_from_list, transform
from igps_cli.metrics import nearest_on_polyline
from igps_cli.runner import run_scenario
from igps_cli.strategies.joint_traj import accumulate_correction
from igps_cli.strategies.pre_plan import corrected_target, pose_error

RNG = np.random.default_rng(11)


def offset_error(c: np.ndarray, offset: np.ndarray) -> np.ndarray:
    """How far the correction c is from cancelling a measured link-minus-motor offset (want c = -offset)."""
    return -offset - c


def _random_error() -> np.ndarray:
    return transform(matrix_from_rotvec(RNG.normal(0, 0.01, 3)), RNG.normal(0, 0.005, 3))


@pytest.mark.parametrize("frame", ["world", "tool"])
def test_pre_plan_removes_a_constant_pose_bias_after_one_correction(frame):
    E = _random_error()  # the robot lands at E T_cmd (world) or T_cmd E (tool)

    def land(T_cmd):
        return E @ T_cmd if frame == "world" else T_cmd @ E

    targets = [pose_from_list([0.45, y, 0.25, 1, 0, 0, 0]) for y in (-0.2, 0.0, 0.2)]
    T_cmd = targets[0]  # first target uncorrected (thesis Eq. 3.2: Delta_1 = 0)
    T_a = land(T_cmd)
    assert np.abs(T_a - targets[0]).max() > 1e-3
    measured = pose_error(T_a, T_cmd, frame)
    for T_d in targets[1:]:
        T_cmd = corrected_target(measured, T_d, frame)
        T_a = land(T_cmd)
        np.testing.assert_allclose(T_a, T_d, atol=1e-12)  # removed after one correction
        measured = pose_error(T_a, T_cmd, frame)
    # The thesis's Eq. 3.3 as printed (T_d * Delta) doubles the error instead.
    printed = targets[1] @ measured if frame == "tool" else measured @ targets[1]
    wrong = np.linalg.norm(land(printed)[:3, 3] - targets[1][:3, 3])
    right = np.linalg.norm(land(targets[1])[:3, 3] - targets[1][:3, 3])
    assert wrong > 1.5 * right


def test_joint_traj_correction_converges_on_a_constant_error():
    e = RNG.normal(0, 2e-3, 6)  # q_a = q_cmd + e, invisible to the encoders
    q_d = np.linspace(0, 1, 20)[:, None] * np.ones(6)
    for gain, steps in ((1.0, 1), (0.5, 40)):
        c = np.zeros(6)
        for _ in range(steps):
            c = accumulate_correction(c, offset_error(c, e), gain)  # reference sensor_offset
        np.testing.assert_allclose(c, -e, atol=1e-9)
        c = np.zeros(6)
        for i in range(len(q_d) - 1 if gain == 1.0 else len(q_d)):
            q_a = q_d[i] + c + e
            c = accumulate_correction(c, q_d[i] - q_a, gain)  # reference desired_minus_measured
        if gain == 1.0:
            np.testing.assert_allclose(q_d[-1] + c + e, q_d[-1], atol=1e-12)
    # Thesis Eq. 3.4-3.5 as printed: q_cmd,i = q_d,i + delta_i-1 with delta_i = q_d,i - q_a,i used
    # directly; the arm's error alternates e, 0, e, 0, ... for ever.
    delta, errs = np.zeros(6), []
    for i in range(8):
        q_a = q_d[i] + delta + e
        errs.append(np.abs(q_a - q_d[i]).max())
        delta = q_d[i] - q_a
    np.testing.assert_allclose(errs[0::2], np.abs(e).max())
    np.testing.assert_allclose(errs[1::2], 0.0, atol=1e-15)


@pytest.fixture(scope="module")
def short_runs(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("s")
    out = {}
    for strategy in ("none", "pre_plan", "joint_traj", "joint_loop"):
        cfg = load_config(
            write_yaml(
                tmp / f"{strategy}.yaml",
                {**SHORT, "strategy": strategy, "pre_plan": {"target_spacing_m": 0.05}},
            )
        )
        out[strategy] = run_scenario(cfg, write=False)
    return out


def test_each_strategy_improves_on_the_baseline(short_runs):
    base = short_runs["none"].metrics
    assert 0.8 < base.path_rms_mm < 3.0
    jt = short_runs["joint_traj"].metrics
    jl = short_runs["joint_loop"].metrics
    pp = short_runs["pre_plan"].metrics
    assert jt.path_rms_mm < 0.25 * base.path_rms_mm  # the thesis's 25 %
    assert jl.path_rms_mm < 0.35 * base.path_rms_mm
    # pre_plan corrects the targets after the first one (thesis: 40 % at the targets).
    assert len(pp.target_position_mm) == 4
    assert max(pp.target_position_mm[1:]) < 0.4 * base.target_error_max_mm
    assert pp.target_position_mm[0] > 0.7 * base.target_error_max_mm  # the first target is uncorrected
    assert short_runs["pre_plan"].summary.sensors.extra["corrections"] == 4


def test_thesis_filter_model_cannot_correct_what_the_encoders_miss(tmp_path):
    cfg = load_config(
        write_yaml(tmp_path / "t.yaml", {**SHORT, "strategy": "joint_loop", "kf": {"model": "thesis"}})
    )
    thesis = run_scenario(cfg, write=False).metrics
    base = run_scenario(
        load_config(write_yaml(tmp_path / "b.yaml", {**SHORT, "strategy": "none"})), write=False
    ).metrics
    # R_encoder = 1e-9 against R_igps = 1e-6: the fused value sits on the encoders (docs/DESIGN.md).
    assert thesis.path_rms_mm > 0.9 * base.path_rms_mm


@pytest.mark.parametrize("strategy", ["joint_traj", "joint_loop"])
def test_dropout_no_jump_error_grows_and_recovers(tmp_path, strategy):
    # Along x the arm stretches out: the gravity sag (what the iGPS corrects) changes along the path, so
    # during a 1.5 s line-of-sight loss the frozen correction falls behind, and catches up after.
    data = {
        **SHORT,
        "strategy": strategy,
        "trajectory": {
            **SHORT["trajectory"],
            "waypoints": [[0.30, 0.1, 0.25, 1, 0, 0, 0], [0.70, 0.1, 0.25, 1, 0, 0, 0]],
            # converged before the motion (the opt-in corrected hold): this test is about the outage
            "start_settle_s": 0.5,
            "correction_hold_s": 1.0,
            "settle_s": 1.5,
        },
        "sensors": {"igps": {**IDEAL_IGPS, "dropouts": [{"start_s": 2.5, "end_s": 4.0}]}},
    }
    r = run_scenario(load_config(write_yaml(tmp_path / "d.yaml", data)), out_dir=tmp_path / "runs")
    log = r.run_dir / "log.mcap"
    cmd = read_joint_states(log, "/joint_states/command")
    est = read_joint_states(log, "/joint_states/estimate")
    assert np.isfinite(cmd.position).all() and np.isfinite(est.position).all()
    assert np.abs(np.diff(cmd.position, axis=0)).max() < 5e-3  # no jump in the set-points
    assert r.summary.sensors.igps_dropped == 60  # 1.5 s at 40 Hz
    true, motion = read_poses(log, "/ee/true"), read_poses(log, "/ee/motion")
    m = np.isin(true.stamp_ns, motion.stamp_ns)
    t = true.stamp_ns[m] * 1e-9
    _, v = nearest_on_polyline(true.position[m], motion.position)
    err = np.linalg.norm(v, axis=1) * 1e3

    def mean(a, b):
        return err[(t >= a) & (t < b)].mean()

    before, late_outage, recovered = mean(1.5, 2.5), mean(3.25, 4.0), mean(t[-1] - 0.5, t[-1] + 1)
    assert late_outage > 2.5 * before
    assert recovered < 0.5 * late_outage


def test_compare_is_reproducible_over_two_seeds(tmp_path):
    cfg = load_config(write_yaml(tmp_path / "c.yaml", SHORT))
    a = compare(cfg, strategies=["none", "joint_traj"], n_seeds=2, jobs=2, out_dir=tmp_path / "a")
    b = compare(cfg, strategies=["none", "joint_traj"], n_seeds=2, jobs=1, out_dir=tmp_path / "b")
    assert [r.path_rms_mm for r in a.rows] == [r.path_rms_mm for r in b.rows]
    assert a.seeds == (3, 4)
    assert a.rows[1].path_rms_mm[1] > 0  # two seeds differ
    assert (a.out_dir / "compare.json").is_file() and (a.out_dir / "compare.png").stat().st_size > 10_000
    assert a.rows[0].rms_percent_of_baseline == (100.0, 0.0)


def test_joint_loop_beats_joint_traj_where_the_error_moves(tmp_path):
    # configs/fast_line.yaml: 0.5 m/s, a filter tuned to follow; the loop's bandwidth pays (README results).
    from conftest import CONFIGS

    rms = {"joint_traj": [], "joint_loop": []}
    for seed in (1, 2, 3):
        for strategy in rms:
            cfg = load_config(CONFIGS / "fast_line.yaml", {"strategy": strategy, "seed": seed})
            rms[strategy].append(run_scenario(cfg, write=False).metrics.path_rms_mm)
    assert np.mean(rms["joint_loop"]) < 0.9 * np.mean(rms["joint_traj"])


def _ticks_on_a_plant_with_constant_error(strategy, e: np.ndarray, n: int):
    """Drive a strategy alone (no world): the arm lands at q_cmd + e; the estimate measures it exactly."""
    from igps_cli.sensors import EncoderReading
    from igps_cli.strategies import Tick

    q_d, qd = np.zeros(6), np.zeros(6)
    q_cmd = q_d.copy()
    out = []
    for i in range(n):
        k = i * strategy.every * 8  # one set-point update per call (8 physics ticks per control tick)
        enc = EncoderReading(k, k, q_cmd.copy(), qd)
        tick = Tick(k=k, index=i * strategy.every, encoder=enc, poses=(), estimate=q_cmd + e)
        q_cmd, _ = strategy.setpoint(tick, q_d, qd)
        out.append((q_cmd + e - q_d).copy())  # where the arm lands, against the desired
    return out


@pytest.mark.parametrize(
    ("form", "reference", "converges"),
    [
        ("accumulate", "desired_minus_measured", True),
        ("as_printed", "desired_minus_measured", False),  # thesis Eq. 3.4-3.5 as printed: e, 0, e, 0 ...
        ("accumulate", "sensor_offset", True),
        ("as_printed", "sensor_offset", True),  # its reference holds no correction: same as gain 1
    ],
)
def test_the_thesis_equation_forms_on_a_constant_error(form, reference, converges):
    from conftest import URDF

    from igps_cli.kinematics import load_chain
    from igps_cli.strategies import LogSink, StrategyContext
    from igps_cli.strategies.joint_traj import JointTraj, JointTrajOptions

    class _NoLog:
        def joint_state(self, *args, **kwargs):
            pass

    cfg = load_config(write_yaml_tmp({**SHORT}))
    ctx = StrategyContext(cfg.trajectory, load_chain(URDF), None, 1000, 0.008, LogSink(_NoLog()))
    strategy = JointTraj(ctx, JointTrajOptions(reference=reference, form=form))
    e = np.array([1e-3, -2e-3, 0.5e-3, 0, 0, 0])
    # sensor_offset measures the encoder-invisible part: here the whole error e is that part
    landed = _ticks_on_a_plant_with_constant_error(strategy, e, 6)
    errors = [float(np.abs(x).max()) for x in landed]
    if converges:
        assert errors[-1] < 1e-12 and errors[-2] < 1e-12
    else:
        assert errors[1] == pytest.approx(2e-3) and errors[2] < 1e-12 and errors[3] == pytest.approx(2e-3)


def write_yaml_tmp(data: dict):
    import tempfile
    from pathlib import Path

    return write_yaml(Path(tempfile.mkdtemp()) / "s.yaml", data)


@pytest.mark.parametrize("delay_s", [0.0, 0.25])
def test_joint_traj_counts_match_its_logged_corrections(tmp_path, delay_s):
    """Computed corrections = those logged on /strategy/correction + those still inside delay_s at the end."""
    data = {**SHORT, "strategy": "joint_traj", "joint_traj": {"setpoint_hz": 10.0, "delay_s": delay_s}}
    r = run_scenario(load_config(write_yaml(tmp_path / "j.yaml", data)), out_dir=tmp_path / "runs")
    counts = r.summary.sensors.extra
    logged = topic_counts(r.run_dir / "log.mcap")["/strategy/correction"]
    pending = counts["corrections_pending_at_end"]
    assert counts["corrections"] == logged + pending
    # at 10 Hz, 0.25 s of delay holds two or three computed corrections back; without one, none
    assert pending in ((2, 3) if delay_s else (0,))
