"""Property-based API test (schemathesis): generated requests (50 per operation) against
every documented operation never get a 500, nor a status code or a response body the
OpenAPI document does not declare.

The application runs in-process (ASGI) on its own SQLite file with one API key, one
patient and one analysis, so that generated ids sometimes hit real records.
"""

from __future__ import annotations

import atexit
import shutil
import tempfile
from pathlib import Path
from typing import Any

import schemathesis
from hypothesis import HealthCheck, settings
from schemathesis.checks import (
    not_a_server_error,
    response_schema_conformance,
    status_code_conformance,
)

from tests.conftest import HIP_A


def _build(tmp: Path) -> tuple[Any, str]:
    from app.core.config import Settings
    from app.core.db import Database
    from app.main import create_app
    from app.schemas.inputs import HipInputs
    from app.services.analyses import create_analysis
    from app.services.patients import PatientData, create_patient
    from app.services.users import create_api_key, user_for_api_key

    url = f"sqlite:///{tmp / 'api.db'}"
    db = Database(url)
    db.migrate()
    with db.session() as s:
        key = create_api_key(s, name="fuzz", role="clinician").key
        user = user_for_api_key(s, key)
        assert user is not None
        p = create_patient(s, PatientData(identifier="FUZZ-1"), user=user)
        create_analysis(s, HipInputs(**HIP_A), user=user, patient_id=p.id)
    db.dispose()
    app = create_app(Settings(database_url=url, data_dir=tmp, secret_key="s" * 40,
                              environment="test"))
    return app, key


_TMP = Path(tempfile.mkdtemp(prefix="hipstress-schemathesis-"))
atexit.register(shutil.rmtree, _TMP, True)
APP, API_KEY = _build(_TMP)
schema = schemathesis.openapi.from_asgi("/openapi.json", APP)


@schema.parametrize()
@settings(max_examples=50, deadline=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
def test_api_never_500_and_documents_status(case: Any) -> None:
    case.call_and_validate(headers={"X-API-Key": API_KEY},
                           checks=[not_a_server_error, status_code_conformance,
                                   response_schema_conformance])
