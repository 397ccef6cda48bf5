"""The documentation against the tree: the layout is written once (docs/architecture.md's rooms
table) and names exactly the modules that exist; the README stays a page a newcomer reads; every
relative link and image in the README, the CHANGELOG and docs/ points at a file that exists."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
ARCHITECTURE = ROOT / "docs" / "architecture.md"
README = ROOT / "README.md"
CODE_ROOTS = ("hil", "drivers", "sim")
README_MAX_LINES = 150

_ROW = re.compile(r"^\|\s*`([^`]+/)`\s*\|")
_TICKED = re.compile(r"`([^`\s]+)`")
_LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)\)")


def rooms_table(markdown: str) -> dict[str, str]:
    """The rows of the rooms table ("## The rooms, top to bottom"): room path (e.g. ``hil/core/``) →
    the rest of its row."""
    section = markdown.split("## The rooms", 1)[1].split("\n## ", 1)[0]
    rows = {}
    for line in section.splitlines():
        match = _ROW.match(line)
        if match:
            rows[match.group(1)] = line[match.end():]
    return rows


def named_paths(rows: dict[str, str]) -> set[str]:
    """Every file or folder the table names, as a path from the repository's root: a name in a row
    is relative to that row's room unless it already starts with a code root."""
    paths = set()
    for room, rest in rows.items():
        for name in _TICKED.findall(rest):
            if not (name.endswith(".py") or name.endswith("/")) or "*" in name:
                continue
            path = name if name.split("/", 1)[0] in CODE_ROOTS else room + name
            paths.add(path.rstrip("/"))
    return paths


def tree_modules(root: Path) -> set[str]:
    """Every module of the code roots except the packages' ``__init__.py``."""
    return {
        path.relative_to(root).as_posix()
        for code_root in CODE_ROOTS
        for path in (root / code_root).rglob("*.py")
        if path.name != "__init__.py" and "__pycache__" not in path.parts
    }


def layout_problems(markdown: str, root: Path) -> list[str]:
    """What the rooms table gets wrong against the tree under ``root``: one line per fault, each
    naming the exact paths to add or remove (empty when the table is right)."""
    rows = rooms_table(markdown)
    named = named_paths(rows)
    modules = tree_modules(root)
    problems = []
    missing = sorted(modules - named)
    if missing:
        problems.append("modules the rooms table does not name (add each to its room's row): "
                        + ", ".join(missing))
    gone = sorted(path for path in named if not (root / path).exists())
    if gone:
        problems.append("names in the rooms table that do not exist (remove or rename them): "
                        + ", ".join(gone))
    homeless = sorted({module.rsplit("/", 1)[0] + "/" for module in missing
                       if not any(module.startswith(room) for room in rows)})
    if homeless:
        problems.append("folders with no row of their own in the rooms table: " + ", ".join(homeless))
    return problems


def test_the_rooms_table_names_every_module_and_nothing_else():
    problems = layout_problems(ARCHITECTURE.read_text(encoding="utf-8"), ROOT)
    assert not problems, "docs/architecture.md, the rooms table:\n" + "\n".join(problems)


def test_the_layout_check_names_exactly_what_is_missing_and_what_is_extra(tmp_path):
    for module in ("hil/core/step.py", "hil/core/new_gate.py", "hil/core/__init__.py",
                   "hil/extra/thing.py", "drivers/nmea.py", "sim/standins/vehicle.py"):
        (tmp_path / module).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / module).write_text("", encoding="utf-8")
    table = ("## The rooms, top to bottom\n\n| room | owns | may import |\n|---|---|---|\n"
             "| `hil/core/` | `step.py`, `gone.py` | base |\n"
             "| `drivers/` | `nmea.py` (`endpoint.py` + `transport.py` are gone) | base |\n"
             "| `sim/` | `standins/vehicle.py` | base |\n\n## Next\n")
    problems = layout_problems(table, tmp_path)
    assert problems == [
        "modules the rooms table does not name (add each to its room's row): "
        "hil/core/new_gate.py, hil/extra/thing.py",
        "names in the rooms table that do not exist (remove or rename them): "
        "drivers/endpoint.py, drivers/transport.py, hil/core/gone.py",
        "folders with no row of their own in the rooms table: hil/extra/",
    ]


def test_the_readme_is_short_and_shows_the_two_commands_and_no_layout():
    text = README.read_text(encoding="utf-8")
    lines = text.splitlines()
    assert len(lines) <= README_MAX_LINES, f"README.md has {len(lines)} lines (at most {README_MAX_LINES})"
    assert "make demo" in text and "make test" in text
    layout_rows = [line for line in lines if re.match(r"^\|\s*`(hil|drivers|sim|docs|tests)/", line)]
    assert not layout_rows, ("README.md has a layout table again; the layout lives in "
                             "docs/architecture.md only: " + layout_rows[0])


def documentation_files() -> list[Path]:
    return [README, ROOT / "CHANGELOG.md", *sorted((ROOT / "docs").glob("*.md"))]


def test_the_split_pages_exist():
    for page in ("docs/results.md", "docs/benchmarks.md", "CHANGELOG.md", "docs/architecture.md"):
        assert (ROOT / page).is_file(), page


def test_every_relative_link_and_image_points_at_a_file_that_exists():
    broken = []
    for page in documentation_files():
        for number, line in enumerate(page.read_text(encoding="utf-8").splitlines(), 1):
            for target in _LINK.findall(line):
                if re.match(r"^[a-z]+:", target) or target.startswith("#"):
                    continue
                path = (page.parent / target.split("#", 1)[0]).resolve()
                if not path.exists():
                    broken.append(f"{page.relative_to(ROOT)}:{number}: {target}")
    assert not broken, "links to files that do not exist:\n" + "\n".join(broken)


def test_every_image_in_docs_img_is_shown_somewhere():
    shown = " ".join(page.read_text(encoding="utf-8") for page in documentation_files())
    unused = [image.name for image in sorted((ROOT / "docs" / "img").iterdir())
              if f"img/{image.name}" not in shown]
    assert not unused, f"images in docs/img/ that no page shows: {unused}"
