"""igps batch: expansion, validation, reports, resume; execution on a local pool and on a real Dask cluster.

The Dask tests start a real scheduler and real workers as subprocesses on 127.0.0.1 (port 0, scheduler file),
not an in-process LocalCluster and not a mock, and kill a worker with SIGKILL in the middle of a batch.
Every subprocess is bounded (death/idle time-outs) and killed at teardown.
"""

from __future__ import annotations

import copy
import json
import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from xml.etree import ElementTree as ET

import pytest
import yaml
from conftest import SHORT, URDF, diverging_scenario, invoke, write_yaml

from igps_cli.config import ConfigError, deep_merge
from igps_cli.experiments import batch as B
from igps_cli.experiments.executors import (
    REFUSED_GRACE_S,
    DaskExecutor,
    ExecutorError,
    Job,
    _check_listening,
    make_executor,
)
from igps_cli.metrics import ErrorMetrics

# --------------------------------------------------------------------------------------------- helpers


def scenario(name: str, **sections) -> dict:
    """SHORT with a name and some sections merged in."""
    return deep_merge(copy.deepcopy(SHORT), {"name": name, **sections})


#: SHORT at a tenth of the speed: 20 s simulated, about 2 s of wall time, to kill a worker in the middle.
SLOW = {"trajectory": {"max_tool_speed_m_s": 0.01}}


def metrics_by_label(result: B.BatchResult) -> dict[str, ErrorMetrics]:
    return {r.run.label: r.summary.metrics for r in result.records}


# A JUnit schema written for these tests after the structure that Jenkins' and Ant's JUnit schemas describe
# (what GitHub test reporters, GitLab and Jenkins read), with counts and times typed: a bad number fails.
JUNIT_XSD = """<?xml version="1.0" encoding="UTF-8"?>
<xs:schema xmlns:xs="http://www.w3.org/2001/XMLSchema">
  <xs:simpleType name="count"><xs:restriction base="xs:nonNegativeInteger"/></xs:simpleType>
  <xs:simpleType name="seconds">
    <xs:restriction base="xs:decimal"><xs:minInclusive value="0"/></xs:restriction>
  </xs:simpleType>
  <xs:complexType name="problem" mixed="true">
    <xs:attribute name="message" type="xs:string" use="required"/>
    <xs:attribute name="type" type="xs:string" use="optional"/>
  </xs:complexType>
  <xs:complexType name="testcase">
    <xs:sequence>
      <xs:choice minOccurs="0" maxOccurs="1">
        <xs:element name="skipped" type="xs:string"/>
        <xs:element name="error" type="problem"/>
        <xs:element name="failure" type="problem"/>
      </xs:choice>
      <xs:element name="system-out" type="xs:string" minOccurs="0"/>
      <xs:element name="system-err" type="xs:string" minOccurs="0"/>
    </xs:sequence>
    <xs:attribute name="name" type="xs:string" use="required"/>
    <xs:attribute name="classname" type="xs:string" use="required"/>
    <xs:attribute name="time" type="seconds" use="required"/>
  </xs:complexType>
  <xs:complexType name="property">
    <xs:attribute name="name" type="xs:string" use="required"/>
    <xs:attribute name="value" type="xs:string" use="required"/>
  </xs:complexType>
  <xs:complexType name="properties">
    <xs:sequence><xs:element name="property" type="property" maxOccurs="unbounded"/></xs:sequence>
  </xs:complexType>
  <xs:complexType name="testsuite">
    <xs:sequence>
      <xs:element name="properties" type="properties" minOccurs="0"/>
      <xs:element name="testcase" type="testcase" minOccurs="0" maxOccurs="unbounded"/>
      <xs:element name="system-out" type="xs:string" minOccurs="0"/>
      <xs:element name="system-err" type="xs:string" minOccurs="0"/>
    </xs:sequence>
    <xs:attribute name="name" type="xs:string" use="required"/>
    <xs:attribute name="tests" type="count" use="required"/>
    <xs:attribute name="failures" type="count" use="required"/>
    <xs:attribute name="errors" type="count" use="required"/>
    <xs:attribute name="skipped" type="count" use="optional"/>
    <xs:attribute name="time" type="seconds" use="required"/>
    <xs:attribute name="timestamp" type="xs:dateTime" use="optional"/>
    <xs:attribute name="hostname" type="xs:string" use="optional"/>
  </xs:complexType>
  <xs:element name="testsuites">
    <xs:complexType>
      <xs:sequence><xs:element name="testsuite" type="testsuite" maxOccurs="unbounded"/></xs:sequence>
      <xs:attribute name="name" type="xs:string" use="optional"/>
      <xs:attribute name="tests" type="count" use="optional"/>
      <xs:attribute name="failures" type="count" use="optional"/>
      <xs:attribute name="errors" type="count" use="optional"/>
      <xs:attribute name="skipped" type="count" use="optional"/>
      <xs:attribute name="time" type="seconds" use="optional"/>
    </xs:complexType>
  </xs:element>
</xs:schema>
"""


def validate_junit(text: str) -> None:
    """Against JUNIT_XSD with lxml (a dependency of pytorch-kinematics); xmlschema is not installed."""
    etree = pytest.importorskip("lxml.etree")
    schema = etree.XMLSchema(etree.fromstring(JUNIT_XSD.encode()))
    doc = etree.fromstring(text.encode())
    assert schema.validate(doc), schema.error_log


# ------------------------------------------------------------------------------- matrix and planning


def test_matrix_is_the_cartesian_product_with_stable_names(tmp_path):
    m = B.parse_matrix(
        {"strategy": ["none", "joint_traj"], "seed": [1, 2], "set": {"sensors.igps.rate_hz": [20, 40]}}, "m"
    )
    points = m.points()
    assert len(points) == 8
    assert points[0] == {"strategy": "none", "seed": 1, "sensors.igps.rate_hz": 20}
    assert points[1] == {"strategy": "none", "seed": 1, "sensors.igps.rate_hz": 40}  # last axis fastest
    assert points[-1] == {"strategy": "joint_traj", "seed": 2, "sensors.igps.rate_hz": 40}
    f = write_yaml(tmp_path / "short.yaml", scenario("short"))
    plan = B.plan_batch([f], matrix=m)
    labels = [p.label for p in plan]
    assert labels[:2] == ["none s1 sensors.igps.rate_hz=20", "none s1 sensors.igps.rate_hz=40"]
    assert len(set(labels)) == len({p.id for p in plan}) == 8
    # Stable: the same inputs give the same ids and labels in a new plan (and in a new process, see resume).
    again = B.plan_batch([f], matrix=m)
    assert [(p.id, p.label) for p in again] == [(p.id, p.label) for p in plan]
    # The matrix value reaches the scenario; --set applies to all, the matrix over it.
    assert {p.scenario["sensors"]["igps"]["rate_hz"] for p in plan} == {20, 40}
    over = B.plan_batch([f], matrix=m, overrides={"sensors.igps.rate_hz": 10, "kf.q": 2e-6})
    assert {p.scenario["sensors"]["igps"]["rate_hz"] for p in over} == {20, 40}
    assert {p.scenario["kf"]["q"] for p in over} == {2e-6}
    assert {p.id for p in over}.isdisjoint({p.id for p in plan})


def test_matrix_files_and_batch_files(tmp_path):
    (tmp_path / "suite" / "deep").mkdir(parents=True)
    write_yaml(tmp_path / "suite" / "a.yaml", scenario("a"))
    write_yaml(tmp_path / "suite" / "deep" / "b.yml", scenario("b"))
    (tmp_path / "suite" / ".hidden.yaml").write_text("not: a scenario\n")
    # A folder is searched recursively, hidden files skipped, sorted.
    assert [p.name for p in B.plan_batch([tmp_path / "suite"])] == ["a", "b"]
    # A glob is expanded here too; the same file reached twice runs once.
    assert [p.name for p in B.plan_batch([str(tmp_path / "suite" / "*.yaml"), tmp_path / "suite"])] == [
        "a",
        "b",
    ]
    # A batch file lists scenarios (relative to itself) and a matrix; --matrix replaces same-named axes.
    bf = write_yaml(
        tmp_path / "ci.yaml", {"scenarios": ["suite/a.yaml"], "matrix": {"strategy": ["none", "joint_traj"]}}
    )
    assert [p.label for p in B.plan_batch([bf])] == ["none s3", "joint_traj s3"]
    mf = write_yaml(tmp_path / "m.yaml", {"strategy": ["joint_loop"], "seed": [5, 6]})
    assert [p.label for p in B.plan_batch([bf], matrix=B.load_matrix(mf))] == [
        "joint_loop s5",
        "joint_loop s6",
    ]
    with pytest.raises(ConfigError, match=r"matrix: unknown key\(s\) seeds"):
        B.parse_matrix({"seeds": [1, 2]}, "m.yaml")
    with pytest.raises(ConfigError, match="at least one value"):
        B.parse_matrix({"strategy": []}, "m.yaml")


def test_a_matrix_path_is_relative_to_the_matrix_file_and_made_absolute(tmp_path, monkeypatch):
    """It was looked up in the working folder and kept as typed in the run's scenario (and identity)."""
    study = tmp_path / "study"
    study.mkdir()
    (study / "my.urdf").write_text(URDF.read_text())
    s = write_yaml(tmp_path / "s.yaml", scenario("s"))
    monkeypatch.chdir(tmp_path)  # not the matrix file's folder: my.urdf is not here
    mf = write_yaml(study / "m.yaml", {"set": {"robot.urdf": ["my.urdf"]}})
    bf = write_yaml(study / "ci.yaml", dict(scenarios=[str(s)], matrix={"set": {"robot.urdf": ["my.urdf"]}}))
    for run in (*B.plan_batch([s], matrix=B.load_matrix(mf)), *B.plan_batch([bf])):
        assert run.scenario["robot"]["urdf"] == str(study / "my.urdf")
        assert run.overrides == {"robot.urdf": str(study / "my.urdf")}
    # the file named by the resolved path is what the run reads: a different file, a different identity
    (study / "other.urdf").write_text(URDF.read_text())
    other = B.plan_batch([s], matrix=B.parse_matrix({"set": {"robot.urdf": ["other.urdf"]}}, "m", study))
    assert other[0].id != B.plan_batch([s], matrix=B.load_matrix(mf))[0].id


def test_every_invalid_file_is_reported_before_anything_runs(tmp_path):
    suite = tmp_path / "suite"
    suite.mkdir()
    write_yaml(suite / "good.yaml", scenario("good"))
    write_yaml(suite / "typo.yaml", {**scenario("typo"), "strategy": "joint_trajectory"})
    write_yaml(suite / "unknown_key.yaml", {**scenario("unknown"), "sensor": {}})
    (suite / "broken.yaml").write_text("name: [unclosed\n")
    write_yaml(suite / "missing_urdf.yaml", scenario("nourdf", robot={"urdf": "nowhere/ur5.urdf"}))
    matrix = B.Matrix((("sensors.igps.rate_hz", (40, 5000)),))  # one matrix point invalid for every file
    out = tmp_path / "out"
    with pytest.raises(B.InvalidBatch) as e:
        B.batch([suite, tmp_path / "absent.yaml"], out_dir=out, matrix=matrix)
    text = "\n".join(e.value.problems)
    for name in ("typo.yaml", "unknown_key.yaml", "broken.yaml", "missing_urdf.yaml", "absent.yaml"):
        assert name in text, text
    assert "good.yaml [sensors.igps.rate_hz=5000]" in text  # the bad matrix point, named
    assert "sensors.igps.rate_hz = 5000 Hz is faster than the physics" in text
    assert not out.exists()  # nothing ran: no batch folder, no run folder


# ------------------------------------------------------------------------------------ local batches


@pytest.fixture(scope="module")
def local_batch(tmp_path_factory):
    """A passing, a failing and an erroring scenario, run once on the local process pool (2 workers)."""
    root = tmp_path_factory.mktemp("local_batch")
    suite = root / "suite"
    suite.mkdir()
    write_yaml(suite / "a_pass.yaml", scenario("pass", expect={"path_rms_mm": {"max": 100.0}}))
    write_yaml(suite / "b_fail.yaml", scenario("fail", expect={"path_rms_mm": {"max": 0.001, "min": 0.0}}))
    write_yaml(suite / "c_error.yaml", diverging_scenario())
    out = root / "out"
    seen = []
    result = B.batch([suite], out_dir=out, jobs=2, on_result=seen.append)
    return suite, out, result, seen


def test_statuses_exit_code_and_batch_json(local_batch):
    suite, out, result, seen = local_batch
    assert [r.status for r in result.records] == ["passed", "failed", "error"]
    assert result.exit_code == 1
    assert (result.passed, result.failed, result.errors, result.computed, result.reused) == (1, 1, 1, 3, 0)
    assert len(seen) == 3  # on_result once per run, for the progress bar
    fail = result.records[1]
    assert fail.failed_expectations[0].metric == "path_rms_mm"
    assert "diverged at t =" in result.records[2].error
    data = json.loads((out / "batch.json").read_text())
    assert data["finished"] is True
    assert data["counts"] == {
        "runs": 3, "passed": 1, "failed": 1, "errors": 1, "pending": 0, "computed": 3, "reused": 0
    }  # fmt: skip
    # One result file per run, written as it finished; run folders beside them.
    for entry in data["runs"]:
        stored = json.loads((out / entry["result_file"]).read_text())
        assert stored["id"] == entry["id"] and stored["status"] == entry["status"]
    assert Path(result.records[0].run_dir).parent == out
    assert (Path(result.records[0].run_dir) / "summary.json").is_file()
    # The run that diverged made its folder before it did: the record points to what ran, as a CI job
    # that keeps the failed runs' logs needs (a finished run is one with a summary, not one with a folder).
    error = result.records[2]
    assert error.summary is None and Path(error.run_dir).parent == out
    kept = json.loads((Path(error.run_dir) / "summary.json").read_text())
    assert kept["status"] == "failed" and "diverged at t =" in kept["error"]
    assert data["runs"][2]["run_dir"] == error.run_dir


def test_only_passing_runs_exit_0(local_batch):
    suite, out, _, _ = local_batch
    plan = B.plan_batch([suite / "a_pass.yaml"])
    res = B.run_batch(plan, out_dir=out, resume=True)
    assert (res.exit_code, res.computed, res.reused) == (0, 0, 1)


def test_junit_report(local_batch, tmp_path):
    suite, _, result, _ = local_batch
    text = B.junit_xml(result)
    validate_junit(text)
    root = ET.fromstring(text)
    (ts,) = root.findall("testsuite")
    assert {k: ts.get(k) for k in ("tests", "failures", "errors")} == {
        "tests": "3",
        "failures": "1",
        "errors": "1",
    }
    assert float(ts.get("time")) > 0
    cases = ts.findall("testcase")
    assert [c.get("classname") for c in cases] == [
        str((suite / n).resolve()) for n in ("a_pass.yaml", "b_fail.yaml", "c_error.yaml")
    ]
    assert [c.get("name") for c in cases] == ["none s3", "none s3", "none s3"]
    assert cases[0].find("failure") is None and cases[0].find("error") is None
    failure = cases[1].find("failure")
    measured = result.records[1].summary.metrics.path_rms_mm
    assert "path_rms_mm = " in failure.get("message") and "expected <= 0.001" in failure.get("message")
    assert f"measured {measured!r}" in failure.text and "bound >= 0 and <= 0.001" in failure.text
    error = cases[2].find("error")
    assert "diverged at t =" in error.get("message")
    assert f"run folder: {result.records[2].run_dir}" in cases[2].find("system-out").text
    # Written where asked, folders made.
    B.write_report(tmp_path / "reports" / "junit.xml", text)
    assert ET.parse(tmp_path / "reports" / "junit.xml").getroot().tag == "testsuites"


def test_markdown_summary_has_the_table(local_batch):
    _, _, result, _ = local_batch
    md = B.markdown_summary(result)
    lines = md.splitlines()
    assert lines[2].startswith("3 runs: 1 passed, 1 failed, 1 errors (3 computed, 0 reused; ")
    header = next(i for i, line in enumerate(lines) if line.startswith("| ") and "scenario" in line)
    assert "path RMS (mm)" in lines[header] and "expectations" in lines[header]
    assert set(lines[header + 1]) <= set("|:-")
    rows = lines[header + 2 : header + 5]
    assert len(rows) == 3 and all(r.startswith("| ") for r in rows)
    assert "a_pass.yaml" in rows[0] and "pass 1/1" in rows[0]
    assert "b_fail.yaml" in rows[1] and "FAIL 1 of 1" in rows[1]
    assert "c_error.yaml" in rows[2] and "error" in rows[2]
    assert f"{result.records[0].summary.metrics.path_rms_mm:.3f}" in rows[0]
    assert "### Failures" in md and "diverged at t =" in md


def test_resume_recomputes_nothing(local_batch):
    suite, out, first, _ = local_batch
    files = sorted((out / "results").glob("*.json"))
    stamps = {f: f.stat().st_mtime_ns for f in files}
    runs_before = sorted(p.name for p in out.iterdir() if p.is_dir() and p.name != "results")
    again = B.batch([suite], out_dir=out, jobs=2, resume=True)
    assert (again.computed, again.reused) == (0, 3)
    assert [r.status for r in again.records] == ["passed", "failed", "error"]
    for a, b in zip(again.records, first.records, strict=True):
        assert a.run.id == b.run.id and a.summary == b.summary and a.reused
    assert {f: f.stat().st_mtime_ns for f in files} == stamps
    assert sorted(p.name for p in out.iterdir() if p.is_dir() and p.name != "results") == runs_before
    assert json.loads((out / "batch.json").read_text())["counts"]["computed"] == 0
    # The same in a fresh process (the identity hash is stable across interpreters).
    r = subprocess.run(
        [sys.executable, "-c", "from igps_cli.experiments import batch as B; "
         f"print(B.batch([{str(suite)!r}], out_dir={str(out)!r}, resume=True).computed)"],
        capture_output=True, text=True, timeout=120, env={**os.environ, "PYTHONHASHSEED": "random"},
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip().splitlines()[-1] == "0"


def test_resume_reruns_lost_runs_only(local_batch):
    suite, out, _, _ = local_batch
    plan = B.plan_batch([suite])
    path = out / "results" / f"{plan[0].id}.json"
    data = json.loads(path.read_text())
    path.write_text(
        json.dumps({**data, "status": "error", "summary": None, "lost": True, "error": "worker died"})
    )
    again = B.run_batch(plan, out_dir=out, jobs=1, resume=True)
    assert (again.computed, again.reused) == (1, 2)
    assert again.records[0].status == "passed" and not again.records[0].reused


def test_local_pool_survives_a_killed_worker(tmp_path):
    psutil = pytest.importorskip("psutil")
    f = write_yaml(tmp_path / "slow.yaml", scenario("slow", **SLOW))
    plan = B.plan_batch([f], matrix=B.Matrix((("seed", (1, 2, 3)),)))
    killed: list[int] = []

    def pool_workers():
        # Pool workers are forked by multiprocessing's fork server (a child of this process) or spawned.
        for c in psutil.Process().children(recursive=True):
            try:
                cmd = " ".join(c.cmdline())
                if "multiprocessing" in cmd and "resource_tracker" not in cmd and c.cpu_percent(0.05) > 20:
                    yield c
            except psutil.Error:
                continue

    def killer():
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and not killed:
            # A worker that has made its run folder is in the middle of a run.
            if interrupted_run_folders(tmp_path / "out"):
                busy = next(pool_workers(), None)
                if busy is not None:
                    time.sleep(0.3)
                    busy.send_signal(signal.SIGKILL)
                    killed.append(busy.pid)
            time.sleep(0.05)

    t = threading.Thread(target=killer, daemon=True)
    t.start()
    res = B.run_batch(plan, out_dir=tmp_path / "out", jobs=2)
    t.join(timeout=5)
    assert killed, "no busy pool worker was found to kill"
    assert [r.status for r in res.records] == ["passed"] * 3, [r.error for r in res.records]
    assert interrupted_run_folders(tmp_path / "out")  # the killed attempt, redone in a fresh pool


# ------------------------------------------------------------------------------------------- executors


def test_executor_factory_arguments():
    with pytest.raises(ConfigError, match="choose from local, dask"):
        make_executor("spark")
    with pytest.raises(ConfigError, match="--scheduler needs --executor dask"):
        make_executor("local", scheduler="tcp://127.0.0.1:8786")
    with pytest.raises(ExecutorError, match="cannot connect"):
        list(DaskExecutor(scheduler="tcp://127.0.0.1:9", connect_timeout_s=1.0)([Job("one", SHORT, None)], 1))


@pytest.mark.parametrize(
    "address, why",
    [
        ("tcp://127.0.0.1:9", "connection refused: nothing listens on port 9"),
        ("127.0.0.1:9", "connection refused: nothing listens on port 9"),
        ("tcp://nosuchhost.invalid:8786", "no host 'nosuchhost.invalid'"),
    ],
)
def test_a_scheduler_address_nothing_answers_at_is_named_at_once(address, why):
    """distributed retries a refused connection and an unknown host for its whole timeout (20 s).

    An unknown host is final; a refused port is tried for REFUSED_GRACE_S (a scheduler still starting).
    """
    t0 = time.monotonic()
    with pytest.raises(ExecutorError, match=re.escape(f"--scheduler {address}: cannot connect ({why}")):
        DaskExecutor(scheduler=address, connect_timeout_s=20.0).check()
    assert time.monotonic() - t0 < REFUSED_GRACE_S + 4.0  # a hang guard: the 20 s timeout is not waited out


def test_a_scheduler_that_starts_listening_within_the_grace_is_not_refused():
    """``dask scheduler &`` then igps at once: the port is bound a moment later, and that is no error."""
    import socket
    import threading

    probe = socket.socket()
    probe.bind(("127.0.0.1", 0))
    port = probe.getsockname()[1]
    probe.close()  # a free port, refused until the listener below binds it
    listener = socket.socket()

    def start_late() -> None:
        time.sleep(1.0)
        listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        listener.bind(("127.0.0.1", port))
        listener.listen()

    thread = threading.Thread(target=start_late, daemon=True)
    thread.start()
    try:
        _check_listening(f"tcp://127.0.0.1:{port}", 20.0)  # returns once the port answers
    finally:
        thread.join()
        listener.close()


def test_a_server_that_is_no_dask_scheduler_is_named_and_not_waited_on_for_ever(tmp_path):
    """An HTTP server on the port: distributed's Client waited on it for ever; now one message, exit 2."""
    import http.server
    import threading

    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), http.server.SimpleHTTPRequestHandler)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    try:
        address = f"tcp://127.0.0.1:{server.server_address[1]}"
        with pytest.raises(ExecutorError, match="answers, but not as a Dask scheduler"):
            DaskExecutor(scheduler=address, connect_timeout_s=2.0).check()
        with pytest.raises(ExecutorError, match="answers, but not as a Dask scheduler"):
            list(DaskExecutor(scheduler=address, connect_timeout_s=2.0)([Job("one", SHORT, None)], 1))
    finally:
        server.shutdown()
        server.server_close()


def test_local_executor_does_not_import_dask():
    code = (
        "import sys; from igps_cli.experiments import batch, executors; "
        "ex = executors.make_executor('local'); list(ex([], 2)); "
        "print('distributed' in sys.modules or 'dask' in sys.modules)"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.stdout.strip() == "False", r.stderr


# ---------------------------------------------------------------------------- a real Dask cluster


class DaskCluster:
    """A scheduler and workers as subprocesses on 127.0.0.1, each bounded in time and killed at stop()."""

    def __init__(self, folder: Path, env: dict[str, str] | None = None) -> None:
        self.folder = folder
        # As recommended for igps workers: the sampling profiler slows the simulation loop.
        self.env = {**os.environ, "DASK_DISTRIBUTED__WORKER__PROFILE__ENABLED": "False", **(env or {})}
        self.file = folder / "scheduler.json"
        self.procs: list[subprocess.Popen] = []
        self.workers: dict[str, subprocess.Popen] = {}
        self.address = ""

    def _spawn(self, args: list[str], log: str) -> subprocess.Popen:
        with open(self.folder / log, "wb") as fh:
            p = subprocess.Popen(
                [sys.executable, "-m", *args],
                stdout=fh,
                stderr=subprocess.STDOUT,
                env=self.env,
                start_new_session=True,
            )
        self.procs.append(p)
        return p

    def start(self, n_workers: int) -> DaskCluster:
        self._spawn(
            [
                "distributed.cli.dask_scheduler",
                "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                "--scheduler-file", str(self.file), "--idle-timeout", "300s",
            ],
            "scheduler.log",
        )  # fmt: skip
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            try:
                self.address = json.loads(self.file.read_text())["address"]
                break
            except (OSError, ValueError, KeyError):
                time.sleep(0.1)
        else:
            raise RuntimeError(
                "the Dask scheduler did not start: " + (self.folder / "scheduler.log").read_text()
            )
        for i in range(n_workers):
            self.add_worker(f"w{i}")
        if n_workers:
            self.wait_for_workers(n_workers)
        return self

    def add_worker(self, name: str) -> subprocess.Popen:
        p = self._spawn(
            [
                "distributed.cli.dask_worker",
                "--scheduler-file", str(self.file), "--host", "127.0.0.1", "--nthreads", "1",
                "--no-nanny", "--no-dashboard", "--name", name,
                "--death-timeout", "30s", "--lifetime", "600s",
            ],
            f"worker-{name}.log",
        )  # fmt: skip
        self.workers[name] = p
        return p

    def client(self):
        from distributed import Client

        return Client(self.address, timeout=30, set_as_default=False)

    def wait_for_workers(self, n: int) -> None:
        with self.client() as c:
            c.wait_for_workers(n, timeout=90)

    def stop(self) -> None:
        for p in self.procs:
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGKILL)
        for p in self.procs:
            p.wait(timeout=30)


@pytest.fixture
def dask_clusters(tmp_path):
    """Start clusters on demand (``start(n_workers, env)``); all are killed when the test ends."""
    made: list[DaskCluster] = []

    def start(n_workers: int, env: dict[str, str] | None = None) -> DaskCluster:
        folder = tmp_path / f"cluster{len(made)}"
        folder.mkdir()
        c = DaskCluster(folder, env)
        made.append(c)
        return c.start(n_workers)

    yield start
    for c in made:
        c.stop()


@pytest.fixture(scope="module")
def dask_cluster(tmp_path_factory):
    """One scheduler and two workers for the module."""
    c = DaskCluster(tmp_path_factory.mktemp("dask"))
    try:
        yield c.start(2)
    finally:
        c.stop()


def interrupted_run_folders(out: Path) -> list[Path]:
    """Run folders a killed worker left: started, and their summary.json still says ``running``."""
    if not out.is_dir():
        return []

    def running(d: Path) -> bool:
        try:
            return json.loads((d / "summary.json").read_text())["status"] == "running"
        except (OSError, ValueError, KeyError):
            return False

    return [d for d in out.iterdir() if (d / "scenario.yaml").is_file() and running(d)]


def kill_worker_mid_run(cluster: DaskCluster, name: str, out: Path, plan, timeout: float = 90) -> bool:
    """SIGKILL worker ``name`` once a run it holds has made its run folder (the run is under way)."""
    seed_of = {p.id: p.seed for p in plan}
    with cluster.client() as c:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            workers = c.scheduler_info()["workers"]
            addr = next((a for a, w in workers.items() if w.get("name") == name), None)
            keys = c.processing(workers=[addr]).get(addr, []) if addr else []
            # DaskExecutor's task keys end with the job key, which batch sets to the run id.
            held = {seed_of[k.rsplit("-", 1)[-1]] for k in map(str, keys) if k.rsplit("-", 1)[-1] in seed_of}
            started = {
                yaml.safe_load((d / "scenario.yaml").read_text())["seed"]
                for d in interrupted_run_folders(out)
            }
            if held & started:
                time.sleep(0.3)
                os.killpg(cluster.workers[name].pid, signal.SIGKILL)
                cluster.workers[name].wait(timeout=10)
                return True
            time.sleep(0.02)
    return False


def run_in_thread(fn):
    box: dict = {}

    def target():
        try:
            box["result"] = fn()
        except BaseException as e:  # re-raised in the test
            box["error"] = e

    t = threading.Thread(target=target, daemon=True)
    t.start()
    return t, box


def test_dask_cluster_gives_the_same_numbers_as_the_local_pool(dask_cluster, tmp_path):
    f = write_yaml(tmp_path / "short.yaml", scenario("short"))
    matrix = B.Matrix((("strategy", ("none", "joint_traj")), ("seed", (1, 2))))
    plan = B.plan_batch([f], matrix=matrix)
    local = B.run_batch(plan, out_dir=tmp_path / "local", jobs=2)
    dask = B.run_batch(
        plan, out_dir=tmp_path / "dask", jobs=2, execute=make_executor("dask", scheduler=dask_cluster.address)
    )
    assert [r.status for r in dask.records] == ["passed"] * 4, [r.error for r in dask.records]
    assert metrics_by_label(dask) == metrics_by_label(local)
    for a, b in zip(dask.records, local.records, strict=True):
        assert a.summary.sensors == b.summary.sensors
        assert Path(a.run_dir).parent == tmp_path / "dask"  # the workers wrote the run folders


def test_dask_worker_killed_mid_run_is_retried(dask_cluster, tmp_path):
    dask_cluster.add_worker("victim")
    dask_cluster.wait_for_workers(3)
    f = write_yaml(tmp_path / "slow.yaml", scenario("slow", **SLOW))
    plan = B.plan_batch([f], matrix=B.Matrix((("seed", (1, 2, 3, 4, 5, 6)),)))
    execute = make_executor("dask", scheduler=dask_cluster.address)
    t, box = run_in_thread(lambda: B.run_batch(plan, out_dir=tmp_path / "out", jobs=3, execute=execute))
    assert kill_worker_mid_run(dask_cluster, "victim", tmp_path / "out", plan), (
        "the victim never started a run"
    )
    t.join(timeout=150)
    assert not t.is_alive() and "error" not in box, box.get("error")
    res = box["result"]
    # Nothing lost: the scheduler ran the killed worker's tasks again on the others.
    assert [r.status for r in res.records] == ["passed"] * 6, [r.error for r in res.records]
    assert len(list((tmp_path / "out" / "results").glob("*.json"))) == 6
    assert interrupted_run_folders(tmp_path / "out"), "the kill did not land in the middle of a run"


def test_dask_scheduler_without_workers_is_an_error_not_a_hang(dask_clusters):
    cluster = dask_clusters(0)
    with pytest.raises(ExecutorError, match="the scheduler has no workers"):
        list(DaskExecutor(scheduler=cluster.address, connect_timeout_s=1.0)([Job("one", SHORT, None)], 1))


def test_dask_worker_death_beyond_allowed_failures_is_an_error_entry(dask_clusters, tmp_path):
    cluster = dask_clusters(2, env={"DASK_DISTRIBUTED__SCHEDULER__ALLOWED_FAILURES": "0"})
    f = write_yaml(tmp_path / "slow.yaml", scenario("slow", **SLOW))
    plan = B.plan_batch([f], matrix=B.Matrix((("seed", (1, 2, 3, 4)),)))
    out = tmp_path / "out"
    execute = make_executor("dask", scheduler=cluster.address)
    t, box = run_in_thread(lambda: B.run_batch(plan, out_dir=out, jobs=2, execute=execute))
    assert kill_worker_mid_run(cluster, "w0", out, plan)
    t.join(timeout=150)
    assert not t.is_alive() and "error" not in box, box.get("error")
    res = box["result"]
    lost = [r for r in res.records if r.status == "error"]
    assert lost and all(r.lost and r.error.startswith("worker died") for r in lost)
    assert all(r.status == "passed" for r in res.records if r not in lost)  # the others completed
    assert len(res.records) == 4
    assert interrupted_run_folders(out)
    validate_junit(B.junit_xml(res))
    assert "WorkerLost" in B.junit_xml(res)
    # --resume runs the lost ones again (here on the local executor) and keeps the rest.
    again = B.run_batch(plan, out_dir=out, jobs=1, resume=True)
    assert (again.computed, again.reused) == (len(lost), 4 - len(lost))
    assert [r.status for r in again.records] == ["passed"] * 4


# ------------------------------------------------------------------------------------------------- CLI


def test_cli_exit_codes_reports_and_dask(dask_cluster, tmp_path):
    suite = tmp_path / "suite"
    suite.mkdir()
    write_yaml(suite / "a.yaml", scenario("a", expect={"path_rms_mm": {"max": 100.0}}))
    out = tmp_path / "out"
    junit, md = tmp_path / "junit.xml", tmp_path / "summary.md"
    r = invoke(
        "batch", "suite", "--out", str(out), "--junit", str(junit), "--markdown", str(md), "--quiet",
        "--executor", "dask", "--scheduler", dask_cluster.address, "--jobs", "2", cwd=tmp_path,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert "suite/a.yaml" in r.stdout and "pass 1/1" in r.stdout
    validate_junit(junit.read_text())
    assert "| " in md.read_text()
    r = invoke("batch", str(suite), "--out", str(out), "--resume", "--json")
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["counts"]["computed"] == 0
    write_yaml(suite / "b.yaml", scenario("b", expect={"path_rms_mm": {"max": 0.001}}))
    r = invoke("batch", str(suite), "--out", str(out), "--resume", "--quiet")
    assert r.returncode == 1, r.stderr
    assert "path_rms_mm" in r.stderr + r.stdout
    (suite / "c.yaml").write_text(yaml.safe_dump({**scenario("c"), "strategy": "bogus"}))
    (suite / "d.yaml").write_text("seed: [\n")
    fresh = tmp_path / "fresh"
    r = invoke("batch", str(suite), "--out", str(fresh), "--quiet")
    assert r.returncode == 2
    assert "c.yaml" in r.stderr and "d.yaml" in r.stderr
    assert "Traceback" not in r.stderr
    assert not fresh.exists()
    r = invoke("batch", str(suite / "a.yaml"), "--scheduler", "tcp://127.0.0.1:1")
    assert r.returncode == 2 and "--scheduler needs --executor dask" in r.stderr


def test_cli_interrupted_batch_keeps_finished_runs_and_resume_completes_it(tmp_path):
    from conftest import IGPS

    f = write_yaml(tmp_path / "slow.yaml", scenario("slow", **SLOW))
    m = write_yaml(tmp_path / "m.yaml", {"seed": [1, 2, 3, 4, 5, 6]})
    out = tmp_path / "out"
    args = ["batch", str(f), "--matrix", str(m), "--out", str(out), "--jobs", "2", "--quiet"]
    proc = subprocess.Popen([*IGPS, *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and len(list((out / "results").glob("*.json"))) < 2:
            time.sleep(0.1)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=90)
    finally:
        proc.kill()
    assert proc.returncode == 143, err
    data = json.loads((out / "batch.json").read_text())
    done = data["counts"]["runs"] - data["counts"]["pending"]
    assert data["finished"] is False and 2 <= done < 6
    r = invoke(*args, "--resume", "--json")  # the resume needs no process of its own
    assert r.returncode == 0, r.stderr
    counts = json.loads(r.stdout)["counts"]
    assert (counts["reused"], counts["computed"], counts["passed"]) == (done, 6 - done, 6)


def _refused(r: subprocess.CompletedProcess, option: str) -> None:
    """Bad input: exit 2, one message naming the option, no traceback."""
    assert r.returncode == 2, r.stdout + r.stderr
    assert option in r.stderr and "Traceback" not in r.stderr, r.stderr


def test_cli_refuses_a_report_over_a_file_the_batch_reads(tmp_path):
    f = write_yaml(tmp_path / "s.yaml", scenario("s"))
    m = write_yaml(tmp_path / "m.yaml", {"seed": [1]})
    bf = write_yaml(tmp_path / "b.yaml", {"scenarios": ["s.yaml"]})
    (tmp_path / "hard.yaml").hardlink_to(f)  # another name of the scenario file
    (tmp_path / "link.yaml").symlink_to(f)
    before = {p: p.read_bytes() for p in (f, m, bf)}
    out = tmp_path / "out"
    for args, option in [
        (["s.yaml", "--junit", "s.yaml"], "--junit"),
        (["s.yaml", "--markdown", "./hard.yaml"], "--markdown"),
        (["s.yaml", "--junit", "link.yaml"], "--junit"),
        (["s.yaml", "--matrix", "m.yaml", "--junit", "m.yaml"], "--junit"),
        (["b.yaml", "--markdown", "b.yaml"], "--markdown"),
    ]:
        r = invoke("batch", *args, "--out", str(out), "--quiet", cwd=tmp_path)
        _refused(r, option)
        assert "the batch reads" in r.stderr
        assert {p: p.read_bytes() for p in before} == before
        assert not out.exists()  # refused before any run


def test_cli_refuses_a_report_over_the_batch_records(tmp_path):
    f = write_yaml(tmp_path / "s.yaml", scenario("s"))
    out = tmp_path / "out"
    r = invoke("batch", str(f), "--out", str(out), "--quiet")
    assert r.returncode == 0, r.stderr
    assert "igps batch: 1 run, 1 passed" in r.stdout  # one run, not "1 runs"
    (result,) = (out / "results").glob("*.json")
    records = {p: p.read_bytes() for p in (out / "batch.json", result)}
    runs = sorted(p.name for p in out.iterdir())
    for option, target in [
        ("--junit", out / "batch.json"),
        ("--markdown", result),
        ("--junit", out / "results" / "new.xml"),
        ("--markdown", out),
    ]:
        r = invoke("batch", str(f), "--out", str(out), option, str(target), "--quiet")
        _refused(r, option)
        assert {p: p.read_bytes() for p in records} == records
        assert sorted(p.name for p in out.iterdir()) == runs  # no new run folder
    # beside the records is fine
    r = invoke("batch", str(f), "--out", str(out), "--junit", str(out / "junit.xml"), "--quiet")
    assert r.returncode == 0, r.stderr
    validate_junit((out / "junit.xml").read_text())


def test_cli_refuses_one_path_for_both_reports(tmp_path):
    f = write_yaml(tmp_path / "s.yaml", scenario("s"))
    out = tmp_path / "out"
    for junit, md in [("r.txt", "r.txt"), ("r.txt", "./sub/../r.txt")]:
        r = invoke("batch", str(f), "--out", str(out), "--junit", junit, "--markdown", md, cwd=tmp_path)
        _refused(r, "--markdown")
        assert "--junit" in r.stderr
        assert not out.exists() and not (tmp_path / "r.txt").exists()


@pytest.mark.skipif(not Path("/proc/self").is_dir(), reason="needs Linux /proc")
def test_cli_refuses_an_uncreatable_report_folder_before_any_run(tmp_path):
    f = write_yaml(tmp_path / "s.yaml", scenario("s"))
    out = tmp_path / "out"
    for option, target in [("--junit", "/proc/igps-no-such/j.xml"), ("--markdown", "/proc/self/m.md")]:
        r = invoke("batch", str(f), "--out", str(out), option, target, "--quiet")
        _refused(r, option)
        assert target in r.stderr
        assert not out.exists()  # no run folder, no batch folder


def test_a_report_that_fails_late_names_its_option_and_the_other_is_written(tmp_path):
    result = B.BatchResult(tmp_path / "out", (), 0, 0, 0.0, "2026-01-01T00:00:00Z")
    blocker = tmp_path / "file"
    blocker.write_text("x")  # the JUnit report's folder became a file after the check (a late failure)
    with pytest.raises(B.OutputError, match=r"--junit .*j\.xml.*results are kept"):
        B.write_reports(result, junit=blocker / "j.xml", markdown=tmp_path / "m.md")
    assert "igps batch" in (tmp_path / "m.md").read_text()


def test_a_bad_value_from_a_one_point_matrix_is_named_with_its_point(tmp_path):
    """The file is fine; the matrix's value is not: the message says which variant, even for one point."""
    f = write_yaml(tmp_path / "s.yaml", scenario("s"))
    m = write_yaml(tmp_path / "m.yaml", {"strategy": ["foo"]})
    r = invoke("batch", str(f), "--matrix", str(m), "--out", str(tmp_path / "out"))
    assert r.returncode == 2, r.stderr
    assert "s.yaml [strategy=foo]: strategy: unknown strategy 'foo'" in r.stderr, r.stderr


def test_a_batch_file_names_itself_for_what_it_lists_wrong(tmp_path):
    no_list = write_yaml(tmp_path / "b1.yaml", {"matrix": {"seed": [1, 2]}})
    r = invoke("batch", str(no_list), "--out", str(tmp_path / "o1"))
    assert r.returncode == 2 and f"{no_list}: a batch file (it has matrix:) with no scenarios" in r.stderr
    missing = write_yaml(tmp_path / "b2.yaml", {"scenarios": ["gone.yaml", "none*.yaml"]})
    r = invoke("batch", str(missing), "--out", str(tmp_path / "o2"))
    assert r.returncode == 2, r.stderr
    assert f"{missing}: scenarios: gone.yaml: no such file or folder" in r.stderr, r.stderr
    assert f"{missing}: scenarios: none*.yaml: no scenario file matches this pattern" in r.stderr
    assert not (tmp_path / "o1").exists() and not (tmp_path / "o2").exists()


def test_the_reports_say_the_same_times_each_for_what_it_is(tmp_path):
    """The Markdown summary said 6.1 s (the batch's wall time), the JUnit 9.03 s (the runs' times summed)."""
    from igps_cli.render import batch_table

    def record(i: int) -> B.RunRecord:
        run = B.PlannedRun(f"r{i}", f"s{i}.yaml", "none s1", "s", "none", 1, {}, {})
        return B.RunRecord(run, "passed", None, None, None, 4.5, "2026-01-01T00:00:00+00:00")

    result = B.BatchResult(tmp_path, (record(1), record(2)), 2, 0, 6.1, "2026-01-01T00:00:00.000+00:00")
    said = "6.1 s wall time; the runs' own times add up to 9.0 s"
    assert said in B.markdown_summary(result)
    assert said in batch_table(result, B.table_rows(result)).caption
    (suite,) = ET.fromstring(B.junit_xml(result)).findall("testsuite")
    assert suite.get("time") == "6.100"  # the suite's duration, as the summary's
    props = {p.get("name"): p.get("value") for p in suite.iter("property")}
    assert props["wall_time_s"] == "6.100" and props["runs_time_summed_s"] == "9.000"
    assert [c.get("time") for c in suite.iter("testcase")] == ["4.500", "4.500"]
