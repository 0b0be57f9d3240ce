"""`kv2x sweep --executor`: the rows do not depend on where the runs execute."""

from __future__ import annotations

import csv
import json
import sys
from pathlib import Path

import pytest

from kv2x.cli import main
from simulator_bridge.runs.executors import ExecutorError, open_executor

#: Columns that measure the machine, not the run.
TIMING_COLUMNS = {"wall_s"}


def _square(x: int) -> int:
    return x * x


def _fail(x: int) -> int:
    raise ValueError(f"task {x} failed")


def _tiny_scenario(tmp_path: Path) -> Path:
    scen = tmp_path / "tiny.json"
    scen.write_text(json.dumps({
        "name": "tiny",
        "demand": {"duration_s": 20},
        "sim": {"drain_s": 120},
        "metrics": {"first_vehicle": 1, "last_vehicle": 20},
    }))
    return scen


def _rows_without_timing(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as fh:
        return [{k: v for k, v in r.items() if k not in TIMING_COLUMNS}
                for r in csv.DictReader(fh)]


def test_dask_local_cluster_gives_the_default_executors_table(tmp_path: Path) -> None:
    scen = _tiny_scenario(tmp_path)
    common = ["sweep", "--scenario", str(scen), "--demands", "300", "--seeds", "2",
              "--controllers", "kuramoto", "baseline"]
    assert main([*common, "--jobs", "1", "--out", str(tmp_path / "local")]) == 0
    assert main([*common, "--executor", "dask", "--jobs", "1",
                 "--out", str(tmp_path / "dask")]) == 0
    local = _rows_without_timing(tmp_path / "local" / "sweep_runs.csv")
    dask = _rows_without_timing(tmp_path / "dask" / "sweep_runs.csv")
    assert len(local) == 4 and all(r["status"] == "ok" for r in local)
    assert {r["controller"] for r in local} == {"kuramoto", "baseline"}
    assert dask == local
    red_local = json.loads((tmp_path / "local" / "sweep_reductions.json").read_text())
    red_dask = json.loads((tmp_path / "dask" / "sweep_reductions.json").read_text())
    assert red_dask == red_local


@pytest.mark.parametrize("kind", ["local", "dask"])
def test_every_executor_returns_each_call_with_its_arguments(kind: str) -> None:
    calls = [(i,) for i in range(6)]
    with open_executor(kind, jobs=2) as run_all:
        got = dict(run_all(_square, calls))
    assert got == {(i,): i * i for i in range(6)}


@pytest.mark.parametrize("kind", ["local", "dask"])
def test_a_failing_task_raises_where_its_result_is_taken(kind: str) -> None:
    with open_executor(kind, jobs=2) as run_all, pytest.raises(ValueError, match="task 3"):
        list(run_all(_fail, [(3,)]))


def test_missing_ray_names_the_extra(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "ray", None)  # `import ray` raises ImportError
    with pytest.raises(ExecutorError, match=r"kuramoto-v2x\[ray\]"), open_executor("ray"):
        pass


def test_missing_dask_names_the_extra(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "distributed", None)
    with pytest.raises(ExecutorError, match=r"kuramoto-v2x\[dask\]"), open_executor("dask"):
        pass


def test_bad_executor_settings_are_refused() -> None:
    with pytest.raises(ExecutorError, match="'nope'"), open_executor("nope"):
        pass
    with pytest.raises(ExecutorError, match="not local"), open_executor(
        "local", address="tcp://127.0.0.1:1"
    ):
        pass
    with pytest.raises(ExecutorError, match="own workers"), open_executor(
        "dask", jobs=2, address="tcp://127.0.0.1:1"
    ):
        pass
    with pytest.raises(ExecutorError, match="tcp://HOST:PORT"), open_executor(
        "dask", address="127.0.0.1:8786"
    ):
        pass


def test_sweep_cli_refuses_flags_it_would_not_apply(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    out = str(tmp_path / "o")
    assert main(["sweep", "--address", "tcp://127.0.0.1:1", "--out", out]) == 2
    assert "--address" in capsys.readouterr().err
    assert main(["sweep", "--executor", "dask", "--address", "tcp://127.0.0.1:1",
                 "--jobs", "2", "--out", out]) == 2
    assert "--jobs" in capsys.readouterr().err


def test_unreachable_scheduler_is_one_line_naming_it(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import socket

    from simulator_bridge.runs import executors

    with socket.socket() as s:  # a free port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    monkeypatch.setattr(executors, "CONNECT_TIMEOUT_S", 2.0)
    scen = _tiny_scenario(tmp_path)
    addr = f"tcp://127.0.0.1:{port}"
    assert main(["sweep", "--scenario", str(scen), "--demands", "300", "--seeds", "2",
                 "--controllers", "kuramoto", "--executor", "dask", "--address", addr,
                 "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert addr in err and "cannot connect" in err


def test_an_interrupted_sweep_keeps_its_finished_rows_and_resumes(tmp_path: Path) -> None:
    """Each row is written as its task finishes: a sweep stopped after its first result keeps
    that row, and the rerun computes only the rest, to the table an uninterrupted sweep
    gives."""
    from simulator_bridge.runs.sweep import pending, run_sweep, tasks, write_csv

    scen = _tiny_scenario(tmp_path)
    ts = tasks(str(scen), [300], [1, 2], ["kuramoto", "baseline"])
    out = tmp_path / "out"

    def stop(_: int) -> None:
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_sweep(ts, out, jobs=1, progress=stop)
    assert len(pending(ts, out)) == len(ts) - 1
    done: list[int] = []
    rows = run_sweep(ts, out, jobs=1, progress=done.append)
    assert len(done) == len(ts) - 1 and pending(ts, out) == []
    fresh = run_sweep(ts, tmp_path / "fresh", jobs=1)
    write_csv(rows, tmp_path / "resumed.csv")
    write_csv(fresh, tmp_path / "fresh.csv")
    assert (_rows_without_timing(tmp_path / "resumed.csv")
            == _rows_without_timing(tmp_path / "fresh.csv"))


class _FakeRay:
    """The part of Ray's API the adapter uses (``init``, ``remote``, ``wait``, ``get``,
    ``shutdown``), running calls in this process; Ray itself is an optional extra that the
    test environment does not install."""

    def __init__(self) -> None:
        self.calls: list[tuple[str, object]] = []
        self.up = False

    def is_initialized(self) -> bool:
        return self.up

    def init(self, **kwargs: object) -> None:
        self.calls.append(("init", kwargs))
        self.up = True

    def shutdown(self) -> None:
        self.calls.append(("shutdown", None))
        self.up = False

    def remote(self, **options: object):
        self.calls.append(("remote", options))

        def wrap(fn):
            class Handle:
                @staticmethod
                def remote(*args: object) -> tuple[object, ...]:
                    return ("ref", fn(*args))

            return Handle

        return wrap

    def wait(self, refs: list[object], num_returns: int) -> tuple[list[object], list[object]]:
        # complete in reverse order: the adapter must pair each result with its arguments
        return refs[-num_returns:], refs[:-num_returns]

    def get(self, ref: tuple[str, object]) -> object:
        return ref[1]


def test_ray_adapter_pairs_results_with_their_arguments(monkeypatch: pytest.MonkeyPatch) -> None:
    fake = _FakeRay()
    monkeypatch.setitem(sys.modules, "ray", fake)
    with open_executor("ray", jobs=3) as run_all:
        got = list(run_all(_square, [(i,) for i in range(4)]))
    assert got == [((3,), 9), ((2,), 4), ((1,), 1), ((0,), 0)]
    assert fake.calls[0] == ("init", {"num_cpus": 3, "include_dashboard": False})
    assert ("remote", {"num_cpus": 1}) in fake.calls and fake.calls[-1] == ("shutdown", None)
    fake.calls.clear()
    with open_executor("ray", address="ray://10.0.0.1:10001") as run_all:
        assert list(run_all(_square, [(5,)])) == [((5,), 25)]
    assert fake.calls[0] == ("init", {"address": "ray://10.0.0.1:10001"})
