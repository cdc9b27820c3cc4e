"""Administration over real HTTP (SQLite and PostgreSQL): accounts with one-time
passwords that must be changed, the password policy, deactivation, API keys with their
last use, the audit trail's filters, paging and CSV export; and the services and CLI
behind them."""

from __future__ import annotations

import csv
import html
import io
import os
import re
import secrets
import subprocess
from collections.abc import Iterator
from datetime import date, datetime, timedelta
from pathlib import Path
from typing import Any

import httpx
import pytest
from sqlalchemy import update

from app.core.db import Database
from app.models import ApiKey
from app.services import audit, passwords, users
from app.services.errors import Forbidden, InvalidInput
from tests.conftest import (
    ADMIN_PASSWORD,
    HIPSTRESS,
    PASSWORD,
    LiveServer,
    csrf_from,
)

GOOD = "orchid-lantern-9"  # zxcvbn score 4, no user name in it


def _name(prefix: str) -> str:
    return f"{prefix}{secrets.token_hex(3)}"


def _admin(live_server: LiveServer) -> Any:
    return live_server.browser_client("admin", ADMIN_PASSWORD)


def _secret(page: str) -> str:
    m = re.search(r'<code id="one-time-secret" class="secret">([^<]+)</code>', page)
    assert m, page
    return html.unescape(m.group(1))


def _user_id(adm: httpx.Client, username: str) -> int:
    page = adm.get("/admin/users").text
    m = re.search(r'<tr id="user-(\d+)"[^>]*>\s*<td>' + re.escape(html.escape(username)),
                  page)
    assert m, f"{username} not listed"
    return int(m.group(1))


def _create_user(adm: httpx.Client, username: str, role: str = "clinician"
                 ) -> tuple[int, str]:
    token = csrf_from(adm.get("/admin/users").text)
    r = adm.post("/admin/users", data={"username": username, "role": role,
                                       "csrf_token": token})
    assert r.status_code == 200, r.text
    assert "shown only this once" in r.text
    return _user_id(adm, username), _secret(r.text)


def _post(c: httpx.Client, path: str, page: str, **data: str) -> httpx.Response:
    return c.post(path, data={**data, "csrf_token": csrf_from(c.get(page).text)})


def _change(c: httpx.Client, current: str, new: str) -> httpx.Response:
    return _post(c, "/account/password", "/account/password", current_password=current,
                 new_password=new, new_password_again=new)


def _csv(adm: httpx.Client, **filters: str) -> list[dict[str, str]]:
    r = adm.get("/admin/audit.csv", params=filters)
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/csv")
    assert "attachment" in r.headers["content-disposition"]
    return list(csv.DictReader(io.StringIO(r.text)))


def _is_login_redirect(r: httpx.Response) -> bool:
    return r.status_code == 303 and r.headers["location"].startswith("/login")


# --- roles -------------------------------------------------------------------------

ADMIN_GETS = ("/admin/users", "/admin/api-keys", "/admin/audit", "/admin/audit.csv")


def test_non_admins_are_refused(live_server: LiveServer) -> None:
    for path in ADMIN_GETS:
        assert _is_login_redirect(httpx.get(live_server.url + path)), path
        # API keys do not open pages, not even an administrator's key
        with live_server.api("admin") as api:
            assert _is_login_redirect(api.get(path, follow_redirects=False)), path
    victim = _name("victim")
    for who in ("clin", "res"):
        with live_server.browser_client(who) as c:
            for path in ADMIN_GETS:
                r = c.get(path)
                assert r.status_code == 403 and "only administrators" in r.text, (who, path)
            token = csrf_from(c.get("/account/password").text)
            r = c.post("/admin/users", data={"username": victim, "role": "admin",
                                             "csrf_token": token})
            assert r.status_code == 403
            assert c.post("/admin/api-keys", data={"name": victim, "role": "admin",
                                                   "csrf_token": token}).status_code == 403
            assert c.post("/admin/users/1/deactivate",
                          data={"csrf_token": token}).status_code == 403
            assert "/admin/users" not in c.get("/account/password").text  # no menu entry
    with _admin(live_server) as adm:
        listing = adm.get("/admin/users").text
        assert victim not in listing and ">clin<" in listing
        assert 'href="/admin/api-keys"' in listing  # the menu of an administrator


def test_admin_forms_need_the_csrf_token(live_server: LiveServer) -> None:
    name = _name("nocsrf")
    with _admin(live_server) as adm:
        assert adm.post("/admin/users", data={"username": name,
                                              "role": "clinician"}).status_code == 403
        assert adm.post("/admin/api-keys", data={"name": name}).status_code == 403
        assert adm.post("/admin/users/1/reset", data={"csrf_token": "x"}).status_code == 403
        assert name not in adm.get("/admin/users").text
        assert name not in adm.get("/admin/api-keys").text


# --- accounts ----------------------------------------------------------------------

def test_new_user_must_change_the_one_time_password(live_server: LiveServer) -> None:
    name = _name("nurse")
    with _admin(live_server) as adm:
        uid, one_time = _create_user(adm, name, "clinician")
        dup = _post(adm, "/admin/users", "/admin/users", username=name, role="clinician")
        assert dup.status_code == 409 and "already exists" in dup.text
        bad = _post(adm, "/admin/users", "/admin/users", username="two words", role="admin")
        assert bad.status_code == 422 and "without spaces" in bad.text
        assert 'id="username-error"' in bad.text  # the message sits beside the field
        listing = adm.get("/admin/users").text
        row = listing[listing.index(f'id="user-{uid}"'):]
        row = row[:row.index("</tr>")]
        assert "clinician" in row and "one-time password" in row and one_time not in listing

    with live_server.browser_client(name, one_time) as c:
        for path in ("/", "/patients", "/analyses/new", "/admin/users"):
            r = c.get(path)
            assert r.status_code == 303 and r.headers["location"] == "/account/password", path
        assert c.get("/api/v1/patients").status_code == 401  # the cookie opens no API
        form = c.get("/account/password").text
        assert "one-time password" in form and "at least 10 characters" in form
        r = _change(c, one_time, "Sh0rt-pw")
        assert r.status_code == 422 and "at least 10 characters" in r.text
        r = _change(c, one_time, f"my-{name}-pass")
        assert r.status_code == 422 and "must not contain the user name" in r.text
        r = _change(c, one_time, "password1234")
        assert r.status_code == 422 and "common or easily guessed" in r.text
        r = _change(c, "not-the-current-one", GOOD)
        assert r.status_code == 422 and "current password is wrong" in r.text
        assert c.get("/patients").status_code == 303  # still locked after refusals
        r = _change(c, one_time, GOOD)
        assert r.status_code == 200 and "password was changed" in r.text
        assert c.get("/patients").status_code == 200
        assert c.get("/api/v1/patients").status_code == 200
    with live_server.browser_client(name, GOOD) as c:
        assert c.get("/patients").status_code == 200

    with _admin(live_server) as adm:
        rows = _csv(adm, record=str(uid), entity="user")
    actions = {(r["actor"], r["action"]) for r in rows}
    assert {("admin", "user.create"), (name, "user.change_password"),
            (name, "user.login")} <= actions
    assert all(r["entity_id"] == str(uid) for r in rows)
    text = " ".join(" ".join(r.values()) for r in rows)
    assert one_time not in text and GOOD not in text


def test_reset_deactivate_reactivate(live_server: LiveServer) -> None:
    name = _name("locum")
    with _admin(live_server) as adm:
        uid, one_time = _create_user(adm, name, "researcher")
    with live_server.browser_client(name, one_time) as user:
        assert _change(user, one_time, GOOD).status_code == 200
        assert user.get("/analyses").status_code == 200

        with _admin(live_server) as adm:
            r = _post(adm, f"/admin/users/{uid}/reset", "/admin/users")
            assert r.status_code == 200 and "was reset" in r.text
            reset_pw = _secret(r.text)
            assert reset_pw not in adm.get("/admin/users").text
        # the reset ended the user's session; the old password no longer works
        assert _is_login_redirect(user.get("/analyses"))
    with httpx.Client(base_url=live_server.url) as c:
        token = csrf_from(c.get("/login").text)
        assert c.post("/login", data={"username": name, "password": GOOD,
                                      "csrf_token": token}).status_code == 401
    with live_server.browser_client(name, reset_pw) as user:
        assert user.get("/analyses").headers["location"] == "/account/password"
        assert _change(user, reset_pw, GOOD + "!").status_code == 200
        assert user.get("/analyses").status_code == 200
        stolen = dict(user.cookies)

        with _admin(live_server) as adm:
            me = _user_id(adm, "admin")
            r = _post(adm, f"/admin/users/{me}/deactivate", "/admin/users")
            assert r.status_code == 403 and "your own account" in r.text
            assert _post(adm, f"/admin/users/{me}/reset", "/admin/users").status_code == 409
            r = _post(adm, f"/admin/users/{uid}/deactivate", "/admin/users")
            assert r.status_code == 303 and r.headers["location"] == "/admin/users"
            listing = adm.get("/admin/users").text
            assert "was deactivated" in listing
            assert f'action="/admin/users/{uid}/reactivate"' in listing
            assert f'action="/admin/users/{uid}/reset"' not in listing
            assert _post(adm, f"/admin/users/{uid}/reset", "/admin/users").status_code == 409
        # deactivation ended the session at once
        assert _is_login_redirect(user.get("/analyses"))
    with httpx.Client(base_url=live_server.url) as c:
        token = csrf_from(c.get("/login").text)
        r = c.post("/login", data={"username": name, "password": GOOD + "!",
                                   "csrf_token": token})
        assert r.status_code == 401

    with _admin(live_server) as adm:
        r = _post(adm, f"/admin/users/{uid}/reactivate", "/admin/users")
        assert r.status_code == 303 and "was reactivated" in adm.get("/admin/users").text
        assert _post(adm, "/admin/users/999999/deactivate", "/admin/users").status_code == 404
    # a cookie from before the deactivation stays dead; a new login works
    with httpx.Client(base_url=live_server.url, cookies=stolen) as c:
        assert _is_login_redirect(c.get("/analyses"))
    with live_server.browser_client(name, GOOD + "!") as user:
        assert user.get("/analyses").status_code == 200

    with _admin(live_server) as adm:
        rows = _csv(adm, entity="user", record=str(uid), user="admin")
    acted = [r["action"] for r in rows]  # newest first
    assert acted == ["user.reactivate", "user.deactivate", "user.reset_password",
                     "user.create"]
    assert {r["channel"] for r in rows} == {"web"}


# --- API keys ----------------------------------------------------------------------

def test_api_key_create_use_revoke(live_server: LiveServer) -> None:
    name = _name("pacs-")
    with _admin(live_server) as adm:
        r = _post(adm, "/admin/api-keys", "/admin/api-keys", name=name, role="researcher")
        assert r.status_code == 200 and "shown only this once" in r.text
        key = _secret(r.text)
        assert key.startswith("hsk_")
        dup = _post(adm, "/admin/api-keys", "/admin/api-keys", name=name, role="clinician")
        assert dup.status_code == 409 and 'id="name-error"' in dup.text
        listing = adm.get("/admin/api-keys").text
        m = re.search(r'<tr id="key-(\d+)">\s*<td>' + re.escape(name) + r"</td>(.*?)</tr>",
                      listing, re.S)
        assert m, listing
        kid, row = int(m.group(1)), m.group(2)
        assert "researcher" in row and "never" in row and key not in listing

    with httpx.Client(base_url=live_server.url, headers={"X-API-Key": key}) as api:
        assert api.get("/api/v1/analyses").status_code == 200
        assert api.get("/api/v1/patients").status_code == 403  # a researcher's key
    with _admin(live_server) as adm:
        row = re.search(rf'<tr id="key-{kid}">(.*?)</tr>', adm.get("/admin/api-keys").text,
                        re.S)
        assert row and "never" not in row.group(1)  # last use recorded
        r = _post(adm, f"/admin/api-keys/{kid}/revoke", "/admin/api-keys")
        assert r.status_code == 303
        listing = adm.get("/admin/api-keys").text
        assert "was revoked" in listing and f'/admin/api-keys/{kid}/revoke"' not in listing
    with httpx.Client(base_url=live_server.url, headers={"X-API-Key": key}) as api:
        assert api.get("/api/v1/analyses").status_code == 401
    with httpx.Client(base_url=live_server.url,
                      headers={"Authorization": f"Bearer {key}"}) as api:
        assert api.get("/api/v1/analyses").status_code == 401

    with _admin(live_server) as adm:
        rows = _csv(adm, entity="api_key", record=str(kid))
        text = adm.get("/admin/audit.csv").text
    assert [r["action"] for r in rows] == ["api_key.revoke", "api_key.create"]
    assert all(r["actor"] == "admin" for r in rows)
    assert key not in text and key[:20] not in text


# --- audit trail -------------------------------------------------------------------

def test_audit_filters_paging_and_csv(live_server: LiveServer) -> None:
    with live_server.api() as api:
        pid = api.post("/api/v1/patients", json={"identifier": _name("AUD-")}).json()["id"]
        for _ in range(105):  # 105 reads + 1 create: two pages of 100
            assert api.get(f"/api/v1/patients/{pid}").status_code == 200
    with _admin(live_server) as adm:
        q = {"entity": "patient", "record": str(pid)}
        first = adm.get("/admin/audit", params=q)
        assert first.status_code == 200 and "106 events" in first.text
        assert first.text.count("<tr><td>") == 100 and "page 1 of 2" in first.text
        nxt = re.search(r'<a href="(\?[^"]+)">next', first.text)
        assert nxt is not None
        link = html.unescape(nxt.group(1))
        assert f"record={pid}" in link and "entity=patient" in link and "page=2" in link
        second = adm.get("/admin/audit" + link)
        assert second.text.count("<tr><td>") == 6 and "patient.create" in second.text
        assert "patient.create" not in first.text  # newest first

        reads = _csv(adm, **q, action="patient.read")
        assert len(reads) == 105
        assert {(r["action"], r["entity_id"], r["actor"]) for r in reads} == {
            ("patient.read", str(pid), "api:test-clinician")}
        assert len(_csv(adm, **q, action="patient")) == 106  # "patient" means patient.*
        assert _csv(adm, **q, action="patient.rea") == []  # no partial words

        # dates: the events' own days include them, the day before and after do not
        days = sorted({date.fromisoformat(r["at_utc"][:10]) for r in _csv(adm, **q)})
        inside = {"from": str(days[0]), "to": str(days[-1])}
        assert len(_csv(adm, **q, **inside)) == 106
        before = str(days[0] - timedelta(days=1))
        after = str(days[-1] + timedelta(days=1))
        assert _csv(adm, **q, to=before) == []
        assert _csv(adm, **q, **{"from": after}) == []
        assert "0 events" in adm.get("/admin/audit", params={**q, "from": after}).text

        # invalid filters are explained, not a server error
        r = adm.get("/admin/audit", params={"record": "abc", "from": "2026-13-01"})
        assert r.status_code == 422 and "positive whole number" in r.text
        assert "a date YYYY-MM-DD" in r.text
        assert adm.get("/admin/audit.csv", params={"record": "-1"}).status_code == 422
        r = adm.get("/admin/audit", params={"from": "2026-02-02", "to": "2026-02-01"})
        assert r.status_code == 422 and "comes before" in r.text

        exports = _csv(adm, action="audit.export", user="admin")
        assert len(exports) >= 5 and exports[0]["channel"] == "web"


def test_csv_export_neutralises_formulas(live_server: LiveServer) -> None:
    evil = "=1+2-cmd|calc!A0" + secrets.token_hex(2)
    with _admin(live_server) as adm:
        _, one_time = _create_user(adm, evil, "researcher")
    with live_server.browser_client(evil, one_time):
        pass  # the login is audited with the user name as actor
    with _admin(live_server) as adm:
        r = adm.get("/admin/audit.csv", params={"user": evil})
        page = adm.get("/admin/audit", params={"user": evil}).text
    rows = list(csv.DictReader(io.StringIO(r.text)))
    assert [row["action"] for row in rows] == ["user.login"]
    assert rows[0]["actor"] == "'" + evil  # a spreadsheet shows it as text
    assert not any(cell.startswith(("=", "+", "-", "@")) for row in rows
                   for cell in row.values())
    assert html.escape(evil) in page and 'id="audit-total">1 event<' in page


def test_csv_cell() -> None:
    for raw in ("=1+1", "+1", "-2", "@SUM(A1)", "\tx", "\rx"):
        assert audit.csv_cell(raw) == "'" + raw
    assert audit.csv_cell("user.login") == "user.login"
    assert audit.csv_cell(None) == "" and audit.csv_cell(42) == "42"
    assert audit.csv_cell(datetime(2026, 1, 2, 3, 4, 5).astimezone()).endswith("Z")


# --- services and CLI --------------------------------------------------------------

def test_password_policy() -> None:
    cases = {
        "short-1A": "at least 10 characters (it has 8)",
        "x" * 300: "at most 256 characters",
        "Margaret-is-here-9": "must not contain the user name",
        "margaret": "at least 10",
        "password1234": "common or easily guessed",
        "aaaaaaaaaaaa": "common or easily guessed",
        "qwertyuiop12": "common or easily guessed",
    }
    for pw, message in cases.items():
        with pytest.raises(InvalidInput, match=re.escape(message)) as info:
            passwords.check_password(pw, "MARGARET", field="new_password")
        assert info.value.field == "new_password"
    passwords.check_password(GOOD, "margaret")
    passwords.check_password("al-bundy-orchid-lantern", "al")  # a 2-letter name may occur


@pytest.fixture()
def db(tmp_path: Path) -> Iterator[Database]:
    database = Database(f"sqlite:///{tmp_path / 'admin.db'}")
    database.migrate()
    yield database
    database.dispose()


def test_services_policy_one_time_and_deactivation(db: Database) -> None:
    with db.session() as s:
        with pytest.raises(InvalidInput, match="common"):
            users.create_user(s, username="ana", role="clinician", password="password1234")
        with pytest.raises(InvalidInput, match="user name"):
            users.ensure_admin(s, "admin-password-1")
        admin, _ = users.create_user(s, username="admin", role="admin", password=GOOD)
        assert not admin.must_change_password  # chosen by the person, not generated
        ana, pw = users.create_user(s, username="ana", role="clinician")
        assert ana.must_change_password and users.authenticate(s, "ana", pw) is not None
        users.change_password(s, ana, current=pw, new=GOOD)
        assert not ana.must_change_password
        with pytest.raises(InvalidInput, match="at least 10"):
            users.reset_password(s, username="ana", password="short")
        users.reset_password(s, username="ana", password="chosen-by-admin-7")
        assert ana.must_change_password  # the administrator knows it
        epoch = ana.session_epoch
        with pytest.raises(Forbidden):
            users.deactivate_user(s, user_id=admin.id, actor=admin)
        users.deactivate_user(s, user_id=ana.id, actor=admin)
        assert not ana.is_active and ana.session_epoch == epoch + 1
        assert users.authenticate(s, "ana", "chosen-by-admin-7") is None
        users.reactivate_user(s, user_id=ana.id, actor=admin)
        assert users.authenticate(s, "ana", "chosen-by-admin-7") is not None
        k = users.create_api_key(s, name="his")
        with pytest.raises(InvalidInput, match="API key"):
            users.reset_password(s, username="api:his")
        events = [(e.action, e.entity_id) for e in audit.search(
            s, audit.AuditFilter(actor="admin"))[0]]
        assert events == [("user.reactivate", ana.id), ("user.deactivate", ana.id)]
        assert k.key


def test_api_key_last_use_is_written_at_most_once_a_minute(db: Database) -> None:
    with db.session() as s:
        k = users.create_api_key(s, name="his")
        assert users.list_api_keys(s)[0].last_used_at is None
    with db.session() as s:
        assert users.user_for_api_key(s, k.key) is not None
        first = users.get_api_key(s, k.id).last_used_at
        assert first is not None
    with db.session() as s:
        assert users.user_for_api_key(s, k.key) is not None
        assert users.get_api_key(s, k.id).last_used_at == first  # no second write
        old = first - users.LAST_USED_RESOLUTION - timedelta(seconds=1)
        s.execute(update(ApiKey).where(ApiKey.id == k.id).values(last_used_at=old))
        s.commit()
    with db.session() as s:
        assert users.user_for_api_key(s, k.key) is not None
        assert users.get_api_key(s, k.id).last_used_at > old  # type: ignore[operator]
        assert users.user_for_api_key(s, "hsk_wrong") is None


def _cli(tmp: Path, *args: str, stdin: str | None = None) -> subprocess.CompletedProcess[str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("HIPSTRESS_")}
    env.update({"HIPSTRESS_DATABASE_URL": f"sqlite:///{tmp / 'cli.db'}",
                "HIPSTRESS_DATA_DIR": str(tmp)})
    return subprocess.run([HIPSTRESS, *args], env=env, cwd=tmp, input=stdin,
                          capture_output=True, text=True, timeout=60)


def test_cli_policy_one_time_and_deactivation(tmp_path: Path) -> None:
    for pw, rule in (("short\n", "at least 10 characters"),
                     ("my-bob-secret-9\n", "must not contain the user name"),
                     ("password1234\n", "common or easily guessed")):
        r = _cli(tmp_path, "users", "add", "bob", "--password-stdin", stdin=pw)
        assert r.returncode == 2 and rule in r.stderr, r.stderr
    r = _cli(tmp_path, "users", "add", "bob", "--password-stdin", stdin=PASSWORD + "\n")
    assert r.returncode == 0, r.stderr
    assert _cli(tmp_path, "users", "add", "eve").returncode == 0
    listing = _cli(tmp_path, "users", "list").stdout
    assert "eve\tclinician\tperson\tactive, one-time password" in listing
    assert "bob\tclinician\tperson\tactive\n" in listing
    r = _cli(tmp_path, "users", "reset", "bob", "--password-stdin", stdin="password1234\n")
    assert r.returncode == 2 and "common" in r.stderr
    assert _cli(tmp_path, "users", "deactivate", "bob").returncode == 0
    assert "bob\tclinician\tperson\tdisabled" in _cli(tmp_path, "users", "list").stdout
    assert _cli(tmp_path, "users", "reactivate", "bob").returncode == 0
    assert "bob\tclinician\tperson\tactive" in _cli(tmp_path, "users", "list").stdout
    assert _cli(tmp_path, "users", "deactivate", "nobody").returncode == 2
    r = _cli(tmp_path, "api-keys", "create", "--name", "his")
    assert r.returncode == 0
    assert "his\t" in (out := _cli(tmp_path, "api-keys", "list").stdout) and "never used" in out
