"""The repository is self-contained: no file cites a document the repository does not contain.

A newcomer who clones the repository has only what it tracks. So no file may point at the
background design notes the project started from (``PAPER.md``, ``ARCHITECTURE.md``,
``MAVLINK.md``, ``STYLE.md``), at a ``shared/`` folder beside the checkout, or at a ``docs/``
page, a markdown file, a link target or a quoted section of a page that is not there. What
the code relies on is explained in ``docs/`` (``docs/model.md``, ``docs/mavlink.md``,
``docs/lockstep.md``, ``docs/zenoh.md``) and the paper is cited by its title.

The checker is a plain function over a root and its file list, so it is tested on a small
tree of its own (each kind of bad reference is found, good ones are not) before it judges
the real one; the failure lists every offending ``file:line``.
"""

from __future__ import annotations

import os
import re
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
THIS = Path(__file__).resolve().relative_to(ROOT).as_posix()

SKIP_DIRS = {".git", ".venv", "venv", "__pycache__", ".pytest_cache", "node_modules", "build", "dist"}

# the design notes the project was started from: never part of the repository
DESIGN_NOTES = re.compile(r"(?<![\w-])(?:PAPER|ARCHITECTURE|MAVLINK|STYLE)\.md\b")
# a folder beside the checkout (../shared/..., shared/paper, shared/design, shared/tools)
SHARED = re.compile(r"(?<![\w.-])(?:\.\./)*shared/")
# any docs/... path, quoted or not
DOCS_PATH = re.compile(r"(?<![\w/.-])docs/[\w./-]*\w")
# a backticked path ending in .md, with an optional #anchor
TICKED_MD = re.compile(r"`([\w./-]+\.md)(#[\w-]*)?`")
# a markdown link or image target: [text](target) / ![alt](target)
MD_LINK = re.compile(r"\]\(([^)\s]+)\)")
# a quoted section of a page: docs/model.md "Correction 2 (friction torque)"
SECTION = re.compile(r"([\w./-]+\.md)`? \"([^\"]+)\"")
HEADING = re.compile(r"^#{1,6}\s+(.*?)\s*#*\s*$")


def tracked_files(root: Path) -> list[str]:
    """The repository's files, relative to ``root``: git's tracked and not-ignored new files,
    or (without git) a walk that skips version control, virtual environments and caches."""
    try:
        out = subprocess.run(["git", "-C", str(root), "ls-files", "--cached", "--others",
                              "--exclude-standard", "-z"], capture_output=True, check=True)
        names = [n for n in out.stdout.decode().split("\0") if n]
        return sorted(n for n in names if (root / n).is_file())
    except (OSError, subprocess.CalledProcessError):
        found = []
        for d, dirs, files in os.walk(root):
            dirs[:] = [x for x in dirs if x not in SKIP_DIRS]
            found += [os.path.relpath(os.path.join(d, f), root) for f in files]
        return sorted(found)


def _text(path: Path) -> str | None:
    data = path.read_bytes()
    if b"\0" in data:
        return None
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError:
        return None


def _slug(heading: str) -> str:
    """GitHub's anchor of a heading: lower case, punctuation dropped, spaces to dashes."""
    s = re.sub(r"[^\w\- ]", "", heading.strip().lower())
    return s.replace(" ", "-")


def _headings(text: str) -> list[str]:
    out, fence = [], False
    for line in text.splitlines():
        if line.startswith("```"):
            fence = not fence
        elif not fence and (m := HEADING.match(line)):
            out.append(m.group(1))
    return out


def _placeholder(path: str) -> bool:
    """``OUT/report.md``, ``DIR/results.md``, ``<name>.md``: a path the reader fills in."""
    first = path.split("/")[0]
    return "<" in path or "*" in path or "{" in path or (first.isupper() and "/" in path)


def find_missing_references(root: Path, files: list[str]) -> list[str]:
    """Every reference in ``files`` (relative to ``root``) to a document the tree lacks,
    as ``file:line: what``."""
    present = set(files)
    dirs = {str(Path(f).parent) for f in files}
    dirs |= {str(p) for f in files for p in Path(f).parents}
    texts: dict[str, str | None] = {}

    def text_of(rel: str) -> str | None:
        if rel not in texts:
            texts[rel] = _text(root / rel)
        return texts[rel]

    def resolve(ref: str, src: str, relative_only: bool = False) -> str | None:
        """The tracked file or folder ``ref`` names from ``src`` (its folder, else the root)."""
        ref = ref.rstrip("/")
        bases = [Path(src).parent] if relative_only else [Path(src).parent, Path(".")]
        for base in bases:
            cand = os.path.normpath(base / ref)
            if cand in present or cand in dirs:
                return cand
        return None

    problems: list[str] = []
    for rel in files:
        text = text_of(rel)
        if text is None:
            continue
        is_md = rel.endswith(".md")
        for n, line in enumerate(text.splitlines(), 1):
            where = f"{rel}:{n}"
            for m in DESIGN_NOTES.finditer(line):
                problems.append(f"{where}: cites the design note {m.group(0)}, which the repository "
                                "does not contain (point to the docs/ page that explains it)")
            for m in SHARED.finditer(line):
                problems.append(f"{where}: points outside the repository ({m.group(0)}...)")
            refs = [(m.group(0), None) for m in DOCS_PATH.finditer(line)]
            refs += [(m.group(1), m.group(2)) for m in TICKED_MD.finditer(line)]
            reported = set()  # one report per missing path and line
            for ref, _ in refs:
                if DESIGN_NOTES.fullmatch(ref.split("/")[-1]) or _placeholder(ref) or ref in reported:
                    continue  # reported above / a path the reader fills in
                if resolve(ref, rel) is None:
                    reported.add(ref)
                    problems.append(f"{where}: refers to {ref}, which the repository does not contain")
            if is_md:
                for m in MD_LINK.finditer(line):
                    target = m.group(1)
                    if re.match(r"^[a-z][a-z0-9+.-]*:", target) or _placeholder(target):
                        continue  # a URL (https:, mailto:, ...)
                    path, _, anchor = target.partition("#")
                    found = resolve(path, rel, relative_only=True) if path else rel
                    if found is None and path not in reported:
                        problems.append(f"{where}: links to {target}, which the repository does not contain")
                    elif found is not None and anchor and found.endswith(".md"):
                        page = text_of(found) or ""
                        if anchor not in {_slug(h) for h in _headings(page)}:
                            problems.append(f"{where}: links to {target}: {found} has no heading #{anchor}")
            for m in SECTION.finditer(line):
                page_ref, section = m.group(1), m.group(2)
                if DESIGN_NOTES.fullmatch(page_ref.split("/")[-1]) or _placeholder(page_ref):
                    continue
                found = resolve(page_ref, rel)
                if found is None:
                    continue  # reported above when it is a docs/ or backticked path
                page = text_of(found) or ""
                if not any(h.startswith(section) for h in _headings(page)):
                    problems.append(f"{where}: cites section \"{section}\" of {found}, which has no "
                                    "heading of that name")
    return problems


def _tree(tmp_path: Path, files: dict[str, str]) -> list[str]:
    for name, text in files.items():
        p = tmp_path / name
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(text, encoding="utf-8")
    return sorted(files)


def test_the_checker_finds_each_kind_of_missing_reference(tmp_path):
    files = _tree(tmp_path, {
        "docs/model.md": "# Model\n\n## Correction 2 (friction torque)\n\nsee [frames](frames.md)\n",
        "docs/ok.md": "[model](model.md#correction-2-friction-torque) and ![fig](fig.png)\n"
                      "[web](https://example.org/x.md) `docs/model.md` \"Correction 2\"\n"
                      "`OUT/report.md` is written by the campaign\n",
        "docs/fig.png": "not really a picture",
        "pkg/a.py": '"""Laws (PAPER.md "Plant"), docs/model.md "Correction 2 (friction torque)"."""\n'
                    "# see ../shared/tools/import-cycles and shared/paper/x.txt\n"
                    "# docs/missing.md and `notes.md` and docs/model.md \"Correction 9\"\n",
        "README.md": "[gone](docs/gone.md) [bad anchor](docs/model.md#nowhere) `docs/model.md`\n",
    })
    problems = find_missing_references(tmp_path, files)
    text = "\n".join(problems)
    assert "pkg/a.py:1: cites the design note PAPER.md" in text
    assert "pkg/a.py:2: points outside the repository (../shared/" in text
    assert "pkg/a.py:2: points outside the repository (shared/" in text
    assert "pkg/a.py:3: refers to docs/missing.md" in text
    assert "pkg/a.py:3: refers to notes.md" in text
    assert 'pkg/a.py:3: cites section "Correction 9" of docs/model.md' in text
    assert "docs/model.md:5: links to frames.md" in text
    assert "README.md:1: refers to docs/gone.md" in text
    assert "README.md:1: links to docs/model.md#nowhere: docs/model.md has no heading #nowhere" in text
    assert not [p for p in problems if p.startswith("docs/ok.md")], problems
    assert len(problems) == 9, text


def test_no_file_cites_a_document_the_repository_does_not_contain():
    files = [f for f in tracked_files(ROOT) if f != THIS]  # this file names them on purpose
    problems = find_missing_references(ROOT, files)
    assert not problems, ("references to documents the repository does not contain "
                          f"({len(problems)}):\n" + "\n".join(problems))
