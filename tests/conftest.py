"""Shared fixtures: a lockstep run of the bundled mission per controller, made once per session;
the rig that starts MAVLink links and vehicles and stops them whatever a test did."""
from __future__ import annotations

import os
from pathlib import Path

import pytest

os.environ.setdefault("MPLBACKEND", "Agg")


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
