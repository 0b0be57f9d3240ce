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
