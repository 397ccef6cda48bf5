"""The session's one real-time `hil run --sim` of the short leg (tests/support.py SHORT_LEG_MISSION),
shared by the files that check that same run: tests/test_boat.py reads its logs and summary,
tests/test_viewers.py what its live view (``--live``) gave a reading and a stalled client.

It starts when a test first asks for it (conftest.py ``short_leg_sail``, a realtime fixture), sails
SAIL_SECONDS in the background while other tests run, and summary() waits for its end.
"""
from __future__ import annotations

import json
import socket
import subprocess
import time
from pathlib import Path

from live_client import LiveClient, Received
from support import SHORT_LEG_MISSION, free_port, hil_popen

SAIL_SECONDS = 30.0
WAIT_S = 150.0
"""Deadline for each step of the run (serving, subscriptions, its end) on a loaded machine."""
STREAMED = {"/mavlink/in/SERVO_OUTPUT_RAW", "/mavlink/out/RC_CHANNELS_OVERRIDE", "/estimate/pose",
            "/estimate/fix"}
"""Topics written all through the run: a message on each acknowledges the live subscriptions."""


def wait_for_server(process: subprocess.Popen, port: int, timeout_s: float) -> None:
    """Until the live port accepts a connection; fail with the run's stderr if it exits first."""
    deadline = time.monotonic() + timeout_s
    while True:
        if process.poll() is not None:
            raise AssertionError(f"the run exited ({process.returncode}) before serving: "
                                 f"{process.stderr.read()}")
        try:
            socket.create_connection(("127.0.0.1", port), timeout=1.0).close()
            return
        except OSError:
            if time.monotonic() > deadline:
                raise AssertionError(f"nothing served on port {port} within {timeout_s} s") from None
            time.sleep(0.2)


class ShortLegSail:
    """`hil run --sim --duration 30 --live PORT` of the short leg, a reading live client and one that
    stalls after 3 s; log, truth log and mission in workdir."""

    def __init__(self, workdir: Path) -> None:
        self.workdir = workdir
        self.mission_path = workdir / "short.toml"
        self.mission_path.write_text(SHORT_LEG_MISSION)
        self.log = workdir / "sail.mcap"
        self.truth = workdir / "sail-truth.mcap"
        self.port = free_port(socket.SOCK_STREAM)
        self.process = hil_popen("run", str(self.mission_path), "--sim", "--duration",
                                 str(SAIL_SECONDS), "--json", "--no-plots", "--log", str(self.log),
                                 "--live", f"127.0.0.1:{self.port}", cwd=workdir)
        self._summary: dict | None = None
        self._received: Received | None = None
        self.reader = self.stalled = None
        try:
            # the server opens when the gateway starts, after the stand-in devices are up
            wait_for_server(self.process, self.port, WAIT_S)
            self.reader = LiveClient(f"ws://127.0.0.1:{self.port}")
            # the reader's subscriptions took (the first message of each is the server's only
            # acknowledgement), including the MAVLink channels advertised once the run writes them
            self.reader.wait_for_messages(STREAMED, WAIT_S)
            # connected, subscribed, then never reads again: a viewer on a frozen laptop
            self.stalled = LiveClient(f"ws://127.0.0.1:{self.port}", stall_after_s=3.0)
        except BaseException:
            self.close()
            raise

    def summary(self) -> dict:
        """The run's --json summary, once it has ended (asserting it ended well)."""
        if self._summary is None:
            out, err = self.process.communicate(timeout=WAIT_S)
            self._close_clients()
            assert self.process.returncode == 0, err
            self._summary = json.loads(out)
        return self._summary

    def received(self) -> Received:
        """What the reading client got over the whole run."""
        self.summary()
        return self._received

    def _close_clients(self) -> None:
        if self.reader is not None and self._received is None:
            self._received = self.reader.close()
        if self.stalled is not None:
            self.stalled.close()
            self.stalled = None

    def close(self) -> None:
        """Kill the run if it still sails (a test failed before its end); close the clients."""
        if self.process.poll() is None:
            self.process.kill()
            self.process.communicate()
        self._close_clients()
