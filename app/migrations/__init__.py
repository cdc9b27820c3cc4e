"""Alembic migration environment (shipped with the package, applied at start-up)."""
