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

from hil.base.ranges import Range
from hil.cli.common import (
    check_output_dir,
    check_output_file,
    default_log_path,
    field_value,
    mission_file,
    positive,
    positive_int,
    within,
)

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
# What a ship's heading loop can be tuned for (eq. 41-43 overflow far outside: --T 1e308 gave kd = inf)
NOMOTO_K_RANGE = Range(-10.0, 10.0, "a ship's Nomoto gain: 0.01 to 1 1/s")
NOMOTO_T_RANGE = Range(0.0, 1000.0, "a ship's Nomoto time constant: seconds to minutes",
                       exclusive_minimum=True)
BANDWIDTH_RANGE = Range(0.0, 1.0, "a ship's heading loop: well below 1 rad/s", exclusive_minimum=True)
DAMPING_RANGE = Range(0.0, 5.0, "a damping ratio: 0.5 to 1 in practice", exclusive_minimum=True)
TRIAL_FIELD = ("hil.core.trials", "TrialSettings")  # --amplitude ... take the [trial] fields' ranges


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


LEGACY_HINT = "the paper's own functions (--functions, --family) or the yaw-rate form (--output r)"


def legacy_estimator(args: argparse.Namespace) -> bool:
    """--functions, --family other than compact, or --output r: the issue-5 estimator (hil.ident.nomoto),
    kept for the paper's settings; its intervals assume white sample noise."""
    return bool(args.functions) or args.family != "compact" or args.output == "r"


def model_option(args: argparse.Namespace) -> str:
    """--model, or nomoto1|nomoto2 from its alias --order (InputError when the two contradict)."""
    model = args.model or f"nomoto{args.order or 1}"
    if args.model and args.order and args.model != f"nomoto{args.order}":
        raise InputError(f"--order {args.order} contradicts --model {args.model} (--order 1|2 is "
                         "an alias of --model nomoto1|nomoto2)")
    return model


def steering_options(args: argparse.Namespace):
    """hil.ident.pipeline.Options from the identify options (--order is an alias of --model)."""
    model = model_option(args)
    from hil.ident.pipeline import Options

    model = "nomoto1" if model == "auto" else model  # rank_models tries every structure
    disturbance = "constant" if args.bias and args.disturbance is None else (args.disturbance or "slow")
    return Options(model=model, disturbance=disturbance,
                   disturbance_s=args.disturbance_s, length_m=args.length_m, refine=args.refine,
                   rudder_turns_bow_to_port=args.rudder_positive == "port",
                   heading=args.heading_term)


def read_trials(args: argparse.Namespace, sources: list[str]):
    """Every source's windows as trials (hil.ident.records), and the records."""
    from hil.ident import read_record
    from hil.ident.records import trials_from_record

    windows = parse_windows(args.window)
    records = [read_record(src, heading=args.heading, allow_gaps=args.allow_gaps) for src in sources]
    trials = [t for rec in records for t in trials_from_record(rec, windows, args.speed_m_s)]
    return records, trials


def identify_result(args: argparse.Namespace):
    """(SteeringResult, trials): the identification the options ask for; ValueError on bad input."""
    from hil.ident.pipeline import identify_steering, wrap_legacy
    from hil.ident.select import rank_models

    options = steering_options(args)
    records, trials = read_trials(args, args.source)
    if args.model == "auto":
        if legacy_estimator(args):
            raise InputError(f"--model auto is not available with {LEGACY_HINT}")
        # --validate (identval's option) gives the records the structures are ranked on
        validation = read_trials(args, args.validate)[1] if getattr(args, "validate", None) else []
        return rank_models(trials, options, validation), trials
    if legacy_estimator(args):
        if options.model == "norrbin":
            raise InputError(f"norrbin is not available with {LEGACY_HINT}")
        from hil.ident.nomoto import identify, segments_from_record
        segments = [seg for rec in records for seg in segments_from_record(
            rec.t_s, rec.delta_deg, rec.output(args.output), [t.window_s for t in trials
                                                               if t.source.startswith(rec.source)])]
        legacy = identify(segments, order=int(options.model[-1]), output=args.output, bias=args.bias,
                          functions=args.functions, family=args.family)
        return wrap_legacy(legacy, trials, options), trials
    return identify_steering(trials, options), trials


def cmd_identify(args: argparse.Namespace) -> int:
    if args.batch:
        return cmd_identify_batch(args)
    for option in ("scheduler", "workers", "csv"):
        if getattr(args, option) is not None:
            _fail(args, InputError(f"--{option} is for --batch"))
    first = Path(args.source[0])
    plot_path = None if args.plot is None else check_output_file(  # before the work
        args.plot or first.with_name(f"{first.stem}-{args.model or 'model'}-psi.png"), "--plot")
    _check_inputs(args)
    try:
        result, trials = identify_result(args)
    except ValueError as exc:  # IdentificationError, SourceError, InputError: the input's fault
        _fail(args, exc)
    out = result.to_json_dict()
    try:
        add_validation(args, out)
    except ValueError as exc:  # a validation record the model cannot be compared on
        _fail(args, exc)
    # --validate (identval) fills out["validation"]; the verdict then judges the fit on those records
    if out["validation"]:
        from hil.ident.pipeline import validated_verdict
        validated_verdict(result, trials, out["validation"], steering_options(args))
        out["verdict"], out["warnings"] = result.verdict, result.warnings
    if args.plot is not None and result.parameters is not None:
        path = plot_path if args.plot else first.with_name(f"{first.stem}-{result.model}-psi.png")
        out["plot"] = str(_plot_steering(result, trials, path))
    print(json.dumps(out) if args.json else format_identification(out) + format_validation(out))
    return 1 if out["verdict"]["status"] == "refused" else 0


def _check_inputs(args: argparse.Namespace) -> None:
    """The first bad option or source identify_result would find before it identifies (--order
    against --model, --window, a source that cannot be opened), in its words, but before the
    identification's modules (scipy) are imported: the one-line errors start at once."""
    try:
        model_option(args)
        parse_windows(args.window)
        for source in args.source:
            try:
                with open(source, "rb"):
                    pass
            except OSError as exc:  # as hil.ident.sources.read_record words it
                raise InputError(f"{Path(source)}: cannot read ({exc.strerror})") from None
    except InputError as exc:
        _fail(args, exc)


def _plot_steering(result, trials, path: Path) -> Path:
    """--plot: measured heading against the model's free run, window by window."""
    from types import SimpleNamespace

    from hil.ident import diagnostics
    from hil.ident.nomoto import Segment
    from hil.report.ident_plot import write_response_plot

    segments = [Segment(t.t_s, t.delta_deg, t.psi_deg) for t in trials]
    outputs = [diagnostics.free_run(result.model, result.params_at(t.speed_m_s, d), t.t_s, t.delta_deg,
                                    t.psi_deg, t.r_deg_s) for t, d in zip(trials, result.trial_disturbances)]
    p = result.parameters
    view = SimpleNamespace(model=result.model, output="psi", K=p["K"], T=p["T"], T1=p.get("T1"),
                           T2=p.get("T2"), T3=p.get("T3"), fit_percent=result.fit_percent or float("nan"))
    return write_response_plot(view, segments, outputs, path)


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
    if args.csv:
        check_output_file(args.csv, "--csv")  # before the work
    try:
        windows = parse_windows(args.window)
    except InputError as exc:
        _fail(args, exc)
    if args.model in ("norrbin", "auto"):
        _fail(args, InputError(f"--model {args.model} is not available with --batch (nomoto1|nomoto2)"))
    order = int(args.model[-1]) if args.model else (args.order or 1)
    options = IdentOptions(order=order, output=args.output, heading=args.heading,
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


def format_identification(out: dict) -> str:
    """The text of `hil identify`: parameters with intervals, speed-scaled ones, residuals, verdict."""
    def interval(name: str) -> str:
        ci = out["ci95"].get(name)
        return f" [{ci[0]:.5g}, {ci[1]:.5g}]" if ci else ""

    windows = out.get("windows") or []
    span = out.get("window") or [math.nan, math.nan]
    lines = [f"{out['model']} from psi over [{span[0]:g}, {span[1]:g}] s ({len(windows)} window"
             f"{'s' if len(windows) != 1 else ''}, {out['method']})"]
    for name, value in (out.get("parameters") or {}).items():
        lines.append(f"  {name:10} = {value:.6g}{interval(name)}")
    nd = out.get("nondimensional")
    if nd:
        primes = ", ".join(f"{k} = {v:.4g}" for k, v in nd.items() if k.endswith("_prime"))
        lines.append(f"  non-dimensional (U = {nd['speed_m_s']:.3g} m/s, L = {nd['length_m']:g} m): {primes}")
    res = out.get("residuals") or {}
    if res.get("count"):
        lines.append(f"  residuals ({res['horizon_s']:g} s ahead, {res['count']}): lag-1 autocorrelation "
                     f"{res['lag1_autocorrelation']:.2f}, Ljung-Box p = {res['whiteness_p']:.3g}")
    if out.get("fit_percent") is not None:
        lines.append(f"  fit {out['fit_percent']:.2f} % (free run, worst training window); "
                     "95 % intervals in brackets")
    lines += [f"  warning: {w}" for w in out.get("warnings", [])]
    if out.get("selection_reason"):
        lines.append(f"  {out['selection_reason']}")
    lines.append(f"verdict: {out['verdict']['status']} ({out['verdict']['reason']})")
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
    """Sail the trial in lockstep (hil.run.lockstep) and return (RunResult, trial report dict)."""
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
    mission_file(args.mission)  # a missing file before the imports
    from hil.config.mission import bundled_mission_path, load_mission
    from hil.report.trial_plot import trial_plot_path, write_trial_plot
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
    log_path = (check_output_file(args.log, "--log") if args.log else
                default_log_path(name, check_output_dir(args.logs_dir, "--logs-dir")))
    check_output_file(trial_plot_path(log_path), "plot")
    result, report = run_trial(mission, settings, log_path)
    report.update(finished=result.finished, sim_seconds=result.run_seconds,
                  wall_seconds=result.wall_seconds, steady_rudder_deg=steady_rudder_deg,
                  weather_warning=warning)
    report["plot"] = str(write_trial_plot(result.log_path, report))
    if args.json:
        print(json.dumps(report))
    else:
        print(format_trial_report(report))
        print(f"\nsimulated {result.run_seconds:.0f} s in {result.wall_seconds:.1f} s wall"
              + ("" if result.finished else " (the trial did not finish)") + f"; plot: {report['plot']}")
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
    for name, value, range_ in (("K", K, NOMOTO_K_RANGE), ("T", T, NOMOTO_T_RANGE)):
        if range_.problem(value):  # --from-json's values, as the options' own
            raise InputError(f"{name} {range_.problem(value)}")
    tuned = tuned_gains(K, T, args.bandwidth, args.damping)
    tuned["snippet"] = mission_snippet(tuned)
    return tuned


# -- registration ------------------------------------------------------------------------------
def register(commands) -> None:
    """Add identify, trial and tune to hil's subcommands (hil.cli.main.build_parser)."""
    _register_identify(commands)
    _register_trial(commands)
    _register_tune(commands)


def _register_trial(commands) -> None:
    trial = commands.add_parser("trial", help="sail a standard manoeuvre in the simulator and report it")
    trial.add_argument("kind", choices=("zigzag", "step", "turn"))
    trial.add_argument("mission", nargs="?",
                       help=f"mission TOML (default: the bundled {DEFAULT_TRIAL_MISSION})")
    trial.add_argument("--amplitude", type=field_value(*TRIAL_FIELD, "amplitude_deg"), metavar="DEG",
                       help="rudder amplitude (deg, (0, 35])")
    trial.add_argument("--speed", type=field_value(*TRIAL_FIELD, "approach_speed_m_s"), metavar="M_S",
                       help="approach speed (m/s, (0, 2])")
    trial.add_argument("--duration", type=field_value(*TRIAL_FIELD, "duration_s"), metavar="S",
                       help="length after execute (s)")
    trial.add_argument("--reversals", type=field_value(*TRIAL_FIELD, "reversals", whole=True), metavar="N",
                       help="zig-zag: end after N reversals")
    trial.add_argument("--port", action="store_true", help="first rudder to port (default starboard)")
    trial.add_argument("--json", action="store_true", help="print the trial report as one JSON object")
    trial.add_argument("--log", help="log path (default: logs/<mission>-<kind><amplitude>-<UTC>.mcap)")
    trial.add_argument("--logs-dir", default="logs", help="directory for logs (default: logs)")
    trial.set_defaults(func=cmd_trial, command_parser=trial)


def _register_tune(commands) -> None:
    tune = commands.add_parser("tune", help="PD heading gains from a Nomoto model (eq. 41-43)")
    tune.add_argument("--K", type=within(NOMOTO_K_RANGE), help="Nomoto gain K (1/s; its sign is ignored)")
    tune.add_argument("--T", type=within(NOMOTO_T_RANGE), help="Nomoto time constant T (s)")
    tune.add_argument("--from-json", metavar="FILE", help="K and T from `hil identify --json` output")
    tune.add_argument("--bandwidth", type=within(BANDWIDTH_RANGE), default=PAPER_BANDWIDTH_RAD_S, metavar="W",
                      help=f"closed-loop bandwidth omega_b (rad/s, default {PAPER_BANDWIDTH_RAD_S})")
    tune.add_argument("--damping", type=within(DAMPING_RANGE), default=PAPER_DAMPING, metavar="Z",
                      help=f"damping ratio zeta (default {PAPER_DAMPING})")
    tune.add_argument("--json", action="store_true", help="print one JSON object")
    tune.set_defaults(func=cmd_tune, command_parser=tune)


def _register_identify(commands) -> None:
    """The identify command and its options."""
    ident = commands.add_parser("identify", help="identify a Nomoto steering model from a log or CSV")
    ident.add_argument("source", nargs="+",
                       help="a gateway MCAP log or a CSV (t, delta_deg, r_deg_s/psi_deg[, u_m_s]); "
                            "several pool into one model (or, with --batch, a row each)")
    ident.add_argument("--model", choices=("nomoto1", "nomoto2", "norrbin", "auto"),
                       help="steering structure (default nomoto1; auto: ranked by validation fit)")
    ident.add_argument("--order", type=int, choices=(1, 2),
                       help="Nomoto order: an alias of --model nomoto1|nomoto2")
    ident.add_argument("--disturbance", choices=("none", "constant", "slow"),
                       help="rudder-equivalent yaw disturbance estimated with the parameters (default "
                            "slow: piecewise linear with knots --disturbance-s apart, per window)")
    ident.add_argument("--disturbance-s", type=positive, default=900.0, metavar="S",
                       help="knot spacing of the slow disturbance (s, default 900)")
    ident.add_argument("--heading-term", choices=("auto", "on", "off"), default="auto",
                       help="a heading-proportional part of the disturbance, the wind's moment through "
                            "a zig-zag (default auto: where a steady disturbance > 1 deg is found)")
    ident.add_argument("--refine", action="store_true",
                       help="refine by output error (prediction error), seeded by the modulating functions")
    ident.add_argument("--length-m", type=positive, default=13.78, metavar="L",
                       help="ship length for K' = K L/U, T' = T U/L (m, default the Blue Lady's 13.78)")
    ident.add_argument("--speed-m-s", type=positive, metavar="U",
                       help="speed for records that log none (CSV without u_m_s)")
    ident.add_argument("--rudder-positive", choices=("port", "starboard"), default="port",
                       help="the side positive rudder turns the bow to (default port, the project's)")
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
    ident.add_argument("--bias", action="store_true",
                       help="estimate a constant rudder bias delta0 (deg): --disturbance constant")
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
