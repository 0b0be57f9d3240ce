"""The faster-clock cells that were unsafe before the grant gate (issue 22, session 12:
``agent.safety.wave_slot_gate``), rerun on a calibration seed; exit status 1 if any cell has a
collision, conflict or headway violation. Too slow for the test suite (about 1-3 min of CPU
per cell).

Run: ``nice -n 10 .venv/bin/python bench/grant_gate_cells.py [--seed 1000003]`` (calibration
seeds 1000003-1000010 only). Each cell is a ``bench/decompose_wave_slots.py`` run in its own
process (its settings are module constants it patches), and the line printed per cell holds
its unsafe events, re-grants, time lost before the first box (``lost``, the "entry delay" of
the session-11 table) and the summary's entry delay [s], delay [s/km], least PET [s],
unfinished vehicles and fuel [g].
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

CELLS = (
    ["--headroom", "0"],
    ["--headroom", "0.05", "--link-waves", "3"],
    ["--headroom", "0.05", "--link-speed", "10.666666666666668"],
    ["--headroom", "0.1", "--link-speed", "10.666666666666668"],
)
KEYS = ("unsafe", "regrants", "lost", "entry_delay_s_mean", "delay_s_per_km", "pet_min",
        "unfinished", "fuel_neutral")


def run_cell(seed: int, args: list[str]) -> dict[str, float]:
    """One cell's values (:data:`KEYS`) from its decomposition run."""
    script = Path(__file__).with_name("decompose_wave_slots.py")
    out = subprocess.run([sys.executable, str(script), "--seeds", str(seed), *args],
                         capture_output=True, text=True, check=True).stdout
    line = next(s for s in out.splitlines() if s.startswith(f"{seed} "))
    vals = dict(kv.split("=", 1) for kv in line.split()[1:])
    return {k: float(vals[k]) for k in KEYS}


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seed", type=int, default=1000003)
    a = p.parse_args()
    if not 1000003 <= a.seed <= 1000010:
        p.error(f"--seed {a.seed}: not a calibration seed (1000003-1000010)")
    bad = 0
    for cell in CELLS:
        r = run_cell(a.seed, cell)
        bad += int(r["unsafe"] > 0)
        print(" ".join(cell), " ".join(f"{k}={v:.3f}" for k, v in r.items()), flush=True)
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
