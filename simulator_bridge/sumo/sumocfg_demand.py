"""How many vehicles a SUMO demand inserts in a time window, read from its files without
running SUMO: the check that a scenario has traffic before it is run.

Counted: ``<vehicle>`` and ``<trip>`` by their ``depart`` (``begin`` counts at the run's begin,
``triggered`` departures are not counted), and ``<flow>`` by SUMO's definition of its departures
(``begin`` default 0 s, ``end`` default 24 h): ``period`` or ``vehsPerHour`` (evenly spaced from
``begin``), ``number`` over ``[begin, end]`` (evenly spaced) or as a cap, ``period="exp(r)"``
and ``probability`` (``r`` or ``probability`` vehicles per second, counted at their expected
value). Persons and containers are not vehicles and are not counted.
"""

from __future__ import annotations

import gzip
import math
import xml.etree.ElementTree as ET
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import IO

#: SUMO's default end of a flow [s] (24 h).
FLOW_END_DEFAULT_S = 86400.0


def open_xml(path: Path) -> IO[bytes]:
    """``path`` opened for reading, through gzip when it ends in ``.gz``."""
    if path.suffix == ".gz":
        return gzip.open(path, "rb")  # type: ignore[return-value]
    return path.open("rb")


def parse_time(value: str) -> float:
    """A SUMO time: seconds (``90.5``) or ``[[d:]h:]m:s``; ``ValueError`` otherwise."""
    parts = value.strip().split(":")
    if len(parts) > 4:
        raise ValueError(value)
    total = 0.0
    for p, scale in zip(reversed(parts), (1.0, 60.0, 3600.0, 86400.0), strict=False):
        total += float(p) * scale
    return total


def _attr(el: ET.Element, name: str, parse: Callable[[str], float], what: str) -> float | None:
    """Attribute ``name`` of ``el`` read by ``parse`` (None when absent); a value ``parse``
    refuses raises a one-line error naming the element, the attribute and ``what`` it is not."""
    raw = el.attrib.get(name)
    if raw is None:
        return None
    try:
        return parse(raw)
    except ValueError:
        raise ValueError(
            f"<{el.tag} id={el.attrib.get('id', '?')!r}> {name}={raw!r} is not {what}"
        ) from None


def _t(el: ET.Element, name: str, default: float) -> float:
    got = _attr(el, name, parse_time, "a time")
    return default if got is None else got


def _float(el: ET.Element, name: str) -> float | None:
    return _attr(el, name, float, "a number")


def _evenly(first: float, period: float, end: float, cap: float, b: float, e: float) -> float:
    """Departures ``first + k period < end`` (``k < cap``) that fall in ``[b, e)``."""
    if period <= 0:
        return 0.0
    k_max = min(cap, math.ceil((end - first) / period))  # k in [0, k_max)
    lo = max(0.0, math.ceil((b - first) / period))
    hi = min(k_max, math.ceil((e - first) / period))
    return float(max(0.0, hi - lo))


def flow_in_window(el: ET.Element, b: float, e: float) -> float:
    """Vehicles of one ``<flow>`` departing in ``[b, e)`` (expected value if random)."""
    fb = _t(el, "begin", 0.0)
    number = _float(el, "number")
    period_raw = el.attrib.get("period", "")
    vph = _float(el, "vehsPerHour")
    prob = _float(el, "probability")
    cap = number if number is not None else math.inf
    overlap = lambda end: max(0.0, min(e, end) - max(b, fb))  # noqa: E731
    if period_raw.startswith("exp("):
        rate = float(period_raw[4:].rstrip(")"))
        end = _t(el, "end", FLOW_END_DEFAULT_S)
        return min(cap, rate * overlap(end))
    if prob is not None:
        end = _t(el, "end", FLOW_END_DEFAULT_S)
        return min(cap, prob * overlap(end))
    period = float(period_raw) if period_raw else (3600.0 / vph if vph else None)
    if period is not None:
        end = _t(el, "end", fb + period * cap if number is not None else FLOW_END_DEFAULT_S)
        return _evenly(fb, period, end, cap, b, e)
    if number is not None:
        end = _t(el, "end", FLOW_END_DEFAULT_S)
        if number <= 0 or end <= fb:
            return 0.0
        return _evenly(fb, (end - fb) / number, end, number, b, e)
    raise ValueError(
        f"<flow id={el.attrib.get('id', '?')!r}> has none of period, vehsPerHour, "
        "probability or number"
    )


def demand_in_window(files: Sequence[Path], b: float, e: float) -> float:
    """Vehicles the ``<vehicle>``, ``<trip>`` and ``<flow>`` elements of ``files`` insert in
    ``[b, e)``; ``ValueError`` naming the element for an unreadable time or rate."""
    total = 0.0
    for path in files:
        try:
            with open_xml(path) as fh:
                for _ev, el in ET.iterparse(fh, events=("end",)):
                    if el.tag in ("vehicle", "trip"):
                        dep = el.attrib.get("depart", "0")
                        if dep == "begin":
                            total += 1.0
                        elif dep not in ("triggered", "containerTriggered", "split"):
                            t = _t(el, "depart", 0.0)
                            total += 1.0 if b <= t < e else 0.0
                        el.clear()
                    elif el.tag == "flow":
                        total += flow_in_window(el, b, e)
                        el.clear()
        except ET.ParseError as err:
            raise ValueError(f"{path}: not XML ({err})") from None
        except ValueError as err:
            raise ValueError(f"{path}: {err}") from None
    return total


__all__ = ["FLOW_END_DEFAULT_S", "demand_in_window", "flow_in_window", "open_xml", "parse_time"]
