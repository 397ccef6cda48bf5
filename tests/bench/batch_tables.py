"""Markdown tables from `hil batch` results (results.json): the README's sweep tables.

    .venv/bin/python tests/bench/batch_tables.py paper RESULTS.json
        each group's medians beside the paper's lake figures (Table 7), with the % off and a mark
        within +-25 %, and how many cases sailed every leg
    .venv/bin/python tests/bench/batch_tables.py compare RESULTS.json --base lqg --new track-pilot
        the two groups' medians [p5, p95], the ratio new/base and how many cases sailed every leg

Groups are named by the value of their first group_by axis (the controller in the bundled sweeps).
Medians and percentiles are the batch's own summary (hil/batch/results.py); nothing is recomputed
but the counts of cases that completed every leg.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

from table7 import KEYS, PAPER_TABLE7

PAPER_KEYS = KEYS[:5]
BAND = 0.25  # issue 14: within +-25 % of the paper's lake figure


def load(path: str | Path) -> dict:
    return json.loads(Path(path).read_text())


def groups(result: dict) -> dict[str, dict]:
    """{label: group} with the label the group's first group_by value."""
    by = result["summary"]["group_by"]
    return {str(group["axes"][by[0]]) if by else "all": group for group in result["summary"]["groups"]}


def every_leg(result: dict, label: str) -> str:
    """"done/cases" of the group: cases without error that completed every leg."""
    by = result["summary"]["group_by"]
    cases = [c for c in result["cases"] if not by or str(c["axes"].get(by[0])) == label]
    done = sum(1 for c in cases if c["error"] is None and c["legs_completed"] == c["legs_total"])
    return f"{done}/{len(cases)}"


def median(group: dict, name: str) -> float | None:
    stats = group["indices"].get(name)
    return None if stats is None else stats["median"]


def paper_table(result: dict) -> str:
    lines = ["| run | cases, every leg | " + " | ".join(PAPER_KEYS) + " |",
             "|---|---|" + "---|" * len(PAPER_KEYS)]
    for label, group in groups(result).items():
        paper = PAPER_TABLE7.get(label)
        if paper is not None:
            lines.append(f"| paper, lake, {label} | | " + " | ".join(f"{v:.4f}" for v in paper) + " |")
        cells = []
        for i, name in enumerate(PAPER_KEYS):
            value = median(group, name)
            if value is None:
                cells.append("-")
            elif paper is None:
                cells.append(f"{value:.4f}")
            else:
                off = value / paper[i] - 1.0
                mark = "" if name == "v_E" else (" ✓" if abs(off) <= BAND else " ✗")
                cells.append(f"{value:.4f} ({100 * off:+.0f} %){mark}")
        lines.append(f"| sim, {label} (median) | {every_leg(result, label)} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def compare_table(result: dict, base: str, new: str) -> str:
    found = groups(result)
    first, second = found[base], found[new]
    lines = [f"| median [p5, p95] | {base} ({every_leg(result, base)} every leg) "
             f"| {new} ({every_leg(result, new)} every leg) | ratio {new}/{base} |",
             "|---|---|---|---|"]
    for name in KEYS:
        cells = []
        for group in (first, second):
            stats = group["indices"].get(name)
            cells.append("-" if stats is None or stats["median"] is None else
                         f"{stats['median']:.4g} [{stats['p5']:.4g}, {stats['p95']:.4g}]")
        a, b = median(first, name), median(second, name)
        ratio = f"{b / a:.2f}" if a and b is not None else "-"
        lines.append(f"| {name} | {cells[0]} | {cells[1]} | {ratio} |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("kind", choices=("paper", "compare"))
    parser.add_argument("results", help="a results.json of hil batch")
    parser.add_argument("--base", default="lqg")
    parser.add_argument("--new", default="track-pilot")
    args = parser.parse_args()
    result = load(args.results)
    print(paper_table(result) if args.kind == "paper" else compare_table(result, args.base, args.new))


if __name__ == "__main__":
    main()
