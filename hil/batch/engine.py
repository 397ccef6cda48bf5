"""Cases as Dask tasks: a LocalCluster of worker processes, or any running Dask scheduler.

One case is one lockstep run (hil.run.lockstep.run_lockstep; with the ``autopilot`` "ardupilot",
hil.run.sitl_lockstep's, the firmware on an instance of its own) of the case's mission, read from its
TOML text by the same strict reader as `hil sim` reads a file, with the mission's own seed; then its
summary (hil.report.run_report.summarize) from the records the run wrote to its log, kept as they
were written (hil.report.run_recorder), not read back from the file. The simulation is
deterministic in (mission, seed): the same case gives the same bits alone, in a batch, on one worker
or on many, because nothing of the worker (its process, its neighbours, the order of tasks) enters
the run.

Each worker process runs one case at a time (one thread) and writes the log in its own process
(hil.log.mcaplog.McapLog, the file LogProcess would write byte for byte): the workers already fill
every core, so a writer child per case would only compete with them. Without logs (``--no-logs``)
the log goes to a temporary file on the worker, deleted once the summary is taken: the same code path.

A task never raises: a case that fails becomes a result with its one-line error, and a worker that
dies under a case makes that case's row an error too; the batch goes on.
"""
from __future__ import annotations

import logging
import os
import tempfile
import time
import tomllib
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Any

SCHEDULER_TIMEOUT_S = 10.0
"""How long to try a scheduler address before giving up on it (s)."""


class EngineError(ValueError):
    """A scheduler that cannot be used; str() is the one-line message."""


@dataclass(frozen=True)
class CaseTask:
    """What a worker needs for one case (all of it plain data, pickled to the worker)."""
    index: int
    axes: dict[str, Any]
    seed: int
    mission_text: str
    mission_path: str
    duration_s: float | None
    log_path: str | None  # None: no log kept (a temporary file, deleted after the summary)
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    log_writer: str = "inline"  # "inline" (McapLog in the worker) or "process" (LogProcess)
    faults: Any = None          # hil.config.faults.FaultPlan injected on the case's wires, or None
    autopilot: str = "standin"  # "ardupilot": the firmware in the loop (hil.run.sitl_lockstep)


def one_line(exc: BaseException) -> str:
    """An exception as one line: our own errors already name file and reason."""
    from hil.batch.results import NotSailed
    from hil.config.strict_toml import ConfigError
    from hil.log.mcaplog import LogError

    text = (str(exc) if isinstance(exc, (ConfigError, LogError, NotSailed))
            else f"{type(exc).__name__}: {exc}")
    return " ".join(text.split())


def error_result(task: CaseTask, error: str, wall_seconds: float = 0.0) -> dict[str, Any]:
    return {"case": task.index, "axes": task.axes, "seed": task.seed, "indices": {},
            "indices_truth": {}, "legs_completed": None, "legs_total": None, "finished": None,
            "alarms": None, "sim_seconds": None, "wall_seconds": wall_seconds,
            "timing": {}, "log": task.log_path, "error": error}


def run_case(task: CaseTask) -> dict[str, Any]:
    """One case on this process: lockstep run, summary, timing. Never raises (see the module)."""
    start = time.perf_counter()
    try:
        return _run_case(task, start, time.process_time())
    except Exception as exc:  # the case fails, the batch goes on: its row carries the error
        return error_result(task, one_line(exc), time.perf_counter() - start)


def _run_case(task: CaseTask, start: float, cpu_start: float) -> dict[str, Any]:
    from hil.batch.results import case_summary
    from hil.config.mission import mission_from_toml
    from hil.log.logprocess import LogProcess
    from hil.log.mcaplog import McapLog
    from hil.report.run_recorder import RunRecorder
    from hil.run.lockstep import run_lockstep

    mission = mission_from_toml(tomllib.loads(task.mission_text), task.mission_text,
                                task.mission_path)
    writer = McapLog if task.log_writer == "inline" else LogProcess
    wires = {}
    if task.faults is not None:  # as `hil sim --faults` injects them
        from hil.run.faults import FaultInjector

        injector = FaultInjector(task.faults, mission.frame)
        wires = {"sentence_filter": injector.sentence_filter, "actuator_wire": injector.wire()}
    sail = run_lockstep
    if task.autopilot == "ardupilot":  # one firmware per case, on an instance of its own
        sail = partial(firmware_lockstep(mission), private_network=False)
    recorder = RunRecorder()  # the summary from the records as they are logged, not read back
    with _log_file(task.log_path) as log_path:
        result = sail(mission, log_path, duration_s=task.duration_s,
                      metadata=task.metadata, log_writer=recorder.writer(writer), **wires)
        ran = time.perf_counter()
        summary = case_summary(recorder.run_data(route=mission.route))
    done = time.perf_counter()
    return {"case": task.index, "axes": task.axes, "seed": task.seed,
            "indices": summary["indices"], "indices_truth": summary.get("indices_truth", {}),
            "legs_completed": summary["legs_completed"], "legs_total": summary["legs_total"],
            "finished": summary["finished"], "alarms": summary["alarms"],
            "sim_seconds": summary["sim_seconds"], "wall_seconds": done - start,
            "timing": {"lockstep_s": result.wall_seconds, "summary_s": done - ran,
                       "setup_s": ran - start - result.wall_seconds,
                       "cpu_s": time.process_time() - cpu_start},  # this process's CPU only
            "log": task.log_path, "error": None}


def firmware_lockstep(mission: Any) -> Callable[..., Any]:
    """The lockstep with the firmware in the loop for the mission's controller: its own navigation
    (hil.run.sitl_auto) or the gateway steering in MANUAL (hil.run.sitl_lockstep)."""
    from hil.config.mission import FIRMWARE_CONTROLLERS
    from hil.run.sitl_lockstep import run_sitl_lockstep

    if mission.controller in FIRMWARE_CONTROLLERS:
        from hil.run.sitl_auto import run_sitl_auto

        return run_sitl_auto
    return run_sitl_lockstep


@contextmanager
def _log_file(path: str | None) -> Iterator[Path]:
    if path is not None:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        yield Path(path)
        return
    handle, name = tempfile.mkstemp(prefix="hil-batch-", suffix=".mcap")
    os.close(handle)
    try:
        yield Path(name)
    finally:
        Path(name).unlink(missing_ok=True)


# -- the Dask side ----------------------------------------------------------------------------
def check_scheduler_address(address: str) -> str:
    """The address, if it has the form scheme://host:port of a Dask comm; else EngineError."""
    from distributed.comm import parse_address
    from distributed.comm.addressing import parse_host_port
    from distributed.comm.registry import backends

    try:
        scheme, location = parse_address(address, strict=True)
        host, port = parse_host_port(location)
    except (ValueError, TypeError) as exc:
        raise EngineError(f"--scheduler {address!r}: not a scheduler address like "
                          f"tcp://127.0.0.1:8786 ({exc})") from None
    if scheme not in backends:
        raise EngineError(f"--scheduler {address!r}: unknown protocol {scheme!r} "
                          f"(known: {', '.join(sorted(backends))})")
    if not host or not 0 < int(port) < 65536:
        raise EngineError(f"--scheduler {address!r}: needs a host and a port 1..65535")
    return address


QUIET_LOCAL_CLUSTER = {
    "distributed.worker.profile.enabled": False,
    "distributed.admin.system-monitor.interval": "5s",
    "distributed.worker.memory.monitor-interval": "1s",
}
"""Dask settings of the LocalCluster a batch starts (its worker processes inherit them). By default
each worker samples its task thread's stack every 10 ms for the dashboard's profile, and every
process polls its own load and memory several times a second: an idle 2-worker cluster took 15 %
of a core, and on a machine whose every core runs a case that is taken from the cases (one case is
one long task; nobody reads its profile). A scheduler given by address keeps its own settings."""


@contextmanager
def dask_client(scheduler: str | None = None, workers: int | None = None,
                timeout_s: float = SCHEDULER_TIMEOUT_S) -> Iterator[Any]:
    """A distributed.Client: on the scheduler at that address, or on a LocalCluster of ``workers``
    single-threaded worker processes (default: one per core). EngineError if the scheduler cannot
    be reached."""
    from distributed import Client, LocalCluster

    if scheduler is not None:
        check_scheduler_address(scheduler)
        try:
            client = Client(scheduler, timeout=timeout_s)
        except (OSError, TimeoutError) as exc:
            raise EngineError(f"--scheduler {scheduler}: no Dask scheduler answers there "
                              f"({' '.join(str(exc).split())[:160]})") from None
        with client:
            yield client
        return
    import dask

    n_workers = workers if workers is not None else (os.cpu_count() or 1)
    with dask.config.set(QUIET_LOCAL_CLUSTER), \
            LocalCluster(n_workers=n_workers, threads_per_worker=1, processes=True,
                         dashboard_address="127.0.0.1:0", silence_logs=logging.ERROR) as cluster, \
            Client(cluster) as client:
        yield client


def worker_count(client: Any) -> int:
    return len(client.scheduler_info(n_workers=-1).get("workers", {}))


def run_tasks(client: Any, function: Callable[[Any], dict[str, Any]], tasks: Sequence[Any],
              on_error: Callable[[Any, str], dict[str, Any]],
              progress: Callable[[int, int], None] | None = None) -> list[dict[str, Any]]:
    """Each task as one Dask task of function; results in the order of the tasks. A task whose
    worker died (or that Dask could not run) gets on_error(task, message)."""
    from distributed import as_completed

    futures = client.map(function, list(tasks), pure=False)
    position = {future.key: i for i, future in enumerate(futures)}
    results: list[dict[str, Any] | None] = [None] * len(futures)
    if progress is not None:
        progress(0, len(futures))
    for done, future in enumerate(as_completed(futures), start=1):
        i = position[future.key]
        try:
            results[i] = future.result()
        except Exception as exc:  # KilledWorker, a task that could not be unpickled, ...
            results[i] = on_error(tasks[i], f"the task failed on Dask: {one_line(exc)}")
        future.release()
        if progress is not None:
            progress(done, len(futures))
    return [r for r in results if r is not None]


def run_cases(client: Any, tasks: Sequence[CaseTask],
              progress: Callable[[int, int], None] | None = None) -> list[dict[str, Any]]:
    """Every case as a Dask task of run_case; results in case order."""
    return run_tasks(client, run_case, tasks, error_result, progress)
