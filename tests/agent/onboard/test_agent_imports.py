"""The onboard agent's entry module loads what an onboard unit needs and nothing more."""

from __future__ import annotations

import subprocess
import sys

SIMULATOR_ONLY = ("scipy", "numba", "llvmlite", "matplotlib", "tqdm", "sumolib", "traci",
                  "libsumo", "osqp", "pycrate", "yaml", "cryptography", "dask", "ray")


def test_agent_entry_module_imports_no_simulator_only_package() -> None:
    code = (
        "import sys\n"
        "import agent.onboard.node, agent.onboard.control, zenoh\n"
        "print(' '.join(sorted({m.split('.')[0] for m in sys.modules})))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, timeout=120).stdout.split()
    loaded = set(out)
    assert {"agent", "numpy", "msgspec", "zenoh"} <= loaded  # the probe saw the imports
    assert loaded.isdisjoint(SIMULATOR_ONLY), sorted(loaded & set(SIMULATOR_ONLY))


def test_agent_report_quantiles_do_not_import_numpy_ma() -> None:
    """``numpy.percentile`` imports ``numpy.ma`` (about 1 MB more in every agent at its report):
    the report's quantiles are computed without it."""
    code = (
        "import sys\n"
        "import agent.onboard.node\n"
        "from agent.onboard.control import AgentRun\n"
        "from agent.onboard.metrics import LoopCounters\n"
        "loop = LoopCounters()\n"
        "for v in (3_000_000, 1_000_000, 2_000_000):\n"
        "    loop.loop_ns.add(v)\n"
        "q = loop.loop_ns.quantiles_ms()\n"
        "print(q['p50'], 'numpy.ma' in sys.modules)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, timeout=120).stdout.split()
    assert out == ["2.0", "False"]


def _payload(scenario: str = "paper", **settings: object) -> str:
    from agent.onboard.resolved import encode_payload
    from agent.runtime.process_config import AgentConfig
    from agent.scenario.model import load_scenario, scenario_json

    cfg = AgentConfig.model_validate(
        {"vehicle": "0", "connect": ("tcp/127.0.0.1:1",), "network": "n", **settings}
    )
    return encode_payload(cfg.model_dump(mode="json"), scenario_json(load_scenario(scenario)))


#: the probes' common start: an agent built from the payload on stdin, as the process builds it
_AGENT_RUN = (
    "from agent import wire\n"
    "from agent.onboard.control import AgentRun\n"
    "from agent.onboard.resolved import decode_payload\n"
    "cfg, scenario = decode_payload(sys.stdin.read())\n"
    "run = AgentRun(cfg, scenario)\n"
)


def _probe(code: str) -> str:
    """Run ``code`` in a fresh interpreter with the payload on stdin; its stdout."""
    out = subprocess.run([sys.executable, "-c", code], input=_payload(), capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    return out.stdout


def test_agent_process_imports_no_pydantic_and_steps_without_it() -> None:
    """The agent process ``kv2x up`` starts (``python -m agent.onboard.resolved PAYLOAD``) and the
    ``kv2x agent`` module import no pydantic (about 14 MB resident per agent: issue 24's 60 MB);
    nor do decoding the resolved payload, building the agent's design, controller and supervisor
    from the scenario twin, and one control step."""
    code = (
        "import sys\n"
        "import agent.onboard.resolved, agent.onboard.node\n"
        "assert 'pydantic' not in sys.modules, 'imported pydantic'\n"
        + _AGENT_RUN +
        "st = wire.StateMsg(sender_id='plant0', epoch=1, seq=0, stamp_ns=1, vehicle_id='0',\n"
        "    step=0, t_s=0.0, segment_id=run.dsg.network.segments[0].id, s_m=-150.0,\n"
        "    speed_mps=10.0, accel_mps2=0.0, leader_id='1', leader_gap_m=6.0,\n"
        "    leader_speed_mps=0.0, leader_s_m=-140.0, leader_accel_mps2=0.0,\n"
        "    entered_network=True, entered_segment=True)\n"
        "phase, cmd = run.on_state(st)\n"
        "print(type(scenario).__module__, cmd.jerk_mps3, 'pydantic' in sys.modules,\n"
        "      'pydantic_core' in sys.modules)\n"
    )
    module, jerk, pyd, pyd_core = _probe(code).split()
    assert module == "agent.scenario.lean"  # the step ran on the msgspec twin
    assert (pyd, pyd_core) == ("False", "False")
    from agent.scenario.model import PAPER

    # the same step in-process on the pydantic scenario: the emergency brake of test_control
    assert float(jerk) == -PAPER.supervisor.emergency_jerk_mps3


def test_pydantic_check_fails_when_pydantic_is_imported() -> None:
    """The probe of the test above can fail: importing a module that imports pydantic trips it."""
    code = ("import sys\nimport agent.onboard.resolved, agent.runtime.process_config\n"
            "assert 'pydantic' not in sys.modules, 'imported pydantic'\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode != 0 and "imported pydantic" in out.stderr


def test_agent_process_maps_no_openssl() -> None:
    """Neither the agent's imports, its step, its design check's scenario hash nor its epoch
    load hashlib, secrets or OpenSSL's libcrypto (about 4 MB resident per agent); the hash is
    hashlib's sha256 of the canonical scenario all the same."""
    import hashlib

    from agent.scenario.model import PAPER, scenario_json

    code = (
        "import sys\n"
        "import agent.onboard.resolved, agent.onboard.node\n"
        "from agent.scenario.canonical import scenario_sha256\n"
        + _AGENT_RUN +
        "epoch = wire.new_epoch()\n"
        "assert 0 <= epoch < 2**62 and epoch != wire.new_epoch()\n"
        "with open('/proc/self/maps') as f:\n"
        "    crypto = 'libcrypto' in f.read()\n"
        "print(scenario_sha256(scenario), crypto,\n"
        "      sorted({'hashlib', '_hashlib', 'secrets', 'hmac'} & set(sys.modules)))\n"
    )
    digest, crypto, loaded = _probe(code).split(maxsplit=2)
    assert digest == hashlib.sha256(scenario_json(PAPER).encode("utf-8")).hexdigest()
    assert (crypto, loaded.strip()) == ("False", "[]")
