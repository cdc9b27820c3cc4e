"""Domain errors of the services; mapped to HTTP status codes in one place
(:mod:`app.api.errors`)."""

from __future__ import annotations

__all__ = ["DomainError", "NotFound", "Forbidden", "Conflict", "InvalidInput",
           "PreconditionFailed"]


class DomainError(Exception):
    """Base class: a message safe to show to the user (no patient data)."""

    status_code = 400

    def __init__(self, message: str) -> None:
        super().__init__(message)
        self.message = message


class NotFound(DomainError):
    """The record does not exist or is not visible to this user (both look alike)."""

    status_code = 404


class Forbidden(DomainError):
    """The user's role does not allow this action."""

    status_code = 403


class Conflict(DomainError):
    """The action clashes with existing data (e.g. a duplicate MRN)."""

    status_code = 409


class InvalidInput(DomainError):
    """A value the schema cannot express as a range check (e.g. unknown user)."""

    status_code = 422

    def __init__(self, message: str, field: str | None = None) -> None:
        super().__init__(message)
        self.field = field


class PreconditionFailed(DomainError):
    """The record changed since the client read it (a stale ``If-Match``, → 412)."""

    status_code = 412
