"""Shared fixtures: databases (SQLite and PostgreSQL), a live server started with
``hipstress serve`` on a free loopback port, and Debian's chromium through Playwright.

PostgreSQL tests use a fresh schema per session on 127.0.0.1:5432 (database ``test``),
dropped afterwards. Tests needing PostgreSQL or chromium skip when they are missing,
unless ``HIPSTRESS_REQUIRE_POSTGRES`` / ``HIPSTRESS_REQUIRE_BROWSER`` is set: then they fail.
"""

from __future__ import annotations

import os
import re
import secrets
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import httpx
import pytest

ROOT = Path(__file__).resolve().parents[1]
HIPSTRESS = str(Path(sys.executable).with_name("hipstress"))
PG_ADMIN_URL = os.environ.get("HIPSTRESS_TEST_POSTGRES",
                              "postgresql://postgres@127.0.0.1:5432/test")
CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync"]

#: Published hip A (spec section 9, Daniel 2004) with a body mass of 70 kg.
HIP_A: dict[str, Any] = {
    "l_mm": 199.1, "c_mm": 60.9, "h_mm": 143.1, "z_mm": 60.6, "x_mm": 17.4,
    "r_mm": 22.5, "ce_deg": 32.0, "weight_kg": 70.0,
}
HIP_A_NECROSIS = {**HIP_A, "necrosis": {"theta_deg": 4.0, "phi_deg": 180.0, "size_deg": 28.0}}
#: Inputs inside their ranges whose pelvis the reduction model cannot balance (a negative
#: muscle-group tension): no force, so the one case besides out-of-range inputs refused.
NO_FORCE: dict[str, Any] = {**HIP_A, "l_mm": 250.0, "c_mm": 56.0, "h_mm": 186.0,
                            "z_mm": 25.0, "x_mm": 55.0}
PASSWORD = "test-password-1"
ADMIN_PASSWORD = "kestrel-hip-2026"


def _required(var: str) -> bool:
    return os.environ.get(var, "").strip() not in ("", "0", "false", "no")


def free_port() -> int:
    """A TCP port free on the loopback interface right now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def postgres_available() -> str | None:
    """``None`` when the PostgreSQL test server answers, else the reason."""
    try:
        import psycopg

        with psycopg.connect(PG_ADMIN_URL, connect_timeout=3) as conn:
            conn.execute("SELECT 1")
    except Exception as exc:  # noqa: BLE001 - any failure means "not available"
        return f"PostgreSQL at {PG_ADMIN_URL} unavailable: {exc}"
    return None


def need_postgres() -> None:
    """Skip (or fail, with HIPSTRESS_REQUIRE_POSTGRES) without PostgreSQL."""
    reason = postgres_available()
    if reason:
        if _required("HIPSTRESS_REQUIRE_POSTGRES"):
            pytest.fail(reason)
        pytest.skip(reason)


@dataclass
class PgSchema:
    """A fresh PostgreSQL schema; ``url`` puts it first on the search path."""

    name: str
    url: str

    def drop(self) -> None:
        import psycopg

        with psycopg.connect(PG_ADMIN_URL, autocommit=True) as conn:
            conn.execute(f'DROP SCHEMA IF EXISTS "{self.name}" CASCADE')


def new_pg_schema() -> PgSchema:
    """Create an empty schema ``hs_test_<random>`` in the test database."""
    import psycopg

    name = f"hs_test_{secrets.token_hex(6)}"
    with psycopg.connect(PG_ADMIN_URL, autocommit=True) as conn:
        conn.execute(f'CREATE SCHEMA "{name}"')
    base = PG_ADMIN_URL.replace("postgresql://", "postgresql+psycopg://", 1)
    return PgSchema(name, f"{base}?options=-csearch_path%3D{name}")


def make_database_url(backend: str, tmp: Path) -> tuple[str, PgSchema | None]:
    """A fresh, empty database of ``backend`` (``"sqlite"`` or ``"postgres"``)."""
    if backend == "sqlite":
        return f"sqlite:///{tmp / 'hipstress.db'}", None
    need_postgres()
    schema = new_pg_schema()
    return schema.url, schema


@dataclass
class LiveServer:
    """``hipstress serve`` in a subprocess, with accounts and API keys per role."""

    database_url: str
    data_dir: Path
    port: int = field(default_factory=free_port)
    keys: dict[str, str] = field(default_factory=dict)
    process: subprocess.Popen[bytes] | None = None
    log_path: Path | None = None
    extra_env: dict[str, str] = field(default_factory=dict)

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def env(self) -> dict[str, str]:
        env = {k: v for k, v in os.environ.items() if not k.startswith("HIPSTRESS_")}
        env.update({
            "HIPSTRESS_DATABASE_URL": self.database_url,
            "HIPSTRESS_DATA_DIR": str(self.data_dir),
            "HIPSTRESS_ADMIN_PASSWORD": ADMIN_PASSWORD,
            "HIPSTRESS_SECRET_KEY": "k" * 48,
            "HIPSTRESS_ENVIRONMENT": "test",
            # Every test client comes from 127.0.0.1: the per-address lock-out (20
            # failures a minute) would lock the whole session out. test_login_throttle
            # tests that limit on a server of its own.
            "HIPSTRESS_LOGIN_ADDRESS_MAX_FAILURES": "100000",
            # Serve this checkout's code even when the venv's editable install points at
            # another checkout (a git worktree); in a plain clone it is the same code.
            "PYTHONPATH": os.pathsep.join(p for p in (str(ROOT), env.get("PYTHONPATH"))
                                          if p),
        })
        env.update(self.extra_env)
        return env

    def seed(self) -> None:
        """Accounts ``clin`` / ``res`` (password :data:`PASSWORD`) and one API key per
        role, created through the services on the server's database."""
        from app.core.db import Database
        from app.services.users import create_api_key, create_user, ensure_admin

        db = Database(self.database_url)
        db.migrate()
        with db.session() as s:
            ensure_admin(s, ADMIN_PASSWORD)
            create_user(s, username="clin", role="clinician", password=PASSWORD)
            create_user(s, username="res", role="researcher", password=PASSWORD)
            for role in ("admin", "clinician", "researcher"):
                self.keys[role] = create_api_key(s, name=f"test-{role}", role=role).key
        db.dispose()

    def start(self, timeout: float = 120.0) -> None:
        self.log_path = self.data_dir / f"server-{self.port}.log"
        log = open(self.log_path, "ab")  # noqa: SIM115 - handed to the subprocess
        self.process = subprocess.Popen(
            [HIPSTRESS, "serve", "--port", str(self.port)], cwd=self.data_dir,
            env=self.env(), stdout=log, stderr=subprocess.STDOUT)
        log.close()
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.process.poll() is not None:
                raise RuntimeError(f"server exited:\n{self.log()}")
            try:
                if httpx.get(self.url + "/readyz", timeout=2).status_code == 200:
                    return
            except httpx.HTTPError:
                pass
            time.sleep(0.2)
        self.stop()
        raise RuntimeError(f"server did not become ready:\n{self.log()}")

    def stop(self) -> None:
        if self.process is not None and self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(15)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait(5)
        self.process = None

    def restart(self) -> None:
        self.stop()
        self.start()

    def log(self) -> str:
        return self.log_path.read_text(errors="replace") if self.log_path else ""

    def api(self, role: str = "clinician") -> httpx.Client:
        """An HTTP client authenticated with the API key of ``role``."""
        return httpx.Client(base_url=self.url, headers={"X-API-Key": self.keys[role]},
                            timeout=30)

    @contextmanager
    def browser_client(self, username: str = "clin",
                       password: str = PASSWORD) -> Iterator[httpx.Client]:
        """An HTTP client logged in through the login form (cookie session)."""
        with httpx.Client(base_url=self.url, timeout=30, follow_redirects=False) as c:
            token = csrf_from(c.get("/login").text)
            r = c.post("/login", data={"username": username, "password": password,
                                       "csrf_token": token, "next": "/"})
            assert r.status_code == 303, r.text
            yield c


def csrf_from(html: str) -> str:
    """The CSRF token of the first form in a page."""
    m = re.search(r'name="csrf_token" value="([^"]+)"', html)
    assert m, "no CSRF token in the page"
    return m.group(1)


BACKENDS = ["sqlite", pytest.param("postgres", marks=pytest.mark.postgres)]


@pytest.fixture(scope="session", params=BACKENDS)
def backend(request: pytest.FixtureRequest) -> str:
    """The database backend of the live server: ``"sqlite"`` or ``"postgres"``."""
    return str(request.param)


@contextmanager
def running_server(backend: str, tmp: Path,
                   extra_env: dict[str, str] | None = None) -> Iterator[LiveServer]:
    """A seeded server on a fresh database of ``backend`` in ``tmp`` (with the settings
    ``extra_env``), stopped (and its PostgreSQL schema dropped) on exit."""
    url, schema = make_database_url(backend, tmp)
    server = LiveServer(database_url=url, data_dir=tmp, extra_env=dict(extra_env or {}))
    try:
        server.seed()
        server.start()
        yield server
    finally:
        server.stop()
        if schema is not None:
            schema.drop()


@pytest.fixture(scope="session")
def live_server(backend: str, tmp_path_factory: pytest.TempPathFactory) -> Iterator[LiveServer]:
    """A running server on a fresh database of ``backend`` (shared by the session)."""
    with running_server(backend, tmp_path_factory.mktemp(f"live-{backend}")) as server:
        yield server


@pytest.fixture(scope="session")
def chromium_browser() -> Iterator[Any]:
    """Debian's chromium driven by Playwright (skips without it, unless required)."""
    if not Path(CHROMIUM).exists():
        msg = f"{CHROMIUM} not installed (apt-get install chromium)"
        if _required("HIPSTRESS_REQUIRE_BROWSER"):
            pytest.fail(msg)
        pytest.skip(msg)
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        try:
            yield browser
        finally:
            browser.close()
