"""The repository's documents cite only what is in it: every repository path in README.md,
ARCHITECTURE.md and docs/*.md (an inline code span or a link target) exists, and a ``file.py:name``
citation names a function or class (``Class.method`` too) defined in that file.

A code span counts as a path when it starts with one of the repository's top-level entries
(``quav_autopilot/...``, ``docs/...``, ``Makefile``) or looks like a source or data file (.py, .toml,
.md, .png, .xml, .sh; a bare ``summary.json`` is what a run writes): then it may also be relative to a
package, as the README writes ``guidance/geofence.py``, and a bare file name may be anywhere in the
tree. A command's script is its first word. Fenced code blocks are commands and output, not citations,
and are skipped.
"""
from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = ("quav_autopilot", "quav_sitl_plant", "quav_wire", "quav_config", "quav_telemetry", "gcs_tools")
TOP_LEVEL = (*PACKAGES, "tests", "benchmarks", "scripts", "docs", "Makefile", "README.md", "ARCHITECTURE.md",
             "pyproject.toml")
PLACEHOLDERS = ("DIR", "FILE", "NAME", "PATH")       # DIR/summary.json, FILE.plan: the reader's own
#: a source or data file of ours; .json, .txt, .mcap outside the tree's folders are what a run writes
FILE_LIKE = re.compile(r"[\w.-]+(/[\w.-]+)*\.(py|toml|md|png|xml|sh)")
CITATION = re.compile(r"(?P<path>[\w./-]+\.py):(?P<name>[A-Za-z_][\w.]*)")
FENCE = re.compile(r"^(```|~~~).*?^\1", re.S | re.M)
SPAN = re.compile(r"`([^`\n]+)`")
LINK = re.compile(r"\]\(([^)\s#]+)(?:#[^)]*)?\)")


def documents(root: Path = ROOT) -> list[Path]:
    return [p for p in [root / "README.md", root / "ARCHITECTURE.md", *sorted((root / "docs").glob("*.md"))]
            if p.exists()]


def cited(text: str) -> list[tuple[str, str]]:
    """(kind, reference) for every inline code span and link target outside fenced blocks."""
    text = FENCE.sub("", text)
    spans = [s.split()[0] for s in SPAN.findall(text) if s.strip()]   # a command's first word: its script
    return [("span", s) for s in spans] + [("link", t) for t in LINK.findall(text)]


def defines(path: Path, dotted: str) -> bool:
    """Whether `path` defines `dotted` (a function or class, or Class.member, or a module-level name)."""
    scope: list[ast.stmt] = ast.parse(path.read_text()).body
    for part in dotted.split("."):
        found = None
        for node in scope:
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)) and node.name == part:
                found = node
            elif isinstance(node, (ast.Assign, ast.AnnAssign)):
                targets = node.targets if isinstance(node, ast.Assign) else [node.target]
                if any(isinstance(t, ast.Name) and t.id == part for t in targets):
                    found = node
        if found is None:
            return False
        scope = getattr(found, "body", [])
    return True


def problems(doc: Path, root: Path = ROOT) -> list[str]:
    """What `doc` cites that is not in the repository under `root`."""
    out = []
    for kind, ref in cited(doc.read_text()):
        if kind == "link" and (re.match(r"\w+:", ref) or ref.startswith("/")):
            continue                                  # a URL or an absolute path: not a repository file
        citation = CITATION.fullmatch(ref)
        path_text = citation["path"] if citation else ref.rstrip("/")
        top = path_text.split("/")[0]
        if kind == "span" and (top.split(".")[0] in PLACEHOLDERS
                               or top not in TOP_LEVEL and not FILE_LIKE.fullmatch(path_text)):
            continue                                  # not a path, or a placeholder (DIR/summary.json)
        if kind == "link":
            hits = [doc.parent / path_text] if (doc.parent / path_text).exists() else []
        elif "/" not in path_text:                    # a bare file name: any file of that name
            hits = [f for d in TOP_LEVEL if (root / d).is_dir() for f in (root / d).rglob(path_text)]
            hits += [root / path_text] if (root / path_text).exists() else []
        else:
            hits = [b / path_text for b in (root, *(root / p for p in PACKAGES)) if (b / path_text).exists()]
        if not hits:
            out.append(f"{doc.name}: `{ref}`: no such file in the repository")
        elif citation and not any(h.is_file() and defines(h, citation["name"]) for h in hits):
            out.append(f"{doc.name}: `{ref}`: {citation['name']} is not defined in {path_text}")
    return out


@pytest.mark.parametrize("doc", documents(), ids=lambda p: p.name)
def test_every_cited_path_exists(doc):
    assert not problems(doc), "\n".join(problems(doc))


def test_the_documents_that_must_exist_are_there():
    names = {p.relative_to(ROOT).as_posix() for p in documents()}
    assert {"README.md", "ARCHITECTURE.md", "docs/paper_notes.md"} <= names


def test_the_checker_finds_missing_files_and_undefined_names(tmp_path):
    (tmp_path / "docs").mkdir()
    (tmp_path / "quav_wire").mkdir()
    (tmp_path / "quav_wire" / "codec.py").write_text("class Codec:\n    def encode(self):\n        pass\n"
                                                     "def parse():\n    pass\nLIMIT = 3\n")
    doc = tmp_path / "docs" / "notes.md"
    doc.write_text("See `docs/paper_notes.md`, `quav_wire/codec.py`, `codec.py:Codec.encode`,\n"
                   "`quav_wire/codec.py:parse`, `quav_wire/codec.py:LIMIT`, `quav_wire/codec.py:Codec.decode`,\n"
                   "`control/ismc.py`, [notes](../README.md), [site](https://example.org/x.md),\n"
                   "`runs/s5`, `/autopilot/estimate`, `--profile paper`, `benchmarks/bench.py --fast`,\n"
                   "`DIR/summary.json`, `FILE.plan`, `codec.py`, `gone.toml`, `CHANGES.md`, `summary.json`,\n"
                   "`tests/data/gone.json`.\n"
                   "```\nquav_wire/missing.py\n```\n")
    assert problems(doc, tmp_path) == [
        "notes.md: `docs/paper_notes.md`: no such file in the repository",
        "notes.md: `quav_wire/codec.py:Codec.decode`: Codec.decode is not defined in quav_wire/codec.py",
        "notes.md: `control/ismc.py`: no such file in the repository",
        "notes.md: `benchmarks/bench.py`: no such file in the repository",
        "notes.md: `gone.toml`: no such file in the repository",
        "notes.md: `CHANGES.md`: no such file in the repository",
        "notes.md: `tests/data/gone.json`: no such file in the repository",
        "notes.md: `../README.md`: no such file in the repository",
    ]


SOURCE_DIRS = (*PACKAGES, "tests", "benchmarks", "scripts")
DOC_CITATION = re.compile(r"\b(?:docs/)?(?P<doc>[a-z_]+)(?P<ext>\.md)?`?,? (?:§ ?|section )(?P<section>\d+)|"
                          r"\bdocs/(?P<file>[\w.-]+\.md)")


def source_problems(root: Path = ROOT) -> list[str]:
    """docs/ files (and their numbered sections, `§N` / `section N`) cited by code and data that are missing."""
    out = []
    sources = [p for d in SOURCE_DIRS if (root / d).is_dir() for p in sorted((root / d).rglob("*"))
               if p.suffix in (".py", ".toml", ".md", ".sh")
               and p.name != Path(__file__).name]     # this file's examples cite missing files on purpose
    for path in sources + documents(root):
        for m in DOC_CITATION.finditer(path.read_text(errors="replace")):
            name = m["file"] or f"{m['doc']}.md"
            doc = root / "docs" / name
            if m["doc"] and not m["ext"] and not doc.exists():
                continue                          # "item 2" and such: not a citation of a document
            where = f"{path.relative_to(root)}: {m[0]!r}"
            if not doc.exists():
                out.append(f"{where}: docs/{name} is not in the repository")
            elif m["section"] and not re.search(rf"^#+ {m['section']}\.", doc.read_text(), re.M):
                out.append(f"{where}: docs/{name} has no section {m['section']}")
    return out


def test_code_and_data_cite_only_documents_and_sections_that_exist():
    assert not source_problems(), "\n".join(source_problems())


def test_the_source_checker_finds_missing_documents_and_sections(tmp_path):
    (tmp_path / "docs").mkdir()
    (tmp_path / "docs" / "notes.md").write_text("# Notes\n\n## 1. One\n\n## 2. Two\n")
    (tmp_path / "tests").mkdir()
    (tmp_path / "tests" / "a.py").write_text('"""See docs/notes.md §2, notes section 1, notes §3, item 2,\n'
                                             'docs/gone.md and docs/notes.md."""\n')
    (tmp_path / "README.md").write_text("As `docs/notes.md` §1 says, and `docs/notes.md` §4.\n")
    assert source_problems(tmp_path) == [
        "tests/a.py: 'notes §3': docs/notes.md has no section 3",
        "tests/a.py: 'docs/gone.md': docs/gone.md is not in the repository",
        "README.md: 'docs/notes.md` §4': docs/notes.md has no section 4",
    ]
