"""Authentication: HELLO.auth = HMAC-SHA256(token, nonce) over the server's fresh nonce."""
from __future__ import annotations

import hashlib
import hmac

NONCE_SIZE = 16
TOKEN_WHITESPACE = " \t\n\v\f\r"  # SPEC.md §6.1: only ASCII whitespace surrounds a token


def strip_token(text: str) -> str:
    """The token in `text` (a variable or a file's content): surrounding ASCII whitespace off."""
    return text.strip(TOKEN_WHITESPACE)


def auth_tag(token: bytes, nonce: bytes) -> bytes:
    return hmac.new(token, nonce, hashlib.sha256).digest()


def verify(token: bytes | None, nonce: bytes, tag: bytes | None) -> bool:
    """True when no token is configured, or the tag proves knowledge of it (constant time)."""
    if token is None:
        return True
    return tag is not None and hmac.compare_digest(auth_tag(token, nonce), tag)
