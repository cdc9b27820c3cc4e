"""The interactive 3D stress viewer, on the application's own origin and login.

- ``GET /viewer/analyses/{id}`` serves viser's bundled client page (the iframe of the
  result page) to a logged-in user who may see that analysis.
- ``GET /viewer/analyses/{id}/muscles`` (and its websocket on the same path): the
  muscle-model scene of the analysed pelvis, muscles as tubes (width ∝ PCSA, colour ∝
  force of the static optimisation).
- ``GET /viewer/analyses/{id}/scene.viser``: the stress scene as a static file, played
  by ``GET /viewer/analyses/{id}/static`` (viser's client with ``?playbackPath=``).
- ``GET /viewer/analyses/{id}/preview.png``: a static picture of the sphere from the
  viewer's initial camera; the result page shows it in the frame's place until the
  client (``static/js/viewer-ready.js``, loaded into its page) reports the sphere drawn.
- ``WS /viewer/analyses/{id}`` (the same path: the client connects to its own URL) is
  the relay. It authenticates the connection (session cookie or API key), checks the
  Origin and the right to see the analysis *before* accepting, accepts the client's
  ``viser-v1.1.1`` subprotocol, then forwards frames both ways to the private viser
  server with a one-time ticket bound to that analysis. Refused connections get an
  HTTP 403 at the handshake and never a scene message. For the stress map the relay
  also sends a provisional camera message at once (viser builds a client's scene only
  after its first camera message, which the browser sends seconds later, once its
  bundle has run), so the sphere is built and on its way while the client starts.
"""

from __future__ import annotations

import asyncio
import contextlib
import dataclasses
import logging
from collections.abc import Callable
from functools import lru_cache
from pathlib import Path
from typing import Annotated, Any
from urllib.parse import urlsplit

import msgspec
import websockets
from fastapi import APIRouter, Request, WebSocket
from fastapi import Path as PathParam
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import HTMLResponse, RedirectResponse, Response
from sqlalchemy.orm import Session
from starlette.websockets import WebSocketDisconnect

from app.api.deps import PageUser, SessionDep, user_from_connection
from app.core.clock import fmt_time
from app.core.db import get_database
from app.core.resources import asset_dir
from app.models import Analysis, Patient, User
from app.services import audit
from app.services.analyses import get_analysis_for_user
from app.services.errors import NotFound
from app.services.reports import side_of
from app.viewer.drawing import provisional_camera_message
from app.viewer.service import SUBPROTOCOL, SceneRequest, service_for

__all__ = ["router", "client_html"]

log = logging.getLogger(__name__)

router = APIRouter(prefix="/viewer", tags=["viewer"], include_in_schema=False)

#: Client → server message types never forwarded: the share button would open a public
#: tunnel to the private server.
_BLOCKED_TYPES = frozenset({"ShareUrlRequest", "ShareUrlDisconnect"})
_MAX_FRAME = 64 * 1024 * 1024  # renders for "save image" are a few MB

# Close codes (RFC 6455 / viser's client).
_POLICY = 1008
_VERSION_MISMATCH = 1002  # the viser client shows "version mismatch" for this one
_UNAVAILABLE = 1011
_RECHECK_S = 30.0  # interval of the access re-check of an open viewer connection [s]


@lru_cache(maxsize=1)
def client_html() -> bytes:
    """viser's bundled single-file client (``viser/client/build/index.html``), titled,
    with ``static/js/viewer-ready.js`` and ``viewer-layout.js`` inlined before viser's
    code."""
    import viser

    page = (Path(viser.__file__).parent / "client" / "build" / "index.html").read_bytes()
    page = page.replace(b"<title>Viser</title>", b"<title>HIPSTRESS 3D viewer</title>", 1)
    # Tells the result page when the sphere is drawn (it shows a static map until then;
    # it does nothing outside a frame). Inline: as a file it would hold the page's
    # DOMContentLoaded, hence viser's start, until fetched (the page's own policy is
    # frame-ancestors only, as viser's loader is an inline script too).
    ready = (asset_dir("static") / "js" / "viewer-ready.js").read_bytes()
    # Keeps the panel and viser's software-WebGL notice off the sphere on small screens
    # (static/js/viewer-layout.js).
    notice = (asset_dir("static") / "js" / "viewer-layout.js").read_bytes()
    return page.replace(b"<head>", b"<head>\n<script>" + ready + b"</script>\n<script>"
                        + notice + b"</script>", 1)


@lru_cache(maxsize=1)
def _client_html_gzip() -> bytes:
    import gzip

    return gzip.compress(client_html(), compresslevel=6, mtime=0)


def _has_scene(results: Any) -> bool:
    # A hip the contact-stress model cannot describe has no stress to map.
    return (isinstance(results, dict) and isinstance(results.get("stress"), dict)
            and results["stress"].get("valid", True) is not False)


def _has_muscles(inputs: Any) -> bool:
    keys = ("l_mm", "c_mm", "h_mm", "z_mm", "x_mm", "r_mm")
    return isinstance(inputs, dict) and all(k in inputs for k in keys)


#: Ids beyond PostgreSQL's INTEGER (and SQLite's 64-bit) range are refused before any
#: query (422 on pages, policy close on websockets) instead of a database error.
ViewerId = Annotated[int, PathParam(ge=1, le=2**31 - 1, description="analysis id")]

_NOTHING_TO_SHOW = {
    "stress": "this analysis has no contact stress to show",
    "muscles": "this analysis has no pelvic geometry for the muscle model",
}


def _viewable(session: Session, analysis_id: int, user: User, kind: str,
              action: str | None = None) -> Analysis:
    """The analysis if ``user`` may see it and it has what scene ``kind`` needs
    (raises :class:`NotFound` otherwise, alike for both cases); with ``action``, the
    read is audited under that name."""
    analysis = get_analysis_for_user(session, analysis_id, user)
    usable = _has_muscles(analysis.inputs) if kind == "muscles" else _has_scene(
        analysis.results)
    if not usable:
        raise NotFound(_NOTHING_TO_SHOW[kind])
    if action is not None:
        audit.record_access(session, user=user, action=action, entity="analysis",
                            entity_id=analysis.id)
    return analysis


def _scene_request(session: Session, analysis: Analysis, kind: str, user: User,
                   muscle_view: Any = None) -> SceneRequest:
    side = side_of(session, analysis)
    title = f"Analysis {analysis.id}"
    record = f"HIPSTRESS · analysis #{analysis.id}"
    if analysis.patient_id is not None and user.may_see_patients:
        patient = session.get(Patient, analysis.patient_id)
        if patient is not None:
            record += f" · patient {patient.identifier}"
    caption = [record, f"{fmt_time(analysis.created_at)} · "
                       + (f"{side} hip" if side else "side not recorded (right-hip convention)")]
    if analysis.superseded_by is not None:
        # A corrected analysis says so wherever it is shown, the 3D view included.
        title += f" — SUPERSEDED by analysis {analysis.superseded_by}"
        caption.append(f"SUPERSEDED by analysis #{analysis.superseded_by}")
    view = muscle_view if isinstance(muscle_view, dict) else {}
    return SceneRequest(analysis_id=analysis.id, inputs=dict(analysis.inputs),
                        results=dict(analysis.results), title=title, kind=kind, side=side,
                        caption=tuple(caption), model=str(view.get("model", "9")),
                        criterion=str(view.get("criterion", "F3")))


def _client_page(request: Request) -> HTMLResponse:
    gzipped = "gzip" in request.headers.get("accept-encoding", "")
    body = _client_html_gzip() if gzipped else client_html()
    extra = {"Content-Encoding": "gzip"} if gzipped else {}
    return HTMLResponse(
        body,
        headers={
            **extra,
            "Vary": "Accept-Encoding",
            "Cache-Control": "private, no-store",
            # The result page embeds this page in an iframe of the same origin.
            "X-Frame-Options": "SAMEORIGIN",
            "Content-Security-Policy": "frame-ancestors 'self'",
            "Referrer-Policy": "same-origin",
        },
    )


@router.get("/analyses/{analysis_id}", response_class=HTMLResponse, name="viewer_page")
def viewer_page(
    request: Request, analysis_id: ViewerId, user: PageUser, session: SessionDep
) -> HTMLResponse:
    """The 3D stress map of one analysis (viser's client, talking to the relay below)."""
    _viewable(session, analysis_id, user, "stress", "analysis.view_3d_page")
    return _client_page(request)


@router.get("/analyses/{analysis_id}/muscles", response_class=HTMLResponse,
            name="viewer_muscles_page")
def viewer_muscles_page(
    request: Request, analysis_id: ViewerId, user: PageUser, session: SessionDep,
    model: str | None = None, criterion: str | None = None,
) -> HTMLResponse:
    """The muscle-model scene of one analysis' pelvis (static optimisation); ``model``
    and ``criterion`` (as chosen on the muscle page) are what it opens on."""
    from hipmodel.optimisation import CRITERIA, MODELS

    _viewable(session, analysis_id, user, "muscles", "analysis.view_3d_page")
    # viser's client connects its websocket to the page's path without the query: the
    # choice travels in the (signed) session cookie.
    if model in MODELS and criterion in CRITERIA:
        request.session["muscle_view"] = {"model": model, "criterion": criterion}
    return _client_page(request)


@router.get("/analyses/{analysis_id}/scene.viser", name="viewer_scene_file")
def viewer_scene_file(
    request: Request, analysis_id: ViewerId, user: PageUser, session: SessionDep
) -> Response:
    """The stress scene as a static ``.viser`` file (with Content-Length, as viser's
    playback client requires), for ``/viewer/analyses/{id}/static`` or archiving."""
    analysis = _viewable(session, analysis_id, user, "stress")
    audit.record_access(session, user=user, action="analysis.view_3d", entity="analysis",
                        entity_id=analysis.id)
    data = service_for(request.app).export_scene(
        _scene_request(session, analysis, "stress", user))
    return Response(
        data, media_type="application/octet-stream",
        headers={"Cache-Control": "private, max-age=300",
                 "Content-Disposition": f'inline; filename="analysis-{analysis.id}.viser"'},
    )


@router.get("/analyses/{analysis_id}/preview.png", name="viewer_preview")
def viewer_preview(
    request: Request, analysis_id: ViewerId, user: PageUser, session: SessionDep
) -> Response:
    """A static picture of the sphere from the viewer's initial camera, shown by the
    result page in the viewer's place until the 3D view has drawn it."""
    analysis = _viewable(session, analysis_id, user, "stress", "analysis.view_3d_preview")
    try:
        data = service_for(request.app).preview(
            _scene_request(session, analysis, "stress", user))
    except (ValueError, KeyError, TypeError):  # a record the scene cannot be built of
        log.exception("stress preview failed", extra={"analysis": analysis.id})
        raise NotFound("this analysis has no stress map to show") from None
    return Response(data, media_type="image/png",
                    headers={"Cache-Control": "private, max-age=300"})


@router.get("/analyses/{analysis_id}/static", response_class=HTMLResponse,
            name="viewer_static_page")
def viewer_static_page(
    request: Request, analysis_id: ViewerId, user: PageUser, session: SessionDep
) -> Response:
    """viser's client playing the static scene file (no websocket, no controls)."""
    analysis = _viewable(session, analysis_id, user, "stress", "analysis.view_3d_page")
    scene_path = f"/viewer/analyses/{analysis.id}/scene.viser"
    # Only our own scene file: a crafted playbackPath could show someone else's picture.
    if request.query_params.get("playbackPath") != scene_path or len(request.query_params) != 1:
        return RedirectResponse(f"{request.url.path}?playbackPath={scene_path}",
                                status_code=303)
    return _client_page(request)


def _authorise(conn: WebSocket, analysis_id: int, kind: str) -> SceneRequest | None:
    """The scene this connection may see, or None (unknown user, no access, no data)."""
    with get_database(conn).session() as session:
        user = user_from_connection(conn, session)
        if user is None:
            return None
        try:
            analysis = _viewable(session, analysis_id, user, kind)
        except NotFound:
            return None
        # The scene shows the patient's geometry and results: a read like the report.
        audit.record_access(session, user=user, action=f"analysis.view_3d_{kind}"
                            if kind != "stress" else "analysis.view_3d", entity="analysis",
                            entity_id=analysis.id, channel="web")
        return _scene_request(session, analysis, kind, user, conn.session.get("muscle_view"))


def _same_origin(conn: WebSocket) -> bool:
    """Browsers send Origin on websockets; refuse cross-site pages (CSWSH)."""
    origin = conn.headers.get("origin")
    if origin is None:  # non-browser clients (API keys, tests)
        return True
    # Behind a reverse proxy that rewrites Host, the public name is X-Forwarded-Host. A
    # page cannot set either header on a browser's websocket handshake, so accepting
    # both keeps cross-site pages out.
    hosts = {conn.headers.get("host", ""), conn.headers.get("x-forwarded-host", "")}
    return urlsplit(origin).netloc.lower() in {h.lower() for h in hosts if h}


def _blocked(data: bytes) -> bool:
    try:
        message = msgspec.msgpack.decode(data)
    except msgspec.DecodeError:
        return True
    return not isinstance(message, dict) or message.get("type") in _BLOCKED_TYPES


@router.websocket("/analyses/{analysis_id}")
async def viewer_socket(websocket: WebSocket, analysis_id: ViewerId) -> None:
    """Relay of the stress map between the browser's viser client and the private server."""
    await _relay(websocket, analysis_id, "stress")


@router.websocket("/analyses/{analysis_id}/muscles")
async def viewer_muscles_socket(websocket: WebSocket, analysis_id: ViewerId) -> None:
    """Relay of the muscle-model scene."""
    await _relay(websocket, analysis_id, "muscles")


async def _relay(websocket: WebSocket, analysis_id: int, kind: str,
                 authorise: Callable[[WebSocket], SceneRequest | None] | None = None) -> None:
    """Authorise, then forward frames both ways to the private viser server.

    ``authorise`` (run in the thread pool, at the handshake and every
    :data:`_RECHECK_S`) gives the scene of the connection or None; by default the
    analysis ``analysis_id`` for scene ``kind``. The activity relay passes its own.
    """

    def check(conn: WebSocket) -> SceneRequest | None:
        if authorise is not None:
            return authorise(conn)
        return _authorise(conn, analysis_id, kind)

    offered: list[str] = list(websocket.scope.get("subprotocols") or [])
    if not _same_origin(websocket):
        await websocket.close(code=_POLICY)
        return
    request = await run_in_threadpool(check, websocket)
    if request is None:
        await websocket.close(code=_POLICY)
        return
    if SUBPROTOCOL not in offered:
        other = next((p for p in offered if p.startswith("viser-v")), None)
        if other is None:
            await websocket.close(code=_POLICY)
            return
        # Tell an outdated cached client why, as viser's own server does.
        await websocket.accept(subprotocol=other)
        await websocket.close(
            code=_VERSION_MISMATCH,
            reason=f"Version mismatch. Client: {other[7:]}, Server: {SUBPROTOCOL[7:]}",
        )
        return

    service = service_for(websocket.app)
    early = kind == "stress"  # the stress sphere is built while the browser's viewer loads
    if early:
        request = dataclasses.replace(request, early=True)
    try:
        ticket = await run_in_threadpool(service.issue_ticket, request)
    except Exception:  # noqa: BLE001 - viser could not start: refuse, do not crash
        log.exception("viewer service unavailable")
        await websocket.close(code=_POLICY)
        return
    try:
        upstream = await websockets.connect(
            service.upstream_url(ticket),
            subprotocols=[websockets.Subprotocol(SUBPROTOCOL)],
            max_size=_MAX_FRAME,
            compression=None,
            open_timeout=10,
        )
    except (OSError, websockets.WebSocketException, TimeoutError):
        service.revoke(ticket)
        log.exception("viewer upstream unavailable")
        await websocket.close(code=_UNAVAILABLE)
        return

    await websocket.accept(subprotocol=SUBPROTOCOL)
    if early:
        await upstream.send(provisional_camera_message())

    async def downstream() -> None:
        async for frame in upstream:
            if isinstance(frame, bytes):
                await websocket.send_bytes(frame)
            else:
                await websocket.send_text(frame)

    async def upstream_pump() -> None:
        while True:
            message = await websocket.receive()
            if message["type"] == "websocket.disconnect":
                return
            data = message.get("bytes")
            if data is None:
                continue  # the viser client only sends binary frames
            if not _blocked(data):
                await upstream.send(data)

    async def recheck() -> None:
        # The session cookie stays valid while the socket is open; re-check the user and
        # the access right now and then (deactivated account, deleted patient, role).
        while True:
            await asyncio.sleep(_RECHECK_S)
            if await run_in_threadpool(check, websocket) is None:
                return

    tasks = [asyncio.create_task(downstream()), asyncio.create_task(upstream_pump()),
             asyncio.create_task(recheck())]
    try:
        await asyncio.wait(tasks, return_when=asyncio.FIRST_COMPLETED)
    finally:
        for task in tasks:
            task.cancel()
        for task in tasks:
            with contextlib.suppress(
                asyncio.CancelledError, websockets.ConnectionClosed, WebSocketDisconnect,
                RuntimeError,
            ):
                await task
        await upstream.close()
        service.revoke(ticket)  # no-op once redeemed
        with contextlib.suppress(RuntimeError, WebSocketDisconnect):
            await websocket.close(code=1001)
