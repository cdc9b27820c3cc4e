"""HTTP load benchmark of the REST API on loopback (SQLite in a temporary directory).

Starts ``hipstress serve`` on a free port, then drives it with a small asyncio HTTP/1.1
keep-alive client (light enough not to be the bottleneck) and prints:

- compute-and-store (``POST /api/v1/patients/{id}/analyses``) requests/s and p50/p99
  latency at 1 and 32 concurrent clients;
- compute only (``POST /api/v1/compute``) for comparison;
- report PDF time (``GET /api/v1/analyses/{id}/report.pdf``): first request of an analysis
  (figures and PDF built) and repeated (cached).

Bounded in count and time: every phase stops after ``--requests`` requests or
``--seconds`` seconds, whichever comes first. Targets (issue 4): ≥ 300 stored analyses/s,
p99 < 50 ms at 32 clients, PDF < 1 s.

Usage::

    .venv/bin/python bench/bench_api.py [--requests 3000] [--seconds 20] [--json]
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import httpx

ROOT = Path(__file__).resolve().parents[1]
HIP_A = {"l_mm": 199.1, "c_mm": 60.9, "h_mm": 143.1, "z_mm": 60.6, "x_mm": 17.4,
         "r_mm": 22.5, "ce_deg": 32.0, "weight_kg": 70.0}


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _cpu_seconds(pid: int) -> float | None:
    """User + system CPU time of a process [s] (Linux /proc; None elsewhere)."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return None
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _wait_ready(base: str) -> None:
    """Wait up to ~30 s for ``base/readyz`` to answer 200."""
    for _ in range(300):
        try:
            if httpx.get(base + "/readyz", timeout=1).status_code == 200:
                return
        except httpx.HTTPError:
            time.sleep(0.1)
    raise SystemExit("server did not start")


def _seed(url: str) -> str:
    sys.path.insert(0, str(ROOT))
    from app.core.db import Database
    from app.services.users import create_api_key, ensure_admin

    db = Database(url)
    db.migrate()
    with db.session() as s:
        ensure_admin(s, "bench-kestrel-hips-77")
        key = create_api_key(s, name="bench", role="clinician").key
    db.dispose()
    return key


class _Conn:
    """One keep-alive HTTP/1.1 connection (Content-Length bodies only)."""

    def __init__(self, port: int, key: str) -> None:
        self.port = port
        self.key = key
        self.reader: asyncio.StreamReader | None = None
        self.writer: asyncio.StreamWriter | None = None

    async def open(self) -> None:
        self.reader, self.writer = await asyncio.open_connection("127.0.0.1", self.port)

    async def request(self, method: str, path: str, body: bytes = b"") -> tuple[int, bytes]:
        assert self.reader is not None and self.writer is not None
        head = (f"{method} {path} HTTP/1.1\r\nHost: 127.0.0.1\r\nX-API-Key: {self.key}\r\n"
                f"Content-Type: application/json\r\nContent-Length: {len(body)}\r\n\r\n")
        self.writer.write(head.encode() + body)
        await self.writer.drain()
        status_line = await self.reader.readline()
        status = int(status_line.split()[1])
        length = 0
        while True:
            line = await self.reader.readline()
            if line in (b"\r\n", b""):
                break
            name, _, value = line.partition(b":")
            if name.strip().lower() == b"content-length":
                length = int(value)
        payload = await self.reader.readexactly(length) if length else b""
        return status, payload

    def close(self) -> None:
        if self.writer is not None:
            self.writer.close()


def _measure(server_pid: int, port: int, key: str, path: str, body: bytes, clients: int,
             requests: int, seconds: float, expect: int) -> dict[str, Any]:
    """One load phase, with the server's CPU time per request (robust to other load on
    the machine, unlike requests/s)."""
    cpu0 = _cpu_seconds(server_pid) if server_pid else None
    out = asyncio.run(_load(port, key, path, body, clients, requests, seconds, expect))
    cpu1 = _cpu_seconds(server_pid)
    if cpu0 is not None and cpu1 is not None:
        out["server_cpu_ms_per_request"] = round((cpu1 - cpu0) / out["requests"] * 1e3, 3)
    return out


async def _load(port: int, key: str, path: str, body: bytes, clients: int, requests: int,
                seconds: float, expect: int) -> dict[str, Any]:
    latencies: list[float] = []
    errors = 0
    remaining = requests
    deadline = time.perf_counter() + seconds

    async def client() -> None:
        nonlocal remaining, errors
        conn = _Conn(port, key)
        await conn.open()
        try:
            while remaining > 0 and time.perf_counter() < deadline:
                remaining -= 1
                t0 = time.perf_counter()
                status, _ = await conn.request("POST", path, body)
                latencies.append(time.perf_counter() - t0)
                if status != expect:
                    errors += 1
        finally:
            conn.close()

    t0 = time.perf_counter()
    await asyncio.gather(*(client() for _ in range(clients)))
    wall = time.perf_counter() - t0
    lat = sorted(latencies)
    n = len(lat)
    return {
        "clients": clients, "requests": n, "errors": errors, "seconds": round(wall, 3),
        "per_s": round(n / wall, 1),
        "p50_ms": round(lat[n // 2] * 1e3, 2),
        "p99_ms": round(lat[min(n - 1, int(n * 0.99))] * 1e3, 2),
        "mean_ms": round(statistics.fmean(lat) * 1e3, 2),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--requests", type=int, default=3000, help="max requests per phase")
    ap.add_argument("--seconds", type=float, default=20.0, help="max seconds per phase")
    ap.add_argument("--clients", type=int, nargs="+", default=[1, 32])
    ap.add_argument("--pdfs", type=int, default=5, help="analyses whose PDF is timed")
    ap.add_argument("--workers", type=int, default=1,
                    help="uvicorn worker processes (server CPU is then not measured)")
    ap.add_argument("--json", action="store_true", help="print the figures as JSON")
    args = ap.parse_args(argv)

    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    tmp = Path(tempfile.mkdtemp(prefix="hipstress-bench-"))
    url = f"sqlite:///{tmp / 'bench.db'}"
    key = _seed(url)
    port = _free_port()
    env = {k: v for k, v in os.environ.items() if not k.startswith("HIPSTRESS_")}
    env.update({"HIPSTRESS_DATABASE_URL": url, "HIPSTRESS_DATA_DIR": str(tmp),
                "HIPSTRESS_LOG_LEVEL": "WARNING", "HIPSTRESS_SECRET_KEY": "b" * 40})
    exe = str(Path(sys.executable).with_name("hipstress"))
    server = subprocess.Popen([exe, "serve", "--port", str(port), "--workers",
                               str(args.workers)], env=env, cwd=tmp,
                              stdout=subprocess.DEVNULL, stderr=open(tmp / "server.log", "wb"))
    out: dict[str, Any] = {"load_average_before": load, "store": [], "compute": [],
                           "pdf": {}}
    try:
        base = f"http://127.0.0.1:{port}"
        _wait_ready(base)
        h = {"X-API-Key": key}
        pid_for_cpu = server.pid if args.workers == 1 else 0
        pid = httpx.post(base + "/api/v1/patients", json={"identifier": "BENCH-1"},
                         headers=h).json()["id"]
        body = json.dumps(HIP_A).encode()
        store_path = f"/api/v1/patients/{pid}/analyses"
        asyncio.run(_load(port, key, store_path, body, 8, 200, 5, 201))  # warm-up
        for c in args.clients:
            out["store"].append(_measure(pid_for_cpu, port, key, store_path, body, c,
                                         args.requests, args.seconds, 201))
        for c in args.clients:
            out["compute"].append(_measure(pid_for_cpu, port, key, "/api/v1/compute", body, c,
                                           args.requests, args.seconds, 200))
        time.sleep(2)  # let the start-up warm-up of the PDF renderer finish
        first, cached = [], []
        with httpx.Client(base_url=base, headers=h, timeout=60) as c:
            for i in range(args.pdfs):
                a = c.post(store_path, json={**HIP_A, "ce_deg": 20.0 + i,
                                             "necrosis": {"theta_deg": 4, "phi_deg": 180,
                                                          "size_deg": 28}}).json()
                t0 = time.perf_counter()
                r = c.get(f"/api/v1/analyses/{a['id']}/report.pdf")
                first.append(time.perf_counter() - t0)
                assert r.status_code == 200 and r.content.startswith(b"%PDF")
                t0 = time.perf_counter()
                c.get(f"/api/v1/analyses/{a['id']}/report.pdf").raise_for_status()
                cached.append(time.perf_counter() - t0)
        out["pdf"] = {"first_ms": [round(x * 1e3) for x in first],
                      "first_median_ms": round(statistics.median(first) * 1e3),
                      "cached_median_ms": round(statistics.median(cached) * 1e3, 1),
                      "bytes": len(r.content)}
    except Exception:
        print((tmp / "server.log").read_text()[-3000:], file=sys.stderr)
        raise
    finally:
        server.terminate()
        server.wait(15)
    if args.json:
        print(json.dumps(out, indent=2))
        return 0
    print(f"HIPSTRESS API on loopback, SQLite, {args.workers} uvicorn worker(s), "
          f"{os.cpu_count()} CPUs, "
          f"load average before the run {load:.2f}")
    for title, rows in (("compute and store  POST /api/v1/patients/{id}/analyses",
                         out["store"]), ("compute only       POST /api/v1/compute",
                                         out["compute"])):
        print(title)
        for r in rows:
            print(f"  {r['clients']:>3} clients: {r['per_s']:8.1f} req/s  p50 {r['p50_ms']:7.2f}"
                  f" ms  p99 {r['p99_ms']:7.2f} ms  ({r['requests']} requests, "
                  f"{r['errors']} errors; server CPU "
                  f"{r.get('server_cpu_ms_per_request', float('nan')):.2f} ms/request)")
    p = out["pdf"]
    print(f"report PDF: first request {p['first_median_ms']} ms (median of "
          f"{len(p['first_ms'])}: {p['first_ms']}), cached {p['cached_median_ms']} ms, "
          f"{p['bytes']} bytes")
    return 0


if __name__ == "__main__":
    sys.exit(main())
