"""hil.base.quick_init: the frozen values built every tick (the verdicts) keep every behaviour of a
frozen dataclass."""
from __future__ import annotations

import dataclasses
import pickle
from dataclasses import dataclass

import pytest

from hil.base.quick_init import quick_init
from hil.core.verdict import USABLE, Reason, Verdict


@quick_init
@dataclass(frozen=True, slots=True)
class Pair:
    first: float
    second: float = 2.0
    label: str | None = None


def test_fields_and_defaults_are_set_in_order():
    assert (Pair(1.0).first, Pair(1.0).second, Pair(1.0).label) == (1.0, 2.0, None)
    assert Pair(second=3.0, first=1.0) == Pair(1.0, 3.0)
    assert Verdict(False, Reason.JUMP, "far").text == "far"
    with pytest.raises(TypeError):
        Pair()


def test_the_values_stay_frozen_hashable_replaceable_and_picklable():
    verdict = Verdict(False, Reason.AREA, "outside", local_m=(1.0, 2.0))
    with pytest.raises(dataclasses.FrozenInstanceError):
        USABLE.usable = False
    with pytest.raises(dataclasses.FrozenInstanceError):
        verdict.text = ""
    assert hash(verdict) == hash(Verdict(False, Reason.AREA, "outside", local_m=(1.0, 2.0)))
    assert dataclasses.replace(verdict, usable=True) == Verdict(True, Reason.AREA, "outside",
                                                                local_m=(1.0, 2.0))
    assert pickle.loads(pickle.dumps(verdict)) == verdict
    assert repr(Pair(1.0)) == "Pair(first=1.0, second=2.0, label=None)"
    assert Pair.__init__.__qualname__ == "Pair.__init__"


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
