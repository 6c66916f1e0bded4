"""The repository stands alone: the product cites no private notes, issues or work log, and its docs' links resolve.

The product is every file git tracks outside tests/. Its docs are README.md and docs/*.md.
"""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]

# What the product must not hold, each with the reason shown on failure.
FORBIDDEN = [
    (re.compile(r"DESIGN\.md"), "cites the team's private design notes (docs/architecture.md holds the facts)"),
    (re.compile(r"reference/vehicle\.md"), "cites the team's private vehicle notes (docs/vehicle.md holds them)"),
    (re.compile(r"\.\./shared|\bshared/"), "points outside the repository"),
    (re.compile(r"\(issue \d+\)|\bissue \d+\b", re.IGNORECASE), "cites an issue number"),
    (re.compile(r"at commit [0-9a-f]{7}"), "work log: a figure pinned to a commit"),
    (re.compile(r"tried and dropped", re.IGNORECASE), "work log"),
    (re.compile(r"before this session", re.IGNORECASE), "work log"),
    (re.compile(r"the main job", re.IGNORECASE), "work log"),
    (re.compile(r"\b\d\d:\d\d, load\b"), "work log: a timestamped run"),
    (re.compile(r"20\d\d-\d\d-\d\d"), "a date"),
]

LINK = re.compile(r"!?\[(?:[^\]\[]|\[[^\]]*\])*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
FENCE = re.compile(r"^(```|~~~).*?^\1[ \t]*$", re.MULTILINE | re.DOTALL)
INLINE_CODE = re.compile(r"`[^`\n]*`")


def tracked_product_files() -> list[Path]:
    try:
        out = subprocess.run(
            ["git", "-C", str(REPO), "ls-files", "-z"], capture_output=True, check=True, timeout=60
        ).stdout
    except (OSError, subprocess.CalledProcessError) as exc:  # not a git checkout (e.g. an sdist)
        pytest.skip(f"git ls-files failed: {exc}")
    files = []
    for name in out.decode().split("\0"):
        if not name or name.startswith("tests/"):
            continue
        path = REPO / name
        if path.is_symlink() or not path.is_file():  # ros2_ws/src/* link to the packages, scanned once there
            continue
        files.append(path)
    return files


def text_of(path: Path) -> str | None:
    data = path.read_bytes()
    if b"\0" in data[:8192]:
        return None  # binary
    return data.decode("utf-8", errors="replace")


def test_the_product_holds_no_private_citations_issue_numbers_or_work_log() -> None:
    files = tracked_product_files()
    assert files, "git ls-files listed no product file"
    found = []
    for path in files:
        text = text_of(path)
        if text is None:
            continue
        for lineno, line in enumerate(text.splitlines(), 1):
            for pattern, why in FORBIDDEN:
                match = pattern.search(line)
                if match:
                    rel = path.relative_to(REPO)
                    found.append(f"{rel}:{lineno}: {match.group(0)!r} ({why}): {line.strip()[:160]}")
    if found:
        pytest.fail(f"{len(found)} forbidden string(s) in the product:\n" + "\n".join(found), pytrace=False)


def doc_files() -> list[Path]:
    return [REPO / "README.md", *sorted((REPO / "docs").glob("*.md"))]


def prose(text: str) -> str:
    """The markdown without fenced code blocks and inline code (links there are not links)."""
    return INLINE_CODE.sub("", FENCE.sub("", text))


def slug(heading: str) -> str:
    """The anchor GitHub gives a heading: lower case, punctuation dropped, spaces to hyphens."""
    text = re.sub(r"[`*_]{2,}|`", "", heading.strip()).lower()
    text = re.sub(r"[^\w\- ]", "", text)
    return text.replace(" ", "-")


def anchors(path: Path) -> set[str]:
    seen: dict[str, int] = {}
    out = set()
    for line in FENCE.sub("", path.read_text(encoding="utf-8")).splitlines():
        m = re.match(r"^#{1,6}\s+(.*?)\s*#*\s*$", line)
        if not m:
            continue
        base = slug(m.group(1))
        n = seen.get(base, 0)
        seen[base] = n + 1
        out.add(base if n == 0 else f"{base}-{n}")
    return out


def relative_links(path: Path) -> list[str]:
    targets = LINK.findall(prose(path.read_text(encoding="utf-8")))
    return [t for t in targets if not re.match(r"^[a-zA-Z][a-zA-Z0-9+.-]*:", t)]  # http:, mailto:, ...


def test_the_docs_exist() -> None:
    for path in doc_files():
        assert path.is_file(), path.relative_to(REPO)
    assert (REPO / "docs/architecture.md").is_file() and (REPO / "docs/vehicle.md").is_file()


def test_every_relative_link_in_the_docs_points_to_an_existing_file() -> None:
    broken = []
    for doc in doc_files():
        for target in relative_links(doc):
            file_part = target.split("#", 1)[0]
            if file_part and not (doc.parent / file_part).exists():
                broken.append(f"{doc.relative_to(REPO)}: ({target}): no such file")
    if broken:
        pytest.fail("\n".join(broken), pytrace=False)


def test_every_section_link_in_the_docs_names_an_existing_heading() -> None:
    broken = []
    for doc in doc_files():
        for target in relative_links(doc):
            if "#" not in target:
                continue
            file_part, anchor = target.split("#", 1)
            dest = (doc.parent / file_part) if file_part else doc
            if dest.suffix == ".md" and dest.is_file() and anchor not in anchors(dest):
                broken.append(f"{doc.relative_to(REPO)}: ({target}): no heading '#{anchor}' in {dest.name}")
    if broken:
        pytest.fail("\n".join(broken), pytrace=False)
