"""Settings of the application, read once from the environment (prefix ``HIPSTRESS_``).

Every setting has a safe default for a single-machine installation: an embedded SQLite
database and a generated secret key, both under ``./var/``. One variable,
``HIPSTRESS_DATABASE_URL``, switches to PostgreSQL
(``postgresql+psycopg://user@host:5432/db``).
"""

from __future__ import annotations

import os
import secrets
from functools import lru_cache
from pathlib import Path
from typing import Literal

from pydantic import Field, field_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

__all__ = ["Settings", "get_settings", "BASE_DIR"]

#: Repository / installation root holding ``templates/`` and ``static/``.
BASE_DIR = Path(__file__).resolve().parents[2]


class Settings(BaseSettings):
    """Runtime configuration; each field maps to ``HIPSTRESS_<FIELD>``."""

    model_config = SettingsConfigDict(env_prefix="HIPSTRESS_", extra="ignore")

    environment: Literal["development", "production", "test"] = "development"
    data_dir: Path = Field(default=Path("var"), description="writable directory for DB and secrets")
    database_url: str = Field(default="sqlite:///./var/hipstress.db", description="SQLAlchemy URL")
    secret_key: str | None = Field(
        default=None, description="cookie signing key; generated and kept in data_dir if unset")
    admin_password: str | None = Field(
        default=None, description="password of the first administrator (else a one-time one)")
    session_max_age_s: int = Field(default=8 * 3600, ge=60, description="browser session [s]")
    cookie_secure: bool = False
    log_level: str = "INFO"
    log_json: bool = True
    templates_dir: Path = BASE_DIR / "templates"
    static_dir: Path = BASE_DIR / "static"

    @field_validator("database_url")
    @classmethod
    def _no_plain_postgres_driver(cls, v: str) -> str:
        # SQLAlchemy's bare "postgresql://" means psycopg2, which we do not ship.
        if v.startswith("postgresql://") or v.startswith("postgres://"):
            return "postgresql+psycopg://" + v.split("://", 1)[1]
        return v

    @property
    def is_sqlite(self) -> bool:
        """Whether the database is SQLite."""
        return self.database_url.startswith("sqlite")

    def resolved_secret_key(self) -> str:
        """The cookie signing key: the configured one, else one generated on first use
        and stored (mode 0600) in ``data_dir/secret_key`` so sessions survive a restart.

        In production a configured key of at least 32 characters is required.
        """
        if self.secret_key:
            if self.environment == "production" and len(self.secret_key) < 32:
                raise ValueError("HIPSTRESS_SECRET_KEY must have at least 32 characters")
            return self.secret_key
        path = self.data_dir / "secret_key"
        if path.exists():
            return path.read_text().strip()
        if self.environment == "production":
            raise ValueError("set HIPSTRESS_SECRET_KEY in production")
        if not self.data_dir.exists():
            self.data_dir.mkdir(mode=0o700, parents=True)
            os.chmod(self.data_dir, 0o700)  # mkdir's mode is reduced by the umask
        key = secrets.token_urlsafe(48)
        # Created 0600 atomically (O_EXCL), so the key is never readable by others.
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
        with os.fdopen(fd, "w") as f:
            f.write(key)
        return key


@lru_cache
def get_settings() -> Settings:
    """The process-wide settings (read from the environment on first call)."""
    return Settings()
