"""Page cursors: they round-trip, and anything the service did not hand out is a 422 naming ``query.cursor``."""

from __future__ import annotations

import base64

import pytest

from service.models import BUILDING_ID_PATTERN
from service.pagination import decode_cursor, decode_seq_cursor, encode_cursor, encode_seq_cursor
from service.problems import ProblemError


def _b64(text: str, *, padded: bool = False) -> str:
    encoded = base64.urlsafe_b64encode(text.encode()).decode()
    return encoded if padded else encoded.rstrip("=")


def _assert_invalid(call, cursor: str) -> None:
    with pytest.raises(ProblemError) as caught:
        call(cursor)
    body = caught.value.body
    assert body["status"] == 422 and body["type"].endswith("validation-error")
    assert [error["location"] for error in body["errors"]] == ["query.cursor"]
    assert cursor in body["detail"]


@pytest.mark.parametrize("text", ["scenario-1", "b", "a" * 64])
def test_a_building_cursor_round_trips_unpadded(text):
    cursor = encode_cursor(text)
    assert "=" not in cursor
    assert decode_cursor(cursor, BUILDING_ID_PATTERN) == text


@pytest.mark.parametrize("seq", [1, 42, 10**17])
def test_a_job_cursor_round_trips(seq):
    assert decode_seq_cursor(encode_seq_cursor(seq)) == seq


@pytest.mark.parametrize(
    "cursor",
    [
        "!!!",  # not base64
        "AAAA",  # a NUL byte
        _b64("../etc"),  # no building id
        _b64("scenario-1", padded=True),  # padded: not the canonical encoding
        _b64("scenario 1"),  # text that is not an id
    ],
)
def test_a_malformed_or_non_canonical_building_cursor_is_a_422_naming_query_cursor(cursor):
    _assert_invalid(lambda value: decode_cursor(value, BUILDING_ID_PATTERN), cursor)


@pytest.mark.parametrize("text", ["seq:0", "seq:01", "seq:-1", "seq:" + "9" * 27, "7", "seq:1 "])
def test_a_job_cursor_of_another_shape_is_a_422_naming_query_cursor(text):
    _assert_invalid(decode_seq_cursor, _b64(text))


def test_a_non_canonical_encoding_of_a_good_job_cursor_is_refused():
    good = encode_seq_cursor(3)
    assert good != _b64("seq:3", padded=True)
    _assert_invalid(decode_seq_cursor, _b64("seq:3", padded=True))
