"""Every "SPEC §N.M" a docstring or comment cites resolves to a section of ``docs/SPEC.md`` (issue 16).

The citations were written against a specification that lived outside the repository; a reader of the
code must be able to follow them. §N is a ``## N.`` heading, §N.M a ``### N.M`` heading, and §7.K item K
of section 7's numbered list (where the code differs from the paper).
"""

from __future__ import annotations

import re
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
CITATION = re.compile(r"SPEC §(\d+(?:\.\d+)*)")


def _spec_sections(text: str) -> set[str]:
    sections = set()
    for line in text.splitlines():
        heading = re.match(r"^#{2,4} (\d+(?:\.\d+)*)\.? ", line)
        if heading:
            sections.add(heading.group(1))
    seven = text[text.index("## 7. "):]
    sections |= {f"7.{m.group(1)}" for m in re.finditer(r"^(\d+)\. ", seven, re.MULTILINE)}
    return sections


def _citations() -> dict[str, list[str]]:
    found: dict[str, list[str]] = {}
    for folder in ("framework", "plugins", "tests", "bench"):
        for path in (REPO / folder).rglob("*.py"):
            for match in CITATION.finditer(path.read_text()):
                found.setdefault(match.group(1).rstrip("."), []).append(str(path.relative_to(REPO)))
    return found


def test_the_spec_is_in_the_repository_with_its_sections() -> None:
    sections = _spec_sections((REPO / "docs" / "SPEC.md").read_text())
    assert {"1", "1.6", "1.5.1", "4.2", "7", "7.10"} <= sections
    assert "1.12" not in sections and "7.99" not in sections  # the parser does not invent sections


def test_every_spec_citation_resolves() -> None:
    sections = _spec_sections((REPO / "docs" / "SPEC.md").read_text())
    citations = _citations()
    assert len(citations) > 20
    missing = {c: sorted(set(files))[:3] for c, files in citations.items() if c not in sections}
    assert not missing, f"SPEC citations with no section in docs/SPEC.md: {missing}"
