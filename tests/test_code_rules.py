"""The house rules that a tool can check, over the whole tree: no function longer than 60 lines in
hil/, drivers/ and sim/, and `ruff check` (pyproject.toml [tool.ruff]) clean on the code and the tests."""
from __future__ import annotations

import ast
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("hil", "drivers", "sim")
LINTED = (*PACKAGES, "tests")
MAX_FUNCTION_LINES = 60


def function_lengths(source: str) -> list[tuple[str, int, int]]:
    """(qualified name, first line, length in lines) of every function and method in source,
    nested ones included; a function's lines run from its ``def`` to its last statement."""
    found: list[tuple[str, int, int]] = []

    def visit(node: ast.AST, prefix: str) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)):
                name = f"{prefix}{child.name}"
                found.append((name, child.lineno, child.end_lineno - child.lineno + 1))
                visit(child, f"{name}.")
            elif isinstance(child, ast.ClassDef):
                visit(child, f"{prefix}{child.name}.")
            else:
                visit(child, prefix)

    visit(ast.parse(source), "")
    return found


def test_the_length_measure_counts_def_to_last_line_nested_and_methods_included():
    source = ("def short():\n    return 1\n\n\nclass Boat:\n    def sail(self):\n"
              "        def inner():\n            pass\n" + "        x = 1\n" * 58 + "        return x\n")
    lengths = {name: length for name, _, length in function_lengths(source)}
    assert lengths == {"short": 2, "Boat.sail": 62, "Boat.sail.inner": 2}


def test_no_function_is_longer_than_60_lines():
    too_long = [f"{path.relative_to(ROOT)}:{line} {name} ({length} lines)"
                for package in PACKAGES for path in sorted((ROOT / package).rglob("*.py"))
                for name, line, length in function_lengths(path.read_text(encoding="utf-8"))
                if length > MAX_FUNCTION_LINES]
    assert not too_long, (f"{len(too_long)} functions longer than {MAX_FUNCTION_LINES} lines "
                          "(split them):\n" + "\n".join(too_long))


def _ruff() -> list[str]:
    """The command that runs the ruff the test extra installs (pyproject.toml), beside this Python."""
    beside = Path(sys.executable).with_name("ruff")
    if beside.exists():
        return [str(beside)]
    found = shutil.which("ruff")
    if found is None:
        pytest.fail("ruff is not installed: pip install -e '.[test]' (pyproject.toml) installs it")
    return [found]


def test_ruff_finds_nothing():
    done = subprocess.run([*_ruff(), "check", "--no-cache", "--output-format", "concise", *LINTED],
                          cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, f"ruff check {' '.join(LINTED)}:\n{done.stdout}{done.stderr}"


def test_ruff_reads_the_projects_settings(tmp_path):
    """A file with an unused import, a line of 105 characters and one of 111, checked with the
    project's pyproject.toml: ruff reports the import and only the longer line (its default limit
    is 88), so the clean run above looked with the project's rules."""
    bad = tmp_path / "bad.py"
    bad.write_text("import os\n\nfits = '" + "a" * 96 + "'\nlong = '" + "a" * 102 + "'\n",
                   encoding="utf-8")
    done = subprocess.run([*_ruff(), "check", "--no-cache", "--output-format", "concise",
                           "--config", str(ROOT / "pyproject.toml"), str(bad)],
                          cwd=ROOT, capture_output=True, text=True, timeout=60)
    found = [line.split(": ", 1)[1].split()[0] + "@" + line.split(":")[1]
             for line in done.stdout.splitlines() if line.startswith(str(bad))]
    assert done.returncode == 1 and sorted(found) == ["E501@4", "F401@1"], done.stdout + done.stderr
