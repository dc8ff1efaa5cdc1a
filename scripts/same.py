"""Prove a refactor or a speed-up changed no number, on every shipped scenario under every strategy.

Run at a reference commit and in the working tree, each must give a byte-identical ``log.mcap`` and the
same ``summary.json`` apart from wall times and versions. Two weaker verdicts say what else may differ and
nothing more: every message the same but the log's metadata (the resolved scenario, when a change adds a
scenario key); or every message the same but the transforms (``/tf``, ``/tf_static``, when a change adds
frames to the tree) and the frame ids a change renamed (:data:`FRAME_RENAMES`, the old name on the left).

    make same REF=<commit>          (or: python scripts/same.py --ref <commit>)

Each side runs through the command line (``python -m igps_cli run``), the one interface that is stable
across versions, with ``PYTHONPATH`` pointing at that side's source tree. Both sides are copied to the same
folder in turn before they run, because the log embeds the resolved scenario, whose paths are absolute.
The reference side's results are cached under ``runs/.same/<sha>-v<N>.json``: a commit never changes.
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
#: topics whose messages a change to the tf tree adds or rewrites: the third digest leaves them out
TRANSFORM_TOPICS = frozenset({"/tf", "/tf_static"})
#: header frame ids a change renamed, old -> new: the base-frame poses said ``base`` where they meant the
#: URDF's ``base_link`` (the URDF's own ``base`` is base_link turned by pi)
FRAME_RENAMES = {"base": "base_link"}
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


def untransformed_digests(log: Path) -> tuple[str, str]:
    """Two sha256 over every message but the transforms' (:data:`TRANSFORM_TOPICS`), in the order written.

    The first hashes the messages as :func:`messages_digest` does; the second with each renamed header
    frame id (:data:`FRAME_RENAMES`) spelt the new way. A message whose frame id is one of the renamed
    names, on either side, is decoded (mcap-ros2) and hashed field by field with its frame id mapped: the
    name's length moves every byte after it, so its bytes cannot be compared; every other message is
    hashed as its bytes.
    """
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    raw, renamed = hashlib.sha256(), hashlib.sha256()
    renamed_names = {*FRAME_RENAMES, *FRAME_RENAMES.values()}
    decoders: dict[int, object] = {}
    factory = DecoderFactory()
    with open(log, "rb") as f:
        for schema, channel, message in make_reader(f).iter_messages(log_time_order=False):
            if channel.topic in TRANSFORM_TOPICS:
                continue
            head = channel.topic.encode()
            head += message.log_time.to_bytes(8, "little") + message.publish_time.to_bytes(8, "little")
            data = message.data
            raw.update(head + len(data).to_bytes(8, "little") + data)
            frame = _header_frame(schema, data)
            if frame is None or frame not in renamed_names:
                renamed.update(head + len(data).to_bytes(8, "little") + data)
                continue
            if schema.id not in decoders:
                decoders[schema.id] = factory.decoder_for(channel.message_encoding, schema)
            fields = repr(_fields(decoders[schema.id](data))).encode()  # type: ignore[operator]
            renamed.update(head + b"decoded" + len(fields).to_bytes(8, "little") + fields)
    return raw.hexdigest(), renamed.hexdigest()


def _header_frame(schema, data: bytes) -> str | None:
    """The header.frame_id of a little-endian CDR message whose type starts with a std_msgs/Header."""
    if schema is None or not schema.data.startswith(b"std_msgs/Header header") or data[:2] != b"\x00\x01":
        return None
    n = int.from_bytes(data[12:16], "little")  # after encapsulation (4) and stamp (8); counts the NUL
    return data[16 : 16 + n - 1].decode("utf-8", "replace")


def _fields(msg: object) -> object:
    """A decoded message as nested tuples of its fields (floats exact), header frame ids renamed."""
    if hasattr(msg, "__slots__"):
        out = []
        for name in msg.__slots__:  # type: ignore[attr-defined]
            value = getattr(msg, name)
            if name == "frame_id":
                value = FRAME_RENAMES.get(value, value)
            out.append((name, _fields(value)))
        return (type(msg).__name__, tuple(out))
    if isinstance(msg, (list, tuple)):
        return tuple(_fields(v) for v in msg)
    if isinstance(msg, float):
        return msg.hex()
    return msg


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
        raw, renamed = untransformed_digests(log) if log.exists() else (None, None)
        result["untransformed_sha256"], result["untransformed_renamed_sha256"] = raw, renamed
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
    # v3: with the digests of every message but the transforms' (as written, and with frames renamed)
    cache = ROOT / "runs" / ".same" / f"{sha}-v3.json"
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
    bad = layout = untransformed = renamed = 0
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
        same_messages = same_file or _same(a, b, "messages_sha256")
        same_raw = same_messages or _same(a, b, "untransformed_sha256")
        same_renamed = same_raw or _same(a, b, "untransformed_renamed_sha256")
        problems = [
            what
            for what, same in (
                ("exit code", a.get("exit") == b.get("exit")),
                ("log.mcap messages", same_renamed),
                ("summary.json", a.get("summary") == b.get("summary")),
            )
            if not same
        ]
        if problems:
            bad += 1
            print(f"DIFF  {key}: {', '.join(problems)}")
        elif same_file:
            print(f"same  {key}  {(a.get('log_sha256') or 'no log')[:16]}")
        elif same_messages:
            layout += 1
            print(f"same  {key}  every message identical; the log's metadata (resolved scenario) differs")
        elif same_raw:
            untransformed += 1
            print(f"same  {key}  every message identical except the transforms ({TRANSFORMS})")
        else:
            renamed += 1
            print(f"same  {key}  every message identical except the transforms ({TRANSFORMS}) and {RENAMES}")
    n = len(set(ref) | set(new))
    print(f"{n - bad} of {n} runs identical to {sha[:10]} (log.mcap messages, summary.json minus timings)")
    if layout:
        print(f"  of them {layout} with identical messages but a changed resolved scenario in the metadata")
    if untransformed:
        print(f"  of them {untransformed} with every message identical except the transforms ({TRANSFORMS})")
    if renamed:
        print(
            f"  of them {renamed} with every message identical except the transforms ({TRANSFORMS}) "
            f"and {RENAMES}"
        )
    return 1 if bad else 0


TRANSFORMS = ", ".join(sorted(TRANSFORM_TOPICS))
RENAMES = "the renamed frame ids (" + ", ".join(f"{a} -> {b}" for a, b in FRAME_RENAMES.items()) + ")"


def _same(a: dict, b: dict, digest: str) -> bool:
    """Whether both sides have the digest and it is the same (a side without a log has none)."""
    return a.get(digest) is not None and a.get(digest) == b.get(digest)


if __name__ == "__main__":
    sys.exit(main())
