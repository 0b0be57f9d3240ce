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
