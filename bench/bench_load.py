"""Mixed load on the whole product: 50 clients for 60 s, SQLite and PostgreSQL, one and
two server processes; prints throughput, p50/p95/p99 and the error count per phase.

Each client keeps one HTTP/1.1 connection and loops over a mix like a hospital system's:
compute only (40 %), store an analysis (25 %), read one back (20 %), list a patient's
analyses (14 %) and a report PDF (1 %). Any answer other than the expected status is an
error. The server is ``hipstress serve`` on a fresh database in a temporary directory
(PostgreSQL: a fresh schema in the local ``test`` database); ``--workers 2`` runs two
uvicorn processes on it.

Usage::

    .venv/bin/python bench/bench_load.py [--clients 50] [--seconds 60]
        [--backends sqlite postgres] [--workers 1 2] [--pdf-workers 0 1] [--json]

The PDFs' own p50/p99 and the p99 of everything else are printed too: a report written in
the server process (``--pdf-workers 0``) stalls the other requests in flight.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import random
import secrets
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import httpx

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_api import HIP_A, _Conn, _free_port, _seed, _wait_ready  # noqa: E402

PG_ADMIN_URL = "postgresql://postgres@127.0.0.1:5432/test"
_MIX = (("compute", 0.40), ("store", 0.25), ("read", 0.20), ("list", 0.14), ("pdf", 0.01))


def _database(backend: str, tmp: Path) -> tuple[str, str | None]:
    if backend == "sqlite":
        return f"sqlite:///{tmp / 'load.db'}", None
    import psycopg

    name = f"hs_bench_{secrets.token_hex(5)}"
    with psycopg.connect(PG_ADMIN_URL, autocommit=True) as conn:
        conn.execute(f'CREATE SCHEMA "{name}"')
    base = PG_ADMIN_URL.replace("postgresql://", "postgresql+psycopg://", 1)
    return f"{base}?options=-csearch_path%3D{name}", name


def _drop(schema: str | None) -> None:
    if schema is not None:
        import psycopg

        with psycopg.connect(PG_ADMIN_URL, autocommit=True) as conn:
            conn.execute(f'DROP SCHEMA IF EXISTS "{schema}" CASCADE')


async def _client(port: int, key: str, pid: int, ids: list[int], deadline: float,
                  seed: int, lat: dict[str, list[float]], errors: dict[str, int]) -> None:
    rnd = random.Random(seed)
    conn = _Conn(port, key)
    await conn.open()
    body = json.dumps(HIP_A).encode()
    kinds, weights = zip(*_MIX, strict=True)
    try:
        while time.perf_counter() < deadline:
            kind = rnd.choices(kinds, weights)[0]
            if kind == "compute":
                method, path, data, expect = "POST", "/api/v1/compute", body, 200
            elif kind == "store":
                method, path, data, expect = ("POST", f"/api/v1/patients/{pid}/analyses",
                                              body, 201)
            elif kind == "read":
                method, path, data, expect = ("GET", f"/api/v1/analyses/{rnd.choice(ids)}",
                                              b"", 200)
            elif kind == "list":
                method, path, data, expect = ("GET", f"/api/v1/patients/{pid}/analyses",
                                              b"", 200)
            else:
                method, path, data, expect = ("GET",
                                              f"/api/v1/analyses/{rnd.choice(ids)}/report.pdf",
                                              b"", 200)
            t0 = time.perf_counter()
            status, payload = await conn.request(method, path, data)
            lat[kind].append(time.perf_counter() - t0)
            if status != expect:
                errors[kind] += 1
            elif kind == "store":
                ids.append(json.loads(payload)["id"])
    finally:
        conn.close()


def _phase(backend: str, workers: int, clients: int, seconds: float,
           pdf_workers: int = 1) -> dict[str, Any]:
    tmp = Path(tempfile.mkdtemp(prefix="hipstress-load-"))
    url, schema = _database(backend, tmp)
    try:
        key = _seed(url)
        port = _free_port()
        env = {k: v for k, v in os.environ.items() if not k.startswith("HIPSTRESS_")}
        env.update({"HIPSTRESS_DATABASE_URL": url, "HIPSTRESS_DATA_DIR": str(tmp),
                    "HIPSTRESS_LOG_LEVEL": "WARNING", "HIPSTRESS_SECRET_KEY": "l" * 40,
                    "HIPSTRESS_PDF_WORKERS": str(pdf_workers)})
        exe = str(Path(sys.executable).with_name("hipstress"))
        log = open(tmp / "server.log", "wb")  # noqa: SIM115 - handed to the server
        server = subprocess.Popen([exe, "serve", "--port", str(port), "--workers",
                                   str(workers)], env=env, cwd=tmp,
                                  stdout=subprocess.DEVNULL, stderr=log)
        try:
            base = f"http://127.0.0.1:{port}"
            _wait_ready(base)
            h = {"X-API-Key": key}
            pid = httpx.post(base + "/api/v1/patients", json={"identifier": "LOAD-1"},
                             headers=h).json()["id"]
            ids = [httpx.post(f"{base}/api/v1/patients/{pid}/analyses", json=HIP_A,
                              headers=h).json()["id"] for _ in range(5)]
            lat: dict[str, list[float]] = {k: [] for k, _ in _MIX}
            errors: dict[str, int] = {k: 0 for k, _ in _MIX}
            load = os.getloadavg()[0]
            t0 = time.perf_counter()
            deadline = t0 + seconds

            async def run() -> None:
                await asyncio.gather(*(_client(port, key, pid, ids, deadline, i, lat, errors)
                                       for i in range(clients)))

            asyncio.run(run())
            wall = time.perf_counter() - t0
        finally:
            server.terminate()
            server.wait(20)
            log.close()
    finally:
        _drop(schema)
    every = sorted(x for v in lat.values() for x in v)
    n = len(every)

    def q(p: float, values: list[float] | None = None) -> float:
        v = every if values is None else sorted(values)
        return round(v[min(len(v) - 1, int(len(v) * p))] * 1e3, 1) if v else float("nan")

    others = [x for k, v in lat.items() if k != "pdf" for x in v]

    return {"backend": backend, "workers": workers, "clients": clients,
            "seconds": round(wall, 1), "requests": n, "per_s": round(n / wall, 1),
            "errors": sum(errors.values()), "errors_by_kind": errors,
            "p50_ms": q(0.50), "p95_ms": q(0.95), "p99_ms": q(0.99),
            "pdf_workers": pdf_workers, "pdf_p50_ms": q(0.5, lat["pdf"]),
            "pdf_p99_ms": q(0.99, lat["pdf"]), "others_p99_ms": q(0.99, others),
            "requests_by_kind": {k: len(v) for k, v in lat.items()},
            "load_average_before": load}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--clients", type=int, default=50)
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--backends", nargs="+", default=["sqlite", "postgres"])
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--pdf-workers", type=int, nargs="+", default=[1],
                    help="HIPSTRESS_PDF_WORKERS of the server (several: one phase each, "
                         "side by side; 0 = reports written in the server process)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    rows = [_phase(b, w, args.clients, args.seconds, pw)
            for b in args.backends for w in args.workers for pw in args.pdf_workers]
    if args.json:
        print(json.dumps(rows, indent=2))
        return 0
    print(f"HIPSTRESS mixed load, {args.clients} clients × {args.seconds:g} s, "
          f"{os.cpu_count()} CPUs (load generator on the same machine)")
    for r in rows:
        print(f"  {r['backend']:8} {r['workers']} process(es), {r['pdf_workers']} PDF "
              f"worker(s): {r['per_s']:7.1f} req/s, "
              f"p50 {r['p50_ms']} ms, p95 {r['p95_ms']} ms, p99 {r['p99_ms']} ms; "
              f"PDFs p50 {r['pdf_p50_ms']} / p99 {r['pdf_p99_ms']} ms, the rest p99 "
              f"{r['others_p99_ms']} ms; {r['errors']} errors of {r['requests']} (load "
              f"before {r['load_average_before']:.2f})")
    return 0 if all(r["errors"] == 0 for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
