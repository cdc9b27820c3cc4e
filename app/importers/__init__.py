"""Readers of external data sets (file I/O lives here, never in hipmodel)."""
