"""``make bench``'s account of a closed loop (``bench_loop_parts``): it times a real run, leaves no trace.

Its figures are printed, never asserted as speeds here; what is tested is that the account is sound: the
timers are put back, the timed run is the same run (same numbers), every part is counted inside the control
ticks only, and the parts never add up to more than the loop they sit in.
"""

from __future__ import annotations

import json
from pathlib import Path

from benchmarks.bench import LOOP_PARTS, bench_loop_parts, loop_part_methods
from igps_cli.config import REPO_ROOT, load_config
from igps_cli.runner import Simulation, run_scenario


def _methods() -> dict[tuple[str, str], object]:
    out = {("Simulation", "control_tick"): Simulation.__dict__["control_tick"]}
    for _, cls, method in loop_part_methods():
        out[(cls.__name__, method)] = cls.__dict__[method]
    return out


def test_loop_parts_account_for_a_real_run_and_put_the_methods_back(tmp_path: Path) -> None:
    before = _methods()
    r = bench_loop_parts(repeats=1)
    assert _methods() == before  # every timer removed: later runs are untimed

    parts = r["parts_s"]
    assert set(parts) == set(LOOP_PARTS)
    assert all(s > 0.0 for s in parts.values())  # each part is called inside the ticks of joint_traj.yaml
    assert r["own_parts_s"] == sum(parts.values())
    assert 0.0 < r["own_parts_s"] < r["loop_s"]  # the parts sit inside the loop and do not fill it
    cfg = load_config(REPO_ROOT / "configs" / "joint_traj.yaml")
    untimed = run_scenario(cfg, out_dir=tmp_path)
    # the control ticks of the timed run: the same number as a plain run of the scenario
    assert r["ticks"] == round(untimed.summary.sim_duration_s * cfg.controller.rate_hz)
    assert r["rest_per_tick_us"] > 0.0
    assert r["ratio_parts_to_bare"] < r["ratio_loop_to_bare"]


def test_the_timed_run_gives_the_plain_runs_numbers(tmp_path: Path, monkeypatch) -> None:
    """The timers only read a clock: the run under them writes the metrics a plain run writes."""
    import benchmarks.bench as bench
    import igps_cli.runner as runner

    seen = []
    plain_run = runner.run_scenario

    def keep(cfg, **kwargs):
        result = plain_run(cfg, out_dir=tmp_path / "timed")
        seen.append(result)
        return result

    monkeypatch.setattr(runner, "run_scenario", keep)
    bench.bench_loop_parts(repeats=1)
    monkeypatch.undo()
    cfg = load_config(REPO_ROOT / "configs" / "joint_traj.yaml")
    plain = run_scenario(cfg, out_dir=tmp_path / "plain")
    (timed,) = seen
    assert (
        json.loads((timed.run_dir / "summary.json").read_text())["metrics"]
        == json.loads((plain.run_dir / "summary.json").read_text())["metrics"]
    )
    assert (timed.run_dir / "log.mcap").read_bytes() == (plain.run_dir / "log.mcap").read_bytes()
