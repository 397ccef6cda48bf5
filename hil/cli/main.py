"""The `hil` command line: the parser root and the exit-status policy. Each subcommand returns an exit
status; a bad file or option prints one line naming what and where and exits with status 2, never a
traceback. The commands themselves live one group per module beside this one."""
from __future__ import annotations

import importlib
import sys

from hil.cli.common import EXIT_USAGE, Parser, UsageError
from hil.config.strict_toml import ConfigError
from hil.log.mcaplog import LogError

GROUPS = ("sim", "run", "replay", "ident", "mission", "batch", "nmea")
"""The command groups, in the order `hil --help` lists them: hil/cli/<group>.py, each with register()."""


def build_parser() -> Parser:
    parser = Parser(prog="hil", description="Blue Lady hardware-in-the-loop gateway")
    commands = parser.add_subparsers(dest="command", required=True, parser_class=Parser)
    for group in GROUPS:
        importlib.import_module(f"hil.cli.{group}").register(commands)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        return args.func(args)
    except (UsageError, ConfigError, LogError) as exc:
        print(f"hil: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("hil: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
