"""docs/decisions.md and the module docstrings stay in sync.

A decision is written once, in ``docs/decisions.md``, as a ``### Decision: <title>`` entry under
a ``## <section>`` heading. A module docstring points to it with a pointer block::

    Decisions (docs/decisions.md, "<section>"):

    * <title>
    * <title>

(or ``<n>. <title>`` items where other docstrings cite the decisions by number): one line per
decision, the title exactly as in the heading. These tests check that every pointer names an
existing entry of its section, that no module docstring carries a decision section of its own
any more, and that every test the file cites exists.
"""

from __future__ import annotations

import ast
import fnmatch
import pathlib
import re

ROOT = pathlib.Path(__file__).resolve().parents[1]
DECISIONS = ROOT / "docs" / "decisions.md"
PACKAGE = ROOT / "adoc_cvx"
TESTS = ROOT / "tests"

POINTER_HEADER = re.compile(r'^Decisions \(docs/decisions\.md, "(?P<section>[^"]+)"\):$')
POINTER_ITEM = re.compile(r"^(?:\*|\d+[a-z]?\.)\s+(?P<title>\S.*?)\s*$")
CITED_TEST = re.compile(r"(?:(?P<file>tests/[\w/]+\.py)::)?(?P<name>test_[\w*]+)")


def decision_sections(text: str) -> dict[str, list[str]]:
    """``{section: [title, ...]}`` of the ``## section`` / ``### Decision: title`` headings."""
    sections: dict[str, list[str]] = {}
    section = None
    for line in text.splitlines():
        if line.startswith("## "):
            section = line[3:].strip()
            sections.setdefault(section, [])
        elif line.startswith("### Decision: "):
            if section is None:
                raise ValueError(f"decision outside a section: {line!r}")
            sections[section].append(line[len("### Decision: ") :].strip())
    return sections


def pointer_blocks(docstring: str) -> list[tuple[str, list[str]]]:
    """The ``(section, [title, ...])`` pointer blocks of one docstring, in order."""
    lines = [line.strip() for line in docstring.splitlines()]
    blocks = []
    for at, line in enumerate(lines):
        header = POINTER_HEADER.match(line)
        if not header:
            continue
        titles = []
        follow = at + 1
        while follow < len(lines) and not lines[follow]:
            follow += 1
        while follow < len(lines) and (item := POINTER_ITEM.match(lines[follow])):
            titles.append(item.group("title"))
            follow += 1
        blocks.append((header.group("section"), titles))
    return blocks


def module_docstrings() -> dict[str, str]:
    """``{module path relative to the repository: module docstring}``."""
    docs = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        docstring = ast.get_docstring(ast.parse(path.read_text(encoding="utf-8")))
        if docstring:
            docs[str(path.relative_to(ROOT))] = docstring
    return docs


def test_pointer_syntax_is_parsed() -> None:
    doc = (
        "Text.\n\n"
        'Decisions (docs/decisions.md, "control"):\n\n'
        "1. attraction on a density grid\n"
        "10b. surplus robots are sent on\n"
        "\n"
        'Decisions (docs/decisions.md, "ot"):\n'
        "* LP (48) counts every term once\n"
        "More text.\n"
    )
    assert pointer_blocks(doc) == [
        ("control", ["attraction on a density grid", "surplus robots are sent on"]),
        ("ot", ["LP (48) counts every term once"]),
    ]
    md = "# D\n## ot\n### Decision: a\n### Decision: b\n## world\n### Decision: c\n"
    assert decision_sections(md) == {"ot": ["a", "b"], "world": ["c"]}


def test_decision_titles_are_unique() -> None:
    sections = decision_sections(DECISIONS.read_text(encoding="utf-8"))
    titles = [title for section in sections.values() for title in section]
    duplicates = sorted({title for title in titles if titles.count(title) > 1})
    assert not duplicates, f"decision titles used twice in docs/decisions.md: {duplicates}"


def test_every_pointer_names_a_decision_of_its_section() -> None:
    sections = decision_sections(DECISIONS.read_text(encoding="utf-8"))
    problems = []
    n_pointers = 0
    for module, docstring in module_docstrings().items():
        for section, titles in pointer_blocks(docstring):
            if section not in sections:
                problems.append(f'{module}: no section "## {section}" in docs/decisions.md')
                continue
            if not titles:
                problems.append(f'{module}: pointer block for "{section}" lists no decision')
            for title in titles:
                n_pointers += 1
                if title not in sections[section]:
                    problems.append(
                        f'{module}: "### Decision: {title}" is not in section "{section}"'
                    )
    assert not problems, "\n".join(problems)
    assert n_pointers > 50, "the pointer blocks were not found; has the syntax changed?"


def test_module_docstrings_point_instead_of_holding_decisions() -> None:
    """No module docstring keeps a ``Decisions`` section of its own; one that mentions
    docs/decisions.md does so through a pointer block."""
    problems = []
    for module, docstring in module_docstrings().items():
        lines = [line.strip() for line in docstring.splitlines()]
        for line, underline in zip(lines, lines[1:], strict=False):
            if line.startswith("Decisions") and underline and set(underline) == {"-"}:
                problems.append(f"{module}: a '{line}' section (write it in docs/decisions.md)")
        if "decisions.md" in docstring and not pointer_blocks(docstring):
            problems.append(f"{module}: mentions docs/decisions.md without a pointer block")
    assert not problems, "\n".join(problems)


def test_every_cited_test_exists() -> None:
    defined: dict[str, set[str]] = {}
    for path in TESTS.rglob("*.py"):
        text = path.read_text(encoding="utf-8")
        for match in re.finditer(r"^\s*(?:async\s+)?def\s+(test_\w+)", text, re.M):
            defined.setdefault(match.group(1), set()).add(str(path.relative_to(ROOT)))
    text = DECISIONS.read_text(encoding="utf-8")
    problems = []
    n_cited = 0
    for span in re.findall(r"`([^`]+)`", text):
        for cited in CITED_TEST.finditer(span):
            name, file = cited.group("name"), cited.group("file")
            if span[cited.end() :].startswith(".py"):
                continue  # a test file, not a test function
            n_cited += 1
            files = set().union(
                *(where for test, where in defined.items() if fnmatch.fnmatchcase(test, name))
            )
            if not files:
                problems.append(f"`{span}`: no test named {name} under tests/")
            elif file is not None and file not in files:
                problems.append(f"`{span}`: {name} is not defined in {file}")
    for span in re.findall(r"`(tests/[\w/]+\.py)(?:::[^`]*)?`", text):
        if not (ROOT / span).is_file():
            problems.append(f"`{span}`: no such file")
    assert not problems, "\n".join(problems)
    assert n_cited > 100, "the cited tests were not found; has the citation form changed?"
