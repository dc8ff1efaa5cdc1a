"""Dask services that fail a sweep: a scheduler killed mid-batch, one without workers, a server that is none.

Real schedulers and workers on 127.0.0.1 (``test_batch.DaskCluster``), igps as a user runs it; each case
ends in one line on stderr and exit 2, and leaves no half-made batch folder behind:
  * the scheduler killed (SIGKILL) while the runs are under way: one line saying what is kept, and
    distributed's own tracebacks in a file that line names, not on the terminal;
  * a scheduler with no workers: refused before any folder is made, after waiting for one a while; a
    worker that joins in that while is used;
  * a server that is no Dask scheduler (an HTTP server, one that answers HTTP to anything, an SSH banner,
    a Dask worker): "HOST:PORT answers, but not as a Dask scheduler", in seconds.
"""

from __future__ import annotations

import http.server
import signal
import socket
import subprocess
import threading
import time
from pathlib import Path

import pytest
from conftest import IGPS, SHORT, write_yaml
from test_batch import dask_clusters  # noqa: F401 - the fixture: real clusters on 127.0.0.1
from test_reliability2 import VERY_LONG, _wait_for


def _one_error_line(r: subprocess.CompletedProcess) -> str:
    assert r.returncode == 2, r.stdout + r.stderr
    assert "Traceback" not in r.stderr, r.stderr
    (line,) = r.stderr.strip().splitlines()
    assert line.startswith("error: "), line
    return line


def _batch(tmp_path: Path, address: str, *paths: Path, out: Path, timeout: float = 300):
    """``igps batch PATHS --executor dask --scheduler ADDRESS --out OUT --quiet`` as a user runs it."""
    args = [*map(str, paths), "--out", str(out), "--executor", "dask", "--scheduler", address, "--quiet"]
    return subprocess.Popen(
        [*IGPS, "batch", *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path
    )


def _finish(proc: subprocess.Popen, timeout: float = 300) -> subprocess.CompletedProcess:
    out, err = proc.communicate(timeout=timeout)
    return subprocess.CompletedProcess(proc.args, proc.returncode, out, err)


def test_a_scheduler_killed_mid_batch_is_one_line_and_its_log_is_saved(dask_clusters, tmp_path):  # noqa: F811
    """Before: the runs' lines, then 36 lines of ``distributed.client - ERROR`` tracebacks on stderr."""
    cluster = dask_clusters(2)
    scenario = write_yaml(tmp_path / "long.yaml", {**VERY_LONG, "name": "long"})
    matrix = write_yaml(tmp_path / "m.yaml", {"seed": [1, 2, 3]})
    out = tmp_path / "batch"
    proc = _batch(tmp_path, cluster.address, scenario, "--matrix", matrix, out=out)
    # both workers are inside a run: their run folders are logging
    assert _wait_for(lambda: len(list(out.glob("*/log.mcap"))) >= 2 or proc.poll() is not None, 180)
    scheduler = cluster.procs[0]
    scheduler.send_signal(signal.SIGKILL)
    scheduler.wait(timeout=30)
    line = _one_error_line(_finish(proc, timeout=120))
    assert f"--scheduler {cluster.address}: the scheduler went away (0 of 3 runs had finished" in line, line
    assert "distributed's log: " in line, line
    log = Path(line.rsplit("distributed's log: ", 1)[1])
    assert "distributed.client - ERROR" in log.read_text()  # what distributed said, in the file named
    assert (out / "batch.json").is_file()  # the batch's record, for --resume
    log.unlink()


def test_a_scheduler_without_workers_is_refused_before_any_folder(dask_clusters, tmp_path):  # noqa: F811
    """Before: exit 2 after 20 s, but with batch.json and an empty results/ left in --out."""
    cluster = dask_clusters(0)
    out = tmp_path / "batch"
    r = _finish(_batch(tmp_path, cluster.address, write_yaml(tmp_path / "s.yaml", SHORT), out=out))
    line = _one_error_line(r)
    assert line == (
        f"error: --scheduler {cluster.address}: the scheduler has no workers (waited 20 s for one): "
        f"start one with `dask worker {cluster.address}`"
    )
    assert not out.exists()


def test_a_worker_that_joins_while_igps_waits_for_one_is_used(dask_clusters, tmp_path):  # noqa: F811
    cluster = dask_clusters(0)
    out = tmp_path / "batch"
    proc = _batch(tmp_path, cluster.address, write_yaml(tmp_path / "s.yaml", SHORT), out=out)
    cluster.add_worker("late")  # its start takes seconds: igps asks the scheduler before it has joined
    r = _finish(proc)
    assert r.returncode == 0, r.stderr
    assert len(list((out / "results").glob("*.json"))) == 1


class _Servers:
    """Servers on 127.0.0.1 that are no Dask scheduler, each on a port of its own, in threads."""

    def __init__(self) -> None:
        self.http = http.server.ThreadingHTTPServer(("127.0.0.1", 0), http.server.SimpleHTTPRequestHandler)
        threading.Thread(target=self.http.serve_forever, daemon=True).start()
        self._sockets = []
        # answers HTTP's 400 to whatever bytes come (as a proxy or a web server in front of one does)
        self.answers_anything = self._serve(
            lambda c: c.recv(100) and c.sendall(b"HTTP/1.1 400 Bad Request\r\n\r\n")
        )
        self.banner = self._serve(lambda c: c.sendall(b"SSH-2.0-OpenSSH_9.6\r\n") or time.sleep(1.0))

    def _serve(self, handle) -> int:
        listener = socket.create_server(("127.0.0.1", 0))
        self._sockets.append(listener)

        def loop() -> None:
            while True:
                try:
                    conn, _ = listener.accept()
                except OSError:
                    return
                threading.Thread(target=self._one, args=(conn, handle), daemon=True).start()

        threading.Thread(target=loop, daemon=True).start()
        return listener.getsockname()[1]

    @staticmethod
    def _one(conn: socket.socket, handle) -> None:
        with conn:
            conn.settimeout(30)
            try:
                handle(conn)
            except OSError:
                pass

    def close(self) -> None:
        self.http.shutdown()
        self.http.server_close()
        for s in self._sockets:
            s.close()


@pytest.fixture
def servers():
    s = _Servers()
    yield s
    s.close()


def test_a_server_that_is_no_dask_scheduler_is_named_in_seconds(servers, dask_clusters, tmp_path):  # noqa: F811
    """Before: "not a Dask scheduler (MemoryError: Unable to allocate 3.07 EiB …)", or 24 s of silence and
    "no answer in Dask's protocol"; and a worker's address was "it says it is {'type': 'Worker', …}"."""
    cluster = dask_clusters(1)
    with cluster.client() as c:
        (worker,) = c.scheduler_info()["workers"]
    scenario = write_yaml(tmp_path / "s.yaml", SHORT)
    cases = [
        (servers.http.server_address[1], "(an HTTP server: a Dask dashboard?"),
        (servers.answers_anything, "(an HTTP server: a Dask dashboard?"),
        (servers.banner, "(it says 'SSH-2.0-OpenSSH_9.6')"),
    ]
    for port, why in cases:
        address = f"tcp://127.0.0.1:{port}"
        t0 = time.monotonic()
        line = _one_error_line(_finish(_batch(tmp_path, address, scenario, out=tmp_path / "b")))
        assert line.startswith(
            f"error: --scheduler {address}: 127.0.0.1:{port} answers, but not as a Dask scheduler {why}"
        ), line
        assert time.monotonic() - t0 < 20, line  # the HTTP server's silence was waited on for 20 s
    line = _one_error_line(_finish(_batch(tmp_path, worker, scenario, out=tmp_path / "b")))
    assert (
        line
        == f"error: --scheduler {worker}: not a Dask scheduler (a Dask Worker: give its scheduler's address)"
    )
    assert not (tmp_path / "b").exists()
