"""``write_trajectories_csv`` writes exactly the text ``np.savetxt`` writes (it formats a block of
lines at a time, as array operations or, for a block with a value those decline, with ``%``),
across block boundaries, and a header alone when nothing was recorded."""

from __future__ import annotations

import gzip
import io
from pathlib import Path

import numpy as np

from simulator_bridge.report.markdown import TRAJECTORY_CSV_COLUMNS, write_trajectories_csv


def test_same_text_as_savetxt(tmp_path: Path) -> None:
    rng = np.random.default_rng(3)
    n = 43210  # three blocks, the last one partial
    traj = {
        "t_s": np.round(rng.random(n) * 700.0, 1), "vehicle": rng.integers(0, 600, n),
        "segment": rng.integers(0, 40, n), "x_m": rng.normal(0.0, 400.0, n),
        "y_m": rng.normal(0.0, 400.0, n), "s_m": -rng.random(n) * 200.0,
        "speed_mps": rng.random(n) * 15.0, "accel_mps2": rng.normal(0.0, 1.0, n),
    }
    traj["x_m"][25000] = np.nan  # the second block is formatted by ``%``
    traj["s_m"][30000] = -12.0005  # (and has a near tie)
    cols = [c for c, _ in TRAJECTORY_CSV_COLUMNS]
    ref = io.StringIO()
    ref.write(",".join(cols) + "\n")
    np.savetxt(ref, np.column_stack([traj[c].astype(np.float64) for c in cols]),
               fmt=[f for _, f in TRAJECTORY_CSV_COLUMNS], delimiter=",")
    path = write_trajectories_csv(tmp_path / "t.csv.gz", traj)
    text = gzip.decompress(path.read_bytes()).decode()
    assert text == ref.getvalue()
    assert text.count("\n") == n + 1
    assert ",nan," in text


def test_nothing_recorded_is_a_header(tmp_path: Path) -> None:
    path = write_trajectories_csv(tmp_path / "t.csv.gz", {"t_s": np.zeros(0)})
    assert gzip.decompress(path.read_bytes()).decode() == (
        ",".join(c for c, _ in TRAJECTORY_CSV_COLUMNS) + "\n")
