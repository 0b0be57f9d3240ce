"""The agent process tracks with the in-process simulator's settings (a regression: the agent
once kept v_max = 15 m/s while the simulator used the speed limit), without numba."""

from __future__ import annotations

from agent.onboard.control import tracker_params
from agent.scenario.model import PAPER
from simulator_bridge.runs.simulate import make_tracker_params
from tests.helpers import assert_python_ok


def test_agent_tracker_settings_equal_the_simulator_s_but_the_kernel_switch() -> None:
    agent, sim = tracker_params(PAPER), make_tracker_params(PAPER)
    assert agent.v_max_mps == PAPER.speed_limit_mps == sim.v_max_mps
    assert agent.model_copy(update={"compiled_kernels": True}) == sim
    assert sim.compiled_kernels and not agent.compiled_kernels


def test_fallback_without_compiled_kernels_imports_no_numba() -> None:
    code = (
        "import sys\n"
        "import numpy as np\n"
        "from agent.onboard.control import tracker_params\n"
        "from agent.scenario.model import PAPER\n"
        "from agent.tracker.fallback import fallback_rollout\n"
        "u, traj = fallback_rollout(np.array([[-3.0, 9.0, 0.0]]), 10.0, None, "
        "tracker_params(PAPER))\n"
        "assert traj.shape[0] == 1 and np.isfinite(u).all()\n"
        "assert 'numba' not in sys.modules, 'numba imported'\n"
    )
    assert_python_ok(code)


def test_agent_controller_and_supervisor_step_without_numba() -> None:
    """The agent's stack (its tracker settings, a Supervisor built as agent.onboard.control builds
    it)
    runs a controller step with a leader and the car-following rule without importing numba."""
    code = (
        "import sys\n"
        "import numpy as np\n"
        "from dataclasses import replace\n"
        "from agent.onboard.control import tracker_params\n"
        "from agent.safety.box_gate import FleetStep\n"
        "from agent.controller.kuramoto import CoordinationParams, KuramotoController\n"
        "from agent.design.network_design import design\n"
        "from agent.scenario.model import PAPER\n"
        "from agent.safety.supervisor import Supervisor, scenario_supervisor_params\n"
        "dsg = design(PAPER)\n"
        "c = KuramotoController(CoordinationParams.from_design(dsg, 0.1), tracker_params(PAPER),\n"
        "                       dsg.offsets_rad)\n"
        "ids, seg = np.array([1, 2]), np.array([0, 0])\n"
        "state = np.array([[-65.0, 10.0, 0.0], [-70.0, 10.0, 0.0]])\n"
        "lead, lead_s = np.array([-1, 0]), np.array([np.nan, -65.0])  # 5 m < headway\n"
        "for _ in range(3):\n"
        "    out = c.step(ids, seg, state, np.array([True, True]), lead, lead_s,\n"
        "                 np.array([False, True]))\n"
        "sup = Supervisor(dsg.network, replace(scenario_supervisor_params(PAPER, dsg),\n"
        "                 admission=False, merge_projection=False), 4.0, 1.8)\n"
        "fleet = FleetStep(0.0, 0.1, ids, seg, np.full(2, -1), np.full(2, -1), state, lead,\n"
        "                  lead_s, [None, None])\n"
        "jerk, held = sup.step(fleet, np.array([0.0, 5.0]))\n"
        "assert jerk[1] < 5.0 and not held.any(), (jerk, held)\n"
        "assert 'numba' not in sys.modules, 'numba imported'\n"
    )
    assert_python_ok(code)
