"""The animated activity in the 3D viewer (docs/activity.md; :mod:`app.viewer.activity`).

- ``GET /viewer/activities/{token}`` serves viser's client page to the user who computed
  that activity on the activity page (404 for anyone else, an unknown or expired token).
- ``WS /viewer/activities/{token}`` (the client connects to its own URL) is the relay of
  :mod:`app.api.routes.viewer` with this module's authorisation: the session cookie (or
  API key) must belong to the activity's owner, checked before accepting and re-checked
  while the socket is open.

The token is issued by :func:`app.services.activity_store.keep_activity` when the page
computes the series; the kept inputs are read back and the series recomputed here.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

from fastapi import APIRouter, Request, WebSocket
from fastapi import Path as PathParam
from fastapi.responses import HTMLResponse

from app.api.deps import PageUser, user_from_connection
from app.api.routes.viewer import _client_page, _relay
from app.core.db import get_database
from app.services.activity_store import TOKEN_PATTERN, KeptActivity, kept_activity
from app.services.errors import NotFound
from app.viewer.service import SceneRequest

__all__ = ["router"]

router = APIRouter(prefix="/viewer", tags=["viewer"], include_in_schema=False)

ActivityToken = Annotated[str, PathParam(pattern=TOKEN_PATTERN,
                                         description="token of a kept activity")]


def _data_dir(conn: Request | WebSocket) -> Path:
    return Path(conn.app.state.settings.data_dir)


def _scene_request(kept: KeptActivity) -> SceneRequest:
    return SceneRequest(analysis_id=0, inputs={}, results={}, kind="activity",
                        title=f"Activity {kept.name}", activity=kept)


@router.get("/activities/{token}", response_class=HTMLResponse, name="viewer_activity_page")
def viewer_activity_page(request: Request, token: ActivityToken,
                         user: PageUser) -> HTMLResponse:
    """R and the stress map of a computed activity, animated over the cycle."""
    kept_activity(_data_dir(request), token, user.id)  # NotFound → 404
    return _client_page(request)


def _authorise(conn: WebSocket, token: str) -> SceneRequest | None:
    """The activity scene if the connection's user owns the token, else None."""
    with get_database(conn).session() as session:
        user = user_from_connection(conn, session)
        if user is None:
            return None
        try:
            kept = kept_activity(_data_dir(conn), token, user.id)
        except NotFound:
            return None
        return _scene_request(kept)


@router.websocket("/activities/{token}")
async def viewer_activity_socket(websocket: WebSocket, token: ActivityToken) -> None:
    """Relay of the activity scene (authorised by the token's owner)."""
    await _relay(websocket, 0, "activity", lambda conn: _authorise(conn, token))
