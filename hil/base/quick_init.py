"""A cheaper ``__init__`` for a frozen, slotted dataclass, with everything else of it unchanged.

A frozen dataclass's generated ``__init__`` sets each field with ``object.__setattr__(self, name,
value)`` (its own ``__setattr__`` refuses), which looks the slot up by name on every call: about
three times the cost of writing the slot through its descriptor, and the tick builds several
such values (the plausibility verdicts, hil/core/verdict.py, frozen because the shared USABLE must
not change). A value that need not be frozen is cheaper still as a plain slotted dataclass, whose
``__init__`` assigns (the samples, the estimate, the guidance, the step's result: half the cost).
``quick_init`` replaces only ``__init__``, with one that writes each slot through the slot's own
descriptor, in field order, with the same parameters and defaults. The class stays frozen (setting
a field still raises ``FrozenInstanceError``), hashable, comparable, and ``dataclasses.replace``,
``fields`` and pickling work as before.
"""
from __future__ import annotations

import dataclasses


def quick_init(cls: type) -> type:
    """Give the frozen, slotted dataclass cls an __init__ that writes its slots directly."""
    params = getattr(cls, "__dataclass_params__", None)
    if params is None or not params.frozen or "__slots__" not in cls.__dict__:
        raise TypeError(f"{cls.__name__} is not a frozen dataclass with slots")
    if hasattr(cls, "__post_init__"):
        raise TypeError(f"{cls.__name__} has a __post_init__ that quick_init would skip")
    namespace: dict[str, object] = {}
    arguments, body = [], []
    for field in dataclasses.fields(cls):
        if not field.init or field.default_factory is not dataclasses.MISSING:
            raise TypeError(f"{cls.__name__}.{field.name}: quick_init takes plain fields only")
        namespace[f"_set_{field.name}"] = cls.__dict__[field.name].__set__
        if field.default is dataclasses.MISSING:
            arguments.append(field.name)
        else:
            namespace[f"_default_{field.name}"] = field.default
            arguments.append(f"{field.name}=_default_{field.name}")
        body.append(f"    _set_{field.name}(self, {field.name})")
    source = f"def __init__(self, {', '.join(arguments)}):\n" + "\n".join(body or ["    pass"])
    exec(source, namespace)  # noqa: S102 - the source is built above from the field names only
    init = namespace["__init__"]
    init.__qualname__ = f"{cls.__qualname__}.__init__"
    init.__doc__ = cls.__init__.__doc__
    cls.__init__ = init
    return cls
