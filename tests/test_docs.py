"""The repository describes itself: docs/design.md exists and is cited, its code citations resolve,
and the Markdown links of the docs point to existing files.

* No tracked file cites the team-internal design file that is not in the repository (the
  upper-case name, or the short form ``DESIGN <section number>``); citations go to
  ``docs/design.md``, and a cited ``docs/design.md section N`` must exist there.
* Every ``module:attribute`` citation in docs/design.md imports and resolves, and every
  repository path it names exists.
* Every relative Markdown link in README.md and docs/*.md points to an existing file.
"""
from __future__ import annotations

import importlib
import re
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DESIGN = ROOT / "docs" / "design.md"

# built from pieces so that this file does not match itself
_OLD_NAME = "DES" + "IGN"
_OLD_CITATION = re.compile(_OLD_NAME + r"(\.md\b|\s+(section\s+)?\d)")
_SKIP_DIRS = {".git", ".venv", "build", "__pycache__", ".pytest_cache", ".hypothesis"}
_TEXT_SUFFIXES = {".py", ".md", ".toml", ".c", ".h", ".txt", ".cfg", ".ini", ".sh", ".json", ".yml",
                  ".yaml", ""}


def _repository_files() -> list[Path]:
    """Tracked files (git), or every text file outside build and environment folders."""
    try:
        out = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True, check=True,
                             timeout=30).stdout.decode()
        files = [ROOT / name for name in out.split("\0") if name]
    except (OSError, subprocess.SubprocessError):
        files = [p for p in ROOT.rglob("*")
                 if p.is_file() and not _SKIP_DIRS.intersection(p.relative_to(ROOT).parts)
                 and not any(part.endswith(".egg-info") for part in p.relative_to(ROOT).parts)]
    # also the new, not yet tracked files of the docs and tests
    files += [p for p in (ROOT / "docs").glob("*.md")] + [p for p in (ROOT / "tests").rglob("*.py")]
    return sorted({p for p in files if p.is_file() and p.suffix in _TEXT_SUFFIXES})


def _design_text() -> str:
    return DESIGN.read_text(encoding="utf-8")


def _design_sections() -> set[int]:
    return {int(m.group(1)) for m in re.finditer(r"^## (\d+)\.", _design_text(), re.MULTILINE)}


def test_design_document_exists_with_its_sections() -> None:
    assert DESIGN.is_file()
    sections = _design_sections()
    assert sections == set(range(1, max(sections) + 1)), sections
    text = _design_text()
    for needle in ("(3)", "(2)", "(1d)", "(18)", "(4)", "(31)", "(33)", "(5)", "(8)", "(6)", "(7)",
                   "(10)", "(12)", "(9)", "(28)", "(34)", "(35)", "(30)", "Ackermann", "estimates"):
        assert needle in text, needle


def test_no_file_cites_the_internal_design_file() -> None:
    offenders = []
    for path in _repository_files():
        try:
            text = path.read_text(encoding="utf-8")
        except (UnicodeDecodeError, OSError):
            continue
        for lineno, line in enumerate(text.splitlines(), 1):
            if _OLD_CITATION.search(line):
                offenders.append(f"{path.relative_to(ROOT)}:{lineno}: {line.strip()}")
    assert not offenders, "cite docs/design.md instead:\n" + "\n".join(offenders)


_SECTION_CITATION = re.compile(r"docs/design\.md,?\s+sections?\s+(\d+)")


def test_cited_design_sections_exist() -> None:
    sections = _design_sections()
    bad = []
    for path in _repository_files():
        if path == DESIGN:
            continue
        try:
            text = path.read_text(encoding="utf-8")
        except (UnicodeDecodeError, OSError):
            continue
        # a citation may break across lines (comments, docstrings)
        flat = re.sub(r"\s*\n\s*(#\s*)?", " ", text)
        for m in _SECTION_CITATION.finditer(flat):
            if int(m.group(1)) not in sections:
                bad.append(f"{path.relative_to(ROOT)}: {m.group(0)}")
    assert not bad, "sections not in docs/design.md: " + ", ".join(bad)


_CODE_SPAN = re.compile(r"`([^`\n]+)`")
_CITATION = re.compile(r"^([A-Za-z_][\w.]*):([A-Za-z_][\w.]*)$")
_PATH = re.compile(r"^[\w.-]+(/[\w.-]*)+$")


def _spans() -> list[str]:
    return _CODE_SPAN.findall(_design_text())


def _resolve(module: str, attribute: str) -> object:
    obj: object = importlib.import_module(module)
    for part in attribute.split("."):
        obj = getattr(obj, part)
    return obj


def test_design_code_citations_resolve() -> None:
    citations = sorted({s for s in _spans() if _CITATION.match(s)})
    assert len(citations) > 50, citations          # the document cites the code throughout
    bad = []
    for cite in citations:
        module, attribute = _CITATION.match(cite).groups()  # type: ignore[union-attr]
        try:
            _resolve(module, attribute)
        except (ImportError, AttributeError) as exc:
            bad.append(f"{cite}: {exc!r}")
    assert not bad, "\n".join(bad)


def test_design_paths_exist() -> None:
    # a path ends in a file suffix or "/" (so "1/n" or "F_dist_x/y/z" are not paths); the
    # build output folder need not exist in a fresh checkout
    paths = sorted({s for s in _spans() if _PATH.match(s) and re.search(r"(\.(py|md|toml|c|h|txt)|/)$", s)
                    and not s.startswith("build/")})
    assert paths, "docs/design.md names no path"
    missing = [p for p in paths if not (ROOT / p.rstrip("/")).exists()]
    assert not missing, missing


_LINK = re.compile(r"\[[^\]]*\]\(([^)\s]+)\)")


@pytest.mark.parametrize("doc", [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))],
                         ids=lambda p: str(p.relative_to(ROOT)))
def test_relative_markdown_links_exist(doc: Path) -> None:
    text = doc.read_text(encoding="utf-8")
    text = re.sub(r"```.*?```", "", text, flags=re.DOTALL)       # not in code blocks
    bad = []
    for target in _LINK.findall(text):
        if re.match(r"^[a-z][a-z0-9+.-]*:", target) or target.startswith("#"):
            continue                                               # URL, mailto:, in-page anchor
        path = target.split("#", 1)[0]
        if path and not (doc.parent / path).exists():
            bad.append(target)
    assert not bad, f"{doc.relative_to(ROOT)}: links to missing files: {bad}"


def test_readme_commands_exist_and_stay_short() -> None:
    """The README is what a user needs in the first ten minutes (the rest is in docs/): at
    most about 150 lines, its two commands first, and every ``orchestrate VERB`` it shows is a
    subcommand of the CLI; every example script it names exists."""
    from orchestrator.cli import _parser

    text = (ROOT / "README.md").read_text(encoding="utf-8")
    lines = text.splitlines()
    assert len(lines) <= 160, len(lines)
    blocks = re.findall(r"```bash\n(.*?)```", text, re.S)
    assert blocks[0].strip().endswith("orchestrate paper --out results")
    assert blocks[1].strip().endswith(".venv/bin/python -m pytest")
    import argparse

    sub = next(a for a in _parser()._actions if isinstance(a, argparse._SubParsersAction))
    verbs = set(sub.choices)
    shown = set(re.findall(r"(?m)^orchestrate ([a-z][a-z-]+)", "\n".join(blocks)))
    assert shown and shown <= verbs, shown - verbs
    for script in re.findall(r"python (examples/\S+\.py)", text):
        assert (ROOT / script).is_file(), script


def test_the_interface_reference_is_generated_from_the_declarations() -> None:
    """docs/interface.md is what ``python -m orchestrator.fmu_build.interface_doc`` writes, and
    every port of every declaration is in it (a port added and not regenerated fails here)."""
    from orchestrator.fmu_build.build import FMU_SPECS, slave_class
    from orchestrator.fmu_build.interface_doc import render

    text = (ROOT / "docs" / "interface.md").read_text(encoding="utf-8")
    assert text == render(), ("docs/interface.md is stale: "
                              "python -m orchestrator.fmu_build.interface_doc > docs/interface.md")
    for spec in FMU_SPECS:
        decl = slave_class(spec).interface_declaration()
        assert decl.model_name == spec.model_name
        section = text.split(f"## {spec.model_name}\n", 1)[1].split("\n## ", 1)[0]
        for port in decl.ports:
            assert f"| {port.causality} | `{port.name}` | {port.unit} |" in section
