"""Values in a row: numbers, latitude/longitude, times of day."""

from __future__ import annotations

import math
import re
from datetime import datetime


def _number(text: str, what: str) -> float:
    t = text.strip()
    shown = repr(t if len(t) <= 40 else t[:37] + "...")  # a message never quotes a whole file
    try:
        v = float(t)
    except ValueError:
        raise ValueError(f"{what} {shown} is not a number") from None
    if not math.isfinite(v):
        raise ValueError(f"{what} {shown} is not a finite number")
    return v


def parse_lat_lon(lat_text: str, lon_text: str) -> tuple[float, float]:
    """Validated degrees, or ValueError saying which value is wrong."""
    la = _number(lat_text, "latitude")
    lo = _number(lon_text, "longitude")
    if not -90 <= la <= 90:
        raise ValueError(f"latitude {la} is outside [-90, 90]")
    if not -180 <= lo <= 180:
        raise ValueError(f"longitude {lo} is outside [-180, 180]")
    return la, lo


_ISO = re.compile(r"^\s*(\d{4})[-/](\d{1,2})[-/](\d{1,2})[ T](\d{1,2}):(\d{2})(?::(\d{2})(\.\d+)?)?")
_US = re.compile(r"^\s*(\d{1,2})/(\d{1,2})/(\d{4})[ T](\d{1,2}):(\d{2})(?::(\d{2})(\.\d+)?)?\s*([AaPp][Mm])?")
_CLOCK = re.compile(r"^\s*(\d{1,2}):(\d{2})(?::(\d{2})(\.\d+)?)?\s*$")


def minute_of_day(text: str) -> float:
    """Clock time of an event as minutes after midnight, as written in the file.

    Accepted: ``YYYY-MM-DD HH:MM[:SS]`` (``-`` or ``/``, ``T`` or space, any
    trailing zone is ignored: local time as written), ``MM/DD/YYYY HH:MM[:SS]
    [AM|PM]``, a bare ``HH:MM[:SS]``, or a number of seconds since 1970-01-01 UTC.
    """
    t = text.strip()
    try:
        seconds = float(t)
    except ValueError:
        seconds = math.nan
    if math.isfinite(seconds):
        return (seconds % 86400.0) / 60.0
    m = _ISO.match(t)
    if m:
        y, mo, d, hh, mm, ss, frac = m.groups()
    else:
        m = _US.match(t)
        if m:
            mo, d, y, hh, mm, ss, frac, ampm = m.groups()
            if ampm:
                h12 = int(hh)
                if not 1 <= h12 <= 12:
                    raise ValueError(f"time {t!r}: hour {h12} with {ampm}")
                hh = str(h12 % 12 + (12 if ampm.lower() == "pm" else 0))
        else:
            c = _CLOCK.match(t)
            if not c:
                raise ValueError(f"time {t!r} is not a date-time this reader knows")
            hh, mm, ss, frac = c.groups()
            y, mo, d = "2000", "1", "1"
    try:
        dt = datetime(int(y), int(mo), int(d), int(hh), int(mm), int(ss or 0))
    except ValueError as err:
        raise ValueError(f"time {t!r}: {err}") from None
    return dt.hour * 60.0 + dt.minute + (dt.second + float(frac or 0.0)) / 60.0

