"""``hil preflight DEVICES [MISSION]``: the checks before a trial (hil.run.preflight), one table.

Exit status: 0 when nothing blocks (warnings allowed), :data:`EXIT_PREFLIGHT_BLOCKED` (4) when a
check is a blocker, 2 for a bad devices or mission file. ``hil run`` runs the same checks before it
starts and refuses to start on a blocker, with the same status, unless given ``--no-preflight``.
"""
from __future__ import annotations

import argparse
import json
import sys
from dataclasses import asdict
from pathlib import Path
from typing import Any

EXIT_PREFLIGHT_BLOCKED = 4
"""``hil preflight`` and ``hil run``: a preflight check is a blocker (nothing sailed)."""
LISTEN_S = 3.0
"""hil.run.preflight.LISTEN_S, the default --listen: not imported, so that the parser imports no
mission, driver or filter (tests/test_cli_startup.py checks that the two agree)."""


def register(commands: argparse._SubParsersAction) -> None:
    """Add ``preflight`` to the `hil` command's subparsers."""
    from hil.cli.common import positive_seconds

    parser = commands.add_parser("preflight", help="check the devices before a trial")
    parser.add_argument("devices", help="devices TOML of the boat")
    parser.add_argument("mission", nargs="?", help="mission TOML (default: the bundled silm-3leg)")
    parser.add_argument("--duration", type=positive_seconds,
                        help="planned run length for the disk check (default: the mission's max)")
    parser.add_argument("--logs-dir", default="logs", help="where the log will go (default: logs)")
    parser.add_argument("--listen", type=positive_seconds, default=LISTEN_S,
                        help=f"seconds to listen to the devices (default {LISTEN_S:g})")
    parser.add_argument("--json", action="store_true", help="print the checks as one JSON object")
    parser.set_defaults(func=cmd_preflight, parser=parser)


def cmd_preflight(args: argparse.Namespace) -> int:
    from hil.config.devices import load_devices
    from hil.config.mission import load_mission

    mission = load_mission(args.mission)
    devices = load_devices(args.devices)
    return run_preflight(mission, devices, Path(args.logs_dir), args.duration, args.listen,
                         as_json=args.json)


def run_preflight(mission: Any, devices: Any, log_dir: Path, duration_s: float | None,
                  listen_s: float, *, as_json: bool = False, out: Any = None) -> int:
    """Listen, judge, print the table (or JSON) on out (stdout); the exit status."""
    from hil.run.preflight import blockers, format_checks, preflight

    out = out or sys.stdout
    checks = preflight(mission, devices, log_dir, duration_s, listen_s)
    blocking = blockers(checks)
    if as_json:
        print(json.dumps({"checks": [asdict(check) for check in checks],
                          "blockers": len(blocking)}), file=out, flush=True)
    else:
        print(format_checks(checks), file=out, flush=True)
    return EXIT_PREFLIGHT_BLOCKED if blocking else 0
