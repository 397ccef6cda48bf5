"""hil/base/frames.py: the local frame's longitude wrapped to (−180, 180], across the antimeridian too."""
from __future__ import annotations

import math
import random

import pytest

from hil.base.frames import LocalFrame


@pytest.mark.parametrize("origin_lon_deg", [19.5, 179.999, -179.999, 0.0])
def test_to_geodetic_wraps_the_longitude(origin_lon_deg: float) -> None:
    frame = LocalFrame(53.6, origin_lon_deg)
    rng = random.Random(11)
    for _ in range(2000):
        north_m, east_m = rng.uniform(-5000.0, 5000.0), rng.uniform(-5000.0, 5000.0)
        lat_deg, lon_deg = frame.to_geodetic(north_m, east_m)
        assert lat_deg == 53.6 + math.degrees(north_m / frame._m_per_rad_north)
        unwrapped_deg = origin_lon_deg + math.degrees(east_m / frame._m_per_rad_east)
        assert math.remainder(lon_deg - unwrapped_deg, 360.0) == pytest.approx(0.0, abs=1e-9)
        assert -180.0 < lon_deg <= 180.0
