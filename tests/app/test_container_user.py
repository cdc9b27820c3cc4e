"""The server as the container runs it under OpenShift: an arbitrary UID that has no
account, group 0, a home directory it cannot write, and a data directory that belongs
to root's group with group rights equal to the owner's (the Dockerfile's ``chgrp 0`` and
``chmod g=u``). It comes up, writes its files privately, prints a PDF without Fontconfig
cache errors, and a backup is 0600; a data directory it cannot write is refused with a
message that says why. Needs root (setpriv changes the UID)."""

from __future__ import annotations

import os
import re
import secrets
import shutil
import site
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest

from tests.conftest import HIP_A, ROOT, free_port

pytestmark = pytest.mark.slow

SETPRIV = shutil.which("setpriv")


def _uid() -> int:
    import pwd

    while True:
        uid = 100000 + secrets.randbelow(900000)
        try:
            pwd.getpwuid(uid)
        except KeyError:
            return uid


@pytest.fixture
def base() -> Iterator[Path]:
    if os.getuid() != 0 or SETPRIV is None:
        pytest.skip("needs root and setpriv to run under another UID")
    # not under pytest's tmp_path: its parents are 0700, closed to other UIDs
    path = Path(tempfile.mkdtemp(prefix="hipstress-uid-"))
    path.chmod(0o755)
    try:
        yield path
    finally:
        shutil.rmtree(path, ignore_errors=True)


def _env(data: Path) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items()
           if not k.startswith(("HIPSTRESS_", "XDG_")) and k != "MPLCONFIGDIR"}
    env.update({
        "HOME": "/nonexistent-home",  # as for a UID without an account: not writable
        "HIPSTRESS_ENVIRONMENT": "production", "HIPSTRESS_SECRET_KEY": "u" * 48,
        "HIPSTRESS_COOKIE_SECURE": "false",
        "HIPSTRESS_DATA_DIR": str(data),
        "HIPSTRESS_DATABASE_URL": f"sqlite:///{data / 'hipstress.db'}",
        "PYTHONPATH": os.pathsep.join(p for p in (str(ROOT), env.get("PYTHONPATH")) if p),
    })
    return env


def _as(uid: int, *cmd: str) -> list[str]:
    assert SETPRIV is not None
    return [SETPRIV, f"--reuid={uid}", "--regid=0", "--clear-groups", "--", *cmd]


def _interpreter(base: Path, uid: int) -> list[str]:
    """``python -m app.cli`` for ``uid``: a venv of an interpreter that UID can execute
    (the test venv's may live in root's closed home, as on the development machine;
    the PDF workers start it again), with the test venv's packages (a ``.pth`` line)
    and this checkout (PYTHONPATH)."""
    venv = base / "venv"
    reason = "no Python 3.11 interpreter found"
    for candidate in ("/usr/bin/python3.11", os.path.realpath(sys._base_executable)):
        if not Path(candidate).is_file():
            continue
        shutil.rmtree(venv, ignore_errors=True)
        subprocess.run([candidate, "-m", "venv", "--without-pip", str(venv)], check=True)
        purelib = subprocess.run(
            [str(venv / "bin" / "python"), "-c",
             "import sysconfig; print(sysconfig.get_path('purelib'))"],
            capture_output=True, text=True, check=True).stdout.strip()
        deps = [p for p in site.getsitepackages() if Path(p).is_dir()]
        (Path(purelib) / "_hipstress_test_deps.pth").write_text("\n".join(deps) + "\n")
        python = str(venv / "bin" / "python")
        # the PDF workers run the interpreter again as this UID: it must be executable
        probe = ("import subprocess, sys; subprocess.run([sys.executable, '-c', "
                 "'import app.cli'], check=True)")
        r = subprocess.run(_as(uid, python, "-c", probe), env=_env(base), cwd="/",
                           capture_output=True, text=True, timeout=120)
        if r.returncode == 0:
            return [python, "-m", "app.cli"]
        reason = r.stderr[-300:]
    pytest.skip(f"no interpreter and checkout readable by another UID: {reason}")


def test_arbitrary_uid_with_group_0(base: Path) -> None:
    uid = _uid()
    data = base / "var"
    data.mkdir(mode=0o700)
    os.chown(data, 0, 0)
    data.chmod(0o770)  # chgrp 0 + chmod g=u of the image
    hipstress = _interpreter(base, uid)
    port = free_port()
    log_path = base / "server.log"
    with open(log_path, "wb") as log:
        proc = subprocess.Popen(_as(uid, *hipstress, "serve", "--port", str(port)),
                                env=_env(data), cwd="/", stdout=log,
                                stderr=subprocess.STDOUT)
    url = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and proc.poll() is None:
            try:
                if httpx.get(url + "/readyz", timeout=2).status_code == 200:
                    break
            except httpx.HTTPError:
                pass
            time.sleep(0.3)
        else:
            raise AssertionError(log_path.read_text(errors="replace"))
        assert httpx.get(url + "/login").status_code == 200
        key = subprocess.run(_as(uid, *hipstress, "api-keys", "create", "--name", "uid"),
                             env=_env(data), cwd="/", capture_output=True, text=True,
                             check=True).stdout.strip()
        with httpx.Client(base_url=url, headers={"X-API-Key": key}, timeout=120) as c:
            pid = c.post("/api/v1/patients", json={"identifier": "UID-1"}).json()["id"]
            aid = c.post(f"/api/v1/patients/{pid}/analyses", json=HIP_A).json()["id"]
            pdf = c.get(f"/api/v1/analyses/{aid}/report.pdf")
            assert pdf.status_code == 200 and pdf.content.startswith(b"%PDF")
        backup = data / "backup.db"
        subprocess.run(_as(uid, *hipstress, "backup", str(backup)), env=_env(data), cwd="/",
                       check=True, capture_output=True, timeout=120)
        assert backup.stat().st_mode & 0o777 == 0o600 and backup.stat().st_uid == uid
    finally:
        proc.terminate()
        proc.wait(20)
    log = log_path.read_text(errors="replace")
    assert "Fontconfig error" not in log and "temporary cache directory" not in log, log
    m = re.search(r"one-time password in (\S+) ", log)
    assert m and Path(m.group(1)) == data / "admin-password"
    for name in ("hipstress.db", "admin-password", "cache"):
        st = (data / name).stat()
        assert st.st_uid == uid and st.st_mode & 0o077 == 0, name
    assert (data / "cache").is_dir()  # XDG_CACHE_HOME in the data volume


def test_unwritable_data_directory_is_refused_with_the_reason(base: Path) -> None:
    uid = _uid()
    data = base / "var"
    data.mkdir(mode=0o755)  # a host folder that belongs to root
    hipstress = _interpreter(base, uid)
    r = subprocess.run(_as(uid, *hipstress, "serve", "--port", str(free_port())),
                       env=_env(data), cwd="/", capture_output=True, text=True, timeout=120)
    assert r.returncode == 2
    assert f"the data directory {data} is not writable" in r.stderr
    assert f"runs as uid {uid} gid 0" in r.stderr and "chgrp 0" in r.stderr
    assert list(data.iterdir()) == []
