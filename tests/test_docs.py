"""The documentation holds together: the generated scenario reference is current, every link to a file of
the repository finds it, and README.md and docs/ read as a manual, not as a history.

History (what changed, when, in which commit or for which issue) belongs in CHANGELOG.md, the one place
commit hashes may appear.
"""

from __future__ import annotations

import importlib.util
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / "README.md"
CHANGELOG = ROOT / "CHANGELOG.md"
#: the manual: README.md and every page under docs/ (docs/scenario.md included: it is generated from the
#: models' docstrings and comments, which must not carry history either)
MANUAL = [README, *sorted((ROOT / "docs").rglob("*.md"))]
#: every Markdown file whose links are checked
LINKED = [*MANUAL, CHANGELOG]


def rel(path: Path) -> str:
    return str(path.relative_to(ROOT))


def test_the_scenario_reference_is_current():
    spec = importlib.util.spec_from_file_location(
        "scenario_reference", ROOT / "scripts" / "scenario_reference.py"
    )
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    page = ROOT / "docs" / "scenario.md"
    assert page.exists(), "docs/scenario.md is missing: run make docs"
    assert page.read_text() == module.render(), "docs/scenario.md is not what igps schema says: run make docs"


#: ``[text](target)`` and ``![alt](target)``; the target up to a space (a title) or the closing parenthesis
LINK = re.compile(r"!?\[[^\]]*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
#: a reference-style link's definition, ``[label]: target``
DEFINITION = re.compile(r"^\s{0,3}\[[^\]]+\]:\s*<?([^\s>`]+)>?(?:\s+\"[^\"]*\")?\s*$")


def links(path: Path) -> list[tuple[int, str]]:
    """(line, target) of every link outside fenced code blocks."""
    out, fenced = [], False
    for n, line in enumerate(path.read_text().splitlines(), 1):
        if line.lstrip().startswith("```"):
            fenced = not fenced
            continue
        if not fenced:
            out += [(n, m.group(1)) for m in LINK.finditer(line)]
            out += [(n, m.group(1)) for m in DEFINITION.finditer(line)]
    return out


@pytest.mark.parametrize("path", [p for p in LINKED if p.exists()], ids=rel)
def test_every_link_to_a_file_finds_it(path):
    missing = []
    for n, target in links(path):
        if re.match(r"[a-z][a-z0-9+.-]*:", target) or target.startswith("#"):  # a URL, or this page
            continue
        file = target.split("#", 1)[0]
        if not (path.parent / file).exists():
            missing.append(f"{rel(path)}:{n}: {target}")
    assert missing == [], "links to files that do not exist:\n" + "\n".join(missing)


def test_the_readme_stays_short():
    lines = README.read_text().splitlines()
    assert len(lines) <= 250, f"README.md has {len(lines)} lines: move the detail to a page under docs/"
    long = [f"README.md:{n}: {len(line)} characters" for n, line in enumerate(lines, 1) if len(line) > 110]
    assert long == [], "lines over 110 characters:\n" + "\n".join(long)


#: an issue number: "issue 12", "issues 15 and 18", "#12" (not a heading, not an anchor like "#exit-codes")
ISSUE = re.compile(r"\bissues?\s+#?\d+|(?<![\w&/#])#\d+\b", re.IGNORECASE)
#: "round(s)" as in "this round", "until this round", "two rounds": a stretch of work, i.e. history.
#: "round trip", "round-robin", "round to/up/down/off" (arithmetic) and "the other way round" are not.
ROUND = re.compile(
    r"(?<!way )\brounds?\b(?![- ](?:trips?|robin)\b)(?!\s+(?:to|up|down|off)\b)", re.IGNORECASE
)
#: an abbreviated or full commit hash: 7-40 lower-case hex digits with at least one letter and one digit
HASH = re.compile(r"\b(?=[0-9a-f]*[a-f])(?=[0-9a-f]*[0-9])[0-9a-f]{7,40}\b")


@pytest.mark.parametrize("path", MANUAL, ids=rel)
def test_the_manual_holds_no_history(path):
    found = []
    for n, line in enumerate(path.read_text().splitlines(), 1):
        for what, pattern in (("issue number", ISSUE), ("'round' as history", ROUND), ("commit hash", HASH)):
            found += [f"{rel(path)}:{n}: {what}: {m.group(0)!r}" for m in pattern.finditer(line)]
    assert found == [], (
        "README.md and docs/ describe igps as it is; history goes to CHANGELOG.md:\n" + "\n".join(found)
    )


def test_the_history_patterns_catch_what_they_are_for():
    assert ISSUE.search("the controller of issue 14") and ISSUE.search("fixed in #12")
    assert not ISSUE.search("see [Exit codes](#exit-codes)") and not ISSUE.search("# Heading 1")
    assert ROUND.search("until this round") and ROUND.search("on two rounds of make bench")
    assert not ROUND.search("a URDF round trip") and not ROUND.search("round to 3 digits")
    assert not ROUND.search("the other way round")
    assert HASH.search("against 8f2d2eb") and HASH.search("REF=3128b60")
    assert (
        not HASH.search("seed 4294967295") and not HASH.search("a decade below") and not HASH.search("1e-9")
    )
