#!/usr/bin/env python3
"""Example hospital client of the HIPSTRESS REST API (Python, httpx).

Creates (or finds) a patient, posts the measurements of hip A of Daniel 2004, Tab. 5.5,
fetches the analysis as a FHIR R4B Bundle and the PDF report, and prints the reading.
Every POST carries an ``Idempotency-Key``, so that a resend after a network failure
creates nothing twice.

Usage::

    HIPSTRESS_URL=http://127.0.0.1:8000 HIPSTRESS_API_KEY=... \\
        python examples/hospital_client.py [--identifier MRN] [--out DIR]

The exit code is 0 on success and 1 on any failure (the reason on stderr).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import uuid
from pathlib import Path
from typing import Any

import httpx

#: Hip A of Daniel 2004, Tab. 5.5, with a body mass of 70 kg.
HIP_A = {"l_mm": 199.1, "c_mm": 60.9, "h_mm": 143.1, "z_mm": 60.6, "x_mm": 17.4,
         "r_mm": 22.5, "ce_deg": 32.0, "weight_kg": 70.0}


class ClientError(Exception):
    """A request that did not give the expected answer."""


def _check(r: httpx.Response, *expected: int) -> httpx.Response:
    if r.status_code not in expected:
        raise ClientError(f"{r.request.method} {r.request.url.path}: HTTP {r.status_code}: "
                          f"{r.text[:500]}")
    return r


def _post(c: httpx.Client, path: str, body: dict[str, Any], *expected: int) -> httpx.Response:
    # One key per logical request: a retry of this call would reuse it.
    key = str(uuid.uuid4())
    for _attempt in range(3):
        try:
            return _check(c.post(path, json=body, headers={"Idempotency-Key": key}),
                          *expected)
        except httpx.TransportError:
            continue  # safe to resend: the server answers a resend with the first response
    raise ClientError(f"POST {path}: no answer after 3 attempts")


def run(base_url: str, api_key: str, identifier: str, out: Path) -> dict[str, Any]:
    """Do the whole exchange; returns a short summary (raises on failure)."""
    with httpx.Client(base_url=base_url, headers={"X-API-Key": api_key}, timeout=60) as c:
        r = _post(c, "/api/v1/patients", {"identifier": identifier, "side": "left"}, 201, 409)
        if r.status_code == 409:  # already known: look it up by identifier
            found = _check(c.get("/api/v1/patients", params={"query": identifier}), 200)
            items = [p for p in found.json()["items"] if p["identifier"] == identifier]
            if not items:
                raise ClientError(f"patient {identifier} exists but is not visible")
            patient = items[0]
        else:
            patient = r.json()
        analysis = _post(c, f"/api/v1/patients/{patient['id']}/analyses", HIP_A, 201).json()
        aid = analysis["id"]
        bundle = _check(c.get(f"/api/v1/analyses/{aid}/fhir"), 200).json()
        pdf = _check(c.get(f"/api/v1/analyses/{aid}/report.pdf"), 200).content
        if not pdf.startswith(b"%PDF"):
            raise ClientError("the report is not a PDF")
    out.mkdir(parents=True, exist_ok=True)
    (out / f"analysis-{aid}.fhir.json").write_text(json.dumps(bundle, indent=1))
    (out / f"analysis-{aid}.pdf").write_bytes(pdf)
    report = next(e["resource"] for e in bundle["entry"]
                  if e["resource"]["resourceType"] == "DiagnosticReport")
    return {"patient_id": patient["id"], "analysis_id": aid,
            "R_bw": analysis["summary"]["R_bw"], "pmax_mpa": analysis["summary"]["pmax_mpa"],
            "reading": analysis["summary"]["reading"], "conclusion": report["conclusion"],
            "bundle": str(out / f"analysis-{aid}.fhir.json"),
            "pdf": str(out / f"analysis-{aid}.pdf")}


def main(argv: list[str] | None = None) -> int:
    """Command line entry point; returns the exit code."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--base-url", default=os.environ.get("HIPSTRESS_URL",
                                                         "http://127.0.0.1:8000"))
    ap.add_argument("--api-key", default=os.environ.get("HIPSTRESS_API_KEY"))
    ap.add_argument("--identifier", default=f"EXAMPLE-{uuid.uuid4().hex[:8]}",
                    help="the patient's record number (MRN)")
    ap.add_argument("--out", type=Path, default=Path("hipstress-out"),
                    help="directory for the FHIR bundle and the PDF")
    args = ap.parse_args(argv)
    if not args.api_key:
        print("error: set HIPSTRESS_API_KEY or pass --api-key", file=sys.stderr)
        return 1
    try:
        result = run(args.base_url, args.api_key, args.identifier, args.out)
    except (ClientError, httpx.HTTPError, ValueError, KeyError, StopIteration) as exc:
        print(f"error: {exc!r}", file=sys.stderr)
        return 1
    print(json.dumps(result, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
