"""The command line as a user runs it: real subprocesses, JSON output, one-line errors with status 2."""
from __future__ import annotations

import json
from pathlib import Path

import pytest

from hil.config.mission import bundled_mission_path
from support import hil


def test_sim_json_summary_and_report_agree(tmp_path):
    done = hil("sim", "--duration", "120", "--json", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    summary = json.loads(done.stdout)
    for key in ("log", "controller", "legs_completed", "legs_total", "indices", "sim_seconds",
                "wall_seconds"):
        assert key in summary
    assert set(summary["indices"]) == {"v_E", "r_E", "psi_E", "e_yE", "delta_E", "rudder_travel_deg_min",
                                       "heading_overshoot_deg", "cross_track_settled_m"}
    log = Path(tmp_path, summary["log"])
    assert log.parent.name == "logs" and log.name.startswith("silm-3leg-")
    assert summary["sim_seconds"] == pytest.approx(120.0)
    assert all(Path(tmp_path, p).stat().st_size > 10_000 for p in summary["plots"])
    report = hil("report", str(log), "--json", cwd=tmp_path)
    assert report.returncode == 0, report.stderr
    again = json.loads(report.stdout)
    assert again["indices"] == summary["indices"]
    assert again["legs_completed"] == summary["legs_completed"]
    text = hil("report", str(log), "--no-plots", cwd=tmp_path)
    assert "psi_E" in text.stdout and "estimate" in text.stdout


@pytest.mark.parametrize("args, fragment", [
    (("sim", "--duration", "-5"), "--duration"),
    (("sim", "--controller", "mpc"), "--controller"),
    (("sim", "nowhere.toml"), "nowhere.toml: no such file"),
    (("report", "nowhere.mcap"), "nowhere.mcap: no such file"),
    (("frobnicate",), "invalid choice"),
])
def test_bad_options_and_files_get_one_line_and_status_2(tmp_path, args, fragment):
    done = hil(*args, cwd=tmp_path)
    assert done.returncode == 2
    assert fragment in done.stderr
    assert len(done.stderr.strip().splitlines()) == 1
    assert "Traceback" not in done.stderr


def test_bad_mission_field_named(tmp_path):
    text = bundled_mission_path().read_text().replace('controller = "lqg"', 'controller = 3')
    path = tmp_path / "bad.toml"
    path.write_text(text)
    done = hil("sim", str(path), cwd=tmp_path)
    assert done.returncode == 2
    assert done.stderr.strip() == f"hil: error: {path}: mission.controller: must be a string, got 3"


def test_foreign_and_truncated_logs_refused(tmp_path):
    foreign = tmp_path / "foreign.mcap"
    foreign.write_bytes(b"\x89MCAP0\r\n" + b"garbage" * 100)
    text = tmp_path / "text.mcap"
    text.write_text("hello")
    for path in (foreign, text):
        done = hil("report", str(path), cwd=tmp_path)
        assert done.returncode == 2, done.stderr
        assert str(path) in done.stderr and len(done.stderr.strip().splitlines()) == 1
