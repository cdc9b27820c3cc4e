"""Computed activities kept for the 3D animation, under an unguessable token per user.

The activity page computes a force series without storing it as an analysis (it has no
patient and no radiograph). To animate it in the viewer, whose websocket arrives as a
separate request (possibly on another worker process), the page keeps the *inputs* of
the computation — the samples as parsed (t, F [% BW]), the angles β, γ and the radius —
in a file ``<data_dir>/activities/<token>.json`` (mode 0600) owned by the user who
uploaded them. The viewer recomputes the results from them
(:func:`hipmodel.activity.activity_stress` is vectorised: milliseconds for the largest
accepted series), so the stored file is the exact input and the numbers are the page's.

Bounds: a kept activity lives :data:`KEEP_SECONDS`; at most :data:`KEEP_PER_USER` per
user (that user's oldest go first: one user's activities never evict another's, so the
folder holds at most accounts × :data:`KEEP_PER_USER` files); a file holds at most
:data:`app.services.activity.MAX_SAMPLES` samples. A token of another user, an expired
or unknown token and a malformed one all raise :class:`~app.services.errors.NotFound`
alike.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import re
import secrets
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from app.services.activity import MAX_SAMPLES
from app.services.errors import NotFound
from hipmodel.activity import ActivityResult, activity_stress

__all__ = ["KEEP_SECONDS", "KEEP_PER_USER", "TOKEN_PATTERN", "KeptActivity",
           "keep_activity", "kept_activity"]

#: Lifetime of a kept activity [s] (6 h: a working session).
KEEP_SECONDS = 6 * 3600
#: Kept activities per user (each file is at most ~1.5 MB).
KEEP_PER_USER = 8
#: Tokens as issued (``secrets.token_urlsafe(24)``: 192 random bits).
TOKEN_PATTERN = r"^[A-Za-z0-9_-]{32}$"
_TOKEN = re.compile(TOKEN_PATTERN)
_GONE = "this activity is not kept (any more); compute it again on the activity page"


@dataclass(frozen=True, eq=False)
class KeptActivity:
    """The inputs of one computed activity and its owner.

    Attributes
    ----------
    token : str
    user_id : int
    name : str
        File name of the upload (or "synthetic example").
    t : ndarray (n,)
        Time [s] or % of the cycle, as in the file.
    F_pbw : ndarray (n, 3)
        Force on the femoral head, pelvic frame (x medial, y anterior, z superior)
        [% body weight]; NaN where the file had no number.
    time_column : str
        Header of the time column.
    beta_normal_deg, beta_dysplastic_deg, gamma_deg : float
        Orientations [deg].
    r_mm : float
        Radius of the articular sphere [mm].
    """

    token: str
    user_id: int
    name: str
    t: np.ndarray
    F_pbw: np.ndarray
    time_column: str
    beta_normal_deg: float
    beta_dysplastic_deg: float
    gamma_deg: float
    r_mm: float

    def result(self) -> ActivityResult:
        """The activity's results, computed as the activity page computes them."""
        return activity_stress(
            self.t, self.F_pbw, beta_normal=math.radians(self.beta_normal_deg),
            beta_dysplastic=math.radians(self.beta_dysplastic_deg),
            gamma=math.radians(self.gamma_deg), r=self.r_mm / 1000.0)


def _folder(data_dir: Path) -> Path:
    folder = Path(data_dir) / "activities"
    folder.mkdir(mode=0o700, parents=True, exist_ok=True)
    return folder


def _num(v: float) -> float | None:
    return float(v) if math.isfinite(v) else None


def _prune(folder: Path, now: float, user_id: int) -> None:
    """Drop expired files, then this user's oldest beyond :data:`KEEP_PER_USER`."""
    entries: list[tuple[float, Path, int | None]] = []
    for path in folder.glob("*.json"):
        try:
            mtime = path.stat().st_mtime
        except OSError:
            continue
        if now - mtime > KEEP_SECONDS:
            path.unlink(missing_ok=True)
            continue
        owner = None
        with contextlib.suppress(OSError, ValueError, KeyError, TypeError):
            owner = int(json.loads(path.read_text("utf-8"))["user_id"])
        entries.append((mtime, path, owner))
    entries.sort(key=lambda e: e[0])  # oldest first
    mine = [e for e in entries if e[2] == user_id]
    for _m, path, _o in mine[:max(0, len(mine) - (KEEP_PER_USER - 1))]:
        path.unlink(missing_ok=True)


def keep_activity(data_dir: Path, *, user_id: int, name: str, t: np.ndarray,
                  F_pbw: np.ndarray, time_column: str, beta_normal_deg: float,
                  beta_dysplastic_deg: float, gamma_deg: float, r_mm: float) -> str:
    """Keep the inputs of a computed activity for its author; returns the token."""
    t = np.asarray(t, dtype=float).reshape(-1)
    F = np.asarray(F_pbw, dtype=float).reshape(-1, 3)
    if len(t) != len(F) or not 0 < len(t) <= MAX_SAMPLES:
        raise ValueError(f"need 1 … {MAX_SAMPLES} samples with one force each")
    folder = _folder(data_dir)
    now = time.time()
    _prune(folder, now, user_id)
    token = secrets.token_urlsafe(24)
    doc = {"user_id": int(user_id), "name": str(name)[:200], "time_column": str(time_column),
           "beta_normal_deg": float(beta_normal_deg),
           "beta_dysplastic_deg": float(beta_dysplastic_deg), "gamma_deg": float(gamma_deg),
           "r_mm": float(r_mm), "t": [_num(v) for v in t],
           "F_pbw": [[_num(v) for v in row] for row in F]}
    path = folder / f"{token}.json"
    tmp = folder / f".{token}.tmp"
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    with os.fdopen(fd, "w", encoding="utf-8") as f:
        json.dump(doc, f, separators=(",", ":"))
    os.replace(tmp, path)  # readers never see a half-written file
    return token


def _array(values: Any, shape: tuple[int, ...]) -> np.ndarray:
    return np.array([np.nan if v is None else v for v in np.ravel(np.array(values, dtype=object))],
                    dtype=float).reshape(shape)


def kept_activity(data_dir: Path, token: str, user_id: int) -> KeptActivity:
    """The kept activity of ``token`` if it belongs to ``user_id`` and has not expired.

    Raises
    ------
    NotFound
        Unknown, expired, malformed token or another user's activity (alike).
    """
    if not isinstance(token, str) or not _TOKEN.match(token):
        raise NotFound(_GONE)
    path = Path(data_dir) / "activities" / f"{token}.json"
    try:
        if time.time() - path.stat().st_mtime > KEEP_SECONDS:
            path.unlink(missing_ok=True)
            raise NotFound(_GONE)
        doc = json.loads(path.read_text("utf-8"))
        if int(doc["user_id"]) != int(user_id):
            raise NotFound(_GONE)
        n = len(doc["t"])
        return KeptActivity(
            token=token, user_id=int(doc["user_id"]), name=str(doc["name"]),
            t=_array(doc["t"], (n,)), F_pbw=_array(doc["F_pbw"], (n, 3)),
            time_column=str(doc["time_column"]),
            beta_normal_deg=float(doc["beta_normal_deg"]),
            beta_dysplastic_deg=float(doc["beta_dysplastic_deg"]),
            gamma_deg=float(doc["gamma_deg"]), r_mm=float(doc["r_mm"]))
    except (OSError, ValueError, KeyError, TypeError):
        raise NotFound(_GONE) from None
