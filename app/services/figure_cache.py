"""The pictures of stored analyses, drawn once and kept on disk in the data directory.

A picture is a pure function of the analysis' inputs and results (immutable), the hip's
side (stored on the analysis), the model version and the
drawing code; the cache key is a SHA-256 over all of them plus the analysis id, so a
cached picture is never a stale one: anything that changes a drawing changes the key.
Nothing that can change after an analysis is stored (its supersession, the patient's name)
is in a picture — those are written by the report template on every request.

Why files in ``data_dir/figures`` rather than the database or memory alone:

- they survive a restart (the first report after a deployment does not redraw);
- each entry is written to a temporary file and renamed into place, so two processes (or
  threads) that draw the same picture at once both write the same bytes and a reader never
  sees half a file; processes on other hosts sharing one PostgreSQL each keep their own
  directory (a picture is then drawn once per host, never wrongly);
- a cache is not clinical data: it stays out of the database and its backups, and a
  report request (a read) does not write to the database;
- bounded: beyond :data:`MAX_BYTES` the least recently used entries are removed.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import logging
import os
import tempfile
import threading
from pathlib import Path
from typing import Any

__all__ = ["FigureCache", "figure_key", "drawing_code_version", "configure", "active"]

_log = logging.getLogger("hipstress.reports")

#: Upper bound of the cache directory [bytes] (an analysis with necrosis takes ~0.2 MB).
MAX_BYTES = 256 * 1024 * 1024

_code_version: str | None = None


def drawing_code_version() -> str:
    """Digest of the drawing code (``app/figures/*.py``) and matplotlib's version: a new
    release that draws differently never serves the pictures of the previous one."""
    global _code_version
    if _code_version is None:
        import matplotlib

        h = hashlib.sha256(matplotlib.__version__.encode())
        figures = Path(__file__).resolve().parents[1] / "figures"
        for path in sorted(figures.glob("*.py")):
            h.update(path.name.encode() + b"\0" + path.read_bytes())
        _code_version = h.hexdigest()[:16]
    return _code_version


def figure_key(analysis_id: int | None, inputs: dict[str, Any], results: dict[str, Any],
               model_version: str, side: str | None, pngs: bool) -> str:
    """File name of the pictures of one analysis drawn for one side:
    ``<analysis id>-<sha256 of everything the drawing depends on>``."""
    payload = json.dumps({"inputs": inputs, "results": results, "model": model_version,
                          "side": side, "maps": pngs, "code": drawing_code_version()},
                         sort_keys=True, separators=(",", ":"), default=str)
    digest = hashlib.sha256(payload.encode("utf-8")).hexdigest()[:40]
    return f"{analysis_id if analysis_id is not None else 'x'}-{digest}"


class FigureCache:
    """Pictures as JSON files ``<key>.json`` in ``directory`` (mode 0700, files 0600)."""

    def __init__(self, directory: Path, max_bytes: int = MAX_BYTES) -> None:
        self.directory = directory
        self.max_bytes = max_bytes
        self._lock = threading.Lock()
        self._written = 0

    def get(self, key: str) -> dict[str, Any] | None:
        path = self.directory / f"{key}.json"
        try:
            data = json.loads(path.read_bytes())
        except FileNotFoundError:
            return None
        except (OSError, ValueError):  # unreadable or damaged: draw again
            _log.warning("figure cache entry unreadable", extra={"key": key})
            return None
        with contextlib.suppress(OSError):
            os.utime(path)  # recently used: evicted last
        return data if isinstance(data, dict) else None

    def put(self, key: str, figures: dict[str, Any]) -> None:
        try:
            self.directory.mkdir(mode=0o700, parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(dir=self.directory, prefix=".tmp-", suffix=".json")
            try:
                with os.fdopen(fd, "wb") as f:
                    f.write(json.dumps(figures, sort_keys=True).encode("utf-8"))
                os.replace(tmp, self.directory / f"{key}.json")
            except BaseException:
                with contextlib.suppress(OSError):
                    os.unlink(tmp)
                raise
        except OSError:  # a full or read-only disk costs speed, never the report
            _log.warning("figure cache not writable", exc_info=True)
            return
        with self._lock:
            self._written += 1
            check = self._written % 32 == 1
        if check:
            self.evict()

    def evict(self) -> None:
        """Remove the least recently used entries beyond :attr:`max_bytes`."""
        try:
            entries = [(e.stat().st_mtime, e.stat().st_size, e.path)
                       for e in os.scandir(self.directory)
                       if e.name.endswith(".json") and not e.name.startswith(".")]
        except OSError:
            return
        total = sum(size for _, size, _ in entries)
        for _, size, path in sorted(entries):
            if total <= self.max_bytes:
                break
            with contextlib.suppress(OSError):
                os.unlink(path)
                total -= size


_active: FigureCache | None = None


def configure(data_dir: Path | None) -> None:
    """Keep pictures in ``data_dir/figures`` (None: in memory only). The app calls this
    at start-up; keys are content hashes, so apps of one process with different data
    directories cannot serve each other wrong pictures."""
    global _active
    _active = FigureCache(data_dir / "figures") if data_dir is not None else None


def active() -> FigureCache | None:
    """The configured disk cache, if any."""
    return _active
