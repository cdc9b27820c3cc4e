"""The wheel serves everything by itself: built with ``pip wheel . --no-deps`` from a copy
of this checkout, installed into a fresh venv, and run as ``hipstress serve`` from an
empty directory with no source tree on the path, it answers the login page, a static
file, /validation (the OrthoLoad data shipped as package data), /help/models (the
documentation), a result page with its 3D view and the PDF report.

The fresh venv gets the wheel alone (``--no-deps``); its dependencies come from the test
venv's site-packages through a ``.pth`` line, which adds that folder to ``sys.path``
without running the editable install's finder there, so ``app`` can only be the wheel's.
"""

from __future__ import annotations

import os
import re
import shutil
import site
import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import httpx
import pytest

from tests.conftest import HIP_A, csrf_from, free_port

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[1]
NEW_PASSWORD = "wheel-keeper-2026"


def _copy_source(dest: Path) -> None:
    """The files of the checkout as a clone would have them (no .venv, var/, build/)."""
    listed = subprocess.run(["git", "ls-files", "-z", "--cached", "--others",
                             "--exclude-standard"], cwd=ROOT, capture_output=True)
    if listed.returncode != 0:  # not a git checkout: the tree less what .gitignore names
        shutil.copytree(ROOT, dest, ignore=shutil.ignore_patterns(
            ".git", ".venv", "var", "build", "*.egg-info", "__pycache__", ".*_cache"))
        return
    for name in listed.stdout.decode().split("\0"):
        src = ROOT / name
        if name and src.is_file() and not name.startswith(".venv"):
            (dest / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dest / name)


@dataclass
class Installed:
    venv: Path
    python: Path
    hipstress: Path

    def env(self) -> dict[str, str]:
        """The caller's environment less every HIPSTRESS_ setting and PYTHONPATH (which
        points at the checkout in the test run)."""
        env = {k: v for k, v in os.environ.items()
               if not k.startswith("HIPSTRESS_") and k != "PYTHONPATH"}
        env["HIPSTRESS_PDF_WORKERS"] = "1"
        return env


@pytest.fixture(scope="module")
def installed(tmp_path_factory: pytest.TempPathFactory) -> Installed:
    tmp = tmp_path_factory.mktemp("wheel")
    src, dist, venv = tmp / "src", tmp / "dist", tmp / "venv"
    src.mkdir()
    _copy_source(src)
    r = subprocess.run([sys.executable, "-m", "pip", "wheel", str(src), "--no-deps",
                        "--quiet", "-w", str(dist)], capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 0, r.stdout + r.stderr
    shutil.rmtree(src)  # nothing may come from the source copy any more
    (wheel,) = dist.glob("hipstress-*.whl")
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True)
    python = venv / "bin" / "python"
    r = subprocess.run([sys.executable, "-m", "pip", "--python", str(python), "install",
                        "--quiet", "--no-deps", "--no-index", str(wheel)],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    purelib = subprocess.run([str(python), "-c", "import sysconfig; "
                              "print(sysconfig.get_path('purelib'))"],
                             capture_output=True, text=True, check=True).stdout.strip()
    deps = [p for p in site.getsitepackages() if Path(p).is_dir()]
    (Path(purelib) / "_hipstress_test_deps.pth").write_text("\n".join(deps) + "\n")
    return Installed(venv, python, venv / "bin" / "hipstress")


def test_the_installed_package_is_the_wheel(installed: Installed, tmp_path: Path) -> None:
    code = ("import app, app.core.resources as r; print(app.__file__); "
            "print(r.asset_dir('templates')); print(r.asset_dir('docs')); "
            "print(r.reference_dir('orthoload'))")
    out = subprocess.run([str(installed.python), "-c", code], cwd=tmp_path,
                         env=installed.env(), capture_output=True, text=True, check=True)
    paths = [Path(line) for line in out.stdout.split()]
    assert all(p.is_relative_to(installed.venv) for p in paths), out.stdout
    assert (paths[1] / "login.html").is_file() and (paths[2] / "models.md").is_file()
    assert (paths[3] / "README.md").is_file() and (paths[3] / "LICENCE.md").is_file()


@pytest.fixture(scope="module")
def served(installed: Installed, tmp_path_factory: pytest.TempPathFactory
           ) -> Iterator[tuple[str, Path, subprocess.Popen[str]]]:
    """``hipstress serve`` of the wheel, run in an empty directory with the defaults
    (SQLite and the data directory under ./var)."""
    cwd = tmp_path_factory.mktemp("elsewhere")
    port = free_port()
    proc = subprocess.Popen([str(installed.hipstress), "serve", "--port", str(port)],
                            cwd=cwd, env=installed.env(), stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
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
            raise AssertionError("the wheel's server did not start")
        yield url, cwd, proc
    finally:
        proc.terminate()
        try:
            proc.wait(20)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(5)


def test_the_wheel_serves_every_page(installed: Installed,
                                     served: tuple[str, Path, subprocess.Popen[str]]) -> None:
    url, cwd, proc = served
    assert proc.stdout is not None
    banner = proc.stdout.readline()
    m = re.search(r"one-time password in (\S+) ", banner)
    assert m, banner
    password_file = Path(m.group(1))
    assert password_file == cwd / "var" / "admin-password"
    assert password_file.stat().st_mode & 0o777 == 0o600
    password = password_file.read_text().strip()
    assert password not in banner

    key = subprocess.run([str(installed.hipstress), "api-keys", "create", "--name", "wheel"],
                         cwd=cwd, env=installed.env(), capture_output=True, text=True,
                         check=True).stdout.strip()
    with httpx.Client(base_url=url, headers={"X-API-Key": key}, timeout=60) as api:
        pid = api.post("/api/v1/patients", json={"identifier": "W-1"}).json()["id"]
        r = api.post(f"/api/v1/patients/{pid}/analyses", json=HIP_A)
        assert r.status_code == 201, r.text
        aid = r.json()["id"]

    with httpx.Client(base_url=url, timeout=60) as c:
        login = c.get("/login")
        assert login.status_code == 200 and 'name="password"' in login.text
        css = c.get("/static/css/app.css")
        assert css.status_code == 200 and css.headers["content-type"].startswith("text/css")
        r = c.post("/login", data={"username": "admin", "password": password,
                                   "csrf_token": csrf_from(login.text)})
        assert r.status_code == 303
        form = c.get("/account/password").text
        r = c.post("/account/password", data={
            "current_password": password, "new_password": NEW_PASSWORD,
            "new_password_again": NEW_PASSWORD, "csrf_token": csrf_from(form)})
        assert r.status_code == 200 and "password was changed" in r.text

        validation = c.get("/validation")
        assert validation.status_code == 200, validation.text
        assert "Bergmann" in validation.text and "H1L" in validation.text
        models = c.get("/help/models")
        assert models.status_code == 200 and "<h2" in models.text
        figure = re.search(r'src="(/help/models/figures/[a-z0-9_]+\.(?:png|svg))"',
                           models.text)
        assert figure, "the model documentation shows no figure"
        assert c.get(figure.group(1)).status_code == 200

        page = c.get(f"/analyses/{aid}")
        assert page.status_code == 200
        assert f"/viewer/analyses/{aid}" in page.text  # the 3D view is embedded
        viewer = c.get(f"/viewer/analyses/{aid}")
        assert viewer.status_code == 200
        pdf = c.get(f"/analyses/{aid}/report.pdf")
        assert pdf.status_code == 200, pdf.text
        assert pdf.headers["content-type"] == "application/pdf"
        assert pdf.content.startswith(b"%PDF")
