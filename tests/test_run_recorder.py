"""The report from memory (hil.report.run_recorder) is the report read from the log (issue 24 part 2):
real lockstep runs, their real MCAP files read back (load_run, on the mcap library), compared bit
for bit: every column of every topic, the events and their levels, the summary and Table 7."""
from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
from mcap.reader import make_reader

from hil.batch.results import alarms_raised
from hil.config.mission import bundled_mission_path, load_mission
from hil.log.logprocess import LogProcess
from hil.log.mcaplog import LogError, McapLog
from hil.report import run_recorder
from hil.report.run_recorder import RunRecorder
from hil.report.run_report import format_report, load_run, summarize
from hil.run.lockstep import run_lockstep


def assert_same_run(memory, disk) -> None:
    assert memory.path == disk.path and memory.metadata == disk.metadata
    assert memory.signals.keys() == disk.signals.keys()
    for topic, columns in disk.signals.items():
        assert memory.signals[topic].keys() == columns.keys(), topic
        for name, values in columns.items():
            kept = memory.signals[topic][name]
            assert kept.dtype == values.dtype and kept.shape == values.shape, (topic, name)
            assert np.array_equal(kept, values, equal_nan=True), (topic, name)
    assert memory.events == disk.events
    assert memory.event_levels == disk.event_levels


def sail(mission, log_path, writer, duration_s):
    recorder = RunRecorder()
    run_lockstep(mission, log_path, duration_s=duration_s, log_writer=recorder.writer(writer))
    return recorder.run_data(route=mission.route), load_run(log_path)


def outage_mission():
    """The bundled route with a DGPS outage long enough to raise and clear alarms."""
    mission = load_mission()
    sim = mission.sim
    return dataclasses.replace(mission, sim=dataclasses.replace(
        sim, dgps=dataclasses.replace(sim.dgps, outages=((40.0, 55.0),))))


@pytest.mark.parametrize("writer", [LogProcess, McapLog], ids=["child writer", "in-process writer"])
def test_the_report_from_memory_is_the_report_read_back_from_the_log(tmp_path, writer):
    memory, disk = sail(outage_mission(), tmp_path / "run.mcap", writer, 150.0)
    assert_same_run(memory, disk)
    summary = summarize(memory)
    assert summary == summarize(disk) and summary["indices"] is not None
    assert json.dumps(summary) == json.dumps(summarize(disk))  # every digit of --json
    assert format_report(summary) == format_report(summarize(disk))
    assert alarms_raised(memory) == alarms_raised(disk) > 0  # the outage raised alarms
    # and the file is what the mcap library reads: as many /control messages as kept
    with open(tmp_path / "run.mcap", "rb") as stream:
        controls = sum(1 for _ in make_reader(stream).iter_messages(topics=["/control"]))
    assert controls == memory.signals["/control"]["t_s"].size > 1000


def test_rows_folded_into_arrays_as_the_run_goes_give_the_same_numbers(tmp_path, monkeypatch):
    monkeypatch.setattr(run_recorder, "BLOCK_ROWS", 97)  # many blocks, the last one partial
    memory, disk = sail(load_mission(), tmp_path / "run.mcap", McapLog, 60.0)
    assert_same_run(memory, disk)
    assert summarize(memory) == summarize(disk)


def test_a_run_that_never_had_a_fix_says_why_from_memory_as_from_the_log(tmp_path):
    path = tmp_path / "nofix.toml"
    path.write_text(bundled_mission_path().read_text() + "\n[sim.dgps]\nquality = 8\n")
    memory, disk = sail(load_mission(path), tmp_path / "run.mcap", McapLog, 70.0)
    assert_same_run(memory, disk)
    summary = summarize(memory)
    assert summary["indices"] is None and "no usable DGPS fix" in summary["missing"]
    assert summary == summarize(disk)


def test_a_recorder_that_saw_no_run_says_so_as_load_run_would():
    with pytest.raises(LogError, match="no /control messages"):
        RunRecorder().run_data()


def test_hil_sim_prints_what_hil_report_reads_from_its_log(tmp_path, capsys):
    from hil.cli.main import main

    log = tmp_path / "run.mcap"
    assert main(["sim", "--duration", "120", "--no-plots", "--json", "--log", str(log)]) == 0
    from_memory = json.loads(capsys.readouterr().out)
    assert main(["report", str(log), "--no-plots", "--json"]) == 0
    from_log = json.loads(capsys.readouterr().out)
    shared = set(from_log) - {"wall_seconds"}
    assert shared <= set(from_memory) and {"indices", "indices_truth", "legs_completed"} <= shared
    assert {k: from_memory[k] for k in shared} == {k: from_log[k] for k in shared}
