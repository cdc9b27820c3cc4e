"""Helpers of the viewer tests: a real app under uvicorn, form login, viser frame decoding."""

from __future__ import annotations

import re
import socket
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import httpx

VISER_SUBPROTOCOL = "viser-v1.1.1"

HIP_A = {
    "l_mm": 199.1, "c_mm": 60.9, "h_mm": 143.1, "z_mm": 60.6, "x_mm": 17.4,
    "r_mm": 22.5, "ce_deg": 32.0, "weight_kg": 70.0,
    "necrosis": {"theta_deg": 4.0, "phi_deg": 180.0, "size_deg": 28.0},
}
PASSWORD = "correct horse battery"


@dataclass
class LiveApp:
    base_url: str
    ws_url: str
    analysis_id: int
    own_analysis_id: int  # an anonymous analysis of the researcher (no patient)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def seed(database_url: str) -> tuple[int, int]:
    """Users clinician/researcher, one patient with hip A, one anonymous analysis."""
    from app.core.db import Database
    from app.schemas.inputs import HipInputs
    from app.services.analyses import create_analysis
    from app.services.patients import PatientData, create_patient
    from app.services.users import create_user

    db = Database(database_url)
    db.migrate()
    with db.session() as session:
        clin, _ = create_user(session, username="clin", role="clinician", password=PASSWORD)
        res, _ = create_user(session, username="res", role="researcher", password=PASSWORD)
        patient = create_patient(session, PatientData(identifier="MRN-VIEW-1"), user=clin)
        a = create_analysis(session, HipInputs(**HIP_A), user=clin, patient_id=patient.id)
        anon = {k: v for k, v in HIP_A.items() if k != "necrosis"}
        b = create_analysis(session, HipInputs(**anon), user=res)
        session.commit()
        ids = (a.id, b.id)
    db.dispose()
    return ids


def run_app(tmp: Path) -> Iterator[LiveApp]:
    """Start the real application with uvicorn on a free loopback port."""
    import uvicorn

    from app.core.config import Settings
    from app.main import create_app

    url = f"sqlite:///{tmp / 'viewer.db'}"
    analysis_id, own_id = seed(url)
    settings = Settings(database_url=url, data_dir=tmp, secret_key="x" * 40,
                        environment="test", log_json=False)
    app = create_app(settings)
    port = free_port()
    config = uvicorn.Config(app, host="127.0.0.1", port=port, log_level="warning",
                            lifespan="on")
    server = uvicorn.Server(config)
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    deadline = time.monotonic() + 30
    while not server.started:
        if time.monotonic() > deadline or not thread.is_alive():
            raise RuntimeError("uvicorn did not start")
        time.sleep(0.05)
    try:
        yield LiveApp(f"http://127.0.0.1:{port}", f"ws://127.0.0.1:{port}", analysis_id,
                      own_id)
    finally:
        server.should_exit = True
        thread.join(timeout=15)


def login(base_url: str, username: str, password: str = PASSWORD) -> httpx.Client:
    """A client logged in through the login form (CSRF token included)."""
    client = httpx.Client(base_url=base_url, follow_redirects=False, timeout=20)
    page = client.get("/login")
    page.raise_for_status()
    match = re.search(r'name="csrf_token"\s+value="([^"]+)"', page.text) or re.search(
        r'value="([^"]+)"\s+name="csrf_token"', page.text)
    assert match, "login page has no CSRF token"
    r = client.post("/login", data={"username": username, "password": password,
                                     "csrf_token": match.group(1), "next": "/"})
    assert r.status_code in (302, 303), r.text[:300]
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
