"""``kv2x spat-export --format etsi``: write the MAPEM/SPATEM export of
:mod:`infrastructure.spat.etsi_export` to ``--out``."""

from __future__ import annotations

import argparse
import math
import sys
from datetime import datetime

from pydantic import ValidationError

from agent.design.network_design import Design
from agent.scenario.model import Scenario
from infrastructure.spat.windows import SpatTimingParams
from kv2x.cli_common import out_dir_or_none


def _utc_s(text: str) -> float:
    """Seconds since the Unix epoch of an ISO 8601 instant with a time zone."""
    try:
        when = datetime.fromisoformat(text.replace("Z", "+00:00"))
    except ValueError:
        raise ValueError(
            f"--utc-start={text!r} is not an ISO 8601 instant (e.g. 2026-01-01T00:00:00Z)"
        ) from None
    if when.tzinfo is None:
        raise ValueError(f"--utc-start={text!r} needs a time zone (e.g. a trailing Z)")
    return when.timestamp()


def write_etsi(
    args: argparse.Namespace, scenario: Scenario, dsg: Design, timing: SpatTimingParams
) -> int:
    """Write the files; 0 on success, 2 on bad flags (one line on stderr)."""
    try:
        from infrastructure.spat.etsi_export import etsi_export_files
        from infrastructure.spat.etsi_its import EtsiUnavailableError
        from infrastructure.spat.etsi_mapem import MapemGeometry
        from infrastructure.spat.plan import signal_specs
    except ImportError as exc:  # pragma: no cover - depends on the install
        print(f"kv2x spat-export: {exc}", file=sys.stderr)
        return 2
    try:
        t0 = _utc_s(args.utc_start)
        geo_fields: dict[str, float] = {"speed_limit_mps": scenario.speed_limit_mps}
        if args.ref_lat_deg is not None:
            geo_fields["ref_lat_deg"] = args.ref_lat_deg
        if args.ref_lon_deg is not None:
            geo_fields["ref_lon_deg"] = args.ref_lon_deg
        try:
            geo = MapemGeometry(**geo_fields)
        except ValidationError as exc:
            first = exc.errors()[0]
            raise ValueError(
                f"--{str(first['loc'][0]).replace('_', '-')}={first.get('input')!r}: "
                f"{first['msg']}"
            ) from None
        if not (math.isfinite(args.step_s) and 0.01 <= args.step_s <= timing.cycle_s):
            raise ValueError(
                f"--step-s={args.step_s!r} must be in [0.01, {timing.cycle_s:.3f}] s (one cycle)"
            )
        if not math.isfinite(args.psi_ref):
            raise ValueError(f"--psi-ref={args.psi_ref!r} must be finite")
        files = etsi_export_files(
            dsg.network, signal_specs(dsg), timing, geo, t_start_s=t0,
            psi_ref_rad=args.psi_ref, step_s=args.step_s, n_cycles=args.cycles,
        )
    except EtsiUnavailableError as exc:
        print(f"kv2x spat-export: {exc}", file=sys.stderr)
        return 2
    except ValueError as exc:  # EtsiEncodeError included
        print(f"kv2x spat-export: {exc}", file=sys.stderr)
        return 2
    out = out_dir_or_none("spat-export", args.out)
    if out is None:
        return 2
    for name, data in files.items():
        (out / name).write_bytes(data)
    n_map = sum(1 for n in files if n.startswith("mapem_"))
    n_spat = sum(1 for n in files if n.startswith("spatem_"))
    print(f"wrote {n_map} MAPEM and {n_spat} SPATEM (UPER) with their JSON to {out}/ "
          f"(cycle {timing.cycle_s:.3f} s, step {args.step_s} s)")
    return 0
