"""HBEFA4 fuel of recorded trajectories through SUMO's ``emissionsDrivingCycle``: an
independent fuel model beside the paper's optimal-line model
(:mod:`simulator_bridge.plant.fuel`).

The trajectories (every vehicle's speed and acceleration at every step) are written as an
Amitran trajectory file, the only input format of the tool that keeps the vehicle id and reads
the given acceleration (the netstate/FCD reader recomputes it and loses the id; see
``src/tools/TrajectoriesHandler.cpp`` in SUMO). The tool's per-step emission output (fuel
[mg/s]) is integrated per vehicle with the same rectangle rule as our model. Every vehicle gets
the tool's default emission class (``-e``, here ``HBEFA4/PC_petrol_Euro-4``, the class of our
SUMO runs): the file declares no actor configurations (with one that names no emission class
the tool crashed, SUMO 1.28), so the tool warns once per vehicle, which ``--no-warnings``
silences.

The XML is written and parsed here (no SUMO Python API is needed, only the tool binary of the
``eclipse-sumo`` wheel).
"""

from __future__ import annotations

import functools
import subprocess
import tempfile
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from simulator_bridge.sumo.tools import SumoError, sumo_binary

if TYPE_CHECKING:
    from simulator_bridge.runs.simulate import RunResult

DEFAULT_EMISSION_CLASS = "HBEFA4/PC_petrol_Euro-4"


def write_amitran(
    path: Path, t_s: NDArray[np.float64], vehicle: NDArray[np.int64],
    speed_mps: NDArray[np.float64], accel_mps2: NDArray[np.float64], dt_s: float,
) -> int:
    """Write samples as an Amitran trajectory file (speed in cm/s, acceleration in mm/s^2, time
    in ms, as the format wants); returns the number of motion states written."""
    order = np.lexsort((vehicle, t_s))
    t_ms = np.rint(t_s[order] * 1000.0).astype(np.int64)
    v_cm = np.rint(np.maximum(speed_mps[order], 0.0) * 100.0).astype(np.int64)
    a_mm = np.rint(accel_mps2[order] * 1000.0).astype(np.int64)
    ids = vehicle[order]
    with path.open("w", encoding="utf-8") as f:
        f.write(f'<trajectories timeStepSize="{round(dt_s * 1000.0)}">\n')
        f.writelines(
            f'<motionState vehicle="{i}" speed="{v}" acceleration="{a}" time="{t}"/>\n'
            for i, v, a, t in zip(ids.tolist(), v_cm.tolist(), a_mm.tolist(), t_ms.tolist(),
                                  strict=True)
        )
        f.write("</trajectories>\n")
    return int(ids.size)


def read_fuel_g(path: Path, dt_s: float) -> dict[int, float]:
    """Per vehicle, the fuel [g] of an ``emissionsDrivingCycle --emission-output`` file (fuel
    rates [mg/s] held over ``dt_s``)."""
    out: dict[int, float] = {}
    for _event, el in ET.iterparse(path, events=("end",)):
        if el.tag == "vehicle":
            vid = int(el.attrib["id"])
            out[vid] = out.get(vid, 0.0) + float(el.attrib["fuel"]) * dt_s / 1000.0
            el.clear()
    return out


def hbefa_fuel_g(
    t_s: ArrayLike, vehicle: ArrayLike, speed_mps: ArrayLike, accel_mps2: ArrayLike,
    dt_s: float, *, cycle_s: float = 1.0, emission_class: str = DEFAULT_EMISSION_CLASS,
    timeout_s: float = 300.0,
) -> dict[int, float]:
    """Per vehicle, the HBEFA fuel [g] of samples ``(t_s, vehicle, speed, accel)`` taken every
    ``dt_s`` [s] (flat arrays of one length), driven as a cycle of one sample every ``cycle_s``
    [s] (a multiple of ``dt_s``; HBEFA's emission factors come from 1 Hz driving cycles, and
    1 s is ten times cheaper than our 0.1 s step). Raises :class:`SumoError` when the tool is
    missing or fails, with its message."""
    t = np.asarray(t_s, dtype=np.float64)
    ids = np.asarray(vehicle, dtype=np.int64)
    v = np.asarray(speed_mps, dtype=np.float64)
    a = np.asarray(accel_mps2, dtype=np.float64)
    if not (t.shape == ids.shape == v.shape == a.shape) or t.ndim != 1:
        raise ValueError(
            f"hbefa_fuel_g: t_s, vehicle, speed_mps, accel_mps2 must be flat arrays of one "
            f"length, got shapes {t.shape}, {ids.shape}, {v.shape}, {a.shape}"
        )
    if not (np.isfinite(dt_s) and dt_s > 0):
        raise ValueError(f"hbefa_fuel_g: dt_s must be finite and > 0, got {dt_s!r}")
    every = round(cycle_s / dt_s) if np.isfinite(cycle_s) else 0
    if every < 1 or abs(every * dt_s - cycle_s) > 1e-9 * max(1.0, cycle_s):
        raise ValueError(
            f"hbefa_fuel_g: cycle_s must be a positive multiple of dt_s={dt_s}, got {cycle_s!r}"
        )
    ok = np.isfinite(t) & np.isfinite(v) & np.isfinite(a)
    ok &= np.rint(np.where(ok, t, 0.0) / dt_s).astype(np.int64) % every == 0
    if not ok.any():
        return {}
    tool = sumo_binary("emissionsDrivingCycle")
    with tempfile.TemporaryDirectory(prefix="kv2x-hbefa-") as tmp:
        src, dst = Path(tmp) / "trajectories.xml", Path(tmp) / "emissions.xml"
        write_amitran(src, t[ok], ids[ok], v[ok], a[ok], every * dt_s)
        cmd = [str(tool), "--amitran", str(src), "-e", emission_class,
               "--emission-output", str(dst), "--no-warnings"]
        try:
            proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout_s)
        except (subprocess.TimeoutExpired, OSError) as exc:
            raise SumoError(f"emissionsDrivingCycle did not run: {exc}") from exc
        if proc.returncode != 0 or not dst.is_file():
            tail = (proc.stderr or proc.stdout).strip().splitlines()[-3:]
            raise SumoError(
                f"emissionsDrivingCycle failed (exit {proc.returncode}): {' | '.join(tail)}"
            )
        return read_fuel_g(dst, every * dt_s)


@functools.lru_cache(maxsize=8)
def hbefa_idle_gps(emission_class: str = DEFAULT_EMISSION_CLASS) -> float:
    """The emission class's fuel rate [g/s] of an idling engine (speed and acceleration 0; one
    tool run per class and process)."""
    fuel = hbefa_fuel_g([0.0], [0], [0.0], [0.0], 1.0, emission_class=emission_class)
    return fuel.get(0, 0.0)


def hbefa_block(
    res: RunResult, *, cycle_s: float = 1.0, emission_class: str = DEFAULT_EMISSION_CLASS
) -> dict[str, object]:
    """The ``runs.<controller>.hbefa`` block of ``summary.json``: HBEFA fuel [g] per counted
    (finished) vehicle, its recorded trajectory plus the entry-queue wait at the class's idle
    rate (as our model adds its own idle rate), mean and std, and its ratio to our model's mean
    (``fuel_g_mean``) over the same vehicles. Needs the run's trajectories (``record=True``)."""
    tr = res.trajectories
    if not tr:
        raise ValueError("hbefa_block: the run has no recorded trajectories (record=False)")
    dt = res.scenario.sim.dt_s
    per = hbefa_fuel_g(
        tr["t_s"], tr["vehicle"], tr["speed_mps"], tr["accel_mps2"], dt,
        cycle_s=cycle_s, emission_class=emission_class,
    )
    n = res.arrival_s.size
    fuel = np.zeros(n)
    for vid, grams in per.items():
        if 0 <= vid < n:
            fuel[vid] = grams
    wait = np.where(np.isfinite(res.admit_s), res.admit_s - res.arrival_s, 0.0)
    fuel += hbefa_idle_gps(emission_class) * np.maximum(wait, 0.0)
    counted = res.counted & res.finished
    if not counted.any():
        return {"emission_class": emission_class, "cycle_s": cycle_s, "fuel_g_mean": None}
    ours = float(res.fuel_g[counted].mean())
    mean = float(fuel[counted].mean())
    return {
        "emission_class": emission_class,
        "cycle_s": cycle_s,
        "fuel_g_mean": round(mean, 4),
        "fuel_g_std": round(float(fuel[counted].std()), 4),
        "ratio_to_model": round(mean / ours, 4) if ours > 0 else None,
    }


__all__ = [
    "DEFAULT_EMISSION_CLASS",
    "hbefa_block",
    "hbefa_fuel_g",
    "hbefa_idle_gps",
    "read_fuel_g",
    "write_amitran",
]
