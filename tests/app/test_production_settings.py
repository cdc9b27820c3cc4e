"""``HIPSTRESS_ENVIRONMENT=production`` means HTTPS: the session cookie is Secure and
responses carry HSTS unless ``HIPSTRESS_COOKIE_SECURE`` / ``HIPSTRESS_HSTS`` say otherwise."""

from __future__ import annotations

from pathlib import Path

from app.core.config import Settings
from tests.conftest import running_server


def test_production_server_sends_secure_cookie_and_hsts(tmp_path: Path) -> None:
    with running_server("sqlite", tmp_path,
                        {"HIPSTRESS_ENVIRONMENT": "production"}) as server:
        import httpx

        r = httpx.get(server.url + "/login")
        assert r.status_code == 200
        cookie = r.headers["set-cookie"].lower()
        assert cookie.startswith("hipstress_session=") and "; secure" in cookie
        assert r.headers["strict-transport-security"] == "max-age=31536000; includeSubDomains"


def test_which_settings_turn_secure_cookies_and_hsts_on(tmp_path: Path) -> None:
    def of(**kw: object) -> tuple[bool, bool]:
        s = Settings(data_dir=tmp_path, **kw)  # type: ignore[arg-type]
        return s.secure_cookies, s.send_hsts

    assert of(environment="development") == (False, False)
    assert of(environment="test") == (False, False)
    assert of(environment="production") == (True, True)
    # a trial over plain HTTP says so explicitly
    assert of(environment="production", cookie_secure=False) == (False, False)
    assert of(environment="production", hsts=False) == (True, False)
    assert of(environment="development", cookie_secure=True) == (True, True)
    assert of(environment="development", hsts=True) == (False, True)
