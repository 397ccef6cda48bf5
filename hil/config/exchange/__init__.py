"""Routes in the formats operators plan with: QGroundControl ``.plan``, QGC WPL 110 ``.waypoints``
(Mission Planner, QGroundControl) and GPX 1.1 routes and tracks, to and from our mission TOML.

One module per format (``plan``, ``waypoints``, ``gpx``), each with ``read(path, text, defaults) ->
GeoRoute`` and ``write(route, origin) -> str``; ``mission_items`` interprets the MAVLink mission
items the two MAVLink formats share; ``formats`` picks the module for a file; ``georoute`` holds the
format-free route and its conversion to and from a :class:`hil.config.mission.Mission`.
docs/mission.md ("Routes from planning tools") documents the rules.
"""
