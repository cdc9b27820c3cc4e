"""Parsers of uploaded text: time for an input and for the doubled input (best of N), and
the refusal of the upload bombs of issue 23 (time and peak memory in this process).

    python bench/bench_uploads.py [--repeat 5]

Prints one line per case: sizes, best times [s] and their ratio (about 2 for a linear
parser, about 4 for a quadratic one).
"""

from __future__ import annotations

import argparse
import gc
import io
import os
import resource
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from tests.app.upload_bombs import REQUIRED, wide_csv, xlsx_bomb  # noqa: E402

_HIP = "199.1,60.9,143.1,60.6,17.4,22.5,32"


def _best(parse: Callable[[Any], Any], x: Any, repeat: int) -> float:
    best = float("inf")
    for _ in range(repeat):
        gc.collect()
        gc.disable()  # a full collection costs the whole heap, not the parser's work
        t = time.perf_counter()
        try:
            parse(x)
        except Exception:  # noqa: BLE001 - a refusal is measured like a result
            pass
        best = min(best, time.perf_counter() - t)
        gc.enable()
    return best


def _csv_rows(n: int) -> bytes:
    return (",".join(("identifier", *REQUIRED)) + "\n"
            + "".join(f"P{i},{_HIP}\n" for i in range(n))).encode()


def _xlsx_rows(n: int) -> bytes:
    from openpyxl import Workbook

    wb = Workbook(write_only=True)
    ws = wb.create_sheet()
    ws.append(["identifier", *REQUIRED])
    for i in range(n):
        ws.append([f"P{i}", 199.1, 60.9, 143.1, 60.6, 17.4, 22.5, 32.0])
    buf = io.BytesIO()
    wb.save(buf)
    return buf.getvalue()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()

    from app.core.jsonbody import nesting_depth
    from app.services.activity import parse_csv
    from app.services.batch import read_table
    from app.services.batch.reading import _header

    cases: list[tuple[str, Callable[[int], Any], Callable[[Any], Any], int]] = [
        ("batch CSV rows", _csv_rows, lambda d: read_table(d, "a.csv"), 50_000),
        ("batch XLSX rows", _xlsx_rows, lambda d: read_table(d, "a.xlsx"), 25_000),
        ("batch CSV header (refused)", wide_csv, lambda d: read_table(d, "a.csv"), 100_000),
        ("header duplicate check", lambda n: [*REQUIRED, *(f"c{i}" for i in range(n))],
         _header, 40_000),
        ("activity CSV", lambda n: "t,Fx,Fy,Fz\n" + "".join(
            f"{i},1.5,2.5,3.5\n" for i in range(n)), parse_csv, 10_000),
        ("JSON nesting check", lambda n: "[" + ",".join(['{"a": "x[{", "b": [1]}'] * n)
         + "]", nesting_depth, 50_000),
    ]
    for name, make, parse, n in cases:
        small, large = make(n), make(2 * n)
        t1 = _best(parse, small, args.repeat)
        t2 = _best(parse, large, args.repeat)
        print(f"{name:28s} n={n:>7,} {t1:8.4f} s  2n {t2:8.4f} s  ratio {t2 / t1:5.2f}")

    with tempfile.TemporaryDirectory() as d:
        bomb = xlsx_bomb(Path(d) / "bomb.xlsx", cell_mib=256)
        data = bomb.read_bytes()
        for label, payload, fname in (("XLSX, one 256 MiB cell", data, "b.xlsx"),
                                      ("CSV, 200,000 columns", wide_csv(200_000), "w.csv")):
            before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
            t = time.perf_counter()
            try:
                read_table(payload, fname)
                outcome = "read (!)"
            except Exception as exc:  # noqa: BLE001
                outcome = str(exc)[:90]
            dt = time.perf_counter() - t
            peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
            print(f"{label} ({len(payload):,} bytes): {dt:.3f} s, peak RSS +"
                  f"{(peak - before) / 1024:.0f} MB: {outcome}")
    print(f"pid {os.getpid()} done")


if __name__ == "__main__":
    main()
