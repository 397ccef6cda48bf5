"""The ``mission`` subcommands of `hil`: ``mission import`` (a route planned in QGroundControl,
Mission Planner or a GPX tool → a mission TOML), ``mission export`` (a mission's route → .plan,
.waypoints or GPX, to be shown in those tools) and ``mission check`` (what of a route cannot be
sailed as written, hil.config.mission.route_problems). The rules: hil/config/exchange and docs/mission.md."""
from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

from hil.cli.common import UsageError, input_file, mission_file, positive


def cmd_import(args: argparse.Namespace) -> int:
    input_file(args.file)  # a missing file before the imports (pymavlink)
    from hil.config.exchange.formats import read_route
    from hil.config.exchange.georoute import ImportDefaults, mission_toml, warnings_of

    defaults = ImportDefaults(acceptance_radius_m=args.acceptance_radius, speed_m_s=args.speed,
                              track_tolerance_m=args.track_tolerance)
    route = read_route(args.file, defaults)
    name = args.name or _slug(route.name) or _slug(Path(args.file).stem) or "imported"
    text = mission_toml(route, name, args.file, defaults)
    for line in warnings_of(route):
        print(f"hil: warning: {args.file}: {' '.join(line.split())}", file=sys.stderr)
    _write(args.output, text)
    if args.output:
        print(f"{args.output}: {len(route.waypoints)} waypoints, {len(route.waypoints) - 1} legs "
              f"from {args.file}", file=sys.stderr)
    return 0


def cmd_export(args: argparse.Namespace) -> int:
    mission_file(args.mission)  # a missing file before the imports (pymavlink)
    from hil.config.exchange.formats import FORMATS
    from hil.config.exchange.georoute import route_of_mission
    from hil.config.mission import load_mission

    mission = load_mission(args.mission)
    text = FORMATS[args.format].write(route_of_mission(mission),
                                      (mission.origin_lat_deg, mission.origin_lon_deg))
    _write(args.output, text)
    return 0


EXIT_PROBLEMS = 1
"""`hil mission check`: the mission reads, but a leg of it cannot be sailed (an error line)."""


def cmd_check(args: argparse.Namespace) -> int:
    import json

    from hil.config.mission import load_mission, route_problems

    mission = load_mission(args.mission)  # a file that does not read: ConfigError, exit 2
    problems = route_problems(mission)
    errors = sum(1 for p in problems if p.level == "error")
    route = mission.route
    if args.json:
        print(json.dumps({"mission": mission.name, "path": mission.source_path,
                          "legs": route.legs_total, "errors": errors,
                          "problems": [{"level": p.level, "text": p.text} for p in problems]}))
    else:
        length_m = sum(route.leg_length_m(leg) for leg in range(route.legs_total))
        for problem in problems:
            print(f"{problem.level}: {problem.text}")
        verdict = ("ok" if not problems else f"{errors} error{'s' * (errors != 1)}, "
                   f"{len(problems) - errors} warning{'s' * (len(problems) - errors != 1)}")
        print(f"{mission.source_path}: mission {mission.name}, {route.legs_total} legs, "
              f"{length_m:.0f} m, controller {mission.controller}: {verdict}")
    return EXIT_PROBLEMS if errors else 0


def _slug(text: str) -> str:
    """A name fit for log file names: letters, digits, '_', '.', '-'."""
    return re.sub(r"[^A-Za-z0-9_.-]+", "-", text).strip("-")


def _write(output: str | None, text: str) -> None:
    if output is None:
        sys.stdout.write(text)
        return
    try:
        Path(output).write_text(text, encoding="utf-8")
    except OSError as exc:
        raise UsageError(f"{output}: cannot be written ({exc.strerror or exc})") from None


def register(commands: argparse._SubParsersAction) -> None:
    """Add ``mission import`` and ``mission export`` to the `hil` command's subparsers."""
    from hil.cli.common import Parser
    from hil.config.exchange.georoute import (
        DEFAULT_ACCEPTANCE_RADIUS_M,
        DEFAULT_SPEED_M_S,
        DEFAULT_TRACK_TOLERANCE_M,
    )

    mission = commands.add_parser("mission", help="routes to and from QGroundControl, Mission Planner, GPX")
    actions = mission.add_subparsers(dest="mission_command", required=True, parser_class=Parser)

    imp = actions.add_parser("import", help="a .plan, QGC WPL 110 .waypoints or GPX route/track → "
                                            "mission TOML")
    imp.add_argument("file", help="FILE.plan, FILE.waypoints or FILE.gpx (else told by its content)")
    imp.add_argument("--output", "-o", help="mission TOML to write (default: standard output)")
    imp.add_argument("--name", help="the mission's name (default: the file's stem)")
    imp.add_argument("--acceptance-radius", type=positive, default=DEFAULT_ACCEPTANCE_RADIUS_M,
                     metavar="M", help="radius of waypoints the file gives none "
                                       f"(default {DEFAULT_ACCEPTANCE_RADIUS_M:g} m)")
    imp.add_argument("--speed", type=positive, default=DEFAULT_SPEED_M_S, metavar="M_S",
                     help=f"speed of legs before any speed item (default {DEFAULT_SPEED_M_S:g} m/s)")
    imp.add_argument("--track-tolerance", type=positive, default=DEFAULT_TRACK_TOLERANCE_M, metavar="M",
                     help="GPX track simplification tolerance "
                          f"(default {DEFAULT_TRACK_TOLERANCE_M:g} m)")
    imp.set_defaults(func=cmd_import)

    exp = actions.add_parser("export", help="a mission's route → .plan, .waypoints or GPX")
    exp.add_argument("mission", help="mission TOML")
    exp.add_argument("--format", required=True, choices=("plan", "waypoints", "gpx"))
    exp.add_argument("--output", "-o", help="file to write (default: standard output)")
    exp.set_defaults(func=cmd_export)

    check = actions.add_parser("check", help="validate a mission without sailing it: legs at speed "
                                             "0 or shorter than their circles (errors, exit 1), "
                                             "turns the hull cannot make inside a circle (warnings)")
    check.add_argument("mission", help="mission TOML (or a bundled mission's name)")
    check.add_argument("--json", action="store_true", help="print one JSON object")
    check.set_defaults(func=cmd_check)
