"""``hipstress users ...``, ``hipstress api-keys ...`` and the first start of
``hipstress serve`` (one-time administrator password), as subprocesses."""

from __future__ import annotations

import os
import re
import subprocess
import time
from pathlib import Path

import httpx

from tests.conftest import HIP_A, HIPSTRESS, ROOT, csrf_from, free_port


def _env(tmp: Path) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("HIPSTRESS_")}
    env["HIPSTRESS_DATABASE_URL"] = f"sqlite:///{tmp / 'cli.db'}"
    env["HIPSTRESS_DATA_DIR"] = str(tmp)
    # this checkout's code even when the venv's editable install points at another one
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(ROOT), env.get("PYTHONPATH")) if p)
    return env


def _run(tmp: Path, *args: str, stdin: str | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run([HIPSTRESS, *args], env=_env(tmp), cwd=tmp, input=stdin,
                          capture_output=True, text=True, timeout=60)


def test_users_and_api_keys(tmp_path: Path) -> None:
    r = _run(tmp_path, "users", "add", "anna", "--role", "clinician")
    assert r.returncode == 0, r.stderr
    pw = re.search(r"password: (\S+)", r.stdout)
    assert pw is not None
    assert _run(tmp_path, "users", "add", "anna").returncode == 2  # exists
    assert "already exists" in _run(tmp_path, "users", "add", "anna").stderr
    r = _run(tmp_path, "users", "add", "rex", "--role", "researcher", "--password-stdin",
             stdin="long-enough-pw\n")
    assert r.returncode == 0 and "password:" not in r.stdout
    assert _run(tmp_path, "users", "add", "bob", "--password-stdin",
                stdin="short\n").returncode == 2
    r = _run(tmp_path, "users", "reset", "anna")
    new_pw = re.search(r"password: (\S+)", r.stdout)
    assert r.returncode == 0 and new_pw is not None and new_pw.group(1) != pw.group(1)
    assert _run(tmp_path, "users", "reset", "nobody").returncode == 2
    listing = _run(tmp_path, "users", "list").stdout
    assert "anna\tclinician" in listing and "rex\tresearcher" in listing

    r = _run(tmp_path, "api-keys", "create", "--name", "his")
    assert r.returncode == 0
    key = r.stdout.strip()
    assert key.startswith("hsk_") and len(key) > 40
    assert _run(tmp_path, "api-keys", "create", "--name", "his").returncode == 2
    listing = _run(tmp_path, "api-keys", "list").stdout
    assert "his\t" in listing and "active" in listing and key not in listing

    # the key works over HTTP until it is revoked (the CLI is another process: without
    # the key cache the server refuses the key at once; with it, within its bound, which
    # tests/app/test_key_cache.py tests)
    port = free_port()
    env = _env(tmp_path) | {"HIPSTRESS_ADMIN_PASSWORD": "first-keeper-pw",
                            "HIPSTRESS_API_KEY_CACHE_S": "0"}
    proc = subprocess.Popen([HIPSTRESS, "serve", "--port", str(port)], env=env, cwd=tmp_path,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        url = f"http://127.0.0.1:{port}"
        _wait(url)
        assert httpx.post(url + "/api/v1/compute", json=HIP_A,
                          headers={"X-API-Key": key}).status_code == 200
        assert _run(tmp_path, "api-keys", "revoke", "--name", "his").returncode == 0
        assert httpx.post(url + "/api/v1/compute", json=HIP_A,
                          headers={"X-API-Key": key}).status_code == 401
    finally:
        proc.terminate()
        proc.wait(15)
    assert "revoked" in _run(tmp_path, "api-keys", "list").stdout
    assert _run(tmp_path, "api-keys", "revoke", "--name", "nope").returncode == 2


def _wait(url: str) -> None:
    for _ in range(200):
        try:
            if httpx.get(url + "/readyz", timeout=1).status_code == 200:
                return
        except httpx.HTTPError:
            pass
        time.sleep(0.2)
    raise AssertionError("server not ready")


def test_first_start_writes_one_time_admin_password_to_a_private_file(tmp_path: Path) -> None:
    port = free_port()
    proc = subprocess.Popen([HIPSTRESS, "serve", "--port", str(port)], env=_env(tmp_path),
                            cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True)
    try:
        assert proc.stdout is not None
        banner = proc.stdout.readline()
        m = re.search(r"one-time password in (\S+) ", banner)
        assert m, banner
        path = Path(m.group(1))
        assert path == tmp_path / "admin-password"
        assert path.stat().st_mode & 0o777 == 0o600
        password = path.read_text().strip()
        assert len(password) >= 10
        url = f"http://127.0.0.1:{port}"
        _wait(url)
        with httpx.Client(base_url=url) as c:
            token = csrf_from(c.get("/login").text)
            r = c.post("/login", data={"username": "admin", "password": password,
                                       "csrf_token": token})
            assert r.status_code == 303
            # a one-time password must be replaced before anything else
            page = c.get("/admin/audit")
            assert page.status_code == 303 and page.headers["location"] == "/account/password"
            form = c.get("/account/password").text
            assert "one-time password" in form
            r = c.post("/account/password", data={
                "current_password": password, "new_password": "my-own-password",
                "new_password_again": "my-own-password", "csrf_token": csrf_from(form)})
            assert r.status_code == 200 and "password was changed" in r.text
            assert c.get("/admin/audit").status_code == 200
    finally:
        proc.terminate()
        log, _ = proc.communicate(timeout=15)
    assert password not in banner + log  # never in the log
    # the next start, after the password was replaced, deletes the file
    port = free_port()
    proc = subprocess.Popen([HIPSTRESS, "serve", "--port", str(port)], env=_env(tmp_path),
                            cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True)
    try:
        assert proc.stdout is not None
        assert "with your account" in proc.stdout.readline()
        assert not path.exists()
    finally:
        proc.terminate()
        proc.wait(15)
    # a reset prints the new password; a left-over file would hold a wrong one
    path.write_text("stale\n")
    r = _run(tmp_path, "users", "reset", "admin")
    assert r.returncode == 0 and "password: " in r.stdout and not path.exists()
    # a second start creates no second administrator and prints no password
    out = _run(tmp_path, "users", "list").stdout
    assert out.count("\tadmin\t") == 1


def test_production_refuses_to_start_without_secret_key(tmp_path: Path) -> None:
    env = _env(tmp_path) | {"HIPSTRESS_ENVIRONMENT": "production"}
    r = subprocess.run([HIPSTRESS, "serve", "--port", str(free_port())], env=env,
                       cwd=tmp_path, capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "HIPSTRESS_SECRET_KEY" in r.stderr
