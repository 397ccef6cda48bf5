"""The lockstep of SITL's frames and the plant's steps, without sockets.

Usage::

    physics = LockstepPhysics(lambda: BlueLadyPlant(environment=mission_environment), outputs)
    reply = physics.answer(parse_servo_packet(datagram))     # bytes to send back to SITL
    physics.latest                                           # FrameRecord of the last step

SITL owns the pace, the physics owns the time (libraries/SITL/SIM_JSON.cpp): SITL sends frame k,
waits for one reply, advances its clock by the reply's timestamp difference, and only then counts
frame k + 1. So, per packet with frame count k and rate f (Hz):

- **new frame** (k > the last count, or the first packet): the servo outputs become the plant's
  commands (sim.sitl.outputs), the plant advances by Δt = 1/f, and the reply is its state at
  t_start + frame steps · Δt; a count that skips ahead (frames SITL counted without us) steps once
  and is counted in ``skipped_frames``;
- **resend** (k equal to the last count: SITL heard nothing for a second and sent the frame again):
  the same reply again, the plant does not move;
- **restart** (k below the last count: a new or rebooted SITL counts from 0 again): a fresh plant
  from ``make_plant`` whose timestamps start again at 0 (SITL's own clock does), then a new frame.

Timestamps start at 0 for every plant (the plant's t_s minus its initial t_s) because SITL measures
its first step from 0. The reply is built by sim.sitl.protocol from the plant's state and its state
derivative at the end of the step (body accelerations u̇, v̇ for the accelerometer).

``position_for_sitl(north_m, east_m)`` (optional) maps the plant's position to the NED offsets SITL is
told (sim.sitl.protocol.ardupilot_position_m, so that SITL's latitude and longitude are the
project's LocalFrame's); without it SITL is told the plant's metres as they are.

``on_frame(record)`` (optional) is called after every new frame's step and before its reply is sent:
whatever it does happens inside the same SITL frame (a gateway stepping in lockstep with the
firmware hooks here).

**Held at the start** (``held=True``): while the firmware boots, its EKF converges and it is armed
(about 41 s of SITL time), the plant does not move and SITL is told it lies at rest where it starts
(zero velocity, rates and accelerations, its initial heading): SITL's clock runs, the plant's does not,
and ``on_frame`` is not called. ``release()`` then starts a fresh plant from ``make_plant`` (its
initial state, speed included, as plain lockstep starts it) whose own clock starts at 0; SITL's
timestamps go on from where the hold left them (``held_s`` later), so SITL's clock never steps back.
The plant's time is the route's clock: ``timestamp_s − held_s``.
"""
from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

from sim.plant import BlueLadyPlant
from sim.sitl.outputs import ServoOutputs
from sim.sitl.protocol import ServoPacket, SitlState, sitl_state, state_reply
from sim.truth import Truth

NEW_FRAME, RESEND, RESTART = "new", "resend", "restart"


@dataclass(frozen=True, slots=True)
class FrameRecord:
    """One stepped frame: SITL's frame count, the reply's timestamp (s), what the plant was
    commanded (rudder deg, + bow to port; propeller units) and its truth at the end of the step."""
    frame_count: int
    timestamp_s: float
    rudder_cmd_deg: float
    propeller_cmd: float
    truth: Truth
    state: SitlState


class LockstepPhysics:
    """The plant behind SITL's frames (module docstring). Not thread-safe: one caller steps it;
    ``latest`` may be read from any thread (it is replaced, never changed)."""

    def __init__(self, make_plant: Callable[[], BlueLadyPlant], outputs: ServoOutputs,
                 on_frame: Callable[[FrameRecord], None] | None = None,
                 position_for_sitl: Callable[[float, float], tuple[float, float]] | None = None,
                 held: bool = False) -> None:
        self._make_plant = make_plant
        self.position_for_sitl = position_for_sitl
        self.outputs = outputs
        self.on_frame = on_frame
        self.plant = make_plant()
        self._start_t_s = self.plant.t_s
        self._last_count: int | None = None
        self._last_reply = b""
        self.latest: FrameRecord | None = None
        self.frames = self.resends = self.restarts = self.skipped_frames = 0
        self.held = held
        self._release_requested = False
        self.held_s = 0.0
        """SITL seconds the plant was held at rest before its release (module docstring)."""

    @property
    def timestamp_s(self) -> float:
        """The time SITL is told (s since SITL started: the hold, then the plant's own time)."""
        return self.held_s + self.plant.t_s - self._start_t_s

    @property
    def plant_time_s(self) -> float:
        """The plant's own time since its start (s): the route's clock once released."""
        return self.plant.t_s - self._start_t_s

    def release(self) -> None:
        """End the hold at the next frame (any thread: the stepping thread swaps the plant): a fresh
        plant from ``make_plant`` sails from then on (module docstring); ``held`` turns False then."""
        self._release_requested = True

    def _released(self) -> None:
        self.plant = self._make_plant()
        self._start_t_s = self.plant.t_s
        self.held = self._release_requested = False

    def classify(self, packet: ServoPacket) -> str:
        """NEW_FRAME, RESEND or RESTART for a packet, by its frame count against the last one."""
        if self._last_count is None or packet.frame_count > self._last_count:
            return NEW_FRAME
        return RESEND if packet.frame_count == self._last_count else RESTART

    def answer(self, packet: ServoPacket) -> bytes:
        """The reply to one servo packet, stepping the plant for a new frame only."""
        kind = self.classify(packet)
        if kind == RESEND:
            self.resends += 1
            return self._last_reply
        if kind == RESTART:
            self.restart()
        elif self._last_count is not None:
            self.skipped_frames += packet.frame_count - self._last_count - 1
        self._last_count = packet.frame_count
        return self._step(packet)

    def restart(self) -> None:
        """A fresh plant from ``make_plant``, timestamps from 0 again (SITL restarted)."""
        self.restarts += 1
        self.plant = self._make_plant()
        self._start_t_s = self.plant.t_s
        self.held_s = 0.0
        self._last_count = None

    def _step(self, packet: ServoPacket) -> bytes:
        """Command, advance by 1/frame_rate (s), record, reply; held: only SITL's clock advances."""
        if self.held and self._release_requested:
            self._released()
        if self.held:
            self.held_s += 1.0 / packet.frame_rate_hz
            self.frames += 1
            self._last_reply = state_reply(self.rest_state())
            return self._last_reply
        rudder_cmd_deg, propeller_cmd = self.outputs.commands(packet)
        self.plant.set_command(rudder_cmd_deg, propeller_cmd)
        self.plant.advance(1.0 / packet.frame_rate_hz)
        self.frames += 1
        state = self.sitl_state()
        record = FrameRecord(packet.frame_count, state.timestamp_s, rudder_cmd_deg, propeller_cmd,
                             self.plant.truth(), state)
        self.latest = record
        if self.on_frame is not None:
            self.on_frame(record)
        self._last_reply = state_reply(state)
        return self._last_reply

    def sitl_state(self) -> SitlState:
        """The plant's state now as SITL's (sim.sitl.protocol.sitl_state), with u̇, v̇ (m/s²) of the
        plant's state derivative at the actual rudder and propeller, the position mapped by
        ``position_for_sitl`` when given."""
        s = self.plant.state
        derivative = self.plant.state_derivative(s.psi_rad, s.u_m_s, s.v_m_s, s.r_rad_s,
                                                 math.radians(s.rudder_deg), s.propeller)
        north_m, east_m = s.north_m, s.east_m
        if self.position_for_sitl is not None:
            north_m, east_m = self.position_for_sitl(north_m, east_m)
        return sitl_state(self.timestamp_s, north_m, east_m, s.psi_rad, s.u_m_s, s.v_m_s, s.r_rad_s,
                          derivative[3], derivative[4])

    def rest_state(self) -> SitlState:
        """The plant where it lies, at rest (the hold's reply): no velocity, rate or acceleration."""
        s = self.plant.state
        north_m, east_m = s.north_m, s.east_m
        if self.position_for_sitl is not None:
            north_m, east_m = self.position_for_sitl(north_m, east_m)
        return sitl_state(self.timestamp_s, north_m, east_m, s.psi_rad, 0.0, 0.0, 0.0, 0.0, 0.0)
