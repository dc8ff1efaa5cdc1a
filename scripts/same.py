"""Prove a refactor or a speed-up changed no number, on every shipped scenario under every strategy.

Run at a reference commit and in the working tree, each must give a byte-identical ``log.mcap`` and the
same ``summary.json`` apart from wall times and versions.

    make same REF=<commit>          (or: python scripts/same.py --ref <commit>)

Each side runs through the command line (``python -m igps_cli run``), the one interface that is stable
across versions, with ``PYTHONPATH`` pointing at that side's source tree. Both sides are copied to the same
folder in turn before they run, because the log embeds the resolved scenario, whose paths are absolute.
The reference side's results are cached under ``runs/.same/<sha>.json``: a commit never changes.
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import hashlib
import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
STRATEGIES = ("none", "pre_plan", "joint_traj", "joint_loop")
#: summary.json keys that measure the machine, not the simulation
TIMINGS = {"wall_time_s", "versions", "planning_time_s", "parametrization_time_s"}
#: where each side is copied before it runs: one fixed path (the log holds absolute paths), one per
#: checkout (so two checkouts can check at once)
STAGE = Path(tempfile.gettempdir()) / f"igps-same-{hashlib.sha256(str(ROOT).encode()).hexdigest()[:8]}"


def scenarios(tree: Path) -> list[str]:
    """Shipped scenario files, relative to the tree: configs/*.yaml and configs/ci/*.yaml."""
    out = sorted(p.relative_to(tree).as_posix() for p in (tree / "configs").glob("*.yaml"))
    out += sorted(p.relative_to(tree).as_posix() for p in (tree / "configs" / "ci").glob("*.yaml"))
    return out


def _strip(data: object) -> object:
    if isinstance(data, dict):
        return {k: _strip(v) for k, v in data.items() if k not in TIMINGS}
    if isinstance(data, list):
        return [_strip(v) for v in data]
    return data


def messages_digest(log: Path) -> str:
    """sha256 over every message (topic, log time, publish time, payload) in the order written.

    The log's metadata (the resolved scenario) is left out: when a change only adds a scenario key, the
    file's bytes differ but every message can still be the same, which is what this tells apart.
    """
    from mcap.reader import make_reader

    h = hashlib.sha256()
    with open(log, "rb") as f:
        for _, channel, message in make_reader(f).iter_messages(log_time_order=False):
            h.update(channel.topic.encode())
            h.update(message.log_time.to_bytes(8, "little") + message.publish_time.to_bytes(8, "little"))
            h.update(len(message.data).to_bytes(8, "little") + message.data)
    return h.hexdigest()


def run_one(tree: Path, scenario: str, strategy: str) -> dict:
    """One run on one side: the log's sha256 and the summary minus timings (None when igps refused it)."""
    with tempfile.TemporaryDirectory(prefix="igps-same-") as out:
        env = {**os.environ, "PYTHONPATH": str(tree)}
        proc = subprocess.run(
            [
                sys.executable,
                "-m",
                "igps_cli",
                "run",
                str(tree / scenario),
                "--strategy",
                strategy,
                "--out",
                out,
                "--quiet",
            ],
            cwd=tree,
            env=env,
            capture_output=True,
            text=True,
            timeout=600,
        )
        folders = [p for p in Path(out).iterdir() if p.is_dir()]
        result: dict = {"exit": proc.returncode}
        if not folders:
            result["error"] = (proc.stderr.strip().splitlines() or [""])[-1]
            return result
        run_dir = folders[0]
        log = run_dir / "log.mcap"
        result["log_sha256"] = hashlib.sha256(log.read_bytes()).hexdigest() if log.exists() else None
        result["messages_sha256"] = messages_digest(log) if log.exists() else None
        summary = run_dir / "summary.json"
        result["summary"] = _strip(json.loads(summary.read_text())) if summary.exists() else None
        return result


def run_side(tree: Path, jobs: int) -> dict[str, dict]:
    """Every scenario under every strategy on one source tree."""
    cases = [(s, st) for s in scenarios(tree) for st in STRATEGIES]
    with cf.ThreadPoolExecutor(jobs) as pool:
        futures = {f"{s} --strategy {st}": pool.submit(run_one, tree, s, st) for s, st in cases}
        return {k: f.result() for k, f in futures.items()}


def _fresh_stage() -> Path:
    shutil.rmtree(STAGE, ignore_errors=True)
    STAGE.mkdir(parents=True)
    return STAGE


def working_tree(jobs: int) -> dict[str, dict]:
    """The working tree's results: its tracked and untracked (not ignored) files, copied to the stage."""
    listed = (
        subprocess.run(
            ["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"],
            cwd=ROOT,
            capture_output=True,
            check=True,
        )
        .stdout.decode()
        .split("\0")
    )
    stage = _fresh_stage()
    for rel in filter(None, listed):
        src = ROOT / rel
        if src.is_file():
            (stage / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, stage / rel)
    return run_side(stage, jobs)


def reference(ref: str, jobs: int) -> tuple[str, dict[str, dict]]:
    """The reference commit's results, from the cache or from a fresh export of that commit."""
    sha = subprocess.run(["git", "rev-parse", ref], cwd=ROOT, capture_output=True, text=True, check=True)
    sha = sha.stdout.strip()
    cache = ROOT / "runs" / ".same" / f"{sha}-v2.json"  # v2: with the messages' digest
    if cache.exists():
        return sha, json.loads(cache.read_text())
    archive = subprocess.run(["git", "archive", sha], cwd=ROOT, capture_output=True, check=True)
    stage = _fresh_stage()
    subprocess.run(["tar", "-x", "-C", str(stage)], input=archive.stdout, check=True)
    results = run_side(stage, jobs)
    cache.parent.mkdir(parents=True, exist_ok=True)
    cache.write_text(json.dumps(results, indent=1, sort_keys=True))
    return sha, results


def main() -> int:
    """Compare the reference commit with the working tree; exit 1 on any difference."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--ref", default="HEAD", help="the commit to compare against (default HEAD)")
    ap.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    args = ap.parse_args()
    sha, ref = reference(args.ref, args.jobs)
    new = working_tree(args.jobs)
    bad = layout = 0
    for key in sorted(set(ref) | set(new)):
        a, b = ref.get(key), new.get(key)
        if a is None or b is None:
            print(f"DIFF  {key}: only on the {'working tree' if a is None else 'reference'} side")
            bad += 1
            continue
        if "error" in a and "error" in b and a["error"] == b["error"]:
            print(f"skip  {key}: refused on both sides ({a['error']})")
            continue
        same_file = a.get("log_sha256") == b.get("log_sha256")
        same_messages = same_file or (
            a.get("messages_sha256") is not None and a.get("messages_sha256") == b.get("messages_sha256")
        )
        problems = [
            what
            for what, same in (
                ("exit code", a.get("exit") == b.get("exit")),
                ("log.mcap messages", same_messages),
                ("summary.json", a.get("summary") == b.get("summary")),
            )
            if not same
        ]
        if problems:
            bad += 1
            print(f"DIFF  {key}: {', '.join(problems)}")
        elif same_file:
            print(f"same  {key}  {(a.get('log_sha256') or 'no log')[:16]}")
        else:
            layout += 1
            print(f"same  {key}  every message identical; the log's metadata (resolved scenario) differs")
    n = len(set(ref) | set(new))
    print(f"{n - bad} of {n} runs identical to {sha[:10]} (log.mcap sha256, summary.json minus timings)")
    if layout:
        print(f"  of them {layout} with identical messages but a changed resolved scenario in the metadata")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
