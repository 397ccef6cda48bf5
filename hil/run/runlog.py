"""The real-time run's log: the MCAP file, the live view beside it, and the writer thread that
feeds both off the loop's thread (hil.run.realtime.AsyncLogWriter; the live view is served by its
own process, hil/log/liveprocess.py, over the Foxglove WebSocket protocol)."""
from __future__ import annotations

from contextlib import ExitStack
from pathlib import Path

from hil.config.devices import Devices
from hil.log.contract import DEVICE_RUN_TOPICS, MAVLINK_PREFIXES
from hil.log.live import Tee
from hil.log.liveprocess import LiveProcess
from hil.log.mcaplog import McapLog
from hil.run.realtime import AsyncLogWriter

LIVE_MAVLINK_TYPES = ("HEARTBEAT", "RC_CHANNELS_OVERRIDE", "COMMAND_LONG", "SET_ACTUATOR_CONTROL_TARGET",
                      "PARAM_REQUEST_READ", "SERVO_OUTPUT_RAW", "ACTUATOR_OUTPUT_STATUS", "COMMAND_ACK",
                      "PARAM_VALUE", "STATUSTEXT")
"""MAVLink types the actuator link sends, and those ArduPilot Rover and the stand-in vehicle answer
with: their /mavlink/in/<TYPE> and /mavlink/out/<TYPE> channels are advertised to the live view from
the start. foxglove-sdk 0.30.3 refuses a viewer's subscription to a channel created while the viewer
is connected ("Unknown channel ID"), for good, once in a few runs; a type outside this list is
still served, created when it first arrives."""
LIVE_TOPICS = DEVICE_RUN_TOPICS + tuple(prefix + name for prefix in MAVLINK_PREFIXES
                                        for name in LIVE_MAVLINK_TYPES)



def open_run_log(path: Path, metadata: dict[str, dict[str, str]], epoch_ns: int, devices: Devices,
                 live: tuple[str, int] | None) -> tuple[AsyncLogWriter, int | None]:
    """The writer of a new log at path (the devices file's durability and queue bound) and the
    live view's port (None without live). The writer's close closes the file and the live view;
    when opening one of them fails, what was opened is closed before the error goes on."""
    durability = devices.log
    with ExitStack() as opening:  # until the writer owns them
        log: McapLog | Tee = opening.enter_context(McapLog(
            path, metadata, epoch_ns=epoch_ns, chunk_s=durability.chunk_s,
            reorder_window_s=durability.reorder_window_s, fsync_period_s=durability.fsync_period_s))
        port = None
        if live is not None:  # served by the writer thread, never the loop's (hil/log/live.py)
            server = LiveProcess(*live, epoch_ns=epoch_ns, topics=LIVE_TOPICS)
            opening.callback(server.close)
            port = server.port
            log = Tee(log, server)
        writer = AsyncLogWriter(log, max_records=devices.loop.log_queue_records)
        opening.pop_all()
    return writer, port
