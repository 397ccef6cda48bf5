"""The UDP loop that serves the lockstep physics to one SITL, on its own thread.

Usage::

    with PhysicsServer(physics, port=9002) as server:   # bound at once, served once started
        ...                                              # start ardurover --model JSON:127.0.0.1
    server.bad_packets, server.stale_resends

The socket is bound on construction (127.0.0.1 and the instance's JSON port, sim.sitl.protocol
``instance_ports``), so it exists before the firmware sends its first frame. Each servo packet is
answered to its sender's address with ``LockstepPhysics.answer``.

Exactly one reply per frame SITL is waiting for: a reply carries no frame number, and a second one
would queue in SITL's socket and be read as the answer to the next frame, leaving SITL a frame
stale for the rest of the run (SIM_JSON.cpp reads one datagram per frame). So after each reply the
socket is read without waiting: a resend of the frame just answered that is *already queued* was
sent before our reply arrived (we were slower than SITL's 1 s resend) and is dropped
(``stale_resends``); a resend that arrives later means our reply was lost and is answered again.
Datagrams that are not servo packets are counted (``bad_packets``) and ignored.

On the host's network (no namespace of its own, sim.sitl.firmware) ``bind_free_instance`` picks the
SITL instance: the first whose ports are free *and* whose JSON port this server can bind. The bound
socket reserves the instance: another session probing it finds the port taken and moves on.
"""
from __future__ import annotations

import select
import socket
import threading

from sim.sitl.firmware import instance_is_free
from sim.sitl.physics import RESEND, LockstepPhysics
from sim.sitl.protocol import JSON_BASE_PORT, PacketError, instance_ports, parse_servo_packet

RECEIVE_BYTES = 2048
POLL_S = 0.2
"""How often the loop looks at its stop flag while SITL is silent (s)."""


class PhysicsServer:
    """SITL's JSON physics on a UDP port (module docstring)."""

    def __init__(self, physics: LockstepPhysics, port: int = JSON_BASE_PORT,
                 host: str = "127.0.0.1") -> None:
        self.physics = physics
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self._sock.bind((host, port))
        except OSError:
            self._sock.close()
            raise
        self._sock.setblocking(False)
        self.address = self._sock.getsockname()
        self.bad_packets = self.stale_resends = self.replies = 0
        self.error: BaseException | None = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="sitl-physics", daemon=True)

    def start(self) -> PhysicsServer:
        """Serve on the server's thread until ``stop``."""
        self._thread.start()
        return self

    def stop(self, timeout_s: float = 5.0) -> None:
        """End the loop and close the socket."""
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout_s)
        self._sock.close()

    def __enter__(self) -> PhysicsServer:
        return self.start()

    def __exit__(self, *exc_info: object) -> None:
        self.stop()

    def _run(self) -> None:
        """The thread: wait for datagrams, serve them; an error ends it and is kept in ``error``."""
        try:
            while not self._stop.is_set():
                readable, _, _ = select.select([self._sock], [], [], POLL_S)
                if readable:
                    self._serve_queued()
        except BaseException as error:  # noqa: BLE001 - kept for the owner to see, the loop ends
            self.error = error
            raise

    def _serve_queued(self) -> None:
        """Answer what is queued; after a reply, drop resends of that frame already waiting."""
        answered_count: int | None = None
        while True:
            try:
                datagram, sender = self._sock.recvfrom(RECEIVE_BYTES)
            except BlockingIOError:
                return
            try:
                packet = parse_servo_packet(datagram)
            except PacketError:
                self.bad_packets += 1
                continue
            if answered_count is not None and packet.frame_count == answered_count \
                    and self.physics.classify(packet) == RESEND:
                self.stale_resends += 1
                continue
            reply = self.physics.answer(packet)
            self.replies += 1                   # counted before it leaves: a reader of it sees the count
            answered_count = packet.frame_count
            self._sock.sendto(reply, sender)


def bind_free_instance(physics: LockstepPhysics, first: int = 1,
                       last: int = 100) -> tuple[PhysicsServer, int]:
    """A server bound on the JSON port of the first free SITL instance in first..last, and that
    instance (module docstring); RuntimeError if none is free."""
    for instance in range(first, last + 1):
        if not instance_is_free(instance):
            continue
        try:
            return PhysicsServer(physics, port=instance_ports(instance)[1]), instance
        except OSError:             # taken between the probe and the bind: the next one
            continue
    raise RuntimeError(f"no SITL instance in {first}..{last} has its ports free")
