"""Start-up: what ``scripts/serve`` and ``scripts/test`` install (with stand-ins for pip,
dpkg and id, so nothing is installed) and the first line ``hipstress serve`` prints."""

from __future__ import annotations

import os
import shutil
import subprocess
import time
from pathlib import Path

from tests.conftest import HIPSTRESS, ROOT, free_port

BASH = shutil.which("bash") or "/bin/bash"


def _bootstrap_copy(tmp: Path) -> Path:
    """A project copy whose .venv/bin/python only logs what it is asked to install."""
    (tmp / "scripts").mkdir()
    shutil.copy(ROOT / "scripts" / "bootstrap.sh", tmp / "scripts")
    shutil.copy(ROOT / "pyproject.toml", tmp)
    py = tmp / ".venv" / "bin" / "python"
    py.parent.mkdir(parents=True)
    py.write_text(f'#!/bin/sh\necho "$*" >> "{tmp}/calls"\n')
    py.chmod(0o755)
    return tmp


def _installs(tmp: Path, profile: str) -> list[str]:
    calls = tmp / "calls"
    calls.write_text("")
    subprocess.run([BASH, "scripts/bootstrap.sh", profile], cwd=tmp, check=True)
    return [c.split("-e ", 1)[1] for c in calls.read_text().splitlines() if "-e " in c]


def test_bootstrap_installs_the_test_extra_only_for_tests(tmp_path: Path) -> None:
    tmp = _bootstrap_copy(tmp_path)
    assert _installs(tmp, "serve") == ["."]
    assert _installs(tmp, "serve") == []  # nothing changed
    assert _installs(tmp, "test") == [".[test]"]  # serve's install lacks the test extra
    assert _installs(tmp, "test") == []
    assert _installs(tmp, "serve") == []  # the test install serves too
    later = time.time() + 60
    os.utime(tmp / "pyproject.toml", (later, later))
    # pyproject changed: a venv with the test extra is kept complete
    assert _installs(tmp, "serve") == [".[test]"]


def test_system_deps_installs_chromium_only_for_tests(tmp_path: Path) -> None:
    fake = tmp_path / "bin"
    fake.mkdir()
    for name, body in (("dpkg", "exit 1"), ("id", "echo 1000")):
        (fake / name).write_text(f"#!/bin/sh\n{body}\n")
        (fake / name).chmod(0o755)
    env = {"PATH": str(fake)}  # no chromium on this PATH, and not root: only reports
    script = str(ROOT / "scripts" / "system-deps.sh")
    serve = subprocess.run([BASH, script, "serve"], env=env, capture_output=True, text=True)
    test = subprocess.run([BASH, script, "test"], env=env, capture_output=True, text=True)
    assert serve.returncode == 0 and test.returncode == 0
    assert "libpango-1.0-0" in serve.stderr and "chromium" not in serve.stderr
    assert "chromium" in test.stderr and "libpango-1.0-0" in test.stderr
    for name in ("serve", "test"):
        text = (ROOT / "scripts" / name).read_text()
        assert f"bootstrap.sh {name}" in text and f"system-deps.sh {name}" in text


def _first_line(tmp: Path, extra: dict[str, str]) -> str:
    env = {k: v for k, v in os.environ.items() if not k.startswith("HIPSTRESS_")}
    env |= {"HIPSTRESS_DATABASE_URL": f"sqlite:///{tmp / 'first.db'}",
            "HIPSTRESS_DATA_DIR": str(tmp), **extra,
            "PYTHONPATH": os.pathsep.join(p for p in (str(ROOT), env.get("PYTHONPATH"))
                                          if p)}
    port = free_port()
    proc = subprocess.Popen([HIPSTRESS, "serve", "--port", str(port)], env=env, cwd=tmp,
                            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    try:
        assert proc.stdout is not None
        line = proc.stdout.readline()
    finally:
        proc.terminate()
        proc.wait(15)
    assert f"http://127.0.0.1:{port}/" in line, line
    return line


def test_first_message_says_how_to_log_in(tmp_path: Path) -> None:
    first = _first_line(tmp_path, {"HIPSTRESS_ADMIN_PASSWORD": "given-kestrel-hips-31"})
    assert "log in as user 'admin'" in first and "HIPSTRESS_ADMIN_PASSWORD" in first
    again = _first_line(tmp_path, {})
    assert "with your account" in again and "hipstress users reset admin" in again
    fresh = tmp_path / "fresh"
    fresh.mkdir()
    generated = _first_line(fresh, {})
    # the password is in a private file the line names, never in the line itself
    assert f"as user 'admin' with the one-time password in {fresh / 'admin-password'} " \
        in generated
    assert (fresh / "admin-password").read_text().strip() not in generated
