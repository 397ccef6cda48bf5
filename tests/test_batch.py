"""hil batch (issue 13): sweep files, cases on a Dask LocalCluster and on a scheduler started here on
loopback, the table checked against single `hil sim` runs of the same cases, a failed case as an
error row, bad sweep files and scheduler addresses as one line and exit status 2."""
from __future__ import annotations

import csv
import json
import os
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from hil.batch.sweep import load_sweep
from hil.cli.main import main
from hil.log.mcaplog import read_metadata
from tests.support import free_port, wait_until

ROOT = Path(__file__).resolve().parents[1]
DURATION_S = 20.0  # the route is sailed from the first fix on: enough for every index
SWEEP = f"""
mission = "silm-3leg"
duration_s = {DURATION_S}
[axes]
controller = ["lqg", "pdpi"]
"sim.seed" = [3, 4]
[[case]]
controller = "lqg"
wind_speed_m_s = 4.0
seed = 5
[[case]]   # DGPS dark the whole run: the route is never sailed, the case fails
controller = "lqg"
"sim.dgps.outages" = [[0.0, 1000.0]]
[[case]]   # the gyro's wire dark for 4 s: the faults injected as `hil sim --faults` does
controller = "lqg"
seed = 3
faults = "gyro-dropout.toml"
"""
FAULTS = '[[fault]]\nkind = "gyro_dropout"\nstart_s = 8.0\nduration_s = 4.0\n'



def write(path: Path, text: str) -> Path:
    path.write_text(text, encoding="utf-8")
    return path


def write_sweep(path: Path) -> Path:
    """SWEEP at path, its fault file beside it."""
    write(path.parent / "gyro-dropout.toml", FAULTS)
    return write(path, SWEEP)


def run_cli(capsys, argv: list[str]) -> tuple[int, str, str]:
    status = main(argv)
    out = capsys.readouterr()
    return status, out.out, out.err


# -- the sweep file ----------------------------------------------------------------------------
def test_sweep_product_then_explicit_cases(tmp_path):
    sweep = load_sweep(write_sweep(tmp_path / "s.toml"))
    assert [c.axes for c in sweep.cases[:4]] == [
        {"controller": "lqg", "sim.seed": 3}, {"controller": "lqg", "sim.seed": 4},
        {"controller": "pdpi", "sim.seed": 3}, {"controller": "pdpi", "sim.seed": 4}]
    assert [c.seed for c in sweep.cases] == [3, 4, 3, 4, 5, 1, 3]
    assert sweep.duration_s == DURATION_S
    # every axis but the seed groups the summary
    assert sweep.group_by == ("controller", "wind_speed_m_s", "sim.dgps.outages", "faults")
    # the fault file is read with the sweep and travels with its case; the others have none
    assert [c.faults is not None for c in sweep.cases] == [False] * 6 + [True]
    assert sweep.cases[6].faults.faults[0].kind == "gyro_dropout"
    assert 'wind_speed_m_s = 4.0' in sweep.cases[4].mission_text  # under [sim.environment]
    assert "[sim.environment]" in sweep.cases[4].mission_text


def test_set_speed_and_indexed_waypoint(tmp_path):
    sweep = load_sweep(write(tmp_path / "s.toml", """
mission = "silm-3leg"
[axes]
set_speed_m_s = [0.6]
"route.waypoint.1.north_m" = [350.0]
"""))
    import tomllib
    table = tomllib.loads(sweep.cases[0].mission_text)
    assert table["route"]["leg_speeds_m_s"] == [0.6, 0.6, 0.6]
    assert table["route"]["waypoint"][1]["north_m"] == 350.0


@pytest.mark.parametrize("body, expected", [
    ('[axes]\n"sim.enviroment.wind_speed_m_s" = [4.0]\n',
     'axes.sim.enviroment.wind_speed_m_s: sim.enviroment is not a mission field'),
    ('[axes]\ncontroller = ["lqg"]\n"sim.seed" = []\n',
     "axes.sim.seed: is empty: the product of the axes has no case"),
    ('', "axes: no cases"),
    ('[axes]\n"sim.seed" = [1, -2]\n', "axes.sim.seed: mission field sim.seed: must be >= 0, got -2"),
    ('[axes]\ncontroller = ["lqg", "mpc"]\n',
     "axes.controller: mission field mission.controller: must be one of lqg, pdpi"),
    ('[axes]\nfaults = ["f.toml"]\n', "axes.faults: no fault file"),
    ('[axes]\nfaults = [3]\n', "axes.faults: must be a fault file's path"),
    ('[axes]\n"mission.controller.x" = [1]\n',
     "axes.mission.controller.x: mission.controller is a value, not a table"),
    ('[[case]]\nseed = 1\n[axes]\nseed = 2\n', "axes.seed: must be an array of values"),
    ('speed = 3\n[axes]\nseed = [2]\n', "speed: unknown field"),
])
def test_bad_sweep_file_is_one_line_exit_2(tmp_path, capsys, body, expected):
    path = write(tmp_path / "bad.toml", 'mission = "silm-3leg"\n' + body)
    status, out, err = run_cli(capsys, ["batch", str(path), "--workers", "1"])
    assert status == 2 and out == ""
    assert err.count("\n") == 1 and err.startswith(f"hil: error: {path}: "), err
    assert expected in err


def test_missing_base_mission_is_one_line(tmp_path, capsys):
    path = write(tmp_path / "bad.toml", 'mission = "no-such-mission"\n[axes]\nseed = [1]\n')
    status, _, err = run_cli(capsys, ["batch", str(path)])
    assert status == 2 and err.count("\n") == 1 and "no bundled mission 'no-such-mission'" in err


@pytest.mark.parametrize("address, expected", [
    ("localhost", "not a scheduler address like tcp://127.0.0.1:8786"),
    ("tcp://127.0.0.1", "not a scheduler address"),
    ("carrier-pigeon://127.0.0.1:8786", "unknown protocol 'carrier-pigeon'"),
    ("tcp://127.0.0.1:0", "needs a host and a port 1..65535"),
])
def test_bad_scheduler_address_is_one_line_exit_2(tmp_path, capsys, address, expected):
    path = write_sweep(tmp_path / "s.toml")
    status, _, err = run_cli(capsys, ["batch", str(path), "--scheduler", address])
    assert status == 2 and err.count("\n") == 1 and expected in err, err


def test_no_scheduler_there_is_one_line_exit_2(tmp_path, capsys):
    path = write_sweep(tmp_path / "s.toml")
    address = f"tcp://127.0.0.1:{free_port(socket.SOCK_STREAM)}"
    status, _, err = run_cli(capsys, ["batch", str(path), "--scheduler", address,
                                      "--connect-timeout", "2"])
    assert status == 2 and err.count("\n") == 1
    assert f"--scheduler {address}: no Dask scheduler answers there" in err


# -- sailing the sweep ---------------------------------------------------------------------------
@pytest.fixture(scope="module")
def local_batch(tmp_path_factory) -> dict:
    """The sweep on a LocalCluster of 2 worker processes, logs kept: the JSON of `hil batch --json`."""
    out = tmp_path_factory.mktemp("batch")
    sweep = write_sweep(out / "sweep.toml")
    status = main(["batch", str(sweep), "--workers", "2", "--out", str(out / "results"), "--json"])
    assert status == 0
    return json.loads((out / "results" / "results.json").read_text())


def test_local_cluster_table_matches_single_hil_sim_runs(local_batch, tmp_path, capsys):
    cases = local_batch["cases"]
    assert len(cases) == 7 and local_batch["workers"] == 2
    with open(local_batch["table"], newline="") as stream:
        table = {int(row["case"]): row for row in csv.DictReader(stream)}
    for case in cases[:5]:
        assert case["error"] is None and case["legs_total"] == 3
        mission_file = Path(case["log"]).with_suffix(".toml")
        status, out, _ = run_cli(capsys, ["sim", str(mission_file), "--duration", str(DURATION_S),
                                          "--json", "--no-plots", "--log", str(tmp_path / "alone.mcap")])
        assert status == 0
        alone = json.loads(out)
        # bit-identical: the same floats in the JSON and, through repr, in the CSV table
        assert case["indices"] == alone["indices"]
        assert case["indices_truth"] == alone["indices_truth"]
        assert (case["sim_seconds"], case["legs_completed"]) == (alone["sim_seconds"],
                                                               alone["legs_completed"])
        row = table[case["case"]]
        assert {name: float(row[name]) if row[name] != "" else None
                for name in alone["indices"]} == alone["indices"]
        assert int(row["seed"]) == case["seed"]


def test_failed_case_is_an_error_row(local_batch):
    failed = local_batch["cases"][5]
    assert local_batch["failed"] == 1
    assert failed["axes"] == {"controller": "lqg", "sim.dgps.outages": [[0.0, 1000.0]]}
    assert "no usable DGPS fix" in failed["error"] and failed["indices"] == {}
    with open(local_batch["table"], newline="") as stream:
        rows = list(csv.DictReader(stream))
    assert "no usable DGPS fix" in rows[5]["error"] and rows[5]["e_yE"] == ""
    assert all(row["error"] == "" for row in rows[:5] + rows[6:])


def test_a_fault_file_case_is_the_same_as_hil_sim_with_its_faults(local_batch, tmp_path, capsys):
    faulty, clean = local_batch["cases"][6], local_batch["cases"][0]
    assert faulty["axes"]["faults"] == "gyro-dropout.toml" and faulty["error"] is None
    assert (faulty["axes"]["controller"], faulty["seed"]) == (clean["axes"]["controller"], clean["seed"])
    assert faulty["alarms"] > clean["alarms"]        # the dropout raised the heading alarm
    mission_file = Path(faulty["log"]).with_suffix(".toml")
    fault_file = Path(local_batch["sweep"]).parent / "gyro-dropout.toml"
    assert f"--faults {fault_file}" in mission_file.read_text()
    status, out, _ = run_cli(capsys, ["sim", str(mission_file), "--faults", str(fault_file),
                                      "--duration", str(DURATION_S), "--json", "--no-plots",
                                      "--log", str(tmp_path / "alone.mcap")])
    assert status == 0
    alone = json.loads(out)
    assert faulty["indices"] == alone["indices"] and faulty["indices"] != clean["indices"]


def test_parquet_table_is_the_csv_table(local_batch):
    parquet = pytest.importorskip("pyarrow.parquet")
    rows = parquet.read_table(local_batch["parquet"]).to_pylist()
    cases = local_batch["cases"]
    assert [r["e_yE"] for r in rows] == [c["indices"].get("e_yE") for c in cases]
    assert [r["seed"] for r in rows] == [c["seed"] for c in cases]
    assert [r["controller"] for r in rows] == [c["axes"]["controller"] for c in cases]
    assert rows[5]["error"] == cases[5]["error"] and rows[5]["sim.dgps.outages"] == "[[0.0, 1000.0]]"


def test_summary_groups_and_plot(local_batch):
    summary = local_batch["summary"]
    groups = {json.dumps(g["axes"]): g for g in summary["groups"]}
    lqg = groups[json.dumps({"controller": "lqg", "wind_speed_m_s": None, "sim.dgps.outages": None,
                             "faults": None})]
    values = sorted(c["indices"]["e_yE"] for c in local_batch["cases"][:2])
    assert lqg["cases"] == 2 and lqg["failed"] == 0
    assert lqg["indices"]["e_yE"]["median"] == pytest.approx(sum(values) / 2)
    assert values[0] < lqg["indices"]["e_yE"]["p5"] < lqg["indices"]["e_yE"]["p95"] < values[1]
    assert Path(local_batch["plots"][0]).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_logs_carry_sweep_version_and_seed(local_batch):
    case = local_batch["cases"][4]
    metadata = read_metadata(case["log"])
    assert metadata["run"]["seed"] == "5"
    assert metadata["batch"]["seed"] == "5" and json.loads(metadata["batch"]["axes"]) == case["axes"]
    assert metadata["batch"]["sweep_toml"] == local_batch["sweep_toml"] == SWEEP
    assert metadata["batch"]["software_version"] == metadata["software"]["version"] == \
        local_batch["software_version"]


@pytest.fixture
def loopback_scheduler():
    """`dask scheduler` and one `dask worker` on 127.0.0.1, as the README's two terminals."""
    dask = Path(sys.executable).with_name("dask")
    port = free_port(socket.SOCK_STREAM)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        p for p in (str(ROOT), os.environ.get("PYTHONPATH")) if p))
    processes = [subprocess.Popen([str(dask), "scheduler", "--host", "127.0.0.1", "--port", str(port),
                                   "--no-dashboard"], env=env, stdout=subprocess.DEVNULL,
                                  stderr=subprocess.DEVNULL)]
    address = f"tcp://127.0.0.1:{port}"
    try:
        def listening() -> bool:
            with socket.socket() as probe:
                return probe.connect_ex(("127.0.0.1", port)) == 0
        wait_until(listening, "the dask scheduler to listen", timeout_s=600)
        processes.append(subprocess.Popen(
            [str(dask), "worker", address, "--nworkers", "1", "--nthreads", "1", "--no-dashboard",
             "--host", "127.0.0.1"], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        yield address
    finally:
        for process in reversed(processes):
            process.terminate()
        for process in processes:
            try:
                process.wait(timeout=30)
            except subprocess.TimeoutExpired:
                process.kill()


def test_scheduler_on_loopback_gives_the_same_table(local_batch, loopback_scheduler, tmp_path, capsys):
    from distributed import Client

    with Client(loopback_scheduler, timeout=120) as client:
        client.wait_for_workers(1, timeout=600)  # a bound for a loaded machine
    sweep = write_sweep(tmp_path / "sweep.toml")
    status, out, _ = run_cli(capsys, ["batch", str(sweep), "--scheduler", loopback_scheduler,
                                      "--connect-timeout", "120", "--no-logs",
                                      "--out", str(tmp_path / "out"), "--json"])
    assert status == 0
    result = json.loads(out.strip().splitlines()[-1])
    assert result["workers"] == 1
    assert [c["indices"] for c in result["cases"]] == [c["indices"] for c in local_batch["cases"]]
    assert [c["error"] is None for c in result["cases"]] == [True] * 5 + [False, True]
    # without logs the case's log was a temporary file, gone once its summary was taken
    temporary = result["cases"][5]["error"].split(":")[0]
    assert "no usable DGPS fix" in result["cases"][5]["error"] and not Path(temporary).exists()
    assert all(c["log"] is None for c in result["cases"])
    assert not list(tmp_path.glob("**/*.mcap"))
