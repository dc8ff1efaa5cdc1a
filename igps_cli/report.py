"""``igps report``: rebuild a run's metrics and plots from its log alone.

The log is the record: every number in summary.json can be recomputed from ``log.mcap`` (the user's path,
the true and desired tool poses at the scored ticks, the targets and the poses measured at them, the
sensor's readings and the calibrated frame the controller used), by the same metric functions the runner
uses, so the recomputed metrics equal the summary's to rounding.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np

from igps_cli.errors import ConfigError, OutputError
from igps_cli.io.readers import NotMcapError, log_integrity, read_poses, topic_counts
from igps_cli.io.run_folder import LOG_NAME, read_json, save_figure
from igps_cli.kinematics import matrix_from_quat
from igps_cli.metrics import ErrorMetrics, error_metrics, polyline, target_error
from igps_cli.summary import RUN_STATUSES, Summary

#: how far a summary.json number may be from the log's and still agree (rounding, not a different run)
TOLERANCE = 1e-9


@dataclass(frozen=True)
class Disagreement:
    """One metric (``path_rms_mm``, ``target_position_mm[0]``) whose summary.json value is not the log's.

    The values are as read: the summary's may be anything a hand-edited file holds (null, a string).
    """

    metric: str
    summary: Any
    log: Any

    def to_dict(self) -> dict[str, Any]:
        """One entry of ``igps report --json``'s ``disagreeing``."""
        return {"metric": self.metric, "summary": self.summary, "log": self.log}


@dataclass(frozen=True)
class Report:
    """Metrics rebuilt from a log, and how they compare with the run's summary.json (if there is one)."""

    log: Path
    metrics: ErrorMetrics
    summary_status: str | None
    #: largest difference of a millimetre metric to summary.json's (inf: one of them is not a number
    #: there), None without summary.json metrics; counts and degrees are only in ``disagreeing``
    max_difference_mm: float | None
    plot: Path | None
    integrity: str = "complete"  # of the log: "complete", "truncated" or "damaged" (see log_integrity)
    disagreeing: tuple[Disagreement, ...] = ()  # every metric whose summary.json value is not the log's
    #: what else in the run folder is not as the run leaves it (``folder_warnings``), each naming its file
    warnings: tuple[str, ...] = ()


_KF_TEST_TOPIC = "/kf/"  # every topic of a kf-test log starts so (igps_cli.kf_test), none of a run's


def _log_path(path: Path) -> Path:
    """The log of a run folder, or the log itself.

    A missing path, a folder without a log and a file that is not MCAP are each refused with what is wrong.
    """
    if path.is_dir():
        log = path / LOG_NAME
        if not log.is_file():
            raise ConfigError(f"{path}: not a run folder (no log.mcap in it)")
        return log
    if not path.exists():
        raise ConfigError(f"{path}: no such log (give a run folder or a .mcap file)")
    if not path.is_file():
        raise ConfigError(f"{path}: not a run folder or a .mcap file")
    if path.suffix != ".mcap":
        _integrity(path, named=True)
    return path


#: why a log is not ``complete`` (``log_integrity``), as the messages of ``report`` say it
BROKEN_LOG = {
    "truncated": "it ends before its summary and footer, as when a run is killed",
    "damaged": "its summary or footer cannot be read",
}


def _integrity(log: Path, *, named: bool = False) -> str:
    """``log_integrity`` of the log, its refusals as input errors naming the file.

    ``named``: a file given by name, not called ``.mcap``: if it is no MCAP log, it is no run folder either.
    """
    try:
        return log_integrity(log)
    except NotMcapError as e:
        what = f"not a run folder (a file, and not an MCAP log: {e})" if named else f"not an MCAP file ({e})"
        raise ConfigError(f"{log}: {what}") from None
    except OSError as e:
        raise ConfigError(f"{log}: cannot be read ({e.strerror or e})") from None


def _kf_test_refusal(where: Path, *, summary: bool) -> ConfigError:
    why = " (its summary.json is the kf-test's own)" if summary else " (its log holds only /kf/ topics)"
    return ConfigError(f"{where}: a kf-test run; igps report rebuilds scenario runs{why}")


def _refuse_a_kf_test_folder(log: Path) -> None:
    """A kf-test run folder, known by its summary.json's ``kind`` (checked before its log is read)."""
    try:
        data = read_json(log.parent / "summary.json")
    except Exception:  # no summary, or a malformed one: the log decides (and a bad summary is reported later)
        return
    if isinstance(data, dict) and data.get("kind") == "kf-test":
        raise _kf_test_refusal(log.parent, summary=True)


#: the summary.json statuses of a run that stopped before its end, as ``metrics_from_log`` words them
_STOPPED = {"failed": "failed", "interrupted": "was interrupted", "running": "had not ended (or was killed)"}


def metrics_from_log(
    log: Path, integrity: str = "complete", status: str | None = None
) -> tuple[ErrorMetrics, dict[str, np.ndarray]]:
    """The run's error metrics from the log, plus the arrays they were computed from (for the plots).

    The scored ticks are those of ``/ee/motion``; the user's path is ``/ee/reference``; the true tool is
    ``/ee/true`` at the scored ticks and the desired one ``/ee/desired``. The sensor-measured error takes
    every ``/igps/pose`` reading delivered at a scored control tick (the first control tick at or after
    its arrival), mapped to the base frame through ``/igps/frame_calibrated``, the controller's belief.

    ``integrity`` (``log_integrity``'s answer) and ``status`` (summary.json's, None without one) only word
    the error for a log without motion: a truncated or damaged one may have lost it; a complete one of a
    run that stopped early (failed, interrupted, still "running") has none because the runner logs the
    scored motion only once the motion is over (``runner.Simulation._score`` needs the whole path).
    """
    counts = topic_counts(log)
    for topic in ("/ee/motion", "/ee/reference"):
        if counts.get(topic):
            continue
        kf_test = any(t.startswith(_KF_TEST_TOPIC) for t in counts)
        if kf_test and not any(t.startswith("/ee/") for t in counts):
            raise _kf_test_refusal(log.parent if log.name == LOG_NAME else log, summary=False)
        if integrity in BROKEN_LOG:
            raise ConfigError(
                f"{log}: {integrity} ({BROKEN_LOG[integrity]}), "
                f"and its readable part ({sum(counts.values())} messages) has no {topic} messages"
            )
        if status in _STOPPED:
            raise ConfigError(
                f"{log}: the run {_STOPPED[status]} before its motion ended (summary.json: status "
                f"{status!r}); the scored motion (/ee/motion, /ee/reference) is logged only when the "
                "motion ends, so there is nothing to score"
            )
        raise ConfigError(
            f"{log}: the log has no {topic} messages (no scored motion was recorded; a run logs it "
            "when its motion ends)"
        )
    true = read_poses(log, "/ee/true")
    desired = read_poses(log, "/ee/desired")
    motion = read_poses(log, "/ee/motion")
    path = polyline(read_poses(log, "/ee/reference").position)  # as the runner builds it
    scored = np.isin(true.stamp_ns, motion.stamp_ns)
    p_true = true.position[scored]
    p_desired = desired.position[np.isin(desired.stamp_ns, motion.stamp_ns)]
    pos, rot = [], []
    if counts.get("/ee/target"):
        target = read_poses(log, "/ee/target")
        measured = read_poses(log, "/ee/target_true")
        for i in range(len(target.stamp_ns)):
            p, r = target_error(
                measured.position[i], measured.quat_xyzw[i], target.position[i], target.quat_xyzw[i]
            )
            pos.append(p)
            rot.append(r)
    sensor = _sensor_points(log, counts, true.stamp_ns, motion.stamp_ns)
    m = error_metrics(p_true, p_desired, path, pos, rot, sensor_points=sensor)
    t = (true.stamp_ns[scored] - true.stamp_ns[scored][0]) * 1e-9 if len(p_true) else np.zeros(0)
    return m, {"t": t, "p_true": p_true, "p_desired": p_desired, "path": path}


def _sensor_points(log: Path, counts: dict, control_ns: np.ndarray, scored_ns: np.ndarray) -> np.ndarray:
    """External-sensor positions (base frame, calibrated transform) delivered at scored control ticks."""
    if not counts.get("/igps/pose") or not counts.get("/igps/frame_calibrated"):
        return np.zeros((0, 3))
    frame = read_poses(log, "/igps/frame_calibrated")
    T = np.eye(4)
    T[:3, :3] = matrix_from_quat(frame.quat_xyzw[0])
    T[:3, 3] = frame.position[0]
    readings = read_poses(log, "/igps/pose")
    ticks = np.sort(control_ns)
    at = np.searchsorted(ticks, readings.log_ns, side="left")  # delivered at the first tick >= arrival
    ok = at < len(ticks)
    delivered = np.full(len(at), -1, dtype=np.int64)
    delivered[ok] = ticks[at[ok]]
    keep = np.isin(delivered, scored_ns)
    return (readings.position[keep] @ T[:3, :3].T) + T[:3, 3]


def _why(e: Exception) -> str:
    """What is wrong, in the user's words: never the exception's class name."""
    if isinstance(e, KeyError):
        return f"no {e.args[0]!r} field" if e.args else "a field is missing"
    if isinstance(e, json.JSONDecodeError):
        return f"not JSON: {e.msg} at line {e.lineno} column {e.colno}"
    return str(e) or "malformed content"


def _number(v: Any) -> bool:
    """A JSON number (``True`` is an int to Python, not a number in a summary)."""
    return isinstance(v, int | float) and not isinstance(v, bool)


def _agree(summary: Any, log: Any) -> bool:
    """Whether a summary.json value is the log's: numbers within ``TOLERANCE``; "not measured" alike.

    The log's NaN (no samples, ``metrics.rms``) is matched by NaN or by null (strict JSON writes NaN as
    null); its None (no targets) only by null. Anything else in the summary (a string, a NaN where the log
    measured a number) disagrees: a check that skipped it would pass a summary that says nothing.
    """
    if log is None:
        return summary is None
    if math.isnan(log):
        return summary is None or (_number(summary) and math.isnan(summary))
    return _number(summary) and math.isfinite(summary) and abs(summary - log) <= TOLERANCE


def compare(log: ErrorMetrics, summary: dict[str, Any]) -> tuple[list[Disagreement], float]:
    """The metrics whose summary.json value is not the log's, and the largest millimetre difference.

    Every field is compared, ``samples`` too: the log gives it exactly (the scored ticks of
    ``/ee/motion``). ``summary`` is summary.json's ``metrics`` as read, with every field present.
    """
    out: list[Disagreement] = []
    largest = 0.0
    for f in fields(ErrorMetrics):
        mine, theirs = getattr(log, f.name), summary[f.name]
        if isinstance(mine, list):
            if not isinstance(theirs, list) or len(theirs) != len(mine):
                out.append(Disagreement(f.name, theirs, mine))
                largest = math.inf if f.name.endswith("_mm") else largest
                continue
            pairs = [(f"{f.name}[{i}]", s, m) for i, (s, m) in enumerate(zip(theirs, mine, strict=True))]
        else:
            pairs = [(f.name, theirs, mine)]
        for name, s, m in pairs:
            if not _agree(s, m):
                out.append(Disagreement(name, s, m))
            if f.name.endswith("_mm") and m is not None and not math.isnan(m):
                largest = max(largest, abs(s - m) if _number(s) and math.isfinite(s) else math.inf)
    return out, largest


def _summary_of_run(path: Path) -> tuple[Summary, dict[str, Any] | None]:
    """summary.json as a ``Summary``, and its ``metrics`` as read (None: the run has none).

    Raises:
        ConfigError: not a run summary, naming the field: a status the runner never writes, a metrics
            object without one of its fields, or anything ``Summary.from_dict`` cannot read.
    """
    try:
        data = read_json(path)
        if not isinstance(data, dict):
            raise ValueError(f"a JSON {type(data).__name__}, not an object")
        if data.get("status") not in RUN_STATUSES:
            raise ValueError(f"status: not one of {', '.join(RUN_STATUSES)}")
        metrics = data.get("metrics")
        if metrics is not None:
            if not isinstance(metrics, dict):
                raise ValueError("metrics: not an object")
            for f in fields(ErrorMetrics):
                if f.name not in metrics:
                    raise ValueError(f"metrics: no {f.name!r} field")
        return Summary.from_dict(data), metrics
    except Exception as e:  # input again: any malformed content is the same "not a run summary"
        raise ConfigError(f"{path}: not a run summary ({_why(e)})") from None


def report(path: Path, *, plot: bool = True) -> Report:
    """Recompute a run's metrics from its log; compare with summary.json; redraw the plot.

    Raises:
        ConfigError: no log, a file that is not MCAP, a damaged or truncated log without the motion, a
            kf-test run, or a summary.json that is not a run summary. (A truncated or damaged log whose
            readable part holds the motion is rebuilt from it: ``Report.integrity`` says so.)
        OutputError: the plot cannot be written (a read-only run folder: ``plot=False`` skips it).
    """
    log = _log_path(Path(path))
    _refuse_a_kf_test_folder(log)
    integrity = _integrity(log)
    out = log.parent / "report.png" if plot else None
    if out is not None and not os.access(log.parent, os.W_OK):
        raise OutputError(f"{log.parent}: not writable, report.png cannot be written (use --no-plot)")
    summary_path = log.parent / "summary.json"
    summary, summary_metrics = _summary_of_run(summary_path) if summary_path.is_file() else (None, None)
    status = summary.status if summary is not None else None
    try:
        metrics, arrays = metrics_from_log(log, integrity, status)
    except ConfigError:
        raise
    except Exception as e:
        # The log is input: a damaged file can make the MCAP reader fail in many ways (bad lengths,
        # bad compression, bad CDR); every one of them means the same to the user.
        raise ConfigError(f"{log}: damaged or not an igps log ({_why(e)})") from None
    disagreeing, diff = [], None
    if summary_metrics is not None:
        disagreeing, diff = compare(metrics, summary_metrics)
    if out is not None:
        try:
            plot_report(arrays, metrics, out, title=log.parent.name)
        except OSError as e:
            raise OutputError(f"{out}: cannot write ({e.strerror or e}; use --no-plot)") from None
        except OutputError as e:  # save_figure's own (a full disk): the same way out
            raise OutputError(f"{e}; use --no-plot") from None
    warnings = folder_warnings(log, integrity, status, summary_path)
    return Report(log, metrics, status, diff, out, integrity, tuple(disagreeing), tuple(warnings))


def folder_warnings(log: Path, integrity: str, status: str | None, summary_path: Path) -> list[str]:
    """What in the run folder is not as a finished run leaves it, though the log could be rebuilt.

    summary.json still saying ``running`` (the process was killed after its motion, or the file was
    edited), and a ``metadata.yaml`` that is not rosbag2 metadata or does not describe ``log.mcap``
    (``ros2 bag info`` and ``play`` would trust it): the metrics alone would not show either.
    """
    from igps_cli.io.bag import METADATA, bag_metadata

    out = []
    if status == "running":
        out.append(
            f"{summary_path}: status 'running': the run never wrote how it ended (killed, or the file was "
            "edited); the metrics above are the log's alone"
        )
    meta = log.parent / METADATA
    if log.name != LOG_NAME or not meta.exists():
        return out
    from igps_cli.config import read_yaml_document

    try:
        data = read_yaml_document(meta, "rosbag2 metadata file")
    except ConfigError as e:
        return [*out, f"{e}; ros2 bag cannot read the folder"]
    if not isinstance(data, dict) or not isinstance(data.get("rosbag2_bagfile_information"), dict):
        return [
            *out,
            f"{meta}: not rosbag2 metadata (no rosbag2_bagfile_information); ros2 bag cannot read it",
        ]
    if integrity != "complete":
        return out  # the log's own summary is what it would be compared with: already reported broken
    mine, theirs = bag_metadata(log)["rosbag2_bagfile_information"], data["rosbag2_bagfile_information"]
    differing = [key for key in mine if theirs.get(key) != mine[key]]
    if differing:
        out.append(
            f"{meta}: does not describe {log.name} ({', '.join(differing)} differ from the log's); "
            "ros2 bag info and play would trust it"
        )
    return out


def plot_report(arrays: dict[str, np.ndarray], metrics: ErrorMetrics, path: Path, title: str) -> None:
    """Path error along the run and the tool position per axis against the desired path."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from igps_cli.metrics import nearest_on_polyline

    _, vec = nearest_on_polyline(arrays["p_true"], arrays["path"])
    t = arrays["t"]
    fig = Figure(figsize=(11, 7))
    FigureCanvasAgg(fig)  # the figure's own canvas: the caller's pyplot backend is never switched
    axes = fig.subplots(2, 2)
    axes[0, 0].plot(t, np.linalg.norm(vec, axis=1) * 1e3, lw=1)
    axes[0, 0].set(
        title=f"path error (RMS {metrics.path_rms_mm:.3f} mm, max {metrics.path_max_mm:.3f} mm)",
        xlabel="time in motion (s)",
        ylabel="mm",
    )
    for ax, i, n in ((axes[0, 1], 0, "x"), (axes[1, 0], 1, "y"), (axes[1, 1], 2, "z")):
        ax.plot(t, arrays["p_true"][:, i] * 1e3, lw=1, label="true")
        ax.plot(t, arrays["p_desired"][:, i] * 1e3, "k--", lw=0.8, label="desired")
        ax.set(title=f"tool position {n}", xlabel="time in motion (s)", ylabel="mm")
    axes[0, 1].legend(fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    save_figure(fig, path, dpi=110)
