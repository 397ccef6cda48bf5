"""Batch identification on Dask: many sources (MCAP logs, CSVs), each source — and with auto
windows each manoeuvre window of it — identified as one Dask task, one row each; then the pooled
estimate over every window of every source, stacked into one weak-form system
(hil.ident.nomoto.identify on all the segments: one K, T with its 95 % interval).

Stage 1 (a task per source): read the record and name its windows (auto: find_manoeuvre_windows;
given windows; or the whole record). Stage 2 (a task per window): identify it. The pooled estimate
is one more task over the windows that were identified. A source or window that cannot be used is a
row with its one-line error; the pooled estimate leaves it out.
"""
from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from hil.batch.engine import one_line, run_tasks

PARAMETERS = ("K", "T", "T1", "T2", "T3", "bias_deg")


@dataclass(frozen=True)
class IdentOptions:
    """The `hil identify` options every source is identified with."""
    order: int = 1
    output: str = "psi"
    heading: str = "gyro"
    bias: bool = False
    functions: tuple[str, ...] | None = None
    family: str = "compact"
    allow_gaps: bool = False
    windows: tuple[tuple[float, float], ...] | str | None = None  # None: whole record; "auto"


@dataclass(frozen=True)
class WindowTask:
    source: str
    window_index: int | None  # None: the whole record
    window_s: tuple[float, float] | None
    options: IdentOptions


def _segments(task: WindowTask):
    from hil.ident import read_record
    from hil.ident.nomoto import segments_from_record

    o = task.options
    record = read_record(task.source, heading=o.heading, allow_gaps=o.allow_gaps)
    return segments_from_record(record.t_s, record.delta_deg, record.output(o.output),
                                [task.window_s] if task.window_s else None)


def plan_source(task: WindowTask) -> dict[str, Any]:
    """Stage 1: the windows of one source, as {"source", "windows": [...], "error"}."""
    from hil.ident import find_manoeuvre_windows, read_record

    o = task.options
    try:
        if o.windows == "auto":
            record = read_record(task.source, heading=o.heading, allow_gaps=o.allow_gaps)
            windows = [tuple(map(float, w)) for w in find_manoeuvre_windows(record)]
            if not windows:
                raise ValueError(f"{task.source}: --window auto found no manoeuvre (the rudder "
                                 "never left its neutral by more than 2 deg)")
        elif o.windows:
            windows = list(o.windows)
        else:
            windows = [None]
        return {"source": task.source, "windows": windows, "error": None}
    except Exception as exc:  # the source's row carries it
        return {"source": task.source, "windows": [], "error": _message(exc)}


def _message(exc: Exception) -> str:
    return " ".join(str(exc).split()) if isinstance(exc, ValueError) else one_line(exc)


def identify_window(task: WindowTask) -> dict[str, Any]:
    """Stage 2: one row (source, window, K, T, T1..T3, intervals, fit %, error). Never raises."""
    from hil.ident.nomoto import identify

    o = task.options
    try:
        result = identify(_segments(task), order=o.order, output=o.output, bias=o.bias,
                          functions=list(o.functions) if o.functions else None, family=o.family)
    except Exception as exc:
        return window_error(task, _message(exc))
    out = result.to_json_dict()
    return {"source": task.source, "window_index": task.window_index, "window": out["window"],
            "model": out["model"], **{name: out.get(name) for name in PARAMETERS},
            "ci95": out["ci95"], "fit_percent": out["fit_percent"], "error": None}


def window_error(task: WindowTask, error: str) -> dict[str, Any]:
    return {"source": task.source, "window_index": task.window_index,
            "window": list(task.window_s) if task.window_s else None, "model": None,
            **{name: None for name in PARAMETERS}, "ci95": {}, "fit_percent": None, "error": error}


def identify_pooled(tasks: Sequence[WindowTask]) -> dict[str, Any]:
    """Every window of every source stacked into one estimate: NomotoResult.to_json_dict with
    "sources" and "windows" counts, or {"error": ...}."""
    from hil.ident.nomoto import identify

    if not tasks:
        return {"error": "no window could be identified: nothing to pool"}
    o = tasks[0].options
    try:
        segments = [segment for task in tasks for segment in _segments(task)]
        result = identify(segments, order=o.order, output=o.output, bias=o.bias,
                          functions=list(o.functions) if o.functions else None, family=o.family)
    except Exception as exc:
        return {"error": _message(exc)}
    return {**result.to_json_dict(), "sources": len({t.source for t in tasks}),
            "windows": len(tasks), "error": None}


def identify_batch(client: Any, sources: Sequence[str], options: IdentOptions,
                   progress: Callable[[int, int], None] | None = None) -> dict[str, Any]:
    """Both stages and the pooled estimate on the client's workers: {"rows", "pooled", "workers"}."""
    from hil.batch.engine import worker_count

    plans = run_tasks(client, plan_source, [WindowTask(s, None, None, options) for s in sources],
                      lambda task, error: {"source": task.source, "windows": [], "error": error})
    tasks: list[WindowTask | dict[str, Any]] = []
    for plan in plans:
        if plan["error"] is not None:
            tasks.append(window_error(WindowTask(plan["source"], None, None, options),
                                      plan["error"]))
            continue
        for i, window in enumerate(plan["windows"]):
            tasks.append(WindowTask(plan["source"], i if window is not None else None,
                                    window, options))
    runnable = [t for t in tasks if isinstance(t, WindowTask)]
    identified = run_tasks(client, identify_window, runnable, window_error, progress)
    by_task = iter(identified)
    rows = [next(by_task) if isinstance(t, WindowTask) else t for t in tasks]
    good = [t for t, row in zip(runnable, identified) if row["error"] is None]
    pooled = client.submit(identify_pooled, good, pure=False).result()
    return {"rows": rows, "pooled": pooled, "workers": worker_count(client)}


def format_batch(out: dict[str, Any]) -> str:
    """The table of rows and the pooled estimate as text."""
    second = any(row["model"] == "nomoto2" for row in out["rows"])
    names = ["K", "T"] + (["T1", "T2", "T3"] if second else [])

    def interval(row: dict[str, Any], name: str) -> str:
        ci = (row.get("ci95") or {}).get(name)
        return f"[{ci[0]:.4g}, {ci[1]:.4g}]" if ci else "-"

    head = f"{'source':40} {'window s':>17}" + "".join(f"{n:>11}{n + ' 95 %':>22}" for n in names) \
        + f"{'fit %':>8}"
    lines = [head]
    for row in out["rows"]:
        window = f"{row['window'][0]:7.1f}-{row['window'][1]:<8.1f}" if row["window"] else "whole"
        if row["error"] is not None:
            lines.append(f"{row['source'][-40:]:40} {window:>17}  error: {row['error']}")
            continue
        lines.append(f"{row['source'][-40:]:40} {window:>17}" + "".join(
            f"{row[n]:11.5g}{interval(row, n):>22}" for n in names) + f"{row['fit_percent']:8.2f}")
    pooled = out["pooled"]
    if pooled.get("error"):
        lines.append(f"pooled: {pooled['error']}")
    else:
        label = f"pooled ({pooled['windows']} windows, {pooled['sources']} sources)"
        lines.append(f"{label:58}"
                     + "".join(f"{pooled[n]:11.5g}{interval(pooled, n):>22}" for n in names)
                     + f"{pooled['fit_percent']:8.2f}")
    return "\n".join(lines)



def table_rows(out: dict[str, Any]) -> list[dict[str, Any]]:
    """The rows (and the pooled estimate, source "pooled") flat, for a CSV: intervals as _lo/_hi."""
    flat = []
    pooled = out["pooled"]
    everything = out["rows"] + ([{**pooled, "source": "pooled", "window_index": None}]
                                if not pooled.get("error") else [])
    for row in everything:
        item: dict[str, Any] = {"source": row["source"], "window_index": row.get("window_index"),
                                "t0_s": row["window"][0] if row.get("window") else None,
                                "tk_s": row["window"][1] if row.get("window") else None,
                                "model": row.get("model")}
        for name in PARAMETERS:
            ci = (row.get("ci95") or {}).get(name)
            item.update({name: row.get(name), f"{name}_lo": ci[0] if ci else None,
                         f"{name}_hi": ci[1] if ci else None})
        item.update(fit_percent=row.get("fit_percent"), error=row.get("error"))
        flat.append(item)
    return flat
