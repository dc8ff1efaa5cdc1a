"""Scenario documents, fuzzed: invalid ones exit 2 naming the field, in bounded time; valid ones run.

Counts per CI run: INVALID_EXAMPLES generated invalid documents validated in-process, the hand-made hostile
files below through the real CLI, and VALID_EXAMPLES generated valid scenarios run end to end.
"""

from __future__ import annotations

import copy
import math
import time

import pytest
import yaml
from conftest import SHORT, run_cli, write_yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from igps_cli.config import ConfigError, load_config
from igps_cli.runner import run_scenario

INVALID_EXAMPLES = 300
VALID_EXAMPLES = 8

#: Leaf fields and a value each must refuse.
BAD_VALUES = st.one_of(
    st.text(min_size=1, max_size=8).filter(lambda s: not s.strip().lstrip("-").replace(".", "").isdigit()),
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
    try:
        load_config(path)
    except ConfigError as e:
        msg = str(e)
        assert str(path) in msg
        assert field.split(".")[0] in msg or "rate_hzz" in msg, msg
    else:  # a few generated values are legal (a bare list for a per-joint field, a big seed ...)
        assert not (isinstance(value, float) and not math.isfinite(value)), (field, value)
    assert time.monotonic() - t0 < 1.5


HOSTILE = {
    "huge list": "trajectory:\n  waypoints:\n" + "    - [0.4, 0.0, 0.3, 1, 0, 0, 0]\n" * 20000,
    "alias bomb": "a: &a [1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0]\n"
    + "".join(f"{n}: &{n} [{', '.join(['*' + p] * 9)}]\n" for p, n in zip("abcdefg", "bcdefgh", strict=False))
    + "trajectory:\n  waypoints: *h\n",
    "python object": "name: !!python/object/apply:os.system ['echo pwned']\n",
    "deep nesting": "robot: " + "[" * 5000 + "]" * 5000 + "\n",
    "not a mapping": "- just\n- a list\n",
    "tabs": "robot:\n\tpayload_kg: 1\n",
}


@pytest.mark.parametrize("case", list(HOSTILE))
def test_hostile_files_exit_2_quickly(tmp_path, case):
    path = tmp_path / "hostile.yaml"
    path.write_text(HOSTILE[case])
    t0 = time.monotonic()
    r = run_cli("validate", str(path), timeout=60)
    assert r.returncode == 2, r.stderr
    assert str(path) in r.stderr and "Traceback" not in r.stderr
    assert time.monotonic() - t0 < 20
    assert not (tmp_path / "pwned").exists()


def test_non_utf8_bytes_exit_2(tmp_path):
    path = tmp_path / "bytes.yaml"
    path.write_bytes(b"name: \xff\xfe\x00bad\n")
    r = run_cli("validate", str(path))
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
