"""Every shell example in README.md and docs/*.md runs as written, from a fresh clone.

What counts as an example: a fenced block tagged ``sh``, ``bash``, ``shell`` or ``console``. In
``sh``/``bash``/``shell`` blocks every line that is not blank or a comment is a command (a line ending
in ``\\`` goes on); in ``console`` blocks the lines starting with ``$ `` are the commands and the lines
under each are its expected output, compared line for line. A block fenced ``text`` (or untagged) is a
synopsis (usage lines with placeholders such as ``LOG`` or ``MISSION``) or a transcript, and is not run;
a block that holds a ``hil`` command must be tagged one way or the other.

What is not run, and says so where a reader sees it:
- a block preceded by ``<!-- not run: REASON -->`` (a sweep that takes minutes, a Dask scheduler in
  other terminals, ``make``, which installs the venv);
- a command whose trailing comment starts with ``# needs: REASON`` (the boat's devices, a receiver on a
  serial port, a viewer connected to ``--live``).
``python tests/test_docs_examples.py`` lists every example and every skipped one with its reason.

How it runs: each page's runnable blocks in document order, in one temporary directory per page (a
page's later blocks use what its earlier ones made, e.g. the README tour's ``logs/tour.mcap``). The
directory holds links to the repository's files (``docs/``, ``tests/``, the packages, ``.venv``), so
the examples' relative paths (``docs/sweeps/*.toml``, ``tests/data/...``) resolve as from the
repository's root, while what they write (``logs/``, ``id.json``) stays in the temporary directory.
``hil`` is the venv's console script; ``MPLBACKEND=Agg``.

The examples are written to run in seconds (``--duration 120`` where the page's point allows, and the
page says why); the whole module takes about a minute of CPU.
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
SHELL_TAGS = {"sh", "bash", "shell"}
RUN_TAGS = SHELL_TAGS | {"console"}
SYNOPSIS_TAGS = {"text", ""}
COMMAND_TIMEOUT_S = 600.0  # a generous bound: a loaded 2-core machine, never a measure of speed

_FENCE = re.compile(r"^```\s*([\w-]*)\s*$")
_NOT_RUN = re.compile(r"^<!--\s*not run:\s*(.+?)\s*-->\s*$")
_NEEDS = re.compile(r"#\s*needs:\s*(.+)$")
# a placeholder makes a line a synopsis: LOG, MISSION ..., <sweep>, [--option]
_PLACEHOLDER = re.compile(r"\b(LOG|MISSION|SOURCE|CAPTURE|SWEEP|FILE|ADDRESS|HOST|PORT)\b|<[\w-]+>|\[--")


@dataclass
class Command:
    """One command of an example, with the line of the page it is on."""

    text: str
    line: int
    needs: str | None = None
    expected_output: list[str] | None = None


@dataclass
class Block:
    """One fenced block of a page."""

    page: Path
    line: int
    tag: str
    body: list[str]
    not_run: str | None = None
    commands: list[Command] = field(default_factory=list)

    @property
    def where(self) -> str:
        return f"{self.page.relative_to(ROOT)}:{self.line}"


def blocks_of(page: Path) -> list[Block]:
    """The fenced blocks of a page, each with the ``not run`` reason written just before it."""
    lines = page.read_text(encoding="utf-8").splitlines()
    blocks, index = [], 0
    while index < len(lines):
        fence = _FENCE.match(lines[index])
        if not fence:
            index += 1
            continue
        end = next(i for i in range(index + 1, len(lines)) if lines[i].startswith("```"))
        before = next((lines[i] for i in range(index - 1, -1, -1) if lines[i].strip()), "")
        not_run = _NOT_RUN.match(before.strip())
        block = Block(page, index + 1, fence.group(1).lower(), lines[index + 1:end],
                      not_run.group(1) if not_run else None)
        block.commands = commands_of(block)
        blocks.append(block)
        index = end + 1
    return blocks


def commands_of(block: Block) -> list[Command]:
    if block.tag == "console":
        return console_commands(block)
    if block.tag not in SHELL_TAGS:
        return []
    commands, pending, first = [], "", 0
    for offset, raw in enumerate(block.body):
        line = raw.rstrip()
        if not pending and (not line.strip() or line.lstrip().startswith("#")):
            continue
        if not pending:
            first = offset
        if line.endswith("\\"):
            pending += line[:-1] + " "
            continue
        commands.append(command(pending + line, block.line + 1 + first))
        pending = ""
    return commands


def console_commands(block: Block) -> list[Command]:
    commands: list[Command] = []
    for offset, line in enumerate(block.body):
        if line.startswith("$ "):
            commands.append(command(line[2:], block.line + 1 + offset))
            commands[-1].expected_output = []
        elif commands and commands[-1].expected_output is not None:
            commands[-1].expected_output.append(line.rstrip())
    return commands


def command(text: str, line: int) -> Command:
    needs = _NEEDS.search(text)
    return Command(text.strip(), line, needs.group(1).strip() if needs else None)


def all_blocks() -> list[Block]:
    return [block for page in PAGES for block in blocks_of(page)]


def mentions_hil(block: Block) -> bool:
    return any(re.match(r"^(\$ )?hil\s", line.strip()) for line in block.body)


def workspace(directory: Path) -> Path:
    """A directory that looks like the repository's root to an example, with nothing of its own."""
    for entry in ROOT.iterdir():
        if entry.name in {".git", "logs", ".venv"} or entry.name.endswith(".egg-info"):
            continue
        (directory / entry.name).symlink_to(entry)
    if sys.prefix != sys.base_prefix:
        (directory / ".venv").symlink_to(Path(sys.prefix))
    return directory


def environment() -> dict[str, str]:
    env = dict(os.environ)
    env["PATH"] = str(Path(sys.executable).parent) + os.pathsep + env.get("PATH", "")
    env["MPLBACKEND"] = "Agg"
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    return env


def run_command(cmd: Command, block: Block, cwd: Path) -> None:
    """Runs one example command with bash (pipes, redirections and globs as a reader's shell has
    them) and holds it to exit status 0 and, in a console block, to the output shown."""
    result = subprocess.run(["bash", "-o", "pipefail", "-c", cmd.text], cwd=cwd, env=environment(),
                            capture_output=True, text=True, timeout=COMMAND_TIMEOUT_S)
    where = f"{block.page.relative_to(ROOT)}:{cmd.line}: {cmd.text}"
    assert result.returncode == 0, (
        f"{where}\nexit status {result.returncode}\nstderr: {result.stderr[-2000:]}")
    if cmd.expected_output:
        shown = [line for line in cmd.expected_output if line]
        printed = [line.rstrip() for line in result.stdout.splitlines() if line.strip()]
        assert printed == shown, f"{where}\nthe page shows:\n" + "\n".join(shown) + \
            "\nthe command printed:\n" + "\n".join(printed)


def runnable(block: Block) -> list[Command]:
    if block.tag not in RUN_TAGS or block.not_run:
        return []
    return [cmd for cmd in block.commands if cmd.needs is None]


@pytest.mark.parametrize("page", [page for page in PAGES
                                  if any(runnable(block) for block in blocks_of(page))],
                         ids=lambda page: page.relative_to(ROOT).as_posix())
def test_the_examples_of_a_page_run_as_written(page, tmp_path):
    cwd = workspace(tmp_path)
    for block in blocks_of(page):
        for cmd in runnable(block):
            run_command(cmd, block, cwd)


def not_run_examples() -> list[tuple[str, str]]:
    """(page:line, why and what) of every example command that is not run."""
    return [(f"{block.page.relative_to(ROOT)}:{cmd.line}", f"{block.not_run or cmd.needs}: {cmd.text}")
            for block in all_blocks() if block.tag in RUN_TAGS
            for cmd in block.commands if block.not_run or cmd.needs]


@pytest.mark.parametrize("where, why", not_run_examples(), ids=[w for w, _ in not_run_examples()])
def test_the_examples_not_run_are_listed_with_their_reason(where, why):
    """Each shows as a skip with its reason (``pytest -rs``), so the list is in every run's report."""
    pytest.skip(f"not run ({where}): {why}")


def test_a_failing_example_or_other_output_fails_the_test(tmp_path):
    block = Block(ROOT / "README.md", 1, "console", [])
    with pytest.raises(AssertionError, match="exit status 3"):
        run_command(Command("exit 3", 2), block, tmp_path)
    with pytest.raises(AssertionError, match="the page shows"):
        run_command(Command("echo other", 2, expected_output=["shown"]), block, tmp_path)
    run_command(Command("echo shown | cat", 2, expected_output=["shown"]), block, tmp_path)


def test_every_block_with_a_hil_command_says_whether_it_is_an_example_or_a_synopsis():
    untagged = [block.where for block in all_blocks() if block.tag == "" and mentions_hil(block)]
    assert not untagged, ("fence these as sh/console (an example, run) or text (a synopsis): "
                          + ", ".join(untagged))


def hil_lines(block: Block) -> list[tuple[int, str]]:
    """(line, text) of each ``hil ...`` line of a block, a synopsis's indented continuation lines
    joined to it and a trailing ``# comment`` cut off."""
    found: list[tuple[int, str]] = []
    for offset, raw in enumerate(block.body):
        line = raw[2:] if raw.startswith("$ ") else raw
        if re.match(r"^hil\s", line):
            found.append((block.line + 1 + offset, line))
        elif found and raw.startswith(" ") and raw.strip().startswith("["):
            found[-1] = (found[-1][0], found[-1][1] + " " + raw.strip())
    return [(number, re.split(r"\s#\s|\s#$", text, maxsplit=1)[0]) for number, text in found]


def subcommands(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    for action in parser._actions:  # argparse keeps its subcommands only here
        if isinstance(action, argparse._SubParsersAction):
            return dict(action.choices)
    return {}


def wrong_command_or_options(text: str, root: argparse.ArgumentParser) -> str | None:
    """What a ``hil`` line names that the command line does not have: a subcommand or an option."""
    words = text.split()[1:]
    parsers, named = [root], ["hil"]
    while words and subcommands(parsers[0]):
        names = words[0].split("|")
        choices = subcommands(parsers[0])
        named.append(words.pop(0))
        if not all(name in choices for name in names):
            return f"no command {' '.join(named)}"
        parsers = [choices[name] for name in names]
    for parser in parsers:
        known = {option for action in parser._actions for option in action.option_strings}
        unknown = sorted(set(re.findall(r"(?<![\w-])--[a-z][\w-]*", text)) - known)
        if unknown:
            return f"{parser.prog} has no option {', '.join(unknown)}"
    return None


def test_every_hil_line_of_the_docs_names_commands_and_options_that_exist():
    """Synopses are not run, so their commands and options are checked against the parser itself."""
    from hil.cli.main import build_parser

    root = build_parser()
    wrong = [f"{block.page.relative_to(ROOT)}:{number}: {problem}: {text}"
             for block in all_blocks() for number, text in hil_lines(block)
             if (problem := wrong_command_or_options(text, root))]
    assert not wrong, "\n".join(wrong)


def test_the_command_line_check_finds_a_wrong_command_and_a_wrong_option():
    from hil.cli.main import build_parser

    root = build_parser()
    assert wrong_command_or_options("hil log info LOG --json", root) is None
    assert wrong_command_or_options("hil mission import|export FILE --output X", root) is None
    assert wrong_command_or_options("hil sim --durations 120", root) == "hil sim has no option --durations"
    assert wrong_command_or_options("hil log show LOG", root) == "no command hil log show"


def test_no_example_has_a_placeholder():
    """An example with ``LOG`` or ``<sweep>`` in it is a synopsis: fence it ``text``, or name the
    file the example makes."""
    found = [f"{block.page.relative_to(ROOT)}:{cmd.line}: {cmd.text}"
             for block in all_blocks() if block.tag in RUN_TAGS
             for cmd in block.commands if _PLACEHOLDER.search(cmd.text.split("#", 1)[0])]
    assert not found, "placeholders in examples:\n" + "\n".join(found)


def test_every_example_not_run_says_why():
    for block in all_blocks():
        if block.tag in RUN_TAGS:
            assert block.not_run is None or len(block.not_run) > 10, block.where
            for cmd in block.commands:
                assert cmd.needs is None or len(cmd.needs) > 10, f"{block.where}: {cmd.text}"


def test_the_parser_finds_commands_output_and_markers(tmp_path):
    page = tmp_path / "page.md"
    page.write_text("\n".join([
        "<!-- not run: a sweep of forty whole-route cases -->", "```sh", "hil batch a.toml", "```",
        "```console", "$ hil log info x.mcap   # needs: the boat's devices", "out 1", "", "out 2",
        "$ echo hi", "hi", "```", "```text", "hil sim MISSION", "```", "```sh", "# a comment",
        "hil sim \\", "  --duration 120", "```"]), encoding="utf-8")
    blocks = blocks_of(page)
    assert [b.tag for b in blocks] == ["sh", "console", "text", "sh"]
    assert blocks[0].not_run == "a sweep of forty whole-route cases" and runnable(blocks[0]) == []
    assert blocks[1].commands[0].needs == "the boat's devices"
    assert blocks[1].commands[0].expected_output == ["out 1", "", "out 2"]
    assert [c.text for c in runnable(blocks[1])] == ["echo hi"]
    assert blocks[2].commands == []
    assert [(c.text, c.line) for c in blocks[3].commands] == [("hil sim    --duration 120", 18)]


def inventory() -> str:
    """Every example, run or not, with the reason of each one not run."""
    lines = []
    for block in all_blocks():
        if block.tag not in RUN_TAGS:
            continue
        for cmd in block.commands:
            reason = block.not_run or cmd.needs
            status = f"not run: {reason}" if reason else "run"
            lines.append(f"{block.page.relative_to(ROOT)}:{cmd.line}: {status}: {cmd.text}")
    return "\n".join(lines)


if __name__ == "__main__":
    print(inventory())
