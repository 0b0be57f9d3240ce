"""The agent process tracks with the in-process simulator's settings (a regression: the agent
once kept v_max = 15 m/s while the simulator used the speed limit), without numba."""

from __future__ import annotations

from agent.control import tracker_params
from core.scenario import PAPER
from simulator_bridge.simulate import make_tracker_params
from tests.conftest import assert_python_ok


def test_agent_tracker_settings_equal_the_simulator_s_but_the_kernel_switch() -> None:
    agent, sim = tracker_params(PAPER), make_tracker_params(PAPER)
    assert agent.v_max_mps == PAPER.speed_limit_mps == sim.v_max_mps
    assert agent.model_copy(update={"compiled_kernels": True}) == sim
    assert sim.compiled_kernels and not agent.compiled_kernels


def test_fallback_without_compiled_kernels_imports_no_numba() -> None:
    code = (
        "import sys\n"
        "import numpy as np\n"
        "from agent.control import tracker_params\n"
        "from core.scenario import PAPER\n"
        "from core.tracker_fallback_law import fallback_rollout\n"
        "u, traj = fallback_rollout(np.array([[-3.0, 9.0, 0.0]]), 10.0, None, "
        "tracker_params(PAPER))\n"
        "assert traj.shape[0] == 1 and np.isfinite(u).all()\n"
        "assert 'numba' not in sys.modules, 'numba imported'\n"
    )
    assert_python_ok(code)
