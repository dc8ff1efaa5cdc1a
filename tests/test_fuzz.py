"""Scenario documents, fuzzed: invalid ones exit 2 naming the field, in bounded time; valid ones run.

Counts per CI run: INVALID_EXAMPLES generated invalid documents validated in-process, the hand-made hostile
files below through the real CLI, and VALID_EXAMPLES generated valid scenarios run end to end.
"""

from __future__ import annotations

import copy
import json
import math
import time

import pytest
import yaml
from conftest import SHORT, invoke, write_yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from igps_cli.config import ConfigError, load_config
from igps_cli.preflight import check_scenario as preflight_check
from igps_cli.runner import run_scenario

INVALID_EXAMPLES = 300
VALID_EXAMPLES = 8


def _numeric(text: str) -> bool:
    """Whether a string reads as a number (pydantic's lax mode takes "+5" or "1e3" for one, as meant)."""
    try:
        float(text)
    except ValueError:
        return False
    return True


#: Leaf fields and a value each must refuse (no text that reads as a number, no list of the right length).
BAD_VALUES = st.one_of(
    st.text(min_size=1, max_size=8).filter(lambda s: not _numeric(s)),
    st.just(-1.0),
    st.just(float("nan")),
    st.just(float("inf")),
    st.just(-1e300),
    st.lists(st.integers(), min_size=2, max_size=3),
    st.dictionaries(st.text(min_size=1, max_size=3), st.integers(), min_size=1, max_size=2),
)
FIELDS = [
    "seed",
    "robot.payload_kg",
    "robot.errors.damping_nms_per_rad",
    "trajectory.speed_scale",
    "trajectory.eef_step_m",
    "trajectory.waypoints",
    "sensors.encoder.rate_hz",
    "sensors.igps.rate_hz",
    "sensors.igps.position_noise_mm",
    "sensors.igps.latency_s",
    "kf.q",
    "kf.r_igps",
    "kf.history_s",
    "controller.rate_hz",
    "controller.servo_bandwidth_hz",
    "sim.physics_hz",
    "joint_traj.gain",
    "pre_plan.average_window_s",
]


def _set(doc: dict, dotted: str, value) -> dict:
    out = copy.deepcopy(doc)
    node = out
    keys = dotted.split(".")
    for k in keys[:-1]:
        node = node.setdefault(k, {})
    node[keys[-1]] = value
    return out


@settings(
    max_examples=INVALID_EXAMPLES, deadline=2000, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(field=st.sampled_from(FIELDS), value=BAD_VALUES, extra=st.booleans())
def test_invalid_documents_name_the_field(tmp_path, field, value, extra):
    doc = _set(SHORT, field, value)
    if extra:
        doc = _set(doc, "sensors.igps.rate_hzz", 40)  # a typo next to it must not vanish either
    path = tmp_path / "fuzz.yaml"
    path.write_text(yaml.safe_dump(doc, allow_unicode=True))
    t0 = time.monotonic()
    with pytest.raises(ConfigError) as caught:  # every generated value is wrong for every field listed
        load_config(path)
    msg = str(caught.value)
    assert str(path) in msg
    assert field.split(".")[0] in msg or "rate_hzz" in msg, msg
    assert time.monotonic() - t0 < 1.5


HOSTILE = {
    "huge list": "trajectory:\n  waypoints:\n" + "    - [0.4, 0.0, 0.3, 1, 0, 0, 0]\n" * 20000,
    "alias bomb": "a: &a [1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0]\n"
    + "".join(f"{n}: &{n} [{', '.join(['*' + p] * 9)}]\n" for p, n in zip("abcdefg", "bcdefgh", strict=False))
    + "trajectory:\n  waypoints: *h\n",
    # an unsafe loader would run the command and leave the file (the test fills in its path)
    "python object": "name: !!python/object/apply:os.system ['touch {pwned}']\n",
    "deep nesting": "robot: " + "[" * 5000 + "]" * 5000 + "\n",
    "not a mapping": "- just\n- a list\n",
    "tabs": "robot:\n\tpayload_kg: 1\n",
}


@pytest.mark.parametrize("case", list(HOSTILE))
def test_hostile_files_exit_2_quickly(tmp_path, case):
    path = tmp_path / "hostile.yaml"
    path.write_text(HOSTILE[case].replace("{pwned}", str(tmp_path / "pwned")))
    t0 = time.monotonic()
    r = invoke("validate", str(path))
    assert r.returncode == 2, r.stderr
    assert str(path) in r.stderr and "Traceback" not in r.stderr
    assert time.monotonic() - t0 < 20
    assert not (tmp_path / "pwned").exists()


def test_non_utf8_bytes_exit_2(tmp_path):
    path = tmp_path / "bytes.yaml"
    path.write_bytes(b"name: \xff\xfe\x00bad\n")
    r = invoke("validate", str(path))
    assert r.returncode == 2 and "not UTF-8" in r.stderr


VALID = st.fixed_dictionaries(
    {
        "strategy": st.sampled_from(["none", "pre_plan", "joint_traj", "joint_loop"]),
        "seed": st.integers(0, 2**32 - 1),
        "kf": st.fixed_dictionaries({"model": st.sampled_from(["thesis", "constant_velocity", "bias"])}),
        "robot": st.fixed_dictionaries({"payload_kg": st.floats(0.0, 3.0)}),
        "sensors": st.fixed_dictionaries(
            {
                "igps": st.fixed_dictionaries(
                    {
                        "rate_hz": st.sampled_from([10.0, 20.0, 40.0, 50.0]),
                        "preset": st.sampled_from(["igps", "kinect"]),
                    }
                )
            }
        ),
    }
)


@settings(
    max_examples=VALID_EXAMPLES, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(overrides=VALID)
def test_valid_documents_run_without_an_exception(tmp_path, overrides):
    doc = copy.deepcopy(SHORT)
    for section, value in overrides.items():
        doc[section] = {**doc.get(section, {}), **value} if isinstance(value, dict) else value
    doc["trajectory"] = {
        **doc["trajectory"],
        "waypoints": [[0.45, -0.03, 0.25, 1, 0, 0, 0], [0.45, 0.03, 0.25, 1, 0, 0, 0]],
        "start_settle_s": 0.2,
        "settle_s": 0.2,
    }
    r = run_scenario(load_config(write_yaml(tmp_path / "valid.yaml", doc)), write=False)
    assert math.isfinite(r.metrics.path_rms_mm) and r.metrics.samples > 10


# ------------------------------------------------------------- every numeric field, at the extremes
#: SHORT with every optional section filled, so that every numeric field of the scenario is in it.
FULL = {
    **copy.deepcopy(SHORT),
    "robot": {
        **SHORT["robot"],
        "errors": {
            **SHORT["robot"]["errors"],
            "origin_offset_mm": [[0.1, 0.0, 0.0]] * 6,
            "origin_offset_deg": [[0.01, 0.0, 0.0]] * 6,
            "origin_sigma_mm": 0.1,
            "origin_sigma_deg": 0.01,
        },
    },
    "trajectory": {
        **SHORT["trajectory"],
        "obstacles": [{"kind": "box", "position_m": [-0.6, 0.6, 0.2], "size_m": [0.1, 0.1, 0.1]}],
    },
    "sensors": {
        "igps": {
            **SHORT["sensors"]["igps"],
            "dropouts": [{"start_s": 0.6, "end_s": 0.7}],
            "faults": {"stuck": [{"start_s": 0.8, "end_s": 0.9}], "outlier_rate": 0.01},
        }
    },
    "kf": {**SHORT["kf"], "gate_igps": 100.0},
    "expect": {
        name: {"min": 0.0, "max": 100.0} for name in ("path_rms_mm", "path_max_mm", "target_error_mm")
    },
    "tune": {"q": [1e-6, 1e-5], "seeds": 1},
}

#: The extremes of issue 16: zero, tiny, huge, negative, booleans, NaN and infinities.
EXTREMES = [
    0,
    5e-324,
    1e-300,
    1e-9,
    1e300,
    -1,
    -1e300,
    True,
    False,
    float("nan"),
    float("inf"),
    -float("inf"),
]
#: The same as a user types them after --set (YAML: 1e-9 is a string that pydantic converts).
SET_TEXTS = ["0", "1e-9", "1.0e-300", "1e300", "-1", "true", "false", ".nan", ".inf", "-.inf", "[]", "{}"]


def _numeric_paths(data, prefix=()) -> list[tuple]:
    """Every number of a resolved scenario (a list of numbers also as a whole), as paths of keys/indices."""
    out = []
    if isinstance(data, dict):
        for k, v in data.items():
            out += _numeric_paths(v, (*prefix, k))
    elif isinstance(data, list):
        if data and all(isinstance(v, int | float) and not isinstance(v, bool) for v in data):
            out.append(prefix)
        for i, v in enumerate(data):
            out += _numeric_paths(v, (*prefix, i))
    elif isinstance(data, int | float) and not isinstance(data, bool):
        out.append(prefix)
    return out


def _full_paths() -> list[tuple]:
    from igps_cli.config import to_dict, validate_dict

    return _numeric_paths(to_dict(validate_dict(copy.deepcopy(FULL), "full")))


NUMERIC_PATHS = _full_paths()


def _put(doc, path, value):
    out = copy.deepcopy(doc)
    node = out
    for key in path[:-1]:
        if isinstance(key, str):
            node = node.setdefault(key, {})
        else:
            node = node[key]
    target = node.get(path[-1]) if isinstance(node, dict) else node[path[-1]]
    # A per-joint or vector list takes the value in every element (a scalar there is a type error).
    node[path[-1]] = [value] * len(target) if isinstance(target, list) else value
    return out


def _field(path) -> str:
    return ".".join(str(k) for k in path if isinstance(k, str))


def _check_refused_or_bounded(doc: dict, field: str, tmp_path) -> None:
    """Refused naming the field, or valid with a work estimate that fits (then it can run to the end)."""
    from igps_cli import preflight

    path = tmp_path / "fuzz.yaml"
    path.write_text(yaml.safe_dump(doc, allow_unicode=True))
    t0 = time.monotonic()
    try:
        cfg = load_config(path)
        work = preflight.check_scenario(cfg, str(path))
    except ConfigError as e:
        msg = str(e)
        assert str(path) in msg or "fuzz.yaml" in msg, msg
        leaf = field.rsplit(".", 1)[-1]
        # the field by its dotted path, or (a cross-field check) its section and its name
        assert field in msg or (field.split(".")[0] in msg and leaf in msg), (field, msg)
    else:
        assert work.sim_s <= cfg.sim.max_duration_s and work.memory_bytes <= preflight.MAX_RUN_BYTES
    assert time.monotonic() - t0 < 5.0


@settings(max_examples=250, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(path=st.sampled_from(NUMERIC_PATHS), value=st.sampled_from(EXTREMES))
def test_every_numeric_field_at_the_extremes(tmp_path, path, value):
    _check_refused_or_bounded(_put(FULL, path, value), _field(path), tmp_path)


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    path=st.sampled_from([p for p in NUMERIC_PATHS if all(isinstance(k, str) for k in p)]),
    text=st.sampled_from(SET_TEXTS),
)
def test_set_values_at_the_extremes(tmp_path, path, text):
    from igps_cli.config import apply_overrides, parse_value

    # What `--set a.b=TEXT` does to the document (apply_overrides on the parsed value), then the same checks.
    field = _field(path)
    doc = apply_overrides(copy.deepcopy(FULL), {field: parse_value(text)})
    _check_refused_or_bounded(doc, field, tmp_path)


def test_the_numeric_fields_are_all_there():
    # The sweep above covers every section of the scenario, so a new numeric field is fuzzed too.
    sections = {p[0] for p in NUMERIC_PATHS}
    assert {"seed", "robot", "trajectory", "sensors", "kf", "controller", "sim", "expect", "tune"} <= sections
    assert {"joint_traj", "pre_plan"} <= sections
    assert len(NUMERIC_PATHS) > 100


@pytest.mark.parametrize(
    "setting",
    [
        "sensors.igps.rate_hz=0.1",  # the slowest rate allowed
        "sensors.igps.orientation_noise_deg=90",  # the noisiest sensor allowed
        "trajectory.eef_step_m=1e-4",  # the finest Cartesian step allowed
        "robot.payload_kg=20",  # the heaviest payload allowed
    ],
)
def test_valid_extremes_run_to_completion_through_the_cli(tmp_path, setting):
    quick = {**SHORT, "trajectory": {**SHORT["trajectory"], "start_settle_s": 0.1, "settle_s": 0.1}}
    path = write_yaml(tmp_path / "edge.yaml", {**quick, "output": {"log": False}})
    r = invoke("run", str(path), "--set", setting, "--quiet", "--json", "--out", str(tmp_path / "r"))
    assert "Traceback" not in r.stderr, r.stderr
    # a limit of the schema is a value it takes: the run completes, it is not refused
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["status"] == "complete"


@pytest.mark.parametrize("text", ["0", "1e-9", "1e300", "-1", "true", ".nan", ".inf"])
def test_set_extremes_through_the_cli(tmp_path, short_yaml, text):
    r = invoke("validate", str(short_yaml), "--set", f"sensors.igps.rate_hz={text}")
    assert r.returncode == 2 and "sensors.igps.rate_hz" in r.stderr and "Traceback" not in r.stderr, r.stderr


def test_an_obstacle_on_the_path_is_named_with_the_path(tmp_path):
    """The case the sweep above found: a box moved onto the robot is named, not only the path it blocks."""
    doc = copy.deepcopy(FULL)
    doc["trajectory"]["obstacles"][0]["position_m"] = [0.0, 0.0, 0.0]
    path = write_yaml(tmp_path / "onto.yaml", doc)
    named = r"trajectory\.waypoints\[0\]: .*trajectory\.obstacles\[0\] \(position_m"
    with pytest.raises(ConfigError, match=named):
        preflight_check(load_config(path), str(path))
    _check_refused_or_bounded(doc, "trajectory.obstacles.position_m", tmp_path)
