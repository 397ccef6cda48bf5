"""The number options of every `hil` command share one family of checks (hil/cli/common.py): a bad
value is one line on stderr naming the option and why, exit status 2, before any work starts."""
from __future__ import annotations

import argparse

import pytest

from hil.cli.common import finite, non_negative, positive, positive_int, positive_seconds
from hil.cli.main import main

# (the command up to the option, the option, the kind of number it takes)
OPTIONS = [
    (["sim"], "--duration", positive_seconds),
    (["sim"], "--pace", positive),
    (["run", "--sim"], "--duration", positive_seconds),
    (["devices"], "--duration", positive_seconds),
    (["batch", "sweep.toml"], "--workers", positive_int),
    (["batch", "sweep.toml"], "--connect-timeout", positive_seconds),
    (["identify", "a.csv"], "--workers", positive_int),
    (["trial", "zigzag"], "--amplitude", positive),
    (["trial", "zigzag"], "--speed", positive),
    (["trial", "zigzag"], "--duration", positive),
    (["tune"], "--K", finite),
    (["tune"], "--T", finite),
    (["tune"], "--bandwidth", positive),
    (["tune"], "--damping", positive),
    (["mission", "import", "a.plan"], "--acceptance-radius", positive),
    (["mission", "import", "a.plan"], "--speed", positive),
    (["mission", "import", "a.plan"], "--track-tolerance", positive),
    (["replay", "a.mcap"], "--speed", positive),
    (["replay", "a.mcap"], "--start", non_negative),
    (["replay", "a.mcap"], "--duration", positive),
    (["replay", "a.mcap"], "--start-delay", non_negative),
]
# values each kind refuses, and the words of the reason
REFUSED = {
    finite: [("x", "must be a number"), ("nan", "finite"), ("-inf", "finite")],
    positive: [("x", "must be a number"), ("0", "must be > 0"), ("-2.5", "must be > 0"), ("inf", "finite")],
    non_negative: [("x", "must be a number"), ("-0.1", "must be >= 0"), ("nan", "finite")],
    positive_seconds: [("soon", "must be a number of seconds"), ("0", "must be > 0 seconds"),
                       ("nan", "finite number of seconds")],
    positive_int: [("1.5", "must be a whole number"), ("0", "must be >= 1")],
}
CASES = [(command, option, value, says) for command, option, kind in OPTIONS
         for value, says in REFUSED[kind]]


@pytest.mark.parametrize("command, option, value, says", CASES,
                         ids=[f"{' '.join(c[:1])} {o} {v}" for c, o, v, _ in CASES])
def test_a_bad_number_is_one_line_naming_the_option_and_exit_2(capsys, command, option, value, says):
    assert main([*command, f"{option}={value}"]) == 2
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert captured.out == "" and len(lines) == 1, captured.err
    assert lines[0].startswith(f"hil: error: hil {command[0]}") and f"argument {option}: " in lines[0]
    assert says in lines[0] and repr(value) in lines[0], lines[0]


@pytest.mark.parametrize("kind, text, value", [
    (finite, "-3.5", -3.5), (finite, "0", 0.0), (positive, "1e-9", 1e-9), (non_negative, "0", 0.0),
    (positive_seconds, "0.25", 0.25), (positive_int, "3", 3),
])
def test_good_numbers_pass_as_their_type(kind, text, value):
    got = kind(text)
    assert got == value and type(got) is type(value)


def test_each_kind_refuses_with_argparses_own_error():
    for kind, refused in REFUSED.items():
        for text, _ in refused:
            with pytest.raises(argparse.ArgumentTypeError):
                kind(text)
