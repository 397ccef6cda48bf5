"""Shared fixtures: a lockstep run of the bundled mission per controller, made once per session;
the rig that starts MAVLink links and vehicles and stops them whatever a test did.

Two processes (``make test`` runs ``pytest -n 2 --dist loadgroup``, pytest-xdist): every test is in
a group (pytest_xdist_make_scheduler below), and a group runs whole on one worker, one test after
another. The files whose
tests run in real time (the wall clock, real ptys and sockets, MAVProxy, `hil run`) share ONE
group, so no two of them ever run beside each other; every other file is a group of its own, so
its module-scoped fixtures are made once. The files that share the session's ``default_runs``
are one group for the same reason.
"""
from __future__ import annotations

import os
from pathlib import Path

import pytest

os.environ.setdefault("MPLBACKEND", "Agg")


REAL_TIME_FILES = frozenset({
    "test_boat", "test_viewers", "test_groundstation", "test_run_alarms", "test_replay",
    "test_devices", "test_mavlink", "test_rover_link", "test_transport", "test_bench_probe",
    "test_logprocess", "test_actuator_alarms", "test_sitl_alarms"})
"""Files with tests that run against the wall clock: never two of them at once (one xdist group)."""
REAL_TIME_TESTS = frozenset({
    "test_log_survives.py::test_run_killed_with_sigkill_loses_at_most_a_second_and_never_an_earlier_log"})
"""Real-time tests in files whose other tests are not (file::function): in the real-time group."""
SHARED_GROUPS = {"test_lockstep": "default-runs", "test_map_messages": "default-runs"}
"""Files that share a session fixture: one group, so the fixture is made on one worker only."""


def xdist_group_of(name: str) -> str:
    """The group of a test file, by its name without .py."""
    if name in REAL_TIME_FILES:
        return "real-time"
    return SHARED_GROUPS.get(name, name)


def xdist_group_of_test(nodeid: str) -> str:
    """The group of a test by its id (tests/test_x.py::test_y[param])."""
    path, _, name = nodeid.partition("::")
    file_name = path.rsplit("/", 1)[-1]
    if f"{file_name}::{name.split('[', 1)[0]}" in REAL_TIME_TESTS:
        return "real-time"
    return xdist_group_of(file_name.removesuffix(".py"))


def pytest_xdist_make_scheduler(config: pytest.Config, log):
    """With --dist loadgroup: xdist's scope scheduling, a scope being the group above. (xdist 3.8
    reads xdist_group marks by renaming the test ids, which pytest 9 no longer lets it do, so
    the groups are given to the scheduler directly.)"""
    if config.getvalue("dist") != "loadgroup":
        return None
    from xdist.scheduler import LoadScopeScheduling

    class GroupScheduling(LoadScopeScheduling):
        def _split_scope(self, nodeid: str) -> str:
            return xdist_group_of_test(nodeid)

    return GroupScheduling(config, log)


@pytest.fixture(scope="session")
def default_runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """The bundled 3-leg mission sailed to the end with each controller: {controller: log path}."""
    from hil.run.lockstep import run_lockstep
    from hil.config.mission import load_mission

    out = tmp_path_factory.mktemp("runs")
    logs = {}
    for controller in ("lqg", "pdpi"):
        mission = load_mission().with_controller(controller)
        logs[controller] = run_lockstep(mission, out / f"{controller}.mcap").log_path
    return logs


@pytest.fixture
def rig():
    """Start links and vehicles; stop every one at the end, whatever the test did."""
    started: list = []

    def add(thing):
        started.append(thing)
        return thing.start()

    yield add
    for thing in reversed(started):
        thing.stop()
