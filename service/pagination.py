"""Opaque page cursors for the list endpoints, shared by every domain (buildings, trajectory jobs).

A cursor is the base64url text (no padding) of where the next page starts: a building id, or
``seq:<n>`` for jobs. Only a cursor this service could have handed out is accepted; anything
else is a 422 naming ``query.cursor``, never a query reaching the database.
"""

from __future__ import annotations

import base64
import re

from service.problems import ProblemError

# A job cursor is the sequence number of the last job on its page (SQLite's 64-bit rowid).
SEQ_CURSOR_PATTERN = r"seq:[1-9][0-9]{0,17}"


def encode_cursor(text: str) -> str:
    """An opaque page cursor for ``text`` (base64url without padding)."""
    return base64.urlsafe_b64encode(text.encode()).decode().rstrip("=")


def decode_cursor(cursor: str, pattern: str) -> str:
    """The text of a cursor this service handed out (``pattern`` matches it whole), else a 422 naming ``query.cursor``.

    Only the canonical encoding of a well-formed text is one: ``!!!`` listed every building, and a
    job cursor of 27 digits reached SQLite and a 500.
    """
    try:
        text = base64.urlsafe_b64decode(cursor + "=" * (-len(cursor) % 4)).decode()
    except (ValueError, UnicodeDecodeError) as error:  # binascii.Error is a ValueError
        raise invalid_cursor(cursor) from error
    if re.fullmatch(pattern, text) is None or encode_cursor(text) != cursor:
        raise invalid_cursor(cursor)
    return text


def encode_seq_cursor(seq: int) -> str:
    """The cursor of a page of jobs that starts below ``seq``."""
    return encode_cursor(f"seq:{seq}")


def decode_seq_cursor(cursor: str) -> int:
    """The sequence number of a job cursor this service handed out, else a 422 naming ``query.cursor``."""
    return int(decode_cursor(cursor, SEQ_CURSOR_PATTERN).removeprefix("seq:"))


def invalid_cursor(cursor: str) -> ProblemError:
    """422 for a cursor this service did not hand out."""
    return ProblemError(
        422,
        "validation-error",
        "Request validation failed",
        f"query.cursor: '{cursor}' is not a cursor this service returned",
        errors=[
            {"location": "query.cursor", "loc": ["query", "cursor"], "message": "not a cursor this service returned", "type": "value_error"}
        ],
    )
