"""``write_trajectories_csv`` writes exactly the text ``np.savetxt`` writes (it formats a block of
lines at a time, as array operations or, for a block with a value those decline, with ``%``),
across block boundaries, with ISA-L's compressor or zlib's, and a header alone when nothing was
recorded; equal text gives an equal file."""

from __future__ import annotations

import gzip
import io
import sys
from importlib.util import find_spec
from pathlib import Path

import numpy as np
import pytest

from simulator_bridge.report.markdown import TRAJECTORY_CSV_COLUMNS, write_trajectories_csv


def random_trajectories(n: int) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(3)
    return {
        "t_s": np.round(rng.random(n) * 700.0, 1), "vehicle": rng.integers(0, 600, n),
        "segment": rng.integers(0, 40, n), "x_m": rng.normal(0.0, 400.0, n),
        "y_m": rng.normal(0.0, 400.0, n), "s_m": -rng.random(n) * 200.0,
        "speed_mps": rng.random(n) * 15.0, "accel_mps2": rng.normal(0.0, 1.0, n),
    }


@pytest.mark.parametrize("isal", [True, False])
def test_same_text_as_savetxt(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, isal: bool) -> None:
    if isal:  # a test dependency (pyproject's test extra): missing, this fails
        assert find_spec("isal") is not None
    else:  # zlib's compressor (isal missing): the same text
        monkeypatch.setitem(sys.modules, "isal", None)
    n = 43210  # three blocks, the last one partial
    traj = random_trajectories(n)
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


def test_equal_text_equal_file(tmp_path: Path) -> None:
    """No time or file name in the gzip header: a run's file is reproducible byte for byte."""
    traj = random_trajectories(3000)
    a = write_trajectories_csv(tmp_path / "a.csv.gz", traj).read_bytes()
    b = write_trajectories_csv(tmp_path / "b.csv.gz", traj).read_bytes()
    assert a == b
    assert gzip.decompress(a).count(b"\n") == 3001


def test_worker_thread_gives_the_inline_file(tmp_path: Path) -> None:
    """The blocks compressed on a worker thread while the next is formatted: the same bytes as
    each block compressed in turn on the caller's thread."""
    from simulator_bridge.report.csv_text import fixed_csv_bytes
    from simulator_bridge.report.markdown import CSV_BLOCK_ROWS, _decimals, gzip_compressor

    traj = random_trajectories(2 * CSV_BLOCK_ROWS + 777)  # three blocks
    cols = [c for c, _ in TRAJECTORY_CSV_COLUMNS]
    decimals = [_decimals(f) for _, f in TRAJECTORY_CSV_COLUMNS]
    gz = gzip_compressor()
    inline = [gz.compress((",".join(cols) + "\n").encode("ascii"))]
    for i in range(0, 2 * CSV_BLOCK_ROWS + 777, CSV_BLOCK_ROWS):
        inline.append(gz.compress(fixed_csv_bytes(
            [traj[c][i : i + CSV_BLOCK_ROWS] for c in cols], decimals)))
    inline.append(gz.flush())
    path = write_trajectories_csv(tmp_path / "t.csv.gz", traj)
    assert path.read_bytes() == b"".join(inline)
