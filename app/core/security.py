"""Password hashing (Argon2id), API keys (random, stored as SHA-256) and CSRF tokens."""

from __future__ import annotations

import hashlib
import hmac
import secrets

from argon2 import PasswordHasher
from argon2.exceptions import InvalidHashError, VerificationError

__all__ = [
    "hash_password",
    "verify_password",
    "new_api_key",
    "hash_api_key",
    "api_key_prefix",
    "new_password",
    "new_csrf_token",
    "csrf_matches",
    "API_KEY_PREFIX",
]

_hasher = PasswordHasher()

#: Every key starts with this, so leaked keys are easy to recognise (secret scanners).
API_KEY_PREFIX = "hsk_"


def hash_password(password: str) -> str:
    """Argon2id hash of ``password`` (with its own salt)."""
    return _hasher.hash(password)


def verify_password(password_hash: str | None, password: str) -> bool:
    """Whether ``password`` matches ``password_hash`` (``None`` never matches)."""
    if not password_hash:
        return False
    try:
        return _hasher.verify(password_hash, password)
    except (VerificationError, InvalidHashError):
        return False


def new_password() -> str:
    """A random one-time password (about 96 bits)."""
    return secrets.token_urlsafe(12)


def new_api_key() -> str:
    """A new API key: prefix + 256 random bits, URL-safe."""
    return API_KEY_PREFIX + secrets.token_urlsafe(32)


def hash_api_key(key: str) -> str:
    """Hex SHA-256 of a key. Keys are long random strings, so a fast hash is safe."""
    return hashlib.sha256(key.encode()).hexdigest()


def api_key_prefix(key: str) -> str:
    """The first characters of a key, kept in clear to tell keys apart in lists."""
    return key[: len(API_KEY_PREFIX) + 6]


def new_csrf_token() -> str:
    """A random token for the session and the forms."""
    return secrets.token_urlsafe(24)


def csrf_matches(expected: str | None, given: str | None) -> bool:
    """Constant-time comparison of the session's and the form's CSRF tokens."""
    return bool(expected) and bool(given) and hmac.compare_digest(str(expected), str(given))
