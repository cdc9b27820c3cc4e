"""Helpers of the viewer tests: records on the live server, form login, viser frames.

The server itself is the conftest's ``live_server`` (``hipstress serve`` in a subprocess,
SQLite or PostgreSQL); these helpers add the analyses the viewer tests look at.
"""

from __future__ import annotations

import json
import secrets
import struct
from dataclasses import dataclass
from typing import Any

import httpx
import numpy as np

from tests.conftest import HIP_A_NECROSIS, PASSWORD, csrf_from

VISER_SUBPROTOCOL = "viser-v1.1.1"

HIP_A = dict(HIP_A_NECROSIS)


@dataclass
class LiveApp:
    """The session's live server (``hipstress serve``) and the viewer's test records."""

    base_url: str
    ws_url: str
    analysis_id: int  # hip A with necrosis, of a patient (clinician's)
    own_analysis_id: int  # an anonymous analysis of the researcher (no patient)
    other_analysis_id: int  # the same patient's hip with ϑCE = 24° (clinician's)


def seed(database_url: str) -> tuple[int, int, int]:
    """One patient with hip A and a second hip (by ``clin``), and one anonymous analysis
    (by ``res``)."""
    from app.core.db import Database
    from app.schemas.inputs import HipInputs
    from app.services.analyses import create_analysis
    from app.services.patients import PatientData, create_patient
    from app.services.users import get_user

    db = Database(database_url)
    with db.session() as session:
        clin = get_user(session, "clin")
        res = get_user(session, "res")
        patient = create_patient(
            session, PatientData(identifier=f"VIEW-{secrets.token_hex(6)}"), user=clin)
        a = create_analysis(session, HipInputs(**HIP_A), user=clin, patient_id=patient.id)
        anon = {k: v for k, v in HIP_A.items() if k != "necrosis"}
        b = create_analysis(session, HipInputs(**anon), user=res)
        c = create_analysis(session, HipInputs(**{**anon, "ce_deg": 24.0}), user=clin,
                            patient_id=patient.id)
        session.commit()
        ids = (a.id, b.id, c.id)
    db.dispose()
    return ids


def live_app(server: Any) -> LiveApp:
    """Viewer records on the database of the conftest's ``live_server``."""
    analysis_id, own_id, other_id = seed(server.database_url)
    return LiveApp(server.url, server.url.replace("http://", "ws://"), analysis_id, own_id,
                   other_id)


def login(base_url: str, username: str, password: str = PASSWORD) -> httpx.Client:
    """A client logged in through the login form (CSRF token included)."""
    client = httpx.Client(base_url=base_url, follow_redirects=False, timeout=20)
    page = client.get("/login")
    page.raise_for_status()
    r = client.post("/login", data={"username": username, "password": password,
                                     "csrf_token": csrf_from(page.text), "next": "/"})
    assert r.status_code == 303, r.text[:300]
    return client


def cookie_header(client: httpx.Client) -> str:
    return "; ".join(f"{c.name}={c.value}" for c in client.cookies.jar)


def camera_message() -> bytes:
    """The first message viser's client sends: its camera (msgpack, uncompressed)."""
    import msgpack

    return bytes(msgpack.packb({
        "type": "ViewerCameraMessage",
        "wxyz": [1.0, 0.0, 0.0, 0.0], "position": [0.0, -2.0, 4.5], "fov": 0.9,
        "near": 0.01, "far": 1000.0, "image_height": 600, "image_width": 800,
        "look_at": [0.0, 0.0, 0.0], "up_direction": [0.0, 0.0, 1.0],
    }))


def decode_frame(frame: bytes) -> list[dict[str, Any]]:
    """Messages of one server frame: zstd-compressed msgpack + raw aligned buffers.

    Binary placeholders ``{"__binary_index": i, "dtype": ...}`` are replaced by bytes.
    """
    import msgpack
    import zstandard

    raw_size = int.from_bytes(frame[:8], "little")
    comp_size = int.from_bytes(frame[8:16], "little")
    inner = zstandard.ZstdDecompressor().decompress(
        frame[16:16 + comp_size], max_output_size=raw_size)
    data = msgpack.unpackb(inner, raw=False)
    lengths = data.get("binaryBufferLengths") or []
    buffers = []
    offset = 16 + comp_size
    for n in lengths:
        offset += (8 - offset % 8) % 8
        buffers.append(frame[offset:offset + n])
        offset += n

    def fill(obj: Any) -> Any:
        if isinstance(obj, dict):
            if "__binary_index" in obj and "dtype" in obj:
                return {"dtype": obj["dtype"], "bytes": buffers[obj["__binary_index"]]}
            return {k: fill(v) for k, v in obj.items()}
        if isinstance(obj, list):
            return [fill(v) for v in obj]
        return obj

    return [fill(m) for m in data["messages"]]


def run_async(coro: Any) -> Any:
    """``asyncio.run`` in a fresh thread: Playwright's sync API (the session's chromium)
    keeps an event loop running in the main thread, where asyncio.run would refuse."""
    import asyncio
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(max_workers=1) as pool:
        return pool.submit(asyncio.run, coro).result()


async def messages_from(ws: Any, seconds: float, quiet: float = 1.0) -> Any:
    """Yield the decoded messages of a viser websocket, one frame's list at a time, for
    up to ``seconds`` [s], checking the clock every ``quiet`` seconds when nothing
    arrives."""
    import asyncio

    loop = asyncio.get_running_loop()
    deadline = loop.time() + seconds
    while loop.time() < deadline:
        try:
            frame = await asyncio.wait_for(ws.recv(), timeout=quiet)
        except TimeoutError:
            continue
        assert isinstance(frame, bytes)
        yield decode_frame(frame)


def glb_colours(glb: bytes) -> tuple[dict[str, Any], np.ndarray]:
    """JSON of a binary glTF and the RGBA uint8 COLOR_0 of its first primitive."""
    magic, _version, _length = struct.unpack_from("<4sII", glb, 0)
    assert magic == b"glTF"
    json_len, json_type = struct.unpack_from("<I4s", glb, 12)
    assert json_type == b"JSON"
    doc = json.loads(glb[20:20 + json_len])
    bin_start = 20 + json_len
    bin_len, bin_type = struct.unpack_from("<I4s", glb, bin_start)
    assert bin_type == b"BIN\x00"
    binary = glb[bin_start + 8: bin_start + 8 + bin_len]
    attrs = doc["meshes"][0]["primitives"][0]["attributes"]
    acc = doc["accessors"][attrs["COLOR_0"]]
    view = doc["bufferViews"][acc["bufferView"]]
    assert acc["componentType"] == 5121 and acc["type"] == "VEC4"  # uint8 RGBA
    start = view.get("byteOffset", 0) + acc.get("byteOffset", 0)
    colours = np.frombuffer(binary, np.uint8, count=acc["count"] * 4, offset=start)
    return doc, colours.reshape(-1, 4)


def glb_positions(glb: bytes) -> np.ndarray:
    """POSITION (float32 VEC3) of the first primitive of a binary glTF."""
    json_len = struct.unpack_from("<I", glb, 12)[0]
    doc = json.loads(glb[20:20 + json_len])
    binary = glb[20 + json_len + 8:]
    acc = doc["accessors"][doc["meshes"][0]["primitives"][0]["attributes"]["POSITION"]]
    view = doc["bufferViews"][acc["bufferView"]]
    assert acc["componentType"] == 5126 and acc["type"] == "VEC3"  # float32
    start = view.get("byteOffset", 0) + acc.get("byteOffset", 0)
    return np.frombuffer(binary, "<f4", count=acc["count"] * 3, offset=start).reshape(-1, 3)
