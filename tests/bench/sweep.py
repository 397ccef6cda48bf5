"""Seed sweeps of a mission in lockstep: medians of the run indices over many seeds, per case.

    .venv/bin/python tests/bench/sweep.py silm-lake --controllers lqg pdpi --seeds 20 [--workers 2]
        [--set wind_speed_m_s=4.0 ...] [--calm] [--json out.json] [--plot docs/img/x.png]
    .venv/bin/python tests/bench/sweep.py --from-json out.json --plot docs/img/x.png   # re-plot only

A stand-in for `hil batch` (issue 13, not merged when this was written): each (controller, seed) is
one ``hil.run.lockstep.run_lockstep`` of the mission with ``sim.seed`` replaced, its log written to a
temporary directory, summarised by ``hil.report.run_report.summarize`` and deleted. Runs go to a
dask.distributed LocalCluster of ``--workers`` processes (one thread each; 1 runs them in this process).
``--set NAME=VALUE`` overrides a field of ``[sim.environment]``; ``--calm`` switches every weather
process and the mean wind and current off. The median of each index is taken over the seeds.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import statistics
import sys
import tempfile
from pathlib import Path

from hil.config.mission import Mission, bundled_mission_path, load_mission
from hil.report.run_report import HARDWARE_INDICES, TABLE7_INDICES

INDICES = TABLE7_INDICES + HARDWARE_INDICES


def with_seed(mission: Mission, seed: int) -> Mission:
    return dataclasses.replace(mission, sim=dataclasses.replace(mission.sim, seed=seed))


def with_environment(mission: Mission, **changes) -> Mission:
    environment = dataclasses.replace(mission.sim.environment, **changes)
    return dataclasses.replace(mission, sim=dataclasses.replace(mission.sim, environment=environment))


def calm(mission: Mission) -> Mission:
    """The mission in still water: no wind, no current, no weather."""
    fields = {f.name: f.default for f in dataclasses.fields(mission.sim.environment)}
    return with_environment(mission, **{name: fields[name] for name in (
        "wind_speed_m_s", "current_speed_m_s", "gust_sigma_m_s", "wind_direction_sigma_deg",
        "current_sigma_m_s", "wave_sway_sigma_n", "wave_yaw_sigma_nm", "drift_sway_sigma_n",
        "drift_yaw_sigma_nm")})


def run_one(mission: Mission, seed: int) -> dict:
    """One lockstep run of the mission with this seed: its summary (log deleted)."""
    from hil.report.run_report import load_run, summarize
    from hil.run.lockstep import run_lockstep
    with tempfile.TemporaryDirectory() as tmp:
        result = run_lockstep(with_seed(mission, seed), Path(tmp, "run.mcap"))
        summary = summarize(load_run(result.log_path))
    summary["seed"] = seed
    summary["wall_seconds"] = result.wall_seconds
    return summary


def sweep(missions: dict[str, Mission], seeds: list[int], workers: int = 2,
          partial: Path | None = None) -> dict[str, list[dict]]:
    """{case: [summary per seed]} for every case (a mission) and seed; with ``partial`` the results
    so far are rewritten there (JSON) after each run, so a long sweep can be read while it runs."""
    jobs = [(case, seed) for seed in seeds for case in missions]  # seed-major: partial results stay paired
    out: dict[str, list[dict]] = {case: [] for case in missions}

    def keep(case: str, summary: dict) -> None:
        out[case].append(summary)
        if partial is not None:
            partial.write_text(json.dumps(out))

    if workers <= 1:
        for case, seed in jobs:
            keep(case, run_one(missions[case], seed))
    else:
        from dask.distributed import Client, LocalCluster, as_completed
        with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                          dashboard_address=None) as cluster, Client(cluster) as client:
            futures = {client.submit(run_one, missions[case], seed, pure=False): case for case, seed in jobs}
            for future in as_completed(futures):
                keep(futures[future], future.result())
    for case in out:
        out[case].sort(key=lambda summary: summary["seed"])
    return out


def medians(summaries: list[dict], key: str = "indices") -> dict[str, float | None]:
    """Median of each index over the seeds (None-valued seeds left out)."""
    result: dict[str, float | None] = {}
    for name in INDICES:
        values = [s[key][name] for s in summaries if s[key].get(name) is not None]
        result[name] = statistics.median(values) if values else None
    return result


def legs_line(summaries: list[dict]) -> str:
    done = sum(1 for s in summaries if s["legs_completed"] == s["legs_total"] and s["finished"])
    return f"{done}/{len(summaries)}"


def format_table(results: dict[str, list[dict]]) -> str:
    header = "| case | seeds with every leg | " + " | ".join(INDICES) + " |"
    lines = [header, "|" + "---|" * (len(INDICES) + 2)]
    for case, summaries in results.items():
        m = medians(summaries)
        lines.append(f"| {case} | {legs_line(summaries)} | "
                     + " | ".join("-" if m[n] is None else f"{m[n]:.4g}" for n in INDICES) + " |")
    return "\n".join(lines)


PLOTTED = ("rudder_travel_deg_min", "e_yE", "psi_E", "heading_overshoot_deg")


def box_plots(results: dict[str, list[dict]], path: str | Path, title: str = "") -> Path:
    """A small PNG: one box plot per index in PLOTTED, one box per case, over the seeds."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, len(PLOTTED), figsize=(2.3 * len(PLOTTED), 2.6), dpi=90)
    for ax, name in zip(axes, PLOTTED):
        data = [[s["indices"][name] for s in results[case] if s["indices"][name] is not None]
                for case in results]
        ax.boxplot(data)
        ax.set_xticks(range(1, len(results) + 1), list(results), fontsize=7)
        ax.set_title(name, fontsize=8)
        ax.tick_params(labelsize=7)
    if title:
        fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path


def parse_value(text: str):
    try:
        return float(text)
    except ValueError:
        return text


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("mission", nargs="?", help="bundled mission name or a TOML path")
    parser.add_argument("--controllers", nargs="+", default=["lqg"])
    parser.add_argument("--estimator", help="override the mission's estimator for every case")
    parser.add_argument("--seeds", type=int, default=20)
    parser.add_argument("--first-seed", type=int, default=1)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--set", action="append", default=[], metavar="NAME=VALUE")
    parser.add_argument("--calm", action="store_true")
    parser.add_argument("--json", help="write every summary to this file")
    parser.add_argument("--plot", help="write box plots of the sweep to this PNG")
    parser.add_argument("--title", default="", help="the plot's title")
    parser.add_argument("--from-json", help="no runs: table and plot of a sweep written with --json")
    args = parser.parse_args(argv)
    if args.from_json:
        results = json.loads(Path(args.from_json).read_text())
        print(format_table(results))
        if args.plot:
            box_plots(results, args.plot, args.title)
        return 0
    if args.mission is None:
        parser.error("a mission is needed (or --from-json)")
    path = Path(args.mission) if Path(args.mission).suffix == ".toml" else bundled_mission_path(args.mission)
    base = load_mission(path)
    if args.calm:
        base = calm(base)
    changes = {}
    for item in args.set:
        name, _, value = item.partition("=")
        changes[name] = parse_value(value)
    if changes:
        base = with_environment(base, **changes)
    missions = {}
    for controller in args.controllers:
        mission = dataclasses.replace(base, controller=controller)
        if args.estimator:
            mission = dataclasses.replace(mission, estimator=args.estimator)
        missions[controller] = mission
    seeds = list(range(args.first_seed, args.first_seed + args.seeds))
    results = sweep(missions, seeds, args.workers, Path(args.json) if args.json else None)
    print(format_table(results))
    if args.json:
        Path(args.json).write_text(json.dumps(results))
    if args.plot:
        box_plots(results, args.plot, args.title)
    return 0


if __name__ == "__main__":
    sys.exit(main())
