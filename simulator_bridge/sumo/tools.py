"""The SUMO installation (binaries found through the ``eclipse-sumo`` package or an explicit
SUMO_HOME; no environment variable is read here) and the helpers of its XML files."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path


class SumoError(RuntimeError):
    """SUMO is missing or one of its tools failed; the message says which and why."""


def sumo_home(explicit: str | Path | None = None) -> Path:
    """SUMO_HOME: ``explicit`` if given, else the ``sumo`` package's (``eclipse-sumo``)."""
    if explicit:
        home = Path(explicit)
    else:
        try:
            import sumo
        except ImportError as err:
            raise SumoError(
                "SUMO not found: install the 'eclipse-sumo' package (pip install eclipse-sumo) "
                "or pass SUMO_HOME"
            ) from err
        home = Path(sumo.SUMO_HOME)
    if not (home / "bin").is_dir():
        raise SumoError(f"SUMO_HOME {home} has no bin/ directory")
    return home


def sumo_binary(name: str, home: str | Path | None = None) -> Path:
    """Path of a SUMO tool (``netconvert``, ``sumo``) under :func:`sumo_home`."""
    base = sumo_home(home) / "bin"
    for cand in (base / name, base / f"{name}.exe"):
        if cand.is_file():
            return cand
    raise SumoError(f"SUMO tool {name!r} not found in {base}")


# ---------------------------------------------------------------------------- XML
def fmt_num(x: float) -> str:
    """``x`` as SUMO XML text: at most 4 decimals, no trailing zeros, never ``-0``."""
    text = f"{x:.4f}".rstrip("0").rstrip(".")
    return "0" if text in ("", "-0") else text


def write_xml(path: Path, root: ET.Element) -> None:
    """Write ``root`` indented to ``path`` (UTF-8, final newline)."""
    ET.indent(root)
    path.write_text(ET.tostring(root, encoding="unicode") + "\n", encoding="utf-8")


__all__ = [
    "SumoError",
    "fmt_num",
    "sumo_binary",
    "sumo_home",
    "write_xml",
]
