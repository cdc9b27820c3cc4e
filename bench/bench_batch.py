"""Batch throughput: rows per second of ``hipstress batch`` (10,000 and 100,000 rows, as
a subprocess, start-up included) and of the ``/batch`` upload through a live server
(SQLite in a temporary directory), with the ratios between them.

The files are generated: two groups of hips around the population of Mavčič et al. 2002,
half with a body mass, a clinical score carried through, about 1 % bad rows.

Usage::

    .venv/bin/python bench/bench_batch.py [--rows 10000 100000] [--upload-rows 10000]
        [--json]
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import os
import re
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import httpx
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
HIPSTRESS = str(Path(sys.executable).with_name("hipstress"))
PASSWORD = "kestrel-batch-hips-58"


def make_csv(n: int, seed: int = 1) -> bytes:
    """``n`` hips: 3/4 normal (ϑCE ~ 32°), 1/4 dysplastic (ϑCE ~ 12°), 1 % bad rows."""
    rng = np.random.default_rng(seed)
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["identifier", "group", "l_mm", "c_mm", "h_mm", "z_mm", "x_mm", "r_mm",
                "ce_deg", "weight_kg", "harris"])
    dys = rng.random(n) < 0.25
    cols = np.stack([rng.normal(199, 9, n), rng.normal(61, 4, n), rng.normal(143, 7, n),
                     rng.normal(61, 4, n), rng.normal(17, 3, n), rng.normal(24, 1.5, n),
                     np.where(dys, rng.normal(12, 5, n), rng.normal(32, 5, n))], axis=1)
    for i in range(n):
        row = [f"B{i:06d}", "dysplastic" if dys[i] else "normal",
               *(f"{v:.1f}" for v in cols[i]),
               f"{rng.normal(72, 10):.1f}" if i % 2 else "", str(int(rng.normal(85, 8)))]
        if i % 100 == 37:
            row[3] = "n/a"
        w.writerow(row)
    return buf.getvalue().encode()


def bench_cli(n: int, tmp: Path) -> dict[str, Any]:
    src = tmp / f"in-{n}.csv"
    src.write_bytes(make_csv(n))
    out = {}
    for label, extra in (("table", []), ("table+stats+plots",
                                         ["--stats", str(tmp / "s.json"),
                                          "--plots", str(tmp / "plots")])):
        t0 = time.perf_counter()
        subprocess.run([HIPSTRESS, "batch", str(src), "-o", str(tmp / "out.csv"),
                        "--no-progress", *extra], check=True, capture_output=True)
        dt = time.perf_counter() - t0
        out[label] = {"seconds": dt, "rows_per_s": n / dt}
    t0 = time.perf_counter()
    subprocess.run([HIPSTRESS, "batch", str(src), "-o", str(tmp / "out.xlsx"),
                    "--no-progress"], check=True, capture_output=True)
    dt = time.perf_counter() - t0
    out["xlsx out"] = {"seconds": dt, "rows_per_s": n / dt}
    return out


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def bench_upload(n: int, tmp: Path) -> dict[str, Any]:
    sys.path.insert(0, str(ROOT))
    from app.core.db import Database
    from app.services.users import create_user

    url = f"sqlite:///{tmp / 'bench.db'}"
    db = Database(url)
    db.migrate()
    with db.session() as s:
        create_user(s, username="res", role="researcher", password=PASSWORD)
    db.dispose()
    port = _free_port()
    env = {k: v for k, v in os.environ.items() if not k.startswith("HIPSTRESS_")}
    env.update(HIPSTRESS_DATABASE_URL=url, HIPSTRESS_DATA_DIR=str(tmp),
               HIPSTRESS_SECRET_KEY="b" * 48, HIPSTRESS_ADMIN_PASSWORD="admin-bench-1",
               HIPSTRESS_ENVIRONMENT="test")
    log = open(tmp / "server.log", "wb")  # noqa: SIM115 - handed to the subprocess
    proc = subprocess.Popen([HIPSTRESS, "serve", "--port", str(port)], cwd=tmp, env=env,
                            stdout=log, stderr=subprocess.STDOUT)
    base = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            try:
                if httpx.get(base + "/readyz", timeout=2).status_code == 200:
                    break
            except httpx.HTTPError:
                time.sleep(0.2)
        data = make_csv(n)
        with httpx.Client(base_url=base, timeout=600) as c:
            token = re.search(r'name="csrf_token" value="([^"]+)"', c.get("/login").text)
            assert token
            c.post("/login", data={"username": "res", "password": PASSWORD,
                                   "csrf_token": token.group(1), "next": "/"})
            token = re.search(r'name="csrf_token" value="([^"]+)"', c.get("/batch").text)
            assert token
            t0 = time.perf_counter()
            r = c.post("/batch", data={"csrf_token": token.group(1)},
                       files={"file": ("bench.csv", data, "text/csv")})
            dt = time.perf_counter() - t0
            assert r.status_code == 200, r.status_code
        return {"seconds": dt, "rows_per_s": n / dt, "megabytes": len(data) / 1e6}
    finally:
        proc.terminate()
        proc.wait(15)
        log.close()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rows", type=int, nargs="+", default=[10_000, 100_000])
    ap.add_argument("--upload-rows", type=int, default=10_000)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    res: dict[str, Any] = {"cli": {}, "upload": {}}
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        for n in args.rows:
            res["cli"][n] = bench_cli(n, tmp)
        res["upload"][args.upload_rows] = bench_upload(args.upload_rows, tmp)
    if args.json:
        print(json.dumps(res, indent=2))
        return
    for n, phases in res["cli"].items():
        for label, r in phases.items():
            print(f"CLI {n:>7,} rows, {label:<18} {r['seconds']:7.2f} s  "
                  f"{r['rows_per_s']:9,.0f} rows/s")
    for n, r in res["upload"].items():
        print(f"upload {n:>4,} rows ({r['megabytes']:.1f} MB, table+stats+SVG page)"
              f" {r['seconds']:7.2f} s  {r['rows_per_s']:9,.0f} rows/s")
        ref = res["cli"].get(n, {}).get("table+stats+plots")
        if ref:
            print(f"  upload / CLI (table+stats+plots, same rows): "
                  f"{r['rows_per_s'] / ref['rows_per_s']:.2f}")
    ns = sorted(res["cli"])
    if len(ns) > 1:
        a, b = res["cli"][ns[0]]["table"], res["cli"][ns[-1]]["table"]
        print(f"CLI rows/s {ns[-1]:,} vs {ns[0]:,} rows: "
              f"{b['rows_per_s'] / a['rows_per_s']:.2f}")


if __name__ == "__main__":
    main()
