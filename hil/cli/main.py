"""The `hil` command line: the parser root and the exit-status policy. Each subcommand returns an exit
status; a bad file or option prints one line naming what and where and exits with status 2, never a
traceback. The commands themselves live one group per module beside this one."""
from __future__ import annotations

import importlib
import os
import signal
import sys
import warnings

from hil.cli.common import EXIT_USAGE, Parser, UsageError, VersionAction
from hil.config.strict_toml import ConfigError

GROUPS = ("sim", "run", "preflight", "replay", "ident", "mission", "batch", "nmea")
"""The command groups, in the order `hil --help` lists them: hil/cli/<group>.py, each with register()."""


def build_parser() -> Parser:
    parser = Parser(prog="hil", description="Blue Lady hardware-in-the-loop gateway")
    parser.add_argument("--version", action=VersionAction)
    commands = parser.add_subparsers(dest="command", required=True, parser_class=Parser)
    for group in GROUPS:
        importlib.import_module(f"hil.cli.{group}").register(commands)
    return parser


def input_errors() -> tuple[type[Exception], ...]:
    """The exceptions that are the input's fault: one line and exit status 2. LogError is looked
    up only if its module was imported (hil.log.mcaplog brings mcap; a command that never imported
    it cannot have raised it), so that the parser and `hil --help` import nothing heavy."""
    mcaplog = sys.modules.get("hil.log.mcaplog")
    return (UsageError, ConfigError) + ((mcaplog.LogError,) if mcaplog is not None else ())


EXIT_BROKEN_PIPE = 128 + signal.SIGPIPE
"""What a shell reports for a command whose reader went away (`hil log info LOG | head`)."""


def _one_line_warning(message, category, filename, lineno, file=None, line=None) -> None:
    """A library's warning as one line on stderr, without the source line Python adds."""
    text = " ".join(str(message).split())
    try:
        print(f"hil: warning: {text} ({category.__name__})", file=sys.stderr if file is None else file)
    except (OSError, ValueError):
        pass


def main(argv: list[str] | None = None) -> int:
    warnings.showwarning = _one_line_warning
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        return args.func(args)
    except input_errors() as exc:
        print(f"hil: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("hil: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # the reader of our output is gone: nothing more to say to it, and nothing to say about
        # it either; stdout goes to /dev/null so the interpreter's final flush cannot fail again
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_BROKEN_PIPE


if __name__ == "__main__":
    sys.exit(main())
