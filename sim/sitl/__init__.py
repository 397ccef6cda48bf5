"""ArduPilot SITL in the loop on the Blue Lady: the plant served as SITL's JSON physics (issue 23).

- :mod:`sim.sitl.protocol` — the JSON backend's wire: the servo packet in, the state reply out, and
  the one conversion from the plant's frame to SITL's (written once, tested);
- :mod:`sim.sitl.outputs` — the firmware's servo outputs (SERVOn_FUNCTION/MIN/TRIM/MAX/REVERSED,
  read from a parameter file) → rudder angle and propeller command of the plant;
- :mod:`sim.sitl.physics` — the lockstep: one plant step per new frame, resends answered again,
  a restarted firmware restarts the plant (no sockets, testable without the binary);
- :mod:`sim.sitl.server` — the UDP loop serving the physics to one SITL, on its own thread;
- :mod:`sim.sitl.firmware` — where the binary comes from (``ARDUPILOT_SITL``), the ardurover process
  (scratch directory, instance ports, ended with SIGTERM then SIGKILL, never outliving its parent)
  and the private network namespace a whole session can run in.

``blue-lady.parm`` beside these is the firmware's parameter file for the Blue Lady (a starting point).
"""
