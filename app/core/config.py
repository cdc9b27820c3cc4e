"""Settings of the application, read once from the environment (prefix ``HIPSTRESS_``).

Every setting has a safe default for a single-machine installation: an embedded SQLite
database and a generated secret key, both under ``./var/``. One variable,
``HIPSTRESS_DATABASE_URL``, switches to PostgreSQL
(``postgresql+psycopg://user@host:5432/db``).
"""

from __future__ import annotations

import os
import secrets
from dataclasses import dataclass
from datetime import timedelta
from functools import lru_cache
from pathlib import Path
from typing import Literal
from zoneinfo import ZoneInfo, ZoneInfoNotFoundError

from pydantic import Field, field_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

from app.core.resources import asset_dir

__all__ = ["Settings", "get_settings", "BASE_DIR", "LoginPolicy", "zone_named"]

#: The folder holding ``templates/`` and ``static/`` (the installed package's
#: ``app/_assets`` or the source checkout, :mod:`app.core.resources`).
BASE_DIR = asset_dir("static").parent


def zone_named(name: str) -> ZoneInfo:
    """The IANA zone ``name``.

    Raises
    ------
    ValueError
        When ``name`` is not a time zone known to this system (message names the
        setting and gives an example).
    """
    try:
        return ZoneInfo(name.strip())
    except (ZoneInfoNotFoundError, ValueError, OSError) as exc:
        raise ValueError(f"HIPSTRESS_TIMEZONE: {name!r} is not a known time zone; give an "
                         "IANA name such as Europe/Ljubljana or UTC") from exc


@dataclass(frozen=True)
class LoginPolicy:
    """Limits of the login lock-out (:mod:`app.services.throttle`)."""

    account_failures: int = 5
    account_window: timedelta = timedelta(minutes=15)
    account_lockout: timedelta = timedelta(minutes=15)
    address_failures: int = 20
    address_window: timedelta = timedelta(minutes=1)
    address_lockout: timedelta = timedelta(minutes=5)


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
    cookie_secure: bool | None = Field(
        default=None, description="mark the session cookie Secure (sent over HTTPS "
        "only); default: on when environment is production, else off")
    hsts: bool | None = Field(
        default=None, description="send Strict-Transport-Security (default: when the "
        "session cookie is Secure, i.e. the site is served over HTTPS)")
    login_max_failures: int = Field(default=5, ge=1, description="failed logins per "
                                    "account within login_window_s before a lock-out")
    login_window_s: int = Field(default=15 * 60, ge=1)
    login_lockout_s: int = Field(default=15 * 60, ge=1, description="account lock-out [s]")
    login_address_max_failures: int = Field(default=20, ge=1, description="failed logins "
                                            "per client address within a minute")
    login_address_lockout_s: int = Field(default=5 * 60, ge=1)
    forwarded_allow_ips: str | None = Field(
        default=None, min_length=1,
        description="addresses (comma-separated IPs or networks) of the reverse proxies "
                    "whose X-Forwarded-For / X-Forwarded-Proto are trusted; unset: the "
                    "headers are ignored and the connection's peer is the client (behind "
                    "a proxy every login would then count for the proxy's address)")
    login_hash_queue_timeout_s: float = Field(default=30.0, gt=0, description="longest wait "
                                              "for a password-hashing slot [s]")
    api_key_cache_s: float = Field(
        default=5.0, ge=0, le=60, description="how long [s] a process may keep using an "
        "API key's user without looking it up again: a revoked key or deactivated "
        "account is refused at once by the process that revoked it and within this "
        "time by every other process; 0 looks the key up on every request")
    pdf_workers: int = Field(
        default=1, ge=0, le=8, description="worker processes that draw the reports' stress "
        "maps and write their PDFs (app.services.pdf_pool), so that a report does not "
        "stall the server's other requests; each holds WeasyPrint, matplotlib and fonts "
        "(≈ 100 MB); 0 makes them in the server process")
    log_level: str = "INFO"
    log_json: bool = True
    fhir_identifier_system: str = Field(
        default="urn:hipstress:patient-identifier", min_length=1,
        description="FHIR Identifier.system of the patient identifier (the hospital's MRN "
                    "namespace, e.g. urn:oid:... or https://hospital.example/mrn)")
    timezone: str | None = Field(
        default=None, description="IANA time zone in which pages, reports and PDFs show "
        "times, e.g. Europe/Ljubljana (stored times stay UTC); unset: the server's zone")
    institution: str | None = Field(
        default=None, max_length=200, description="institution named in the head of "
        "every report and PDF, e.g. University Medical Centre Ljubljana")
    department: str | None = Field(
        default=None, max_length=200, description="department under the institution, "
        "e.g. Department of Orthopaedic Surgery")
    public_url: str | None = Field(
        default=None, min_length=1, max_length=500,
        description="the address clients reach this installation at "
                    "(https://hipstress.hospital.example/): the base of FHIR identifiers "
                    "and urn:uuid names, which must not follow a request's Host header; "
                    "unset: urn:hipstress:local/ (stable, but not a resolvable address)")
    templates_dir: Path = Field(default_factory=lambda: asset_dir("templates"))
    static_dir: Path = Field(default_factory=lambda: asset_dir("static"))

    @field_validator("database_url")
    @classmethod
    def _no_plain_postgres_driver(cls, v: str) -> str:
        # SQLAlchemy's bare "postgresql://" means psycopg2, which we do not ship.
        if v.startswith("postgresql://") or v.startswith("postgres://"):
            return "postgresql+psycopg://" + v.split("://", 1)[1]
        return v

    @field_validator("public_url")
    @classmethod
    def _plain_http_url(cls, v: str | None) -> str | None:
        if v is None:
            return None
        from urllib.parse import urlsplit

        v = v.strip()
        parts = urlsplit(v)
        if (parts.scheme not in ("http", "https") or not parts.netloc or parts.query
                or parts.fragment or any(c <= " " or c == "\x7f" for c in v)):
            raise ValueError("HIPSTRESS_PUBLIC_URL must be an http:// or https:// address "
                             "without query, fragment or blanks, e.g. "
                             "https://hipstress.hospital.example/")
        return v if v.endswith("/") else v + "/"

    @property
    def fhir_base_url(self) -> str:
        """Base of FHIR identifiers and references (ends with ``/``): ``public_url``, or a
        fixed URN when it is unset — never the Host of a request."""
        return self.public_url or "urn:hipstress:local/"

    @field_validator("timezone")
    @classmethod
    def _known_zone(cls, v: str | None) -> str | None:
        # refused at start-up, not at the first page that shows a time
        if v is None or not v.strip():
            return None
        zone_named(v)
        return v.strip()

    @field_validator("institution", "department")
    @classmethod
    def _one_line(cls, v: str | None) -> str | None:
        v = " ".join(v.split()) if v else None  # a name on one line, no stray blanks
        return v or None

    def login_policy(self) -> LoginPolicy:
        """The lock-out limits."""
        return LoginPolicy(account_failures=self.login_max_failures,
                      account_window=timedelta(seconds=self.login_window_s),
                      account_lockout=timedelta(seconds=self.login_lockout_s),
                      address_failures=self.login_address_max_failures,
                      address_window=timedelta(minutes=1),
                      address_lockout=timedelta(seconds=self.login_address_lockout_s))

    @property
    def secure_cookies(self) -> bool:
        """Whether the session cookie is Secure: ``cookie_secure``, by default on in
        production (served over HTTPS) and off otherwise."""
        if self.cookie_secure is None:
            return self.environment == "production"
        return self.cookie_secure

    @property
    def send_hsts(self) -> bool:
        """Whether responses carry Strict-Transport-Security: ``hsts``, by default
        whenever the session cookie is Secure."""
        return self.secure_cookies if self.hsts is None else self.hsts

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
