"""Shared fixtures: a lockstep run of the bundled mission per controller, made once per session;
the rig that starts MAVLink links and vehicles and stops them whatever a test did.

Scheduling (``make test`` runs ``pytest -n 3 --dist loadgroup``, pytest-xdist): every test gets an
``xdist_group`` mark here, and a group runs whole on one worker, one test after another.

- Tests marked ``realtime`` (the wall clock, real ptys and sockets, MAVProxy, `hil run`; a module's
  ``pytestmark`` or a test's own mark) share ONE group, so no two of them ever run beside each
  other. They are put first, so that group starts at once on a worker of its own (it is the
  longest) while the other workers share the rest.
- Tests that use the session's ``default_runs`` are one group, so it is made on one worker only.
- Every other test is in the group of its file, so module-scoped fixtures are made once.

Without xdist (``-n 0``) the marks change nothing: one process runs everything in that order.
"""
from __future__ import annotations

import os
from pathlib import Path

import pytest
from hypothesis import settings

os.environ.setdefault("MPLBACKEND", "Agg")

# The suite's generated cases are the same on every run (a seed derived from each test), so that
# a clean clone passes or fails the same way twice; a new counterexample is found by exploring on
# purpose (HYPOTHESIS_PROFILE=explore, or tests/bench/fuzz_inputs.py), then kept as a plain test.
settings.register_profile("suite", derandomize=True, database=None)
settings.register_profile("explore")
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "suite"))

REALTIME_GROUP = "realtime"
DEFAULT_RUNS_GROUP = "default-runs"


def xdist_group_of(item: pytest.Item) -> str:
    """The group a test runs in (module docstring)."""
    if item.get_closest_marker("realtime") is not None:
        return REALTIME_GROUP
    if "default_runs" in getattr(item, "fixturenames", ()):
        return DEFAULT_RUNS_GROUP
    return item.nodeid.split("::", 1)[0]


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Real-time tests first (a stable sort keeps the files' order), each test in its group."""
    items.sort(key=lambda item: item.get_closest_marker("realtime") is None)
    for item in items:
        item.add_marker(pytest.mark.xdist_group(xdist_group_of(item)))


@pytest.fixture(scope="session")
def default_runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """The bundled 3-leg mission sailed to the end with each controller: {controller: log path}."""
    from hil.config.mission import load_mission
    from hil.run.lockstep import run_lockstep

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


@pytest.fixture(scope="session")
def short_leg_sail(tmp_path_factory: pytest.TempPathFactory):
    """The session's one real-time `hil run --sim --live` of the short leg (tests/shared_sail.py),
    for the realtime tests that check that run."""
    from shared_sail import ShortLegSail

    run = ShortLegSail(tmp_path_factory.mktemp("sail"))
    yield run
    run.close()
