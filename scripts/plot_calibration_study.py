"""The calibration study of docs/results.md as one figure: path RMS of each case, from ``igps compare`` JSON.

    python scripts/plot_calibration_study.py docs/calibration_study.png LABEL=compare.json [LABEL=...]

A ``|`` in a label breaks the line. Each file gives one group of bars (its rows: the strategies and the
calibrated rows); the y axis is logarithmic, since calibration and correction differ by orders of magnitude.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure


def main(out: Path, groups: list[tuple[str, Path]]) -> None:
    """One group of bars per compare file, one bar per row."""
    data = [(label, json.loads(path.read_text())["rows"]) for label, path in groups]
    names: list[str] = []
    for _, rows in data:
        for row in rows:
            if row["strategy"] not in names:
                names.append(row["strategy"])
    fig = Figure(figsize=(12, 4.5))
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    width = 0.8 / len(names)
    for k, name in enumerate(names):
        xs, ys = [], []
        for i, (_, rows) in enumerate(data):
            for row in rows:
                if row["strategy"] == name:
                    xs.append(i + (k - (len(names) - 1) / 2) * width)
                    ys.append(row["path_rms_mm"][0])
        ax.bar(xs, ys, width, label=name)
    ax.set_xticks(range(len(data)), [label.replace("|", "\n") for label, _ in data], fontsize=8)
    ax.set_yscale("log")
    ax.set_ylabel("path RMS (mm), true tool vs the line")
    ax.set_title("calibration alone, online correction, both (physical_like.yaml unless named)")
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    ax.grid(axis="y", which="both", alpha=0.3)
    fig.tight_layout()
    fig.savefig(out, dpi=100)


if __name__ == "__main__":
    pairs = [arg.split("=", 1) for arg in sys.argv[2:]]
    main(Path(sys.argv[1]), [(label, Path(path)) for label, path in pairs])
