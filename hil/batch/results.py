"""What a batch shows: each case's summary, the table of cases, the grouped summary, box plots.

A case's summary is `hil sim --json`'s (hil.report.run_report.summarize: Table 7 indices from the
/estimate topic, and from /sim/truth beside them, the hardware indices — rudder travel per minute,
heading overshoot, settled cross-track error —, legs, time) with the alarms raised: the /events at
level warning or above (foxglove.Log level >= 3). A run that never sailed (no usable fix) is a
failed case whose error is the report's reason.

Grouped summary: the cases are grouped by the values of the sweep's group_by axes (default: every
axis but the seed); per group and index, the median and the 5th and 95th percentiles (linear
interpolation, numpy.percentile) over the cases that did not fail.

Box plots: a panel per index, a box per group; a group without values says "no data", and a panel
whose values spread less than MIN_RELATIVE_SPAN (5 %) of their median is drawn on that span around
them, the spread written in the panel, so that cases that barely differ look as alike as they are.
"""
from __future__ import annotations

import csv
import importlib.util
import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from hil.report.run_report import RunData, summarize

ALARM_LEVEL = 3  # foxglove.Log WARNING
RUDDER_TRAVEL = "rudder_travel_deg_min"
INDEX_UNITS = {"v_E": "m/s", "r_E": "deg/s", "psi_E": "deg", "e_yE": "m", "delta_E": "deg",
               RUDDER_TRAVEL: "deg/min", "heading_overshoot_deg": "deg",
               "cross_track_settled_m": "m"}
PLOTTED = ("e_yE", "psi_E", "delta_E", "r_E", "v_E", RUDDER_TRAVEL, "heading_overshoot_deg",
           "cross_track_settled_m")


def alarms_raised(run: RunData) -> int:
    """How many /events of the run are alarms (level warning or above)."""
    return sum(1 for level in run.event_levels if level >= ALARM_LEVEL)


class NotSailed(Exception):
    """A case whose run never sailed the route; str() is its log and the report's reason."""


def case_summary(run: RunData) -> dict[str, Any]:
    """summarize(run) with the alarms raised; NotSailed when the run has no indices."""
    summary = summarize(run)
    if summary["indices"] is None:
        raise NotSailed(f"{run.path}: {summary['missing']}")
    summary["alarms"] = alarms_raised(run)
    return summary


# -- the table --------------------------------------------------------------------------------
def _cell(value: Any) -> Any:
    """A table cell: lists and tables as JSON text, the rest as they are."""
    return json.dumps(value) if isinstance(value, (list, dict)) else value


def index_names(cases: Sequence[dict[str, Any]]) -> list[str]:
    names: dict[str, None] = {}
    for case in cases:
        names.update(dict.fromkeys(case["indices"]))
    return list(names)


def table_rows(cases: Sequence[dict[str, Any]], axis_names: Sequence[str]) -> list[dict[str, Any]]:
    """One row per case: its number, its axes (a column each), its seed, its figures, its error."""
    names = index_names(cases)
    truth = list(dict.fromkeys(n for c in cases for n in c.get("indices_truth", {})))
    rows = []
    for case in cases:
        row: dict[str, Any] = {"case": case["case"]}
        row.update({axis: _cell(case["axes"].get(axis)) for axis in axis_names})
        row.update(seed=case["seed"], error=case["error"], legs_completed=case["legs_completed"],
                   legs_total=case["legs_total"], finished=case["finished"], alarms=case["alarms"],
                   sim_seconds=case["sim_seconds"], wall_seconds=case["wall_seconds"])
        row.update({name: case["indices"].get(name) for name in names})
        row.update({f"truth_{name}": case["indices_truth"].get(name) for name in truth})
        row["log"] = case["log"]
        rows.append(row)
    return rows


def write_csv(rows: Sequence[dict[str, Any]], path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="", encoding="utf-8") as stream:
        writer = csv.DictWriter(stream, fieldnames=list(rows[0]) if rows else ["case"])
        writer.writeheader()
        for row in rows:
            # repr keeps every bit of a float (the table is checked against single runs)
            writer.writerow({k: repr(v) if isinstance(v, float) else v for k, v in row.items()})
    return path


def parquet_available() -> bool:
    return importlib.util.find_spec("pyarrow") is not None


def write_parquet(rows: Sequence[dict[str, Any]], path: Path) -> Path | None:
    """The table as Parquet when pyarrow is installed (else None). Axis columns holding values of
    several types are written as text."""
    if not parquet_available() or not rows:
        return None
    import pyarrow as pa
    import pyarrow.parquet as pq

    columns = {}
    for name in rows[0]:
        values = [row[name] for row in rows]
        kinds = {type(v) for v in values if v is not None}
        if len(kinds) > 1 and not kinds <= {int, float}:
            values = [None if v is None else str(v) for v in values]
        columns[name] = values
    pq.write_table(pa.table(columns), path)
    return path


# -- the grouped summary ----------------------------------------------------------------------
def group_key(case: dict[str, Any], group_by: Sequence[str]) -> tuple:
    return tuple(json.dumps(case["axes"].get(axis)) for axis in group_by)


def group_label(axes: dict[str, Any]) -> str:
    return ", ".join(f"{k}={v}" for k, v in axes.items()) or "all cases"


def grouped_summary(cases: Sequence[dict[str, Any]], group_by: Sequence[str]) -> dict[str, Any]:
    """{"group_by": [...], "groups": [{"axes", "cases", "failed", "indices": {name: {"median",
    "p5", "p95"}}}]}, the groups in the order of their first case."""
    names = index_names(cases)
    groups: dict[tuple, list[dict[str, Any]]] = {}
    for case in cases:
        groups.setdefault(group_key(case, group_by), []).append(case)
    out = []
    for members in groups.values():
        good = [c for c in members if c["error"] is None]
        indices = {}
        for name in names:
            values = np.array([c["indices"][name] for c in good if name in c["indices"]], dtype=float)
            values = values[np.isfinite(values)]
            indices[name] = ({"median": float(np.median(values)),
                              "p5": float(np.percentile(values, 5)),
                              "p95": float(np.percentile(values, 95))} if values.size else
                             {"median": None, "p5": None, "p95": None})
        out.append({"axes": {axis: members[0]["axes"].get(axis) for axis in group_by},
                    "cases": len(members), "failed": len(members) - len(good), "indices": indices})
    return {"group_by": list(group_by), "groups": out}


def format_summary(summary: dict[str, Any]) -> str:
    """The grouped summary as text: per group, each index's median and 5th/95th percentiles."""
    def number(value: float | None) -> str:
        return f"{value:10.4f}" if value is not None and math.isfinite(value) else f"{'-':>10}"

    lines = []
    for group in summary["groups"]:
        lines.append(f"{group_label(group['axes'])} ({group['cases']} cases, "
                     f"{group['failed']} failed)")
        lines.append(f"  {'index':28}{'median':>10}{'p5':>10}{'p95':>10}")
        for name, stats in group["indices"].items():
            label = f"{name} {INDEX_UNITS.get(name, '')}".strip()
            lines.append(f"  {label:28}{number(stats['median'])}{number(stats['p5'])}"
                         f"{number(stats['p95'])}")
    return "\n".join(lines)


MIN_RELATIVE_SPAN = 0.05
"""A box plot's value axis spans at least this fraction of the panel's median: a spread of 0.03 %
(cases that barely differ) is drawn as the near-flat line it is, not stretched to fill the panel."""


def value_limits(values: Sequence[float]) -> tuple[float, float] | None:
    """The value axis of a panel of these values: None (matplotlib's own, padded) when their spread
    is at least MIN_RELATIVE_SPAN of their median, else that span centred on the median (half a
    unit each side when the median is 0)."""
    finite = np.asarray([v for v in values if v is not None and math.isfinite(v)], dtype=float)
    if finite.size == 0:
        return None
    median = float(np.median(finite))
    half = MIN_RELATIVE_SPAN * abs(median) / 2.0 if median != 0.0 else 0.5
    if float(np.ptp(finite)) >= 2.0 * half:
        return None
    centre = (float(finite.min()) + float(finite.max())) / 2.0
    return centre - half, centre + half


def _box_panel(ax, name: str, data: list[list[float]], labels: list[str]) -> None:
    """One index: a box per group (whiskers at the 5th and 95th percentiles), "no data" under a
    group without values, the value axis by :func:`value_limits`."""
    positions = [i + 1 for i, values in enumerate(data) if values]
    if positions:
        ax.boxplot([values for values in data if values], positions=positions, whis=(5, 95),
                   showfliers=True)
    for i, values in enumerate(data):
        if not values:
            ax.text(i + 1, 0.5, "no data", transform=ax.get_xaxis_transform(), ha="center",
                    va="center", color="grey", fontsize=8)
    ax.set_xlim(0.5, len(labels) + 0.5)
    ax.set_xticks(range(1, len(labels) + 1), labels, fontsize=7)
    everything = [v for values in data for v in values]
    limits = value_limits(everything)
    if limits is not None:
        ax.set_ylim(*limits)
        median = float(np.median(everything))
        spread = float(np.ptp(everything))
        ax.text(0.02, 0.96, f"spread {100 * spread / abs(median):.2g} % of the median" if median
                else f"spread {spread:.3g}", transform=ax.transAxes, fontsize=6.5, va="top", color="grey")
    ax.set_title(f"{name} ({INDEX_UNITS.get(name, '')})", fontsize=9)
    ax.tick_params(axis="y", labelsize=7)
    ax.grid(axis="y", alpha=0.3)


def write_box_plots(cases: Sequence[dict[str, Any]], group_by: Sequence[str], path: Path,
                    title: str = "") -> Path | None:
    """One PNG: a panel per index (:func:`_box_panel`), a box per group; None when no case sailed."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    good = [c for c in cases if c["error"] is None]
    names = [n for n in PLOTTED if any(n in c["indices"] for c in good)]
    if not names:
        return None
    groups: dict[tuple, list[dict[str, Any]]] = {}
    for case in good:
        groups.setdefault(group_key(case, group_by), []).append(case)
    labels = [group_label({a: members[0]["axes"].get(a) for a in group_by}).replace(", ", "\n")
              for members in groups.values()]
    columns = 4 if len(names) > 6 else 3 if len(names) > 2 else len(names)
    rows = math.ceil(len(names) / columns)
    fig, axes = plt.subplots(rows, columns, figsize=(3.4 * columns, 2.9 * rows), squeeze=False)
    for ax, name in zip(axes.flat, names):
        _box_panel(ax, name, [[c["indices"][name] for c in members if c["indices"].get(name) is not None]
                              for members in groups.values()], labels)
    for ax in list(axes.flat)[len(names):]:
        ax.set_visible(False)
    if title:
        fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        fig.savefig(path, dpi=80)
    finally:
        plt.close(fig)
    return path
