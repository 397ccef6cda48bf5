"""hil/base/frames.py: the conversions whose hot paths write wrap_deg out give wrap_deg's floats."""
from __future__ import annotations

import math
import random

import pytest

from hil.base.frames import LocalFrame, wrap_deg


@pytest.mark.parametrize("origin_lon_deg", [19.5, 179.999, -179.999, 0.0])
def test_to_geodetic_wraps_the_longitude_as_wrap_deg_does(origin_lon_deg: float) -> None:
    frame = LocalFrame(53.6, origin_lon_deg)
    rng = random.Random(11)
    for _ in range(2000):
        north_m, east_m = rng.uniform(-5000.0, 5000.0), rng.uniform(-5000.0, 5000.0)
        lat_deg, lon_deg = frame.to_geodetic(north_m, east_m)
        assert lat_deg == 53.6 + math.degrees(north_m / frame._m_per_rad_north)
        assert lon_deg == wrap_deg(origin_lon_deg + math.degrees(east_m / frame._m_per_rad_east))
        assert -180.0 < lon_deg <= 180.0
