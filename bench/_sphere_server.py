"""One application server for ``bench_sphere.py``: a fresh SQLite database with a
clinician and hip A (with necrosis), then uvicorn on the given port.

Run with ``PYTHONPATH=<source tree>`` so that the ``app`` of that tree is served (the
benchmark starts one from a copy of ``main`` and one from the working tree)::

    PYTHONPATH=/tmp/old python bench/_sphere_server.py DATA_DIR PORT
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

USER, PASSWORD = "bench", "kestrel-sphere-hips-61"
HIP_A = dict(l_mm=199.1, c_mm=60.9, h_mm=143.1, z_mm=60.6, x_mm=17.4, r_mm=22.5,
             ce_deg=32.0, weight_kg=70.0,
             necrosis={"theta_deg": 4.0, "phi_deg": 180.0, "size_deg": 28.0})


def main() -> None:
    import uvicorn

    from app.core.config import Settings
    from app.core.db import Database
    from app.main import create_app
    from app.schemas.inputs import HipInputs
    from app.services.analyses import create_analysis
    from app.services.users import create_user

    data, port = Path(sys.argv[1]), int(sys.argv[2])
    url = f"sqlite:///{data / 'bench.db'}"
    db = Database(url)
    db.migrate()
    with db.session() as session:
        user, _ = create_user(session, username=USER, role="clinician", password=PASSWORD)
        ids = [create_analysis(session, HipInputs(**HIP_A), user=user).id for _ in range(40)]
        session.commit()
    db.dispose()
    # One analysis per page view: a fresh id is what a clinician opening a new result
    # meets (no per-analysis cache warm); the benchmark says which it uses.
    print(json.dumps({"analyses": ids}), flush=True)
    app = create_app(Settings(database_url=url, data_dir=data, secret_key="s" * 40,
                              environment="test"))
    uvicorn.run(app, host="127.0.0.1", port=port, log_level="warning")


if __name__ == "__main__":
    main()
