"""List's page tokens: opaque to clients, and only the server's own are taken back."""

from __future__ import annotations

import base64
import json
import re

import pytest

from knowledge.messages import page_cursor, page_token
from ling.errors import InvalidArgument


def encoded(payload: object) -> str:
    return base64.urlsafe_b64encode(json.dumps(payload).encode()).decode().rstrip("=")


@pytest.mark.parametrize("after", ["e1", "3f2a9c0d1b7e", "ünïcode-id", "x" * 200])
def test_a_token_leads_back_to_its_cursor_and_is_url_safe(after: str) -> None:
    token = page_token(after)
    assert re.fullmatch(r"[A-Za-z0-9_-]+", token) and after not in token
    assert page_cursor(token) == after


def test_the_first_and_the_last_page_have_no_token() -> None:
    assert page_token("") == "" and page_cursor("") == ""


@pytest.mark.parametrize(
    "token",
    [
        "3f2a9c0d1b7e",  # a bare id, as tokens were before they became opaque
        "not base64!",
        "a",  # not a whole base64 quantum
        base64.urlsafe_b64encode(b"\xff\xfe").decode(),  # not UTF-8
        encoded(["e1"]),  # JSON, not an object
        encoded({"v": 2, "after": "e1"}),  # another version
        encoded({"after": "e1"}),
        encoded({"v": 1, "after": 7}),
        encoded({"v": 1, "after": ""}),
        encoded({"v": 1, "after": "a/b"}),  # not an id
        page_token("e1") + "=",  # padded: tokens are made without
    ],
)
def test_a_token_the_server_did_not_make_is_refused_naming_page_token(token: str) -> None:
    with pytest.raises(InvalidArgument) as refused:
        page_cursor(token)
    assert refused.value.field == "page_token"
