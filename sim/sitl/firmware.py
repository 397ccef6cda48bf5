"""Where the firmware comes from, and the ardurover process: started in a scratch directory, ended
with SIGTERM then SIGKILL, never outliving the process that started it.

Usage::

    binary = firmware_path()                         # $ARDUPILOT_SITL, or FirmwareNotFound
    entered = enter_private_network()                # before any thread: a network of our own
    config = SitlConfig(binary, defaults=(BLUE_LADY_PARM,), home=(lat, lon, 0.0, 0.0),
                        instance=0 if entered else free_instance(), speedup=10.0)
    with SitlProcess(config, scratch_dir) as sitl:   # ports: sitl.mavlink_port, sitl.json_port
        ...

The project cannot ship or download ArduPilot: the binary's path is ``ARDUPILOT_SITL``
(docs/ardupilot.md says how to build one). Without it, ``firmware_path`` raises
``FirmwareNotFound`` naming the variable (the command line turns that into one line and exit 2).

**Ports and namespaces.** ardurover binds its MAVLink ports (serial0 tcp 5760, serial1 5762, serial2
5763) on all interfaces and sends its servo packets to udp 127.0.0.1:9002; ``-I N`` adds 10·N to every
one of them (measured: ``-I 1`` → serial0 5770, JSON 9012). The physics and the MAVLink client must
share ardurover's network, so the unit that is isolated is the whole session, not the binary:
``enter_private_network`` moves the calling process into a network namespace of its own (only
loopback, brought up) before it starts threads, sockets or children, with CAP_SYS_ADMIN (root)
or else inside a new user namespace (``unshare -rn``); everything it starts afterwards (the physics
server, the MAVLink client, ardurover) shares that namespace and no port is seen from outside. Where
neither is permitted it returns False and the session runs on the host network with an instance
number whose ports are free (``free_instance``), one SITL per instance.

**No orphan.** ardurover is started with PR_SET_PDEATHSIG = SIGKILL (prctl, in the child before the
exec), so the kernel kills it when the thread that started it ends, however that happens (SIGKILL
of the parent included): start it from the thread that lives as long as the run (the main thread).
It runs in a session of its own (Ctrl-C in a terminal reaches the parent, which ends it). ``stop``
sends SIGTERM, waits ``term_wait_s``, then SIGKILL: ardurover ignores SIGTERM once its physics is
gone (it keeps "resending servos").
"""
from __future__ import annotations

import ctypes
import errno
import fcntl
import os
import signal
import socket
import struct
import subprocess
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from sim.sitl.protocol import instance_ports

ENVIRONMENT_VARIABLE = "ARDUPILOT_SITL"
PR_SET_PDEATHSIG = 1
CLONE_NEWNET = 0x40000000
CLONE_NEWUSER = 0x10000000
SIOCGIFFLAGS, SIOCSIFFLAGS, IFF_UP = 0x8913, 0x8914, 0x1
SERIAL_PORT_OFFSETS = (0, 2, 3)
"""ardurover's TCP ports per instance: serial0 base, serial1 base + 2, serial2 base + 3."""

_libc = ctypes.CDLL(None, use_errno=True)


class FirmwareNotFound(RuntimeError):
    """``ARDUPILOT_SITL`` is not set or does not name an executable file."""


def firmware_path(environ: Mapping[str, str] | None = None) -> Path:
    """The ardurover binary named by ``ARDUPILOT_SITL``; FirmwareNotFound (one line) otherwise."""
    value = (os.environ if environ is None else environ).get(ENVIRONMENT_VARIABLE, "")
    if not value:
        raise FirmwareNotFound(f"{ENVIRONMENT_VARIABLE} is not set: give the path of an ArduPilot"
                               " Rover SITL binary (ardurover), see docs/ardupilot.md")
    path = Path(value)
    if not path.is_file() or not os.access(path, os.X_OK):
        raise FirmwareNotFound(f"{ENVIRONMENT_VARIABLE}={value} is not an executable file")
    return path


def _loopback_up() -> None:
    """Bring ``lo`` up in the current network namespace (SIOCSIFFLAGS, as ``ip link set lo up``)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        request = struct.pack("16sH22x", b"lo", 0)
        flags = struct.unpack("16sH22x", fcntl.ioctl(sock.fileno(), SIOCGIFFLAGS, request))[1]
        fcntl.ioctl(sock.fileno(), SIOCSIFFLAGS, struct.pack("16sH22x", b"lo", flags | IFF_UP))


def _unshare(flags: int) -> bool:
    """unshare(2); False if not permitted."""
    if _libc.unshare(flags) == 0:
        return True
    code = ctypes.get_errno()
    if code in (errno.EPERM, errno.EINVAL, errno.ENOSYS, errno.EUSERS, errno.ENOSPC):
        return False
    raise OSError(code, os.strerror(code))


def enter_private_network() -> bool:
    """Move this process into a new network namespace with loopback up (module docstring); True if
    done, False if the system does not permit it. Call before starting any thread: threads started
    before keep the old network, and a new user namespace needs a single-threaded caller."""
    if _unshare(CLONE_NEWNET):
        _loopback_up()
        return True
    uid, gid = os.getuid(), os.getgid()
    if not _unshare(CLONE_NEWUSER | CLONE_NEWNET):
        return False
    Path("/proc/self/setgroups").write_text("deny")
    Path("/proc/self/uid_map").write_text(f"0 {uid} 1")
    Path("/proc/self/gid_map").write_text(f"0 {gid} 1")
    _loopback_up()
    return True


def instance_is_free(instance: int) -> bool:
    """True if the ports of SITL instance N (its MAVLink TCP ports, its JSON UDP port) can be bound."""
    mavlink_port, json_port = instance_ports(instance)
    probes = [(socket.SOCK_STREAM, "0.0.0.0", mavlink_port + offset) for offset in SERIAL_PORT_OFFSETS]
    probes.append((socket.SOCK_DGRAM, "127.0.0.1", json_port))
    for kind, host, port in probes:
        with socket.socket(socket.AF_INET, kind) as sock:
            try:
                sock.bind((host, port))
            except OSError:
                return False
    return True


def free_instance(first: int = 1, last: int = 100) -> int:
    """The lowest SITL instance in first..last whose ports are free (the chance remains that another
    program takes one between this check and the start)."""
    for instance in range(first, last + 1):
        if instance_is_free(instance):
            return instance
    raise RuntimeError(f"no SITL instance in {first}..{last} has its ports free")


@dataclass(frozen=True)
class SitlConfig:
    """How to start ardurover on a JSON physics: the binary, its parameter files (``--defaults``,
    in order, a later one overriding), extra parameters written after them (``parameters``), home
    (lat deg, lon deg, alt m, heading deg), instance number, speedup (SITL time over wall time when
    the physics keeps up) and SIM_RATE_HZ (physics frames per SITL second; None: the firmware's)."""
    binary: Path
    defaults: Sequence[Path] = ()
    home: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    instance: int = 0
    speedup: float = 1.0
    rate_hz: int | None = None
    parameters: Mapping[str, float] = field(default_factory=dict)
    physics_host: str = "127.0.0.1"

    def command(self, overrides_file: Path | None) -> list[str]:
        """ardurover's argument list (overrides_file: the ``parameters`` written as a .parm)."""
        defaults = [str(Path(path).resolve()) for path in self.defaults]
        if overrides_file is not None:
            defaults.append(str(overrides_file))
        command = [str(self.binary), "--model", f"JSON:{self.physics_host}",
                   "--home", ",".join(f"{value:.9g}" for value in self.home),
                   "-I", str(self.instance), "--speedup", f"{self.speedup:g}"]
        if defaults:
            command += ["--defaults", ",".join(defaults)]
        return command

    def all_parameters(self) -> dict[str, float]:
        """The extra parameters, SIM_RATE_HZ included when rate_hz is set."""
        values = dict(self.parameters)
        if self.rate_hz is not None:
            values["SIM_RATE_HZ"] = self.rate_hz
        return values


def _die_with_parent(parent_pid: int) -> None:
    """In the child before exec: SIGKILL when the parent thread ends; a session of its own. A parent
    that died before the prctl took effect is seen as a new parent pid: the child ends at once."""
    _libc.prctl(PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
    if os.getppid() != parent_pid:
        os._exit(1)
    os.setsid()


class SitlProcess:
    """One ardurover process (module docstring). ``start`` on construction via ``with``."""

    def __init__(self, config: SitlConfig, scratch_dir: Path, term_wait_s: float = 3.0) -> None:
        self.config = config
        self.scratch_dir = Path(scratch_dir)
        self.term_wait_s = term_wait_s
        self.mavlink_port, self.json_port = instance_ports(config.instance)
        self.output_path = self.scratch_dir / "ardurover.out"
        self.process: subprocess.Popen | None = None

    @property
    def pid(self) -> int | None:
        """ardurover's process id (None before start)."""
        return self.process.pid if self.process is not None else None

    def start(self) -> SitlProcess:
        """Write the parameter overrides and start ardurover in the scratch directory."""
        self.scratch_dir.mkdir(parents=True, exist_ok=True)
        overrides = self.config.all_parameters()
        overrides_file = None
        if overrides:
            overrides_file = self.scratch_dir / "run-overrides.parm"
            overrides_file.write_text("".join(f"{name} {value:g}\n" for name, value in overrides.items()))
        parent_pid = os.getpid()
        with open(self.output_path, "wb") as output:
            self.process = subprocess.Popen(self.config.command(overrides_file), cwd=self.scratch_dir,
                                            stdin=subprocess.DEVNULL, stdout=output,
                                            stderr=subprocess.STDOUT,
                                            preexec_fn=lambda: _die_with_parent(parent_pid))
        return self

    def running(self) -> bool:
        """True while ardurover runs."""
        return self.process is not None and self.process.poll() is None

    def stop(self) -> int | None:
        """SIGTERM, then SIGKILL after term_wait_s; the exit status (None if never started)."""
        if self.process is None:
            return None
        if self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(self.term_wait_s)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
        return self.process.returncode

    def output(self) -> str:
        """What ardurover printed so far."""
        return self.output_path.read_text(errors="replace") if self.output_path.exists() else ""

    def __enter__(self) -> SitlProcess:
        return self.start()

    def __exit__(self, *exc_info: object) -> None:
        self.stop()
