"""The ``autopilot`` axis of `hil batch` (issue 23 part 4): one ArduPilot SITL per case, on an
instance of its own, beside plain lockstep cases in one table.

Without ``ARDUPILOT_SITL`` the sweep's checks run (a firmware case refused in one line before
anything sails); with it, a small sweep on two workers whose firmware cases run side by side.
"""
from __future__ import annotations

import json
import os
import re
from pathlib import Path

import pytest

from hil.batch.sweep import load_sweep
from hil.cli.main import main
from hil.config.strict_toml import ConfigError
from hil.log.mcaplog import read_messages
from sim.sitl.firmware import ENVIRONMENT_VARIABLE

SITL = os.environ.get(ENVIRONMENT_VARIABLE)
needs_firmware = pytest.mark.skipif(not (SITL and Path(SITL).is_file()),
                                    reason=f"no ArduPilot SITL binary (${ENVIRONMENT_VARIABLE} not set)")


def sweep_file(path: Path, axes: str, duration_s: float = 30.0) -> Path:
    path.write_text(f'mission = "silm-3leg"\nduration_s = {duration_s}\n[axes]\n{axes}\n', encoding="utf-8")
    return path


@pytest.fixture
def fake_firmware(tmp_path, monkeypatch) -> Path:
    """An executable where ARDUPILOT_SITL points (the sweep's check needs no real binary)."""
    binary = tmp_path / "ardurover"
    binary.write_text("#!/bin/sh\nexit 1\n")
    binary.chmod(0o755)
    monkeypatch.setenv(ENVIRONMENT_VARIABLE, str(binary))
    return binary


def test_the_firmwares_own_navigation_sails_on_the_firmware_and_the_others_on_the_stand_in(
        tmp_path, fake_firmware):
    sweep = load_sweep(sweep_file(tmp_path / "s.toml", 'controller = ["lqg", "ardupilot-auto"]'))
    assert [(c.axes["controller"], c.autopilot) for c in sweep.cases] == [
        ("lqg", "standin"), ("ardupilot-auto", "ardupilot")]


def test_the_autopilot_axis_puts_lqg_on_both_boards_and_is_no_mission_field(tmp_path, fake_firmware):
    sweep = load_sweep(sweep_file(tmp_path / "s.toml", 'autopilot = ["standin", "ardupilot"]'))
    assert [c.autopilot for c in sweep.cases] == ["standin", "ardupilot"]
    assert "autopilot" not in sweep.cases[1].mission_text.split("\n", 1)[1]   # only in the header


@pytest.mark.parametrize("axes, reason", [
    ('autopilot = ["px4"]', "must be one of standin, ardupilot"),
    ('controller = ["ardupilot-auto"]\nautopilot = ["standin"]', "needs autopilot \"ardupilot\""),
])
def test_a_bad_autopilot_is_refused_naming_the_axis(tmp_path, fake_firmware, axes, reason):
    with pytest.raises(ConfigError, match=re.escape(reason)) as refused:
        load_sweep(sweep_file(tmp_path / "s.toml", axes))
    assert "autopilot" in str(refused.value) and "\n" not in str(refused.value)


def test_without_the_variable_a_firmware_case_is_one_line_and_exit_2(tmp_path, monkeypatch, capsys):
    monkeypatch.delenv(ENVIRONMENT_VARIABLE, raising=False)
    path = sweep_file(tmp_path / "s.toml", 'controller = ["lqg", "ardupilot-auto"]')
    assert main(["batch", str(path), "--workers", "1", "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert ENVIRONMENT_VARIABLE in err and err.count("\n") == 1
    assert not (tmp_path / "out").exists()


def instance_of(log: str) -> int:
    """The SITL instance a case's firmware ran as (its sitl.released event)."""
    for _topic, _t, message in read_messages(log, ["/events"]):
        if message["name"] == "sitl.released":
            return int(re.search(r"SITL instance (\d+)", message["message"]).group(1))
    raise AssertionError(f"{log}: no sitl.released event")


@needs_firmware
def test_firmware_cases_in_parallel_workers_each_have_their_own_instance(tmp_path):
    path = sweep_file(tmp_path / "s.toml", 'autopilot = ["standin", "ardupilot"]\nseed = [1, 2]')
    out = tmp_path / "out"
    assert main(["batch", str(path), "--workers", "2", "--out", str(out), "--logs-dir",
                 str(tmp_path / "logs"), "--json"]) == 0
    cases = json.loads((out / "results.json").read_text())["cases"]
    assert all(case["error"] is None for case in cases), [case["error"] for case in cases]
    by_axes = {(case["axes"]["autopilot"], case["axes"]["seed"]): case for case in cases}
    for seed in (1, 2):
        firmware, standin = by_axes[("ardupilot", seed)], by_axes[("standin", seed)]
        assert firmware["sim_seconds"] == pytest.approx(30.0)
        assert firmware["indices"]["psi_E"] == pytest.approx(standin["indices"]["psi_E"], rel=0.10)
    instances = {instance_of(by_axes[("ardupilot", seed)]["log"]) for seed in (1, 2)}
    assert len(instances) == 2 and 0 not in instances     # the host's network: instances from 1
