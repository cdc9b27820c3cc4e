"""examples/hospital_client.py against a live server (SQLite and PostgreSQL): it exits 0,
and the FHIR bundle it saved validates and holds hip A's numbers and reading; a wrong key
makes it exit non-zero."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from fhir.resources.R4B.bundle import Bundle

from app.services.fhir import CODESYSTEM_URL
from tests.conftest import ROOT, LiveServer

CLIENT = ROOT / "examples" / "hospital_client.py"


def _run(server: LiveServer, key: str, out: Path) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "HIPSTRESS_URL": server.url, "HIPSTRESS_API_KEY": key}
    return subprocess.run([sys.executable, str(CLIENT), "--out", str(out)], env=env,
                          capture_output=True, text=True, timeout=120, check=False)


def test_example_client(live_server: LiveServer, tmp_path: Path) -> None:
    p = _run(live_server, live_server.keys["clinician"], tmp_path)
    assert p.returncode == 0, p.stderr
    result = json.loads(p.stdout)
    assert result["reading"] == "at_risk"
    assert Path(result["pdf"]).read_bytes().startswith(b"%PDF")
    bundle = json.loads(Path(result["bundle"]).read_text())
    Bundle.model_validate(bundle)
    obs = next(e["resource"] for e in bundle["entry"]
               if e["resource"]["resourceType"] == "Observation")
    values = {c["code"]["coding"][0]["code"]: c.get("valueQuantity", {}).get("value")
              for c in obs["component"] if c["code"]["coding"][0]["system"] == CODESYSTEM_URL}
    assert values["resultant-force-bw"] == pytest.approx(2.77, abs=0.005)
    assert values["peak-stress"] == pytest.approx(2.46, abs=0.005)
    assert values["interhip-distance"] == 199.1 and values["centre-edge-angle"] == 32.0
    report = next(e["resource"] for e in bundle["entry"]
                  if e["resource"]["resourceType"] == "DiagnosticReport")
    assert report["conclusionCode"][0]["coding"][0]["code"] == "at_risk"


def test_example_client_fails_with_a_wrong_key(live_server: LiveServer,
                                               tmp_path: Path) -> None:
    p = _run(live_server, "not-a-key", tmp_path)
    assert p.returncode == 1
    assert "401" in p.stderr
