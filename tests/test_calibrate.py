"""igps calibrate: recovery of injected errors, the URDF round trip, rejected inputs, determinism.

Covered here:
  * the identification recovers injected joint-origin, base, tool and compliance errors from exact data;
  * the column selection drops exactly the redundant parameters (30 geometric remain, 4R + 6);
  * end to end on the simulated robot, noise-free and rigid: the calibrated model matches the true geometry;
  * calibrated.urdf loads in PyBullet and load_chain reads back the same FK and compliance;
  * the analytic IK, seeded on the DH model, is exact on a calibrated chain;
  * bad input exits 2 with a message naming the problem (CLI subprocesses): non-finite and out-of-bound
    options are refused before anything runs, a --joints file's problems name that file in one line;
  * too few poses is refused with the count of parameters the fit then identifies (34 on the UR5, not 36);
  * a calibration with no held-out poses plots without a matplotlib warning;
  * the same seed gives the same parameters, in this process and in a CLI subprocess.
"""

from __future__ import annotations

import json
import math
import re
import subprocess
import time
import warnings
from dataclasses import replace
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import yaml
from conftest import IGPS, ROOT, SHORT, URDF, invoke, write_yaml

from igps_cli import config as C
from igps_cli.calibration.identify import Data, Weights, identify, model_jacobian, select_columns
from igps_cli.calibration.model import (
    COMPLIANCE,
    N_PARAMS,
    PARAMETER_NAMES,
    PREFERENCE,
    predict,
    write_calibrated_urdf,
)
from igps_cli.errors import ConfigError
from igps_cli.experiments.calibrate import (
    CalibrationOptions,
    calibrate,
    check_options,
    identifiable_count,
    plot,
)
from igps_cli.kinematics import IkSolver, fk, load_chain

CHAIN = load_chain(URDF)
W = Weights(1e-6, 1e-6)

#: Noise-free, rigid, no payload, no latency: what the sensor reports is exactly the true geometry.
EXACT = {
    "robot.payload_kg": 0.0,
    "robot.errors.stiffness_nm_per_rad": None,
    "robot.errors.origin_sigma_mm": 1.5,
    "robot.errors.origin_sigma_deg": 0.12,
    "sensors.igps.position_noise_mm": 0.0,
    "sensors.igps.orientation_noise_deg": 0.0,
    "sensors.igps.latency_s": 0.0,
    "sensors.encoder.noise_rad": 0.0,
}
FAST = CalibrationOptions(poses=8, holdout=2, check_poses=50, settle_s=0.3, average_window_s=0.1)


def _injected(rng: np.random.Generator) -> np.ndarray:
    theta = np.zeros(N_PARAMS)
    theta[: COMPLIANCE.start] = rng.normal(0.0, 1.5e-3, COMPLIANCE.start)  # m and rad alike: 1.5 mm, 0.09 deg
    theta[COMPLIANCE] = [0.0, 5e-5, 1e-4, 3e-4, 0.0, 0.0]  # rad/N m: the stiffness of physical_like.yaml
    return theta


def test_identification_recovers_injected_errors_from_exact_data():
    rng = np.random.default_rng(4)
    Q = rng.uniform(-2.5, 2.5, (40, 6))
    tau = rng.normal(0.0, 20.0, (40, 6))
    truth = _injected(rng)
    data = Data(Q, tau, predict(CHAIN, truth, Q, tau))
    J = model_jacobian(CHAIN, np.zeros(N_PARAMS), Q, tau, W, np.arange(N_PARAMS))
    kept, dropped = select_columns(J, PREFERENCE)
    assert len(kept) == 36  # 4 per joint + base and tool (Everett et al.) + 6 compliances
    assert "shoulder_pan_joint.x_m" in [PARAMETER_NAMES[i] for i in dropped]  # the base absorbs it
    fit = identify(CHAIN, data, W, kept)
    # The recovered model reproduces the truth at configurations it never saw.
    Q2 = rng.uniform(-2.5, 2.5, (50, 6))
    tau2 = rng.normal(0.0, 20.0, (50, 6))
    err = predict(CHAIN, fit.theta, Q2, tau2)[:, :3, 3] - predict(CHAIN, truth, Q2, tau2)[:, :3, 3]
    assert np.abs(err).max() < 1e-9
    # Compliance is not redundant with anything: recovered itself.
    assert np.allclose(fit.theta[COMPLIANCE], truth[COMPLIANCE], atol=1e-9)


def test_noise_free_calibration_matches_the_true_geometry(tmp_path):
    cfg = C.load_config(ROOT / "configs" / "physical_like.yaml", EXACT)
    r = calibrate(cfg, FAST)
    assert r.geometry_nominal_rms_mm > 1.0  # there was something to find
    assert r.geometry_max_mm < 0.01  # the acceptance: <= 0.01 mm at 50 held-out poses
    assert r.holdout_after.position_max_mm < 0.01


def test_the_calibrated_urdf_round_trips(tmp_path):
    rng = np.random.default_rng(9)
    theta = _injected(rng)
    text = write_calibrated_urdf(URDF.read_text(), CHAIN, theta, "test", compliance=True)
    path = tmp_path / "calibrated.urdf"
    path.write_text(text)
    back = load_chain(path)
    Q = rng.uniform(-3.0, 3.0, (20, 6))
    geometric = theta.copy()
    geometric[COMPLIANCE] = 0.0
    T_model = predict(CHAIN, geometric, Q, np.zeros_like(Q))
    T_file = np.array([fk(back, q) for q in Q])
    assert np.abs(T_model - T_file).max() < 1e-12
    assert np.array_equal(back.compliance_rad_per_nm, theta[COMPLIANCE])
    C.check_controller_urdf(path, "test")
    from igps_cli.world import import_pybullet

    p = import_pybullet()
    client = p.connect(p.DIRECT)
    try:
        body = p.loadURDF(str(path), useFixedBase=True, physicsClientId=client)
        revolute = [
            p.getJointInfo(body, j, physicsClientId=client)[1].decode()
            for j in range(p.getNumJoints(body, physicsClientId=client))
            if p.getJointInfo(body, j, physicsClientId=client)[2] == p.JOINT_REVOLUTE
        ]
    finally:
        p.disconnect(physicsClientId=client)
    assert tuple(revolute) == CHAIN.joint_names


def test_analytic_ik_is_exact_on_a_calibrated_chain(tmp_path):
    rng = np.random.default_rng(2)
    path = tmp_path / "cal.urdf"
    path.write_text(write_calibrated_urdf(URDF.read_text(), CHAIN, _injected(rng), "t", compliance=False))
    chain = load_chain(path)
    ik = IkSolver(chain, path, "analytic")
    assert ik.refine
    for q in rng.uniform(-2.0, 2.0, (20, 6)):
        if abs(np.sin(q[4])) < 0.2 or abs(np.sin(q[2])) < 0.2:
            continue
        T = fk(chain, q)
        sol = ik.solve(T, q + 0.05)
        assert sol is not None
        assert np.abs(fk(chain, sol) - T).max() < 1e-9


def _cli(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([*IGPS, *args], cwd=cwd, capture_output=True, text=True, timeout=120)


def test_bad_input_exits_2_naming_the_problem(tmp_path):
    scenario = write_yaml(tmp_path / "s.yaml", SHORT)
    r = invoke("calibrate", str(scenario), "--poses", "3", cwd=ROOT)
    assert r.returncode == 2 and "too few poses" in r.stderr, r.stderr
    far = tmp_path / "far.yaml"
    far.write_text("- [0, -1.57, 1.57, -1.57, -1.57, 0]\n" * 7 + "- [0, 0, 0, 0, 0, 4.0]\n")
    r = invoke("calibrate", str(scenario), "--joints", str(far), cwd=ROOT)
    assert r.returncode == 2 and "pose 8" in r.stderr and "cannot be reached" in r.stderr, r.stderr
    junk = tmp_path / "junk.urdf"
    junk.write_text("not xml")
    renamed = tmp_path / "renamed.urdf"
    renamed.write_text(URDF.read_text().replace("elbow_joint", "knee_joint"))
    for value, message in (
        (str(tmp_path / "missing.urdf"), "robot.controller_urdf: no such file"),
        (str(junk), "not a usable URDF"),
        (str(renamed), "knee_joint"),
    ):
        r = invoke(
            "run", str(scenario), "--set", f"robot.controller_urdf={value}", "--out", str(tmp_path), cwd=ROOT
        )
        assert r.returncode == 2 and message in r.stderr, r.stderr
        assert "Traceback" not in r.stderr


def test_controller_urdf_resolves_against_the_config_folder(tmp_path):
    (tmp_path / "models").mkdir()
    (tmp_path / "models" / "m.urdf").write_text(URDF.read_text())
    data = {**SHORT, "robot": {**SHORT["robot"], "controller_urdf": "models/m.urdf"}}
    cfg = C.load_config(write_yaml(tmp_path / "s.yaml", data))
    assert cfg.robot.controller_urdf == (tmp_path / "models" / "m.urdf").resolve()


#: the small calibration of the short scenario that several tests make: 7 poses, 1 held out, 5 checked
SMALL = CalibrationOptions(poses=7, holdout=1, check_poses=5, settle_s=0.1, average_window_s=0.1)


@pytest.fixture(scope="module")
def small_calibration(tmp_path_factory):
    """``calibrate`` of the short scenario with ``SMALL``, made once for the tests that read it."""
    scenario = write_yaml(tmp_path_factory.mktemp("small_calibration") / "s.yaml", SHORT)
    return calibrate(C.load_config(scenario), SMALL)


def test_same_seed_same_parameters_in_any_process(tmp_path, small_calibration, core_load):
    scenario = write_yaml(tmp_path / "s.yaml", SHORT)
    a = small_calibration  # made earlier in this process, perhaps by another test
    b = calibrate(C.load_config(scenario), SMALL)
    assert np.array_equal(a.fit.theta, b.fit.theta)
    with core_load:  # a fresh process on a machine with every core busy
        r = _cli(
            "calibrate", str(scenario), "--poses", "7", "--holdout", "1", "--settle-s", "0.1",
            "--average-window-s", "0.1", "--check-poses", "5", "--json", "--out", "cal", cwd=tmp_path,
        )  # fmt: skip
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    values = {p["name"]: p["value"] for p in out["parameters"]}
    for i in a.fit.kept:
        assert values[PARAMETER_NAMES[i]] == a.fit.theta[i]
    folder = next((tmp_path / "cal").glob("short-calibrate-*"))
    assert {p.name for p in folder.iterdir()} >= {"calibrated.urdf", "calibration.json", "calibration.png"}
    # --json says where it wrote, absolutely (the --out was relative): a script finds the model it is to use
    assert out["folder"] == str(folder) and out["calibrated_urdf"] == str(folder / "calibrated.urdf")


def test_without_compliance_no_compliance_is_written():
    theta = _injected(np.random.default_rng(1))
    text = write_calibrated_urdf(URDF.read_text(), CHAIN, theta, "t", compliance=False)
    assert "<compliance" not in text
    assert load_chain_text(text).compliance_rad_per_nm is None


def load_chain_text(text: str):
    import tempfile

    with tempfile.NamedTemporaryFile("w", suffix=".urdf") as f:
        f.write(text)
        f.flush()
        return load_chain(Path(f.name))


def test_compare_adds_the_calibrated_rows_on_that_model(tmp_path):
    from igps_cli.experiments.comparison import compare_jobs

    urdf = tmp_path / "calibrated.urdf"
    urdf.write_text(URDF.read_text())
    cfg = C.load_config(write_yaml(tmp_path / "s.yaml", SHORT))
    jobs = compare_jobs(cfg, ["none", "joint_traj"], [3], tmp_path, urdf)
    keys = [j.key for j in jobs]
    assert keys == [
        "none/s3",
        "joint_traj/s3",
        "calibrated+none/s3",
        "calibrated+joint_traj/s3",
        "calibrated+joint_loop/s3",
    ]
    models = {j.key: C.validate_dict(j.scenario, "t").robot.controller_urdf for j in jobs}
    assert models["none/s3"] is None and models["calibrated+joint_loop/s3"] == urdf
    r = invoke("compare", str(tmp_path / "s.yaml"), "--calibrated", str(tmp_path / "nothing"), cwd=ROOT)
    assert r.returncode == 2 and "--calibrated: no such file" in r.stderr, r.stderr


def test_compare_narrowed_by_strategies_narrows_the_calibrated_rows(tmp_path):
    """--strategies none --calibrated: calibration alone beside the baseline, no unasked closed loops."""
    from igps_cli.experiments.comparison import calibrated_strategies, compare, count_runs

    assert calibrated_strategies(None) == ("none", "joint_traj", "joint_loop")
    assert calibrated_strategies(["pre_plan", "joint_loop"]) == ("joint_loop",)
    assert count_runs(["none"], 2, calibrated=True) == 4
    assert count_runs(None, 1, calibrated=True) == 4 + 3
    urdf = tmp_path / "calibrated.urdf"
    urdf.write_text(URDF.read_text())
    cfg = C.load_config(write_yaml(tmp_path / "s.yaml", SHORT))
    res = compare(cfg, strategies=["none"], out_dir=tmp_path / "out", jobs=1, calibrated=urdf)
    assert [r.strategy for r in res.rows] == ["none", "calibrated+none"]
    assert sorted(r.key for r in res.results) == ["calibrated+none/s3", "none/s3"]
    # Narrowed to strategies that have no calibrated row: refused before any folder is made.
    r = invoke(
        "compare",
        str(tmp_path / "s.yaml"),
        "--strategies",
        "pre_plan",
        "--calibrated",
        str(urdf),
        "--out",
        str(tmp_path / "refused"),
        cwd=ROOT,
    )
    assert r.returncode == 2 and "--strategies names none of them" in r.stderr, r.stderr
    assert not (tmp_path / "refused").exists()


GOOD_POSE = "[0, -1.57, 1.57, -1.57, -1.57, 0]"


@pytest.mark.parametrize(
    ("row", "message"),
    [
        ("[0, -1.57, 1.57, -1.57, -1.57]", "pose 3: expected a list of 6 joint angles"),
        ("[0, -1.57, 1.57, -1.57, -1.57, 0, 0]", "pose 3: expected a list of 6 joint angles"),
        ("[0, -1.57, true, -1.57, -1.57, 0]", "pose 3: True is not a finite joint angle"),
        ("[0, -1.57, .nan, -1.57, -1.57, 0]", "pose 3: nan is not a finite joint angle"),
        ("[0, -1.57, 1.57, -1.57, -1.57, x]", "pose 3: 'x' is not a finite joint angle"),
    ],
)
def test_a_bad_joints_row_is_named_counting_from_one(tmp_path, row, message):
    from igps_cli.experiments.calibrate import read_joints

    path = tmp_path / "j.yaml"
    path.write_text(f"- {GOOD_POSE}\n- {GOOD_POSE}\n- {row}\n")
    with pytest.raises(ConfigError, match=re.escape(f"{path}: {message}")):
        read_joints(path)


@pytest.mark.parametrize(
    ("pose", "message"),
    [
        ("[0, 0.3, 0, 0, 0, 0]", "pose 8 [0.0, 0.3, 0.0, 0.0, 0.0, 0.0]: the tool is"),  # under the table
        ("[0, -1.57, 1.57, -1.57, 0.05, 0]", "at the elbow (q3 = 0) or wrist (q5 = 0) singularity"),
    ],
)
def test_given_poses_keep_the_generated_poses_rules(tmp_path, pose, message):
    """Below the table or at a singularity: refused by name, as the generated pose pool never draws them."""
    cfg = C.load_config(write_yaml(tmp_path / "s.yaml", SHORT))
    Q = np.array([[0.1 * i, -1.57, 1.57, -1.57, -1.57, 0] for i in range(7)] + [yaml.safe_load(pose)])
    with pytest.raises(ConfigError, match=re.escape(message)):
        calibrate(
            cfg, CalibrationOptions(poses=8, holdout=1, check_poses=1), joints=Q, joints_source="j.yaml"
        )


def test_a_pose_set_that_cannot_tell_the_parameters_apart_is_refused_before_measuring(tmp_path):
    """Eight copies of one pose: the identification was a 2-minute stalled fit, exit 0, a model 2.8 m off."""
    cfg = C.load_config(write_yaml(tmp_path / "s.yaml", SHORT))
    Q = np.array([[0.0, -1.57, 1.57, -1.57, -1.57, 0.0]] * 8)
    start = time.monotonic()
    with pytest.raises(
        ConfigError, match=r"^--joints same\.yaml: these 8 poses cannot tell the \d+ parameters apart"
    ):
        calibrate(
            cfg, CalibrationOptions(poses=8, holdout=1, check_poses=1), joints=Q, joints_source="same.yaml"
        )
    assert time.monotonic() - start < 30.0  # before the simulation measures anything


def test_an_output_folder_that_cannot_be_written_is_refused_before_the_work(tmp_path):
    """It was found after the measuring and the identification, and their result lost."""
    a_file = tmp_path / "a_file"
    a_file.write_text("x")
    start = time.monotonic()
    r = _calibrate_cli(out=a_file)
    assert r.returncode == 2 and f"--out {a_file}: is a file, not a folder" in r.stderr, r.stderr
    r = _calibrate_cli(out=a_file / "under")
    assert r.returncode == 2 and f"{a_file} is a file, not a folder" in r.stderr, r.stderr
    assert time.monotonic() - start < 20.0  # no simulation ran


def test_backlash_is_said_not_silently_ignored(tmp_path, small_calibration):
    """Poses are placed, not approached: with backlash the result says the dead band was not seen."""
    scenario = write_yaml(tmp_path / "s.yaml", SHORT)
    assert not any("backlash" in w for w in small_calibration.warnings)  # the same scenario, no backlash
    loose = C.load_config(scenario, {"robot.errors.backlash_rad": [0.0, 1e-4, 1e-4, 0.0, 0.0, 0.0]})
    assert any("backlash" in w for w in calibrate(loose, SMALL).warnings)


def test_the_command_prints_the_warnings(tmp_path):
    """They were only in calibration.json: the backlash warning never reached the terminal."""
    data = {**SHORT, "robot": {"errors": {"backlash_rad": [0.0, 1e-4, 1e-4, 0.0, 0.0, 0.0]}}}
    scenario = write_yaml(tmp_path / "s.yaml", data)
    r = invoke(
        "calibrate", str(scenario), "--poses", "7", "--holdout", "1", "--settle-s", "0.1",
        "--average-window-s", "0.1", "--check-poses", "5", "--out", str(tmp_path), cwd=ROOT,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert "warning: robot.errors.backlash_rad is set" in r.stderr, r.stderr


def test_driven_poses_calibrate_like_placed_ones(tmp_path):
    """--drive-rad-s moves the arm between poses with its controller; without backlash the fit agrees."""
    scenario = write_yaml(tmp_path / "s.yaml", SHORT)
    kw = dict(poses=7, holdout=2, check_poses=5, settle_s=0.3, average_window_s=0.1)
    placed = calibrate(C.load_config(scenario), CalibrationOptions(**kw))
    loose = C.load_config(scenario, {"robot.errors.backlash_rad": [0.0, 1e-4, 1e-4, 0.0, 0.0, 0.0]})
    driven = calibrate(loose, CalibrationOptions(**kw, drive_rad_s=1.0))
    assert not any("backlash" in w for w in driven.warnings)  # driven: the dead band is approached
    rigid = C.load_config(scenario)
    driven_rigid = calibrate(rigid, CalibrationOptions(**kw, drive_rad_s=1.0))
    assert not np.array_equal(driven_rigid.fit.theta, placed.fit.theta)  # the moves changed what was read
    a, b = placed.holdout_after.position_rms_mm, driven_rigid.holdout_after.position_rms_mm
    assert b < 2.0 * a + 0.02, (a, b)


JOINT_TRAJ = ROOT / "configs" / "joint_traj.yaml"


def _calibrate_cli(*args: str, out: Path) -> subprocess.CompletedProcess:
    """igps calibrate configs/joint_traj.yaml ARGS --out OUT, as a user runs it (exit code, stderr).

    On the CLI's app in this process (``conftest.invoke``): what it says and its exit code."""
    return invoke("calibrate", str(JOINT_TRAJ), *args, "--out", str(out), cwd=ROOT)


def test_non_finite_options_are_refused_naming_the_option(tmp_path):
    """inf once reached runner.hold's int() (exit 3, OverflowError); NaN compared false with every bound."""
    for option in ("--settle-s", "--average-window-s"):
        for value in ("inf", "nan"):
            r = _calibrate_cli(option, value, out=tmp_path)
            assert r.returncode == 2 and option in r.stderr, (option, value, r.stderr)
            assert "Traceback" not in r.stderr and "internal error" not in r.stderr, r.stderr
    # The library's own check (a caller without the CLI's option parsing): every float option, both values.
    for name, option in (
        ("settle_s", "--settle-s"),
        ("average_window_s", "--average-window-s"),
        ("spread_rad", "--spread-rad"),
        ("drive_rad_s", "--drive-rad-s"),
    ):
        for value in (math.inf, math.nan, -math.inf):
            with pytest.raises(ConfigError, match=f"^{option} .*not a (finite )?number"):
                check_options(CalibrationOptions(**{name: value}))
    assert not any(tmp_path.iterdir())


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (("--settle-s", "1e6"), "--settle-s 1e+06: more than 60 s"),
        (("--poses", "100000", "--holdout", "0", "--check-poses", "1"), "--poses 100000: more than 1000"),
        (("--holdout", "100000"), "--holdout 100000: more than 1000 poses"),
        (("--check-poses", "100000"), "--check-poses 100000: more than 1000 poses"),
        (("--average-window-s", "1e6"), "--average-window-s 1e+06: more than 60 s"),
        (("--poses", "1000", "--holdout", "1000"), "4000 s of simulated time, more than 3600 s"),
    ],
)
def test_an_over_bound_option_is_refused_before_anything_runs(tmp_path, args, message):
    """Each of these once simulated for up to an hour of simulated time; now refused in start-up time."""
    out = tmp_path / "out"
    start = time.monotonic()
    r = _calibrate_cli(*args, out=out)
    elapsed = time.monotonic() - start
    assert r.returncode == 2 and message in r.stderr, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and "Traceback" not in r.stderr, r.stderr
    assert not out.exists()  # nothing was made
    assert elapsed < 20.0, elapsed  # no pool, no simulation: a second or two of start-up and loading


def test_too_few_joints_name_the_joints_file_not_poses(tmp_path):
    two = tmp_path / "j_two.yaml"
    two.write_text("- [0, -1.57, 1.57, -1.57, -1.57, 0]\n- [0.3, -1.2, 1.4, -1.57, -1.57, 0]\n")
    r = _calibrate_cli("--joints", str(two), out=tmp_path)
    assert r.returncode == 2, r.stderr
    assert f"--joints {two}: 2 poses, too few for the" in r.stderr, r.stderr
    assert "--poses" not in r.stderr, r.stderr  # the user never gave --poses
    # The library names the file too, whatever --poses (the default's 30) the options carry.
    cfg = C.load_config(write_yaml(tmp_path / "s.yaml", SHORT))
    Q = np.array([[0, -1.57, 1.57, -1.57, -1.57, 0]] * 2, dtype=float)
    with pytest.raises(ConfigError, match=r"^--joints j_two\.yaml: 2 poses, too few"):
        calibrate(cfg, CalibrationOptions(), joints=Q, joints_source="j_two.yaml")


def test_a_malformed_joints_file_is_one_line_naming_the_file(tmp_path):
    bad = tmp_path / "j_bad.yaml"
    bad.write_text("- [0, -1.57, 1.57\n  -  [x\n")
    r = _calibrate_cli("--joints", str(bad), out=tmp_path)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"error: {bad}: malformed YAML (line 2, column "), r.stderr


def test_a_plot_with_no_positive_values_gives_no_warning(tmp_path):
    """--holdout 0 plots zero residuals: a log axis of them made matplotlib warn on stderr."""
    zeros = np.zeros(1)
    result = SimpleNamespace(
        scenario="s",
        seed=1,
        q_calibration=np.zeros((2, 6)),
        q_holdout=np.zeros((0, 6)),
        residuals_per_pose_before=np.array([7.0, 8.0]),
        residuals_per_pose_after=np.array([0.1, 0.2]),
        holdout_per_pose_before=zeros,
        holdout_per_pose_after=zeros,
    )
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        plot(result, tmp_path / "calibration.png")
    assert (tmp_path / "calibration.png").stat().st_size > 0
    from igps_cli.experiments.calibrate import calibration_figure

    held_out = calibration_figure(result).axes[1]
    assert not held_out.patches and held_out.texts[0].get_text() == "no poses held out"


def test_the_pool_holds_every_pose_drawn_from_it():
    """Up to --check-poses 1000 are drawn beside the others; the defaults' pool (20 a measured pose) stays."""
    assert CalibrationOptions(poses=30, holdout=20, check_poses=50).pool_size() == 1000
    assert CalibrationOptions(poses=30, holdout=20, check_poses=1000).pool_size() >= 30 + 20 + 1000


def test_no_held_out_poses_are_not_shown_as_a_perfect_result():
    """--holdout 0 printed held-out rows of 0.0000 mm, which read as a perfect fit."""
    from rich.console import Console

    from igps_cli import render

    res = SimpleNamespace(position_rms_mm=1.5, position_max_mm=2.5, orientation_rms_deg=0.01)
    zero = SimpleNamespace(position_rms_mm=0.0, position_max_mm=0.0, orientation_rms_deg=0.0)
    result = SimpleNamespace(
        scenario="s", seed=1, q_calibration=np.zeros((7, 6)), before=res, after=res,
        holdout_before=zero, holdout_after=zero, fit=SimpleNamespace(kept=(1, 2), dropped=(3,)),
        observability=SimpleNamespace(condition_number=20.0, observability_index=0.1),
        geometry_rms_mm=0.1, geometry_nominal_rms_mm=8.0, start_model="nominal",
    )  # fmt: skip
    console = Console(record=True, width=200)
    for n_held, shown in ((0, "no poses held out"), (3, "held out (3)")):
        result.q_holdout = np.zeros((n_held, 6))
        console.print(render.calibration_table(result))
        text = console.export_text()
        assert shown in text
        assert ("0.0000" in text) == (n_held == 3)


class _StopBeforeMeasuring(Exception):
    pass


@pytest.mark.parametrize(
    ("overrides", "compliance", "count"),
    [
        ({}, True, 34),  # the base joint's and the last wrist's gravity torque never change
        ({}, False, 30),  # 4 per joint + base and tool
        ({"robot.payload_com_m": [0.05, 0.0, 0.05]}, True, 35),  # off the tool axis: the last wrist's moves
    ],
)
def test_too_few_poses_is_told_with_the_count_the_fit_identifies(overrides, compliance, count):
    """The early check said 36 (6 compliances), while the fit then reported 34 identifiable parameters."""
    cfg = C.load_config(JOINT_TRAJ, overrides)
    opts = CalibrationOptions(poses=8, holdout=1, check_poses=1, compliance=compliance)
    assert identifiable_count(cfg, opts) == count
    said: list[str] = []

    def stop(message: str) -> None:  # the fit's own count, said before anything is measured
        said.append(message)
        raise _StopBeforeMeasuring

    with pytest.raises(_StopBeforeMeasuring):
        calibrate(cfg, opts, progress=stop)
    assert f"8 poses, {count} identifiable parameters," in said[0]
    need = math.ceil(count / 6) + 1  # 6 equations per pose, and one more
    message = f"--poses {need - 1}: too few poses for the {count} identifiable parameters"
    with pytest.raises(ConfigError, match=re.escape(f"{message} (6 equations per pose: at least {need})")):
        calibrate(cfg, replace(opts, poses=need - 1))


def test_the_command_refuses_too_few_poses_with_the_robots_count(tmp_path):
    r = _calibrate_cli("--poses", "3", out=tmp_path / "out")
    assert r.returncode == 2, r.stderr
    message = "--poses 3: too few poses for the 34 identifiable parameters (6 equations per pose: at least 7)"
    assert r.stderr.strip() == f"error: {message}", r.stderr
    assert not (tmp_path / "out").exists()


def test_poses_lost_to_dropouts_are_told_as_such_not_as_a_poses_option(tmp_path):
    """A dropout over most poses: the refusal named "--poses 1", a count the user never gave."""
    scenario = write_yaml(tmp_path / "s.yaml", SHORT)
    # from 0.5 s on the sensor sees nothing: the first pose or two are measured, the rest are lost
    cfg = C.load_config(scenario, {"sensors.igps.dropouts": [{"start_s": 0.5, "end_s": 3600.0}]})
    opts = CalibrationOptions(poses=7, holdout=0, check_poses=1, settle_s=0.1, average_window_s=0.1)
    with pytest.raises(ConfigError) as e:
        calibrate(cfg, opts)
    message = str(e.value)
    assert message.startswith("--poses 7: the sensor measured only "), message
    assert "of the 7 calibration poses" in message and "sensors.igps.dropouts" in message, message
    assert "the 34 identifiable parameters" in message and "at least 7" in message, message


def test_a_pose_range_too_narrow_for_every_parameter_is_warned(tmp_path):
    """obstacle.yaml's short path with --spread-rad 0 identified 11 of the 34 parameters, silently."""
    opts = CalibrationOptions(poses=7, holdout=0, check_poses=1, settle_s=0.1, average_window_s=0.1)
    narrow = calibrate(C.load_config(ROOT / "configs" / "obstacle.yaml"), replace(opts, spread_rad=0.0))
    (warning,) = [w for w in narrow.warnings if "identifies only" in w]
    assert f"only {len(narrow.fit.kept)} of the 34 parameters" in warning and "--spread-rad" in warning
    wide = calibrate(C.load_config(write_yaml(tmp_path / "s.yaml", SHORT)), opts)
    assert len(wide.fit.kept) == 34 and not any("identifies only" in w for w in wide.warnings)


def test_the_plot_numbers_poses_from_1_and_its_legend_covers_no_bar():
    """calibration.png numbered poses from 0 while --joints's messages count from 1, and each axes' legend
    sat on its bars."""
    from igps_cli.experiments.calibrate import calibration_figure, pose_ticks

    rng = np.random.default_rng(1)
    result = SimpleNamespace(
        scenario="s",
        seed=1,
        q_calibration=np.zeros((30, 6)),
        q_holdout=np.zeros((20, 6)),
        residuals_per_pose_before=rng.uniform(2, 9, 30),
        residuals_per_pose_after=rng.uniform(0.02, 0.2, 30),
        holdout_per_pose_before=rng.uniform(2, 9, 20),
        holdout_per_pose_after=rng.uniform(0.02, 0.3, 20),
    )
    fig = calibration_figure(result)
    fig.canvas.draw()
    for ax, n in zip(fig.axes, (30, 20), strict=True):
        bars = [p.get_x() + p.get_width() / 2 for p in ax.patches]
        assert round(min(bars) + 0.2) == 1 and round(max(bars) - 0.2) == n  # the pairs sit at 1..n
        assert list(ax.get_xticks()) == pose_ticks(n) and pose_ticks(n)[0] == 1
        assert ax.get_legend() is None
    (legend,) = fig.legends
    box = legend.get_window_extent()
    for ax in fig.axes:
        assert not box.overlaps(ax.get_window_extent()), "the legend sits on an axes"
    assert pose_ticks(8) == [1, 2, 3, 4, 5, 6, 7, 8] and pose_ticks(30) == [1, 5, 10, 15, 20, 25, 30]


def _at_a_terminal(*args: str, cwd: Path) -> tuple[int, str, str]:
    """igps with stderr on a pseudo-terminal, as a person runs it: (exit code, stdout, stderr as written)."""
    import os
    import pty
    import select

    master, slave = pty.openpty()
    env = {k: v for k, v in os.environ.items() if k != "NO_COLOR"} | {"TERM": "xterm", "COLUMNS": "100"}
    proc = subprocess.Popen(
        [*IGPS, *args], cwd=cwd, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=slave, env=env
    )
    os.close(slave)
    chunks, deadline = [], time.monotonic() + 120
    try:
        while time.monotonic() < deadline:
            if select.select([master], [], [], 0.2)[0]:
                try:
                    data = os.read(master, 65536)
                except OSError:  # the child closed its end (Linux raises EIO)
                    break
                if not data:
                    break
                chunks.append(data)
            elif proc.poll() is not None:
                break
        out = proc.stdout.read().decode()
        return proc.wait(timeout=10), out, b"".join(chunks).decode(errors="replace")
    finally:
        os.close(master)
        if proc.poll() is None:
            proc.kill()


CAL_FAST = ["--poses", "8", "--holdout", "2", "--check-poses", "5", "--settle-s", "0.1"]
CAL_FAST += ["--average-window-s", "0.1"]


def test_calibrate_shows_a_progress_bar_over_the_poses_at_a_terminal(tmp_path):
    """At a terminal it printed two lines and nothing while it measured for minutes."""
    scenario = write_yaml(tmp_path / "s.yaml", SHORT)
    code, out, err = _at_a_terminal("calibrate", str(scenario), *CAL_FAST, "--out", str(tmp_path), cwd=ROOT)
    assert code == 0, err
    assert "poses measured" in err and "10/10" in err, err  # the bar, to its total: 8 + 2 held out
    assert "8 poses, " in err and "identifying" in err  # the stage lines, above the bar
    assert "calibration folder:" in out
    code, out, err = _at_a_terminal(
        "calibrate", str(scenario), *CAL_FAST, "--quiet", "--out", str(tmp_path), cwd=ROOT
    )
    assert code == 0 and err.strip() == "", err  # --quiet: no bar, no lines


def test_calibrate_into_a_log_keeps_its_stage_lines_and_draws_no_bar(tmp_path):
    """Not a terminal (CI): the two stage lines are the job's only sign of life; a bar would be noise."""
    scenario = write_yaml(tmp_path / "s.yaml", SHORT)
    r = _cli("calibrate", str(scenario), *CAL_FAST, "--out", str(tmp_path), cwd=ROOT)
    assert r.returncode == 0, r.stderr
    lines = r.stderr.splitlines()
    assert lines[0].startswith("8 poses, ") and lines[1] == "identifying", r.stderr
    assert "poses measured" not in r.stderr and "\x1b" not in r.stderr
