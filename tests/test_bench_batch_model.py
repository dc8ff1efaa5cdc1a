"""The batch model `make bench` uses to say what --jobs 2 pays once and from how many runs it reaches 1.9x."""

from __future__ import annotations

import math
from pathlib import Path

from conftest import SHORT, write_yaml

from benchmarks.bench import _batch_run_walls, batch_size_model


def _measured(once_1: float, run_1: float, once_2: float, run_2: float, n: int) -> dict[str, float]:
    """Two commands of ``n`` runs: the serial one's runs take ``run_1`` each, the pool's ``run_2`` each."""
    return {
        "runs": float(n),
        "jobs1_wall_s": once_1 + n * run_1,
        "jobs1_runs_s": n * run_1,
        "jobs2_wall_s": once_2 + n * run_2 / 2,
        "jobs2_runs_s": n * run_2,
    }


def test_the_commands_split_into_what_is_paid_once_and_per_run() -> None:
    fit = batch_size_model(_measured(0.8, 2.0, 1.6, 2.0, 8))
    assert math.isclose(fit["jobs1_once_s"], 0.8) and math.isclose(fit["jobs1_per_run_s"], 2.0)
    assert math.isclose(fit["jobs2_once_s"], 1.6) and math.isclose(fit["jobs2_per_run_s"], 1.0)
    assert math.isclose(fit["slowdown"], 0.0, abs_tol=1e-12) and math.isclose(fit["bound"], 2.0)
    n = int(fit["runs_for_target"])
    # The smallest batch at 1.9x: one run fewer falls short.
    assert (0.8 + 2.0 * n) / (1.6 + n) >= 1.9 > (0.8 + 2.0 * (n - 1)) / (1.6 + (n - 1))
    assert n == 23


def test_runs_slower_two_at_a_time_bound_the_speed_up_whatever_the_size() -> None:
    fit = batch_size_model(_measured(0.8, 2.0, 1.6, 2.12, 8))
    assert math.isclose(fit["slowdown"], 0.06) and math.isclose(fit["bound"], 2 / 1.06)
    # What is paid once asks the same number of runs as without the slowdown: the two bounds are apart.
    assert fit["runs_for_target"] == 23


def test_a_batch_already_past_1_9x_needs_one_run() -> None:
    assert batch_size_model(_measured(1.0, 2.0, 0.2, 2.0, 8))["runs_for_target"] == 1


def test_the_run_walls_come_from_a_real_batch_folder(tmp_path: Path) -> None:
    """The bench reads what `igps batch` writes: one results/<id>.json per run with its wall_s."""
    from igps_cli.experiments.batch import Matrix, plan_batch, run_batch

    scenario = write_yaml(tmp_path / "s.yaml", SHORT)
    plan = plan_batch([scenario], matrix=Matrix((("seed", (1, 2)),)))
    res = run_batch(plan, out_dir=tmp_path / "b", jobs=1)
    walls = _batch_run_walls(tmp_path / "b")
    assert len(walls) == 2 and all(w > 0 for w in walls)
    assert sorted(walls) == sorted(r.wall_s for r in res.records)
