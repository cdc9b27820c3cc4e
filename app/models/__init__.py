"""SQLAlchemy 2 ORM models; the schema itself is owned by :mod:`app.migrations`."""

from app.models.analysis import Analysis, Correction
from app.models.audit import AuditEvent
from app.models.base import Base, utcnow
from app.models.batch_run import BatchRun, BatchRunRow
from app.models.idempotency import IdempotencyKey
from app.models.patient import SEXES, SIDES, Patient
from app.models.throttle import LoginThrottle
from app.models.user import ROLES, ApiKey, User, username_key

__all__ = [
    "Analysis",
    "ApiKey",
    "AuditEvent",
    "BatchRun",
    "BatchRunRow",
    "Correction",
    "IdempotencyKey",
    "LoginThrottle",
    "Base",
    "Patient",
    "ROLES",
    "SEXES",
    "SIDES",
    "User",
    "username_key",
    "utcnow",
]
