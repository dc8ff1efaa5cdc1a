"""The seams the architecture promises (docs/architecture.md), checked on the source's own imports."""

from __future__ import annotations

import ast
from pathlib import Path

import numpy as np
import pytest

PKG = Path(__file__).resolve().parent.parent / "igps_cli"


def imports(path: Path) -> set[str]:
    """Every module a file imports, at any depth (lazy imports inside functions included)."""
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module:
            out.add(node.module)
            out.update(f"{node.module}.{a.name}" for a in node.names)
    return out


def modules() -> list[Path]:
    return sorted(PKG.rglob("*.py"))


def test_only_world_and_scene_import_pybullet():
    allowed = {PKG / "world.py", PKG / "scene.py"}
    offenders = [p.relative_to(PKG) for p in modules() if p not in allowed and "pybullet" in imports(p)]
    assert offenders == []


@pytest.mark.parametrize("path", sorted((PKG / "strategies").glob("*.py")), ids=lambda p: p.name)
def test_strategies_never_import_the_runner_or_the_world(path):
    banned = {"igps_cli.runner", "igps_cli.world", "igps_cli.scene", "pybullet", "igps_cli.io.recorder"}
    assert not {m for m in imports(path) if m in banned or m.split(".")[0] == "pybullet"}


def test_sensors_and_estimation_do_not_import_the_runner():
    for path in [*(PKG / "sensors").glob("*.py"), *(PKG / "estimation").rglob("*.py")]:
        assert "igps_cli.runner" not in imports(path), path


def test_the_kf_test_does_not_import_the_runner():
    # a filter test on made-up data: the run folder's helpers and the versions come from io and versions.py
    for path in (PKG / "experiments" / "kftest").glob("*.py"):
        assert not {m for m in imports(path) if m.startswith("igps_cli.runner")}, path


def test_a_strategy_context_holds_no_truth():
    # What a strategy is handed: the nominal model, the clock, the trajectory request and a log sink.
    from dataclasses import fields

    from igps_cli.strategies import StrategyContext, Tick

    assert {f.name for f in fields(StrategyContext)} == {
        "trajectory",
        "chain",
        "ik",
        "physics_hz",
        "dt_s",
        "log",
    }
    assert {f.name for f in fields(Tick)} == {"k", "index", "encoder", "poses", "estimate"}


def test_the_registries_name_every_builtin():
    from igps_cli.estimation.models import FILTER_MODELS
    from igps_cli.sensors import SENSOR_TYPES
    from igps_cli.strategies import registry

    assert list(registry())[:4] == ["none", "pre_plan", "joint_traj", "joint_loop"]
    assert set(FILTER_MODELS) == {"thesis", "constant_velocity", "bias", "bias_rate"}
    assert list(SENSOR_TYPES) == ["encoder", "igps"]


def test_a_strategy_section_is_validated_by_the_strategy_options_model():
    from igps_cli.config import ConfigError, validate_dict
    from igps_cli.strategies.joint_traj import JointTrajOptions
    from igps_cli.strategies.pre_plan import PrePlanOptions

    cfg = validate_dict({"strategy": "pre_plan", "pre_plan": {"target_spacing_m": 0.1}}, "t.yaml")
    assert isinstance(cfg.strategy_options(), PrePlanOptions)
    assert cfg.strategy_options().target_spacing_m == 0.1
    assert isinstance(cfg.joint_traj, JointTrajOptions)
    with pytest.raises(ConfigError, match=r"t\.yaml: pre_plan: average_window_s must not be longer"):
        validate_dict({"pre_plan": {"settle_s": 0.1, "average_window_s": 0.2}}, "t.yaml")
    with pytest.raises(ConfigError, match=r"t\.yaml: joint_traj\.gian: unknown key"):
        validate_dict({"joint_traj": {"gian": 1.0}}, "t.yaml")
    with pytest.raises(ConfigError, match=r"t\.yaml: strategy: unknown strategy 'joint_trajectory'"):
        validate_dict({"strategy": "joint_trajectory"}, "t.yaml")
    with pytest.raises(ConfigError, match=r"t\.yaml: kf\.model: unknown Kalman-filter model 'kalman'"):
        validate_dict({"kf": {"model": "kalman"}}, "t.yaml")


def test_a_filter_model_is_built_from_its_registry_entry():
    from igps_cli.config import KfConfig
    from igps_cli.estimation.models import build_filter_model, filter_model

    model = build_filter_model(KfConfig(model="bias", q_bias=2e-9), 0.008, np.full(6, 0.1))
    assert model.n == 12 and model.Q[6, 6] == 2e-9 and model.x0[0] == 0.1
    assert filter_model("bias").link_side_output and not filter_model("thesis").link_side_output
    assert "q_bias" in filter_model("bias").params and "q_bias" not in filter_model("thesis").params


def test_every_design_note_the_code_cites_is_in_the_repository():
    """Comments cite docs/DESIGN.md and its sections: a fresh clone must hold the file and those headings."""
    import re

    root = PKG.parent
    design = root / "docs" / "DESIGN.md"
    notes = design.read_text()
    headings = [line.lstrip("#").strip() for line in notes.splitlines() if line.startswith("#")]
    cited = 0
    sources = [*PKG.rglob("*.py"), *(root / "configs").rglob("*.yaml"), *(root / "tests").glob("*.py")]
    for path in [*sources, root / "README.md"]:
        if path.name == "test_architecture.py":  # this test's own text
            continue
        for m in re.finditer(r"(\S*)DESIGN\.md(?:\s*\"([^\"]+)\")?", path.read_text()):
            cited += 1
            assert m.group(1).endswith("docs/"), (
                f"{path.relative_to(root)}: {m.group(0)!r} is not docs/DESIGN.md"
            )
            section = m.group(2)
            if section is not None:  # a named part: a heading starts with it, or it is a bold term there
                found = any(h.startswith(section) for h in headings) or f"**{section}**" in notes
                assert found, f"{path.relative_to(root)}: {section!r} is not in docs/DESIGN.md"
    assert cited >= 10  # the comments that cite it (joint_traj's form, the metrics, the scored window, ...)
