"""Times as the clinic reads them: stored in UTC, shown in the clinic's time zone.

The zone is ``HIPSTRESS_TIMEZONE`` (an IANA name such as ``Europe/Ljubljana``), else the
server's own zone (``TZ``, else ``/etc/localtime``), else UTC. Every time a person reads
carries the zone's abbreviation ("2026-12-22 14:05 CET"), so that a printed report is
unambiguous wherever it is read. Files for other programs (JSON, CSV, FHIR) keep UTC.
"""

from __future__ import annotations

import os
from datetime import UTC, date, datetime, time, tzinfo
from functools import lru_cache
from pathlib import Path
from zoneinfo import ZoneInfo

from app.core.config import get_settings, zone_named

__all__ = ["zone_named", "server_zone", "zone_of", "clinic_zone", "zone_label", "fmt_time",
           "day_start"]

_LOCALTIME = Path("/etc/localtime")


@lru_cache
def server_zone() -> tzinfo:
    """The server's own zone: ``TZ`` when it names an IANA zone, else the zone of
    ``/etc/localtime`` (with its daylight-saving rules), else UTC."""
    tz = os.environ.get("TZ", "").lstrip(":").strip()
    if tz:
        try:
            return zone_named(tz)
        except ValueError:
            pass  # a POSIX rule such as "CET-1CEST": fall through to the system file
    try:
        target = _LOCALTIME.resolve()
        parts = target.parts
        if "zoneinfo" in parts:  # /usr/share/zoneinfo/Europe/Ljubljana → its name
            return zone_named("/".join(parts[parts.index("zoneinfo") + 1:]))
        with _LOCALTIME.open("rb") as f:
            return ZoneInfo.from_file(f, key="localtime")
    except (OSError, ValueError):
        return UTC


@lru_cache
def zone_of(name: str | None) -> tzinfo:
    """The zone of the setting ``timezone``: ``name``, else :func:`server_zone`."""
    return zone_named(name) if name else server_zone()


def clinic_zone() -> tzinfo:
    """The zone times are shown in (the process's setting ``timezone``)."""
    return zone_of(get_settings().timezone)


def zone_label(zone: tzinfo) -> str:
    """The zone's IANA name (``Europe/Ljubljana``), else its text (``UTC``)."""
    key = getattr(zone, "key", None)
    return str(key) if key and key != "localtime" else str(datetime.now(zone).tzname())


def fmt_time(value: datetime | None, *, seconds: bool = False, time_only: bool = False,
             date_only: bool = False, zone: tzinfo | None = None) -> str:
    """``value`` in the clinic's zone with the zone's abbreviation, e.g.
    ``2026-12-22 14:05 CET``; ``–`` for None. A naive ``value`` is taken as UTC (how
    the database stores times).

    Examples
    --------
    >>> fmt_time(datetime(2026, 12, 22, 13, 5, tzinfo=UTC), zone=ZoneInfo("Europe/Berlin"))
    '2026-12-22 14:05 CET'
    >>> fmt_time(datetime(2026, 7, 1, 12, 0, tzinfo=UTC), zone=ZoneInfo("Europe/Berlin"))
    '2026-07-01 14:00 CEST'
    """
    if value is None:
        return "–"
    if value.tzinfo is None:
        value = value.replace(tzinfo=UTC)
    local = value.astimezone(zone or clinic_zone())
    if date_only:  # the clinic's calendar day
        return local.strftime("%Y-%m-%d")
    fmt = ("%H:%M" if time_only else "%Y-%m-%d %H:%M") + (":%S" if seconds else "")
    return f"{local.strftime(fmt)} {local.strftime('%Z') or local.strftime('%z')}"


def day_start(day: date, zone: tzinfo | None = None) -> datetime:
    """Midnight at the start of ``day`` in the clinic's zone, as UTC (for date filters
    that mean the clinic's calendar day)."""
    return datetime.combine(day, time(), zone or clinic_zone()).astimezone(UTC)
