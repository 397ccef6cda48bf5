"""`hil` starts at once (issue 24, part 1): the parser, every --help, --version and the one-line
errors import none of the heavy libraries (docs/architecture.md, "What a command module imports"),
and `hil identify` imports none that its default estimate does not use (part 5).

Each case runs `hil` in a fresh interpreter and lists the heavy modules it imported; a top-level
``import scipy`` (or of any module that imports it) in a CLI module fails every case here.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

HEAVY = ("scipy", "filterpy", "dask", "distributed", "matplotlib", "sympy", "pymavlink", "mcap",
         "foxglove", "pandas")
# `hil ARGS` in-process, then which of the watched modules (or their submodules) it imported, on stderr
WRAPPER = """
import json, os, sys
{preamble}
from hil.cli.main import main
try:
    status = main(sys.argv[1:])
except SystemExit as exc:
    status = exc.code
watched = json.loads(os.environ["HIL_WATCHED_MODULES"])
seen = [w for w in watched if any(m == w or m.startswith(w + ".") for m in sys.modules)]
print("IMPORTED " + json.dumps(sorted(seen)), file=sys.stderr)
sys.exit(status)
"""


def run_hil(*args: str, preamble: str = "", watched=HEAVY, cwd=None) -> tuple[int, list[str], str]:
    """(exit status, the watched modules imported, stderr without that list) of `hil ARGS`."""
    done = subprocess.run([sys.executable, "-c", WRAPPER.format(preamble=preamble), *args],
                          capture_output=True, text=True, timeout=300, cwd=cwd,
                          env={**os.environ, "HIL_WATCHED_MODULES": json.dumps(watched)})
    lines = done.stderr.splitlines()
    listed = [line for line in lines if line.startswith("IMPORTED ")]
    assert listed, done.stderr
    rest = "\n".join(line for line in lines if not line.startswith("IMPORTED "))
    return done.returncode, json.loads(listed[-1].removeprefix("IMPORTED ")), rest


HELP = [("--help",), ("--version",), ("sim", "--help"), ("report", "--help"), ("run", "--help"),
        ("devices", "--help"), ("preflight", "--help"), ("replay", "--help"), ("log", "info", "--help"),
        ("log", "events", "--help"), ("log", "recover", "--help"), ("identify", "--help"),
        ("trial", "--help"), ("tune", "--help"), ("mission", "import", "--help"),
        ("mission", "export", "--help"), ("mission", "check", "--help"), ("batch", "--help"),
        ("nmea", "check", "--help")]


@pytest.mark.parametrize("args", HELP, ids=" ".join)
def test_help_and_version_import_nothing_heavy(args):
    status, heavy, _ = run_hil(*args)
    assert status == 0
    assert heavy == []


ONE_LINE_ERRORS = [
    ("sim", "--bogus"), ("sim", "nowhere.toml"), ("report", "nowhere.mcap"),
    ("trial", "zigzag", "nowhere.toml"), ("trial", "zigzag", "--amplitude", "99"),
    ("identify", "nowhere.mcap"), ("identify", "nowhere.mcap", "--window", "1"),
    ("tune", "--K", "99", "--T", "1"), ("replay", "nowhere.mcap"),
    ("log", "info", "nowhere.mcap"), ("log", "events", "nowhere.mcap", "--level", "loud"),
    ("log", "recover", "nowhere.mcap"), ("mission", "import", "nowhere.plan"),
    ("mission", "export", "nowhere.toml", "--format", "gpx"), ("mission", "check", "nowhere.toml"),
    ("batch", "nowhere.toml"), ("nmea", "check", "nowhere.nmea"), ("preflight", "nowhere.toml"),
    ("run", "nowhere.toml", "--sim"), ("devices", "nowhere.toml"), ("devices", "--only", "radar"),
    ("run", "--devices", "nowhere.toml")]


@pytest.mark.parametrize("args", ONE_LINE_ERRORS, ids=" ".join)
def test_one_line_errors_import_nothing_heavy(args, tmp_path):
    status, heavy, stderr = run_hil(*args, cwd=tmp_path)
    assert status == 2
    assert stderr.startswith("hil: error: ") and len(stderr.splitlines()) == 1, stderr
    assert heavy == []


def test_a_missing_file_is_the_readers_own_line(tmp_path):
    # said before the command's imports now (hil.cli.common.input_file), in the readers' words
    assert run_hil("sim", "nowhere.toml", cwd=tmp_path)[2] == "hil: error: nowhere.toml: no such file"
    assert run_hil("log", "info", "x.mcap", cwd=tmp_path)[2] == "hil: error: x.mcap: no such file"
    assert run_hil("identify", "x.mcap", cwd=tmp_path)[2] == \
        "hil: error: hil identify: x.mcap: cannot read (No such file or directory)"


def test_the_check_sees_a_heavy_import():
    # what a top-level `import scipy` in a CLI module would do to every case above
    assert run_hil("--help", preamble="import scipy.linalg")[1] == ["scipy"]


def test_identify_imports_only_what_its_estimate_uses(tmp_path):
    """The default estimate (compact bumps, t quantiles) needs neither sympy nor scipy.stats, nor
    scipy.signal and scipy.optimize (which import it), nor matplotlib: half of the old wall time."""
    t = np.arange(0.0, 600.0, 0.1)
    delta = np.where(np.sin(2 * np.pi * (t - 30.0) / 180.0) >= 0.0, 10.0, -10.0) * (t >= 30.0)
    r = np.zeros_like(t)
    for k in range(1, t.size):  # T r' + r = K delta, K = -0.015 1/s, T = 23 s
        r[k] = r[k - 1] + 0.1 * (-0.015 * delta[k - 1] - r[k - 1]) / 23.0
    psi = np.cumsum(r) * 0.1 + np.random.default_rng(5).normal(0.0, 0.05, t.size)
    csv = tmp_path / "zigzag.csv"
    rows = "".join(f"{a:.1f},{b:g},{c:.6f}\n" for a, b, c in zip(t, delta, psi))
    csv.write_text("t,delta_deg,psi_deg\n" + rows)
    watched = ("sympy", "scipy.stats", "scipy.signal", "scipy.optimize", "matplotlib", "sim.nomoto")
    status, imported, stderr = run_hil("identify", str(csv), "--window", "auto", "--json", "--speed-m-s",
                                       "0.5", watched=watched, cwd=tmp_path)
    assert status in (0, 1), stderr  # an estimate, trusted or refused
    assert imported == []


def test_the_constants_the_parser_shows_are_their_modules_own():
    """The few values the options show, written in the CLI so that its modules stay light."""
    from hil.batch.engine import SCHEDULER_TIMEOUT_S
    from hil.cli import batch, preflight, replay, run
    from hil.config.devices import DEVICE_NAMES
    from hil.log.events import LEVELS
    from hil.run.preflight import LISTEN_S

    assert run.DEVICE_NAMES == DEVICE_NAMES
    assert preflight.LISTEN_S == LISTEN_S
    assert replay.EVENT_LEVELS == tuple(LEVELS)
    assert batch.SCHEDULER_TIMEOUT_S == SCHEDULER_TIMEOUT_S
