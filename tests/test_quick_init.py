"""hil.base.quick_init: the frozen values built every tick keep every behaviour of a frozen dataclass."""
from __future__ import annotations

import dataclasses
import pickle
from dataclasses import dataclass

import pytest

from hil.base.quick_init import quick_init
from hil.base.samples import ActuatorCommand, PositionFix


def test_fields_and_defaults_are_set_in_order():
    fix = PositionFix(1.5, 53.6, 19.5, 2, 9, 0.9, 3600.0)
    assert (fix.t_s, fix.lat_deg, fix.quality, fix.altitude_msl_m, fix.geoid_separation_m) == (
        1.5, 53.6, 2, None, None)
    assert PositionFix(1.5, 53.6, 19.5, 2, 9, 0.9, 3600.0, geoid_separation_m=29.0).geoid_separation_m == 29.0
    assert ActuatorCommand(propeller_cmd=2.0, rudder_cmd_deg=1.0) == ActuatorCommand(1.0, 2.0)
    with pytest.raises(TypeError):
        ActuatorCommand(1.0)


def test_the_values_stay_frozen_hashable_replaceable_and_picklable():
    fix = PositionFix(1.5, 53.6, 19.5, 2, 9, 0.9, 3600.0)
    with pytest.raises(dataclasses.FrozenInstanceError):
        fix.lat_deg = 5.0
    assert hash(fix) == hash(PositionFix(1.5, 53.6, 19.5, 2, 9, 0.9, 3600.0))
    assert dataclasses.replace(fix, quality=4) == PositionFix(1.5, 53.6, 19.5, 4, 9, 0.9, 3600.0)
    assert pickle.loads(pickle.dumps(fix)) == fix
    assert repr(ActuatorCommand(1.0, 2.0)) == "ActuatorCommand(rudder_cmd_deg=1.0, propeller_cmd=2.0)"
    assert ActuatorCommand.__init__.__qualname__ == "ActuatorCommand.__init__"


def test_a_class_it_cannot_serve_is_refused():
    @dataclass(frozen=True)
    class NoSlots:
        x: float

    @dataclass(frozen=True, slots=True)
    class Checked:
        x: float

        def __post_init__(self) -> None:
            pass

    @dataclass(frozen=True, slots=True)
    class Factory:
        x: list = dataclasses.field(default_factory=list)

    for cls in (NoSlots, Checked, Factory):
        with pytest.raises(TypeError):
            quick_init(cls)
