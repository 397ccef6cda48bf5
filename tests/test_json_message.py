"""hil/log/json_message.py: what the log's JSON holds, and that it reads back as written."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from hil.log.contract import foxglove_time
from hil.log.json_message import (
    decode_message,
    encode_batch,
    encode_message,
    encode_until_refused,
    split_batch,
)
from hil.log.mcaplog import with_timestamp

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


MESSAGES = st.lists(st.dictionaries(st.text(max_size=8), VALUES, max_size=6)
                    | st.just({"g": '{"a":[{},{"b":1}]},{'}) | st.just({"l": [{}, {"x": 1.5}]}),
                    max_size=8)


@given(MESSAGES)
def test_a_batch_splits_into_the_bytes_each_message_encodes_to(messages):
    """encode_batch's one call and split_batch's split, or its fallback where a message holds
    the text between two objects ("},{"), against each message encoded alone."""
    alone = [encode_message(message) for message in messages]
    assert split_batch(encode_batch(tuple(messages)), len(messages)) == alone


def test_a_batch_with_a_message_that_is_no_dict_is_encoded_one_by_one():
    messages = ([{}, {"a": 1}], {"b": 2}, 5)
    encoded = encode_batch(messages)
    assert encoded == [b'[{},{"a":1}]', b'{"b":2}', b"5"]
    assert split_batch(encoded, 3) == encoded


def test_the_first_message_that_cannot_be_encoded_is_refused():
    messages = ({"a": 1}, {"b": b"bytes"}, {"c": 3})
    with pytest.raises(TypeError, match="bytes"):
        encode_batch(messages)
    encoded, refused = encode_until_refused(messages)
    assert encoded == [b'{"a":1}'] and isinstance(refused, TypeError)
    assert encode_until_refused(messages[:1]) == ([b'{"a":1}'], None)


@given(st.dictionaries(st.text(max_size=10), VALUES, max_size=5)
       | st.just({}) | st.just({"timestamp": 3, "x": 1.0}), st.integers(-2**62, 2**62))
def test_the_timestamp_put_in_front_of_a_messages_json_is_the_dicts(message, log_time_ns):
    expected = encode_message({"timestamp": foxglove_time(log_time_ns), **message})
    assert with_timestamp(encode_message(message), log_time_ns) == expected


def test_a_timestamp_for_what_is_no_json_object_raises_as_the_dict_display_does():
    with pytest.raises(TypeError, match="'list' object is not a mapping"):
        with_timestamp(encode_message([1, 2]), 0)
