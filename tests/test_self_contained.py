"""The repository stands alone: no file cites documents outside it, and the docs' own
links (files and section anchors) resolve."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SKIP_DIRS = {".git", ".venv", "runs", "build", "dist", "__pycache__", ".mypy_cache",
             ".ruff_cache", ".pytest_cache", ".hypothesis"}
TEXT = {".py", ".md", ".toml", ".cfg", ".txt", ".in", ".html", ".js", ".sh", ""}
# spelled in pieces so that this file does not match itself
OUTSIDE = ("SPEC" + " §", "SPEC" + ".md", "STYLE" + ".md", ".." + "/shared", "/work" + "/")
#: files whose citations the lead is rewriting together with their code (remove when done)
PENDING: set[str] = set()


def _files() -> list[Path]:
    """The repository's files: what git tracks where there is a git checkout (tools and
    tests leave caches such as .hypothesis/ beside it), else everything but caches."""
    try:
        listed = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True,
                                check=True).stdout.decode().split("\0")
        candidates = [ROOT / f for f in listed if f]
    except (OSError, subprocess.CalledProcessError):
        candidates = list(ROOT.rglob("*"))
    out = []
    for p in candidates:
        rel = p.relative_to(ROOT)
        if (p.is_file() and not SKIP_DIRS.intersection(rel.parts) and p.suffix in TEXT
                and not rel.parts[0].endswith(".egg-info") and p.stat().st_size < 2_000_000):
            out.append(p)
    return out


def test_nothing_cites_a_file_outside_the_repository() -> None:
    bad = []
    for p in _files():
        rel = p.relative_to(ROOT).as_posix()
        if rel in PENDING or rel.startswith("scenarios/data/"):
            continue
        text = p.read_text(encoding="utf-8", errors="replace")
        for n, line in enumerate(text.splitlines(), 1):
            if any(s in line for s in OUTSIDE):
                bad.append(f"{rel}:{n}: {line.strip()[:100]}")
    assert not bad, "citations of files outside the repository:\n" + "\n".join(bad)


def _anchor(heading: str) -> str:
    # GitHub's rule: lower case, drop punctuation except - and _, spaces to -
    text = re.sub(r"[^\w\- ]", "", heading.strip().lower())
    return text.replace(" ", "-")


def test_every_relative_link_in_the_docs_resolves() -> None:
    link = re.compile(r"\]\(([^)\s]+)\)")
    bad = []
    for md in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]:
        for target in link.findall(md.read_text()):
            if re.match(r"[a-z]+:", target) or target.startswith("#"):
                continue
            path, _, anchor = target.partition("#")
            dest = (md.parent / path).resolve()
            if not dest.exists():
                bad.append(f"{md.name}: {target} (no such file)")
            elif anchor and dest.suffix == ".md":
                heads = {_anchor(h) for h in re.findall(r"^#+ (.+)$", dest.read_text(), re.M)}
                if anchor not in heads:
                    bad.append(f"{md.name}: {target} (no such section)")
    assert not bad, "\n".join(bad)
