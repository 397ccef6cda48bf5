"""hil/log/json_message.py: what the log's JSON holds, and that it reads back as written."""
from __future__ import annotations

import json
import math

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from hil.log.json_message import decode_message, encode_message

FINITE = st.floats(allow_nan=False, allow_infinity=False)
VALUES = st.recursive(st.none() | st.booleans() | st.integers(-2**63, 2**63 - 1) | FINITE
                      | st.text(max_size=20),
                      lambda inner: st.lists(inner, max_size=4)
                      | st.dictionaries(st.text(max_size=8), inner, max_size=4), max_leaves=20)


@given(st.dictionaries(st.text(max_size=8), VALUES, max_size=6))
def test_every_message_reads_back_as_the_standard_library_reads_it(message):
    data = encode_message(message)
    assert json.loads(data) == message
    assert decode_message(data) == message


def test_floats_read_back_exactly_and_nan_is_null():
    for value in (0.1, 1e-7, 6.311527037909628e-07, 1e16, -0.0, 5e-324, 1.7976931348623157e308):
        assert json.loads(encode_message({"x": value}))["x"] == value
    assert encode_message({"a": math.nan, "b": math.inf, "c": -math.inf}) == b'{"a":null,"b":null,"c":null}'


def test_numpy_scalars_are_their_values():
    data = encode_message({"f": np.float64(1.5), "i": np.int64(-3), "b": np.bool_(True)})
    assert json.loads(data) == {"f": 1.5, "i": -3, "b": True}


def test_logs_written_by_the_standard_library_with_nan_still_read():
    old = json.dumps({"x_m": math.nan, "y_m": 2.0}).encode()
    assert old == b'{"x_m": NaN, "y_m": 2.0}'
    read = decode_message(old)
    assert math.isnan(read["x_m"]) and read["y_m"] == 2.0
