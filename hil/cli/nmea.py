"""The ``nmea`` subcommands of `hil`: ``nmea check`` (what the gateway would make of a raw capture
of a receiver, before it is connected for a trial). The work is in hil/run/nmea_check.py. Exit
status 0 when the capture has a usable fix or heading, 1 when it has neither (EXIT_NOTHING_USABLE),
2 for a file that cannot be read."""
from __future__ import annotations

import argparse
import json
from pathlib import Path

from hil.config.strict_toml import ConfigError

EXIT_NOTHING_USABLE = 1
"""`hil nmea check`: the capture reads, but holds no usable fix and no usable heading (the verdict
"nothing here the gateway can steer on"); a script testing a receiver can stop on it."""


def cmd_check(args: argparse.Namespace) -> int:
    from drivers.nmea import SENTENCE_TYPES
    from hil.config.devices import DEFAULT_ROLES, load_devices
    from hil.run.nmea_check import check_capture, format_check, read_chunks

    if args.devices and not args.port:
        args.parser.error("--devices needs --port (which of its ports the capture comes from)")
    roles = SENTENCE_TYPES
    if args.port:
        roles = (load_devices(args.devices).roles if args.devices else DEFAULT_ROLES)[args.port]
    path = Path(args.capture)
    if path.is_dir():
        raise ConfigError(path, "", "is a directory, not a capture file")
    try:
        report = check_capture(read_chunks(path), roles)
    except FileNotFoundError:
        raise ConfigError(path, "", "no such file") from None
    except OSError as exc:
        raise ConfigError(path, "", f"cannot be read ({exc.strerror or exc})") from None
    print(json.dumps(report) if args.json else format_check(str(path), report, args.port))
    usable = report["samples"]["fix"] > 0 or report["samples"]["heading"] > 0
    return 0 if usable else EXIT_NOTHING_USABLE


def register(commands: argparse._SubParsersAction) -> None:
    """Add ``nmea check`` to the `hil` command's subparsers."""
    nmea = commands.add_parser("nmea", help="check what the gateway makes of a receiver's output")
    sub = nmea.add_subparsers(dest="nmea_command", required=True, parser_class=type(nmea))
    check = sub.add_parser("check", help="read a raw capture (cat /dev/ttyUSB0 > capture.nmea) "
                                         "through the gateway's line reader and decoder")
    check.add_argument("capture", help="a raw capture file: bytes as the receiver sent them")
    check.add_argument("--port", choices=("dgps", "gyro"),
                       help="the port it would be on: only that port's sentence types are used "
                            "(default: every role allowed)")
    check.add_argument("--devices", help="devices file whose port roles ('sentences') apply "
                                         "(with --port)")
    check.add_argument("--json", action="store_true", help="print one JSON object")
    check.set_defaults(func=cmd_check, parser=check)
