"""Several instances started at the same moment on one empty PostgreSQL database all come
up: the migrations run under an advisory lock (app/migrations/env.py) and the loser of
the race for the first administrator finds the winner's account (app/cli/server.py)."""

from __future__ import annotations

import os
import subprocess
import time
from pathlib import Path

import httpx
import pytest

from tests.conftest import HIPSTRESS, PG_ADMIN_URL, ROOT, free_port, need_postgres, new_pg_schema

pytestmark = [pytest.mark.postgres, pytest.mark.slow]


def _env(url: str, data_dir: Path) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("HIPSTRESS_")}
    env.update({"HIPSTRESS_DATABASE_URL": url, "HIPSTRESS_DATA_DIR": str(data_dir),
                "HIPSTRESS_SECRET_KEY": "s" * 48, "HIPSTRESS_PDF_WORKERS": "0",
                "PYTHONPATH": os.pathsep.join(p for p in (str(ROOT), env.get("PYTHONPATH"))
                                              if p)})
    return env


def _healthy(url: str, proc: subprocess.Popen[bytes], timeout: float = 120) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and proc.poll() is None:
        try:
            if httpx.get(url + "/readyz", timeout=2).status_code == 200:
                return True
        except httpx.HTTPError:
            pass
        time.sleep(0.2)
    return False


def test_two_instances_started_together_on_an_empty_database_both_come_up(
        tmp_path: Path) -> None:
    need_postgres()
    schema = new_pg_schema()
    procs: list[tuple[str, subprocess.Popen[bytes], Path]] = []
    try:
        for i in (1, 2):
            data = tmp_path / f"instance{i}"
            data.mkdir()
            port = free_port()
            log = open(data / "log", "wb")  # noqa: SIM115 - handed to the subprocess
            procs.append((f"http://127.0.0.1:{port}", subprocess.Popen(
                [HIPSTRESS, "serve", "--port", str(port)], env=_env(schema.url, data),
                cwd=data, stdout=log, stderr=subprocess.STDOUT), data))
            log.close()
        for url, proc, data in procs:
            assert _healthy(url, proc), (data / "log").read_text(errors="replace")
        # one administrator, one one-time password file (in the data directory of the
        # instance that created the account)
        files = [data / "admin-password" for _, _, data in procs
                 if (data / "admin-password").exists()]
        assert len(files) == 1
        for url, _, _ in procs:
            with httpx.Client(base_url=url) as c:
                page = c.get("/login")
                assert page.status_code == 200
        import psycopg

        with psycopg.connect(PG_ADMIN_URL) as conn:
            admins = conn.execute(f"SELECT count(*) FROM {schema.name}.users "
                                  "WHERE username = 'admin'")
            assert admins.fetchone() == (1,)
            version = conn.execute(f"SELECT version_num FROM {schema.name}.alembic_version")
            assert len(version.fetchall()) == 1
    finally:
        for _, proc, _ in procs:
            proc.terminate()
        for _, proc, _ in procs:
            try:
                proc.wait(15)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(5)
        schema.drop()
