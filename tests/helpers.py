"""Helpers shared by the tests (``from tests.helpers import ...``): free ports, a router child,
a line watcher on a child's stream, process liveness, and the children ``kv2x up`` would start.

The fixtures that use them live in ``tests/conftest.py``. Helpers: :func:`free_port`,
:class:`LineWatcher`,
:func:`spawn_module`, :func:`spawn_python`, :func:`assert_python_ok`, :func:`stop_process`,
:class:`RouterProc`, :func:`pid_alive`, :func:`capture_up_children`, :func:`client_nodes`,
:func:`follow_steps`, :func:`assert_same_trajectories`, :func:`FakeObs`,
:func:`three_flows_graph`.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import threading
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any

import pytest

if TYPE_CHECKING:
    import numpy as np

    from tests.hand_built import ObservationStub

REPO = Path(__file__).resolve().parents[1]
TIMEOUT_S = 15.0
"""How long a helper waits for a child (a log line, an exit) [s]."""
START_TIMEOUT_S = 60.0
"""How long a child may take to start (a loaded machine imports zenoh slowly) [s]."""


def free_port() -> int:
    """A TCP port on 127.0.0.1 that was free a moment ago (bound to port 0, then released)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def free_port_in(lo: int, hi: int, start: int | None = None) -> int:
    """A TCP port of ``lo..hi`` on 127.0.0.1 that was free a moment ago (tests that must stay
    in a given port range; ``start``: first port tried)."""
    first = lo if start is None else start
    for port in [*range(first, hi + 1), *range(lo, first)]:
        with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
            try:
                s.bind(("127.0.0.1", port))
            except OSError:
                continue
            return port
    raise RuntimeError(f"no free port in {lo}..{hi}")


class LineWatcher:
    """Reads a child's stream on a thread; lets a test wait for a line containing a marker."""

    def __init__(self, stream: IO[str]) -> None:
        self.lines: list[str] = []
        self._cond = threading.Condition()
        self._thread = threading.Thread(target=self._pump, args=(stream,), daemon=True)
        self._thread.start()

    def _pump(self, stream: IO[str]) -> None:
        for line in stream:
            with self._cond:
                self.lines.append(line)
                self._cond.notify_all()
        with self._cond:
            self.lines.append("<EOF>")
            self._cond.notify_all()

    def wait_for(self, marker: str, timeout_s: float = TIMEOUT_S) -> bool:
        """True once a line contains ``marker``; False at EOF or after ``timeout_s``."""

        def seen() -> bool:
            return any(marker in ln for ln in self.lines)

        with self._cond:
            self._cond.wait_for(lambda: seen() or "<EOF>" in self.lines, timeout=timeout_s)
            return seen()

    def text(self) -> str:
        """Everything read so far."""
        with self._cond:
            return "".join(self.lines)

    def join(self) -> None:
        """Wait for the reader thread (the stream closed)."""
        self._thread.join(timeout=TIMEOUT_S)


def stop_process(proc: subprocess.Popen[Any], sig: int = signal.SIGTERM) -> int:
    """Send ``sig`` (if still running), wait, kill after :data:`TIMEOUT_S`; the exit code."""
    if proc.poll() is None:
        proc.send_signal(sig)
        try:
            return proc.wait(timeout=TIMEOUT_S)
        except subprocess.TimeoutExpired:
            proc.kill()
            return proc.wait(timeout=TIMEOUT_S)
    return int(proc.returncode)


def spawn_python(
    args: list[str], *, stdin: int = subprocess.DEVNULL, merge_stdout: bool = False
) -> tuple[subprocess.Popen[str], LineWatcher]:
    """``python <args>`` from the repository root, stderr watched (stdout discarded) or, with
    ``merge_stdout``, stdout and stderr watched together."""
    proc = subprocess.Popen(
        [sys.executable, *args],
        cwd=REPO,
        stdin=stdin,
        stdout=subprocess.PIPE if merge_stdout else subprocess.DEVNULL,
        stderr=subprocess.STDOUT if merge_stdout else subprocess.PIPE,
        text=True,
    )
    stream = proc.stdout if merge_stdout else proc.stderr
    assert stream is not None
    return proc, LineWatcher(stream)


def spawn_module(args: list[str]) -> tuple[subprocess.Popen[str], LineWatcher]:
    """``python -m <args>`` from the repository root, stderr watched (stdout discarded)."""
    return spawn_python(["-m", *args])


def assert_python_ok(code: str) -> None:
    """``python -c code`` (a fresh interpreter, e.g. to see what an import pulls in) exits 0;
    its stderr is the failure message."""
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr


class RouterProc:
    """An insecure router child on ``endpoint`` (``tcp/127.0.0.1:<free port>``)."""

    def __init__(self) -> None:
        self.endpoint = f"tcp/127.0.0.1:{free_port()}"
        self.proc, self.log = spawn_module(
            ["infrastructure.roadside.router", "--listen", self.endpoint, "--insecure"]
        )
        if not self.log.wait_for("router listening on", START_TIMEOUT_S):
            rc = self.proc.poll()
            self.stop()
            raise AssertionError(f"router did not start (exit code {rc}): {self.log.text()}")

    def stop(self) -> int:
        """Stop the router and its log reader; the exit code."""
        rc = stop_process(self.proc)
        self.log.join()
        return rc

    def __enter__(self) -> RouterProc:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()


def pid_alive(pid: int) -> bool:
    """Whether a process with this pid exists (signal 0 probes without touching it)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def close_zenoh_objects(objs: list[object]) -> None:
    """Undeclare (subscribers, liveliness tokens) or close (sessions) ``objs`` in reverse
    order of their making: what a test declared on its own Zenoh session, stopped."""
    for obj in reversed(objs):
        if hasattr(obj, "undeclare"):
            obj.undeclare()
        else:
            obj.close()  # type: ignore[attr-defined]


class CapturedStart(Exception):
    """Raised from ``on_started`` to end a captured ``run_up`` (carries the router endpoint)."""


def capture_up_children(
    monkeypatch: pytest.MonkeyPatch, n_vehicles: int, out_dir: Path, **kw: Any
) -> tuple[str, int, list[list[str]]]:
    """Run :func:`kv2x.up.run_up` with ``subprocess.Popen`` replaced: nothing is started.

    A real socket listens where the router would (the readiness probe connects to it), and
    ``on_started`` ends the run. Returns the router endpoint, its port and the argv of every
    child in start order (an agent's resolved payload as its flags: :func:`as_flag_argv`).
    ``kw`` goes to ``run_up`` (``port`` is picked here unless given).
    """
    import kv2x.up as up

    spawned: list[list[str]] = []

    class FakeProc:
        pid = 0
        returncode = 0

        def __init__(self, argv: list[str], **_: Any) -> None:
            spawned.append(list(argv))

        def poll(self) -> int | None:
            return None  # "running"

        def wait(self, timeout: float | None = None) -> int:
            return 0

        def terminate(self) -> None:
            pass

        kill = terminate

    def stop(endpoint: str) -> None:
        raise CapturedStart(endpoint)

    monkeypatch.setattr(up.subprocess, "Popen", FakeProc)
    with socket.socket() as listener:
        listener.bind(("127.0.0.1", kw.pop("port", 0)))
        listener.listen(1)
        port = listener.getsockname()[1]
        with pytest.raises(CapturedStart) as info:
            up.run_up(n_vehicles, out_dir, port=port, on_started=stop, **kw)
    return str(info.value), port, [as_flag_argv(argv) for argv in spawned]


def as_flag_argv(argv: list[str]) -> list[str]:
    """An agent's argv as ``kv2x up`` gives it (``python -m agent.onboard.resolved PAYLOAD``)
    written as the equivalent ``python -m agent.onboard.node <flags>`` of the same settings
    (:func:`agent.runtime.process_config.config_argv`), after checking that the payload decodes
    without pydantic's help and that its scenario is the one its settings name; any other argv
    as it is."""
    if argv[1:3] != ["-m", "agent.onboard.resolved"]:
        return argv
    import json

    from agent.onboard.resolved import decode_payload
    from agent.runtime.process_config import AgentConfig, config_argv
    from agent.scenario.model import load_scenario, scenario_json

    (payload,) = argv[3:]
    doc = json.loads(payload)
    cfg = AgentConfig.model_validate(doc["settings"])
    _, scenario = decode_payload(payload)
    assert scenario_json(scenario) == scenario_json(load_scenario(cfg.scenario)), argv[:3]
    return [argv[0], "-m", "agent.onboard.node", *config_argv(cfg)]


GENEROUS_WAITS: dict[str, float] = {
    "barrier_ms": 5000.0, "aggregator_deadline_ms": 4000.0, "deadline_ms": 8000.0
}
"""Waits of the runs that must match the in-process run step for step: lockstep is
deterministic whatever the timing as long as no barrier, aggregator or plant deadline expires,
and CI shares 2 cores with everything else (margin against load; the barrier miss that CI saw
in the aggregate test was a forged message replacing a genuine one, fixed in the agent's inbox)."""


@contextmanager
def client_nodes(endpoint: str) -> Iterator[Callable[[], Any]]:
    """A factory of Zenoh client nodes (:class:`agent.runtime.zenoh_io.ZenohNode`) on ``endpoint``;
    every node it made is closed on exit, the last first."""
    from agent.runtime.zenoh_config import make_config
    from agent.runtime.zenoh_io import ZenohNode

    nodes: list[ZenohNode] = []

    def factory() -> ZenohNode:
        node = ZenohNode(make_config("client", connect=[endpoint]))
        nodes.append(node)
        return node

    try:
        yield factory
    finally:
        for node in reversed(nodes):
            node.close()


def follow_steps(endpoint: str, key_expr: str, kind: type[Any], until: int) -> int:
    """Follow the ``step`` of the ``kind`` messages on ``key_expr`` through a client session on
    ``endpoint`` (any age or skew accepted) until it reaches ``until`` or nothing arrives for
    60 s; the highest step seen (-1 if none)."""
    from agent import wire
    from agent.runtime.zenoh_config import make_config
    from agent.runtime.zenoh_io import ZenohNode

    with ZenohNode(make_config("client", connect=[endpoint])) as node:
        box = node.inbox(key_expr)
        filt = wire.ReceiveFilter(max_age_ns=wire.MAX_INT64 // 2, max_skew_ns=wire.MAX_INT64 // 2)
        step = -1
        while step < until and box.wait_for_arrival(60.0):
            for item in box.drain():
                m = filt.accept(item.key_expr, item.payload, 0)
                if isinstance(m, kind) and m.step is not None:
                    step = max(step, m.step)
        return step


POSITION_ATOL_M = 1e-6
"""Lockstep (``kv2x up``) vs in-process positions [m]. Measured: 2.9e-11 m over a 12-vehicle
run (579 steps); the agents compute each vehicle as a batch of one (plus its leader row) where
the simulator computes all vehicles in one batch, so numpy kernels round differently at ~1e-16
and the closed-loop dynamics carry that to ~1e-11 m."""


def assert_same_trajectories(got_path: Path, ref: Mapping[str, Any]) -> None:
    """The ``trajectories.npz`` at ``got_path`` equal the in-process run's ``ref``: the same
    vehicles, segments and times, positions within :data:`POSITION_ATOL_M`, speeds within
    1e-6 m/s."""
    import numpy as np

    got = np.load(got_path)
    assert got["t_s"].shape == ref["t_s"].shape
    np.testing.assert_array_equal(got["vehicle"], ref["vehicle"])
    np.testing.assert_array_equal(got["segment"], ref["segment"])
    np.testing.assert_array_equal(got["t_s"], ref["t_s"])
    for key in ("s_m", "x_m", "y_m"):
        np.testing.assert_allclose(got[key], ref[key], rtol=0, atol=POSITION_ATOL_M, err_msg=key)
    np.testing.assert_allclose(got["speed_mps"], ref["speed_mps"], rtol=0, atol=1e-6)


def assert_up_equals_in_process(
    run_dir: Path, n_vehicles: int, base: Any | None = None
) -> None:
    """The ``kv2x up`` run in ``run_dir`` drove the trajectories of the in-process simulator on
    the same small scenario (:func:`simulator_bridge.plant_process.node.small_scenario` of ``base``,
    default the paper), within :data:`POSITION_ATOL_M` (:func:`assert_same_trajectories`)."""
    from agent.scenario.model import PAPER
    from simulator_bridge.plant_process.node import small_scenario
    from simulator_bridge.runs.simulate import run

    scenario, dem = small_scenario(n_vehicles, scenario=PAPER if base is None else base)
    ref = run(scenario, "kuramoto", demand=dem).trajectories
    assert_same_trajectories(run_dir / "trajectories.npz", ref)


def short_scenario(sc: Any) -> Any:
    """``sc`` with 150 s of demand, a 120 s drain and vehicles 20-150 counted: a short run that
    still fills the grid (the in-process slot and gap tests)."""
    return sc.model_copy(
        update={
            "demand": sc.demand.model_copy(update={"duration_s": 150.0}),
            "sim": sc.sim.model_copy(update={"drain_s": 120.0}),
            "metrics": sc.metrics.model_copy(update={"first_vehicle": 20, "last_vehicle": 150}),
        }
    )


def FakeObs(t_s: float, ids: np.ndarray, seg: np.ndarray, entered: np.ndarray,
            s_m: np.ndarray | None = None, v_mps: np.ndarray | None = None) -> ObservationStub:
    """The observation stub (:class:`tests.hand_built.ObservationStub`) that the wave-slot desks
    and the plant's link to them read: positions ``s_m`` [m] (default: 150 m before the stop
    line) and speeds ``v_mps`` [m/s] (default: 10 m/s)."""
    import numpy as np

    from tests.hand_built import ObservationStub

    return ObservationStub(
        t_s, ids, seg, np.full(ids.size, -150.0) if s_m is None else s_m,
        np.full(ids.size, 10.0) if v_mps is None else v_mps, entered=entered,
    )


def granted_crests_by_segment(grants: Mapping[int, Any]) -> dict[int, list[int]]:
    """A wave-slot scheduler's grants (vehicle -> ``[(segment, crest), ...]``) as each segment's
    granted crests, sorted: the lane order and separation checks of the scheduler tests."""
    by_seg: dict[int, list[int]] = {}
    for slots in grants.values():
        for s, k in slots:
            by_seg.setdefault(int(s), []).append(int(k))
    return {s: sorted(ks) for s, ks in by_seg.items()}


def point_queue_scenario(tmp_path: Path, base: Any | None = None) -> str:
    """``base`` (default the paper) without entry links (``demand.entry_link_length_m = 0``:
    each vehicle appears at its entry at the design speed at its demand time, from about 1 s)
    written to ``tmp_path/point-queue.json``; its path. For the ``kv2x up`` tests that look at
    the first seconds of a run (with the 1 km links nobody enters the network for about 95 s)."""
    from agent.scenario.model import PAPER, scenario_json

    sc = PAPER if base is None else base
    sc = sc.model_copy(update={"demand": sc.demand.model_copy(
        update={"entry_link_length_m": 0.0})})
    path = tmp_path / "point-queue.json"
    path.write_text(scenario_json(sc), encoding="utf-8")
    return str(path)


def three_flows_graph() -> Any:
    """A hand-built road graph (:class:`infrastructure.roads.graph.RoadGraph`): one box ``J``,
    three 50 m entries each straight on into its own exit, all three paths through one
    conflict point 4 m past the stop lines (every pair conflicts: ``k = 3``)."""
    from infrastructure.roads.graph import RoadConflict, RoadGraph, RoadMovement, RoadSegment

    segs = [RoadSegment(k, f"in{k}", f"in{k}_0", 50.0, 13.89, "entry", f"n{k}", "J")
            for k in range(3)]
    segs += [RoadSegment(3 + k, f"out{k}", f"out{k}_0", 50.0, 13.89, "exit", "J", f"m{k}")
             for k in range(3)]
    moves = [RoadMovement(k, "J", k, k, 3 + k, "s", 0.0, 12.0, True) for k in range(3)]
    conf = [RoadConflict("J", a, b, 4.0, 4.0, "crossing", b)
            for a in range(3) for b in range(a + 1, 3)]
    return RoadGraph("hand", "single", tuple(segs), tuple(moves), tuple(conf), ("J",))
