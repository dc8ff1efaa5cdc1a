"""run_folder: strict JSON, atomic writes that leave nothing behind, exclusive folders, a kept backend."""

from __future__ import annotations

import json
import math
import os
import subprocess
import threading
from pathlib import Path

import matplotlib
import pytest
from conftest import IGPS

from igps_cli.errors import OutputError
from igps_cli.io.run_folder import (
    create_unique_folder,
    dumps,
    folder_removed_on_refusal,
    loads,
    read_json,
    write_json,
)


def _strict_loads(text: str):
    """A parser that refuses NaN and Infinity, as most JSON parsers outside Python do."""

    def refuse(name: str):
        raise ValueError(f"non-standard JSON constant {name}")

    return json.loads(text, parse_constant=refuse)


def test_non_finite_numbers_are_written_as_null_with_a_note(tmp_path: Path) -> None:
    data = {"metrics": {"path_rms_mm": math.nan, "axis": [1.0, math.inf, -math.inf]}, "ok": 2.5}
    write_json(tmp_path / "s.json", data)
    text = (tmp_path / "s.json").read_text()
    parsed = _strict_loads(text)  # would raise on NaN/Infinity
    assert parsed["metrics"] == {"path_rms_mm": None, "axis": [1.0, None, None]} and parsed["ok"] == 2.5
    assert parsed["nonfinite"] == {
        "metrics.path_rms_mm": "NaN",
        "metrics.axis.1": "Infinity",
        "metrics.axis.2": "-Infinity",
    }
    back = read_json(tmp_path / "s.json")  # the note puts the values back
    assert math.isnan(back["metrics"]["path_rms_mm"]) and back["metrics"]["axis"][1:] == [math.inf, -math.inf]
    assert "nonfinite" not in back


def test_finite_data_is_written_exactly_as_json_dumps_would() -> None:
    data = {"b": 1, "a": [0.1, 2], "c": {"d": None, "e": (1, 2)}}
    assert dumps(data, indent=2) == json.dumps(data, indent=2)
    assert loads(dumps(data)) == json.loads(json.dumps(data))


def test_a_nan_metric_of_a_real_run_is_null_in_summary_json(tmp_path: Path, short_yaml: Path) -> None:
    from igps_cli.config import load_config
    from igps_cli.runner import run_scenario

    # A bound on a metric the scenario cannot measure (no targets) must not put NaN into the file either.
    cfg = load_config(short_yaml, {"expect": {"target_error_mm": {"max": 1.0}}, "output.log": False})
    r = run_scenario(cfg, out_dir=tmp_path)
    _strict_loads((r.run_dir / "summary.json").read_text())
    # A metric made NaN (no samples) is null in the file and NaN again when read back.
    from dataclasses import replace

    from igps_cli.summary import read_summary

    summary = replace(r.summary, metrics=replace(r.summary.metrics, path_rms_mm=math.nan))
    write_json(r.run_dir / "summary.json", summary.to_dict())
    parsed = _strict_loads((r.run_dir / "summary.json").read_text())
    assert parsed["metrics"]["path_rms_mm"] is None
    assert parsed["nonfinite"] == {"metrics.path_rms_mm": "NaN"}
    assert math.isnan(read_summary(r.run_dir).metrics.path_rms_mm)


def _leftovers(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.endswith(".tmp"))


def test_a_failed_serialisation_leaves_the_old_file_and_no_temp_file(tmp_path: Path) -> None:
    target = tmp_path / "summary.json"
    write_json(target, {"status": "complete"})
    before = target.read_text()
    with pytest.raises(TypeError):
        write_json(target, {"status": "complete", "bad": object()})  # fails half-way through the data
    assert target.read_text() == before and _leftovers(tmp_path) == []


@pytest.fixture
def tiny_fs(tmp_path: Path):
    """A 64 KB tmpfs: a real full disk (root only; CI and the developers' machines run as root)."""
    mnt = tmp_path / "tiny"
    mnt.mkdir()
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", str(mnt)], capture_output=True)
    if r.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {r.stderr.decode().strip()}")
    yield mnt
    subprocess.run(["umount", str(mnt)], check=False)


def test_a_full_disk_mid_write_keeps_the_old_file_and_leaves_no_temp_file(tiny_fs: Path) -> None:
    target = tiny_fs / "summary.json"
    write_json(target, {"status": "complete"})
    before = target.read_text()
    with pytest.raises(OutputError, match="No space left on device"):
        write_json(target, {"status": "complete", "filler": "x" * 200_000})
    assert target.read_text() == before and _leftovers(tiny_fs) == []


@pytest.fixture
def read_only(tmp_path: Path):
    """A folder holding batch.json ({"n": 1}) and a read-only view of it: a read-only bind mount as root
    (who ignores permission bits), else the folder itself with its write bit cleared."""
    folder = tmp_path / "rw"
    folder.mkdir()
    write_json(folder / "batch.json", {"n": 1})
    if os.geteuid() != 0:
        folder.chmod(0o500)
        yield folder, folder
        folder.chmod(0o700)
        return
    ro = tmp_path / "ro"
    ro.mkdir()
    if subprocess.run(["mount", "--bind", str(folder), str(ro)], capture_output=True).returncode != 0:
        pytest.skip("cannot bind-mount here")
    try:
        if subprocess.run(["mount", "-o", "remount,ro,bind", str(ro)], capture_output=True).returncode != 0:
            pytest.skip("cannot remount read-only here")
        yield folder, ro
    finally:
        subprocess.run(["umount", str(ro)], check=False)


def test_a_read_only_folder_is_an_output_error_and_the_old_file_stays(read_only) -> None:
    folder, view = read_only
    with pytest.raises(OutputError, match="batch.json: cannot write"):
        write_json(view / "batch.json", {"n": 2})
    assert read_json(view / "batch.json") == {"n": 1} and _leftovers(folder) == []


def test_a_read_only_folder_as_root_still_leaves_no_temp_file(tmp_path: Path, monkeypatch) -> None:
    # Root ignores permissions: make os.replace fail instead, after the temporary file was written.
    target = tmp_path / "tune.json"
    write_json(target, {"n": 1})

    def fail(src, dst):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(os, "replace", fail)
    with pytest.raises(OutputError, match="tune.json: cannot write"):
        write_json(target, {"n": 2})
    monkeypatch.undo()
    assert read_json(target) == {"n": 1} and _leftovers(tmp_path) == []


def test_concurrent_folder_creation_never_shares_a_folder(tmp_path: Path) -> None:
    made: list[Path] = []
    errors: list[BaseException] = []
    start = threading.Barrier(16)

    def make() -> None:
        start.wait()
        try:
            for _ in range(8):
                made.append(create_unique_folder(tmp_path, "same-name"))
        except BaseException as e:  # noqa: BLE001 - reported below
            errors.append(e)

    threads = [threading.Thread(target=make) for _ in range(16)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors
    assert len(made) == 128 and len(set(made)) == 128
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(p.name for p in made)


def test_a_nearly_full_disk_is_refused_and_the_folder_removed(tmp_path: Path) -> None:
    with pytest.raises(OutputError, match="MB free"):
        create_unique_folder(tmp_path, "run", min_free_bytes=1 << 62)
    assert list(tmp_path.iterdir()) == []
    # A parent it made for the run folder goes too (a fresh --out), but not the one that was there.
    with pytest.raises(OutputError, match="MB free"):
        create_unique_folder(tmp_path / "new" / "deeper", "run", min_free_bytes=1 << 62)
    assert list(tmp_path.iterdir()) == []


def test_a_parent_removed_by_another_commands_refusal_is_made_again(tmp_path: Path, monkeypatch) -> None:
    """Two runs into a fresh runs/: the one refused for space removes runs/ while it is empty, which can be
    just before the other's run folder mkdir. That other run must not fail for it."""
    import igps_cli.io.run_folder as RF

    parent, real, raced = tmp_path / "runs", RF.secrets.token_hex, []

    def racing(n: int) -> str:  # drawn right before the mkdir: the other command's rmdir lands here, once
        if not raced:
            raced.append(parent)
            parent.rmdir()
        return real(n)

    monkeypatch.setattr(RF.secrets, "token_hex", racing)
    d = RF.create_unique_folder(parent, "run")
    assert raced and d.is_dir() and d.parent == parent


def test_a_refusal_removes_only_the_empty_folders_it_made(tmp_path: Path) -> None:
    had = tmp_path / "had"
    had.mkdir()
    with pytest.raises(OutputError, match="refused"):
        with folder_removed_on_refusal(had / "a" / "b" / "c") as made:
            assert made.is_dir()
            (had / "a" / "note").write_text("x")  # something in a folder it made: that one stays
            raise OutputError("refused")
    assert sorted(str(p.relative_to(tmp_path)) for p in tmp_path.rglob("*")) == ["had", "had/a", "had/a/note"]
    # Only a refusal: any other error leaves the folders as they are.
    with pytest.raises(KeyError):
        with folder_removed_on_refusal(tmp_path / "x"):
            raise KeyError("bug")
    assert (tmp_path / "x").is_dir()


def test_a_refusal_never_removes_a_folder_another_command_made(tmp_path: Path, monkeypatch) -> None:
    """Two commands into a fresh runs/: the refused one removed what was missing when it looked, though the
    other had made it meanwhile and was about to fill it."""
    runs = tmp_path / "runs"
    lexists = os.path.lexists

    def racing(path) -> bool:  # runs/ is missing when looked at; the other command makes it just after
        if Path(path) == runs and not lexists(path):
            runs.mkdir()
            return False
        return lexists(path)

    monkeypatch.setattr(os.path, "lexists", racing)
    with pytest.raises(OutputError):
        with folder_removed_on_refusal(runs):
            raise OutputError("refused")
    monkeypatch.undo()
    assert runs.is_dir()  # the other command's: not this one's to remove


def test_plots_keep_the_callers_matplotlib_backend(tmp_path: Path) -> None:
    from igps_cli.experiments.kftest import load_kf_test, run_kf_test

    matplotlib.use("svg")  # anything but Agg
    try:
        before = matplotlib.get_backend()
        cfg = load_kf_test(Path(__file__).parent.parent / "configs" / "kf_delayed.yaml", {"duration_s": 1.0})
        r = run_kf_test(cfg, out_dir=tmp_path)
        assert (r.run_dir / "kf.png").stat().st_size > 1000
        from igps_cli.experiments.tuning import Grid, TunePoint, TuneResult, plot_tune

        point = TunePoint("k", {"model": "bias", "q": 1e-6}, 1.0, 2.0, 1e-4, 0.1, math.inf, 1)
        grid = Grid(values={"q": [1e-6]}, models=["bias"], seeds=(1,))
        plot_tune(TuneResult((point,), tmp_path, 1, point), grid, tmp_path / "tune.png")
        assert (tmp_path / "tune.png").read_bytes()[:4] == b"\x89PNG"
        assert matplotlib.get_backend() == before
    finally:
        matplotlib.use("Agg")


def test_a_run_folder_is_readable_as_the_umask_says(tmp_path: Path, short_yaml: Path) -> None:
    """summary.json, scenario.yaml and metadata.yaml were 0600 (mkstemp's mode) beside a 0644 log.mcap:
    unreadable to a CI artifact reader or a Dask worker of another user on a shared disk."""
    out = tmp_path / "runs"
    r = subprocess.run(
        [
            "sh",
            "-c",
            'umask 022; exec "$@"',
            "sh",
            *IGPS,
            "run",
            str(short_yaml),
            "--quiet",
            "--out",
            str(out),
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr
    (run_dir,) = out.iterdir()
    modes = {p.name: p.stat().st_mode & 0o777 for p in run_dir.iterdir()}
    assert modes == dict.fromkeys(["log.mcap", "summary.json", "scenario.yaml", "metadata.yaml"], 0o644)
