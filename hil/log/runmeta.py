"""MCAP metadata that every run writes: the mission (its TOML text) and the software version."""
from __future__ import annotations

import platform

from hil import __version__
from hil.config.mission import Mission


def run_metadata(mission: Mission, mode: str, epoch_ns: int,
                 extra: dict[str, dict[str, str]] | None = None) -> dict[str, dict[str, str]]:
    """epoch_ns: epoch time of t_s = 0 on the run's clock (log_time = epoch_ns + t_s in ns).
    extra: more metadata records by name (a batch case adds "batch": sweep file, case, axes)."""
    return {
        "mission": {"name": mission.name, "source_path": mission.source_path,
                    "toml": mission.source_text, "controller": mission.controller,
                    "estimator": mission.estimator, "rate_hz": repr(mission.rate_hz),
                    "legs_total": str(mission.route.legs_total)},
        "software": {"name": "bluelady-hil", "version": __version__,
                     "python": platform.python_version()},
        "run": {"mode": mode, "epoch_ns": str(epoch_ns)},
        **(extra or {}),
    }
