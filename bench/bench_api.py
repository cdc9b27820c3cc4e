"""HTTP benchmark of the API write path: this tree against a baseline, side by side.

For each database (SQLite in a temporary directory, PostgreSQL in a fresh schema of the
local ``test`` database) and each server size (one and two uvicorn processes) it starts
``hipstress serve`` twice on a fresh database — once from the **baseline** (``git
archive`` of ``--baseline``, by default b8c441f — main before the write-path work of
issue 14 — extracted to a temporary directory) and
once from **this tree**, both started the same way — and drives each with 32 keep-alive
clients storing analyses (``POST /api/v1/patients/{id}/analyses``). It prints, old and
new and their ratio:

- server CPU per stored analysis [ms] (user + system time of the server processes over
  the phase, from /proc; robust to other load, unlike the rates);
- stored analyses per second, p50 and p99 latency at 32 clients;

then, for one process of each, the stalls a probe (bench/_probe.py) saw in the same
load: garbage-collector pauses, event-loop lag, slow COMMITs (a SQLite commit that runs
a WAL checkpoint fsyncs), waits for SQLite's write lock, PostgreSQL pre-pings and thread
hand-offs; and the CPU of a stored analysis split into phases (cProfile shares scaled to
the unprofiled CPU per request, so the profiler's own overhead cancels).

Then, on the same server, an open-loop phase: analyses due at a fixed rate (``--rate``,
300/s) over 32 connections, with p50/p99/max latency counted from the time each was due
(a server that cannot keep up shows it as growing latency).

Targets (issue 14): ≤ 1 ms server CPU per stored analysis, ≥ 300 stored/s and
p99 < 50 ms at 32 clients (the open-loop phase: in the closed loop 32 clients have a
mean latency of 32 / throughput, ≥ 50 ms below 640 stored/s). The load generator runs
on the same cores as the server(s); the load average before each run is printed.

``--extras`` also times compute-only requests and report PDFs of this tree (the
figures of the README's API table).

Usage::

    .venv/bin/python bench/bench_api.py [--requests 3000] [--seconds 15]
        [--backends sqlite postgres] [--workers 1 2] [--baseline b8c441f]
        [--rate 300] [--paced-seconds 10] [--no-probe]
        [--extras] [--json]
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import re
import secrets
import shutil
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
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
    """User + system CPU time [s] of a process and of its live descendants (uvicorn's
    worker processes) (Linux /proc; None elsewhere)."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return None
    total = (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    for child in _children(pid):
        total += _cpu_seconds(child) or 0.0
    return total


def _children(pid: int) -> list[int]:
    out = []
    for task in Path(f"/proc/{pid}/task").glob("*/children"):
        try:
            out += [int(x) for x in task.read_text().split()]
        except OSError:
            pass
    return out


def _wait_ready(base: str) -> None:
    """Wait up to ~30 s for ``base/readyz`` to answer 200, then up to 60 s more for the
    start-up warm-up to end (``warmed_up``; a baseline without the field: at once): a
    warm-up still running in the measured window adds its CPU and its full garbage
    collection (a stall of ~50 ms) to the figures."""
    for _ in range(300):
        try:
            if httpx.get(base + "/readyz", timeout=1).status_code == 200:
                break
        except httpx.HTTPError:
            pass
        time.sleep(0.1)
    else:
        raise SystemExit("server did not start")
    for _ in range(600):
        if httpx.get(base + "/readyz", timeout=1).json().get("warmed_up", True):
            return
        time.sleep(0.1)
    raise SystemExit("server did not finish its warm-up")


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
                status, _ = await conn.request("POST" if body else "GET", path, body)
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


async def _paced(port: int, key: str, path: str, body: bytes, connections: int,
                 rate: float, seconds: float, expect: int) -> dict[str, Any]:
    """Open-loop load: requests due at a fixed ``rate`` [1/s] for ``seconds``, sent over
    ``connections`` keep-alive connections (a request waits for a free one).

    Latency is counted from the time a request was *due*, not from when a connection
    was free to send it (no coordinated omission, as in wrk2): a server that falls
    behind the rate shows it as growing latency, not as a lower rate at a flattering
    p99. This is the reading of "≥ 300 stored/s with p99 < 50 ms at 32 clients" that can
    be met at all: in the closed loop, 32 clients waiting on each other give a mean
    latency of 32 / throughput (Little's law), ≥ 50 ms below 640 stored/s."""
    total = int(rate * seconds)
    latencies: list[float] = []
    errors = 0
    nxt = 0
    t0 = time.perf_counter() + 0.05

    async def connection() -> None:
        nonlocal nxt, errors
        conn = _Conn(port, key)
        await conn.open()
        try:
            while nxt < total:
                due = t0 + nxt / rate
                nxt += 1
                wait = due - time.perf_counter()
                if wait > 0:
                    await asyncio.sleep(wait)
                status, _ = await conn.request("POST", path, body)
                latencies.append(time.perf_counter() - due)
                if status != expect:
                    errors += 1
        finally:
            conn.close()

    await asyncio.gather(*(connection() for _ in range(connections)))
    wall = time.perf_counter() - t0
    lat = sorted(latencies)
    n = len(lat)
    return {
        "offered_per_s": rate, "connections": connections, "requests": n,
        "errors": errors, "per_s": round(n / wall, 1),
        "p50_ms": round(lat[n // 2] * 1e3, 2),
        "p99_ms": round(lat[min(n - 1, int(n * 0.99))] * 1e3, 2),
        "max_ms": round(lat[-1] * 1e3, 2),
    }


PG_ADMIN_URL = "postgresql://postgres@127.0.0.1:5432/test"

#: Phases of a stored analysis in the profile: label and the functions (``file suffix``,
#: name) whose inclusive time it is. The write-path phases are inside "store service".
PHASES: tuple[tuple[str, tuple[tuple[str, str], ...]], ...] = (
    ("auth (API key → user)", (("services/users.py", "user_for_api_key"),
                               ("api/deps.py", "_cached_key_user"))),
    ("body validation", (("fastapi/dependencies/utils.py", "request_body_to_args"),)),
    ("store service (create_analysis)", (("services/analyses.py", "create_analysis"),)),
    ("  compute (hipmodel)", (("services/compute.py", "compute"),)),
    ("  visibility query", (("services/patients.py", "get_patient_for_user"),)),
    ("  ORM flush", (("orm/session.py", "flush"),)),
    ("  statements (Session.execute)", (("orm/session.py", "execute"),)),
    ("  audit.record", (("services/audit.py", "record"),)),
    ("  commit", (("orm/session.py", "commit"),)),
    ("serialisation", (("services/analyses.py", "analysis_public"),
                       ("fastapi/routing.py", "serialize_response"))),
)
_TOTAL = (("protocols/http/httptools_impl.py", "run_asgi"), ("bench/_probe.py", "_work"))
_TOP = ("auth (API key → user)", "body validation", "store service (create_analysis)",
        "serialisation")


@contextmanager
def _database(backend: str, tmp: Path) -> Iterator[str]:
    """A fresh database URL of ``backend`` (PostgreSQL: a schema dropped afterwards)."""
    if backend == "sqlite":
        yield f"sqlite:///{tmp / 'bench.db'}"
        return
    import psycopg

    name = f"hs_bench_{secrets.token_hex(5)}"
    with psycopg.connect(PG_ADMIN_URL, autocommit=True) as conn:
        conn.execute(f'CREATE SCHEMA "{name}"')
    base = PG_ADMIN_URL.replace("postgresql://", "postgresql+psycopg://", 1)
    try:
        yield f"{base}?options=-csearch_path%3D{name}"
    finally:
        with psycopg.connect(PG_ADMIN_URL, autocommit=True) as conn:
            conn.execute(f'DROP SCHEMA IF EXISTS "{name}" CASCADE')


def _baseline_tree(ref: str) -> Path:
    """``git archive ref`` of this repository, extracted to a temporary directory."""
    out = Path(tempfile.mkdtemp(prefix="hipstress-baseline-"))
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", ref], check=True,
                             capture_output=True).stdout
    subprocess.run(["tar", "-x", "-C", str(out)], input=archive, check=True)
    return out


def _server_env(tree: Path, url: str, tmp: Path) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("HIPSTRESS_")}
    env.update({"HIPSTRESS_DATABASE_URL": url, "HIPSTRESS_DATA_DIR": str(tmp),
                "HIPSTRESS_LOG_LEVEL": "WARNING", "HIPSTRESS_SECRET_KEY": "b" * 40,
                # Serve `tree`'s code (the venv's editable install may point elsewhere).
                "PYTHONPATH": str(tree)})
    return env


def _store_run(tree: Path, backend: str, workers: int, clients: int, requests: int,
               seconds: float, probe: str | None = None, rate: float = 0.0,
               paced_seconds: float = 10.0) -> dict[str, Any]:
    """Start a server of ``tree`` (``hipstress serve``, or the probe) on a fresh
    database, store analyses with ``clients`` clients (closed loop), then, with
    ``rate``, at that fixed rate over ``clients`` connections (:func:`_paced`), stop
    it; the figures."""
    tmp = Path(tempfile.mkdtemp(prefix="hipstress-bench-"))
    try:
        with _database(backend, tmp) as url:
            key = _seed(url)
            port = _free_port()
            env = _server_env(tree, url, tmp)
            out_json = tmp / "probe.json"
            if probe is None:
                cmd = [str(Path(sys.executable).with_name("hipstress")), "serve", "--port",
                       str(port), "--workers", str(workers)]
            else:
                cmd = [sys.executable, str(ROOT / "bench" / "_probe.py"), str(port),
                       str(out_json)] + (["--profile"] if probe == "profile" else [])
            log = open(tmp / "server.log", "wb")  # noqa: SIM115 - handed to the server
            server = subprocess.Popen(cmd, env=env, cwd=tmp, stdout=subprocess.DEVNULL,
                                      stderr=log)
            try:
                base = f"http://127.0.0.1:{port}"
                _wait_ready(base)
                pid = httpx.post(base + "/api/v1/patients", json={"identifier": "BENCH-1"},
                                 headers={"X-API-Key": key}).json()["id"]
                body = json.dumps(HIP_A).encode()
                path = f"/api/v1/patients/{pid}/analyses"
                asyncio.run(_load(port, key, path, body, 8, 300, 5, 201))  # warm-up
                load = os.getloadavg()[0]
                if probe is not None:
                    server.send_signal(signal.SIGUSR1)
                    time.sleep(0.2)
                r = _measure(server.pid, port, key, path, body, clients, requests, seconds,
                             201)
                if rate:
                    r["paced"] = asyncio.run(_paced(port, key, path, body, clients, rate,
                                                    paced_seconds, 201))
                if probe is not None:
                    server.send_signal(signal.SIGUSR2)
                    time.sleep(0.2)
                r["load_average_before"] = load
            except Exception:
                print((tmp / "server.log").read_text()[-3000:], file=sys.stderr)
                raise
            finally:
                server.send_signal(signal.SIGINT)
                try:
                    server.wait(30)
                except subprocess.TimeoutExpired:
                    server.kill()
                    server.wait(5)
                log.close()
            if probe is not None:
                r["probe"] = json.loads(out_json.read_text())
            return r
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def _phases(profile: dict[str, list[float]], cpu_ms: float, n: int) -> dict[str, float]:
    """Profiled inclusive time per phase [ms per request], scaled so that the profiled
    total equals the unprofiled server CPU per request ``cpu_ms``."""

    def inclusive(funcs: tuple[tuple[str, str], ...]) -> float:
        t = 0.0
        for key, (_calls, cum, _own) in profile.items():
            file, _, name = key.rpartition(":")
            if any(name == f and file.endswith(suffix) for suffix, f in funcs):
                t += cum
        return t

    total = inclusive(_TOTAL)
    if total <= 0:
        return {}
    scale = cpu_ms / (total / n * 1e3)
    out = {label: inclusive(funcs) / n * 1e3 * scale for label, funcs in PHASES}
    out["FastAPI, middleware, uvicorn (the rest)"] = cpu_ms - sum(out[k] for k in _TOP)
    return out


def _ratio(new: float, old: float) -> str:
    return f"×{new / old:.2f}" if old else "—"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--requests", type=int, default=3000, help="max requests per phase")
    ap.add_argument("--seconds", type=float, default=15.0, help="max seconds per phase")
    ap.add_argument("--clients", type=int, default=32)
    ap.add_argument("--backends", nargs="+", default=["sqlite", "postgres"])
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--baseline", default="b8c441f",
                    help="git ref of the old implementation (main before issue 14's write path)")
    ap.add_argument("--rate", type=float, default=300.0,
                    help="offered rate [stored/s] of the open-loop phase (0: none)")
    ap.add_argument("--paced-seconds", type=float, default=10.0)
    ap.add_argument("--no-probe", action="store_true", help="skip the stall/phase probes")
    ap.add_argument("--extras", action="store_true",
                    help="also compute-only and report-PDF figures of this tree")
    ap.add_argument("--json", action="store_true", help="print the figures as JSON")
    args = ap.parse_args(argv)

    old_tree = _baseline_tree(args.baseline)
    trees = {"old": old_tree, "new": ROOT}
    out: dict[str, Any] = {"load_average_before": os.getloadavg()[0],
                           "baseline": args.baseline, "store": [], "probes": []}
    try:
        for backend in args.backends:
            for workers in args.workers:
                row: dict[str, Any] = {"backend": backend, "workers": workers}
                for name, tree in trees.items():
                    row[name] = _store_run(tree, backend, workers, args.clients,
                                           args.requests, args.seconds, rate=args.rate,
                                           paced_seconds=args.paced_seconds)
                out["store"].append(row)
            if not args.no_probe:
                row = {"backend": backend}
                for name, tree in trees.items():
                    stalls = _store_run(tree, backend, 1, args.clients, args.requests,
                                        args.seconds, probe="stalls")
                    prof = _store_run(tree, backend, 1, args.clients,
                                      min(args.requests, 1500), args.seconds,
                                      probe="profile")
                    cpu = next(r[name]["server_cpu_ms_per_request"] for r in out["store"]
                               if r["backend"] == backend and r["workers"] == 1) \
                        if 1 in args.workers else stalls["server_cpu_ms_per_request"]
                    row[name] = {"stalls": stalls["probe"], "requests": stalls["requests"],
                                 "phases": _phases(prof["probe"].get("profile", {}), cpu,
                                                   prof["requests"])}
                out["probes"].append(row)
        if args.extras:
            out["extras"] = _extras(args)
    finally:
        shutil.rmtree(old_tree, ignore_errors=True)
    if args.json:
        print(json.dumps(out, indent=2))
        return 0
    _print(out, args)
    return 0


def _print(out: dict[str, Any], args: argparse.Namespace) -> None:
    print(f"HIPSTRESS API write path, {args.clients} clients storing analyses, old = "
          f"{args.baseline}, new = this tree; {os.cpu_count()} CPUs shared with the load "
          f"generator; load average before the run {out['load_average_before']:.2f}")
    print(f"{'':22}{'server CPU ms/stored':>26}{'stored/s':>26}{'p50 ms':>26}"
          f"{'p99 ms':>26}  errors")
    for r in out["store"]:
        o, n = r["old"], r["new"]
        cells = []
        for k in ("server_cpu_ms_per_request", "per_s", "p50_ms", "p99_ms"):
            cells.append(f"{o[k]:>8.2f} → {n[k]:>8.2f} {_ratio(n[k], o[k]):>6}")
        print(f"{r['backend']:9}{r['workers']} process(es) " + "".join(
            f"{c:>26}" for c in cells) + f"  {o['errors']}/{n['errors']}  (load "
            f"{o['load_average_before']:.1f}/{n['load_average_before']:.1f})")
    paced = [r for r in out["store"] if "paced" in r["new"]]
    if paced:
        p0 = paced[0]["new"]["paced"]
        print(f"\nopen loop: {p0['offered_per_s']:g} stored/s offered for "
              f"{args.paced_seconds:g} s over {p0['connections']} connections, latency "
              f"from the time each request was due (old → new)")
        print(f"{'':22}{'achieved /s':>26}{'p50 ms':>26}{'p99 ms':>26}{'max ms':>26}"
              f"  errors")
        for r in paced:
            o, n = r["old"]["paced"], r["new"]["paced"]
            cells = [f"{o[k]:>8.2f} → {n[k]:>8.2f} {_ratio(n[k], o[k]):>6}"
                     for k in ("per_s", "p50_ms", "p99_ms", "max_ms")]
            print(f"{r['backend']:9}{r['workers']} process(es) " + "".join(
                f"{c:>26}" for c in cells) + f"  {o['errors']}/{n['errors']}")
    for r in out["probes"]:
        print(f"\nstalls and phases, {r['backend']}, 1 process, {args.clients} clients "
              f"(old → new)")
        so, sn = r["old"]["stalls"], r["new"]["stalls"]
        no, nn = r["old"]["requests"], r["new"]["requests"]
        for g in ("0", "1", "2"):
            a, b = so["gc"][g], sn["gc"][g]
            print(f"  GC gen {g}: {a['n']} → {b['n']} collections, {a['ms']:.1f} → "
                  f"{b['ms']:.1f} ms in all, longest {a['max_ms']:.1f} → {b['max_ms']:.1f} ms")
        a, b = so["loop"], sn["loop"]
        print(f"  event loop late > 5 ms: {a['lag_over_5ms']} → {b['lag_over_5ms']} times, "
              f"worst {a['max_lag_ms']:.1f} → {b['max_lag_ms']:.1f} ms")
        a, b = so["commit"], sn["commit"]
        print(f"  COMMIT (wall time): {a['n'] / no:.2f} → {b['n'] / nn:.2f} per request, "
              f"{a['ms'] / no:.3f} → {b['ms'] / nn:.3f} ms per request, "
              f"> 5 ms: {a['over_5ms']} → {b['over_5ms']}, longest {a['max_ms']:.1f} → "
              f"{b['max_ms']:.1f} ms")
        a, b = so["write_lock"], sn["write_lock"]
        print(f"  SQLite write-lock wait: {a['ms'] / no:.3f} → {b['ms'] / nn:.3f} ms per "
              f"request, longest {a['max_ms']:.1f} → {b['max_ms']:.1f} ms")
        print(f"  pool pre-pings: {so['ping']['n'] / no:.2f} → {sn['ping']['n'] / nn:.2f} "
              f"per request; thread hand-offs: {so['threads']['n'] / no:.2f} → "
              f"{sn['threads']['n'] / nn:.2f} per request")
        po, pn = r["old"]["phases"], r["new"]["phases"]
        print("  server CPU per stored analysis by phase [ms] (cProfile shares scaled to "
              "the unprofiled CPU; indented ones are inside the store service):")
        for label in list(po) or list(pn):
            print(f"    {label:42} {po.get(label, 0):7.3f} → {pn.get(label, 0):7.3f}")
    if "extras" in out:
        e = out["extras"]
        print("\nthis tree, SQLite, 1 process:")
        for r in e["compute"]:
            print(f"  compute only, {r['clients']:>2} clients: {r['per_s']:.1f} req/s, "
                  f"p50 {r['p50_ms']:.2f} ms, p99 {r['p99_ms']:.2f} ms, server CPU "
                  f"{r.get('server_cpu_ms_per_request', float('nan')):.2f} ms/request")
        f = e["floor"]
        print(f"  GET /healthz (no body, key or database), {f['clients']} clients: "
              f"{f['per_s']:.1f} req/s, server CPU "
              f"{f.get('server_cpu_ms_per_request', float('nan')):.2f} ms/request")
        print(f"  report PDF: first request {e['pdf_first_median_ms']} ms (median of 5), "
              f"cached {e['pdf_cached_median_ms']} ms; after the result page and "
              f"{e['reading_s']:g} s of reading {e['pdf_after_page_median_ms']} ms")


def _extras(args: argparse.Namespace) -> dict[str, Any]:
    """Compute-only rate and report PDF times of this tree (SQLite, one process)."""
    tmp = Path(tempfile.mkdtemp(prefix="hipstress-bench-"))
    url = f"sqlite:///{tmp / 'bench.db'}"
    key = _seed(url)
    port = _free_port()
    server = subprocess.Popen([str(Path(sys.executable).with_name("hipstress")), "serve",
                               "--port", str(port)], env=_server_env(ROOT, url, tmp),
                              cwd=tmp, stdout=subprocess.DEVNULL,
                              stderr=open(tmp / "server.log", "wb"))  # noqa: SIM115
    try:
        base = f"http://127.0.0.1:{port}"
        _wait_ready(base)
        h = {"X-API-Key": key}
        pid = httpx.post(base + "/api/v1/patients", json={"identifier": "BENCH-1"},
                         headers=h).json()["id"]
        body = json.dumps(HIP_A).encode()
        compute = [_measure(server.pid, port, key, "/api/v1/compute", body, c,
                            args.requests, args.seconds, 200) for c in (1, args.clients)]
        # the floor: a route with no body, no key, no database (uvicorn, the middleware,
        # FastAPI's routing and response)
        floor = _measure(server.pid, port, key, "/healthz", b"", args.clients,
                         args.requests, args.seconds, 200)
        time.sleep(2)  # let the start-up warm-up of the PDF renderer finish
        first, cached = [], []
        with httpx.Client(base_url=base, headers=h, timeout=60) as c:
            for i in range(5):
                a = c.post(f"/api/v1/patients/{pid}/analyses",
                           json={**HIP_A, "ce_deg": 20.0 + i,
                                 "necrosis": {"theta_deg": 4, "phi_deg": 180,
                                              "size_deg": 28}}).json()
                t0 = time.perf_counter()
                r = c.get(f"/api/v1/analyses/{a['id']}/report.pdf")
                first.append(time.perf_counter() - t0)
                assert r.status_code == 200 and r.content.startswith(b"%PDF")
                t0 = time.perf_counter()
                c.get(f"/api/v1/analyses/{a['id']}/report.pdf").raise_for_status()
                cached.append(time.perf_counter() - t0)
        after_page = _pdf_after_page(base, url)
    finally:
        server.terminate()
        server.wait(15)
        shutil.rmtree(tmp, ignore_errors=True)
    return {"compute": compute, "floor": floor,
            "pdf_first_median_ms": round(statistics.median(first) * 1e3),
            "pdf_cached_median_ms": round(statistics.median(cached) * 1e3, 1),
            "pdf_after_page_median_ms": round(statistics.median(after_page) * 1e3, 1),
            "reading_s": READING_S}


#: How long the clinician of :func:`_pdf_after_page` reads the result page [s].
READING_S = 2.0


def _pdf_after_page(base: str, url: str, n: int = 5) -> list[float]:
    """A clinician's path to a PDF: the result page of a new analysis (which has the
    report worker draw its pictures and write its PDF ahead), ``READING_S`` seconds of
    reading, then the PDF button; the seconds the PDF took, per analysis."""
    from app.core.db import Database
    from app.schemas.inputs import HipInputs
    from app.services import analyses, patients, users

    db = Database(url)
    with db.session() as s:
        clin, _ = users.create_user(s, username="bench-clin", role="clinician",
                                    password="bench-kestrel-hips-78")
        p = patients.create_patient(
            s, patients.PatientData.model_validate({"identifier": "BENCH-PAGE"}), user=clin)
        ids = [analyses.create_analysis(s, HipInputs.model_validate({
            **HIP_A, "ce_deg": 40.0 + i,
            "necrosis": {"theta_deg": 4, "phi_deg": 180, "size_deg": 28}}),
            user=clin, patient_id=p.id).id for i in range(n)]
    db.dispose()
    out = []
    with httpx.Client(base_url=base, timeout=60) as c:
        token = re.search(r'name="csrf_token" value="([^"]+)"', c.get("/login").text)
        assert token is not None
        r = c.post("/login", data={"username": "bench-clin", "password":
                                   "bench-kestrel-hips-78", "csrf_token": token.group(1),
                                   "next": "/"})
        assert r.status_code == 303, r.text
        for aid in ids:
            c.get(f"/analyses/{aid}").raise_for_status()
            time.sleep(READING_S)
            t0 = time.perf_counter()
            r = c.get(f"/analyses/{aid}/report.pdf")
            out.append(time.perf_counter() - t0)
            assert r.status_code == 200 and r.content.startswith(b"%PDF")
    return out


if __name__ == "__main__":
    sys.exit(main())
