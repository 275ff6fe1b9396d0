"""Whose work is it: the identity a browser keeps, and the optional access password (plain, no Streamlit).

The app is a web server an office shares. Each browser gets an identity of its own: a random
token (:func:`new_token`, 128 bits, never derived from anything guessable) kept in a cookie
of the app's origin. Its autosaves live in a folder named by a hash of the token
(:func:`owner_folder`), so the folder name on the server does not reveal the token, and a
browser sees and restores only the projects of its own token. A served app can also ask
for a password ($RECTIFY_APP_PASSWORD), compared in constant time.
"""

from __future__ import annotations

import hashlib
import hmac
import json
import os
import re
import secrets

__all__ = ["COOKIE", "new_token", "valid_token", "owner_folder", "cookie_script", "password_required", "password_ok"]

#: The cookie that keeps a browser's identity.
COOKIE = "rectify_owner"
#: How long a browser keeps its identity (seconds): a year, renewed on every visit.
COOKIE_MAX_AGE = 365 * 24 * 3600
_TOKEN = re.compile(r"[A-Za-z0-9_-]{22,64}")


def new_token() -> str:
    """A new browser identity: 16 random bytes, URL-safe base64 (22 characters)."""
    return secrets.token_urlsafe(16)


def valid_token(token) -> bool:
    """Whether ``token`` can be an identity this app made (anything else is replaced)."""
    return isinstance(token, str) and _TOKEN.fullmatch(token) is not None


def owner_folder(token: str) -> str:
    """The name of the identity's autosave folder: 32 hex digits of its SHA-256."""
    if not valid_token(token):
        raise ValueError("not a browser identity")
    return hashlib.sha256(token.encode("ascii")).hexdigest()[:32]


def cookie_script(token: str) -> str:
    """The HTML of a zero-height component that stores ``token`` in the app's cookie.

    The component's frame has the app's origin (Streamlit's html components are same-origin
    srcdoc frames), so ``document.cookie`` there is the app's. SameSite=Strict: no other
    site's request carries it."""
    if not valid_token(token):
        raise ValueError("not a browser identity")
    value = json.dumps(f"{COOKIE}={token}; max-age={COOKIE_MAX_AGE}; path=/; SameSite=Strict")
    return f"<script>document.cookie = {value};</script>"


def password_required() -> str | None:
    """The access password of a served app ($RECTIFY_APP_PASSWORD), None when there is none."""
    return os.environ.get("RECTIFY_APP_PASSWORD") or None


def password_ok(given, expected: str) -> bool:
    """Constant-time comparison of the typed password with the expected one."""
    return isinstance(given, str) and hmac.compare_digest(given.encode("utf-8"), expected.encode("utf-8"))
