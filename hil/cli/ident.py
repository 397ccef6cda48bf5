"""`hil identify`, `hil trial` and `hil tune`: the identification loop of issue 5 (parts 5–7).

    hil trial zigzag [MISSION] --amplitude 10        # sail a manoeuvre in the simulator, log MCAP
    hil identify logs/silm-trial-....mcap --order 2  # Nomoto model from the log (Wysocki's method)
    hil tune --from-json ident.json                  # PD heading gains (Tomera eq. 41–43)

identify: SOURCE is a gateway MCAP log or a CSV record (hil.ident.sources). Default: the whole
record, first order, from the heading ψ (no differentiation of the gyrocompass, and no wait for the
first ROT sentence), the built-in compact-support modulating functions. ``--window T0 TK`` may be
repeated: the windows are stacked into one estimate; ``--window auto`` finds the manoeuvres.
``--functions`` takes the paper's typed modulating functions (each must meet eq. 2 on the window).
The JSON object is NomotoResult.to_json_dict (and "plot" with --plot).

Any input the identification cannot use — a log without the topics, NaN, gaps, a window the data
cannot support, functions that break eq. (2), a bad number — is one line on stderr and exit 2
(each command hands the message to its own parser's ``error``, which hil.cli.main prints).
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
from pathlib import Path

from hil.cli.common import default_log_path, finite, positive, positive_int

DEFAULT_TRIAL_MISSION = "silm-trial"
# Each kind's own defaults when the mission's [trial] is of another kind (deg, s).
KIND_DEFAULTS = {"zigzag": {"amplitude_deg": 10.0, "duration_s": 600.0},
                 "step": {"amplitude_deg": 10.0, "duration_s": 300.0},
                 "turn": {"amplitude_deg": 35.0, "duration_s": 3600.0}}
# `hil trial`: a zig-zag whose heading did not reverse at a rudder switch (hil.core.trials.
# check_zigzag_reversals) is a failed trial; its log is kept, the report says which switch failed.
EXIT_TRIAL_FAILED = 4
PAPER_BANDWIDTH_RAD_S = 0.0247  # Tomera 2016, the ω_b used with eq. 41–43
PAPER_DAMPING = 0.83


class InputError(ValueError):
    """An option or file the command cannot use; str() is the one-line message."""


def _fail(args: argparse.Namespace, exc: Exception) -> None:
    # the parser of the running hil.cli.main (its UsageError class, whether run as `hil` or
    # `python -m hil.cli`)
    args.command_parser.error(str(exc))


# -- identify ----------------------------------------------------------------------------------
def parse_windows(raw: list[list[str]] | None) -> list[tuple[float, float]] | str | None:
    """--window values: None (whole record), "auto", or [(t0, tk), ...] in s."""
    if not raw:
        return None
    if any(w == ["auto"] for w in raw):
        if len(raw) > 1:
            raise InputError("--window auto cannot be combined with other windows")
        return "auto"
    windows = []
    for w in raw:
        if len(w) != 2:
            raise InputError(f"--window takes T0 TK (two times in s) or auto, got {w}")
        try:
            t0, tk = float(w[0]), float(w[1])
        except ValueError:
            raise InputError(f"--window {' '.join(w)}: times must be numbers") from None
        if not (math.isfinite(t0) and math.isfinite(tk)) or tk <= t0:
            raise InputError(f"--window {' '.join(w)}: need finite T0 < TK")
        windows.append((t0, tk))
    return windows


def identify_source(args: argparse.Namespace):
    """(record, segments, result) for the identify options; IdentificationError on bad input."""
    from hil.ident import find_manoeuvre_windows, read_record
    from hil.ident.nomoto import identify, segments_from_record

    record = read_record(args.source, heading=args.heading, allow_gaps=args.allow_gaps)
    windows = parse_windows(args.window)
    if windows == "auto":
        windows = find_manoeuvre_windows(record)
        if not windows:
            raise InputError(f"{args.source}: --window auto found no manoeuvre (the "
                             "rudder never left its neutral by more than 2 deg)")
    segments = segments_from_record(record.t_s, record.delta_deg, record.output(args.output), windows)
    result = identify(segments, order=args.order, output=args.output, bias=args.bias,
                      functions=args.functions, family=args.family)
    return record, segments, result


def cmd_identify(args: argparse.Namespace) -> int:
    if args.batch:
        return cmd_identify_batch(args)
    if len(args.source) > 1:
        _fail(args, InputError(f"{len(args.source)} sources: identify several with --batch"))
    for option in ("scheduler", "workers", "csv"):
        if getattr(args, option) is not None:
            _fail(args, InputError(f"--{option} is for --batch"))
    args.source = args.source[0]
    try:
        _, segments, result = identify_source(args)
    except ValueError as exc:  # IdentificationError, SourceError, InputError: the input's fault
        _fail(args, exc)
    out = result.to_json_dict()
    if args.plot is not None:
        path = Path(args.plot) if args.plot else Path(args.source).with_name(
            f"{Path(args.source).stem}-{result.model}-{result.output}.png")
        out["plot"] = str(_plot(result, segments, path))
    try:
        add_validation(args, out)
    except ValueError as exc:  # a validation record the model cannot be compared on
        _fail(args, exc)
    text = None if args.json else format_identification(out, result) + format_validation(out)
    print(json.dumps(out) if args.json else text)
    return 0


def add_validation(args: argparse.Namespace, out: dict) -> None:
    """--validate VAL... [--horizon S]: out["validation"], one entry per record, from the JSON's
    numbers alone (hil.ident.validation.validate); with --plot, the measured against the predicted
    heading of each record in out["validation_plot"]."""
    from hil.ident import read_record
    from hil.ident.validation import validate

    if not args.validate:
        if args.horizon is not None:
            raise InputError("--horizon needs --validate VAL...")
        return
    entries = [validate(out, read_record(source, heading=args.heading, allow_gaps=args.allow_gaps),
                        horizon_s=args.horizon) for source in args.validate]
    curves = [entry.pop("_curves") for entry in entries]
    out["validation"] = entries
    if args.plot is not None:
        from hil.report.ident_plot import write_validation_plot

        first = Path(args.source if isinstance(args.source, str) else args.source[0])
        path = (Path(args.plot).with_name(f"{Path(args.plot).stem}-validation.png") if args.plot
                else first.with_name(f"{first.stem}-{out['model']}-validation.png"))
        out["validation_plot"] = str(write_validation_plot(out["model"], entries, curves, path))


def format_validation(out: dict) -> str:
    """The validation lines of the text output (empty without --validate)."""
    def percent(value: float | None) -> str:
        return "n/a (constant heading or a model that diverged)" if value is None else f"{value:.1f} %"

    lines = []
    for v in out.get("validation", []):
        what = (f"{v['horizon_s']:g} s ahead {percent(v['fit_percent'])}, free run "
                f"{percent(v['free_run_fit_percent'])}" if v["horizon_s"] is not None
                else f"free run {percent(v['fit_percent'])}")
        lines.append(f"  validation {v['source']} [{v['window'][0]:g}, {v['window'][1]:g}] s: "
                     f"heading fit {what}")
    if "validation_plot" in out:
        lines.append(f"  validation plot: {out['validation_plot']}")
    return "".join("\n" + line for line in lines)


def _plot(result, segments, path: Path) -> Path:
    """--plot: the measured output against the model's (hil.report.ident_plot)."""
    from hil.ident.nomoto import model_response
    from hil.report.ident_plot import write_response_plot

    return write_response_plot(result, segments, [model_response(result, seg) for seg in segments], path)


def cmd_identify_batch(args: argparse.Namespace) -> int:
    """--batch: every source (and auto window) as a Dask task, a row each, and the pooled estimate
    (hil.batch.ident)."""
    import glob

    from hil.batch.engine import EngineError, dask_client
    from hil.batch.ident import IdentOptions, format_batch, identify_batch, table_rows
    from hil.batch.results import write_csv

    if args.plot is not None:
        _fail(args, InputError("--plot is for one source; not with --batch"))
    if args.validate or args.horizon is not None:
        _fail(args, InputError("--validate and --horizon are not for --batch"))
    sources = [match for source in args.source
               for match in (sorted(glob.glob(source)) if glob.has_magic(source) else [source])]
    if not sources:
        _fail(args, InputError(f"no source matches {' '.join(args.source)}"))
    try:
        windows = parse_windows(args.window)
    except InputError as exc:
        _fail(args, exc)
    options = IdentOptions(order=args.order, output=args.output, heading=args.heading,
                           bias=args.bias, functions=tuple(args.functions) if args.functions else None,
                           family=args.family, allow_gaps=args.allow_gaps,
                           windows=tuple(windows) if isinstance(windows, list) else windows)
    try:
        with dask_client(args.scheduler, args.workers) as client:
            out = identify_batch(client, sources, options)
    except EngineError as exc:
        _fail(args, exc)
    if args.csv:
        out["table"] = str(write_csv(table_rows(out), Path(args.csv)))
    print(json.dumps(out) if args.json else format_batch(out))
    return 0


def format_identification(out: dict, result) -> str:
    def interval(name: str) -> str:
        ci = out["ci95"].get(name)
        return f" [{ci[0]:.5g}, {ci[1]:.5g}]" if ci else ""

    names = ["K", "T"] + (["T1", "T2", "T3"] if out["model"] == "nomoto2" else []) + (
        ["bias_deg"] if "bias_deg" in out else [])
    lines = [f"{out['model']} from {out['output']} over [{out['window'][0]:g}, {out['window'][1]:g}] s"
             f" ({len(result.windows)} window{'s' if len(result.windows) > 1 else ''})"]
    lines += [f"  {n:8} = {out[n]:.6g}{interval(n)}" for n in names]
    lines.append(f"  fit {out['fit_percent']:.2f} %, J_f {out['J_f']:.4g}, condition "
                 f"{out['condition']:.3g}; 95 % intervals in brackets")
    if "plot" in out:
        lines.append(f"  plot: {out['plot']}")
    return "\n".join(lines)


# -- trial -------------------------------------------------------------------------------------
def trial_settings(mission, kind: str, amplitude_deg: float | None = None,
                   speed_m_s: float | None = None, duration_s: float | None = None,
                   reversals: int | None = None, to_port: bool = False):
    """The mission's [trial] if it is of this kind, else the kind's defaults, with the overrides."""
    from hil.core.trials import TrialSettings

    base = mission.trial if mission.trial is not None else TrialSettings()
    if base.kind != kind:
        base = dataclasses.replace(base, kind=kind, switch_heading_deg=0.0, **KIND_DEFAULTS[kind])
    changes = {"amplitude_deg": amplitude_deg, "approach_speed_m_s": speed_m_s,
               "duration_s": duration_s, "reversals": reversals}
    settings = dataclasses.replace(base, **{k: v for k, v in changes.items() if v is not None})
    if to_port:
        settings = dataclasses.replace(settings, first_to_starboard=False)
    problems = settings.problems()
    if problems:
        raise InputError(problems[0])
    return settings


def run_trial(mission, settings, log_path: str | Path):
    """Sail the trial in lockstep (hil.run.lockstep) and return (LockstepResult, trial report dict)."""
    from hil.core.trials import trial_mission
    from hil.report.run_report import load_run
    from hil.report.trial_report import trial_report
    from hil.run.lockstep import run_lockstep

    trial = trial_mission(mission, settings)
    effective = ", ".join(f"{k} = {v!r}" for k, v in dataclasses.asdict(settings).items())
    trial = dataclasses.replace(trial, source_text=trial.source_text
                                + f"\n# hil trial sailed [trial] {effective}\n")
    result = run_lockstep(trial, log_path)
    return result, trial_report(load_run(result.log_path), kind=settings.kind)


def cmd_trial(args: argparse.Namespace) -> int:
    from hil.config.mission import bundled_mission_path, load_mission
    from hil.report.trial_report import format_trial_report

    mission = load_mission(args.mission or bundled_mission_path(DEFAULT_TRIAL_MISSION))
    try:
        settings = trial_settings(mission, args.kind, args.amplitude, args.speed, args.duration,
                                  args.reversals, args.port)
    except InputError as exc:
        _fail(args, exc)
    from hil.report.trial_weather import trial_weather_warning

    steady_rudder_deg, warning = trial_weather_warning(mission, settings)
    if warning:
        print(warning, file=sys.stderr)
    name = f"{mission.name}-{settings.kind}{settings.amplitude_deg:g}"
    log_path = Path(args.log) if args.log else default_log_path(name, Path(args.logs_dir))
    log_path.parent.mkdir(parents=True, exist_ok=True)
    result, report = run_trial(mission, settings, log_path)
    report.update(finished=result.finished, sim_seconds=result.sim_seconds,
                  wall_seconds=result.wall_seconds, steady_rudder_deg=steady_rudder_deg,
                  weather_warning=warning)
    if args.json:
        print(json.dumps(report))
    else:
        print(format_trial_report(report))
        print(f"\nsimulated {result.sim_seconds:.0f} s in {result.wall_seconds:.1f} s wall"
              + ("" if result.finished else " (the trial did not finish)"))
    return EXIT_TRIAL_FAILED if report.get("passed") is False else 0


# -- tune --------------------------------------------------------------------------------------
def nomoto_from_json(path: str) -> tuple[float, float]:
    """(K, T) from the JSON of `hil identify --json` (or any object with numbers K and T)."""
    try:
        data = json.loads(Path(path).read_text(encoding="utf-8"))
    except OSError as exc:
        raise InputError(f"{path}: cannot read ({exc.strerror})") from None
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(f"{path}: not JSON ({exc})") from None
    values = []
    for key in ("K", "T"):
        value = data.get(key) if isinstance(data, dict) else None
        if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value):
            raise InputError(f"{path}: needs a number {key!r} (the JSON of hil identify "
                             f"--json), got {value!r}")
        values.append(float(value))
    return values[0], values[1]


def tuned_gains(K: float, T: float, bandwidth_rad_s: float, damping: float) -> dict:
    """PD heading gains by eq. 41–43 (hil.core.controllers.pd_gains_from_nomoto) and ω_n, as a dict."""
    from hil.core.controllers import natural_frequency_rad_s, pd_gains_from_nomoto

    if K == 0.0 or T <= 0.0:
        raise InputError(f"need K != 0 and T > 0 s, got K = {K:g}, T = {T:g}")
    gains = pd_gains_from_nomoto(K, T, bandwidth_rad_s=bandwidth_rad_s, damping=damping)
    natural = natural_frequency_rad_s(bandwidth_rad_s, damping)
    if gains.kd <= 0.0:
        raise InputError(f"K_D = {gains.kd:.4g} <= 0: the bandwidth {bandwidth_rad_s:g} "
                         f"rad/s is too low for T = {T:g} s (need 2 ζ ω_n T > 1)")
    return {"K": K, "T": T, "bandwidth_rad_s": bandwidth_rad_s, "damping": damping,
            "natural_frequency_rad_s": natural, "pdpi": dataclasses.asdict(gains)}


def mission_snippet(tuned: dict) -> str:
    """The [pdpi] table of a mission file, with where the gains came from."""
    g = tuned["pdpi"]
    return "\n".join([
        f"# PD heading gains by Tomera eq. 41-43 from K = {tuned['K']:.6g} 1/s, T = {tuned['T']:.6g} s",
        f"# (omega_b = {tuned['bandwidth_rad_s']:g} rad/s, zeta = {tuned['damping']:g}, "
        f"omega_n = {tuned['natural_frequency_rad_s']:.5g} rad/s); k4, k5: Table 5.",
        '# Use with controller = "pdpi" in [mission], or: hil sim MISSION --controller pdpi',
        "[pdpi]",
        f"kp = {g['kp']:.6g}",
        f"kd = {g['kd']:.6g}",
        f"k4 = {g['k4']:.6g}",
        f"k5 = {g['k5']:.6g}"])


def cmd_tune(args: argparse.Namespace) -> int:
    try:
        tuned = _tune(args)
    except InputError as exc:
        _fail(args, exc)
    print(json.dumps(tuned) if args.json else tuned["snippet"])
    return 0


def _tune(args: argparse.Namespace) -> dict:
    if args.from_json:
        if args.K is not None or args.T is not None:
            raise InputError("give either --K and --T or --from-json, not both")
        K, T = nomoto_from_json(args.from_json)
    elif args.K is None or args.T is None:
        raise InputError("needs --K and --T (or --from-json FILE)")
    else:
        K, T = args.K, args.T
    tuned = tuned_gains(K, T, args.bandwidth, args.damping)
    tuned["snippet"] = mission_snippet(tuned)
    return tuned


# -- registration ------------------------------------------------------------------------------
def register(commands) -> None:
    """Add identify, trial and tune to hil's subcommands (hil.cli.main.build_parser)."""
    ident = commands.add_parser("identify", help="identify a Nomoto steering model from a log or CSV")
    ident.add_argument("source", nargs="+",
                       help="a gateway MCAP log or a CSV (t, delta_deg, r_deg_s/psi_deg); "
                            "several (or a glob) with --batch")
    ident.add_argument("--order", type=int, choices=(1, 2), default=1, help="Nomoto order (default 1)")
    ident.add_argument("--output", choices=("r", "psi"), default="psi",
                       help="identify from the heading psi (default) or the yaw rate r")
    ident.add_argument("--heading", choices=("gyro", "estimate"), default="gyro",
                       help="MCAP: heading from /gyro/heading (default) or /estimate")
    ident.add_argument("--window", nargs="+", action="append", metavar="T",
                       help="T0 TK in s (repeat to stack windows) or 'auto'; default: whole record")
    ident.add_argument("--functions", nargs="+", metavar="EXPR",
                       help="modulating functions as expressions in t (e.g. 't*(t-20)*exp(-t)')")
    ident.add_argument("--family", choices=("compact", "loeb-cahen", "hartley"), default="compact",
                       help="built-in functions when --functions is not given (default compact)")
    ident.add_argument("--bias", action="store_true", help="estimate a rudder bias delta0 (deg)")
    ident.add_argument("--allow-gaps", action="store_true", help="accept gaps in the time base")
    ident.add_argument("--json", action="store_true", help="print one JSON object")
    ident.add_argument("--plot", nargs="?", const="", default=None, metavar="PNG",
                       help="write measured vs model response (default: beside SOURCE)")
    ident.add_argument("--validate", nargs="+", metavar="VAL",
                       help="validate on these records: the model simulated on each one's measured "
                            "rudder, heading fit as MATLAB's compare (docs/commands.md)")
    ident.add_argument("--horizon", type=positive, metavar="S",
                       help="with --validate: fit of the S-seconds-ahead predictions instead of the "
                            "free run (which is reported beside it)")
    ident.add_argument("--batch", action="store_true",
                       help="each source (and auto window) as a Dask task, a row each, and the "
                            "pooled estimate over all")
    ident.add_argument("--scheduler", metavar="ADDRESS",
                       help="--batch: a running Dask scheduler (default: a LocalCluster)")
    ident.add_argument("--workers", type=positive_int, metavar="N",
                       help="--batch: LocalCluster worker processes (default: one per core)")
    ident.add_argument("--csv", metavar="FILE", help="--batch: write the table as CSV")
    ident.set_defaults(func=cmd_identify, command_parser=ident)
    _register_trial(commands)
    _register_tune(commands)


def _register_trial(commands) -> None:
    trial = commands.add_parser("trial", help="sail a standard manoeuvre in the simulator and report it")
    trial.add_argument("kind", choices=("zigzag", "step", "turn"))
    trial.add_argument("mission", nargs="?",
                       help=f"mission TOML (default: the bundled {DEFAULT_TRIAL_MISSION})")
    trial.add_argument("--amplitude", type=positive, metavar="DEG", help="rudder amplitude (deg)")
    trial.add_argument("--speed", type=positive, metavar="M_S", help="approach speed (m/s)")
    trial.add_argument("--duration", type=positive, metavar="S", help="length after execute (s)")
    trial.add_argument("--reversals", type=int, metavar="N", help="zig-zag: end after N reversals")
    trial.add_argument("--port", action="store_true", help="first rudder to port (default starboard)")
    trial.add_argument("--json", action="store_true", help="print the trial report as one JSON object")
    trial.add_argument("--log", help="log path (default: logs/<mission>-<kind><amplitude>-<UTC>.mcap)")
    trial.add_argument("--logs-dir", default="logs", help="directory for logs (default: logs)")
    trial.set_defaults(func=cmd_trial, command_parser=trial)


def _register_tune(commands) -> None:
    tune = commands.add_parser("tune", help="PD heading gains from a Nomoto model (eq. 41-43)")
    tune.add_argument("--K", type=finite, help="Nomoto gain K (1/s; its sign is ignored)")
    tune.add_argument("--T", type=finite, help="Nomoto time constant T (s)")
    tune.add_argument("--from-json", metavar="FILE", help="K and T from `hil identify --json` output")
    tune.add_argument("--bandwidth", type=positive, default=PAPER_BANDWIDTH_RAD_S, metavar="W",
                      help=f"closed-loop bandwidth omega_b (rad/s, default {PAPER_BANDWIDTH_RAD_S})")
    tune.add_argument("--damping", type=positive, default=PAPER_DAMPING, metavar="Z",
                      help=f"damping ratio zeta (default {PAPER_DAMPING})")
    tune.add_argument("--json", action="store_true", help="print one JSON object")
    tune.set_defaults(func=cmd_tune, command_parser=tune)
