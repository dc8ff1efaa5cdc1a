"""What a kf-test run reports about itself: summary.json's content, log.mcap's metadata and kf.png.

The figure is drawn on matplotlib's Agg canvas, imported in :func:`kf_figure` only, so that importing the
kf-test costs no matplotlib and no display is ever touched.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

from igps_cli.experiments.kftest.config import KfTestConfig, to_yaml
from igps_cli.io.run_folder import save_figure
from igps_cli.versions import package_versions

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from igps_cli.experiments.kftest.run import KfSensorResult

__all__ = ["kf_figure", "log_metadata", "plot", "run_summary", "state_label", "window_text"]


def log_metadata(cfg: KfTestConfig) -> dict[str, dict[str, str]]:
    """log.mcap's metadata records: the resolved config, the seed and the versions, as a scenario run's."""
    return {"scenario": {"yaml": to_yaml(cfg)}, "igps": {"seed": str(cfg.seed), **package_versions()}}


def run_summary(
    cfg: KfTestConfig,
    result: dict[str, Any] | None,
    status: str,
    error: str | None,
    wall_s: float,
    *,
    versions: bool,
) -> dict[str, Any]:
    """summary.json's content: ``result`` is None while the run is under way or when it failed.

    ``versions`` adds the libraries' versions (a run that writes its folder records them).
    """
    f_o = cfg.output_rate_hz
    out: dict[str, Any] = {"status": status, "name": cfg.name, "kind": "kf-test", "seed": cfg.seed}
    if error:
        out["error"] = error
    out.update(
        {
            "output_rate_hz": f_o,
            "duration_s": cfg.duration_s,
            "steps": cfg.steps,
            "dim": cfg.dim,
            "true_signal": cfg.true_signal.kind,
            "history_steps": cfg.history_steps(),
        }
    )
    if result is not None:
        sensors: list[KfSensorResult] = list(result["sensors"])
        out["rms"] = {
            "fused": result["rms"],
            "fused_final": result["rms_final"],
            "fused_predicted": result["rms_predicted"],
            **{s.name: s.rms for s in sensors},
        }
        out["sensors"] = [
            {
                "name": s.name,
                "topic": s.topic,
                "rate_hz": s.rate_hz,
                "rate_divisor": s.divisor,
                "delay_steps": s.delay_steps,
                "delay_s": s.delay_steps / f_o,
                "rms": s.rms,
                "rms_hold": s.rms_hold,
                "counts": s.counts,
            }
            for s in sensors
        ]
        out["estimate_messages"] = cfg.steps
        out["warnings"] = list(result["warnings"])
    out["wall_time_s"] = wall_s
    if versions:
        out["versions"] = package_versions()
    return out


def plot(result: Mapping[str, Any], path: Path, window_s: float | None = 2.0) -> None:
    """kf.png: :func:`kf_figure`."""
    save_figure(kf_figure(result, window_s), path)


def state_label(dim: int) -> str:
    """kf.png's axis: the state by its name in log.mcap (``x0``) and its unit, which the test has none of.

    A kf-test's signal is a number with no physical meaning (thesis 5.2 gives none either); saying so keeps
    a reader from looking for metres or radians.
    """
    which = "the state" if dim == 1 else f"state component 1 of {dim}"
    return f"x0, {which} (unitless)"


def window_text(duration_s: float, window_s: float | None) -> str:
    """What part of the test kf.png shows, and over what its legend's RMS values are taken."""
    if window_s is None or window_s >= duration_s:
        return f"the whole {duration_s:g} s test"
    return f"first {window_s:g} s of the {duration_s:g} s test (plot_s; RMS values over the whole test)"


def kf_figure(result: Mapping[str, Any], window_s: float | None = 2.0) -> Figure:
    """A figure like thesis Figs. 5.3-5.5: sensor readings (markers), truth and KF output vs time.

    First state component only; readings are drawn at the time they were taken. When some sensor is delayed
    the "final" output (after every reading arrived) is drawn dashed next to the live one, which is the
    difference the delays make. matplotlib is imported here, with the Agg canvas and no pyplot state, so the
    library never touches a display and importing this module stays cheap.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    cfg: KfTestConfig = result["config"]
    f_o = cfg.output_rate_hz
    t = result["t_s"]
    end = len(t) if window_s is None else min(len(t), round(window_s * f_o) + 1)
    fig = Figure(figsize=(9.0, 4.8), dpi=110)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    for s, marker in zip(result["sensors"], "o^sDvP*Xhp" * 4, strict=False):
        keep = s.taken_k < end
        label = f"{s.name}: {s.rate_hz:g} Hz, delay {s.delay_steps / f_o:g} s, RMS {s.rms:.4f}"
        ax.plot(s.taken_k[keep] / f_o, s.z[keep, 0], marker, ms=3.5, alpha=0.55, ls="none", label=label)
    ax.plot(t[:end], result["truth"][:end, 0], color="black", lw=1.6, label="true value")
    ax.plot(
        t[:end],
        result["estimate"][:end, 0],
        color="tab:red",
        lw=1.4,
        label=f"KF output (live), RMS {result['rms']:.4f}",
    )
    if any(s.delay_steps for s in result["sensors"]):
        ax.plot(
            t[:end],
            result["estimate_final"][:end, 0],
            color="tab:purple",
            lw=1.1,
            ls="--",
            label=f"KF after all readings arrived, RMS {result['rms_final']:.4f}",
        )
    ax.set_xlabel("time (s)")
    ax.set_ylabel(state_label(cfg.dim))
    ax.set_title(
        f"{cfg.name}: {len(result['sensors'])} sensor(s), f_o = {f_o} Hz, seed {cfg.seed}\n"
        f"{window_text(cfg.duration_s, window_s)}",
        fontsize=10,
    )
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="best")
    fig.tight_layout()
    return fig
