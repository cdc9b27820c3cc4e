"""Fixtures of the in-process tests of the reports: a database of the module's own and a
report worker process."""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from app.core.db import Database
from app.services import pdf_pool


@pytest.fixture(scope="module")
def sqlite_db(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Database]:
    """A migrated SQLite database in a directory of the test module's own."""
    database = Database(f"sqlite:///{tmp_path_factory.mktemp('reports') / 'hipstress.db'}")
    database.migrate()
    try:
        yield database
    finally:
        database.dispose()


@pytest.fixture()
def pool() -> Iterator[None]:
    """One report worker process (:mod:`app.services.pdf_pool`) for the test."""
    pdf_pool.start(1)
    try:
        yield
    finally:
        pdf_pool.stop()
