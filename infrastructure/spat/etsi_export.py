"""Offline ETSI export of a design (``kv2x spat-export --format etsi``): a MAPEM per intersection
and, at evenly spaced instants, the SPATEM of every intersection beside its JSON.

The SPaT at each instant is the one the broadcaster (:class:`infrastructure.spat.broadcast.
SpatBroadcaster`) publishes once the vehicles are locked (``r = 1``):
:func:`infrastructure.spat.build.build_spat`
of one intersection, checked by :func:`infrastructure.spat.check.assert_no_conflicting_greens`,
with the mean
phase ``Psi(t) = psi_ref + omega_n (t - t_start)``. Instant ``k`` is
``t_start + (k + 1/2) step`` (half a step in, so no instant falls on a switch of the 0.1 s
TimeMark grid), for ``k = 0 .. round(n_cycles T / step) - 1``.

Files (all names hold the intersection id; ``kkkk`` is the instant, zero-padded):

* ``mapem_<I>.uper``: :func:`infrastructure.spat.etsi_mapem.encode_mapem`, station id = J2735 id;
* ``spatem_<I>_<kkkk>.uper``: :func:`infrastructure.spat.etsi_spatem.encode_spatem` of the message;
* ``spat_<I>_<kkkk>.json``: the same :class:`~agent.wire.spat_model.SpatMessage` as JSON (the
``spat`` of
  the broadcaster's wire message);
* ``etsi_index.json``: every instant (``k``, ``utc_s``, ``psi_rad``) and its files.

Pure: returns ``{file name: bytes}``; the CLI writes them.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence

from agent.design.network import Network
from infrastructure.spat.build import build_spat
from infrastructure.spat.check import assert_no_conflicting_greens
from infrastructure.spat.etsi_mapem import MapemGeometry, encode_mapem
from infrastructure.spat.etsi_spatem import encode_spatem
from infrastructure.spat.windows import IntersectionSignalSpec, SpatTimingParams

__all__ = ["etsi_export_files", "export_instants"]


def export_instants(
    timing: SpatTimingParams, *, t_start_s: float, step_s: float, n_cycles: int
) -> list[float]:
    """UTC instants [s] of the export (module docstring)."""
    if not (math.isfinite(step_s) and 0.01 <= step_s <= timing.cycle_s):
        raise ValueError(
            f"step_s={step_s!r} must be in [0.01, cycle {timing.cycle_s:.3f}] s"
        )
    if not 1 <= n_cycles <= 1000:
        raise ValueError(f"n_cycles={n_cycles} must be in [1, 1000]")
    n = max(1, round(n_cycles * timing.cycle_s / step_s))
    return [t_start_s + (k + 0.5) * step_s for k in range(n)]


def etsi_export_files(
    net: Network,
    specs: Sequence[IntersectionSignalSpec],
    timing: SpatTimingParams,
    geo: MapemGeometry,
    *,
    t_start_s: float,
    psi_ref_rad: float = 0.0,
    step_s: float = 0.1,
    n_cycles: int = 1,
) -> dict[str, bytes]:
    """Every file of the export by name (module docstring)."""
    files: dict[str, bytes] = {}
    index: dict[str, object] = {
        "t_start_utc_s": t_start_s,
        "psi_ref_rad": psi_ref_rad,
        "step_s": step_s,
        "cycle_s": timing.cycle_s,
        "ref_lat_deg": geo.ref_lat_deg,
        "ref_lon_deg": geo.ref_lon_deg,
        "mapem": {},
        "instants": [],
    }
    mapem_names: dict[str, str] = {}
    for spec in specs:
        name = f"mapem_{spec.intersection_id}.uper"
        files[name] = encode_mapem(net, spec, geo, station_id=spec.j2735_id)
        mapem_names[spec.intersection_id] = name
    index["mapem"] = mapem_names
    instants = []
    for k, t in enumerate(export_instants(timing, t_start_s=t_start_s, step_s=step_s,
                                          n_cycles=n_cycles)):
        psi = psi_ref_rad + timing.omega_rad_s * (t - t_start_s)
        entry: dict[str, object] = {"k": k, "utc_s": t, "psi_rad": psi, "files": {}}
        per: dict[str, dict[str, str]] = {}
        for spec in specs:
            msg = build_spat([spec], timing, psi, 1.0, t, 0)
            assert_no_conflicting_greens(msg, [spec])
            iid = spec.intersection_id
            uper_name = f"spatem_{iid}_{k:04d}.uper"
            json_name = f"spat_{iid}_{k:04d}.json"
            files[uper_name] = encode_spatem(msg, station_id=spec.j2735_id)
            files[json_name] = msg.model_dump_json().encode("utf-8")
            per[iid] = {"spatem": uper_name, "json": json_name}
        entry["files"] = per
        instants.append(entry)
    index["instants"] = instants
    files["etsi_index.json"] = json.dumps(index, indent=1).encode("utf-8")
    return files
